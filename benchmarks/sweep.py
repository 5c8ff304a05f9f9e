"""Benchmarks of `sensorless sweep` (issue 14). Run from the repository root:

    python benchmarks/sweep.py             # about 5 minutes on an idle 2-core machine
    python benchmarks/sweep.py --members 400 --memory-members 2000   # a quick look

Every figure is measured in this run, medians over `--repeats` alternating repeats:

(1) local sweep rate: `sweep()` of N paper-length members (10 s at 1 kHz; 5 % model error
    of p_hat(0) with a random seed per member) against `simulate_batch(keep="metrics")` on
    the same members (the same Scenario objects, already resolved). The sweep figure
    includes its chunking and Parquet storage; "with the study check" adds `load_study`
    (resolving every member and `simulate.prepare` on each, before anything runs).
(2) Dask: `sweep(workers=2)` on the same members against (1)'s local sweep; the cluster's
    start-up (a few seconds) is reported apart and not in the rate.
(3) storage: `Store.write` of a 256-member chunk (rows + Parquet + fsync + rename), per member.
(4) peak memory (VmHWM) of a fresh process loading and sweeping M paper-length members on
    the local path, and its RSS after imports (numba's cache made current first).
Writes benchmarks/sweep-results.json. Nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from run import machine, summary  # noqa: E402  (the same machine record as benchmarks/run.py)


def study_text(members, duration=10.0):
    return textwrap.dedent(f"""
        [study]
        base = "paper-fig2-3"
        samples = {members}
        seed = 14
        keep = ["rms_force_tracking_N", "max_abs_force_estimation_N", "max_tip_position_error_mm"]
        [fixed]
        duration = {duration}
        "model_error.relative" = 0.05
        [axes]
        "model_error.seed" = {{ integers = [0, 2147483647] }}
        """)


def write_study(folder, members, duration=10.0):
    path = Path(folder) / f"bench-{members}.toml"
    path.write_text(study_text(members, duration), encoding="utf-8")
    return path


def bench_local(path, repeats):
    from sensorless.batch import simulate_batch
    from sensorless.sweep import load_study, sweep

    start = time.perf_counter()
    study = load_study(path)
    check_s = time.perf_counter() - start
    n = len(study.scenarios)
    simulate_batch(study.scenarios[:8])  # compiled code loaded
    batch, local = [], []
    for r in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            simulate_batch(study.scenarios, keep="metrics")
            batch.append(time.perf_counter() - start)
            start = time.perf_counter()
            stats = sweep(study, Path(tmp) / "out", quiet=True)
            local.append(time.perf_counter() - start)
            assert stats["ran"] == n
    batch_rate, local_rate = n / np.median(batch), n / np.median(local)
    check_rate = n / (np.median(local) + check_s)
    return study, {
        "members": n, "simulate_batch_s": summary(batch), "sweep_s": summary(local),
        "study_check_s": check_s, "simulate_batch_rate": batch_rate, "sweep_rate": local_rate,
        "sweep_rate_with_study_check": check_rate,
        "ratio_sweep_to_batch": local_rate / batch_rate,
        "ratio_with_study_check": check_rate / batch_rate}


def bench_dask(study, repeats, local_rate):
    import distributed

    from sensorless.sweep import sweep
    from sensorless.sweep.run import local_cluster

    start = time.perf_counter()
    cluster, threads = local_cluster(2)
    client = distributed.Client(cluster)
    client.run(lambda: __import__("sensorless.sweep.run"))
    startup = time.perf_counter() - start
    try:
        with tempfile.TemporaryDirectory() as tmp:  # warm-up: each worker loads the kernels
            warm = dataclasses.replace(study, points=study.points[:8], hashes=study.hashes[:8],
                                       scenarios=study.scenarios[:8])
            sweep(warm, Path(tmp) / "warm", client=client, chunk=1, quiet=True)
        times, local = [], []
        for r in range(repeats):  # alternating with local sweeps: the host's load hits both
            with tempfile.TemporaryDirectory() as tmp:
                start = time.perf_counter()
                stats = sweep(study, Path(tmp) / "out", client=client, quiet=True)
                times.append(time.perf_counter() - start)
                assert stats["ran"] == len(study.points)
                start = time.perf_counter()
                sweep(study, Path(tmp) / "local", quiet=True)
                local.append(time.perf_counter() - start)
    finally:
        client.close()
        cluster.close()
    rate = len(study.points) / np.median(times)
    alternating = len(study.points) / np.median(local)
    return {"workers": 2, "numba_threads_per_worker": threads, "startup_s": startup,
            "sweep_s": summary(times), "rate": rate, "ratio_to_local": rate / local_rate,
            "local_sweep_s_alternating": summary(local),
            "ratio_to_local_alternating": rate / alternating}


def bench_storage(study, repeats):
    from sensorless.sweep.run import run_chunk
    from sensorless.sweep.store import Store

    members = list(range(min(256, len(study.points))))
    batch = run_chunk([study.scenarios[m] for m in members])
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        store = Store(Path(tmp) / "out").open(study)
        store.write(study, members, batch)
        for _ in range(max(5, repeats)):
            start = time.perf_counter()
            store.write(study, members, batch)
            times.append(time.perf_counter() - start)
    return {"chunk_members": len(members), "write_s": summary(times),
            "per_member_ms": 1e3 * float(np.median(times)) / len(members)}


MEMORY_CHILD = """
import json, resource, sys, tempfile
from pathlib import Path
def rss_mb():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS"):
            return int(line.split()[1]) / 1024
from sensorless.sweep import load_study, sweep
import pyarrow.parquet, pandas
before = rss_mb()
study = load_study(sys.argv[1])
after_check = rss_mb()
with tempfile.TemporaryDirectory() as tmp:
    stats = sweep(study, Path(tmp) / "out", quiet=True)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"members": stats["ran"], "rss_after_imports_mb": before,
                  "rss_after_study_check_mb": after_check, "peak_mb": peak}))
"""


WARM_CHILD = """
import sys, tempfile
from pathlib import Path
from sensorless.sweep import load_study, sweep
with tempfile.TemporaryDirectory() as tmp:
    sweep(load_study(sys.argv[1]), Path(tmp) / "out", quiet=True)
"""


def bench_memory(path):
    # numba's cache made current first (a 2-member sweep in its own process): a child that
    # finds it stale compiles in-process, and its peak is the compiler's (482 MB measured
    # right after a source edit), not the sweep's
    subprocess.run([sys.executable, "-c", WARM_CHILD, str(write_study(Path(path).parent, 2, 0.1))],
                   check=True, capture_output=True)
    out = subprocess.run([sys.executable, "-c", MEMORY_CHILD, str(path)], capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--members", type=int, default=2000)
    parser.add_argument("--memory-members", type=int, default=10000)
    parser.add_argument("--memory-duration", type=float, default=10.0,
                        help="simulated seconds of each member of (4) (default: paper length)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip", default="", help="comma-separated: local,dask,storage,memory")
    args = parser.parse_args()
    skip = set(filter(None, args.skip.split(",")))
    record = {"machine": machine()}
    with tempfile.TemporaryDirectory() as tmp:
        path = write_study(tmp, args.members)
        if "local" in skip:
            from sensorless.sweep import load_study
            study, loc = load_study(path), {"sweep_rate": float("nan")}
        else:
            study, record["local"] = bench_local(path, args.repeats)
            loc = record["local"]
            print(f"(1) {loc['members']} paper-length members: simulate_batch {loc['simulate_batch_rate']:.0f}/s, "
                  f"sweep {loc['sweep_rate']:.0f}/s ({100 * loc['ratio_sweep_to_batch']:.0f} %), with the "
                  f"study check {loc['sweep_rate_with_study_check']:.0f}/s "
                  f"({100 * loc['ratio_with_study_check']:.0f} %; check {loc['study_check_s']:.1f} s)")
        if "dask" not in skip:
            record["dask"] = bench_dask(study, args.repeats, loc["sweep_rate"])
            d = record["dask"]
            print(f"(2) Dask, 2 workers x {d['numba_threads_per_worker']} thread: {d['rate']:.0f}/s = "
                  f"{100 * d['ratio_to_local']:.0f} % of (1)'s local sweep, "
                  f"{100 * d['ratio_to_local_alternating']:.0f} % of local sweeps alternating "
                  f"with it (start-up {d['startup_s']:.1f} s)")
        if "storage" not in skip:
            record["storage"] = bench_storage(study, args.repeats)
            print(f"(3) storage: {record['storage']['per_member_ms']:.3f} ms per member "
                  f"(chunks of {record['storage']['chunk_members']})")
        if "memory" not in skip:
            record["memory"] = bench_memory(write_study(tmp, args.memory_members, args.memory_duration))
            record["memory"]["duration_s"] = args.memory_duration
            m = record["memory"]
            print(f"(4) {m['members']} members of {args.memory_duration:g} s, local path: peak {m['peak_mb']:.0f} MB "
                  f"(after imports {m['rss_after_imports_mb']:.0f} MB, after the study check "
                  f"{m['rss_after_study_check_mb']:.0f} MB)")
    record["machine"]["load_average_at_end"] = os.getloadavg()
    print(f"load average: start {record['machine']['load_average_at_start']}, end "
          f"{record['machine']['load_average_at_end']}")
    (HERE / ("sweep-results.json" if not skip else "sweep-results-partial.json")).write_text(json.dumps(record, indent=2) + "\n")


if __name__ == "__main__":
    main()
