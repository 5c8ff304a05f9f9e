"""Sweeps and other writers under a new user's hands: members identified by index and hash
(repeated hashes kept and resumed exactly after kill -9 and Ctrl-C), one writer per
folder, damaged chunks set aside and rerun, --out that is a device refused by every
command, forged result files refused, sizes and options checked before anything is made,
Dask connections bounded, and one combined sweep report.

Members are 0.05 s long (50 control steps): the behaviour under test is the bookkeeping
around the compiled loop, which is the same at any duration. Subprocesses only where a
signal or an exit status of the installed command must be observed.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import stat
import subprocess
import sys
import threading
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sensorless import ConfigError
from sensorless.cli import main
from sensorless.sweep import load_study, read, sweep
from sensorless.sweep.store import Store

pytest.importorskip("pyarrow")

# 40 members drawing model_error.seed from 10 values: most hashes repeat (the issue's
# 12,000 members over 100,000 seeds, in small)
REPEATED = """
[study]
base = "paper-fig2-3"
samples = 40
seed = 3
keep = ["rms_force_tracking_N"]
[fixed]
duration = 0.05
"model_error.relative" = 0.1
[axes]
"model_error.seed" = { integers = [0, 9] }
"""

# two members: the second's K_d is far beyond what T = 1 ms discretises (diverges in ms)
WITH_FAILURE = """
[study]
base = "paper-fig2-3"
keep = ["rms_force_tracking_N", "max_tip_position_error_mm"]
[fixed]
duration = 0.05
[axes]
"controller.K_d" = [[20.0, 10.0, 2.0], [5000.0, 10.0, 2.0], [30.0, 10.0, 2.0]]
"""

COLUMNS = ["member", "hash", "status", "rms_force_tracking_N@run"]


def write(folder, text, name="study.toml"):
    path = Path(folder) / name
    path.write_text(text, encoding="utf-8")
    return path


def rows(frame):
    """The row set a sweep stores, in member order (figures bit for bit)."""
    return frame[COLUMNS].sort_values("member").reset_index(drop=True)


def one_line(err, code, expected=2):
    assert code == expected, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith("sensorless: error: "), err


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The repeated-hash study run without interruption: (study file, its rows)."""
    folder = tmp_path_factory.mktemp("ref")
    path = write(folder, REPEATED)
    study = load_study(path)
    assert len(set(study.hashes)) < len(study.hashes) <= 40  # the premise: hashes repeat
    stats = sweep(study, folder / "out", chunk=40, quiet=True)
    assert stats["ran"] == 40
    return path, rows(read(folder / "out", study))


# --- members by index and hash ----------------------------------------------------------

def test_repeated_hashes_are_each_stored_and_resumed(tmp_path, reference):
    path, expected = reference
    study = load_study(path)
    out = tmp_path / "out"
    sweep(study, out, chunk=7, quiet=True)
    assert rows(read(out, study)).equals(expected)  # all 40, duplicates included
    # lose two chunks (one of them holds members whose hashes other chunks also hold)
    chunks = sorted((out / "results").glob("chunk-*.parquet"))
    for chunk in chunks[1:3]:
        chunk.unlink()
    stats = sweep(study, out, chunk=7, quiet=True)
    assert stats["ran"] == 14 and stats["skipped"] == 26  # exactly the members lost
    assert stats["members"] == stats["ran"] + stats["skipped"]
    assert rows(read(out, study)).equals(expected)
    assert len(pd.read_parquet(out / "results")) == 40  # no member stored twice


SIGNALLED = Path(__file__).with_name("sweep_signal.py")


def _signalled(sig, chunks, path, out):
    """`sensorless sweep` of `path` into `out` (chunks of 2) that sends itself `sig` once it
    has stored `chunks` chunks, while the next one is in flight: (exit status, stderr).
    From inside, so that the signal lands at the same point of the sweep on any host, and
    with SIGINT's default handling, as a terminal's foreground command has it (a suite
    started in the background inherits SIGINT ignored: the sweep ran to the end, exit 0)."""
    done = subprocess.run([sys.executable, str(SIGNALLED), sig, str(chunks), str(path),
                           "--out", str(out), "--chunk", "2", "--no-plot", "--quiet"],
                          capture_output=True, text=True, timeout=600)
    return done.returncode, done.stderr


def test_kill_9_and_ctrl_c_resume_to_the_uninterrupted_rows(tmp_path, reference):
    path, expected = reference
    out = tmp_path / "out"
    # kill -9 with 3 chunks stored and the 4th computed but not written: exactly 6 rows
    code, stderr = _signalled("KILL", 3, path, out)
    assert code == -signal.SIGKILL, stderr
    assert len(pd.read_parquet(out / "results")) == 6
    # resumed, then Ctrl-C with 1 more chunk stored and the next in flight: the finished
    # chunks are kept, the one in flight is not, and one line says how to continue
    code, stderr = _signalled("INT", 1, path, out)
    assert code == 130, stderr
    assert stderr.startswith("sensorless: sweep interrupted") and stderr.count("\n") == 1
    assert len(pd.read_parquet(out / "results")) == 8
    # the installed command resumes the rest; the summary adds up: 32 run + 8 stored, all ok
    command = [sys.executable, "-m", "sensorless", "sweep", str(path), "--out", str(out),
               "--chunk", "2", "--no-plot", "--quiet"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    assert ("40 members, 32 run" in done.stdout
            and "8 already stored; 40 ok, 0 diverged" in done.stdout), done.stdout
    study = load_study(path, validate=False)
    assert rows(read(out, study)).equals(expected)
    assert len(pd.read_parquet(out / "results")) == 40


# --- one writer per folder ----------------------------------------------------------------

def test_a_second_writer_gets_one_line_and_the_first_keeps_its_temporaries(tmp_path, capsys):
    path = write(tmp_path, REPEATED.replace("samples = 40", "samples = 2"))
    study = load_study(path)
    out = tmp_path / "out"
    first = Store(out).open(study)
    try:
        temporary = out / "results" / ".chunk-0000000-deadbeef.parquet.tmp"
        temporary.write_bytes(b"being written")  # what the first writer has in flight
        with pytest.raises(ConfigError, match=rf"being written by another sweep \(pid {os.getpid()}\)"):
            sweep(study, out, quiet=True)
        code = main(["sweep", str(path), "--out", str(out), "--no-plot", "--quiet"])
        one_line(capsys.readouterr().err, code)
        assert temporary.read_bytes() == b"being written"  # not deleted by the second
    finally:
        first.close()
    assert sweep(study, out, quiet=True)["ran"] == 2  # released: the next writer runs
    assert not list((out / "results").glob(".chunk-*"))  # and clears the dead temporaries


# --- damaged chunks -------------------------------------------------------------------------

def _damage(results):
    """Garbage, truncated, empty and a foreign Parquet table, as four chunks."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    chunks = sorted(results.glob("chunk-*.parquet"))
    chunks[0].write_bytes(os.urandom(300))
    data = chunks[1].read_bytes()
    chunks[1].write_bytes(data[: len(data) // 2])
    chunks[2].write_bytes(b"")
    pq.write_table(pa.table({"x": [1.0, 2.0]}), results / "chunk-9999999-foreign.parquet")
    return {p.name for p in chunks[:3]} | {"chunk-9999999-foreign.parquet"}


def test_damaged_chunks_are_named_left_out_by_report_and_set_aside_and_rerun(tmp_path, capsys,
                                                                               reference):
    path, expected = reference
    out = tmp_path / "out"
    study = load_study(path)
    sweep(study, out, chunk=5, quiet=True)
    damaged = _damage(out / "results")
    # report: one combined page of the readable chunks; each damaged one named in one line
    assert main(["report", str(out), "--out", str(tmp_path / "r.html")]) == 0
    err = capsys.readouterr().err.splitlines()
    named = [re.search(r"/results/(chunk-\S+\.parquet) is damaged \(", line) for line in err]
    assert sorted(m.group(1) for m in named if m) == sorted(damaged) and len(err) == 4, err
    assert all(line.startswith("sensorless: warning: ") for line in err)
    html = (tmp_path / "r.html").read_text()
    assert all(name in html for name in damaged)
    assert "25 members stored of the study's 40 in 5 chunks" in html
    assert main(["sweep-plot", str(out)]) == 0  # the figures too: drawn, the four named
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 4 and all("is damaged" in line for line in err), err
    # resume: set aside (moved, not deleted), named, their members run again
    code = main(["sweep", str(path), "--out", str(out), "--chunk", "5", "--no-plot", "--quiet"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    lines = captured.err.splitlines()
    assert len(lines) == 4 and all("is damaged" in line and "moved to damaged/" in line
                                   for line in lines), lines
    assert {p.name for p in (out / "damaged").iterdir()} == damaged
    assert "15 run" in captured.out and "25 already stored" in captured.out
    assert rows(read(out, study)).equals(expected)
    assert main(["report", str(out), "--out", str(tmp_path / "r2.html")]) == 0
    assert capsys.readouterr().err == ""


# --- the sweep report -------------------------------------------------------------------------

def test_sweep_report_has_one_summary_table_the_figures_and_the_failures(tmp_path, capsys):
    out = tmp_path / "out"
    study = load_study(write(tmp_path, WITH_FAILURE))
    sweep(study, out, chunk=1, quiet=True)  # three chunks
    frame = read(out, study)
    assert list(frame["status"]) == ["ok", "diverged", "ok"]  # the premise
    assert main(["report", str(out)]) == 0
    html = (out / "report.html").read_text()
    assert html.count("<h2>") == 1 and "chunk-" not in html  # one section, not one per chunk
    assert html.count("<h3>Summary over all members</h3>") == 1
    assert "3 members stored of the study's 3 in 3 chunks: 2 ran to the end, 1 diverged" in html
    # the table's median is the median of the members that ran to the end
    median = np.median(frame.loc[frame["status"] == "ok", "rms_force_tracking_N@run"])
    assert '<td class="l">rms_force_tracking_N@run</td><td>2</td>' in html
    assert f"<td>{median:.4g}</td>" in html
    assert html.count('<img src="data:image/png;base64,') == len(study.keep)
    assert "Members that diverged (1)" in html
    assert f"<td>{frame.loc[1, 'divergence']}</td>" in html


# --- --out that is a device, for every command ------------------------------------------------

@pytest.fixture(scope="module")
def saved_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("run") / "run"
    assert main(["run", "paper-fig2-3", "--set", "duration=0.05", "--no-plots", "--quiet",
                 "--out", str(folder)]) == 0
    return folder


@pytest.mark.skipif(os.geteuid() != 0, reason="a device node can be replaced only as root")
def test_every_command_refuses_a_device_out_and_leaves_it_a_device(tmp_path, capsys,
                                                                   monkeypatch, saved_run):
    link = tmp_path / "link.gif"
    link.symlink_to("/dev/null")
    fifo = tmp_path / "fifo.gif"
    os.mkfifo(fifo)
    node = tmp_path / "node.gif"  # a device node under a file name any command would take
    os.mknod(node, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    study = write(tmp_path, WITH_FAILURE)

    def must_not_run(*args, **kwargs):
        raise AssertionError("simulated before refusing --out")

    monkeypatch.setattr(sys.modules["sensorless.simulate"], "simulate", must_not_run)
    commands = {
        "export": ["export", str(saved_run)], "report": ["report", str(saved_run)],
        "plot": ["plot", str(saved_run)], "animate": ["animate", str(saved_run)],
        "compare": ["compare", "paper-fig2-3"], "sweep": ["sweep", str(study)],
        "run": ["run", "paper-fig2-3"], "reproduce": ["reproduce"],
    }
    for target in ("/dev/null", "/dev/full", str(link), str(fifo), str(node)):
        for name, argv in commands.items():
            code = main([*argv, "--out", target])
            err = capsys.readouterr().err
            one_line(err, code)
            # animate checks the suffix first: /dev/null is not a .gif either
            assert "--out" in err and ("cannot be written" in err or (
                name == "animate" and "allowed suffixes" in err)), (name, target, err)
    for device in ("/dev/null", "/dev/full"):
        assert stat.S_ISCHR(os.stat(device).st_mode)
    assert os.path.islink(link) and stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert stat.S_ISCHR(os.stat(node).st_mode)
    assert not list(tmp_path.glob("sweep-out*")) and not (saved_run / "report.html").exists()


def test_atomic_writes_never_replace_a_device(tmp_path):
    from sensorless.atomic import write_text

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match="it is a FIFO"):
        write_text(fifo, "x")
    assert stat.S_ISFIFO(os.stat(fifo).st_mode) and sorted(os.listdir(tmp_path)) == ["fifo"]


# --- forged result files -------------------------------------------------------------------------

def _forge(folder, change):
    """Rewrite result.npz with `change` applied, and its manifest to match."""
    from sensorless.outdir import write_manifest

    with np.load(folder / "result.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    change(arrays, folder)
    if arrays is not None and not (folder / "result.npz").stat().st_size == 0:
        np.savez(folder / "result.npz", **arrays)
    (folder / "manifest.json").unlink()
    write_manifest(folder)


FORGERIES = {
    "q with two joints": lambda a, f: a.update(q=a["q"][:, :2]),
    "t as a matrix": lambda a, f: a.update(t=a["t"][:, None]),
    "lam of another length": lambda a, f: a.update(lam=a["lam"][:-3]),
    "p_hat as text": lambda a, f: a.update(p_hat=a["p_hat"].astype(str)),
    "streamed of another size": lambda a, f: a.update(streamed=a["streamed"][:2]),
    "an object array": lambda a, f: a.update(x=np.array([{"a": 1}], dtype=object)),
    "a missing array": lambda a, f: a.pop("tau_applied"),
    "an extra array": lambda a, f: a.update(evil=np.zeros(3)),
    "NaN only": lambda a, f: a.update({k: np.full_like(v, np.nan) for k, v in a.items()
                                        if v.dtype.kind == "f"}),
    "a scalar t": lambda a, f: a.update(t=np.float64(1.0)),
}


@pytest.mark.parametrize("case", [*FORGERIES, "truncated"])
def test_forged_result_files_are_refused_in_one_line(tmp_path, capsys, saved_run, case):
    import shutil

    folder = tmp_path / "run"
    shutil.copytree(saved_run, folder)
    if case == "truncated":
        data = (folder / "result.npz").read_bytes()
        (folder / "result.npz").write_bytes(data[: len(data) // 3])
        (folder / "manifest.json").unlink()
        from sensorless.outdir import write_manifest

        write_manifest(folder)
    else:
        _forge(folder, FORGERIES[case])
    for argv in (["report", str(folder)], ["plot", str(folder)], ["export", str(folder)],
                 ["animate", str(folder)]):
        code = main(argv)
        err = capsys.readouterr().err
        one_line(err, code)
        assert "not a result.npz of sensorless" in err, (argv[0], err)
    assert sorted(p.name for p in folder.iterdir()) == sorted(p.name for p in saved_run.iterdir())


# --- sizes and options before anything is made --------------------------------------------------

HEAD = '[study]\nbase = "paper-fig2-3"\n'
HUGE = {
    "linspace of 1e9 points": (HEAD + '[axes]\n"observer.omega0" = { linspace = [10.0, 100.0, 1000000000] }\n',
                               "1000000000 members"),
    "zip of 1e8 values": (HEAD + 'combine = "zip"\n[axes]\n'
                          '"observer.omega0" = { linspace = [10.0, 100.0, 100000000] }\n'
                          '"observer.order" = { linspace = [1, 2, 100000000] }\n', "100000000 members"),
    "samples = 1e9": (HEAD + 'samples = 1000000000\n[axes]\n"model_error.seed" = { integers = [0, 9] }\n',
                      "1000000000 members"),
    "1e7 members": (HEAD + 'samples = 1000\n[axes]\n"observer.omega0" = { linspace = [10.0, 100.0, 10000] }\n'
                    '"model_error.seed" = { integers = [0, 9] }\n', "10000000 members"),
    "overflowing logspace": (HEAD + '[axes]\n"observer.omega0" = { logspace = [1.0, 400.0, 3] }\n',
                             "exponents from -308 to 308"),
    "integers beyond int64": (HEAD + 'samples = 2\n[axes]\n"model_error.seed" = { integers = [0, 100000000000000000000] }\n',
                              "from -9223372036854775808"),
    "unequal zip": (HEAD + 'combine = "zip"\n[axes]\n"observer.omega0" = [10.0, 20.0]\n'
                    '"controller.eta" = [0.1]\n', "equal length"),
}


@pytest.mark.parametrize("case", HUGE)
def test_sizes_are_refused_before_anything_is_allocated(tmp_path, capsys, case):
    text, says = HUGE[case]
    path = write(tmp_path, text)
    tracemalloc.start()
    start = time.perf_counter()
    code = main(["sweep", str(path), "--out", str(tmp_path / "out")])
    elapsed = time.perf_counter() - start
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    err = capsys.readouterr().err
    one_line(err, code)
    assert says in err, err
    if "members" in says:
        assert "at most 1000000" in err and "--max-members" in err
    # 1e9 float64 would be 8 GB; nothing proportional to the count: < 20 MB, a few s
    assert peak < 20e6 and elapsed < 30, (peak, elapsed)
    assert not (tmp_path / "out").exists()


def test_the_member_limit_is_a_setting(tmp_path, capsys):
    path = write(tmp_path, WITH_FAILURE)
    with pytest.raises(ConfigError, match=r"got '3 members'; allowed: at most 2 \(the member limit"):
        load_study(path, validate=False, max_members=2)
    assert len(load_study(path, validate=False, max_members=3).points) == 3
    code = main(["sweep", str(path), "--max-members", "2", "--out", str(tmp_path / "o")])
    one_line(capsys.readouterr().err, code)


@pytest.mark.parametrize("case, text, says", [
    ("duplicate axis", 'study:\n  base: paper-fig2-3\naxes:\n  observer.omega0: [10.0, 20.0]\n'
                       '  observer.omega0: [30.0]\n', "appears twice"),
    ("alias bomb", 'study:\n  base: paper-fig2-3\na: &a ["x", "x", "x", "x", "x", "x"]\n'
                   'b: &b [*a, *a, *a, *a, *a, *a]\nc: &c [*b, *b, *b, *b, *b, *b]\n'
                   'axes:\n  observer.omega0: [10.0]\n', "aliases"),
])
def test_yaml_studies_refuse_duplicate_keys_and_aliases(tmp_path, capsys, case, text, says):
    pytest.importorskip("yaml")
    path = write(tmp_path, text, "study.yaml")
    code = main(["sweep", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    one_line(err, code)
    assert err.startswith("sensorless: error: study: got ") and says in err, err
    assert not (tmp_path / "out").exists()


def test_run_options_are_refused_before_the_study_or_a_folder(tmp_path, capsys, monkeypatch):
    from sensorless.sweep import run

    path = write(tmp_path, WITH_FAILURE)
    out = tmp_path / "out"
    sweep(load_study(path), out, quiet=True)  # a complete folder: --workers 0 still refused

    def must_not_load(*args, **kwargs):
        raise AssertionError("read the study before checking the options")

    monkeypatch.setattr(sys.modules["sensorless.sweep.study"], "load_study", must_not_load)
    for options, says in ((["--workers", "0"], "from 1 to"),
                          (["--workers", str(run.max_workers() + 1)], "from 1 to"),
                          (["--workers", "64"], "from 1 to"),
                          (["--scheduler", "tcp://127.0.0.1"], "the port is missing"),
                          (["--scheduler", "tcp://127.0.0.1:99999"], "not a number from 0 to 65535"),
                          (["--scheduler", "127.0.0.1:8786"], "tcp://HOST:8786"),
                          (["--workers", "1", "--scheduler", "tcp://127.0.0.1:1"], "not both"),
                          (["--chunk", "0"], "from 1 to"),
                          (["--timeout", "0"], "more than 0"),
                          (["--timeout", "nan"], "more than 0")):
        for target in (out, tmp_path / "new"):
            code = main(["sweep", str(path), "--out", str(target), *options])
            err = capsys.readouterr().err
            one_line(err, code)
            assert says in err, (options, err)
    assert not (tmp_path / "new").exists()


def test_a_mujoco_sweep_is_refused_before_its_folder(tmp_path, capsys):
    path = write(tmp_path, HEAD + '[fixed]\n"plant.engine" = "mujoco"\n[axes]\n"observer.omega0" = [50.0]\n')
    code = main(["sweep", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    one_line(err, code)
    assert "plant.engine" in err or "'builtin'" in err
    assert not (tmp_path / "out").exists()


# --- Dask: bounded connection, one line -----------------------------------------------------------

class Listener:
    """A 127.0.0.1 listener that accepts and then stays silent or sends garbage."""

    def __init__(self, reply):
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        self.reply, self.stop, self.conns = reply, threading.Event(), []
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        deadline = time.monotonic() + 120  # bounded whatever the test does
        while not self.stop.is_set() and time.monotonic() < deadline:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            self.conns.append(conn)
            if self.reply:
                conn.sendall(self.reply)

    def close(self):
        self.stop.set()
        self.thread.join(5)
        for conn in self.conns:
            conn.close()
        self.sock.close()


@pytest.mark.parametrize("reply, says", [(b"", "no answer within 1 s"),
                                         (b"\xff" * 64, "not a Dask scheduler")],
                         ids=["silent", "garbage"])
def test_a_scheduler_that_is_not_one_is_refused_in_bounded_time(tmp_path, capsys, reply, says):
    pytest.importorskip("distributed")
    path = write(tmp_path, WITH_FAILURE)
    listener = Listener(reply)
    try:
        start = time.perf_counter()
        code = main(["sweep", str(path), "--out", str(tmp_path / "out"), "--scheduler",
                     listener.address, "--timeout", "1", "--quiet"])
        elapsed = time.perf_counter() - start
    finally:
        listener.close()
    err = capsys.readouterr().err
    one_line(err, code)
    assert says in err and "--scheduler" in err, err
    assert elapsed < 60 and not (tmp_path / "out").exists()


def test_a_closed_port_is_refused_in_one_line(tmp_path, capsys):
    pytest.importorskip("distributed")
    sock = socket.create_server(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    sock.close()  # nothing listens there now
    with pytest.raises(ConfigError, match="cannot connect"):
        sweep(load_study(write(tmp_path, WITH_FAILURE), validate=False), tmp_path / "out",
              scheduler=f"tcp://127.0.0.1:{port}", timeout=1.0, quiet=True)
    assert not (tmp_path / "out").exists()


def test_a_local_cluster_that_cannot_start_is_one_line(tmp_path):
    """A busy host, in small: no worker can start within 1 ms. Dask's own errors
    (AssertionError: Status.starting) and its workers' logs stay off the terminal."""
    pytest.importorskip("distributed")
    path = write(tmp_path, WITH_FAILURE)
    proc = subprocess.run([sys.executable, "-m", "sensorless", "sweep", str(path), "--out",
                           str(tmp_path / "out"), "--workers", "1", "--timeout", "0.001",
                           "--quiet"], capture_output=True, text=True, timeout=600)
    one_line(proc.stderr, proc.returncode)
    assert "the local Dask cluster did not start" in proc.stderr and "--timeout" in proc.stderr
    assert proc.stdout == "" and not (tmp_path / "out").exists()
