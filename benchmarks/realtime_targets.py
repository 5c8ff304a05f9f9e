"""Per-step controller with online targets: latency, build time and memory, as ratios
against baselines measured in the same run (the host is shared).

    python benchmarks/realtime_targets.py                  # all, ~2 min once compiled
    python benchmarks/realtime_targets.py --calls 20000 --skip panda,memory

(a) step latency, `perf_counter_ns` around each `step` call fed the arm's start pose
    (the step does the same work whatever the sample), after a warm-up: the paper's arm
    (A465) with the precomputed path (the fixed-reference step, the baseline) and with
    online references whose target moves (a new target every 0.25 s over 0.2 s, so that
    the IK runs from a moving extrapolation); the Panda likewise. Plus an empty Python
    method call and ``tau.copy()`` (the cost of a copy instead of the read-only view).
    Each live controller runs its safety supervisor (the default); the fixed-reference
    step is also measured without it (`supervisor.enabled = false`), alternated with it:
    `supervisor_ratio_*` is its cost.
(b) build: RealtimeController of the paper's arm, online, for 10 s and for 24 h
    (86.4e6 periods): wall time and the memory it holds (tracemalloc) in this process
    (the scenario's path cached), and in a fresh process each (`cold_build`: the whole
    build, validation and gain design included, and the resident set it adds); the
    precomputed controller of 10 s for comparison.
(c) memory over 1e6 online periods: the process's resident set (ru_maxrss and
    /proc/self/statm) before and after.
Writes benchmarks/realtime_targets.json.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import resource
import time
import tracemalloc
from pathlib import Path

import numpy as np

from sensorless import RealtimeController, scenarios
from sensorless.stepped_plant import ScenarioPlant

HERE = Path(__file__).resolve().parent


def percentiles(ns):
    us = np.asarray(ns) * 1e-3
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "p999_us": float(np.percentile(us, 99.9)), "max_us": float(us.max())}


def latency(scenario, ctrl, calls, move=None):
    """Per-call latency of ctrl.step over `calls` consecutive instants in closed loop with
    the scenario's plant (stepped outside the timed call); move(k) before each step."""
    ctrl.warm_up()
    plant = ScenarioPlant(scenario)
    if scenario.plant.engine == "mujoco":
        ctrl.start(plant.q)
    T = ctrl.control_period
    clock = time.perf_counter_ns
    out = np.empty(calls, np.int64)
    step, period = ctrl.step, plant.period
    gc.disable()
    try:
        for k in range(calls):
            if move is not None:
                move(k)
            t = k * T
            q = plant.q
            start = clock()
            tau = step(t, q)
            out[k] = clock() - start
            period(tau)
    finally:
        gc.enable()
    return percentiles(out)


def mover(ctrl, spatial):
    """A target every 0.25 s, reached in 0.2 s: +-2 cm along the surface / the table."""
    T = ctrl.control_period
    every = int(round(0.25 / T))
    if spatial:
        p0 = np.asarray(ctrl.robot.tool_pose(np.array(ctrl.start_pose)))[:3]
        targets = [p0 + np.array([0.0, d, 0.0]) for d in (0.02, 0.0)]
    else:
        surface = ctrl._prep.surface
        x0 = ctrl._source.poses[0]
        s0 = (x0[0] - surface.offset) / np.cos(surface.angle)
        targets = [s0 + 0.02, s0]

    def move(k):
        if k % every == 0:
            ctrl.set_target(position=targets[(k // every) % 2], duration=0.2)
    return move


def bench_latency(calls, skip):
    out = {}
    arms = [("paper-arm", "paper-fig2-3", False)]
    if "panda" not in skip:
        arms.append(("panda", "panda-table-circle", True))
    for label, name, spatial in arms:
        # the precomputed path long enough for the calls (it ends at rest and is held)
        sc = scenarios.load(name, [f"duration={max(10.0, calls / 2 * 1e-3)}"])
        # the live controller's default runs the safety supervisor; "bare" is without it
        bare_sc = scenarios.load(name, [f"duration={max(10.0, calls / 2 * 1e-3)}",
                                        "supervisor.enabled=false"])
        fixed = RealtimeController(sc)
        bare = RealtimeController(bare_sc)
        streamed = RealtimeController(sc, references="online")
        n = min(calls, 2 * (fixed.n_steps - 1))
        # alternate them in halves so that a change of the host's load hits all
        a1 = latency(sc, fixed, n // 2)
        c1 = latency(bare_sc, bare, n // 2)
        b1 = latency(sc, streamed, n // 2, mover(streamed, spatial))
        trips = {"fixed": str(fixed.fault), "online": str(streamed.fault)}
        fixed.reset(), streamed.reset(), bare.reset()
        a2 = latency(sc, fixed, n // 2)
        c2 = latency(bare_sc, bare, n // 2)
        b2 = latency(sc, streamed, n // 2, mover(streamed, spatial))
        pick = lambda a, b: {k: min(a[k], b[k]) for k in a}  # noqa: E731  (the quieter half)
        a, b, c = pick(a1, a2), pick(b1, b2), pick(c1, c2)
        out[label] = {"fixed_reference": a, "online_targets": b,
                      "ratio_median": b["median_us"] / a["median_us"],
                      "ratio_p99": b["p99_us"] / a["p99_us"],
                      "fixed_reference_unsupervised": c,
                      "supervisor_ratio_median": a["median_us"] / c["median_us"],
                      "supervisor_ratio_p99": a["p99_us"] / c["p99_us"],
                      "supervisor_faults_first_half": trips}
    tau = np.zeros(7)

    class Empty:
        def call(self, t, q):
            return tau

    e, q = Empty(), np.zeros(3)
    clock = time.perf_counter_ns
    ns = np.empty(calls, np.int64)
    for k in range(calls):
        start = clock()
        e.call(0.0, q)
        ns[k] = clock() - start
    out["empty_python_method"] = percentiles(ns)
    for k in range(calls):
        start = clock()
        tau.copy()
        ns[k] = clock() - start
    out["tau_copy"] = percentiles(ns)
    return out


def held(build):
    """(seconds, bytes held) of building: tracemalloc's current after minus before."""
    gc.collect()
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    start = time.perf_counter()
    obj = build()
    seconds = time.perf_counter() - start
    size = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    return obj, seconds, size


def bench_build():
    sc = scenarios.load("paper-fig2-3")
    RealtimeController(sc, references="online")  # imports, numba's cache, the path cache
    out = {}
    for label, kwargs in (("online_10s", dict(references="online", duration=10.0)),
                          ("online_24h", dict(references="online", duration=86400.0)),
                          ("online_no_end", dict(references="online")),
                          ("precomputed_10s", dict())):
        best = None
        for _ in range(3):
            _, seconds, size = held(lambda: RealtimeController(sc, **kwargs))
            best = (seconds, size) if best is None or seconds < best[0] else best
        out[label] = {"seconds": best[0], "bytes_held": best[1]}
    out["24h_minus_10s_bytes"] = out["online_24h"]["bytes_held"] - out["online_10s"]["bytes_held"]
    return out


COLD = """
import os, time, resource, sys
from sensorless import RealtimeController, scenarios
def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
sc = scenarios.load("paper-fig2-3")
before = rss()
start = time.perf_counter()
if sys.argv[1] == "numba":  # numba's first load from its cache in a process, alone
    from sensorless import plantlayout
    plantlayout.friction_speed(3)
else:
    RealtimeController(sc, **eval(sys.argv[1]))
print(time.perf_counter() - start, rss() - before)
"""


def bench_cold_build():
    """A fresh process per build (no path cache; numba's disk cache warm): seconds and the
    resident set it adds, for 10 s and 24 h, alternated, the best of 3 each."""
    import subprocess
    import sys

    cases = {"online_10s": "dict(references='online', duration=10.0)",
             "online_24h": "dict(references='online', duration=86400.0)",
             "precomputed_10s": "dict()",
             # the floor every fresh process pays at its first compiled call: numba's
             # registries and the modules they import (scipy.linalg for BLAS among them)
             "numba_first_cached_call": "numba"}
    best = {}
    for _ in range(3):
        for label, kwargs in cases.items():
            out = subprocess.run([sys.executable, "-c", COLD, kwargs], capture_output=True,
                                 text=True, check=True).stdout.split()
            seconds, grown = float(out[-2]), int(out[-1])
            if label not in best or seconds < best[label]["seconds"]:
                best[label] = {"seconds": seconds, "rss_added_bytes": grown}
    best["24h_minus_10s_rss_bytes"] = (best["online_24h"]["rss_added_bytes"]
                                       - best["online_10s"]["rss_added_bytes"])
    best["online_24h_minus_numba_floor_seconds"] = (
        best["online_24h"]["seconds"] - best["numba_first_cached_call"]["seconds"])
    return best


def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def bench_memory(periods):
    sc = scenarios.load("paper-fig2-3")
    ctrl = RealtimeController(sc, references="online").warm_up()
    plant = ScenarioPlant(sc)
    move = mover(ctrl, False)
    T = ctrl.control_period
    marks = {}
    for k in range(periods):
        move(k)
        plant.period(ctrl.step(k * T, plant.q))
        if k in (1000, periods // 2, periods - 1):
            marks[k] = rss()
    return {"periods": periods, "rss_bytes": marks,
            "growth_bytes": marks[periods - 1] - marks[1000],
            "ru_maxrss_kB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--calls", type=int, default=100_000)
    parser.add_argument("--periods", type=int, default=1_000_000)
    parser.add_argument("--skip", default="", help="comma-separated: panda,build,memory")
    args = parser.parse_args(argv)
    skip = set(filter(None, args.skip.split(",")))
    results = {"machine": {"platform": platform.platform(), "cores": os.cpu_count(),
                           "load_average_at_start": os.getloadavg()}}
    results["latency"] = bench_latency(args.calls, skip)
    if "build" not in skip:
        results["build"] = bench_build()
        results["cold_build"] = bench_cold_build()
    if "memory" not in skip:
        results["memory"] = bench_memory(args.periods)
    results["machine"]["load_average_at_end"] = os.getloadavg()
    (HERE / "realtime_targets.json").write_text(json.dumps(results, indent=2) + "\n")
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
