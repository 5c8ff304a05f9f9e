"""Shared fixtures: a seeded generator, the robot, the paper's surface, and an independent
rigid-body description of the arm (link centres of mass and potential energy) written from
the physical link data, not from the 15-parameter closed forms under test."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from sensorless import CRSA465, ConstrainedPlant, InclinedLine
from sensorless.robots import crs_a465 as crs


@pytest.fixture
def rng():
    """A fresh, seeded generator per test (no global RNG state)."""
    return np.random.default_rng(20240607)


@pytest.fixture(scope="session")
def robot():
    return CRSA465()


@pytest.fixture(scope="session")
def surface():
    return InclinedLine(68.0, 0.35)


@pytest.fixture(scope="session")
def plant(robot, surface):
    return ConstrainedPlant(robot, surface, baumgarte=50.0)


def _unit(angle):
    return np.array([np.cos(angle), np.sin(angle)])


def link_com_positions(q, lateral_sign=1.0):
    """Centres of mass of links 1..3 in the base-plate frame, from the link geometry.

    Link 1: lc1 along link 1 from the shoulder (0, d1); link 2: lc2 along link 2 from the
    elbow; link 3: lc3 along the link-3 axis plus d3 along the axis rotated by +90 deg
    (lateral_sign = -1: by -90 deg), from the wrist.
    """
    q1, q12, q123 = q[0], q[0] + q[1], q[0] + q[1] + q[2]
    lc1, lc2, lc3 = crs.COM_AXIAL
    d3 = lateral_sign * crs.COM_LATERAL_3
    shoulder = np.array([0.0, crs.D1])
    elbow = shoulder + crs.L1 * _unit(q1)
    wrist = elbow + crs.L2 * _unit(q12)
    return (shoulder + lc1 * _unit(q1),
            elbow + lc2 * _unit(q12),
            wrist + lc3 * _unit(q123) + d3 * _unit(q123 + np.pi / 2))


def tool_point(q):
    """Tool point (flange) from the same chain: wrist + l3 along link 3."""
    q1, q12, q123 = q[0], q[0] + q[1], q[0] + q[1] + q[2]
    return (np.array([0.0, crs.D1]) + crs.L1 * _unit(q1) + crs.L2 * _unit(q12)
            + crs.L3 * _unit(q123))


def potential_energy(q, lateral_sign=1.0):
    """U(q) = g0 sum_i m_i y_com_i, J (zero at the base plate y = 0)."""
    return crs.G0 * sum(m * c[1] for m, c in zip(crs.MASSES, link_com_positions(q, lateral_sign)))


def physical_inertia(q, lateral_sign=1.0, eps=1e-6):
    """H = sum_i m_i Jv_i^T Jv_i + I_i Jw_i^T Jw_i, with the COM Jacobians Jv_i taken by
    central differences of `link_com_positions` and Jw_i = d(absolute link angle)/dq."""
    Jv = np.zeros((3, 2, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = eps
        plus = link_com_positions(q + e, lateral_sign)
        minus = link_com_positions(q - e, lateral_sign)
        for i in range(3):
            Jv[i, :, j] = (plus[i] - minus[i]) / (2.0 * eps)
    Jw = np.tril(np.ones((3, 3)))  # link i turns with q1 + ... + qi
    H = np.zeros((3, 3))
    for i in range(3):
        H += crs.MASSES[i] * Jv[i].T @ Jv[i] + crs.INERTIAS[i] * np.outer(Jw[i], Jw[i])
    return H


@pytest.fixture(scope="session")
def physics():
    """The independent rigid-body helpers above, as a namespace for the test modules."""

    class Physics:
        com = staticmethod(link_com_positions)
        tool = staticmethod(tool_point)
        U = staticmethod(potential_energy)
        H = staticmethod(physical_inertia)

    return Physics


# ---- warm-up: the closed loops compiled once per run, before any test needs one ---------

def _whole_suite(config) -> bool:
    """True if pytest runs the tests folder as a whole (README's command, CI, the
    `-m "not slow"` tier), not a file or a test picked by hand."""
    here = Path(__file__).resolve().parent
    return all(Path(arg.split("::")[0]).resolve() in (here, here.parent) for arg in config.args)


def pytest_sessionstart(session):
    """Compile every loop of `tests/warm.py` into the on-disk cache, its groups (one robot
    each) as many at a time as pytest-xdist has workers (or this host has cores), while the
    tests run: a signature is compiled by one process at a time across processes
    (`sensorless._numba_cache`), so a worker that needs a loop the warm-up is compiling
    waits for it and loads it from the cache, and one that needs a loop the warm-up has not
    reached compiles it for the warm-up to load; meanwhile the other cores run tests
    instead of waiting for the whole warm-up (which, run before the tests, left a core idle
    as its last groups finished). Only in the controlling process, for the whole suite,
    with numba's JIT on, not for --collect-only; SENSORLESS_WARM=0 skips."""
    config = session.config
    if (hasattr(config, "workerinput") or os.environ.get("SENSORLESS_WARM") == "0"
            or os.environ.get("NUMBA_DISABLE_JIT") == "1" or config.option.collectonly
            or not _whole_suite(config)):
        return
    here = Path(__file__).resolve().parent
    sys.path.insert(0, str(here))
    try:
        import warm
    finally:
        sys.path.remove(str(here))
    from sensorless import _numba_cache

    items = warm.items()
    done = _warm_marker(warm, items)
    if done is not None and done[0].is_file() and done[0].read_text() == done[1]:
        config._sensorless_warm_skipped = done[0]  # this cache holds every loop already
        return
    groups = sorted(items.items(), key=lambda kv: -len(kv[1]))
    workers = getattr(config.option, "numprocesses", None) or os.cpu_count() or 1
    warmup = _WarmUp([name for name, _ in groups], max(1, min(len(groups), int(workers))),
                     here / "warm.py")
    warmup.marker = done
    config._sensorless_warmup = warmup
    if _numba_cache.COMPILES_ONCE_ACROSS_PROCESSES:
        warmup.thread.start()  # alongside the tests
    else:  # no cross-process compile lock (not POSIX): before the tests, as they would race
        warmup.run()


def _warm_marker(warm, items):
    """(file, text) that says a completed warm-up filled this cache folder with every loop
    of `items`: the folder is named after the kernel sources and numba's and Python's
    versions (`sensorless._numba_cache`), and the text is a hash of what is warmed (each
    resolved scenario, each compare row) and of tests/warm.py. None without an on-disk
    cache. A later run with the same text skips the warm-up (its processes would only
    import the package, build every scenario and load each loop: tens of seconds of CPU
    in the development tier); a loop missing all the same is compiled on first use."""
    import hashlib

    from numba.core import config as numba_config
    from sensorless import _numba_cache, scenarios

    folder = getattr(numba_config, "CACHE_DIR", "")
    if not folder or not os.path.isdir(folder):
        return None
    digest = hashlib.sha256(Path(warm.__file__).read_bytes())
    # numba also checks each cached function against its file's modification time and
    # size: a reinstall (new times, same bytes) keeps the folder but not its loops
    for path in _numba_cache.kernel_sources():
        info = path.stat()
        digest.update(f"{path} {info.st_mtime_ns} {info.st_size}".encode())
    for group, what in sorted(items.items()):
        for item in what:
            digest.update(repr((group, item)).encode())
            if item[0] == "scenario":
                digest.update(repr(scenarios.load(item[1])).encode())
    return Path(folder) / "tests-warm.done", digest.hexdigest() + "\n"


def pytest_sessionfinish(session):
    skipped = getattr(session.config, "_sensorless_warm_skipped", None)
    if skipped is not None:
        session.config.get_terminal_writer().line(
            f"\nwarm-up: skipped, a completed warm-up filled this cache ({skipped}; delete "
            "it to warm again)")
    warmup = getattr(session.config, "_sensorless_warmup", None)
    if warmup is None:
        return
    if warmup.thread.is_alive():
        warmup.stop.set()
        warmup.thread.join()
    write = session.config.get_terminal_writer().line
    write("")
    for line in warmup.summary():
        write(line)


class _WarmUp:
    """The warm-up's processes (`tests/warm.py GROUP`), `slots` at a time."""

    def __init__(self, pending, slots, script):
        self.pending, self.slots, self.script = pending, slots, script
        self.failed = []
        self.logs = Path(tempfile.mkdtemp(prefix="sensorless-warm-"))
        self.stop = threading.Event()  # the tests ended first (or were interrupted)
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.start = time.perf_counter()
        self.seconds = None
        self.marker = None  # (file, text) written once every group has completed

    def run(self):
        running, started = [], 0
        try:
            while (self.pending or running) and not self.stop.is_set():
                while self.pending and len(running) < self.slots:
                    name = self.pending.pop(0)
                    started += 1
                    log = self.logs / f"{started}.log"  # one per group
                    with open(log, "w") as out:
                        running.append((name, log, subprocess.Popen(
                            [sys.executable, str(self.script), name], stdout=out,
                            stderr=subprocess.STDOUT)))
                time.sleep(0.2)
                for entry in [r for r in running if r[2].poll() is not None]:
                    running.remove(entry)
                    if entry[2].returncode:
                        self.failed.append(entry)
            if not (self.pending or running):
                self.seconds = time.perf_counter() - self.start
                if not self.failed and self.marker is not None:  # every loop is cached
                    self.marker[0].write_text(self.marker[1])
        finally:  # the tests ended or were interrupted (Ctrl-C): no compiler left running
            for _, _, proc in running:
                proc.kill()
                proc.wait()

    def summary(self):
        compiled = [line.strip() for log in sorted(self.logs.iterdir())
                    for line in log.read_text().splitlines() if " s  " in line]
        when = (f"in {self.seconds:.0f} s" if self.seconds is not None
                else "(the rest stopped when the tests ended)")
        lines = [f"warm-up: {len(compiled)} closed loops {when} over {self.slots} processes "
                 "alongside the tests (tests/warm.py); slowest: "
                 + "; ".join(sorted(compiled, key=lambda l: -float(l.split()[0]))[:3])]
        for name, log, proc in self.failed:
            tail = log.read_text().strip().splitlines()[-1:] or [""]
            lines.append(f"warm-up of {name} failed (exit {proc.returncode}): {tail[0]}; "
                         "its tests compiled their loops on first use")
        if not self.failed:
            shutil.rmtree(self.logs, ignore_errors=True)
        return lines


# ---- where the suite's CPU goes: per test, CPU seconds and numba compilation ----------

def _cpu_seconds() -> float:
    """User + system CPU of this process and of the children it has waited for (a
    test's subprocesses), s."""
    import resource

    me, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + children.ru_utime + children.ru_stime


class _CompileClock:
    """CPU seconds this process spends in numba compilation (outermost compiles only;
    waiting for another process's compile of the same signature is not CPU)."""

    def __init__(self):
        self.depth, self.start, self.total = 0, 0.0, 0.0

    def on_start(self, event):
        if self.depth == 0:
            self.start = time.process_time()
        self.depth += 1

    def on_end(self, event):
        self.depth -= 1
        if self.depth == 0:
            self.total += time.process_time() - self.start


_compile_clock = _CompileClock()
try:
    from numba.core import event as _numba_event

    class _Listener(_numba_event.Listener):
        def on_start(self, event):
            _compile_clock.on_start(event)

        def on_end(self, event):
            _compile_clock.on_end(event)

    _numba_event.register("numba:compile", _Listener())
except (ImportError, AttributeError):  # an older numba without the event API: CPU only
    pass


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    item._sensorless_cpu = (_cpu_seconds(), _compile_clock.total)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    start = getattr(item, "_sensorless_cpu", None)
    if call.when == "teardown" and start is not None:  # setup + call + teardown, in the
        # worker: sent to the controlling process with the report
        report.user_properties.append(("cpu_s", _cpu_seconds() - start[0]))
        report.user_properties.append(("compile_s", _compile_clock.total - start[1]))


_CPU: dict = {}  # in the controlling process: {test id: (CPU s, compile s)}


def pytest_runtest_logreport(report):
    if report.when == "teardown":
        found = dict(report.user_properties)
        if "cpu_s" in found:
            _CPU[report.nodeid] = (found["cpu_s"], found["compile_s"])


def pytest_terminal_summary(terminalreporter):
    """The 20 tests that cost the most CPU (what a quiet host's wall time is made of, where
    --durations also counts waiting: for a core, or for another process compiling the same
    loop); SENSORLESS_CPU_LOG=FILE writes every test's figures there (tab-separated)."""
    if not _CPU:
        return
    rows = sorted(_CPU.items(), key=lambda kv: -kv[1][0])
    total, compiled = sum(c for c, _ in _CPU.values()), sum(k for _, k in _CPU.values())
    write = terminalreporter.write_line
    write("")
    write(f"CPU of the tests: {total:.0f} s over {len(_CPU)} tests, {compiled:.0f} s of it in "
          "numba compilation (the warm-up's processes not included); the 20 costliest "
          "(CPU s / compile s; setup of a shared fixture counts to its first test):")
    for nodeid, (cpu, comp) in rows[:20]:
        write(f"{cpu:8.1f} {comp:8.1f}  {nodeid}")
    log = os.environ.get("SENSORLESS_CPU_LOG")
    if log:
        with open(log, "w") as out:
            out.write("cpu_s\tcompile_s\ttest\n")
            for nodeid, (cpu, comp) in rows:
                out.write(f"{cpu:.3f}\t{comp:.3f}\t{nodeid}\n")
