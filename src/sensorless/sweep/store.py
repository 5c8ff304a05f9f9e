"""Parquet storage of a sweep: one file per finished chunk under DIR/results/.

Each chunk is written to a hidden temporary file in the same folder (pyarrow's dataset
reader skips names starting with '.') and renamed into place once complete and flushed,
so a reader sees whole chunks or nothing, whatever moment the writer is killed at.
`pandas.read_parquet(DIR / "results")` reads every finished chunk as one table.
"""

from __future__ import annotations

import json
import math
import os
import uuid
from pathlib import Path

import numpy as np

from ..atomic import write_text
from ..errors import ConfigError
from ..metrics import SPEC_WINDOWS
from .study import metric_columns, window_label

MANIFEST = "study.json"
LOCK = ".sweep.lock"  # the writer's lock (hidden: pyarrow's dataset reader skips it too)
STATUS_COLUMNS = ("member", "hash", "status", "t_end_s", "diverged_at_s", "divergence")


def _need_pyarrow():
    try:
        import pyarrow
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        raise ConfigError("sweep", "pyarrow", "Parquet storage needs pyarrow: pip install 'sensorless[sweep]'") from None
    return pyarrow


def _axis_type(pa, values):
    if all(isinstance(v, bool) for v in values):
        return pa.bool_()
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return pa.int64()
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return pa.float64()
    if all(isinstance(v, str) for v in values):
        return pa.string()
    return pa.string()  # lists and mixtures: their TOML text


def schema(study):
    """The one Arrow schema of every chunk of this study (so the chunks read as one table)."""
    cached = getattr(study, "_schema", None)
    if cached is not None:
        return cached
    pa = _need_pyarrow()
    fields = [pa.field(a.setting, _axis_type(pa, [p[i] for p in study.points]))
              for i, a in enumerate(study.axes)]
    fields += [pa.field("member", pa.int64()), pa.field("hash", pa.string()),
               pa.field("status", pa.string()), pa.field("t_end_s", pa.float64()),
               pa.field("diverged_at_s", pa.float64()), pa.field("divergence", pa.string())]
    fields += [pa.field(c, pa.float64()) for c in metric_columns(study.keep)]
    study._schema = pa.schema(fields, metadata={"sensorless.study": json.dumps(study.signature())})
    return study._schema


def rows(study, members, batch) -> dict:
    """Columns of one chunk: members (indices into the study) and their BatchMetrics."""
    columns = {}
    sch = schema(study)
    for i, a in enumerate(study.axes):
        values = [study.points[m][i] for m in members]
        if sch.field(a.setting).type == "string" and not all(isinstance(v, str) for v in values):
            values = [json.dumps(v) for v in values]
        columns[a.setting] = values
    n = len(members)
    status, t_end, diverged_at, divergence = [], np.empty(n), np.full(n, np.nan), []
    metrics = {c: np.full(n, np.nan) for c in metric_columns(study.keep)}
    labels = {tuple(w): window_label(w) for w in SPEC_WINDOWS}
    for j in range(n):
        row = batch[j]
        t_end[j] = row["t_end"]
        fault = row.get("fault")  # the safety supervisor's trip (`supervisor`), if any
        if row["complete"] and fault:
            status.append("tripped")
            divergence.append(fault)
        elif row["complete"]:
            status.append("ok")
            divergence.append("")
        else:
            status.append("diverged")
            diverged_at[j] = row["t_end"]
            divergence.append(row["status"].split(": ", 1)[-1])
        for window_row, label in [*((w, labels[tuple(w["window"])]) for w in row["windows"]),
                                  (row["run"], "run")]:
            for name in study.keep:
                value = window_row.get(name)
                if value is not None:
                    metrics[f"{name}@{label}"][j] = value
    columns.update(member=list(members), hash=[study.hashes[m] for m in members], status=status,
                   t_end_s=t_end, diverged_at_s=diverged_at, divergence=divergence)
    columns.update(metrics)
    return columns


class Store:
    """DIR/study.json (what the folder holds) and DIR/results/chunk-*.parquet.

    One writer at a time: `open` takes an exclusive OS lock on DIR/.sweep.lock (fcntl,
    released by the kernel when the process ends, however it ends) and a second writer
    is refused in one line; `close` releases it. A member is identified by its index in
    the study *and* the hash of its resolved scenario: a stored row counts for member i
    only if it has i's index and i's hash, so members whose scenarios repeat (a random
    seed drawn twice) are each stored and resumed, and a changed axis value reruns the
    member. A chunk that cannot be read as this study's table (garbage, truncated,
    empty, another schema) is moved to DIR/damaged/ (never deleted) and its members
    run again; `damaged` lists what was moved, for the caller to name.
    """

    def __init__(self, directory):
        self.directory = Path(directory)
        self.results = self.directory / "results"
        self.damaged: list[tuple[str, str, str]] = []  # (name, reason, moved to) by open
        self._lock = None

    def open(self, study):
        """Create the folder, take the writer's lock, check that it holds this study, set
        damaged chunks aside and drop the temporaries a killed writer left."""
        self.results.mkdir(parents=True, exist_ok=True)
        self._take_lock()
        try:
            self._check_manifest(study)
            # only the lock holder writes, so every temporary here is a dead writer's
            for stale in self.results.glob(".chunk-*"):
                stale.unlink(missing_ok=True)
            valid, damaged = scan(self.directory, study)
            for path, why in damaged:
                self.damaged.append((path.name, why, set_aside(self.directory, path)))
            self._valid = valid
        except BaseException:
            self.close()
            raise
        return self

    def _check_manifest(self, study):
        manifest = self.directory / MANIFEST
        signature = study.signature()
        if manifest.exists():
            try:
                stored = json.loads(manifest.read_text(encoding="utf-8"))["signature"]
            except (OSError, ValueError, KeyError, TypeError):
                stored = None
            if stored != json.loads(json.dumps(signature)):
                raise ConfigError("--out", str(self.directory),
                                  "holds the results of another study (base, axes, fixed "
                                  "settings or kept metrics differ); use a new folder")
            return
        write_text(manifest, json.dumps(
            {"signature": signature, "name": study.name, "description": study.description,
             "axes": [{"setting": a.setting, "kind": a.kind, "random": a.random}
                      for a in study.axes],
             "keep": list(study.keep), "members": len(study.points)}, indent=2))

    def _take_lock(self):
        import fcntl

        fd = os.open(self.directory / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
            except OSError:
                holder = ""
            os.close(fd)
            raise ConfigError("--out", str(self.directory),
                              f"is being written by another sweep"
                              f"{f' (pid {holder})' if holder.isdigit() else ''}; wait for "
                              "it to end or choose another folder") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        self._lock = fd

    def close(self):
        """Release the writer's lock (the lock file stays: removing it would race)."""
        if self._lock is not None:
            try:
                os.ftruncate(self._lock, 0)
            except OSError:
                pass
            os.close(self._lock)  # closing the descriptor releases the flock
            self._lock = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def stored_members(self, study) -> set[int]:
        """Indices of the study's members stored in finished chunks with their own hash."""
        import pyarrow.parquet as pq

        done = set()
        hashes = study.hashes
        for path in self._valid:
            table = pq.read_table(path, columns=["member", "hash"])
            for member, digest in zip(table.column("member").to_pylist(),
                                      table.column("hash").to_pylist()):
                if 0 <= member < len(hashes) and hashes[member] == digest:
                    done.add(member)
        return done

    def write(self, study, members, batch) -> Path:
        """Write one finished chunk atomically; return its path."""
        pa = _need_pyarrow()
        import pyarrow.parquet as pq

        if self._lock is None:
            raise RuntimeError("Store.write before Store.open (the writer's lock)")
        table = pa.table(rows(study, members, batch), schema=schema(study))
        name = f"chunk-{members[0]:07d}-{uuid.uuid4().hex[:8]}.parquet"
        final, tmp = self.results / name, self.results / f".{name}.tmp"
        try:
            with open(tmp, "wb") as fh:
                pq.write_table(table, fh)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, final)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        self._valid.append(final)
        return final


REQUIRED = {"member": "int64", "hash": "string", "status": "string"}


def scan(directory, study=None):
    """(readable chunks, [(damaged chunk, reason)]) of DIR/results. A chunk is damaged if
    Parquet cannot read all of it (garbage, truncated, empty), or if its schema is not
    this study's (`study` given) or lacks the columns of a sweep or the study.json's
    signature (`study` None: a reader such as `report`)."""
    _need_pyarrow()
    import pyarrow as pa
    import pyarrow.parquet as pq

    results = Path(directory) / "results"
    expected = schema(study) if study is not None else None
    signature = None
    if study is None:
        try:
            signature = json.loads((Path(directory) / MANIFEST).read_text(encoding="utf-8"))["signature"]
        except (OSError, ValueError, KeyError, TypeError):
            signature = None
    valid, damaged = [], []
    for path in sorted(results.glob("chunk-*.parquet")):
        try:
            table = pq.read_table(path)
        except (pa.ArrowException, OSError, ValueError) as exc:
            damaged.append((path, f"{exc.__class__.__name__}: {str(exc).splitlines()[0][:120]}"
                            if str(exc) else exc.__class__.__name__))
            continue
        why = _foreign(table.schema, expected, signature)
        if why:
            damaged.append((path, why))
        else:
            valid.append(path)
    return valid, damaged


def _foreign(found, expected, signature) -> str:
    """Why a readable chunk is not one of this sweep's ('' if it is)."""
    if expected is not None:
        if not found.equals(expected, check_metadata=False):
            return "its columns are not this study's"
        return ""
    for name, kind in REQUIRED.items():
        if found.get_field_index(name) < 0 or str(found.field(name).type) != kind:
            return f"no {kind} column {name!r}: not a chunk of a sweep"
    if signature is not None:
        meta = (found.metadata or {}).get(b"sensorless.study")
        try:
            same = meta is not None and json.loads(meta) == signature
        except ValueError:
            same = False
        if not same:
            return "written for another study than study.json's"
    return ""


def set_aside(directory, path) -> str:
    """Move a damaged chunk to DIR/damaged/ (a new name if one is there); its new path,
    relative to DIR."""
    target_dir = Path(directory) / "damaged"
    target_dir.mkdir(exist_ok=True)
    target = target_dir / path.name
    k = 1
    while target.exists():
        target = target_dir / f"{path.stem}.{k}{path.suffix}"
        k += 1
    os.replace(path, target)
    return str(target.relative_to(directory))


def read(directory, study=None):
    """Every finished, readable chunk of a sweep's output folder as one pandas DataFrame.

    Damaged chunks are left out (`scan` names them). A row repeated in two chunks (same
    member and hash) is kept once.

    Parameters
    ----------
    directory : str or path-like
        The sweep's output folder (the ``out`` of `sweep`).
    study : Study, optional
        Keep only the rows of this study's members (index and hash both match).

    Returns
    -------
    pandas.DataFrame
        One row per member, sorted by member: a column per axis (its dotted setting),
        ``member``, ``hash``, ``status`` and ``METRIC@WINDOW`` per kept metric.

    Raises
    ------
    ConfigError
        pandas is missing, or the folder holds no finished chunk.
    """
    try:
        import pandas as pd  # noqa: F401
    except ImportError:
        raise ConfigError("sweep", "pandas", "reading results needs pandas: pip install 'sensorless[sweep]'") from None
    import pyarrow as pa
    import pyarrow.parquet as pq

    valid, _ = scan(directory, study)
    if not valid:
        raise ConfigError("DIR", str(directory), "holds no finished, readable chunk "
                                                 "(results/chunk-*.parquet)")
    tables = [pq.read_table(path) for path in valid]
    frame = pa.concat_tables(tables, promote_options="permissive").to_pandas()
    frame = frame.drop_duplicates(subset=["member", "hash"], keep="first")
    if study is not None:
        hashes = study.hashes
        mine = [0 <= m < len(hashes) and hashes[m] == h
                for m, h in zip(frame["member"], frame["hash"])]
        frame = frame[mine]
    return frame.sort_values("member", kind="stable").reset_index(drop=True)


def ceil_div(a, b):
    return int(math.ceil(a / b))


__all__ = ["LOCK", "MANIFEST", "Store", "read", "rows", "scan", "schema", "set_aside"]
