"""Output folders written as a unit: a reader finds the old complete folder, the new
complete one, or none at all - never a mix of the two.

    from sensorless.outdir import output_folder

    with output_folder("run1") as tmp:      # proves run1's location writable, first
        result = simulate(scenario)          # (slow work may go inside the block)
        (tmp / "metrics.json").write_text(...)   # write every file into tmp
        result.save(tmp / "fig4")            # nested folders are fine (each a unit too)
    # here run1/ holds exactly what the block wrote, plus manifest.json

How: `tmp` is a hidden sibling folder `.NAME.sensorless-tmp-PID-XXXX` (created 0700, holding
an INCOMPLETE marker while it is written). When the block ends normally the marker goes,
`manifest.json` (every file's size and SHA-256) is written last, and the folder is swapped
in with one atomic `renameat2(RENAME_EXCHANGE)` (or, where the file system cannot exchange,
two renames, the old folder parked as `.NAME.sensorless-old-PID-XXXX` in between); the old
folder is then deleted. If the block raises (Ctrl-C included) the temporary folder and any
parent folders the helper created are removed and NAME is left as it was. A process killed
at any moment leaves at most a hidden `.NAME.sensorless-*` folder: the next
`output_folder(NAME)` deletes it (and puts a parked old folder back if NAME is missing).

Entering the block checks the location without creating anything first
(`check_location`: a path through a file, a name too long for the file system, an existing
folder that is not an output folder), then creates the folder and a probe file in it, so
that an impossible --out is refused (ConfigError, exit 2) before any simulation. An OS error
while writing inside the block is raised as `OutputError` naming the final path (not the
temporary one) and the OS's reason. An existing NAME is replaced only if it is empty or an
output folder (it holds manifest.json or run.json): never a folder of someone's files.

`verify(folder)` checks a folder against its manifest (Result.load calls it);
`open_for_writing(path)` is open() with the file's name attached to a full-disk error.
"""

from __future__ import annotations

import ctypes
import errno
import hashlib
import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from .errors import ConfigError, SensorlessError

MANIFEST = "manifest.json"
INCOMPLETE = "INCOMPLETE"
_TMP, _OLD = ".sensorless-tmp-", ".sensorless-old-"
# what makes an existing folder ours to replace: a manifest, or what older versions of
# run / reproduce / compare wrote
_MARKS = (MANIFEST, "run.json", "metrics.json", "comparison.csv")
PROBE_BYTES = 4096


class OutputError(SensorlessError):
    """An OS error while writing results: `path` (the final path) and the OS's reason."""

    def __init__(self, path, reason: str):
        from .errors import printable
        self.path = str(path)
        self.reason = reason
        super().__init__(f"{printable(self.path, 160)}: cannot be written: {printable(reason, 200)}")


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc) or exc.__class__.__name__


def _final_path(filename, tmp: Path, path: Path) -> str:
    """The user's path for a file the OS named inside the temporary folder."""
    text = os.fsdecode(filename) if filename is not None else str(path)
    return text.replace(str(tmp), str(path), 1)


@contextmanager
def open_for_writing(path, mode="wb"):
    """open(path, mode), with the path attached to any OSError raised while writing or
    closing (a full disk shows at the write or the final flush, where Python's error
    names no file), so that output_folder's message names the file."""
    try:
        with open(path, mode) as fh:
            yield fh
    except OSError as exc:
        if exc.filename is None:
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
        raise


def _location(path, field):
    """The checks every output path gets, whatever it will hold: (absolute path, its
    deepest existing ancestor, refuse). Refuses a NUL character, the root folder, a path
    through a file, names and paths too long for the file system, a folder without write
    permission, and an existing path that is a device, a FIFO or a socket (or a symlink to
    one): `/dev/null` stays a device node. Creates nothing."""
    if "\0" in str(path):
        raise ConfigError(field, str(path), "not a usable path (a NUL character)")
    if str(path) == "":
        raise ConfigError(field, str(path), "not a usable path (empty)")
    path = Path(os.path.abspath(os.fspath(path)))

    def refuse(why):
        raise ConfigError(field, str(path), f"cannot be written ({why})")

    if path == path.parent:
        refuse("it is the root folder")
    existing = path
    while True:
        try:
            os.stat(existing)
            break
        except FileNotFoundError:
            existing = existing.parent
        except NotADirectoryError:
            existing = existing.parent
        except OSError as exc:  # e.g. ENAMETOOLONG for the whole path
            if existing == existing.parent:
                refuse(_reason(exc))
            existing = existing.parent
    if existing == path:
        kind = special_file(path)
        if kind:
            refuse(f"it is {kind}, not a regular file or folder")
    elif not existing.is_dir():
        refuse(f"'{existing}' is not a folder")
    folder = existing if existing.is_dir() else existing.parent
    try:
        name_max = os.pathconf(folder, "PC_NAME_MAX")
        path_max = os.pathconf(folder, "PC_PATH_MAX")
    except (OSError, ValueError):
        name_max, path_max = 255, 4096
    for part in path.relative_to(existing).parts:
        if len(os.fsencode(part)) > name_max:
            refuse(f"a name longer than the file system's {name_max} bytes")
    if len(os.fsencode(str(path))) + 64 >= path_max:
        refuse(f"a path longer than the file system's {path_max} bytes")
    if not os.access(folder, os.W_OK | os.X_OK):
        refuse(f"no permission in '{folder}'")
    return path, existing, refuse, name_max


def special_file(path) -> str:
    """'a device' (and so on) if `path`, or what a symlink at `path` points to, exists and
    is neither a regular file nor a folder; '' otherwise (missing paths included)."""
    import stat

    try:
        mode = os.stat(path).st_mode
    except OSError:  # missing, or a dangling symlink (replaced, like a missing file)
        return ""
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return ""
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        what = "a device"
    elif stat.S_ISFIFO(mode):
        what = "a FIFO"
    elif stat.S_ISSOCK(mode):
        what = "a socket"
    else:
        what = "a special file"
    return what + (" (through a symbolic link)" if os.path.islink(path) else "")


def check_location(path, field="--out") -> Path:
    """`path` as an absolute Path if an output folder can be made there (written as a unit
    by `output_folder`), else ConfigError naming --out. Creates nothing."""
    path, existing, refuse, name_max = _location(path, field)
    spare = len(f"..{_TMP}0000000-xxxxxxxx")  # the temporary sibling's name is longer
    if len(os.fsencode(path.name)) + spare > name_max:
        refuse(f"a folder name longer than {name_max - spare} bytes (the file system allows "
               f"{name_max}; the temporary folder beside it needs the rest)")
    if existing == path:
        if not path.is_dir():
            refuse("it exists and is not a folder")
        cwd = Path.cwd()
        if cwd == path or path in cwd.parents:
            refuse("it is the current folder or contains it")
        try:
            entries = os.listdir(path)
        except OSError as exc:
            refuse(_reason(exc))
        if entries and not any(mark in entries for mark in _MARKS):
            refuse("it is a folder of other files, not an earlier output folder; "
                   "choose a new or empty folder")
    return path


def check_output_file(path, field="--out") -> Path:
    """`path` as an absolute Path if one file can be written there (`atomic.atomic_write`:
    a temporary beside it, renamed over it): its folder exists and is writable, and the
    path is new or a regular file, never a folder, a device or a symlink to one. Creates
    only a probe file, removed at once: a permission check does not stop root, and a
    folder such as /proc refuses files whatever its permissions. Every command that
    writes one file (report, export, animate) calls it first."""
    path, existing, refuse, _ = _location(path, field)
    if existing == path and not os.path.isfile(path):
        refuse("it is a folder, not a file" if os.path.isdir(path) else "it is not a regular file")
    if existing not in (path, path.parent):
        refuse(f"'{path.parent}' is not a folder")
    try:
        fd, probe = tempfile.mkstemp(dir=path.parent, prefix=".sensorless-probe.")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        refuse(f"no file can be created in '{path.parent}': {exc.strerror or exc}")
    return path


def check_output_dir(path, field="--out") -> Path:
    """`path` as an absolute Path if files can be added to a folder there (an existing
    folder, kept with what it holds, or a new one: `plot --out`, a sweep's folder that
    grows chunk by chunk). Refuses what `_location` refuses and an existing non-folder.
    Creates nothing."""
    path, existing, refuse, _ = _location(path, field)
    if existing == path and not path.is_dir():
        refuse("it exists and is not a folder")
    return path


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def clean_leftovers(path: Path) -> None:
    """Remove what killed writers of `path` left (their pid no longer running); if `path`
    is missing but a parked old folder exists, put it back."""
    parent = path.parent
    try:
        entries = os.listdir(parent)
    except OSError:
        return
    prefix = f".{path.name}"
    for entry in sorted(entries):
        for kind in (_TMP, _OLD):
            if not entry.startswith(prefix + kind):
                continue
            try:
                pid = int(entry[len(prefix + kind):].split("-")[0])
            except ValueError:
                continue
            if pid != os.getpid() and _alive(pid):
                continue
            leftover = parent / entry
            if os.path.islink(leftover):  # an --out that was a symlink, swapped out
                os.unlink(leftover)
                continue
            if kind == _OLD and not os.path.lexists(path):
                try:
                    os.rename(leftover, path)  # the swap was cut between its renames
                    continue
                except OSError:
                    pass
            shutil.rmtree(leftover, ignore_errors=True)


def _files(folder: Path):
    for root, dirs, files in os.walk(folder):
        dirs.sort()
        for name in sorted(files):
            full = Path(root) / name
            yield full.relative_to(folder).as_posix(), full


def _digest(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_manifest(folder: Path) -> None:
    files = {rel: {"bytes": full.stat().st_size, "sha256": _digest(full)}
             for rel, full in _files(folder) if rel != MANIFEST}
    text = json.dumps({"complete": True, "files": files}, indent=1)
    (folder / MANIFEST).write_text(text, encoding="utf-8")


def verify(folder) -> None:
    """ConfigError unless `folder` holds a manifest and exactly the files it lists, intact."""
    folder = Path(folder)
    if not os.path.lexists(folder):
        parked = sorted(folder.parent.glob(f".{folder.name}{_OLD}*")) if folder.parent.is_dir() else []
        if parked:
            raise ConfigError("results", str(folder), f"missing: a replacement was interrupted; the "
                              f"earlier run is in {parked[0].name} (the next write puts it back)")
        raise ConfigError("results", str(folder), "no such folder")
    try:
        manifest = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
        listed = manifest["files"]
    except FileNotFoundError:
        raise ConfigError("results", str(folder), "not a complete output folder (no manifest.json)") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError("results", str(folder), f"unreadable manifest.json ({exc.__class__.__name__})") from None
    for rel, entry in listed.items():
        full = folder / rel
        try:
            ok = full.stat().st_size == entry["bytes"] and _digest(full) == entry["sha256"]
        except OSError:
            ok = False
        if not ok:
            raise ConfigError("results", str(folder),
                              f"incomplete or modified: {rel} does not match manifest.json")


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two paths (Linux renameat2 RENAME_EXCHANGE); False if unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _swap_in(tmp: Path, path: Path) -> None:
    if not os.path.lexists(path):
        os.rename(tmp, path)
        return
    if _exchange(tmp, path):  # tmp now holds the old folder (or the old symlink)
        if os.path.islink(tmp):
            os.unlink(tmp)
        else:
            shutil.rmtree(tmp, ignore_errors=True)
        return
    old = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}{_OLD}{os.getpid()}-"))
    os.rmdir(old)
    os.rename(path, old)
    os.rename(tmp, path)
    shutil.rmtree(old, ignore_errors=True)


@contextmanager
def output_folder(path):
    """Yield a temporary folder; when the block completes, it replaces `path` as a unit.

    See the module docstring for the guarantee. Refuses an impossible location with a
    ConfigError (naming --out) before the block runs; an OS error inside the block becomes
    an OutputError naming the final path.
    """
    path = check_location(path)
    created = []
    for parent in reversed(path.parents):
        if not parent.exists():
            try:
                os.mkdir(parent)
            except FileExistsError:
                continue
            except OSError as exc:
                _remove_created(created)
                raise ConfigError("--out", str(path), f"cannot be written ({_reason(exc)})") from None
            created.append(parent)
    clean_leftovers(path)
    try:
        tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}{_TMP}{os.getpid()}-"))
    except OSError as exc:
        _remove_created(created)
        raise ConfigError("--out", str(path), f"cannot be written ({_reason(exc)})") from None
    try:
        try:  # prove the location takes data, before any slow work
            probe = tmp / ".probe"
            with open(probe, "wb") as fh:
                fh.write(b"\0" * PROBE_BYTES)
            os.unlink(probe)
            (tmp / INCOMPLETE).write_text("being written; a folder holding this file is incomplete\n")
        except OSError as exc:
            raise ConfigError("--out", str(path), f"cannot be written ({_reason(exc)})") from None
        try:
            yield tmp
            os.unlink(tmp / INCOMPLETE)
            write_manifest(tmp)
            os.chmod(tmp, 0o777 & ~_umask())
            _swap_in(tmp, path)
        except OSError as exc:
            raise OutputError(_final_path(exc.filename, tmp, path), _reason(exc)) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_created(created)
        raise


def _remove_created(created):
    for folder in reversed(created):
        try:
            os.rmdir(folder)
        except OSError:
            break
