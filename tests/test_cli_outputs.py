"""What the command line records and prints: provenance in run.json, metrics.json from
`run`, --version, --quiet, --json, the cold-cache notice, progress, and --help's content."""

from __future__ import annotations

import datetime
import hashlib
import json
import platform

import numba
import numpy as np
import pytest

import sensorless
from sensorless import _numba_cache, cli
from sensorless.cli import main
from sensorless.metrics import summary
from sensorless.results import Result

SHORT = ["--set", "duration=0.3", "--set", "controller.eta=0.03"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "run"
    assert main(["run", "paper-fig2-3", "--out", str(out), "--quiet", *SHORT]) == 0
    return out


def test_run_json_records_command_overrides_time_versions_and_scenario_hash(run_dir):
    before = datetime.datetime.now(datetime.timezone.utc)
    prov = json.loads((run_dir / "run.json").read_text())["provenance"]
    assert prov["command_line"] == ("sensorless run paper-fig2-3 --out " + str(run_dir)
                                    + " --quiet " + " ".join(SHORT))
    assert prov["overrides"] == ["duration=0.3", "controller.eta=0.03"]
    when = datetime.datetime.fromisoformat(prov["utc_time"])
    assert when.utcoffset() == datetime.timedelta(0)
    assert before - datetime.timedelta(minutes=30) < when <= before  # written by this module's run
    assert prov["numpy"] == np.__version__ and prov["numba"] == numba.__version__
    assert prov["python"] == platform.python_version() and prov["platform"] == platform.platform()
    assert prov["version"] == sensorless.cli._version() and prov["git_revision"]
    digest = hashlib.sha256((run_dir / "scenario.toml").read_bytes()).hexdigest()
    assert prov["scenario_sha256"] == digest


def test_saved_description_names_the_overrides(run_dir):
    scenario = Result.load(run_dir).scenario
    assert scenario.controller.eta == 0.03
    assert scenario.description.endswith("(overrides: duration=0.3, controller.eta=0.03)")


def test_run_writes_metrics_json_shaped_like_reproduce(run_dir):
    metrics = json.loads((run_dir / "metrics.json").read_text())
    expected = json.loads(json.dumps(summary(Result.load(run_dir))))  # same keys, same values
    assert metrics == expected
    assert [w["window"] for w in metrics["windows"]] == [[0.0, 0.5]]  # the run ends at 0.3 s
    assert metrics["windows"][0]["samples"] == 301  # t = 0 .. 0.3 s at 1 kHz, end included


def test_quiet_prints_nothing_and_json_prints_one_parsable_summary(tmp_path, capsys):
    assert main(["run", "paper-fig2-3", "--out", str(tmp_path / "q"), "--quiet", *SHORT]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""
    assert main(["run", "paper-fig2-3", "--out", str(tmp_path / "j"), "--json", *SHORT]) == 0
    summary_ = json.loads(capsys.readouterr().out)
    saved = json.loads((tmp_path / "j" / "metrics.json").read_text())
    assert summary_["complete"] is True and summary_["metrics"] == saved
    assert summary_["out"] == str(tmp_path / "j")


def test_compare_json_is_machine_readable(tmp_path, capsys):
    assert main(["compare", "paper-fig2-3", "--estimators", "gpi-k2", "--json", "--set",
                 "duration=0.6", "--out", str(tmp_path)]) == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    row, realistic = data["rows"]  # ideal, then paper-realistic sensing
    assert (row["estimator"], row["controller"], row["status"]) == ("gpi-k2", "adaptive-hybrid",
                                                                    "complete")
    assert (row["sensing"], realistic["sensing"], row["force_recovery"]) == (
        "ideal", "paper-realistic", "eq25")
    assert row["observer_settings"]["order"] == 2  # the row's full settings
    assert row["metrics"]["after_startup"]["end"] is None  # inf has no JSON form
    assert row["metrics"]["after_startup"]["samples"] == 101  # t = 0.5 .. 0.6 s inclusive


def test_cold_cache_is_announced_once_on_stderr(tmp_path, monkeypatch, capsys):
    assert _numba_cache.is_cold(tmp_path)
    assert not _numba_cache.is_cold(sensorless.NUMBA_CACHE)  # the suite has compiled the loop
    monkeypatch.setattr(sensorless, "NUMBA_CACHE", tmp_path)
    loud, quiet = type("Args", (), {"quiet": False})(), type("Args", (), {"quiet": True})()
    cli.announce_compilation(loud)  # stderr captured, not a terminal: diagnostics stay first
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(cli, "stderr_is_terminal", lambda: True)
    cli.announce_compilation(loud)
    assert capsys.readouterr().err == "compiling the closed loop (first run only, about 20 s)\n"
    cli.announce_compilation(quiet)
    assert capsys.readouterr().err == ""


def test_a_mistake_on_a_cold_cache_still_gets_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sensorless, "NUMBA_CACHE", tmp_path)  # looks cold
    monkeypatch.setattr(cli, "stderr_is_terminal", lambda: True)
    assert main(["run", "paper-fig2-3", "--set", "observer.order=7", "--out",
                 str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sensorless: error: observer.order: got 7") and err.count("\n") == 1
    assert not (tmp_path / "x").exists()


def test_version_and_help(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0 and capsys.readouterr().out == f"sensorless {cli._version()}\n"
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = capsys.readouterr().out
    assert "YAML" in text and "Euclidean distance" in " ".join(text.split())
    with pytest.raises(SystemExit):
        main(["compare", "--help"])
    text = capsys.readouterr().out
    from sensorless import compare, controllers

    for name in [*compare.estimators(), *controllers.task_free()]:
        assert name in text


def test_reproduce_reports_progress_and_prints_json(tmp_path, capsys):
    from sensorless import scenarios

    out = tmp_path / "paper"
    assert main(["reproduce", "--out", str(out), "--json"]) == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)  # nothing but the JSON on stdout
    assert list(data["metrics"]) == [*scenarios.PAPER, "spec_reference", "identification"]
    assert data["metrics"] == json.loads((out / "metrics.json").read_text())
    for i, name in enumerate(scenarios.PAPER):
        assert f"[{i + 1}/{len(scenarios.PAPER)}] running {name}\n" in captured.err
        prov = json.loads((out / name / "run.json").read_text())["provenance"]
        assert prov["command_line"] == f"sensorless reproduce --out {out} --json"
    # the paper's Fig. 4 window after the change, as spec §9 reports it (0.87 N; our run
    # reproduces it to the printed precision, README)
    window = data["metrics"]["paper-fig4"]["windows"][2]
    assert window["window"] == [2.5, 3.5]
    assert window["max_abs_force_estimation_N"] == pytest.approx(0.87, abs=0.01)
