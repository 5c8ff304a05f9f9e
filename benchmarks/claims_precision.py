"""How reproducible is every figure of the generated claims block (sensorless.claims)?

    python benchmarks/claims_precision.py   # writes benchmarks/claims_precision.json

Runs `claims.measure()` in fresh processes under conditions that change the machine code or
the order of floating-point operations but not the model: a fresh and a warm numba cache,
NUMBA_OPT=0..3 (each in its own fresh cache: numba's cache key does not include the
optimisation level), numba compiled for a generic x86-64 CPU (another host's code),
NUMBA_NUM_THREADS=1 and 2, numpy/BLAS with 1 and 2 threads, OpenBLAS's Haswell kernels and
numpy without its AVX-512 paths (another host's libraries), and the realistic-sensing rows
over several noise seeds, and runs nudged in the last bits (the surface's angle times
1 + k 2^-50: what another compiler, libm or CPU does to q). The summary gives, per condition,
the figures identical to the fresh run's and the largest difference, and per class of figure
the largest range over the nudged runs; `claims.measure` nudges every realistic row in the
same way and prints each figure with a half unit above its range (tests/test_claims.py
allows one unit of the last printed digit).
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
import types
from pathlib import Path

HERE = Path(__file__).resolve().parent
SEEDS = tuple(range(1, 9))


def child(out, seed, perturb=0):
    """Measure in this process and write {figure key: value} to `out`. perturb=k: the
    surface's angle times (1 + k 2^-50), a change of a few units in the last place that
    stands for another host's round-off (libm, compiler): it changes nothing physical."""
    from sensorless import claims, compare

    if perturb:
        load = claims.scenarios.load

        def perturbed(name, overrides=()):
            scenario = load(name, overrides)
            surface = dataclasses.replace(
                scenario.surface, angle_deg=scenario.surface.angle_deg * (1 + perturb * 2.0 ** -50))
            return dataclasses.replace(scenario, surface=surface)

        claims.scenarios = types.SimpleNamespace(load=perturbed)

    if seed is not None:  # the realistic rows only, with another noise seed
        original = compare.sensing_for

        def reseeded(base, condition):
            s = original(base, condition)
            return dataclasses.replace(s, seed=seed) if condition == "paper-realistic" else s

        compare.sensing_for = reseeded
    measured = claims.measure(sensing=("paper-realistic",)) if seed is not None else claims.measure()
    flat = {}
    for key, windows in measured.items():
        if windows is None:
            flat["|".join(map(str, key))] = None
            continue
        for window, metrics in windows.items():
            for name, value in metrics.items():
                flat["|".join(map(str, (*key, window, name)))] = float(value)
    Path(out).write_text(json.dumps(flat))


CONDITIONS = [  # (name, environment, fresh cache); the warm ones share the first's cache
    ("fresh", {}, True),
    ("warm", {}, False),
    ("numba-1-thread", {"NUMBA_NUM_THREADS": "1"}, False),
    ("numba-2-threads", {"NUMBA_NUM_THREADS": "2"}, False),
    ("blas-1-thread", {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}, False),
    ("blas-2-threads", {"OMP_NUM_THREADS": "2", "OPENBLAS_NUM_THREADS": "2"}, False),
    ("openblas-haswell", {"OPENBLAS_CORETYPE": "Haswell"}, False),
    ("numpy-no-avx512", {"NPY_DISABLE_CPU_FEATURES": "AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR"}, False),
    ("opt0", {"NUMBA_OPT": "0"}, True),
    ("numba-generic-cpu", {"NUMBA_CPU_NAME": "generic"}, True),
    ("opt2", {"NUMBA_OPT": "2"}, True),
    ("opt1", {"NUMBA_OPT": "1"}, True),
] + [(f"nudge-{k}", {"NUDGE": str(k)}, False) for k in range(1, 13)]


def run(name, env, cache, seed=None):
    env = dict(env)
    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as f:
        out = f.name
    full = {**os.environ, **env, "NUMBA_CACHE_DIR": cache}
    nudge = env.pop("NUDGE", None) if env else None
    cmd = [sys.executable, __file__, "--child", out] + ([] if seed is None else ["--seed", str(seed)])
    cmd += [] if nudge is None else ["--perturb", nudge]
    start = time.perf_counter()
    ran = subprocess.run(cmd, env=full, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if ran.returncode:
        raise SystemExit(f"{name}: {ran.stderr}")
    values = json.loads(Path(out).read_text())
    os.unlink(out)
    print(f"{name}: {seconds:.0f} s", flush=True)
    return values, seconds


def summarise(raw) -> dict:
    """Per condition: how many figures equal the fresh run's bit for bit, and the largest
    relative difference; over the nudged runs: per class (sensing, RMS/mean or max) the
    largest relative range (and absolute) and its figure."""
    fresh = raw["conditions"]["fresh"]
    out = {"figures": len(fresh), "conditions": {}, "nudged_range": {}}
    for name, values in raw["conditions"].items():
        if name.startswith("nudge-"):
            continue
        diffs = [abs(values[k] - v) / abs(v) for k, v in fresh.items()
                 if v is not None and values.get(k) is not None and v != 0]
        out["conditions"][name] = {
            "identical": sum(1 for k, v in fresh.items() if values.get(k) == v),
            "max_relative_difference": max(diffs, default=0.0)}
    nudged = [v for k, v in raw["conditions"].items() if k.startswith("nudge-")] + [fresh]
    shown = ("rms_force_tracking_N", "max_abs_force_tracking_N", "rms_force_estimation_N",
             "rms_tip_position_error_mm", "max_tip_position_error_mm", "mean_force_estimation_N")
    for key, v in fresh.items():
        parts = key.split("|")
        if v is None or len(parts) < 7 or parts[6] not in shown:
            continue
        values = [d[key] for d in nudged if d.get(key) is not None]
        rel = (max(values) - min(values)) / max(abs(x) for x in values)
        cls = f"{parts[3]} {parts[6].split('_')[0]}"  # sensing, and rms / max / mean
        if rel >= out["nudged_range"].get(cls, {}).get("relative", -1):
            out["nudged_range"][cls] = {"relative": rel, "absolute": max(values) - min(values),
                                        "figure": key, "runs": len(values)}
    return out


def main(argv=None):
    parser = argparse.ArgumentParser()
    parser.add_argument("--child")
    parser.add_argument("--seed", type=int)
    parser.add_argument("--perturb", type=int, default=0)
    parser.add_argument("--out", default="claims_precision_raw.json",
                        help="every figure of every run (large)")
    parser.add_argument("--only", nargs="*", help="condition names, 'seeds' (default: all)")
    parser.add_argument("--root", help="folder of the caches (default: a new temporary one)")
    parser.add_argument("--summary", default=str(HERE / "claims_precision.json"),
                        help="where to write the summary (the raw figures go to --out)")
    args = parser.parse_args(argv)
    if args.child:
        child(args.child, args.seed, args.perturb)
        return 0
    root = Path(args.root or tempfile.mkdtemp(prefix="claims-precision-"))
    shared = str(root / "shared")
    out = Path(args.out)
    done = json.loads(out.read_text()) if out.exists() else {}
    done.setdefault("conditions", {})
    done.setdefault("seeds", {})
    done.setdefault("seconds", {})

    def save():  # after every run: a long study keeps what it measured
        out.write_text(json.dumps(done, indent=0))

    # fresh (compiling into the shared cache), the warm conditions on it, the seeds, then
    # each other fresh condition in a cache of its own
    order = [c for c in CONDITIONS if c[0] == "fresh" or not c[2]]
    order += [("seeds", None, None)] + [c for c in CONDITIONS if c[2] and c[0] != "fresh"]
    for name, env, fresh in order:
        if name == "seeds":
            for seed in SEEDS:
                if str(seed) in done["seeds"] or (args.only and "seeds" not in args.only):
                    continue
                done["seeds"][str(seed)], done["seconds"][f"seed-{seed}"] = run(
                    f"seed {seed}", {}, shared, seed)
                save()
            continue
        if name in done["conditions"] or (args.only and name not in args.only):
            continue
        cache = str(root / name) if fresh and name != "fresh" else shared
        done["conditions"][name], done["seconds"][name] = run(name, env, cache)
        save()
    Path(args.summary).write_text(json.dumps(summarise(done), indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
