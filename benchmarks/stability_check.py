"""Time of the stability check on a 7-joint arm (target <= 1 s), against a baseline.

    python benchmarks/stability_check.py [--repeats 5] [--out benchmarks/stability_check.json]

`stability.check_prepared` of panda-table-circle-drives (the Panda, 127 loop states, 9
points; its scenario prepared once, the compiled loop warm) and, interleaved with it in the
same minutes, the baseline: one 5 s run of the same scenario's compiled loop
(`simulate(check=False)`, its preparation cached). Medians of wall and CPU time; the
host's load is printed with them (a shared host: compare the ratio, not the seconds).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from sensorless import scenarios, stability
from sensorless.simulate import prepare, simulate

SCENARIO = "panda-table-circle-drives"


def timed(f):
    wall, cpu = time.perf_counter(), time.process_time()
    f()
    return time.perf_counter() - wall, time.process_time() - cpu


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", default=str(Path(__file__).with_name("stability_check.json")))
    args = parser.parse_args(argv)
    sc = scenarios.load(SCENARIO)
    prep = prepare(sc)
    stability.check_prepared(prep)  # warm: compiled loop, caches
    simulate(sc, check=False)
    check, run = [], []
    for _ in range(args.repeats):
        check.append(timed(lambda: stability.check_prepared(prep)))
        run.append(timed(lambda: simulate(sc, check=False)))
    check, run = np.array(check), np.array(run)
    report = stability.check_prepared(prep)
    result = {
        "scenario": SCENARIO, "states": report.points[0].size, "points": len(report.points),
        "check_wall_s": float(np.median(check[:, 0])), "check_cpu_s": float(np.median(check[:, 1])),
        "run_wall_s": float(np.median(run[:, 0])), "run_cpu_s": float(np.median(run[:, 1])),
        "check_over_run_cpu": float(np.median(check[:, 1]) / np.median(run[:, 1])),
        "load_average": os.getloadavg()[0], "target_s": 1.0,
    }
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))
    return 0 if result["check_cpu_s"] <= 1.0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
