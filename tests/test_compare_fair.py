"""issue 17: compare runs every row with one force recovery, under ideal and
paper-realistic sensing, records every row's settings, and offers tuned presets whose
search is reproducible."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from sensorless import compare, scenarios, tuning
from sensorless.cli import main
from sensorless.simulate import prepare, simulate


def read_csv(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_one_recovery_and_the_sensing_condition_reach_every_row():
    base = scenarios.load("paper-fig2-3")
    realistic = scenarios.load("paper-realistic").sensing
    plan = compare.plan(compare.matrix(), ("ideal", "paper-realistic"), ("least-squares",))
    assert len(plan) == 2 * len(compare.matrix())
    for combination in plan:
        sc = compare.scenario_for(base, combination)
        if compare._reads_truth(combination.estimator):
            assert not hasattr(sc.observer, "force_recovery")  # the oracle reconstructs nothing
        else:
            assert sc.observer.force_recovery == "least-squares"
        expected = realistic if combination.sensing == "paper-realistic" else scenarios.load(
            "paper-fig2-3").sensing  # paper-fig2-3's own sensing is ideal
        assert sc.sensing == expected
    # 'own' keeps each kind's recovery (the equal-gain rows of earlier versions)
    own = compare.scenario_for(base, compare.Combination("momentum", "adaptive-hybrid", None, "own"))
    assert own.observer.force_recovery == "least-squares"
    eq25 = compare.scenario_for(base, compare.Combination("momentum", "adaptive-hybrid", None, "eq25"))
    assert eq25.observer.force_recovery == "eq25"
    # ideal sensing switches off what a scenario has
    on = compare.scenario_for(scenarios.load("paper-realistic"),
                              compare.Combination("gpi-k2", "adaptive-hybrid", "ideal", "eq25"))
    assert on.sensing.delay_periods == 0 and not any(on.sensing.noise_std_deg)


def test_paper_realistic_sensing_fits_an_arm_of_other_size():
    base = scenarios.load("planar-2link-line")
    sensing = compare.sensing_for(base, "paper-realistic")
    assert len(sensing.counts_per_rev) == len(sensing.noise_std_deg) == 2
    prepare(compare.scenario_for(base, compare.Combination("gpi-k2", "adaptive-hybrid",
                                                           "paper-realistic", "eq25")))


@pytest.mark.parametrize("argv, field", [
    (["--recovery", "eq26"], "--recovery"),
    (["--sensing", "perfect"], "--sensing"),
    (["--set", "observer.force_recovery=eq25"], "observer.force_recovery"),
    (["--set", "sensing.delay_periods=2"], "sensing.delay_periods"),
])
def test_compare_refuses_bad_conditions_in_one_line(tmp_path, capsys, argv, field):
    out = tmp_path / "cmp"
    with pytest.raises(SystemExit) as exit_:
        status = main(["compare", "paper-fig2-3", "--out", str(out), *argv])
        raise SystemExit(status)
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"sensorless: error: {field}: got ") and err.count("\n") == 1
    assert not out.exists()


def test_compare_shows_both_recoveries_with_each_rows_settings(tmp_path):
    """The measured example of docs/comparison.md, re-measured through compare: on
    paper-fig4-nominal-observer, settled (t >= 4 s), the same model error gives about
    -0.47 N by least squares and -4.34 N by eq. 25 for the momentum observer, and GPI k = 2
    agrees with it under either recovery."""
    out = tmp_path / "cmp"
    assert main(["compare", "paper-fig4-nominal-observer", "--estimators", "gpi-k2", "momentum",
                 "--recovery", "eq25", "least-squares", "--sensing", "ideal", "--quiet",
                 "--out", str(out)]) == 0
    rows = read_csv(out / "comparison.csv")
    assert [(r["estimator"], r["force_recovery"]) for r in rows] == [
        ("gpi-k2", "eq25"), ("momentum", "eq25"), ("gpi-k2", "least-squares"),
        ("momentum", "least-squares")]
    bias = {(r["estimator"], r["force_recovery"]): float(r["settled.mean_force_estimation_N"])
            for r in rows}
    # the docs round to 0.01 N; 0.05 N leaves room for kernel round-off changes
    assert bias["momentum", "least-squares"] == pytest.approx(-0.47, abs=0.05)
    assert bias["momentum", "eq25"] == pytest.approx(-4.34, abs=0.05)
    for recovery in ("eq25", "least-squares"):  # the observer matters little, the recovery much
        assert abs(bias["gpi-k2", recovery] - bias["momentum", recovery]) < 0.1
    for r in rows:
        settings = json.loads(r["observer_settings"])
        assert settings["force_recovery"] == r["force_recovery"] and settings["model"] == "nominal"
        assert json.loads(r["controller_settings"])["kind"] == "adaptive-hybrid"
        assert r["sensing"] == "ideal"
    momentum = json.loads(rows[1]["observer_settings"])
    assert (momentum["momentum_gain"], momentum["cutoff"]) == (100.0, 200.0)
    md = (out / "comparison.md").read_text(encoding="utf-8")
    assert "force recovery `least-squares` for every estimator" in md and "settled" in md


def test_gpi_k4_is_accepted_by_name():
    assert compare.matrix(["gpi-k4"]) == [compare.Combination("gpi-k4", compare.PAPER_CONTROLLER)]
    sc = compare.scenario_for(scenarios.load("paper-fig2-3"), compare.matrix(["gpi-k4"])[0])
    assert (sc.observer.kind, sc.observer.order) == ("gpi", 4)


# --- tuned presets -----------------------------------------------------------------------


def _independent_J(result):
    """RMS(lam - lam_des) + 1 N/mm x max tip error over t >= 0.5 s, from the run's arrays."""
    if not result.complete:
        return math.inf
    m = np.asarray(result.t) >= 0.5
    if not np.all(result.lam[m] > 0):
        return math.inf
    tip = np.hypot(result.x - result.x_des, result.y - result.y_des)[m]
    return float(np.sqrt(np.mean((result.lam - result.lam_des)[m] ** 2)) + 1e3 * np.max(tip))


def test_every_baseline_has_a_tuned_preset_that_compare_runs():
    presets = tuning.load_presets()
    tuned = {**presets["estimators"], **presets["controllers"]}
    for name in ("pd-pi", "sliding-mode", "momentum", "high-gain", "adaptive-hybrid", "gpi-k2"):
        assert name in tuned and name + "@tuned" in {**compare.ESTIMATORS, **compare.CONTROLLERS}
    assert {e["budget"] for e in tuned.values()} == {presets["budget"]}  # the same budget for all
    for name, entry in tuned.items():
        assert entry["J"] <= entry["J_default"]  # the default is gain set 0 of the search
        assert entry["J"] == min(e["J"] for e in entry["evaluated"])
    # compare builds every tuned row
    base = scenarios.load("paper-fig2-3")
    for name in presets["estimators"]:
        prepare(compare.scenario_for(base, compare.Combination(name + "@tuned", "adaptive-hybrid")))
    for name in presets["controllers"]:
        prepare(compare.scenario_for(base, compare.Combination("gpi-k2", name + "@tuned")))


@pytest.mark.parametrize("method", ["pd-pi", "momentum"])
def test_a_stored_preset_reproduces_its_score(method):
    """The stored J of a preset is what its gains give, recomputed here from full runs."""
    entry = {**tuning.load_presets()["estimators"], **tuning.load_presets()["controllers"]}[method]
    runs = {}
    for condition in tuning.CONDITIONS:
        for name in tuning.SCENARIOS:
            runs[f"{condition}/{name}"] = _independent_J(simulate(
                tuning.scenario(method, entry["gains"], name, condition)))
    for key, J in runs.items():
        # same samples as the search's streamed windows; the kernels' round-off changed since
        # the search (main's loop-speed work): measured up to 3e-4 relative after that merge
        assert J == pytest.approx(entry["J_per_run"][key], rel=2e-3)
    assert np.mean(list(runs.values())) == pytest.approx(entry["J"], rel=2e-3)


def test_a_tiny_search_picks_the_best_gain_set_it_evaluated(tmp_path):
    out = tmp_path / "presets.json"
    assert tuning.main(["--out", str(out), "--methods", "gpi-k2", "--budget", "3",
                        "--duration", "1.0", "--scenarios", "paper-fig2-3"]) == 0
    doc = json.loads(out.read_text())
    entry = doc["estimators"]["gpi-k2"]
    scores = [e["J"] for e in entry["evaluated"]]
    assert len(scores) == 3 and entry["J"] == min(scores) and entry["J_default"] == scores[0]
    assert entry["evaluated"][0]["gains"] == {"omega0": 50.0}  # the default comes first
    # each J is the one a direct run gives
    for e in entry["evaluated"]:
        J = np.mean([_independent_J(simulate(tuning.scenario("gpi-k2", e["gains"], "paper-fig2-3",
                                                              c, duration=1.0)))
                     for c in tuning.CONDITIONS])
        assert J == pytest.approx(e["J"], rel=1e-6)
    assert entry["settings"]["force_recovery"] == tuning.RECOVERY
