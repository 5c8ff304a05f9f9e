"""Running a study: members in chunks with `simulate_batch`, locally or on a Dask cluster.

Local (the default): one chunk after the other in this process, on all cores (numba
threads). `workers=N`: a local Dask cluster of N worker processes bound to 127.0.0.1;
`scheduler="tcp://HOST:PORT"`: an existing Dask distributed cluster. Either way each
finished chunk is stored at once (`store.Store.write`); members already stored with
their index and scenario hash are skipped, so a killed sweep resumes where it stopped
(members whose scenarios repeat included). A Dask worker that dies mid-chunk has its
chunk rescheduled on another worker by the scheduler. The options are checked first
(`check_options`), a scheduler is probed before Dask connects (`probe_scheduler`), and
every wait on Dask is bounded by `timeout` seconds.
"""

from __future__ import annotations

import math
import os
import sys
import time

from ..batch import simulate_batch
from ..errors import ConfigError
from .store import Store

MAX_CHUNK = 256  # the default chunk's upper bound (members held in memory at once)
MAX_CHUNK_OPTION = 100_000  # --chunk's upper bound (~1 kB of metrics per member)
TIMEOUT_S = 30.0  # default of --timeout: Dask start-up, connection and handshake
MAX_TIMEOUT_S = 3600.0
MAX_HANDSHAKE_BYTES = 1 << 20  # a scheduler's first message is ~300 bytes


def run_chunk(scenarios, threads=None):
    """What a worker runs: one chunk's BatchMetrics (small: ~1 kB per member)."""
    return simulate_batch(scenarios, keep="metrics", threads=threads)


def max_workers() -> int:
    """--workers' upper bound: the cores this process may use (each worker is a process
    of its own, ~250 MB once it has compiled the loop)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def check_options(workers=None, scheduler=None, chunk=None, timeout=TIMEOUT_S):
    """Refuse bad run options in one line each, before a study is read or a folder made."""
    if workers is not None and scheduler is not None:
        raise ConfigError("--workers", workers, "give either --workers or --scheduler, not both")
    if workers is not None:
        limit = max_workers()
        if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= limit:
            raise ConfigError("--workers", workers, f"allowed: a whole number from 1 to {limit} "
                                                    "(the cores available here)")
    if scheduler is not None:
        parse_scheduler(scheduler)
    if chunk is not None:
        if isinstance(chunk, bool) or not isinstance(chunk, int) or not 1 <= chunk <= MAX_CHUNK_OPTION:
            raise ConfigError("--chunk", chunk, f"allowed: a whole number from 1 to {MAX_CHUNK_OPTION}")
    if (isinstance(timeout, bool) or not isinstance(timeout, (int, float))
            or not 0 < timeout <= MAX_TIMEOUT_S):
        raise ConfigError("--timeout", timeout, f"allowed: seconds, more than 0 and at most {MAX_TIMEOUT_S:g}")


def parse_scheduler(address):
    """(scheme, host, port) of 'tcp://HOST:PORT' (or tls://); ConfigError otherwise."""
    from urllib.parse import urlsplit

    allowed = "allowed: an address such as tcp://HOST:8786 (scheme, host and port)"
    if not isinstance(address, str) or len(address) > 300:
        raise ConfigError("--scheduler", address, allowed)
    try:
        parts = urlsplit(address)
        port = parts.port
    except ValueError:
        raise ConfigError("--scheduler", address, allowed + "; the port is not a number "
                                                            "from 0 to 65535") from None
    if parts.scheme not in ("tcp", "tls") or not parts.hostname:
        raise ConfigError("--scheduler", address, allowed)
    if port is None or port == 0:
        raise ConfigError("--scheduler", address, allowed + "; the port is missing")
    if parts.path not in ("", "/") or parts.query or parts.fragment or parts.username:
        raise ConfigError("--scheduler", address, allowed)
    return parts.scheme, parts.hostname, port


def probe_scheduler(address, timeout=TIMEOUT_S, max_bytes=MAX_HANDSHAKE_BYTES):
    """Check, within `timeout` seconds, that `address` answers as a Dask scheduler does:
    on a new connection it sends its handshake first, framed by an 8-byte length
    (distributed.comm.tcp). A listener that never answers, closes, or announces a frame
    larger than `max_bytes` (garbage read as a length: Dask would try to allocate it) is
    refused in one line before Dask connects. tls:// is not probed (TLS talks first)."""
    import socket
    import struct

    scheme, host, port = parse_scheduler(address)
    if scheme != "tcp":
        return
    deadline = time.monotonic() + timeout

    def refuse(why):
        raise ConfigError("--scheduler", address, why)

    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except TimeoutError:
        refuse(f"no connection within {timeout:g} s (--timeout)")
    except OSError as exc:
        refuse(f"cannot connect ({exc.strerror or exc.__class__.__name__})")
    with sock:
        head = b""
        while len(head) < 8:
            left = deadline - time.monotonic()
            if left <= 0:
                refuse(f"connected, but no answer within {timeout:g} s (--timeout): not a "
                       "Dask scheduler?")
            sock.settimeout(left)
            try:
                data = sock.recv(8 - len(head))
            except TimeoutError:
                continue
            except OSError as exc:
                refuse(f"the connection failed ({exc.strerror or exc.__class__.__name__})")
            if not data:
                refuse("connected, but the other end closed the connection: not a Dask scheduler?")
            head += data
    (length,) = struct.unpack("<Q", head)
    if not 0 < length <= max_bytes:
        refuse(f"its first message announces {length} bytes (a Dask scheduler's handshake is "
               f"< {max_bytes} bytes): not a Dask scheduler")


def _chunk_size(todo, parallel, chunk):
    if chunk is not None:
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


def local_cluster(workers, timeout=TIMEOUT_S, attempts=2):
    """A local Dask cluster of `workers` processes, one thread each, on 127.0.0.1 only.

    Start-up is bounded by `timeout` seconds per attempt (worker start, connection,
    death_timeout); a start that fails (a busy host: workers not up in time) is tried
    again once, then refused in one line."""
    import logging

    distributed = _dask()
    check_options(workers=workers, timeout=timeout)
    # numba threads per worker (simulate_batch's threads=): the cores shared out
    threads = max(1, max_workers() // workers)
    last = None
    for _ in range(attempts):
        cluster = None
        try:
            with _dask_timeouts(timeout):
                cluster = distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                    dashboard_address="127.0.0.1:0", silence_logs=logging.CRITICAL,
                    death_timeout=timeout)
            return cluster, threads
        except Exception as exc:  # distributed raises AssertionError/TimeoutError/OSError here
            last = exc
            if cluster is not None:
                cluster.close()
    raise ConfigError("--workers", workers, f"the local Dask cluster did not start in {attempts} "
                      f"attempts of {timeout:g} s ({last.__class__.__name__}); the host may be "
                      "busy: raise --timeout, give fewer --workers, or run without them")


def _dask_timeouts(timeout):
    import dask

    seconds = f"{timeout:g}s"
    return dask.config.set({"distributed.comm.timeouts.connect": seconds,
                            "distributed.comm.timeouts.tcp": seconds,
                            "distributed.deploy.lost-worker-timeout": seconds})


def sweep(study, out, *, workers=None, scheduler=None, client=None, chunk=None, quiet=False,
          timeout=TIMEOUT_S):
    """Run every member of a study not yet stored in its output folder.

    Members run in chunks through ``simulate_batch``; each finished chunk is one Parquet
    file in ``OUT/results/``, so a rerun skips the members stored with the same index and
    scenario hash (members whose scenarios repeat are each kept). One sweep at a time
    writes into a folder (a lock); a damaged chunk is moved to ``OUT/damaged/`` and its
    members run again. Give at most one of `workers`, `scheduler` and `client`; none runs
    locally on all cores.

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
    timeout : float, optional
        Seconds allowed for Dask's start-up, connection and the scheduler's first answer
        (default ``TIMEOUT_S``, 30 s).

    Returns
    -------
    dict
        ``members``, ``ran``, ``skipped`` (stored before), ``chunks``, ``elapsed_s`` (s) and
        ``damaged``, a list of (chunk, reason, where it was moved); ``members == skipped +
        ran``.

    Raises
    ------
    ConfigError
        Bad options (both `workers` and `scheduler`, a bad address, a bound exceeded), Dask
        missing, a cluster that did not start or a scheduler that did not answer in time,
        or a folder another sweep is writing.
    """
    import shutil

    check_options(workers, scheduler, chunk, timeout)
    if scheduler is not None:
        _dask()
        probe_scheduler(scheduler, timeout)
    created = not os.path.lexists(out)
    store = Store(out).open(study)
    wrote = False
    try:
        done = store.stored_members(study)
        todo = [i for i in range(len(study.points)) if i not in done]
        start = time.perf_counter()
        stats = {"members": len(study.points), "skipped": len(study.points) - len(todo),
                 "ran": 0, "chunks": 0, "damaged": list(store.damaged)}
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
                    wrote = True
                    stats["ran"] += len(members)
                    stats["chunks"] += 1
                    bar.update(len(members))
            else:
                def written():
                    nonlocal wrote
                    wrote = True
                _on_dask(study, store, todo, stats, bar, workers, scheduler, client, chunk,
                         timeout, written)
        finally:
            bar.close()
        stats["elapsed_s"] = time.perf_counter() - start
        return stats
    except BaseException:
        store.close()
        if created and not wrote:  # nothing stored: leave no folder that looks started
            shutil.rmtree(out, ignore_errors=True)
        raise
    finally:
        store.close()


def _on_dask(study, store, todo, stats, bar, workers, scheduler, client, chunk, timeout, written):
    distributed = _dask()
    cluster, own_client, threads = None, None, None
    try:
        if client is None:
            if scheduler is not None:
                try:
                    with _dask_timeouts(timeout):
                        own_client = distributed.Client(scheduler, timeout=f"{timeout:g}s")
                except (OSError, TimeoutError) as exc:
                    raise ConfigError("--scheduler", scheduler,
                                      f"cannot connect ({exc.__class__.__name__})") from None
            else:
                cluster, threads = local_cluster(workers, timeout)
                own_client = distributed.Client(cluster, timeout=f"{timeout:g}s")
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
            written()
            future.release()
            stats["ran"] += len(members)
            stats["chunks"] += 1
            bar.update(len(members))
    finally:
        if own_client is not None:
            own_client.close()
        if cluster is not None:
            cluster.close()


__all__ = ["check_options", "local_cluster", "max_workers", "parse_scheduler",
           "probe_scheduler", "run_chunk", "sweep"]
