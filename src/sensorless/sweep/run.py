"""Running a study: members in chunks with `simulate_batch`, locally or on a Dask cluster.

Local (the default): one chunk after the other in this process, on all cores (numba
threads). `workers=N`: a local Dask cluster of N worker processes bound to 127.0.0.1;
`scheduler="tcp://HOST:PORT"`: an existing Dask distributed cluster. Either way each
finished chunk is stored at once (`store.Store.write`); members already stored with the
same scenario hash are skipped, so a killed sweep resumes where it stopped. A Dask worker
that dies mid-chunk has its chunk rescheduled on another worker by the scheduler.
"""

from __future__ import annotations

import math
import os
import sys
import time

from ..batch import simulate_batch
from ..errors import ConfigError
from .store import Store

MAX_CHUNK = 256


def run_chunk(scenarios, threads=None):
    """What a worker runs: one chunk's BatchMetrics (small: ~1 kB per member)."""
    return simulate_batch(scenarios, keep="metrics", threads=threads)


def _chunk_size(todo, parallel, chunk):
    if chunk is not None:
        if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
            raise ConfigError("--chunk", chunk, "allowed: a whole number >= 1")
        return chunk
    # a few chunks per worker and per progress step; at most MAX_CHUNK members in memory
    return max(1, min(MAX_CHUNK, math.ceil(todo / (8 * parallel))))


def _progress(total, quiet):
    try:
        from tqdm import tqdm
    except ImportError:
        raise ConfigError("sweep", "tqdm", "progress needs tqdm: pip install 'sensorless[sweep]'") from None
    return tqdm(total=total, unit="member", disable=quiet, file=sys.stderr, dynamic_ncols=True,
                smoothing=0.1)


def _dask():
    try:
        import distributed
    except ImportError:
        raise ConfigError("--workers/--scheduler", "dask",
                          "a Dask cluster needs dask.distributed: pip install 'sensorless[dask]'") from None
    return distributed


def local_cluster(workers):
    """A local Dask cluster of `workers` processes, one thread each, on 127.0.0.1 only."""
    distributed = _dask()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError("--workers", workers, "allowed: a whole number >= 1")
    # numba threads per worker (simulate_batch's threads=): the cores shared out
    threads = max(1, (os.cpu_count() or 1) // workers)
    cluster = distributed.LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
        dashboard_address="127.0.0.1:0", silence_logs=40, death_timeout=10)
    return cluster, threads


def sweep(study, out, *, workers=None, scheduler=None, client=None, chunk=None, quiet=False):
    """Run every member of a study not yet stored in its output folder.

    Members run in chunks through ``simulate_batch``; each finished chunk is one Parquet
    file in ``OUT/results/``, so a rerun skips what is stored. Give at most one of
    `workers`, `scheduler` and `client`; none runs locally on all cores.

    Parameters
    ----------
    study : Study
        From `load_study`.
    out : str or path-like
        The output folder.
    workers : int, optional
        Run on a local Dask cluster of this many worker processes (127.0.0.1 only).
    scheduler : str, optional
        Run on an existing Dask cluster, ``"tcp://HOST:PORT"``.
    client : distributed.Client, optional
        Run through this Dask client.
    chunk : int, optional
        Members per chunk (default: sized to the members and workers).
    quiet : bool, optional
        No progress bar on stderr (default False).

    Returns
    -------
    dict
        ``members``, ``ran``, ``skipped``, ``chunks`` and ``elapsed_s`` (s).

    Raises
    ------
    ConfigError
        Both `workers` and `scheduler` given, or Dask missing.
    """
    if workers is not None and scheduler is not None:
        raise ConfigError("--workers", workers, "give either --workers or --scheduler, not both")
    store = Store(out).open(study)
    done = store.stored_hashes()
    todo = [i for i, h in enumerate(study.hashes) if h not in done]
    start = time.perf_counter()
    stats = {"members": len(study.points), "skipped": len(study.points) - len(todo),
             "ran": 0, "chunks": 0}
    distributed_run = workers is not None or scheduler is not None or client is not None
    if not todo:
        stats["elapsed_s"] = 0.0
        return stats
    bar = _progress(len(todo), quiet)
    try:
        if not distributed_run:
            size = _chunk_size(len(todo), 1, chunk)
            for s in range(0, len(todo), size):
                members = todo[s:s + size]
                batch = run_chunk([study.scenarios[m] for m in members])
                store.write(study, members, batch)
                stats["ran"] += len(members)
                stats["chunks"] += 1
                bar.update(len(members))
        else:
            _on_dask(study, store, todo, stats, bar, workers, scheduler, client, chunk)
    finally:
        bar.close()
    stats["elapsed_s"] = time.perf_counter() - start
    return stats


def _on_dask(study, store, todo, stats, bar, workers, scheduler, client, chunk):
    distributed = _dask()
    cluster, own_client, threads = None, None, None
    try:
        if client is None:
            if scheduler is not None:
                if not isinstance(scheduler, str) or not scheduler.startswith(("tcp://", "tls://")):
                    raise ConfigError("--scheduler", scheduler, "allowed: an address such as tcp://HOST:8786")
                try:
                    own_client = distributed.Client(scheduler, timeout="10s")
                except (OSError, TimeoutError) as exc:
                    raise ConfigError("--scheduler", scheduler,
                                      f"cannot connect ({exc.__class__.__name__})") from None
            else:
                cluster, threads = local_cluster(workers)
                own_client = distributed.Client(cluster)
            client = own_client
        parallel = max(1, len(client.nthreads()) or (workers or 1))
        size = _chunk_size(len(todo), parallel, chunk)
        groups = [todo[s:s + size] for s in range(0, len(todo), size)]
        futures = {}
        for members in groups:
            # retries: a chunk whose task fails is run again; a chunk whose worker dies is
            # rescheduled by the scheduler on another worker (distributed's allowed-failures)
            future = client.submit(run_chunk, [study.scenarios[m] for m in members], threads,
                                   pure=False, retries=2)
            futures[future] = members
        for future in distributed.as_completed(futures):
            members = futures.pop(future)
            store.write(study, members, future.result())
            future.release()
            stats["ran"] += len(members)
            stats["chunks"] += 1
            bar.update(len(members))
    finally:
        if own_client is not None:
            own_client.close()
        if cluster is not None:
            cluster.close()


__all__ = ["local_cluster", "run_chunk", "sweep"]
