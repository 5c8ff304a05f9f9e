"""Studies at scale: `sensorless sweep` (grids and Monte Carlo over any setting, resumable,
locally or on Dask) and `sensorless sweep-plot`.

    from sensorless.sweep import load_study, sweep, read, sweep_plot
    study = load_study("observer-bandwidth-vs-noise")     # every member checked up front
    sweep(study, "out/bw")                                 # Parquet chunks in out/bw/results
    frame = read("out/bw")                                 # one pandas table

Submodules are imported on use, so `import sensorless.cli` stays light.
"""

from __future__ import annotations


def __getattr__(name):
    if name in ("load_study", "Study", "metric_names", "metric_columns", "member_hash"):
        from . import study
        return getattr(study, name)
    if name in ("sweep", "run_chunk", "local_cluster"):
        from . import run
        return getattr(run, name)
    if name in ("read", "Store"):
        from . import store
        return getattr(store, name)
    if name == "sweep_plot":
        from .plot import sweep_plot
        return sweep_plot
    raise AttributeError(name)


__all__ = ["Store", "Study", "load_study", "member_hash", "metric_columns", "metric_names",
           "read", "run_chunk", "sweep", "sweep_plot"]
