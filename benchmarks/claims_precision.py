"""How reproducible is every figure of the generated claims block (sensorless.claims)?

    python benchmarks/claims_precision.py [--out benchmarks/claims_precision.json]

Runs `claims.measure()` in fresh processes under conditions that change the machine code or
the order of floating-point operations but not the model: a fresh and a warm numba cache,
NUMBA_OPT=0..3 (each in its own fresh cache: numba's cache key does not include the
optimisation level), numba compiled for a generic x86-64 CPU (another host's code),
NUMBA_NUM_THREADS=1 and 2, numpy/BLAS with 1 and 2 threads, OpenBLAS's Haswell kernels and
numpy without its AVX-512 paths (another host's libraries), and the realistic-sensing rows
over several noise seeds. For every figure it writes the spread (max - min) over the
conditions and over the seeds; `claims.render` prints each figure at a precision whose half
unit is above that spread, and tests/test_claims.py allows one unit of the last printed digit.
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

HERE = Path(__file__).resolve().parent
SEEDS = tuple(range(1, 9))


def child(out, seed):
    """Measure in this process and write {figure key: value} to `out`."""
    from sensorless import claims, compare

    if seed is not None:  # the realistic rows only, with another noise seed
        original = compare.sensing_for

        def reseeded(base, condition):
            s = original(base, condition)
            return dataclasses.replace(s, seed=seed) if condition == "paper-realistic" else s

        compare.sensing_for = reseeded
    measured = claims.measure(sensing=("paper-realistic",) if seed is not None else None)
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
]


def run(name, env, cache, seed=None):
    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as f:
        out = f.name
    full = {**os.environ, **env, "NUMBA_CACHE_DIR": cache}
    cmd = [sys.executable, __file__, "--child", out] + ([] if seed is None else ["--seed", str(seed)])
    start = time.perf_counter()
    ran = subprocess.run(cmd, env=full, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if ran.returncode:
        raise SystemExit(f"{name}: {ran.stderr}")
    values = json.loads(Path(out).read_text())
    os.unlink(out)
    print(f"{name}: {seconds:.0f} s", flush=True)
    return values, seconds


def main(argv=None):
    parser = argparse.ArgumentParser()
    parser.add_argument("--child")
    parser.add_argument("--seed", type=int)
    parser.add_argument("--out", default=str(HERE / "claims_precision.json"))
    parser.add_argument("--only", nargs="*", help="condition names, 'seeds' (default: all)")
    parser.add_argument("--root", help="folder of the caches (default: a new temporary one)")
    args = parser.parse_args(argv)
    if args.child:
        child(args.child, args.seed)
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

    # the warm conditions first (on the shared cache, compiled by the first run), then the
    # seeds, then each fresh condition in a cache of its own
    order = [("warm", {}, False)] + [c for c in CONDITIONS if not c[2] and c[0] != "warm"]
    order += [("seeds", None, None)] + [c for c in CONDITIONS if c[2]]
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
        cache = str(root / name) if fresh else shared
        done["conditions"][name], done["seconds"][name] = run(name, env, cache)
        save()
    return 0


if __name__ == "__main__":
    sys.exit(main())
