"""Helper of tests/test_sweep.py's kill loop: the forkserver imports this module once, so
each killed sweep starts in milliseconds instead of re-importing numpy, numba, pyarrow and
sensorless (and re-loading the cached kernels the study check uses)."""

from sensorless.sweep import run, store, study  # noqa: F401  (imported for the forkserver)
import pyarrow.parquet  # noqa: F401


def sweep_into(study_path, out, chunk):
    """What each child does: check the study and run it into `out` (killed at some moment)."""
    s = study.load_study(study_path)
    run.sweep(s, out, chunk=chunk, quiet=True)
