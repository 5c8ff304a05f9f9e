"""`sensorless export RUN_DIR --format mat|hdf5|h5`: a saved run for MATLAB/Octave or HDF5 tools.

Reads only what `Result.save` wrote (nothing is simulated).

.mat (MATLAB 5, scipy.io.savemat): one column vector per timeseries.csv column, with the
CSV's names (t, q1.., lam, ..., p_hat1.., q_des1.., tau_applied1..), plus

    p_hat       N x n_params matrix (the controller's parameter estimate)
    scenario    the resolved scenario as a nested struct (scenario.observer.omega0, ...)
    provenance  struct of run.json's provenance (versions, git revision, command line, ...)
    run         struct: complete (logical), status (char)
    units       struct: the unit of every variable above (units.lam = 'N')
    columns     cell array of the CSV column names, in order

.h5 (h5py, `pip install "sensorless[hdf5]"`): datasets /timeseries/<column> with a `unit`
attribute, /p_hat (unit attribute), the scenario as groups with attributes under /scenario,
and provenance, complete, status and scenario_toml as attributes of the file's root.

A RUN_DIR that holds no run itself but run folders (a `reproduce` folder) exports each of
them into its own folder.
"""

from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .atomic import _refuse_special, atomic_write
from .configio import to_dict
from .errors import ConfigError
from .results import UNITS, Result

FORMATS = {"mat": ".mat", "hdf5": ".h5"}
ALIASES = {"h5": "hdf5"}  # users type the file's extension
RUN_FILES = ("result.npz", "run.json", "scenario.toml")


def run_folders(directory) -> list[Path]:
    """The run folders in `directory`: itself if it holds a run, else its run subfolders."""
    directory = Path(directory)
    if not directory.is_dir():
        raise ConfigError("RUN_DIR", str(directory), "no such folder")
    if all((directory / f).is_file() for f in RUN_FILES):
        return [directory]
    runs = sorted(p for p in directory.iterdir()
                  if p.is_dir() and all((p / f).is_file() for f in RUN_FILES))
    if not runs:
        raise ConfigError("RUN_DIR", str(directory),
                          f"holds no saved run ({', '.join(RUN_FILES)}) and no folders of runs")
    return runs


def unit_of(column: str) -> str:
    """The unit of a CSV column, from its stem (q3 -> q -> rad)."""
    stem = column.rstrip("0123456789")
    return UNITS.get(column, UNITS.get(stem, ""))


def columns(result) -> dict:
    """CSV column name -> 1-D array, in the CSV's order (the values of timeseries.csv)."""
    table = result.csv_table()
    return {name: np.ascontiguousarray(table[:, i]) for i, name in enumerate(result.csv_columns())}


def _struct(value):
    """Nested dicts of plain values for savemat: tuples/lists -> float arrays, bool kept."""
    if isinstance(value, dict):
        return {k: _struct(v) for k, v in value.items() if v is not None}
    if isinstance(value, (list, tuple)):
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            return np.asarray(value, float)
        return np.array([str(v) for v in value], dtype=object)
    return value


def mat_variables(result) -> dict:
    """The variables of the .mat file (see the module docstring)."""
    from .provenance import scenario_sha256
    from .configio import dumps_scenario

    cols = columns(result)
    provenance = {**result.provenance,
                  "scenario_sha256": scenario_sha256(dumps_scenario(result.scenario))}
    units = {name: unit_of(name) for name in cols}
    units["p_hat"] = UNITS["p_hat"]
    return {**cols,
            "p_hat": np.asarray(result.p_hat, float),
            "scenario": _struct(to_dict(result.scenario)),
            "provenance": _struct({k: (v if not isinstance(v, (dict, list)) else json.dumps(v))
                                   for k, v in provenance.items()}),
            "run": {"complete": bool(result.complete), "status": result.status},
            "units": units,
            "columns": np.array(list(cols), dtype=object)}


def write_mat(result, path) -> Path:
    from scipy.io import savemat

    path = Path(path)
    with atomic_write(path) as fh:
        savemat(fh, mat_variables(result), format="5", oned_as="column",
                do_compression=True, long_field_names=True)
    return path


def _attrs(group, mapping):
    for key, value in mapping.items():
        if value is None:
            continue
        if isinstance(value, dict):
            _attrs(group.require_group(key), value)
        elif isinstance(value, (list, tuple)):
            group.attrs[key] = np.asarray(value, float) if all(
                isinstance(v, (int, float)) for v in value) else json.dumps(value)
        else:
            group.attrs[key] = value


def write_hdf5(result, path) -> Path:
    try:
        import h5py
    except ImportError:
        raise ConfigError("--format", "hdf5", "needs h5py: pip install \"sensorless[hdf5]\"") from None
    from .configio import dumps_scenario
    from .provenance import scenario_sha256

    path = Path(path)
    _refuse_special(path)
    toml_text = dumps_scenario(result.scenario)
    provenance = {**result.provenance, "scenario_sha256": scenario_sha256(toml_text)}
    with _atomic_path(path) as tmp, h5py.File(tmp, "w") as h5:
        series = h5.create_group("timeseries")
        for name, values in columns(result).items():
            series.create_dataset(name, data=values).attrs["unit"] = unit_of(name)
        h5.create_dataset("p_hat", data=np.asarray(result.p_hat, float)).attrs["unit"] = UNITS["p_hat"]
        _attrs(h5.create_group("scenario"), to_dict(result.scenario))
        h5.attrs["complete"] = bool(result.complete)
        h5.attrs["status"] = result.status
        h5.attrs["scenario_toml"] = toml_text
        for key, value in provenance.items():
            h5.attrs[f"provenance.{key}"] = value if isinstance(value, (str, int, float, bool)) \
                else json.dumps(value)
    return path


@contextmanager
def _atomic_path(path):
    """A temporary path beside `path`, renamed over it when the block completes (for
    writers that open the file themselves, like h5py)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


WRITERS = {"mat": write_mat, "hdf5": write_hdf5}


def export(run_dir, fmt="mat", out=None) -> list[Path]:
    """Export every run of `run_dir` (see run_folders); `out` (a file) only for one run.
    `fmt`: a key of FORMATS or ALIASES (h5 is hdf5)."""
    fmt = ALIASES.get(fmt, fmt)
    if fmt not in FORMATS:
        raise ConfigError("--format", fmt, f"allowed: {', '.join((*FORMATS, *ALIASES))}")
    runs = run_folders(run_dir)
    if out is not None and len(runs) > 1:
        raise ConfigError("--out", str(out), f"{run_dir} holds {len(runs)} runs; --out names "
                                             "one file, so leave it out (each run gets its own)")
    if fmt == "hdf5":
        try:
            import h5py  # noqa: F401  (checked before anything is written)
        except ImportError:
            raise ConfigError("--format", fmt, "needs h5py: pip install \"sensorless[hdf5]\"") from None
    if out is not None:
        from .outdir import check_output_file

        check_output_file(out)
    paths = []
    for folder in runs:
        result = Result.load(folder)
        target = Path(out) if out is not None else folder / f"run{FORMATS[fmt]}"
        paths.append(WRITERS[fmt](result, target))
    return paths


def command(args) -> int:
    paths = export(args.run_dir, args.format, args.out)
    if getattr(args, "json", False):
        print(json.dumps({"command": "export", "files": [str(p) for p in paths]}))
    elif not getattr(args, "quiet", False):
        print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def register(sub, parser_class=None):
    """Add `export` to the CLI's subparsers; returns (name, handler)."""
    parser = sub.add_parser(
        "export", help="write a saved run as .mat (MATLAB/Octave) or .h5 (HDF5)",
        description="Export a saved run folder (from run, reproduce) without simulating: "
                    ".mat (MATLAB 5: one variable per CSV column, p_hat, the scenario and "
                    "provenance as structs, units) or .h5 (HDF5, with units and provenance "
                    "as attributes; needs h5py).")
    parser.add_argument("run_dir", metavar="RUN_DIR", help="folder written by run or reproduce")
    parser.add_argument("--format", choices=(*FORMATS, *ALIASES), default="mat",
                        help="mat (default), or hdf5 (h5 is the same format); the CSV is "
                             "RUN_DIR/timeseries.csv already")
    parser.add_argument("--out", default=None,
                        help="output file (default: RUN_DIR/run.mat or run.h5; one per run)")
    parser.add_argument("--quiet", "-q", action="store_true", help="print nothing on stdout")
    parser.add_argument("--json", action="store_true", help="print the written files as JSON")
    return "export", command
