"""Issue 11 follow-up: the paper loop's time across fresh processes, this checkout against
the loop before issue 11, processes interleaved - median and range over processes.

    python benchmarks/loop_spread.py [--old REV] [--processes 20] [--repeats 15]
                                     [--old-tree DIR]

Each process (a fresh `python`, numba cache warm) prepares paper-fig2-3, runs the loop
once (warm-up), then calls it `repeats` times: the first half "as made", on fresh
`loop_arguments` as simulate() makes them (the harness of loop_kinds.py), the second half
"touched", on fresh arguments whose every writeable array was written first (values
unchanged), so that the timed call takes no page fault on memory it is the first to write. Each call is timed in process CPU time, with the minor page faults
it took (getrusage). Per process: the median of each kind of call. Old (git REV, default
d33dc3e, exported with `git archive`; --old-tree: an exported tree whose numba cache is
already warm) and new processes alternate, old first in even rounds, so that a change of
the host's load shifts both.

Why both kinds of call: numpy's np.zeros (calloc) leaves a fresh allocation unmapped, and
a loop that is the first to write its logs takes one page fault per 4 KiB (about 380 for
paper-fig2-3, about 1 ms); whether malloc hands out fresh or reused pages depends on the
process's allocation history, so "as made" differs between processes by that much for a
loop whose logs are so allocated (the old loop; this checkout's before loop.carve).
"touched" times the loops' computation alone. Writes benchmarks/loop_spread.json.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from loop_kinds import ROOT, export  # noqa: E402

CHILD = r"""
import json, resource, sys, time
import numpy as np
from sensorless import scenarios
from sensorless.loop import closed_loop
from sensorless.simulate import loop_arguments, prepare

prep = prepare(scenarios.load("paper-fig2-3"))
args = loop_arguments(prep)
grouped = not (isinstance(args, tuple) and len(args) == 7)  # d33dc3e: 7 positional groups
call = closed_loop if grouped else (lambda a: closed_loop(*a))
call(args)


def touch(value):
    if isinstance(value, np.ndarray):
        if value.flags.writeable:
            value[...] = value.copy()
    elif isinstance(value, tuple):
        for item in value:
            touch(item)


def page_offsets(args):  # where a few hot arrays start, bytes mod 4096
    if not grouped:
        return {}
    return {"plant.q": args.plant.q.ctypes.data % 4096,
            "plant.work": args.plant.work.ctypes.data % 4096,
            "controller.work": args.controller.work.ctypes.data % 4096,
            "logs.q": args.logs.q.ctypes.data % 4096}


runs = {"as_made": [], "touched": []}
for r in range(int(sys.argv[1])):
    kind = "as_made" if 2 * r < int(sys.argv[1]) else "touched"
    args = loop_arguments(prep)
    if kind == "touched":
        touch(args)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    start = time.process_time()
    call(args)
    elapsed = time.process_time() - start
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
    runs[kind].append((elapsed, faults))
print(json.dumps({"runs": runs, "page_offsets": page_offsets(loop_arguments(prep))}))
"""


def _child(env, repeats):
    out = subprocess.run([sys.executable, "-c", CHILD, str(repeats)], env=env,
                         capture_output=True, text=True, check=True).stdout
    return json.loads(out)


def _process_summary(result):
    summary = {}
    for kind, runs in result["runs"].items():
        summary[kind] = {"median_ms": 1e3 * statistics.median(t for t, _ in runs),
                         "min_ms": 1e3 * min(t for t, _ in runs),
                         "ms": [round(1e3 * t, 3) for t, _ in runs],
                         "page_faults": [f for _, f in runs]}
    summary["page_offsets"] = result["page_offsets"]
    return summary


def _over_processes(processes, kind):
    medians = [p[kind]["median_ms"] for p in processes]
    floors = [p[kind]["min_ms"] for p in processes]
    return {"median_ms": statistics.median(medians), "min_ms": min(medians),
            "max_ms": max(medians), "per_process_ms": [round(m, 3) for m in medians],
            "fastest_call_ms": [min(floors), max(floors)],
            "page_faults_per_call": max(max(p[kind]["page_faults"]) for p in processes)}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--old", default="d33dc3e")
    parser.add_argument("--old-tree", default=None,
                        help="an exported tree of --old with a warm numba cache")
    parser.add_argument("--processes", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "loop_spread.json"))
    opts = parser.parse_args(argv)
    results = {"old_rev": opts.old, "processes": opts.processes, "repeats": opts.repeats,
               "load_average_start": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(opts.old_tree) if opts.old_tree else export(opts.old, Path(tmp))
        envs = {"old": dict(os.environ, PYTHONPATH=str(tree / "src")),
                "new": dict(os.environ, PYTHONPATH=str(ROOT / "src"))}
        for env in envs.values():  # numba caches current before anything is timed
            _child(env, 1)
        processes = {"old": [], "new": []}
        for i in range(opts.processes):
            for which in (("old", "new") if i % 2 == 0 else ("new", "old")):
                processes[which].append(_process_summary(_child(envs[which], opts.repeats)))
    for which in ("old", "new"):
        results[which] = {kind: _over_processes(processes[which], kind)
                          for kind in ("as_made", "touched")}
        results[which]["processes"] = processes[which]
    for kind in ("as_made", "touched"):
        old, new = results["old"][kind], results["new"][kind]
        # each new process against the old one run next to it (the same round): a slow
        # spell of the host that lasts longer than a process slows both
        paired = sorted(n / o for n, o in zip(new["per_process_ms"], old["per_process_ms"]))
        results[f"ratio_{kind}"] = {
            "of_medians": new["median_ms"] / old["median_ms"],
            "paired_median": statistics.median(paired), "paired_range": [paired[0], paired[-1]],
            "slowest_new_over_median_old": new["max_ms"] / old["median_ms"],
            "processes_over_1.1x": sum(m > 1.1 * old["median_ms"]
                                       for m in new["per_process_ms"])}
    results["load_average_end"] = os.getloadavg()[0]
    Path(opts.out).write_text(json.dumps(results, indent=2) + "\n")
    print(f"load average {results['load_average_start']:.1f} -> "
          f"{results['load_average_end']:.1f}; {opts.processes} processes each, "
          f"medians of {(opts.repeats + 1) // 2} and {opts.repeats // 2} calls per process")
    for kind in ("as_made", "touched"):
        for which in ("old", "new"):
            r = results[which][kind]
            print(f"{kind:8s} {which}: median {r['median_ms']:.2f} ms, range "
                  f"{r['min_ms']:.2f}-{r['max_ms']:.2f} over processes; a process's "
                  f"fastest call {r['fastest_call_ms'][0]:.2f}-{r['fastest_call_ms'][1]:.2f}"
                  f" ms; at most {r['page_faults_per_call']} page faults in a call")
        ratio = results[f"ratio_{kind}"]
        print(f"{kind:8s} new/old {ratio['of_medians']:.3f}; paired by round "
              f"{ratio['paired_median']:.3f} ({ratio['paired_range'][0]:.3f}-"
              f"{ratio['paired_range'][1]:.3f}) (slowest new process "
              f"{ratio['slowest_new_over_median_old']:.3f}; "
              f"{ratio['processes_over_1.1x']} over 1.1x)")


if __name__ == "__main__":
    main()
