"""docs/extending.md: its examples (an observer, a controller, a robot, a surface, a force
profile) run as written, in order, as one module; each block's own asserts check what it
promises.

They run in a fresh process with a private numba cache: numba's cache index of the loop
names the kinds' classes by module, and this module exists only for the test."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # compiles the loop for a user-defined kind in a subprocess

DOC = Path(__file__).resolve().parents[1] / "docs" / "extending.md"


def test_extending_examples_run_as_written(tmp_path):
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)
    assert len(blocks) >= 10  # observer, controller, robot, surface, force profile: definition + use
    (tmp_path / "extending_example.py").write_text("\n".join(blocks), encoding="utf-8")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    done = subprocess.run([sys.executable, "-c", "import extending_example"], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, done.stderr[-3000:]
