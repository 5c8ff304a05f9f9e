"""The closed loop (spec §5-§9): the paper scenarios against the spec §9 bounds, the
nominal-observer bias, determinism and non-mutation, isolation of plant truth from the
observer and controller, and divergence reporting.

Errors are computed here from the logged joint angles with the independent kinematic
chain of conftest (`physics.tool`) and the spec's own formulas for s_d(t) and λ_d(t).
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import re

import numpy as np
import pytest

from sensorless import CRSA465
from sensorless import controllers, force_recovery, observers
from sensorless.config import (
    ControllerConfig,
    ObserverConfig,
    ParameterChange,
    PlantConfig,
    Scenario,
)
from sensorless.controllers.adaptive_hybrid import AdaptiveHybrid, adaptive_hybrid_control
from sensorless.controllers.adaptive_hybrid import initial_state as controller_initial_state
from sensorless.controllers.adaptive_hybrid import work_size as controller_work_size
from sensorless.kernels import controller_control, observer_advance, observer_estimate
from sensorless.loop import closed_loop
from sensorless.observers.gpi import GPIDesign, GPIObserver, gpi_advance, gpi_estimate
from sensorless.observers.gpi import work_size as observer_work_size
from sensorless.results import ARRAYS
from sensorless.simulate import loop_arguments, prepare, simulate

T = 1.0e-3
OMEGA = math.radians(68.0)  # surface inclination, spec §4
SIGMA = 0.35  # m
FIG4 = PlantConfig(parameter_change=ParameterChange(time=2.5))


# --- independent evaluation of a run -----------------------------------------------------


def desired_pose(t):
    """(x_des, y_des, phi_des) of spec §5: quintic arc length along the line of spec §4."""
    u = np.clip(t / 5.0, 0.0, 1.0)
    s = 0.25 + 0.4 * (10 * u**3 - 15 * u**4 + 6 * u**5)
    return SIGMA + s * math.cos(OMEGA), s * math.sin(OMEGA), np.full_like(t, math.radians(-22.0))


def desired_force(t):
    """λ_d of eq. (47)."""
    return np.where(t <= 6.0, 12 + 50 * (1 - np.exp(-t / 2)) + 15 * np.sin(np.pi * t / 2), 60.0)


def errors(result, physics):
    tip = np.array([physics.tool(q) for q in result.q])
    x_des, y_des, phi_des = desired_pose(result.t)
    return dict(
        force=result.lam - desired_force(result.t),
        estimate=result.lam_hat - result.lam,
        tip=np.hypot(tip[:, 0] - x_des, tip[:, 1] - y_des),
        orientation=np.degrees(result.q.sum(axis=1) - phi_des),
        constraint=math.cos(OMEGA) * tip[:, 1] - math.sin(OMEGA) * (tip[:, 0] - SIGMA),
    )


def window(result, start, end=np.inf):
    return (result.t >= start - 1e-9) & (result.t < end - 1e-9)


@pytest.fixture(scope="module")
def fig2_3():
    return simulate(Scenario())


@pytest.fixture(scope="module")
def fig4_true():
    return simulate(Scenario(plant=FIG4))


@pytest.fixture(scope="module")
def fig4_nominal():
    return simulate(Scenario(plant=FIG4, observer=ObserverConfig(model="nominal")))


# --- the paper scenarios (spec §9) -------------------------------------------------------


@pytest.mark.slow
def test_paper_fig2_3_meets_spec_bounds(fig2_3, physics):
    r = fig2_3
    assert r.complete, r.status
    assert len(r.t) == 10001
    e = errors(r, physics)
    m = window(r, 0.5)
    # bounds of the brief, from the spec §9 table (0.41 N, 0.99 N, 0.14 mm, 0.015 deg) with
    # margin; measured: 0.399 N, 0.989 N, 0.022 mm, 0.0153 deg
    assert np.max(abs(e["force"][m])) <= 0.5
    assert np.max(abs(e["estimate"][m])) <= 1.0
    assert np.max(e["tip"][m]) <= 0.5e-3
    assert np.max(abs(e["orientation"][m])) <= 0.05
    # Baumgarte-stabilised rigid constraint (spec §6); measured 1.8e-12 m
    assert np.max(abs(e["constraint"])) <= 1e-9
    assert np.min(r.lam) > 0.0  # the tool never lifts off
    # the package's own logged phi agrees with the independent chain (rounding, ~1e-16 m)
    np.testing.assert_allclose(r.phi, e["constraint"], atol=1e-12)


@pytest.mark.slow
def test_paper_fig4_parameter_change(fig4_true, physics):
    r = fig4_true
    assert r.complete, r.status
    e = errors(r, physics)
    after_change = window(r, 2.5, 3.5)
    settled = window(r, 3.5)
    # spec §9 prototype: 2.4 N in 2.5-3.5 s, <= 0.41 N after; measured 2.44 N and 0.41 N
    assert np.max(abs(e["force"][after_change])) <= 3.0
    assert np.max(abs(e["force"][settled])) <= 0.5
    # the `true` observer model follows the plant: the estimate error returns to zero;
    # measured 0.99 N (at the eq. 47 step at 6 s)
    assert np.max(abs(e["estimate"][settled])) <= 1.0
    assert np.max(abs(e["constraint"])) <= 1e-9
    # the change does act on the plant: the force error jumps at 2.5 s
    assert np.max(abs(e["force"][after_change])) > 5 * np.max(abs(e["force"][window(r, 0.5, 2.5)]))


@pytest.mark.slow
def test_nominal_observer_keeps_a_bias_after_the_change(fig4_nominal, fig4_true):
    r = fig4_nominal
    assert r.complete, r.status
    m = window(r, 3.5, 6.0)
    bias = abs(r.lam_hat - r.lam)[m]
    # spec §7/§9: z1 absorbs the model error, 2-5 N; measured mean 4.0 N, max 4.4 N. A
    # bias far below 1 N would mean the observer was fed the plant's new parameters.
    assert np.mean(bias) > 1.0
    assert np.max(bias) < 6.0  # and not something absurd
    assert np.mean(abs(fig4_true.lam_hat - fig4_true.lam)[m]) < 0.1  # measured 0.03 N


@pytest.mark.slow
def test_runs_agree_exactly_until_the_change(fig2_3, fig4_true, fig4_nominal):
    """Before 2.5 s the three scenarios are the same system: identical bit for bit."""
    k = int(round(2.5 / T))  # first instant with the changed plant
    for name in ("q", "qd", "qd_hat", "tau", "lam", "lam_hat", "p_hat"):
        a, b, c = (getattr(r, name)[:k] for r in (fig2_3, fig4_true, fig4_nominal))
        assert a.tobytes() == b.tobytes() == c.tobytes(), name
    assert fig4_true.lam[k + 10] != fig2_3.lam[k + 10]


# --- determinism and non-mutation ----------------------------------------------------------


@pytest.mark.slow
def test_same_scenario_gives_bit_identical_results(fig2_3):
    again = simulate(Scenario())
    for name in ARRAYS:
        a, b = getattr(fig2_3, name), getattr(again, name)
        assert a.dtype == b.dtype and a.shape == b.shape, name
        assert a.tobytes() == b.tobytes(), name
    assert again.status == fig2_3.status and again.complete


def test_scenario_is_frozen():
    sc = Scenario()
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.duration = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.controller.eta = 0.0


def test_a_run_mutates_none_of_its_inputs():
    sc = Scenario(duration=3.0, plant=PlantConfig(parameter_change=ParameterChange(time=1.0)),
                  observer=ObserverConfig(model="adaptive"))
    p_nominal = CRSA465.p_nominal.copy()
    prep = prepare(sc)
    refs = prep.references
    snapshot = {name: getattr(refs, name).copy()
                for name in ("t", "q_des", "qd_des", "qdd_des", "x_des", "lam_des")}
    p_schedule, p_believed, t = prep.p_schedule.copy(), prep.p_believed.copy(), prep.t.copy()
    first = loop_arguments(prep)
    assert closed_loop(first)[1] == 0
    second = loop_arguments(prep)
    assert closed_loop(second)[1] == 0
    for name, before in snapshot.items():
        np.testing.assert_array_equal(getattr(refs, name), before, err_msg=name)
    np.testing.assert_array_equal(prep.p_schedule, p_schedule)
    np.testing.assert_array_equal(prep.p_believed, p_believed)
    np.testing.assert_array_equal(prep.t, t)
    np.testing.assert_array_equal(CRSA465.p_nominal, p_nominal)  # the robot's class data
    assert sc == Scenario(duration=3.0, plant=PlantConfig(parameter_change=ParameterChange(time=1.0)),
                          observer=ObserverConfig(model="adaptive"))
    # each run gets fresh state: the second run's logs equal the first's
    for a, b in zip(first.logs[1:], second.logs[1:]):
        assert a.tobytes() == b.tobytes()


# --- truth isolation ---------------------------------------------------------------------

PLANT_TRUTH = {"q", "qd", "qdd", "lam", "p", "p_true", "p_schedule", "phi", "x"}


@pytest.mark.parametrize("kernel, expected", [
    (gpi_estimate, ["observer", "robot", "surface", "kin", "y", "p_model", "qd_hat", "z_hat"]),
    (gpi_advance, ["observer", "robot", "kin", "y", "tau", "p_model", "control_period"]),
    (adaptive_hybrid_control, ["params", "state", "work", "robot", "surface", "kin", "y",
                               "qd_hat", "lam_hat", "q_des", "qd_des", "qdd_des", "lam_des",
                               "control_period", "tau"]),
    (observers.estimate, ["observer", "robot", "surface", "kin", "y", "p_model", "qd_hat",
                          "z_hat"]),
    (observers.advance, ["observer", "robot", "kin", "y", "tau", "p_model", "control_period"]),
    (controllers.control, ["controller", "robot", "surface", "kin", "y", "qd_hat", "lam_hat",
                           "z_hat", "q_des", "qd_des", "qdd_des", "lam_des", "control_period",
                           "tau"]),
])
def test_kernel_signatures_carry_no_plant_truth(kernel, expected):
    names = list(inspect.signature(getattr(kernel, "py_func", kernel)).parameters)  # no py_func when JIT is off
    assert names == expected
    assert not PLANT_TRUTH & set(names)


def test_nominal_observer_model_ignores_the_plant_schedule():
    prep = prepare(Scenario(plant=FIG4, observer=ObserverConfig(model="nominal")))
    p_model_schedule = loop_arguments(prep).observer_model.schedule
    assert not np.array_equal(prep.p_schedule[1], prep.p_schedule[0])  # the plant changes
    np.testing.assert_array_equal(p_model_schedule, np.stack([CRSA465.p_nominal] * 2))
    assert not np.shares_memory(p_model_schedule, prep.p_schedule)
    assert not np.shares_memory(p_model_schedule, CRSA465.p_nominal)
    controller_state = loop_arguments(prep).controller.state
    assert not np.shares_memory(controller_state, CRSA465.p_nominal)


def test_true_observer_model_is_the_declared_schedule_copy():
    prep = prepare(Scenario(plant=FIG4))
    p_model_schedule = loop_arguments(prep).observer_model.schedule
    np.testing.assert_array_equal(p_model_schedule, prep.p_schedule)
    assert not np.shares_memory(p_model_schedule, prep.p_schedule)


def replay(logged_q, prep, p_model, *, order=2, omega0=50.0):
    """Run observer and controller kernels offline on the logged angles alone, with
    parameters built here from the scenario's published defaults (not from the loop)."""
    refs = prep.references
    n_steps = len(logged_q)
    design = GPIDesign.from_config(3, order=order, omega0=omega0, control_period=T)
    observer = GPIObserver(design.params(), design.initial_state(refs.q_des[0]),
                           np.zeros(observer_work_size(3)), force_recovery.build("eq25", 3))
    ctrl_state = controller_initial_state(CRSA465.p_nominal.copy())
    controller = AdaptiveHybrid(ControllerConfig().params(), ctrl_state,
                                np.zeros(controller_work_size(3, 15)))
    robot, surface = CRSA465().bundle(), prep.surface.bundle()
    qd_hat, z_hat, tau = np.zeros(3), np.zeros(3), np.zeros(3)
    out = dict(qd_hat=np.zeros((n_steps, 3)), lam_hat=np.zeros(n_steps),
               tau=np.zeros((n_steps, 3)), p_hat=np.zeros((n_steps, 15)))
    for k in range(n_steps):
        y = logged_q[k].copy()
        lam_hat = observer_estimate(observer, robot, surface, y, p_model(k), qd_hat, z_hat)
        out["p_hat"][k] = ctrl_state[:15]
        controller_control(controller, robot, surface, y, qd_hat, lam_hat, z_hat, refs.q_des[k],
                           refs.qd_des[k], refs.qdd_des[k], refs.lam_des[k], T, tau)
        observer_advance(observer, robot, y, tau, p_model(k), T)
        out["qd_hat"][k], out["lam_hat"][k], out["tau"][k] = qd_hat, lam_hat, tau
    return out


@pytest.fixture(scope="module")
def nominal_run_with_change():
    sc = Scenario(duration=1.5, plant=PlantConfig(parameter_change=ParameterChange(time=0.75)),
                  observer=ObserverConfig(model="nominal"))
    return prepare(sc), simulate(sc)


def test_estimates_and_torque_are_functions_of_the_sampled_angles_only(nominal_run_with_change):
    """Replaying the kernels on the logged q alone, with the nominal model, reproduces the
    loop's qd_hat, lam_hat, tau and p_hat. Had the loop fed the observer or controller the
    plant's qd, lam or changed p, the replay (which never sees them) would not match."""
    prep, result = nominal_run_with_change
    assert result.complete
    nominal = CRSA465.p_nominal.copy()
    out = replay(result.q, prep, lambda k: nominal)
    # the same compiled kernels on the same inputs in the same order: equal bit for bit;
    # 1e-12 only leaves room for a compiler that inlines differently
    np.testing.assert_allclose(out["qd_hat"], result.qd_hat, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out["lam_hat"], result.lam_hat, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(out["tau"], result.tau, rtol=1e-12, atol=1e-10)
    # the logged p_hat is the one tau_k was computed with (before the period's update)
    np.testing.assert_allclose(out["p_hat"], result.p_hat, rtol=1e-12, atol=0)


def test_replay_detects_a_leak_of_the_plant_parameters(nominal_run_with_change):
    """Counterpart that shows the replay above is sensitive: an observer given the plant's
    changed parameters after 0.75 s produces a clearly different force estimate."""
    prep, result = nominal_run_with_change
    change = prep.change_step
    leaked = replay(result.q, prep, lambda k: prep.p_schedule[1 if k >= change else 0])
    np.testing.assert_array_equal(leaked["lam_hat"][:change], result.lam_hat[:change])
    assert np.max(abs(leaked["lam_hat"][change:] - result.lam_hat[change:])) > 1.0  # N


def test_adaptive_observer_model_uses_p_hat_of_t_k_throughout_the_period():
    sc = Scenario(duration=0.5, observer=ObserverConfig(model="adaptive"))
    prep, result = prepare(sc), simulate(sc)
    # forward Euler over [t_k, t_k+1) evaluates the model at t_k: p_hat_k, as logged
    out = replay(result.q, prep, lambda k: result.p_hat[k].copy())
    np.testing.assert_allclose(out["lam_hat"], result.lam_hat, rtol=1e-12, atol=1e-10)


# --- divergence --------------------------------------------------------------------------

DIVERGENT = {
    # K_d T / H ~ 1e6 * 1e-3 / 0.02: the discrete velocity loop is violently unstable
    "huge-K_d": (Scenario(controller=ControllerConfig(K_d=(1e6, 1e6, 1e6))), "joint speed"),
    # accepted by the observer's spectral-radius check (1 - w T = -0.9), but the closed
    # loop diverges within 10 ms
    "omega0-near-limit": (Scenario(observer=ObserverConfig(omega0=1900.0)), "joint speed"),
    # with the speed and force bounds lifted, the same run overflows to inf/nan
    "non-finite": (Scenario(controller=ControllerConfig(K_d=(1e6, 1e6, 1e6)),
                            plant=PlantConfig(max_joint_speed=1e300, max_force=1e300)),
                   "non-finite"),
}


@pytest.mark.parametrize("name", DIVERGENT)
def test_divergence_is_reported_with_truncated_arrays(name):
    sc, quantity = DIVERGENT[name]
    result = simulate(sc, check=False)  # the stability check would refuse it before the run
    assert result.complete is False
    assert "diverged at t =" in result.status and quantity in result.status
    n_done = len(result.t)
    assert 0 < n_done < int(round(sc.duration / sc.control_period)) + 1
    for array in ARRAYS:
        value = getattr(result, array)
        if array != "streamed":
            assert len(value) == n_done, array
    when = float(re.search(r"diverged at t = ([0-9.]+) s", result.status).group(1))
    assert when == pytest.approx(result.t[-1], abs=1e-4)  # printed with 4 decimals
    if quantity == "joint speed":
        assert np.max(abs(result.qd[-1])) > sc.plant.max_joint_speed
        assert np.all(np.isfinite(result.qd))
