"""The planar n-link arm in the closed loop, and every registered kind through the loop.

Physics: the A465 built as a planar arm from its physical link values runs paper-fig2-3 as
the closed-form A465 does; the planar scenarios track force and position with measured
bounds.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sensorless import controllers, forces, moves, observers, scenarios
from sensorless.kinds import with_kind
from sensorless.metrics import window_table
from sensorless.robots.planar import crs_a465_config
from sensorless.simulate import simulate


def _without_adaptation(sc):
    # the two robots' parameter vectors differ (15 closed-form groups vs 5 n = 15 planar
    # link parameters), so only with Gamma_inv = 0 do both controllers hold the same model;
    # K_d and L the paper's (spec §8) on both, which a planar arm would otherwise design
    from sensorless.controllers.adaptive_hybrid import PAPER_K_D, PAPER_L

    return dataclasses.replace(sc, controller=dataclasses.replace(
        sc.controller, K_d=tuple(PAPER_K_D), L=tuple(PAPER_L), Gamma_inv=(0.0,) * 15))


def test_a465_as_planar_arm_reproduces_paper_fig2_3():
    base = _without_adaptation(scenarios.load("paper-fig2-3"))
    closed_form = simulate(base)
    planar = simulate(dataclasses.replace(base, robot=crs_a465_config()))
    assert closed_form.complete and planar.complete
    # the same physics through different arithmetic (recursive vs closed form, Cholesky vs
    # cofactors, the n-joint plant): round-off, carried through 10 s of a stable loop
    assert np.max(np.abs(planar.q - closed_form.q)) <= 1e-9
    assert np.max(np.abs(planar.lam - closed_form.lam)) <= 1e-6  # N; ~1e-9 rad x stiffness
    assert np.max(np.abs(planar.lam_hat - closed_form.lam_hat)) <= 1e-6


# Measured on this code (git log); bounds are the measurement + about 30 %, so that a change
# of the physics or the kernels shows, not the last digit of a library.
PLANAR_BOUNDS = {  # window: (max |lam - lam_des| N, max |lam_hat - lam| N, max tip error mm)
    "planar-2link-line": {(0.5, 2.5): (0.16, 0.16, 0.02), (2.5, 3.5): (0.09, 0.09, 0.016),
                          (3.5, 6.0): (0.12, 0.12, 0.006), (6.0, 10.0): (0.5, 1.3, 0.002)},
    "planar-5link-line": {(0.5, 2.5): (0.5, 0.95, 0.08), (2.5, 3.5): (0.09, 0.09, 0.016),
                          (3.5, 6.0): (0.12, 0.12, 0.006), (6.0, 10.0): (0.53, 1.3, 0.021)},
}


@pytest.mark.parametrize("name", list(PLANAR_BOUNDS))
def test_planar_scenarios_track_within_measured_bounds(name):
    result = simulate(scenarios.load(name))
    assert result.complete
    n = result.q.shape[1]
    assert n == {"planar-2link-line": 2, "planar-5link-line": 5}[name]
    rows = {tuple(row["window"]): row for row in window_table(result)}
    for window, (force, estimate, tip) in PLANAR_BOUNDS[name].items():
        row = rows[window]
        assert row["max_abs_force_tracking_N"] <= force, (window, row)
        assert row["max_abs_force_estimation_N"] <= estimate, (window, row)
        assert row["max_tip_position_error_mm"] <= tip, (window, row)


TWO_LINK = "planar-2link-line"


@pytest.mark.parametrize("robot", ["crs-a465", TWO_LINK])
@pytest.mark.parametrize("observer, controller", [
    *[(kind, controllers.PAPER) for kind in observers.REGISTRY],
    *[("gpi", kind) for kind in controllers.task_free() if kind != controllers.PAPER],
])
def test_every_registered_kind_runs_through_the_loop(robot, observer, controller):
    """Conformance: every observer with the paper's controller and every controller with
    the GPI observer, on a closed-form and a planar robot, keep the tool pressing on the
    surface for 0.3 s of the paper's task."""
    sc = scenarios.load(TWO_LINK if robot == TWO_LINK else "paper-fig2-3")
    per_joint = {}  # the kinds' own per-joint defaults are the A465's three joints
    if controller == "sliding-mode" and robot == TWO_LINK:
        per_joint["switching_gain"] = (2.0, 1.0)
    sc = dataclasses.replace(sc, duration=0.3,
                             observer=with_kind(sc.observer, observer),
                             controller=with_kind(sc.controller, controller, **per_joint))
    result = simulate(sc)
    assert result.complete, result.status
    # in contact and pressing within 10 N of lam_des(t) after the first 0.1 s (the
    # observers' start-up transient) - every kind in the registry, not only the paper's
    late = result.t >= 0.1
    assert np.all(result.lam[late] > 0.0)
    assert np.max(np.abs(result.lam[late] - result.lam_des[late])) <= 10.0
    assert np.max(np.abs(result.phi)) <= 1e-6  # the rigid surface holds (Baumgarte)


@pytest.mark.parametrize("section, kind", [
    *[("force", kind) for kind in forces.REGISTRY],
    *[("trajectory", kind) for kind in moves.REGISTRY],
])
def test_every_registered_profile_runs_through_the_loop(section, kind):
    """Conformance: every force and trajectory profile kind, with its defaults, drives the
    paper's observer and controller on the A465: the tool presses on the surface within
    10 N of the profile's lam_des(t) after the observer's start-up, as in the test above."""
    sc = scenarios.load("paper-fig2-3", ["duration=0.3"])
    sc = dataclasses.replace(sc, **{section: with_kind(getattr(sc, section), kind)})
    result = simulate(sc)
    assert result.complete, result.status
    np.testing.assert_array_equal(result.lam_des, sc.force(result.t))  # its profile, as given
    late = result.t >= 0.1
    assert np.all(result.lam[late] > 0.0)
    assert np.max(np.abs(result.lam[late] - result.lam_des[late])) <= 10.0
    assert np.max(np.abs(result.phi)) <= 1e-6
