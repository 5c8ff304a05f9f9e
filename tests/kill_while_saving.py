"""Kill a process that saves run folders in a loop, at random moments, and check what a
reader finds each time (run by tests/test_hardening.py in a fresh process; prints JSON).

    python kill_while_saving.py FOLDER KILLS SEED

Each save writes version v: every array filled with v (times from v on), v + 5 samples, scenario name "vV",
provenance {"v": v}; odd versions are partial runs. The writer is a forked child (so the
package is imported once) that reports each completed save through a pipe; the parent
waits for 0-2 of them and SIGKILLs it a random time (up to 1.5 saves) later, then checks
FOLDER: absent only before the first save finished; otherwise Result.load must succeed and
every file must belong to the same version (arrays, CSV, run.json, scenario.toml, PARTIAL
exactly for partial runs). Half of the rounds force the two-rename fallback of
outdir._swap_in (no RENAME_EXCHANGE); then the folder may be briefly missing, with the
earlier run parked where the next write puts it back, and Result.load must say so.
"""

from __future__ import annotations

import json
import os
import random
import signal
import sys
import time
from pathlib import Path

import numpy as np

from sensorless import outdir
from sensorless.config import Scenario
from sensorless.errors import ConfigError
from sensorless.loop import N_STATS
from sensorless.metrics import SPEC_WINDOWS
from sensorless.results import ARRAYS, PARTIAL, Result

SHAPES = {"q": 3, "qd": 3, "qd_hat": 3, "tau": 3, "p_hat": 15, "q_des": 3, "tau_applied": 3}


def times(v: int, n: int) -> np.ndarray:
    return v + 1e-3 * np.arange(n)


def make(v: int) -> Result:
    n = 5 + v % 50
    arrays = {name: np.full((n, SHAPES[name]) if name in SHAPES else (n,), float(v))
              for name in ARRAYS if name != "streamed"}
    # a well-formed run (Result.load checks shapes, types and the time axis): times
    # v, v + 1 ms, ..., saturated joints as integers, the loop's streamed table
    arrays["t"] = times(v, n)
    arrays["saturated"] = np.full(n, v, dtype=np.int64)
    arrays["streamed"] = np.full((len(SPEC_WINDOWS) + 1, N_STATS), float(v))
    complete = v % 2 == 0
    return Result(**arrays, scenario=Scenario(name=f"v{v}", description=f"version {v}"),
                  provenance={"v": v}, complete=complete,
                  status="complete" if complete else f"diverged at t = {v} s")


def writer(folder: Path, start: int, fallback: bool, progress: int) -> None:
    if fallback:
        outdir._exchange = lambda a, b: False
    v = start
    while True:
        make(v).save(folder)
        os.write(progress, b".")  # one byte per completed save
        v += 1


def check(folder: Path) -> int | None:
    """The version the folder holds, after checking every file agrees; None if absent."""
    try:
        result = Result.load(folder)
    except ConfigError as exc:
        if not folder.exists() and ("replacement was interrupted" in str(exc)
                                    or "no such folder" in str(exc)):
            return None
        raise
    v = result.provenance["v"]
    assert result.scenario.name == f"v{v}" and result.scenario.description == f"version {v}"
    for name in ARRAYS:
        if name != "t":
            assert np.all(getattr(result, name) == v), name
    assert np.array_equal(result.t, times(v, 5 + v % 50))
    assert result.complete == (v % 2 == 0)
    table = np.loadtxt(folder / "timeseries.csv", delimiter=",", skiprows=1, ndmin=2)
    assert table.shape[0] == 5 + v % 50 and np.array_equal(table[:, 0], result.t)
    meta = json.loads((folder / "run.json").read_text())
    assert meta["provenance"]["v"] == v and meta["complete"] == result.complete
    assert (folder / PARTIAL).exists() == (not result.complete)
    assert not (folder / outdir.INCOMPLETE).exists()
    return v


def main():
    folder, kills, seed = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    rng = random.Random(seed)
    outcomes = {"absent": 0, "versions": [], "leftovers_after_kill": 0, "parked": 0}
    warm = folder.parent / "warm-up"
    make(1).save(warm)  # lazy imports done once, before forking
    took = time.perf_counter()
    for v in range(3):
        make(v).save(warm)
    save_time = (time.perf_counter() - took) / 3  # kill delays scale with it (busy hosts)
    outdir.shutil.rmtree(warm)
    start = 0
    for i in range(kills):
        fallback = i % 2 == 1
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:
            try:
                os.close(read)
                writer(folder, start, fallback, write)
            finally:
                os._exit(1)
        os.close(write)
        # wait for 0-2 completed saves of this writer (a busy host slows it down), then
        # kill it at a random moment within about one save
        for _ in range(rng.choice((0, 1, 1, 2)) if i else 1):
            assert os.read(read, 1) == b".", "the writer died"
        time.sleep(rng.uniform(0.0, 1.5 * save_time))
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        os.close(read)
        leftovers = [p.name for p in folder.parent.iterdir() if p.name.startswith(f".{folder.name}.")]
        outcomes["leftovers_after_kill"] += bool(leftovers)
        v = check(folder)
        if v is None:
            if folder.exists() or any(".sensorless-old-" in name for name in leftovers):
                outcomes["parked"] += 1
            else:
                outcomes["absent"] += 1
                assert not outcomes["versions"], "a saved run vanished"
        else:
            outcomes["versions"].append(v)
        start = (max(outcomes["versions"]) if outcomes["versions"] else start) + 1000
    # the next write removes what the killed writers left, and restores a parked run first
    outdir.clean_leftovers(folder)
    if outcomes["versions"] or outcomes["parked"]:
        check(folder)
    make(start).save(folder)
    assert check(folder) == start
    outcomes["leftovers_at_end"] = [p.name for p in folder.parent.iterdir() if p.name != folder.name]
    print(json.dumps(outcomes))


if __name__ == "__main__":
    main()
