"""docs/extending.md: its worked examples (an observer, a controller, a robot, a surface, a
force profile) run as a reader runs them. Each example is a module (a block headed
`title="my_x.py"`, saved under that name) and a script that imports it; every block runs on
its own, in a fresh interpreter, in a folder holding the modules saved before it, and each
block's own asserts check what it promises.

They run with a private numba cache: numba's cache index of the loop names the kinds'
classes by module, and these modules exist only for the test."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # compiles the loop for a user-defined kind in a subprocess

DOC = Path(__file__).resolve().parents[1] / "docs" / "extending.md"
BLOCK = re.compile(r'```python(?: title="([\w.]+)")?\n(.*?)```', re.S)


def test_extending_examples_run_one_by_one_as_written(tmp_path):
    blocks = BLOCK.findall(DOC.read_text(encoding="utf-8"))
    modules = [title for title, _ in blocks if title]
    scripts = [code for title, code in blocks if not title]
    # observer, controller, robot, surface, force profile: a module and its use each
    assert len(modules) == 5 and len(scripts) == 5
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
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
