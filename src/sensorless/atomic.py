"""Atomic file output: an interrupted run never leaves a file that looks complete."""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_write(path):
    """Binary file handle for `path`, written to a temporary file in the same folder and
    renamed over `path` only when the block completes; on any exception (Ctrl-C included)
    the temporary file is removed and `path` is left as it was."""
    path = Path(path)
    _refuse_special(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    try:
        with os.fdopen(fd, "wb") as fh:
            yield fh
        os.chmod(tmp, 0o644)  # mkstemp creates 0600; outputs are meant to be shared
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def _refuse_special(path: Path) -> None:
    """A rename over a device node (as root: /dev/null) would replace the node by a
    regular file; a FIFO or socket would be lost the same way. Refuse them, and symlinks
    to them, before anything is written."""
    from .errors import ConfigError
    from .outdir import special_file

    kind = special_file(path)
    if kind:
        raise ConfigError("--out", str(path), f"cannot be written (it is {kind}, not a regular file)")


def write_text(path, text: str) -> Path:
    """Write `text` (UTF-8) to `path` atomically."""
    with atomic_write(path) as fh:
        fh.write(text.encode("utf-8"))
    return Path(path)
