"""Point numba's on-disk cache at a folder named after a hash of this package's kernel sources.

numba invalidates a cached function only when *its own* file changes, not when a kernel
it calls from another module does: after an edit to, say, `plant.py`, the cached closed
loop would go on running the old plant. Keying the whole cache on the sources of every
module that defines compiled code (`kernel_sources`: a jit/overload/intrinsic decorator or
call, or a kind's `implement`/`generic` registration) makes any edit to a kernel (or an
upgrade of numba or Python) start from a clean cache, while an edit to a module numba never
compiles (plots, the CLI, compare, docs helpers) keeps it. A constant that a kernel reads
from another module is frozen into its compiled code, so kernels read constants only from
kernel sources (tests/test_numba_cache_key.py checks every compiled function's globals).
The installed package tree is left untouched. A NUMBA_CACHE_DIR set by the user is
honoured as the parent folder. This must run before any kernel module is imported (numba
reads the folder when a function is decorated).

Security: numba unpickles the index files it finds in the cache, so whoever can write the
folder can run code as the user. A folder is used only if every component this package
creates (sensorless/numba/<hash> under the user's cache, sensorless-numba-<uid>/<hash>
under the temp dir, <hash> under NUMBA_CACHE_DIR) is a real folder (no symlink) owned by
the current user and not writable by group or others; the package creates them 0700.
Otherwise one warning line goes to stderr and the cache is a fresh private folder
(tempfile.mkdtemp, removed at exit): compiled code is then not kept between runs.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import re
import shutil
import stat
import sys
import tempfile
from pathlib import Path


# A module defines compiled code if it has a numba decorator (njit, jit, intrinsic,
# overload..., register_jitable, vectorize, cfunc, stencil) or the kinds registry's
# (implement, generic, generic_on), or calls one of them (njit(**NO_NRT)(f), generic(stub), ...).
# A false positive (the word in a comment) only widens the key.
_COMPILED = re.compile(
    rb"^\s*@\s*(?:[\w.]+\.)?(?:njit|jit|generated_jit|vectorize|guvectorize|cfunc|intrinsic"
    rb"|overload\w*|register_jitable|implement|generic(?:_on)?|stencil)\b"
    rb"|\b(?:njit|jit|generic|implement|overload|intrinsic)\s*\(", re.M)


def kernel_sources(package: Path | None = None) -> list[Path]:
    """The package's .py files that define compiled code (sorted): what the cache is keyed on."""
    package = Path(__file__).parent if package is None else package
    return [path for path in sorted(package.rglob("*.py"))
            if path.name != "_numba_cache.py" and _COMPILED.search(path.read_bytes())]


def source_hash(package: Path | None = None) -> str:
    """16 hex digits of a hash of `kernel_sources` (names and bytes) and the numba and
    Python versions."""
    package = Path(__file__).parent if package is None else package
    digest = hashlib.sha256()
    for path in kernel_sources(package):
        digest.update(str(path.relative_to(package).as_posix()).encode())
        digest.update(path.read_bytes())
    import numba

    digest.update(f"{numba.__version__} {sys.version}".encode())
    return digest.hexdigest()[:16]


def _unsafe(folder: Path) -> str | None:
    """Why `folder` must not hold a cache (None if it is safe): checked with lstat, so a
    symlink planted in place of a folder is refused too."""
    try:
        st = os.lstat(folder)
    except OSError as exc:
        return f"cannot be inspected ({exc.strerror})"
    if stat.S_ISLNK(st.st_mode):
        return "is a symbolic link"
    if not stat.S_ISDIR(st.st_mode):
        return "is not a folder"
    if st.st_uid != os.getuid():
        return f"is owned by uid {st.st_uid}, not by you (uid {os.getuid()})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"is writable by {'others' if st.st_mode & stat.S_IWOTH else 'its group'} (mode {stat.S_IMODE(st.st_mode):o})"
    return None


def _private_folder(base: Path, parts) -> tuple[Path | None, str | None]:
    """base/parts..., each part created 0700 if missing and checked: (folder, None) if it
    is safe and writable, (None, why) if a component is unsafe, (None, None) if it cannot
    be made (not writable: try the next place, without a warning)."""
    try:
        os.makedirs(base, exist_ok=True)  # the cache root itself (~/.cache) is the user's
    except OSError:
        return None, None
    folder = base
    for part in parts:
        folder = folder / part
        try:
            os.mkdir(folder, 0o700)
        except FileExistsError:
            pass
        except OSError:
            return None, None
        why = _unsafe(folder)
        if why:
            return None, f"{folder} {why}"
    try:
        probe = folder / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError:
        return None, None
    return folder, None


def _serialise_saves() -> None:
    """Make numba's cache writes one at a time across processes (an exclusive flock on a
    file next to the index while an entry is saved). numba's `IndexDataCacheFile.save`
    reads the index, picks the first free data-file name and writes both back: two
    processes saving new signatures of one function at once (xdist workers, the test
    suite's warm-up, sweep workers) can both pick `<name>.5.nbc`, so that one index entry
    points at the other signature's code."""
    try:
        import fcntl
    except ImportError:  # not POSIX: numba's own behaviour
        return
    from numba.core import caching

    original = caching.IndexDataCacheFile.save
    if getattr(original, "serialised", False):
        return

    def save(self, key, data):
        lock = os.open(os.path.join(self._cache_path, ".save.lock"),
                       os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o600)
        try:
            fcntl.flock(lock, fcntl.LOCK_EX)
            return original(self, key, data)
        finally:
            os.close(lock)  # releases the lock

    save.serialised = True
    caching.IndexDataCacheFile.save = save


COMPILES_ONCE_ACROSS_PROCESSES = False  # set by `_compile_once_across_processes`


def _compile_once_across_processes() -> None:
    """Make a cached function's signature compiled by one process at a time: before
    numba compiles (or loads) a signature of a `cache=True` function, the process takes an
    exclusive flock on a file named after the function and the signature, next to numba's
    index. A second process that needs the same signature meanwhile (another xdist
    worker, the test suite's warm-up, a sweep worker) waits for the first to save it and
    then loads it from the cache instead of compiling it again: the same result, once.
    Locks are taken in the order compilation nests (a function before the callees it
    compiles, and numba's in-process compiler lock before either), so two processes
    never wait on each other in a cycle; a killed process's locks are released by the
    kernel. A function without an on-disk cache, or a signature this process already
    holds, is compiled as numba does."""
    try:
        import fcntl
    except ImportError:  # not POSIX: numba's own behaviour
        return
    from numba.core import dispatcher, sigutils
    from numba.core.compiler_lock import global_compiler_lock

    original = dispatcher.Dispatcher.compile
    if getattr(original, "once_across_processes", False):
        return
    held = set()  # lock files this process holds (a recursive compile takes none again)

    def compile(self, sig):
        cache_file = getattr(getattr(self, "_cache", None), "_cache_file", None)
        path = getattr(cache_file, "_cache_path", None)
        if path is None:  # no on-disk cache (NullCache)
            return original(self, sig)
        with global_compiler_lock:
            args, _ = sigutils.normalize_signature(sig)
            if self.overloads.get(tuple(args)) is not None:
                return original(self, sig)
            digest = hashlib.sha256(f"{self.py_func.__qualname__} {args}".encode()).hexdigest()[:16]
            name = os.path.join(path, f"{cache_file._index_name}.{digest}.lock")
            if name in held:
                return original(self, sig)
            try:
                os.makedirs(path, mode=0o700, exist_ok=True)  # as numba's save would
                lock = os.open(name, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o600)
            except OSError:  # a read-only cache: compile without the lock
                return original(self, sig)
            held.add(name)
            try:
                fcntl.flock(lock, fcntl.LOCK_EX)
                return original(self, sig)  # loads what another process saved meanwhile
            finally:
                held.discard(name)
                os.close(lock)  # releases the lock

    compile.once_across_processes = True
    dispatcher.Dispatcher.compile = compile
    global COMPILES_ONCE_ACROSS_PROCESSES
    COMPILES_ONCE_ACROSS_PROCESSES = True


def configure() -> Path | None:
    from numba.core import config

    _serialise_saves()
    _compile_once_across_processes()

    key = source_hash()
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        places = [(Path(user), (key,))]
    else:
        home = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        places = [(Path(home), ("sensorless", "numba", key))]
    places.append((Path(tempfile.gettempdir()), (f"sensorless-numba-{os.getuid()}", key)))
    for base, parts in places:
        folder, why = _private_folder(base, parts)
        if folder is not None:
            config.CACHE_DIR = str(folder)
            return folder
        if why:
            break
    else:
        return None  # nowhere writable: numba keeps its own choice (or no cache)
    private = Path(tempfile.mkdtemp(prefix="sensorless-numba-private-"))
    atexit.register(shutil.rmtree, private, True)
    config.CACHE_DIR = str(private)
    sys.stderr.write(f"sensorless: warning: not using the numba cache: {why}; compiling "
                     f"into a private temporary folder instead (nothing is kept)\n")
    return private


def is_cold(folder, function="closed_loop") -> bool:
    """True if `folder` (the configured cache) holds no index file of the compiled loop,
    i.e. the next run compiles it (numba names index files <module>.<function>-<line>.pyXY.nbi)."""
    if folder is None:
        return True
    return not any(Path(folder).rglob(f"loop.{function}-*.nbi"))
