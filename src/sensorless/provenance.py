"""Where a result came from: the software, the machine, the command and the scenario.

`environment()` is what every Result carries (package, git revision, library versions,
platform); `invocation(argv, overrides)` what the command line adds (the command, the
`--set` overrides, UTC time); `scenario_sha256` identifies the resolved scenario (the hash
of the scenario.toml written beside the results, so two runs with equal hashes ran the
same settings).
"""

from __future__ import annotations

import datetime
import hashlib
import platform
import shlex
import subprocess
import sys
from functools import lru_cache
from importlib import metadata
from pathlib import Path


def _version(distribution):
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return "unknown"


def git_revision() -> str:
    """The checkout's short revision (+ '-dirty' with uncommitted edits), or 'unknown'."""
    here = Path(__file__).parent
    try:
        revision = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                  text=True, cwd=here, timeout=5).stdout.strip()
        if revision:
            dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                                   capture_output=True, text=True, cwd=here, timeout=5).stdout
            revision += "-dirty" if dirty.strip() else ""
    except (OSError, subprocess.SubprocessError):
        revision = ""
    return revision or "unknown"


@lru_cache(maxsize=1)
def environment() -> dict:
    """Package version, git revision, Python/numpy/scipy/numba versions and platform."""
    return {"package": "sensorless", "version": _version("sensorless"),
            "git_revision": git_revision(), "python": platform.python_version(),
            "numpy": _version("numpy"), "scipy": _version("scipy"), "numba": _version("numba"),
            "platform": platform.platform(), "machine": platform.machine()}


def utc_now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def invocation(argv=None, overrides=()) -> dict:
    """The command line (as one shell-quoted string), its --set overrides and the time."""
    argv = sys.argv[1:] if argv is None else list(argv)
    return {"command_line": shlex.join(["sensorless", *argv]), "overrides": list(overrides),
            "utc_time": utc_now()}


def scenario_sha256(toml_text: str) -> str:
    """SHA-256 of the resolved scenario's TOML text (as written to scenario.toml)."""
    return hashlib.sha256(toml_text.encode("utf-8")).hexdigest()
