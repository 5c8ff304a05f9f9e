"""docs/extending.md: its worked examples (an observer, a controller, a robot, a surface, a
force profile) run as a reader runs them. Each example is a module (a block headed
`title="my_x.py"`, saved under that name) and a script that imports it; every block runs on
its own, in a fresh interpreter, in a folder holding the modules saved before it, and each
block's own asserts check what it promises.

They run with a private numba cache: numba's cache index of the loop names the kinds'
classes by module, and these modules exist only for the test. The private cache starts as
a hard-linked copy of this process's (numba replaces, never rewrites, an index or data
file), so that what the examples share with the package (the paper's loop, which the
force profile's example runs; the robots' and the plant's kernels) is loaded, not compiled
again; only the loops of the examples' own kinds are compiled."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # compiles the loop for a user-defined kind in a subprocess

DOC = Path(__file__).resolve().parents[1] / "docs" / "extending.md"
BLOCK = re.compile(r'```python(?: title="([\w.]+)")?\n(.*?)```', re.S)


def _seeded_cache(parent):
    """A NUMBA_CACHE_DIR for the examples whose folder (the package's key) holds hard links
    to this process's cache files (a plain copy where links cannot be made)."""
    from numba.core import config

    from sensorless import _numba_cache

    ours = Path(config.CACHE_DIR)
    if ours.name == _numba_cache.source_hash() and ours.is_dir():

        def link(src, dst):
            try:
                os.link(src, dst)
            except OSError:  # another file system
                shutil.copy2(src, dst)

        shutil.copytree(ours, parent / ours.name, copy_function=link,
                        ignore=shutil.ignore_patterns("*.lock", "*.tmp.*"))
    return parent


def test_extending_examples_run_one_by_one_as_written(tmp_path):
    blocks = BLOCK.findall(DOC.read_text(encoding="utf-8"))
    modules = [title for title, _ in blocks if title]
    scripts = [code for title, code in blocks if not title]
    # observer, controller, robot, surface, force profile: a module and its use each
    assert len(modules) == 5 and len(scripts) == 5
    env = dict(os.environ, NUMBA_CACHE_DIR=str(_seeded_cache(tmp_path / "cache")))
    work = tmp_path / "work"
    work.mkdir()
    for index, (title, code) in enumerate(blocks):
        if title:  # the reader saves it; as a script on its own it imports and registers
            (work / title).write_text(code, encoding="utf-8")
            command = [sys.executable, title]
        else:
            command = [sys.executable, "-c", code]
        done = subprocess.run(command, cwd=work, env=env, capture_output=True, text=True,
                              timeout=1200)
        assert done.returncode == 0, f"block {index + 1} ({title or 'script'}):\n{done.stderr[-3000:]}"
