"""Baselines of issue 5: the momentum and high-gain observers, the oracle, and the
alternative controllers (fixed-parameter, pd-pi, sliding-mode, gpi-rejection).

Expectations come from the physics written out here (an analytic trajectory and the torque
that makes it a solution of H qdd + N = tau + tau_ext, the steady state of the high-gain
observer, the static contact balance, the spec's formulas for s), not from the kernels
under test.
"""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest

from sensorless import ConfigError, controllers, scenarios
from sensorless.config import ControllerConfig, ObserverConfig, Scenario
from sensorless.configio import dumps_scenario, scenario_from_dict
from sensorless.controllers import adaptive_hybrid, gpi_rejection, pd_pi, sliding_mode
from sensorless.observers import high_gain, momentum
from sensorless.plant import ConstrainedPlant
from sensorless.kernels import controller_control, observer_advance, observer_estimate
from sensorless.simulate import simulate

T = 1.0e-3  # control period of the paper, s
OBS_WORK = 64

# The analytic joint motion of test_observer_gpi (inside the limits, |det J| > 0.05 m^2).
Q_CENTRE = np.radians([50.0, -100.0, 30.0])
AMPLITUDE = np.array([0.10, 0.15, 0.20])  # rad
FREQUENCY = np.array([1.5, 2.0, 2.5])  # rad/s
PHASE = np.array([0.3, 1.1, 2.0])
SETTLE = 0.5  # s: 50 time constants of the residual (K_o = 100 1/s) and of the filter
DURATION = 1.5  # s
MAX_QDD = float(np.max(AMPLITUDE * FREQUENCY**2))  # rad/s^2, 1.25 on joint 3


def joint_trajectory(t):
    """(q, qd, qdd) of a smooth motion with analytic derivatives."""
    arg = FREQUENCY * t + PHASE
    return (Q_CENTRE + AMPLITUDE * np.sin(arg), AMPLITUDE * FREQUENCY * np.cos(arg),
            -AMPLITUDE * FREQUENCY**2 * np.sin(arg))


def drive_momentum(robot, surface, config, *, tau_ext=None, lam_ext=None, control_period=T):
    """Run the momentum kernels on samples of `joint_trajectory` with the torque that makes
    it a solution of H qdd + N = tau + tau_ext (tau_ext given, or J_phi^T lam_ext).

    Returns, over t >= SETTLE, (r - tau_ext, lam_hat - lam_ext, qd_hat - qd), with
    r = H z_hat recovered from the observer's z_hat = H^-1 r.
    """
    p = robot.p_nominal
    observer = momentum.build(config, robot, control_period, joint_trajectory(0.0)[0])
    qd_hat, z_hat = np.zeros(3), np.zeros(3)
    rb, ks = robot.bundle(), surface.bundle()
    err_r, err_lam, err_qd = [], [], []
    for i in range(int(round(DURATION / control_period)) + 1):
        t = i * control_period
        q, qd, qdd = joint_trajectory(t)
        ext = np.asarray(tau_ext, float) if tau_ext is not None else surface.J_phi(robot, q) * lam_ext
        tau = robot.H(q, p) @ qdd + robot.N(q, qd, p) - ext
        y = q.copy()
        lam_hat = observer_estimate(observer, rb, ks, y, p, qd_hat, z_hat)
        if t >= SETTLE - 1e-12:
            err_r.append(robot.H(q, p) @ z_hat - ext)
            err_lam.append(lam_hat - (lam_ext or 0.0))
            err_qd.append(qd_hat - qd)
        observer_advance(observer, rb, y, tau, p, control_period)
        np.testing.assert_array_equal(y, q)  # the kernels never write their inputs
    return np.array(err_r), np.array(err_lam), np.array(err_qd)


# --- momentum observer -------------------------------------------------------------------


def test_momentum_observer_recovers_a_constant_external_torque(robot, surface):
    """De Luca-Mattone: r' = K_o (tau_ext - r), so r -> tau_ext without accelerations."""
    tau_ext = np.array([3.0, -2.0, 1.5])  # N m
    err_r, _, err_qd = drive_momentum(robot, surface, ObserverConfig(kind="momentum"),
                                      tau_ext=tau_ext)
    # measured 4.8e-3 N m: the dirty derivative's lag enters through H qd_f; 0.5 % of 3 N m
    assert np.max(np.abs(err_r)) < 0.015
    # the filtered backward difference lags by 1/cutoff + T/2 (ramp between samples)
    lag = 1.0 / 200.0 + T / 2.0
    assert np.max(np.abs(err_qd)) < 1.1 * lag * MAX_QDD
    assert np.max(np.abs(err_qd)) > 0.5 * lag * MAX_QDD  # the lag is really there


def test_momentum_residual_error_comes_from_the_velocity_filter(robot, surface):
    """Ten times the cutoff: the residual's error falls by about ten, so it is the filter's."""
    tau_ext = np.array([3.0, -2.0, 1.5])
    slow, _, _ = drive_momentum(robot, surface, ObserverConfig(kind="momentum"), tau_ext=tau_ext)
    fast, _, _ = drive_momentum(robot, surface, ObserverConfig(kind="momentum", cutoff=2000.0),
                                tau_ext=tau_ext)
    # measured ratio 9.1 (the T/2 of the backward difference does not scale with the cutoff)
    assert np.max(np.abs(slow)) / np.max(np.abs(fast)) > 5.0


@pytest.mark.parametrize("gain", [50.0, 100.0, 200.0])
def test_momentum_observer_recovers_a_constant_contact_force(robot, surface, gain):
    """lam_hat = J_phi r / |J_phi|^2 -> lam_ext; with lam constant tau_ext = J_phi^T lam still
    moves with q, and the first-order residual lags it by 1 / K_o."""
    config = ObserverConfig(kind="momentum", momentum_gain=gain)
    _, err_lam, _ = drive_momentum(robot, surface, config, lam_ext=20.0)
    # measured 0.099 / 0.050 / 0.025 N for K_o = 50 / 100 / 200: the bound is 1.5x the
    # lag of 1/K_o times the largest rate of tau_ext seen in the force, ~ 3.3 N/s
    assert np.max(np.abs(err_lam)) < 1.5 * 5.0 / gain


def test_momentum_build_rejects_a_gain_too_fast_for_the_period(robot):
    with pytest.raises(ConfigError, match="observer.momentum_gain"):
        momentum.build(ObserverConfig(kind="momentum", momentum_gain=1000.0), robot, T, Q_CENTRE)
    with pytest.raises(ConfigError, match="observer.cutoff"):
        momentum.build(ObserverConfig(kind="momentum", cutoff=-1.0), robot, T, Q_CENTRE)


# --- high-gain observer ------------------------------------------------------------------


def test_high_gain_observer_is_biased_in_contact_as_documented(robot, surface):
    """At rest with a constant contact force, the fixed point of the observer satisfies
    x2_hat = -(a1 eps / a2) z_hat (the documented O(eps) velocity bias) and
    z_hat = z1 + H^-1 [N(q, x2_hat) - N(q, 0)] (the residual is the disturbance, plus the
    model's friction and Coriolis at the biased velocity)."""
    p = robot.p_nominal
    q = Q_CENTRE.copy()
    lam = 30.0  # N
    J_phi = surface.J_phi(robot, q)
    tau = robot.g(q, p) - J_phi * lam  # static balance: g = tau + J_phi^T lam
    config = ObserverConfig(kind="high-gain")
    observer = high_gain.build(config, robot, T, q)
    state = observer.state
    qd_hat, z_hat = np.zeros(3), np.zeros(3)
    rb, ks = robot.bundle(), surface.bundle()
    for _ in range(3000):  # 3 s: the slowest mode (friction on x2_hat) is ~ -10 1/s
        lam_hat = observer_estimate(observer, rb, ks, q, p, qd_hat, z_hat)
        observer_advance(observer, rb, q, tau, p, T)
    a1, a2 = config.high_gain_coefficients
    z1 = np.linalg.solve(robot.H(q, p), J_phi * lam)
    # fixed-point identities: rounding and the e^-30 remainder of the transient
    np.testing.assert_allclose(qd_hat, -(a1 * config.epsilon / a2) * z_hat, rtol=1e-6, atol=1e-9)
    expected_z = z1 + np.linalg.solve(robot.H(q, p), robot.N(q, qd_hat, p) - robot.N(q, 0 * q, p))
    np.testing.assert_allclose(z_hat, expected_z, rtol=1e-6, atol=1e-6)
    assert np.linalg.norm(qd_hat) > 0.05  # rad/s: a real bias although the arm is at rest
    # the friction at the biased velocity costs ~2.5 % of the force here
    assert lam_hat == pytest.approx(lam, rel=0.05)


def test_high_gain_build_rejects_an_unstable_discretisation(robot):
    with pytest.raises(ConfigError, match="observer.epsilon"):
        high_gain.build(ObserverConfig(kind="high-gain", epsilon=1e-4), robot, T, Q_CENTRE)
    with pytest.raises(ConfigError, match="observer.high_gain_coefficients"):
        high_gain.build(ObserverConfig(kind="high-gain", high_gain_coefficients=(2.0, -1.0)),
                        robot, T, Q_CENTRE)


# --- oracle and disabled adaptation in closed loop ----------------------------------------


def short(name, *overrides, duration=1.0):
    return scenarios.load(name, [f"duration={duration}", *overrides])


def test_oracle_returns_truth(robot, surface):
    """Ideal sensors: qd_hat is the plant's qd, lam_hat the plant's force at t_k under the
    torque applied until t_k (what a force sensor reads at the sample)."""
    result = simulate(short("paper-fig2-3", 'observer.kind="oracle"', duration=0.3))
    assert result.complete
    np.testing.assert_array_equal(result.qd_hat, result.qd)
    plant = ConstrainedPlant(robot, surface, baumgarte=50.0)
    for k in (1, 57, 250):
        _, lam = plant.dynamics(result.q[k], result.qd[k], result.tau_applied[k - 1])
        assert result.lam_hat[k] == pytest.approx(lam, rel=1e-12)  # the same plant evaluation


def test_disabled_adaptation_keeps_p_hat_constant(robot):
    """fixed-parameter = the paper's kernel with Gamma^-1 = 0, across the parameter change."""
    fixed = simulate(short("paper-fig4", 'controller.kind="fixed-parameter"', duration=3.0))
    adaptive = simulate(short("paper-fig4", duration=3.0))
    assert fixed.complete and adaptive.complete
    np.testing.assert_array_equal(fixed.p_hat, np.tile(robot.p_nominal, (len(fixed.t), 1)))
    assert np.max(np.abs(adaptive.p_hat[-1] - robot.p_nominal)) > 1e-3  # the paper's does adapt
    # same law: the first torque (before any adaptation step) is identical
    np.testing.assert_array_equal(fixed.tau[0], adaptive.tau[0])


# --- controller kernels against their written laws ----------------------------------------


@pytest.fixture
def control_case(robot, surface, rng):
    q_des = np.radians([45.83, -106.73, 38.89]) + rng.normal(scale=0.05, size=3)
    return dict(q=q_des + rng.normal(scale=0.02, size=3), qd_hat=rng.normal(scale=0.3, size=3),
                lam_hat=31.0, q_des=q_des, qd_des=rng.normal(scale=0.2, size=3),
                qdd_des=rng.normal(scale=1.0, size=3), lam_des=35.5, dF=1.3)


def run_kernel(robot, controller, case, surface, z_hat=None):
    tau = np.zeros(3)
    controller_control(controller, robot.bundle(), surface.bundle(), case["q"], case["qd_hat"],
                       case["lam_hat"], np.zeros(3) if z_hat is None else z_hat, case["q_des"],
                       case["qd_des"], case["qdd_des"], case["lam_des"], T, tau)
    return tau


def spec_s(robot, surface, config, case):
    """s of eq. (29) from the spec's formulas."""
    J_phi = surface.J_phi(robot, case["q"])
    Q = np.eye(3) - np.outer(J_phi, J_phi) / (J_phi @ J_phi)
    e = case["q"] - case["q_des"]
    edot = case["qd_hat"] - case["qd_des"]
    from sensorless.controllers.adaptive_hybrid import PAPER_L

    L = PAPER_L if config.L is None else config.L  # omitted: the paper's (spec §8) on the A465
    return Q @ (edot + np.asarray(L) * e) - config.eta * J_phi * case["dF"]


def paper_tau(robot, surface, config, case):
    controller = adaptive_hybrid.build(config, robot, robot.p_nominal)
    controller.state[-1] = case["dF"]
    return run_kernel(robot, controller, case, surface), controller.state


def test_sliding_mode_adds_the_saturated_switching_term(robot, surface, control_case):
    """tau = paper's tau - K_s sat(s / Phi), with s from eq. (29); p_hat, dF as the paper's."""
    for layer in (1e-4, 10.0):  # saturated everywhere / linear everywhere
        config = ControllerConfig(kind="sliding-mode", boundary_layer=layer,
                                  switching_gain=(4.0, 2.0, 0.5))
        controller = sliding_mode.build(config, robot, robot.p_nominal)
        state = controller.state
        state[-1] = control_case["dF"]
        tau = run_kernel(robot, controller, control_case, surface)
        tau_paper, state_paper = paper_tau(robot, surface, config, control_case)
        s = spec_s(robot, surface, config, control_case)
        expected = tau_paper - np.asarray(config.switching_gain) * np.clip(s / layer, -1, 1)
        np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-12)  # rounding only
        np.testing.assert_array_equal(state, state_paper)  # the same adaptation and dF


def test_gpi_rejection_cancels_only_the_non_contact_disturbance(robot, surface, control_case):
    """z_hat = H^-1 (J_phi^T lam_hat + d): the law subtracts d and leaves the contact alone."""
    config = ControllerConfig(kind="gpi-rejection")
    H = robot.H(control_case["q"], robot.p_nominal)
    J_phi = surface.J_phi(robot, control_case["q"])
    d = np.array([1.5, -0.7, 0.2])  # N m, e.g. unmodelled friction
    fixed = dataclasses.replace(config, Gamma_inv=(0.0,) * 15)
    tau_fixed, _ = paper_tau(robot, surface, fixed, control_case)
    for disturbance, expected in ((np.zeros(3), tau_fixed), (d, tau_fixed - d)):
        z_hat = np.linalg.solve(H, J_phi * control_case["lam_hat"] + disturbance)
        controller = gpi_rejection.build(config, robot, robot.p_nominal)
        state = controller.state
        state[-1] = control_case["dF"]
        tau = run_kernel(robot, controller, control_case, surface, z_hat=z_hat)
        # H z_hat round trip: ~1e-15 relative of torques of tens of N m
        np.testing.assert_allclose(tau, expected, rtol=1e-10, atol=1e-10)
        np.testing.assert_array_equal(state[:15], robot.p_nominal)  # no adaptation


def test_pd_pi_at_rest_presses_with_exactly_lam_des(robot, surface):
    """Zero errors at rest: tau = g - J_phi^T lam_des, and the rigid surface then pushes back
    with lam = lam_des and the arm does not accelerate (static balance of eq. 1)."""
    x, y = surface.point(0.4)  # a point on the surface, 0.4 m along it
    q = robot.ik(x, y, np.radians(-22.0))
    config = ControllerConfig(kind="pd-pi")
    controller = pd_pi.build(config, robot, robot.p_nominal)
    lam_des = 40.0
    tau = np.zeros(3)
    controller_control(controller, robot.bundle(), surface.bundle(), q, np.zeros(3), lam_des,
                       np.zeros(3), q, np.zeros(3), np.zeros(3), lam_des, T, tau)
    plant = ConstrainedPlant(robot, surface, baumgarte=50.0)
    qdd, lam = plant.dynamics(q, np.zeros(3), tau)
    # the IK puts the tool on the surface up to rounding (phi ~ 1e-16 m), so Baumgarte's
    # alpha^2 phi term is ~1e-12 N; the rest is rounding in H^-1 of forces of 40 N
    assert lam == pytest.approx(lam_des, abs=1e-6)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-6)


def test_controller_builds_reject_bad_settings(robot):
    with pytest.raises(ConfigError, match="controller.switching_gain"):
        sliding_mode.build(ControllerConfig(kind="sliding-mode", switching_gain=(1.0, 2.0)), robot,
                           robot.p_nominal)
    with pytest.raises(ConfigError, match="controller.boundary_layer"):
        ControllerConfig(kind="sliding-mode", boundary_layer=0.0)
    with pytest.raises(ConfigError, match="controller.force_kp"):
        ControllerConfig(kind="pd-pi", force_kp=-1.0)


def test_new_settings_round_trip_through_toml():
    for observer, controller in (
            (ObserverConfig(kind="momentum", cutoff=150.0, momentum_gain=80.0),
             ControllerConfig(kind="sliding-mode", switching_gain=(3.0, 1.5, 0.1),
                              boundary_layer=0.02)),
            (ObserverConfig(kind="high-gain", epsilon=0.003, high_gain_coefficients=(1.5, 0.8)),
             ControllerConfig(kind="pd-pi", force_kp=0.25))):
        scenario = Scenario(observer=observer, controller=controller)
        assert scenario_from_dict(tomllib.loads(dumps_scenario(scenario))) == scenario


def test_a_setting_of_another_kind_is_refused_naming_its_kind():
    with pytest.raises(ConfigError, match="a setting of observer kind 'momentum', not of 'gpi'"):
        ObserverConfig(kind="gpi", cutoff=1.0)
    with pytest.raises(ConfigError, match="a setting of observer kind 'momentum', not of 'gpi'"):
        scenarios.load("paper-fig2-3", ["observer.cutoff=1"])
    with pytest.raises(ConfigError, match="controller kind 'pd-pi', not of 'adaptive-hybrid'"):
        scenarios.load("paper-fig2-3", ["controller.force_kp=1"])
    # changing the kind drops the old kind's settings, keeps the shared ones (model)
    sc = scenarios.load("paper-fig4-nominal-observer", ["observer.kind=momentum"])
    assert sc.observer.kind == "momentum" and sc.observer.model == "nominal"


def test_adaptive_observer_model_needs_an_adaptive_controller():
    with pytest.raises(ConfigError, match="observer.model"):
        simulate(short("paper-fig2-3", 'observer.model="adaptive"', 'controller.kind="pd-pi"'))


# --- closed loop: every component holds the paper scenario in contact --------------------


@pytest.mark.slow
@pytest.mark.parametrize("kind", controllers.task_free())
def test_each_controller_holds_the_paper_scenario_in_contact(kind):
    """paper-fig2-3 with GPI k = 2 at the controller's default gains: the whole run completes,
    the tool presses throughout, and force and motion are tracked."""
    result = simulate(scenarios.load("paper-fig2-3", [f'controller.kind="{kind}"']))
    assert result.complete, result.status
    assert np.all(result.lam > 0)
    after = result.t >= 0.5
    # measured 0.37-0.47 N: the GPI's force estimate limits every controller; 2 % of 60 N
    assert np.max(np.abs(result.lam - result.lam_des)[after]) < 1.2
    tip = np.hypot(result.x - result.x_des, result.y - result.y_des)[after]
    # measured 0.02-0.05 mm, 0.89 mm for pd-pi (no feed-forward): 0.5 % of the 0.4 m move
    assert np.max(tip) < 2e-3


ESTIMATORS = {"momentum": [], "high-gain": [], "oracle": [],
              "gpi-k1": ["observer.order=1"], "gpi-k3": ["observer.order=3"]}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(ESTIMATORS))
def test_each_estimator_holds_the_paper_scenario_in_contact(name):
    kind = "gpi" if name.startswith("gpi") else name
    result = simulate(scenarios.load("paper-fig2-3", [f'observer.kind="{kind}"', *ESTIMATORS[name]]))
    assert result.complete, result.status
    assert np.all(result.lam > 0)
    after = result.t >= 0.5
    # measured 0.04-1.3 N (high-gain: its velocity bias; GPI k=1: its ramp lag, 2.7 N)
    assert np.max(np.abs(result.lam - result.lam_des)[after]) < 4.0
