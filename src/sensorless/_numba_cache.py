"""Point numba's on-disk cache at a folder named after a hash of this package's sources.

numba invalidates a cached function only when *its own* file changes, not when a kernel
it calls from another module does: after an edit to, say, `plant.py`, the cached closed
loop would go on running the old plant. Keying the whole cache on every source file
makes any edit (or upgrade) start from a clean cache, and leaves the installed package
tree untouched. A NUMBA_CACHE_DIR set by the user is honoured as the parent folder.
This must run before any kernel module is imported (numba reads the folder when a
function is decorated).
"""

from __future__ import annotations

import hashlib
import os
import sys
import tempfile
from pathlib import Path


def source_hash() -> str:
    package = Path(__file__).parent
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        digest.update(str(path.relative_to(package)).encode())
        digest.update(path.read_bytes())
    import numba

    digest.update(f"{numba.__version__} {sys.version}".encode())
    return digest.hexdigest()[:16]


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
        return True
    except OSError:
        return False


def configure() -> Path | None:
    from numba.core import config

    parent = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "sensorless", "numba")
    key = source_hash()
    for base in (Path(parent), Path(tempfile.gettempdir()) / f"sensorless-numba-{os.getuid()}"):
        folder = base / key
        if _writable(folder):
            config.CACHE_DIR = str(folder)
            return folder
    return None  # nowhere writable: numba falls back to its own choice (or no cache)


def is_cold(folder, function="closed_loop") -> bool:
    """True if `folder` (the configured cache) holds no index file of the compiled loop,
    i.e. the next run compiles it (numba names index files <module>.<function>-<line>.pyXY.nbi)."""
    if folder is None:
        return True
    return not any(Path(folder).rglob(f"loop.{function}-*.nbi"))
