"""Issue 11 benchmarks: the kind-parametrised loop against the old 3-joint loop, the planar
5-link arm, and simulate() against the loop alone - medians of one run.

    python benchmarks/loop_kinds.py [--old REV] [--old-tree DIR] [--old-planar REV] [--repeats N]

(a) `loop.closed_loop` on paper-fig2-3 (10 s at 1 kHz, RK4), this checkout;
(a0) the same at git REV (default d33dc3e, before issue 11), exported with `git archive`
     and run in a child process in the same run, as the baseline of the 1.1x target;
(p) planar-5link-line, 10 s at 1 kHz, RK4 (target <= 15 ms, set where (a0) took 4.4 ms;
    also reported: (p) / (a0) and 15 ms scaled by (a0) / 4.4 ms);
(p0) with --old-planar REV: planar-5link-line at git REV (a child process, as (a0));
(s) simulate() end to end on paper-fig2-3, and its ratio to (a) (target <= 1.25x).
Each figure: median (min) of N repeats after a warm-up (compilation excluded), in process
CPU time (time.process_time), which the other sessions sharing the host inflate much less
than wall time (at load 8-10, wall-time medians of the same loop varied 2x between runs,
CPU-time ones by a few per cent).
One process each: `loop_spread.py` measures the spread over fresh processes.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
import numpy as np
from sensorless import scenarios
from sensorless.loop import closed_loop
from sensorless.simulate import loop_arguments, prepare
prep = prepare(scenarios.load(sys.argv[2] if len(sys.argv) > 2 else "paper-fig2-3"))
args = loop_arguments(prep)
call = (lambda a: closed_loop(*a)) if isinstance(args, tuple) and len(args) == 7 else closed_loop
call(args)
ts = []
for _ in range(int(sys.argv[1])):
    args = loop_arguments(prep)
    t = time.process_time(); call(args); ts.append(time.process_time() - t)
print(json.dumps(ts))
"""


def export(rev, dest: Path) -> Path:
    """The tree of git `rev` of this repository, written under `dest` (`git archive`)."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev],
                             capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest


def _times(fn, make, repeats):
    fn(make())
    out = []
    for _ in range(repeats):
        args = make()
        start = time.process_time()
        fn(args)
        out.append(time.process_time() - start)
    return out


def _summary(ts):
    import numpy as np
    return {"median_ms": 1e3 * float(np.median(ts)), "min_ms": 1e3 * float(np.min(ts))}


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

    results = {"load_average_start": os.getloadavg()[0]}
    def old_loop(rev, name, tree=None):
        with tempfile.TemporaryDirectory() as tmp:
            tree = Path(tree) if tree else export(rev, Path(tmp))
            env = dict(os.environ, PYTHONPATH=str(tree / "src"))
            return json.loads(subprocess.run(
                [sys.executable, "-c", CHILD, str(opts.repeats), name], env=env,
                capture_output=True, text=True, check=True).stdout)

    results["a0_old_paper_loop"] = {"rev": opts.old, **_summary(old_loop(
        opts.old, "paper-fig2-3", opts.old_tree))}
    if opts.old_planar:
        results["p0_old_planar_5link_loop"] = {
            "rev": opts.old_planar, **_summary(old_loop(opts.old_planar, "planar-5link-line"))}
    prep = prepare(scenarios.load("paper-fig2-3"))
    results["a_paper_loop"] = _summary(_times(closed_loop, lambda: loop_arguments(prep),
                                              opts.repeats))
    planar = prepare(scenarios.load("planar-5link-line"))
    results["p_planar_5link_loop"] = _summary(_times(closed_loop, lambda: loop_arguments(planar),
                                                     opts.repeats))
    scenario = scenarios.load("paper-fig2-3")
    results["s_simulate"] = _summary(_times(simulate, lambda: scenario, opts.repeats))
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
    results["load_average_end"] = os.getloadavg()[0]
    Path(opts.out).write_text(json.dumps(results, indent=2) + "\n")
    for key, value in results.items():
        print(f"{key:32s} {value}")


if __name__ == "__main__":
    main()
