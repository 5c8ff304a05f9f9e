"""`sensorless compare`: the matrix, the metrics it reports, the files it writes, and how it
reports a combination that diverges or cannot run."""

from __future__ import annotations

import csv
from types import SimpleNamespace

import numpy as np
import pytest

from sensorless import ConfigError, compare, controllers, scenarios
from sensorless.cli import main
from sensorless.configio import dumps_scenario
from sensorless.compare import (
    PAPER_CONTROLLER,
    PAPER_ESTIMATOR,
    Combination,
    estimators,
    matrix,
    scenario_for,
)
from sensorless.metrics import comparison_metrics
from sensorless.simulate import simulate


def read_csv(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


# --- the matrix --------------------------------------------------------------------------


def test_default_matrix_is_every_estimator_and_every_controller_once():
    combos = matrix()
    with_paper = [c.estimator for c in combos if c.controller == PAPER_CONTROLLER]
    with_gpi = [c.controller for c in combos if c.estimator == PAPER_ESTIMATOR]
    # k = 4 only by name, equal-gain and tuned
    default_estimators = [e for e in estimators() if not e.startswith("gpi-k4")]
    assert sorted(with_paper) == sorted(default_estimators)
    # every controller kind, at equal gains and tuned
    assert sorted(with_gpi) == sorted(compare.controller_rows())
    assert set(controllers.task_free()) <= set(with_gpi)
    assert {c + "@tuned" for c in ("pd-pi", "sliding-mode", "adaptive-hybrid")} <= set(with_gpi)
    assert {"momentum@tuned", "high-gain@tuned", "gpi-k2@tuned"} <= set(with_paper)
    assert len(combos) == len(set(combos)) == len(default_estimators) + len(with_gpi) - 1
    assert {"gpi-k1", "gpi-k2", "gpi-k3", "gpi-k4", "oracle", "momentum", "high-gain"} <= set(estimators())
    assert matrix(["gpi-k4"]) == [Combination("gpi-k4", PAPER_CONTROLLER)]


def test_both_lists_give_every_pair_and_unknown_names_are_refused():
    combos = matrix(["momentum", "oracle"], ["pd-pi", "sliding-mode", "adaptive-hybrid"])
    assert len(combos) == 6
    assert Combination("oracle", "pd-pi") in combos
    assert matrix(["momentum"]) == [Combination("momentum", PAPER_CONTROLLER)]
    assert matrix(None, ["pd-pi"]) == [Combination(PAPER_ESTIMATOR, "pd-pi")]
    with pytest.raises(ConfigError, match="--estimators"):
        matrix(["kalman"])


def test_scenario_for_changes_only_the_observer_kind_order_and_the_controller():
    base = scenarios.load("paper-fig4")
    sc = scenario_for(base, Combination("gpi-k3", "pd-pi"))
    assert (sc.observer.kind, sc.observer.order, sc.controller.kind) == ("gpi", 3, "pd-pi")
    assert sc.observer.model == base.observer.model  # the scenario's model, never swapped
    # the scenario's gains carried over: omitted (designed / the paper's at prepare) stays
    # omitted, except that pd-pi reads an omitted K_d as the paper's
    from sensorless.controllers.adaptive_hybrid import PAPER_K_D

    assert sc.plant == base.plant
    assert sc.controller.K_d == (base.controller.K_d or tuple(PAPER_K_D))


def test_comparison_metrics_on_signals_with_known_values():
    """RMS / max of hand-made signals: a sine of amplitude A has RMS A / sqrt(2)."""
    t = np.arange(0.0, 2.0, 1e-3)
    A = 3.0
    wave = A * np.sin(2 * np.pi * 5.0 * t)  # whole periods in [0.5, 2)
    zeros = np.zeros_like(t)
    fake = SimpleNamespace(
        t=t, lam=60.0 + wave, lam_des=np.full_like(t, 60.0), lam_hat=60.0 + 2 * wave,
        x=0.3 + 1e-3 * np.ones_like(t), x_des=np.full_like(t, 0.3), y=zeros, y_des=zeros,
        phi_tool=np.radians(0.5) * np.ones_like(t), phi_tool_des=zeros,
        qd=np.zeros((len(t), 3)), qd_hat=np.column_stack([zeros, 0.2 * np.ones_like(t), zeros]),
        tau=np.column_stack([3.0 * np.ones_like(t), 4.0 * np.ones_like(t), zeros]))
    m = comparison_metrics(fake, 0.5)
    # sampled sine over whole periods: the RMS is exact up to rounding
    assert m["rms_force_tracking_N"] == pytest.approx(A / np.sqrt(2), rel=1e-9)
    assert m["max_abs_force_tracking_N"] == pytest.approx(A, rel=1e-6)  # the peak is sampled
    assert m["rms_force_estimation_N"] == pytest.approx(A / np.sqrt(2), rel=1e-9)
    assert m["rms_tip_position_error_mm"] == pytest.approx(1.0)
    assert m["max_abs_orientation_error_deg"] == pytest.approx(0.5)
    assert m["rms_velocity_estimation_rad_s"] == pytest.approx(0.2)
    assert m["rms_torque_Nm"] == pytest.approx(5.0) and m["peak_torque_Nm"] == pytest.approx(5.0)
    assert m["samples"] == 1500
    assert comparison_metrics(fake, 5.0)["samples"] == 0  # a window after the end is empty


# --- the command end to end --------------------------------------------------------------


def test_compare_cli_writes_the_files(tmp_path, capsys):
    out = tmp_path / "cmp"
    status = main(["compare", "paper-fig4", "--set", "duration=3.0", "--out", str(out)])
    assert status == 0
    for name in ("comparison.csv", "comparison.md", "force_tracking.png", "force_estimation.png"):
        assert (out / name).stat().st_size > 0
    assert (out / "force_tracking.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = read_csv(out / "comparison.csv")
    # every pair under ideal, then paper-realistic sensing, with eq. 25 for every row
    assert [(r["estimator"], r["controller"], r["sensing"]) for r in rows] == [
        (c.estimator, c.controller, s) for s in ("ideal", "paper-realistic") for c in matrix()]
    assert {r["force_recovery"] for r in rows} == {"eq25", "-"}  # '-': the oracle
    assert all(r["status"] == "complete" and r["in_contact"] == "true" for r in rows)
    # the scenario's model, but "identified" for the rows with identification (issue 13)
    assert all(r["observer_model"] == ("identified" if r["estimator"].startswith("identified-")
                                       else "-" if r["estimator"] == "oracle" else "true")
               for r in rows)
    # the CSV's figures are those of a direct run, computed here from its arrays
    direct = simulate(scenarios.load("paper-fig4", ["duration=3.0"]))
    paper = next(r for r in rows if (r["estimator"], r["controller"], r["sensing"])
                 == ("gpi-k2", PAPER_CONTROLLER, "ideal"))
    after = direct.t >= 0.5
    change = (direct.t >= 2.5) & (direct.t < 3.5)
    err = np.abs(direct.lam - direct.lam_des)
    assert float(paper["after_startup.max_abs_force_tracking_N"]) == np.max(err[after])
    assert float(paper["after_change.max_abs_force_tracking_N"]) == np.max(err[change])
    md = (out / "comparison.md").read_text(encoding="utf-8")
    assert "### t ≥ 0.5 s" in md and "the second after the parameter change" in md
    assert "oracle (ideal sensors)" in md and "`true`" in md
    assert md in capsys.readouterr().out  # the table is also printed


def test_a_diverging_combination_is_reported_not_dropped(tmp_path, capsys):
    """pd-pi with a 40x force gain is unstable with the observer's lag; the paper's
    controller has no force_kp (compare drops the settings a kind does not have) and
    completes."""
    out = tmp_path / "div"
    # force_kp is a setting of pd-pi: a scenario whose controller is pd-pi carries it, and
    # compare varies the kind (keeping the settings each kind has)
    base = tmp_path / "pd-pi.toml"
    base.write_text(dumps_scenario(scenarios.load("paper-fig2-3", [
        "duration=1.0", "controller.kind=pd-pi", "controller.force_kp=20.0"])))
    status = main(["compare", str(base), "--controllers", "adaptive-hybrid", "pd-pi",
                   "--out", str(out)])
    assert status == 0  # a diverged combination is a result, not an error of the command
    rows = {r["controller"]: r for r in read_csv(out / "comparison.csv")}
    assert rows["adaptive-hybrid"]["status"] == "complete"
    assert rows["pd-pi"]["status"] == "diverged"
    diverged_at = float(rows["pd-pi"]["diverged_at_s"])
    assert 0.0 < diverged_at < 1.0
    md = (out / "comparison.md").read_text(encoding="utf-8")
    assert f"diverged at {diverged_at:.3f} s" in md
    assert "beyond plant.max_joint_speed" in md  # the Result's status line is kept
    assert "pd-pi" in capsys.readouterr().err


def test_an_incompatible_combination_is_reported_as_not_run(tmp_path):
    out = tmp_path / "nr"
    main(["compare", "paper-fig2-3", "--controllers", "adaptive-hybrid", "fixed-parameter",
          "--set", "duration=0.6", "--set", 'observer.model="adaptive"', "--out", str(out)])
    rows = {r["controller"]: r for r in read_csv(out / "comparison.csv")}
    assert rows["adaptive-hybrid"]["status"] == "complete"
    assert rows["fixed-parameter"]["status"] == "not run"


def test_compare_refuses_an_unknown_estimator(tmp_path, capsys):
    assert main(["compare", "paper-fig2-3", "--estimators", "kalman", "--out", str(tmp_path)]) == 2
    assert "--estimators" in capsys.readouterr().err
