"""Issue 11 benchmarks: the kind-parametrised loop against the old 3-joint loop, the planar
5-link arm, and simulate() against the loop alone - medians of one run.

    python benchmarks/loop_kinds.py [--old REV] [--old-tree DIR] [--old-planar REV] [--repeats N]
                                    [--out FILE]

(a) `loop.closed_loop` on paper-fig2-3 (10 s at 1 kHz, RK4), this checkout;
(a0) the same at git REV (default d33dc3e, before issue 11), exported with `git archive`
     and run in a child process in the same run, as the baseline of the 1.1x target;
(p) planar-5link-line, 10 s at 1 kHz, RK4 (target <= 15 ms, set where (a0) took 4.4 ms;
    also reported: (p) / (a0) and 15 ms scaled by (a0) / 4.4 ms);
(p0) with --old-planar REV: planar-5link-line at git REV (a child process, as (a0));
(s) simulate() end to end on paper-fig2-3, and its ratio to (a) (target <= 1.25x): a
    repeated scenario, whose checked and built loop state simulate() keeps (simulate._RUNS);
(s1) simulate() of a scenario not run before on a known path (paper-fig2-3 with a 1 %
    model error of a new seed each call: validated and built anew, references kept).
Each figure: median (min) of N repeats after a warm-up (compilation excluded), in process
CPU time (time.process_time), which the other sessions sharing the host inflate much less
than wall time (at load 8-10, wall-time medians of the same loop varied 2x between runs,
CPU-time ones by a few per cent). The measurements are interleaved: each round times one
call of each (the old loops in their child processes, which stay up and time a call when
asked), in reverse order every other round, so that a slow spell of the host hits all of
them; also reported, the ratios (a)/(a0) and (s)/(a) of the calls of the same round
(median and range: `paired_ratio_*`).
One process each: `loop_spread.py` measures the spread over fresh processes.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# A child process that serves timed calls of the loop at another revision, one per line it
# reads (so that the parent interleaves them with its own): it prepares the scenario, runs
# the loop once (compilation, warm-up), prints "ready", then for each line of stdin builds
# fresh arguments, times one call and prints its process CPU time.
CHILD = r"""
import json, sys, time
import numpy as np
from sensorless import scenarios
from sensorless.loop import closed_loop
from sensorless.simulate import loop_arguments, prepare
prep = prepare(scenarios.load(sys.argv[1] if len(sys.argv) > 1 else "paper-fig2-3"))
args = loop_arguments(prep)
call = (lambda a: closed_loop(*a)) if isinstance(args, tuple) and len(args) == 7 else closed_loop
call(args)
print("ready", flush=True)
for line in sys.stdin:
    args = loop_arguments(prep)
    t = time.process_time(); call(args); t = time.process_time() - t
    print(json.dumps(t), flush=True)
"""


class OldLoop:
    """The loop of git `rev` (or the exported tree `tree`) on scenario `name`, in a child
    process (`CHILD`) that times one call each time `time()` is called."""

    def __init__(self, rev, name, tree=None):
        self._tmp = None
        if tree is None:
            self._tmp = tempfile.TemporaryDirectory()
            tree = export(rev, Path(self._tmp.name))
        env = dict(os.environ, PYTHONPATH=str(Path(tree) / "src"))
        self._child = subprocess.Popen([sys.executable, "-c", CHILD, name], env=env,
                                       stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                       text=True)
        if self._child.stdout.readline().strip() != "ready":
            raise RuntimeError(f"the loop at {rev} did not start (exit {self._child.wait()})")

    def time(self) -> float:
        self._child.stdin.write("\n")
        self._child.stdin.flush()
        return json.loads(self._child.stdout.readline())

    def close(self):
        self._child.stdin.close()
        self._child.wait()
        if self._tmp is not None:
            self._tmp.cleanup()


def export(rev, dest: Path) -> Path:
    """The tree of git `rev` of this repository, written under `dest` (`git archive`)."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev],
                             capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest


def _timed(fn, make):
    """One call fn(make()), timed in process CPU time (make excluded)."""
    def run():
        args = make()
        start = time.process_time()
        fn(args)
        return time.process_time() - start
    return run


def _summary(ts):
    import numpy as np
    return {"median_ms": 1e3 * float(np.median(ts)), "min_ms": 1e3 * float(np.min(ts))}


def _paired(num, den):
    """Median and range of num[r] / den[r], the two timed in the same round r."""
    import numpy as np
    ratios = np.asarray(num) / np.asarray(den)
    return {"median": float(np.median(ratios)), "min": float(np.min(ratios)),
            "max": float(np.max(ratios))}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--old", default="d33dc3e")
    parser.add_argument("--old-planar", default="",
                        help="also time planar-5link-line at this git revision (p0)")
    parser.add_argument("--old-tree", default=None,
                        help="an exported tree of --old with a warm numba cache")
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "loop_kinds.json"))
    opts = parser.parse_args(argv)
    from sensorless import scenarios
    from sensorless.loop import closed_loop
    from sensorless.simulate import loop_arguments, prepare, simulate

    results = {"load_average_start": os.getloadavg()[0], "repeats": opts.repeats,
               "interleaved": "one call of each measurement per round, the order reversed "
                              "every other round"}
    prep = prepare(scenarios.load("paper-fig2-3"))
    planar = prepare(scenarios.load("planar-5link-line"))
    scenario = scenarios.load("paper-fig2-3")
    old = {"a0_old_paper_loop": OldLoop(opts.old, "paper-fig2-3", opts.old_tree)}
    if opts.old_planar:
        old["p0_old_planar_5link_loop"] = OldLoop(opts.old_planar, "planar-5link-line")
    calls = {name: loop.time for name, loop in old.items()}
    calls["a_paper_loop"] = _timed(closed_loop, lambda: loop_arguments(prep))
    calls["p_planar_5link_loop"] = _timed(closed_loop, lambda: loop_arguments(planar))
    calls["s_simulate"] = _timed(simulate, lambda: scenario)
    seeds = iter(range(1, 1 << 30))
    calls["s1_simulate_new_scenario"] = _timed(simulate, lambda: dataclasses.replace(
        scenario, model_error=dataclasses.replace(scenario.model_error, relative=0.01,
                                                  seed=next(seeds))))
    for name in ("a_paper_loop", "p_planar_5link_loop", "s_simulate", "s1_simulate_new_scenario"):
        calls[name]()  # warm-up: compilation, caches (the children warmed up at start)
    times = {name: [] for name in calls}
    try:
        for r in range(opts.repeats):
            for name in (list(calls) if r % 2 == 0 else list(calls)[::-1]):
                times[name].append(calls[name]())
    finally:
        for loop in old.values():
            loop.close()
    for name, ts in times.items():
        results[name] = _summary(ts)
    results["a0_old_paper_loop"]["rev"] = opts.old
    if opts.old_planar:
        results["p0_old_planar_5link_loop"]["rev"] = opts.old_planar
    # ratios of the calls timed in the same round (a slow spell of the host hits both)
    results["paired_ratio_new_over_old"] = _paired(times["a_paper_loop"],
                                                   times["a0_old_paper_loop"])
    results["paired_ratio_simulate_over_loop"] = _paired(times["s_simulate"],
                                                         times["a_paper_loop"])
    results["paired_ratio_new_scenario_over_loop"] = _paired(times["s1_simulate_new_scenario"],
                                                             times["a_paper_loop"])
    results["ratio_new_over_old_median"] = (results["a_paper_loop"]["median_ms"]
                                            / results["a0_old_paper_loop"]["median_ms"])
    # the 15 ms target was set on a host where (a0) took 4.4 ms: the same target on this
    # host's scale (the old loop measured in this run) is 15 ms x (a0) / 4.4 ms
    results["ratio_planar_over_old_median"] = (results["p_planar_5link_loop"]["median_ms"]
                                               / results["a0_old_paper_loop"]["median_ms"])
    if opts.old_planar:
        results["ratio_planar_over_old_planar_median"] = (
            results["p_planar_5link_loop"]["median_ms"]
            / results["p0_old_planar_5link_loop"]["median_ms"])
    results["planar_target_scaled_ms"] = 15.0 * results["a0_old_paper_loop"]["median_ms"] / 4.4
    results["ratio_simulate_over_loop_median"] = (results["s_simulate"]["median_ms"]
                                                  / results["a_paper_loop"]["median_ms"])
    results["ratio_new_scenario_over_loop_median"] = (
        results["s1_simulate_new_scenario"]["median_ms"] / results["a_paper_loop"]["median_ms"])
    results["load_average_end"] = os.getloadavg()[0]
    Path(opts.out).write_text(json.dumps(results, indent=2) + "\n")
    for key, value in results.items():
        print(f"{key:32s} {value}")


if __name__ == "__main__":
    main()
