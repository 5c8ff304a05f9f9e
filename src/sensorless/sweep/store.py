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
        if row["complete"]:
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
    """DIR/study.json (what the folder holds) and DIR/results/chunk-*.parquet."""

    def __init__(self, directory):
        self.directory = Path(directory)
        self.results = self.directory / "results"

    def open(self, study):
        """Create the folder (or check that it holds this study) and drop stale temporaries."""
        manifest = self.directory / MANIFEST
        signature = study.signature()
        if manifest.exists():
            try:
                stored = json.loads(manifest.read_text(encoding="utf-8"))["signature"]
            except (OSError, ValueError, KeyError):
                stored = None
            if stored != json.loads(json.dumps(signature)):
                raise ConfigError("--out", str(self.directory),
                                  "holds the results of another study (base, axes, fixed "
                                  "settings or kept metrics differ); use a new folder")
        self.results.mkdir(parents=True, exist_ok=True)
        for stale in self.results.glob(".chunk-*"):
            stale.unlink(missing_ok=True)
        if not manifest.exists():
            write_text(manifest, json.dumps(
                {"signature": signature, "name": study.name, "description": study.description,
                 "axes": [{"setting": a.setting, "kind": a.kind, "random": a.random}
                          for a in study.axes],
                 "members": len(study.points)}, indent=2))
        return self

    def stored_hashes(self) -> set[str]:
        """Hashes of the members in finished chunks."""
        pa = _need_pyarrow()
        import pyarrow.parquet as pq

        done = set()
        for path in sorted(self.results.glob("chunk-*.parquet")):
            done.update(pq.read_table(path, columns=["hash"]).column("hash").to_pylist())
        del pa
        return done

    def write(self, study, members, batch) -> Path:
        """Write one finished chunk atomically; return its path."""
        pa = _need_pyarrow()
        import pyarrow.parquet as pq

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
        return final


def read(directory):
    """Every finished chunk of a sweep's output folder as one pandas DataFrame.

    Parameters
    ----------
    directory : str or path-like
        The sweep's output folder (the ``out`` of `sweep`).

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
        import pandas as pd
    except ImportError:
        raise ConfigError("sweep", "pandas", "reading results needs pandas: pip install 'sensorless[sweep]'") from None
    results = Path(directory) / "results"
    if not any(results.glob("chunk-*.parquet")):
        raise ConfigError("DIR", str(directory), "holds no finished chunk (results/chunk-*.parquet)")
    frame = pd.read_parquet(results)
    return frame.sort_values("member", kind="stable").reset_index(drop=True)


def ceil_div(a, b):
    return int(math.ceil(a / b))


__all__ = ["MANIFEST", "Store", "read", "rows", "schema"]
