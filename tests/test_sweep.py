"""`sensorless sweep` (issue 14): studies validated up front, members stored chunk by chunk,
identical to simulate() member by member, locally and on a real Dask cluster, resumable
after kill -9 at any moment, with one-line errors for bad study files.

Members are short (duration 0.5 s or less) so that the suite stays fast; the physics is
the same closed loop, so equality with simulate() holds whatever the duration.
"""

from __future__ import annotations

import itertools
import multiprocessing
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sensorless import scenarios
from sensorless.configio import dumps_scenario
from sensorless.metrics import SPEC_WINDOWS, from_streamed, window_table
from sensorless.simulate import simulate
from sensorless.sweep import load_study, read, sweep, sweep_plot
from sensorless.sweep.study import member_hash

OMEGA0 = (20.0, 50.0, 100.0, 200.0)
NOISE = (0.0, 0.001, 0.01)
KEEP = ("rms_force_tracking_N", "max_abs_force_estimation_N", "max_tip_position_error_mm")

GRID = f"""
[study]
base = "paper-fig2-3"
keep = {list(KEEP)!r}
[fixed]
duration = 0.5
[axes]
"observer.omega0" = {list(OMEGA0)!r}
"sensing.noise_std_deg" = {{ values = {list(NOISE)!r}, per_joint = true }}
""".replace("'", '"')


def write(tmp_path, text, name="study.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def expected_row(omega0, noise):
    """The member's scenario built by hand (as --set would), its hash and its metrics
    from simulate(): streamed (what the loop accumulates) and from the time series."""
    scenario = scenarios.load("paper-fig2-3", ["duration=0.5", f"observer.omega0={omega0!r}",
                                               f"sensing.noise_std_deg=[{noise!r}, {noise!r}, {noise!r}]"])
    result = simulate(scenario)
    streamed = from_streamed(result.streamed, SPEC_WINDOWS, end_time=float(result.t[-1]))
    return scenario, result, streamed


def check_against_simulate(frame):
    """Every (omega0, noise) once, each figure identical to simulate()'s."""
    assert sorted(zip(frame["observer.omega0"], frame["sensing.noise_std_deg"])) == \
        sorted(itertools.product(OMEGA0, NOISE))
    for _, row in frame.iterrows():
        scenario, result, streamed = expected_row(row["observer.omega0"], row["sensing.noise_std_deg"])
        assert row["hash"] == member_hash(scenario)
        assert row["status"] == "ok" and row["t_end_s"] == float(result.t[-1])
        series = {tuple(r["window"]): r for r in window_table(result)}
        for r in streamed:
            label = f"{r['window'][0]:g}-{r['window'][1]:g}"
            for name in KEEP:
                # the same compiled loop on the same inputs: bit for bit
                assert row[f"{name}@{label}"] == r[name], (name, label)
                # and the time-series figures agree to round-off (sums in another order)
                assert row[f"{name}@{label}"] == pytest.approx(series[tuple(r["window"])][name],
                                                               rel=1e-9, abs=1e-12)
        for name in KEEP:  # windows past the run's end hold no samples
            later = [w for w in SPEC_WINDOWS if w[0] > float(result.t[-1])]
            assert all(np.isnan(row[f"{name}@{w[0]:g}-{w[1]:g}"]) for w in later)


# --- a real Dask cluster ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def dask_client():
    distributed = pytest.importorskip("distributed")
    from sensorless.sweep.run import local_cluster

    cluster, _ = local_cluster(2)
    client = distributed.Client(cluster)
    yield client
    client.close()
    cluster.close()


def test_grid_on_a_dask_cluster_gives_simulates_metrics(tmp_path, dask_client):
    study = load_study(write(tmp_path, GRID))
    assert len(study.points) == 12
    stats = sweep(study, tmp_path / "out", client=dask_client, chunk=3, quiet=True)
    assert stats["ran"] == 12 and stats["chunks"] == 4
    assert len(dask_client.nthreads()) == 2  # two worker processes did the work
    frame = pd.read_parquet(tmp_path / "out" / "results")  # the reading, as is
    assert len(frame) == 12
    check_against_simulate(frame)
    # rerun into the same folder: everything is stored already, nothing runs
    assert sweep(load_study(write(tmp_path, GRID)), tmp_path / "out", client=dask_client,
                 quiet=True)["ran"] == 0
    # --scheduler tcp://HOST:PORT: the same cluster by its address gives the same table
    address = dask_client.scheduler.address
    # the local cluster listens on loopback only
    assert all(a.startswith("tcp://127.0.0.1:") for a in [address, *dask_client.nthreads()])
    assert sweep(study, tmp_path / "by-address", scheduler=address, quiet=True)["ran"] == 12
    pd.testing.assert_frame_equal(read(tmp_path / "out"), read(tmp_path / "by-address"))


def test_without_dask_the_message_is_one_line(tmp_path, monkeypatch):
    from sensorless import ConfigError

    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    study = load_study(write(tmp_path, GRID), validate=False)
    with pytest.raises(ConfigError, match=r"pip install 'sensorless\[dask\]'"):
        sweep(study, tmp_path / "out", workers=2, quiet=True)


def test_a_worker_killed_mid_chunk_has_its_chunk_retried(tmp_path, dask_client):
    # 8 chunks of 6 members of 1 s (a few tens of ms per chunk): kill the worker that is
    # running one as soon as the scheduler reports a chunk in progress
    text = GRID.replace("duration = 0.5", "duration = 1.0").replace(
        f"{list(OMEGA0)!r}", "{ linspace = [20.0, 200.0, 16] }")
    study = load_study(write(tmp_path, text))
    killed = []

    def kill_a_busy_worker():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not killed:
            busy = [w for w, tasks in dask_client.processing().items() if tasks]
            if busy:
                pid = dask_client.run(os.getpid, workers=busy[:1])[busy[0]]
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
            time.sleep(0.005)

    killer = threading.Thread(target=kill_a_busy_worker)
    killer.start()
    stats = sweep(study, tmp_path / "out", client=dask_client, chunk=6, quiet=True)
    killer.join()
    assert killed, "no chunk was seen in progress"
    frame = read(tmp_path / "out")
    assert stats["ran"] == 48 and list(frame["member"]) == list(range(48))
    assert (frame["status"] == "ok").all()
    # the retried members carry the same figures as a local run of them
    local = sweep(load_study(write(tmp_path, text)), tmp_path / "local", chunk=48, quiet=True)
    assert local["ran"] == 48
    pd.testing.assert_frame_equal(frame, read(tmp_path / "local"))


# --- study files ------------------------------------------------------------------------------

def test_grid_zip_and_random_members(tmp_path):
    grid = load_study(write(tmp_path, GRID), validate=False)
    assert grid.points == list(itertools.product(OMEGA0, NOISE))
    zipped = load_study(write(tmp_path, GRID.replace('keep =', 'combine = "zip"\nkeep =').replace(
        f"{list(OMEGA0)!r}", "[20.0, 50.0, 100.0]")), validate=False)
    assert zipped.points == list(zip((20.0, 50.0, 100.0), NOISE))
    mc = """
[study]
base = "paper-fig2-3"
samples = 1000
seed = 7
[axes]
"observer.omega0" = [40.0, 60.0]
"model_error.seed" = { integers = [3, 5] }
"model_error.relative" = { uniform = [0.0, 0.1] }
"trajectory.duration" = { normal = [2.0, 0.1] }
"controller.eta" = { loguniform = [0.01, 1.0] }
"""
    study = load_study(write(tmp_path, mc), validate=False)
    points = np.array(study.points)
    assert len(points) == 2000  # 2 values x 1000 samples
    assert set(points[:, 0]) == {40.0, 60.0} and set(points[:, 1]) == {3, 4, 5}  # both ends
    # 2000 draws: the standard error of a mean is std / 45; bounds at ~5 standard errors
    assert 0.0 <= points[:, 2].min() and points[:, 2].max() <= 0.1
    assert abs(points[:, 2].mean() - 0.05) < 0.0035  # std 0.029
    assert abs(points[:, 3].mean() - 2.0) < 0.012 and abs(points[:, 3].std() - 0.1) < 0.01
    assert abs(np.log(points[:, 4]).mean() - np.log(0.1)) < 0.15  # uniform in log, std 1.33
    again = load_study(write(tmp_path, mc), validate=False)
    assert again.points == study.points and again.hashes == study.hashes  # seeded
    other = load_study(write(tmp_path, mc.replace("seed = 7", "seed = 8")), validate=False)
    assert other.points != study.points
    # the hash is that of the resolved scenario: equal members, equal hashes
    assert study.hashes[0] == member_hash(study.scenarios[0])
    assert dumps_scenario(study.scenarios[0]) != dumps_scenario(study.scenarios[1])
    # members keep their unvaried sections shared (memory, issue 14's 10,000 members), yet
    # each dumps exactly as the member resolved on its own from the base and its axis values
    from sensorless.configio import apply_overrides
    from sensorless.scenarios import load
    from sensorless.sweep.study import _member_overrides, _toml

    base = load(study.base, [f"{k}={_toml(v)}" for k, v in study.fixed.items()])
    for i in (0, 1, 1999):
        alone = apply_overrides(base, _member_overrides(study, study.points[i]))
        assert dumps_scenario(study.scenarios[i]) == dumps_scenario(alone)
        assert study.hashes[i] == member_hash(alone)
    assert study.scenarios[0].surface is study.scenarios[1999].surface
    assert study.scenarios[0].plant is study.scenarios[1].plant


BAD = {
    "unknown setting": ('"observer.omeg0" = [10.0]', "axes.observer.omeg0", "did you mean"),
    "empty axis": ('"observer.omega0" = []', "axes.observer.omega0.values", "non-empty"),
    "value out of range": ('"observer.omega0" = [50.0, 5000.0]', "axes.observer.omega0",
                           "member 1"),
    "wrong type": ('"observer.omega0" = ["fast"]', "axes.observer.omega0", "expected a number"),
    "wrong type of spec": ('"observer.omega0" = { linspace = [10, 100] }',
                           "axes.observer.omega0.linspace", "[first, last, count]"),
    "random axis without samples": ('"model_error.seed" = { integers = [0, 9] }',
                                    "axes.model_error.seed", "samples > 0"),
    "unknown metric": ('"observer.omega0" = [10.0]\n[study]\nkeep = ["rms_force_N"]', None, None),
}


@pytest.fixture(scope="module")
def bad_runs(tmp_path_factory):
    """Every bad study through the CLI, in subprocesses started together (they are slow to
    start, not to run): case -> (completed process, its --out folder)."""
    runs = {}
    for i, (case, (axes, _, _)) in enumerate(BAD.items()):
        folder = tmp_path_factory.mktemp(f"bad{i}")
        if case == "unknown metric":
            text = ('[study]\nbase = "paper-fig2-3"\nkeep = ["rms_force_N"]\n[axes]\n'
                    '"observer.omega0" = [10.0]\n')
        else:
            text = f'[study]\nbase = "paper-fig2-3"\n[fixed]\nduration = 0.2\n[axes]\n{axes}\n'
        out = folder / "out"
        proc = subprocess.Popen([sys.executable, "-m", "sensorless", "sweep",
                                 str(write(folder, text)), "--out", str(out)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        runs[case] = (proc, out)
    done = {}
    for case, (proc, out) in runs.items():
        stdout, stderr = proc.communicate(timeout=300)
        done[case] = (proc.returncode, stdout, stderr, out)
    return done


@pytest.mark.parametrize("case", BAD)
def test_bad_study_file_is_one_line_and_exit_2(bad_runs, case):
    _, field, says = BAD[case]
    if case == "unknown metric":
        field, says = "study.keep", "unknown metric"
    returncode, stdout, stderr, out = bad_runs[case]
    proc = subprocess.CompletedProcess([], returncode, stdout, stderr)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.startswith(f"sensorless: error: {field}: got "), proc.stderr
    assert says in proc.stderr and proc.stdout == ""
    assert not out.exists()  # nothing left on disk


# --- kill -9 ----------------------------------------------------------------------------------

KILLED = """
[study]
base = "paper-fig2-3"
keep = ["rms_force_tracking_N"]
[fixed]
duration = 0.1
[axes]
"observer.omega0" = { linspace = [20.0, 200.0, 60] }
"""


def check_readable_and_consistent(directory, reference):
    """What a reader sees after a kill: whole chunks only, each member once, right figures."""
    results = directory / "results"
    if not any(results.glob("chunk-*.parquet")):
        return 0
    frame = pd.read_parquet(results)  # must not choke, whatever moment the kill came at
    assert frame["member"].is_unique
    merged = frame.merge(reference, on="member", suffixes=("", "_ref"))
    assert len(merged) == len(frame)
    assert (merged["hash"] == merged["hash_ref"]).all()
    assert (merged["rms_force_tracking_N@run"] == merged["rms_force_tracking_N@run_ref"]).all()
    return len(frame)


def test_kill_loop_loses_only_chunks_in_flight(tmp_path):
    path = write(tmp_path, KILLED)
    reference = sweep(load_study(path), tmp_path / "ref", chunk=60, quiet=True)
    assert reference["ran"] == 60
    reference = read(tmp_path / "ref")[["member", "hash", "rms_force_tracking_N@run"]]
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["sweep_child"])
    import sweep_child

    rng = np.random.default_rng(14)
    kills, folders = 0, 0
    while kills < 29:  # kill -9 at random moments; a folder that got complete is replaced
        folders += 1
        out, stored = tmp_path / f"killed{folders}", [0]
        while stored[-1] < 60 and kills < 29:
            child = context.Process(target=sweep_child.sweep_into, args=(path, out, 2))
            child.start()
            child.join(rng.uniform(0.0, 0.5))  # a random moment: starting, running or writing
            if child.exitcode is None:
                os.kill(child.pid, signal.SIGKILL)
                kills += 1
            child.join()
            stored.append(check_readable_and_consistent(out, reference))
        assert stored == sorted(stored)  # a kill never loses a finished chunk
        assert folders < 20, "the sweeps keep ending before they are killed"
    # the rerun completes what is missing, and only that
    final = sweep(load_study(path), out, chunk=2, quiet=True)
    assert final["skipped"] == stored[-1] and final["ran"] == 60 - stored[-1]
    assert check_readable_and_consistent(out, reference) == 60
    assert not list((out / "results").glob(".*"))  # stale temporaries were cleared


@pytest.mark.slow  # a sweep process started and killed, then resumed
def test_cli_resumes_after_kill_9(tmp_path):
    path = write(tmp_path, KILLED)
    out = tmp_path / "out"
    command = [sys.executable, "-m", "sensorless", "sweep", str(path), "--out", str(out),
               "--chunk", "2", "--no-plot"]
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:  # kill -9 once a few chunks are stored (however long a busy machine takes to start)
        while len(list((out / "results").glob("chunk-*.parquet"))) < 4 and proc.poll() is None:
            time.sleep(0.01)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the sweep ended before it was killed"
    before = len(pd.read_parquet(out / "results"))
    assert 8 <= before < 60  # at least the 4 chunks seen, not all 30
    done = subprocess.run(command + ["--quiet"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"{60 - before} run" in done.stdout and f"{before} already stored" in done.stdout
    assert done.stderr == ""  # --quiet: no progress bar
    frame = read(out)
    assert list(frame["member"]) == list(range(60)) and (frame["status"] == "ok").all()


# --- figures ----------------------------------------------------------------------------------

def test_figures_for_one_axis_two_axes_and_monte_carlo(tmp_path):
    one = GRID.replace(', per_joint = true', ', per_joint = true').replace(
        "[0.0, 0.001, 0.01]", "[0.0]")
    mc = ('[study]\nbase = "paper-fig2-3"\nsamples = 6\nseed = 1\nkeep = ["rms_force_tracking_N"]\n'
          '[fixed]\nduration = 0.2\n"model_error.relative" = 0.1\n[axes]\n'
          '"model_error.seed" = { integers = [0, 1000000] }\n')
    for name, text, fmt, magic in (("one", one, "png", b"\x89PNG"), ("two", GRID, "pdf", b"%PDF"),
                                   ("mc", mc, "svg", b"<?xml")):
        study = load_study(write(tmp_path, text, f"{name}.toml"))
        sweep(study, tmp_path / name, quiet=True)
        paths = sweep_plot(tmp_path / name, fmt=fmt)
        assert [p.name for p in paths] == [f"{k}_at_run.{fmt}" for k in study.keep]
        assert all(p.read_bytes().startswith(magic) for p in paths)


def test_a_folder_holding_another_study_is_refused(tmp_path):
    from sensorless import ConfigError
    from sensorless.sweep.store import Store

    Store(tmp_path / "out").open(load_study(write(tmp_path, GRID), validate=False)).close()
    other = load_study(write(tmp_path, GRID.replace('"max_tip_position_error_mm"', '"min_lam_N"')),
                       validate=False)
    with pytest.raises(ConfigError, match="holds the results of another study"):
        Store(tmp_path / "out").open(other)
    # more values on an axis is the same study, grown: the members whose index and hash
    # are unchanged are kept, the others run again
    grown = load_study(write(tmp_path, GRID.replace("200.0]", "200.0, 300.0]")), validate=False)
    assert len(grown.points) == 15
    with Store(tmp_path / "out").open(grown):
        pass
