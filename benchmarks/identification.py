"""Issue 13 benchmark: the paper loop with online identification against the same loop
without it, measured in the same run (target: ratio <= 2).

    python benchmarks/identification.py [--repeats N] [--out FILE]

(a) `loop.closed_loop` on paper-fig4-nominal-observer (10 s at 1 kHz, RK4): the GPI
    observer on the nominal model, the paper's controller;
(i) the same with `observer.model = "identified"` (paper-fig4-identified), the defaults;
(p) planar-5link-line without / with identification (and a 10 % model error, so that
    there is something to identify);
(m) the paper loop with `update_every = 5` instead of the default 10;
(l) the paper loop with `disturbance_data = "applied"` (I-2a) instead of the default (I-2b).
Each figure: median (min) of N repeats of process CPU time after a warm-up (compilation
excluded); the two loops of a pair are timed alternately, so that a change of the machine's
load hits both.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _alternate(make_a, make_b, repeats):
    from sensorless.loop import closed_loop

    closed_loop(make_a())
    closed_loop(make_b())
    ta, tb = [], []
    for _ in range(repeats):
        for make, out in ((make_a, ta), (make_b, tb)):
            args = make()
            start = time.process_time()
            closed_loop(args)
            out.append(time.process_time() - start)
    return ta, tb


def _summary(ts):
    import numpy as np
    return {"median_ms": 1e3 * float(np.median(ts)), "min_ms": 1e3 * float(np.min(ts))}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "identification.json"))
    opts = parser.parse_args(argv)
    from sensorless import scenarios
    from sensorless.simulate import loop_arguments, prepare

    results = {"load_average_start": os.getloadavg()[0]}
    pairs = {
        "paper": (scenarios.load("paper-fig4-nominal-observer"),
                  scenarios.load("paper-fig4-identified")),
        "planar_5link": (scenarios.load("planar-5link-line", ["model_error.relative=0.1",
                                                              "observer.model=nominal"]),
                         scenarios.load("planar-5link-line", ["model_error.relative=0.1",
                                                              "observer.model=identified"])),
    }
    pairs["paper_update_every_5"] = (pairs["paper"][0], scenarios.load(
        "paper-fig4-identified", ["observer.identification.update_every=5"]))
    pairs["paper_applied"] = (pairs["paper"][0], scenarios.load(
        "paper-fig4-identified", ["observer.identification.disturbance_data=applied"]))
    for name, (plain, identified) in pairs.items():
        prep_a, prep_b = prepare(plain), prepare(identified)
        ta, tb = _alternate(lambda: loop_arguments(prep_a), lambda: loop_arguments(prep_b),
                            opts.repeats)
        results[f"{name}_loop"] = _summary(ta)
        results[f"{name}_loop_identified"] = _summary(tb)
        results[f"{name}_ratio_median"] = (results[f"{name}_loop_identified"]["median_ms"]
                                           / results[f"{name}_loop"]["median_ms"])
        results[f"{name}_ratio_min"] = (results[f"{name}_loop_identified"]["min_ms"]
                                        / results[f"{name}_loop"]["min_ms"])
    results["load_average_end"] = os.getloadavg()[0]
    Path(opts.out).write_text(json.dumps(results, indent=2) + "\n")
    for key, value in results.items():
        print(f"{key:32s} {value}")
    ok = results["paper_ratio_median"] <= 2.0
    print(f"target: paper loop with identification <= 2x without: "
          f"{results['paper_ratio_median']:.2f}x -> {'met' if ok else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
