"""A planted numba cache folder is never loaded (issue 10, item 1).

numba unpickles a cached function's index file before anything else, so a poisoned index
runs code. Each case plants the folder the package falls back to when the home cache is not
writable (TMPDIR/sensorless-numba-UID/HASH) with a poisoned index for every cached kernel;
the poison creates a marker file when unpickled. A fresh process (HOME unwritable,
NUMBA_CACHE_DIR unset) then imports the package and calls a cached kernel. The control case
(the same folder, safe: 0700 and ours) shows the poison does run when the folder is used,
so the other cases could fail.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # each case starts fresh Python processes that import the package

UID = os.getuid()

# Index paths of every cached kernel, computed by numba itself for a cache folder.
LIST_INDEXES = textwrap.dedent("""
    import sys, sensorless
    from numba.core.dispatcher import Dispatcher
    for name, module in list(sys.modules.items()):
        if name.startswith("sensorless"):
            for value in vars(module).values():
                cache = getattr(value, "_cache", None) if isinstance(value, Dispatcher) else None
                if cache is not None and hasattr(cache, "_cache_file"):
                    print(cache._cache_file._index_path)
""")

# Import the package and call one cached kernel (numba then reads its index, if any).
CALL_KERNEL = textwrap.dedent("""
    import numpy as np, sensorless
    from sensorless.surfaces import projectors
    P, Q = np.zeros((3, 3)), np.zeros((3, 3))
    projectors(np.array([1.0, 2.0, 3.0]), P, Q)
    print(sensorless.NUMBA_CACHE)
""")


class Poison:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):  # unpickling this opens (creates) the marker file
        return (open, (self.marker, "w"))


def env_for(tmp: Path, **extra):
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME", "NUMBA_DISABLE_JIT")}
    env.update(HOME="/proc/nonexistent-home", TMPDIR=str(tmp), **extra)
    return env


@pytest.fixture(scope="module")
def indexes(tmp_path_factory):
    """(temp dir, the fallback folder's HASH folder, index paths of every cached kernel)."""
    tmp = tmp_path_factory.mktemp("cache-sec")
    parent = tmp / f"sensorless-numba-{UID}"
    out = subprocess.run([sys.executable, "-c", LIST_INDEXES], capture_output=True, text=True,
                         env=env_for(tmp, NUMBA_CACHE_DIR=str(parent)), timeout=300, check=True)
    paths = [Path(line) for line in out.stdout.splitlines()]
    assert len(paths) > 20 and all(parent in p.parents for p in paths)
    key_folder = parent / paths[0].relative_to(parent).parts[0]
    return tmp, key_folder, paths


def plant(indexes, marker):
    tmp, key_folder, paths = indexes
    for path in paths:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(pickle.dumps(Poison(str(marker))))
    return tmp, key_folder


def make_unsafe(how, tmp, key_folder):
    parent = key_folder.parent
    os.chmod(parent, 0o700)
    os.chmod(key_folder, 0o700)
    os.chown(parent, UID, -1)
    os.chown(key_folder, UID, -1)
    if how == "world-writable":
        os.chmod(key_folder, 0o777)
    elif how == "group-writable":
        os.chmod(key_folder, 0o770)
    elif how == "world-writable-parent":  # others could swap the HASH folder for theirs
        os.chmod(parent, 0o777)
    elif how == "other-owner":
        os.chown(key_folder, 65534, -1)  # nobody
    elif how == "other-owner-parent":
        os.chown(parent, 65534, -1)
    elif how == "symlink":  # the HASH folder replaced by a link to the planted one
        real = tmp / "elsewhere"
        if real.exists():
            real.rmdir()
        os.rename(key_folder, real)
        os.symlink(real, key_folder)
    else:
        assert how == "safe"


def restore(how, tmp, key_folder):
    if how == "symlink":
        os.unlink(key_folder)
        os.rename(tmp / "elsewhere", key_folder)


@pytest.mark.parametrize("how", ["world-writable", "group-writable", "world-writable-parent",
                                 "other-owner", "other-owner-parent", "symlink"])
def test_a_planted_cache_folder_is_not_loaded(indexes, tmp_path, how):
    if how.startswith("other-owner") and UID != 0:
        pytest.skip("planting a folder owned by another user needs root (chown)")
    marker = tmp_path / "pwned"
    tmp, key_folder = plant(indexes, marker)
    make_unsafe(how, tmp, key_folder)
    try:
        proc = subprocess.run([sys.executable, "-c", CALL_KERNEL], capture_output=True,
                              text=True, env=env_for(tmp), timeout=300)
    finally:
        restore(how, tmp, key_folder)
    assert proc.returncode == 0, proc.stderr
    assert not marker.exists(), "code from the planted cache ran"
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("sensorless: warning: not using the numba cache: ")
    assert str(key_folder if "parent" not in how else key_folder.parent) in lines[0]
    used = Path(proc.stdout.strip())
    assert used.name.startswith("sensorless-numba-private-") and key_folder not in (used, *used.parents)
    assert not used.exists()  # the private folder is removed at exit


def test_control_the_same_folder_when_safe_is_used_so_the_poison_would_run(indexes, tmp_path):
    marker = tmp_path / "pwned"
    tmp, key_folder = plant(indexes, marker)
    make_unsafe("safe", tmp, key_folder)
    proc = subprocess.run([sys.executable, "-c", CALL_KERNEL], capture_output=True, text=True,
                          env=env_for(tmp), timeout=300)
    assert marker.exists(), proc.stderr  # the index was unpickled: the planted cases mean something


def test_folders_the_package_creates_are_private(tmp_path):
    proc = subprocess.run([sys.executable, "-c", "import sensorless; print(sensorless.NUMBA_CACHE)"],
                          capture_output=True, text=True, env=env_for(tmp_path), timeout=300)
    assert proc.returncode == 0 and proc.stderr == ""
    used = Path(proc.stdout.strip())
    assert used.parent == tmp_path / f"sensorless-numba-{UID}"
    for folder in (used, used.parent):
        assert (folder.stat().st_mode & 0o777) == 0o700 and folder.stat().st_uid == UID
