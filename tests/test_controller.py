"""Adaptive hybrid controller (spec §8, eqs. 28-32): the kernel against an independent
numpy implementation of the spec's formulas, q̈_r as the time derivative of q̇_r, and the
adaptation law switched off in a closed-loop run.

The reference implementation below builds J from the spec §3 formulas, J̇_φ and Q̇ by
central differences along the estimated velocity, and Y(q, q̇, v, a) p from H, C, D, g
(each linear in p), so it shares no code with projector_dot, jacobian_dot or regressor.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sensorless.config import ControllerConfig, Scenario
from sensorless.controllers.adaptive_hybrid import (
    PAPER_GAMMA_INV,
    PAPER_K_D,
    PAPER_L,
    AdaptiveHybrid,
    AdaptiveHybridGains,
    initial_state,
    work_size,
)
from sensorless.kernels import controller_control
from sensorless.robots import crs_a465 as crs
from sensorless.simulate import simulate

T = 1.0e-3  # control period, s
FD_STEP = 1e-6  # for the derivatives along qd_hat


def spec_jacobian(q):
    """Task Jacobian of spec §3, written out again."""
    l1, l2, l3 = crs.L1, crs.L2, crs.L3
    s1, c1 = math.sin(q[0]), math.cos(q[0])
    s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
    s123, c123 = math.sin(q[0] + q[1] + q[2]), math.cos(q[0] + q[1] + q[2])
    return np.array([[-l1 * s1 - l2 * s12 - l3 * s123, -l2 * s12 - l3 * s123, -l3 * s123],
                     [l1 * c1 + l2 * c12 + l3 * c123, l2 * c12 + l3 * c123, l3 * c123],
                     [1.0, 1.0, 1.0]])


def J_phi_of(surface, q):
    return surface.J_phi_x @ spec_jacobian(q)


def Q_of(surface, q):
    J_phi = J_phi_of(surface, q)
    return np.eye(3) - np.outer(J_phi, J_phi) / (J_phi @ J_phi)


def along(f, q, qd):
    """d/dt f(q(t)) for q' = qd, by central differences."""
    return (f(q + FD_STEP * qd) - f(q - FD_STEP * qd)) / (2.0 * FD_STEP)


def dynamics_product(robot, q, qd, v, a, p):
    """Y(q, qd, v, a) p = H(q) a + C(q, qd) v + D qd + g(q), eq. (30)."""
    return robot.H(q, p) @ a + robot.C(q, qd, p) @ v + robot.D(p) @ qd + robot.g(q, p)


def regressor_columns(robot, q, qd, v, a):
    """Y column by column: Y e_c, using linearity in p."""
    return np.column_stack([dynamics_product(robot, q, qd, v, a, e) for e in np.eye(15)])


def reference_qd_r(surface, gains, q, q_des, qd_des, dF):
    """q̇_r of eq. (28)."""
    L = np.asarray(gains.L)
    return Q_of(surface, q) @ (qd_des - L * (q - q_des)) + gains.eta * J_phi_of(surface, q) * dF


def reference_control(robot, surface, gains, p_hat, dF, q, qd_hat, lam_hat, q_des, qd_des,
                      qdd_des, lam_des, qdd_r=None):
    """(tau, p_hat_next, dF_next) from spec §8; qdd_r may be supplied from elsewhere."""
    K_d, L = np.asarray(gains.K_d), np.asarray(gains.L)
    J_phi = J_phi_of(surface, q)
    J_phi_dot = along(lambda x: J_phi_of(surface, x), q, qd_hat)
    Q = Q_of(surface, q)
    Q_dot = along(lambda x: Q_of(surface, x), q, qd_hat)
    e = q - q_des
    e_dot = qd_hat - qd_des
    dlam = lam_hat - lam_des
    qd_r = Q @ (qd_des - L * e) + gains.eta * J_phi * dF
    s = Q @ (e_dot + L * e) - gains.eta * J_phi * dF
    if qdd_r is None:
        qdd_r = (Q_dot @ (qd_des - L * e) + Q @ (qdd_des - L * e_dot)
                 + gains.eta * (J_phi_dot * dF + J_phi * dlam))
    Y = regressor_columns(robot, q, qd_hat, qd_r, qdd_r)
    damping = K_d @ s if K_d.ndim == 2 else K_d * s  # a matrix K_d, or its diagonal
    tau = -damping + Y @ p_hat - J_phi * (lam_des - gains.mu * dF)
    p_hat_next = p_hat - T * np.asarray(gains.Gamma_inv) * (Y.T @ s)
    return tau, p_hat_next, dF + T * dlam


def kernel_control(gains, p_hat, dF, surface, q, qd_hat, lam_hat, q_des, qd_des, qdd_des, lam_des):
    state = initial_state(p_hat)
    state[-1] = dF
    tau = np.zeros(3)
    inputs = [np.array(a, float) for a in (q, qd_hat, q_des, qd_des, qdd_des)]
    copies = [a.copy() for a in inputs]
    controller = AdaptiveHybrid(gains.params(), state, np.zeros(work_size(3, 15)))
    controller_control(controller, crs.CRSA465().bundle(), surface.bundle(), inputs[0],
                       inputs[1], float(lam_hat), np.zeros(3), inputs[2], inputs[3], inputs[4],
                       float(lam_des), T, tau)
    for a, b in zip(inputs, copies):
        np.testing.assert_array_equal(a, b)  # inputs are not written
    return tau, state[:-1], state[-1]


@pytest.fixture
def random_case(robot, rng):
    """Random but physical arguments: near the start pose, off the reference, off-nominal."""
    q_des = np.radians([45.83, -106.73, 38.89]) + rng.normal(scale=0.1, size=3)
    return dict(
        gains=AdaptiveHybridGains(K_d=tuple(rng.uniform(1, 30, 3)), L=tuple(rng.uniform(5, 30, 3)),
                                  eta=0.03, mu=7.0, Gamma_inv=tuple(rng.uniform(0.1, 5, 15))),
        p_hat=robot.p_nominal * rng.uniform(0.8, 1.2, 15),
        dF=1.7,
        q=q_des + rng.normal(scale=0.02, size=3),
        qd_hat=rng.normal(scale=0.5, size=3),
        lam_hat=31.0,
        q_des=q_des,
        qd_des=rng.normal(scale=0.3, size=3),
        qdd_des=rng.normal(scale=1.0, size=3),
        lam_des=35.5,
    )


def test_own_regressor_matches_the_package_one(robot, random_case):
    """Sanity of the reference implementation (the package's Y is tested in test_robot)."""
    c = random_case
    v, a = np.array([0.3, -0.2, 0.5]), np.array([1.0, 2.0, -1.5])
    mine = regressor_columns(robot, c["q"], c["qd_hat"], v, a)
    # both are a few products of O(1) numbers: rounding only
    np.testing.assert_allclose(mine, robot.Y(c["q"], c["qd_hat"], v, a), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_torque_and_update_match_spec_formulas(robot, surface, seed):
    rng = np.random.default_rng(seed)
    q_des = np.radians([45.83, -106.73, 38.89]) + rng.normal(scale=0.1, size=3)
    gains = AdaptiveHybridGains(K_d=tuple(rng.uniform(1, 30, 3)), L=tuple(rng.uniform(5, 30, 3)),
                                eta=rng.uniform(0.005, 0.05), mu=rng.uniform(1, 20),
                                Gamma_inv=tuple(rng.uniform(0.1, 5, 15)))
    case = dict(p_hat=robot.p_nominal * rng.uniform(0.8, 1.2, 15), dF=rng.normal(scale=3.0),
                q=q_des + rng.normal(scale=0.02, size=3), qd_hat=rng.normal(scale=0.5, size=3),
                lam_hat=rng.uniform(10, 60), q_des=q_des, qd_des=rng.normal(scale=0.3, size=3),
                qdd_des=rng.normal(scale=1.0, size=3), lam_des=rng.uniform(10, 60))
    tau, p_hat_next, dF_next = kernel_control(gains, surface=surface, **case)
    tau_ref, p_hat_ref, dF_ref = reference_control(robot, surface, gains, **case)
    # FD_STEP = 1e-6 central differences in Q̇, J̇_φ: truncation ~1e-12, rounding
    # ~eps/h ~ 1e-10 relative, times H ~ 1 kg m^2, against torques of 1-50 N m
    np.testing.assert_allclose(tau, tau_ref, rtol=1e-9, atol=1e-9)  # measured <= 2e-11 relative
    # p_hat moves by T Γ^-1 Yᵀ s ~ 1e-3; compare the step itself to the same FD accuracy
    np.testing.assert_allclose(p_hat_next - case["p_hat"], p_hat_ref - case["p_hat"],
                               rtol=1e-8, atol=1e-13)  # measured <= 3e-11 relative
    assert dF_next == pytest.approx(dF_ref, rel=1e-14)  # one multiply-add


def test_a_matrix_damping_gain_matches_the_formula(robot, surface):
    """K_d as a symmetric positive-definite matrix (the designed gains' form): tau has
    -K_d s with the off-diagonal terms; a diagonal matrix gives the list's torque bit for
    bit (the kernel adds the off-diagonal part after the diagonal, exact zeros here)."""
    rng = np.random.default_rng(11)
    A = rng.normal(size=(3, 3))
    K = A @ A.T + 3.0 * np.eye(3)
    q_des = np.radians([45.83, -106.73, 38.89])
    case = dict(p_hat=robot.p_nominal.copy(), dF=0.4, q=q_des + 0.01, qd_hat=np.array([0.2, -0.1, 0.3]),
                lam_hat=30.0, q_des=q_des, qd_des=np.zeros(3), qdd_des=np.zeros(3), lam_des=35.0)
    matrix = AdaptiveHybridGains(K_d=tuple(map(tuple, K.tolist())), L=(20.0,) * 3,
                                 Gamma_inv=(0.5,) * 15)
    tau, _, _ = kernel_control(matrix, surface=surface, **case)
    tau_ref, _, _ = reference_control(robot, surface, matrix, **case)
    np.testing.assert_allclose(tau, tau_ref, rtol=1e-9, atol=1e-9)  # as above: FD in Q̇, J̇_φ
    diagonal = dataclasses.replace(matrix, K_d=tuple(map(tuple, np.diag(np.diag(K)).tolist())))
    listed = dataclasses.replace(matrix, K_d=tuple(np.diag(K).tolist()))
    np.testing.assert_array_equal(kernel_control(diagonal, surface=surface, **case)[0],
                                  kernel_control(listed, surface=surface, **case)[0])


def test_torque_terms_can_be_told_apart(robot, surface, random_case):
    """The comparison above is sensitive: dropping Q̇ (a plausible slip) changes tau by far
    more than the tolerance."""
    c = random_case
    tau, _, _ = kernel_control(surface=surface, **c)
    e, e_dot = c["q"] - c["q_des"], c["qd_hat"] - c["qd_des"]
    L = np.asarray(c["gains"].L)
    J_phi = J_phi_of(surface, c["q"])
    J_phi_dot = along(lambda x: J_phi_of(surface, x), c["q"], c["qd_hat"])
    no_qdot = (Q_of(surface, c["q"]) @ (c["qdd_des"] - L * e_dot)
               + c["gains"].eta * (J_phi_dot * c["dF"] + J_phi * (c["lam_hat"] - c["lam_des"])))
    tau_wrong, _, _ = reference_control(robot, surface, qdd_r=no_qdot, **c)
    assert np.max(abs(tau - tau_wrong)) > 1e-3


def test_qdd_r_is_the_time_derivative_of_qd_r(robot, surface, rng):
    """Along a consistent trajectory (qd_hat = dq/dt, dF' = lam_hat - lam_des) the kernel's
    torque equals the one built with q̈_r := d/dt q̇_r(t), differentiated numerically."""
    gains = AdaptiveHybridGains(K_d=PAPER_K_D, L=PAPER_L, Gamma_inv=PAPER_GAMMA_INV)
    q0 = np.radians([45.83, -106.73, 38.89])
    a_q, w_q = np.array([0.05, 0.08, 0.1]), np.array([1.3, 2.1, 2.9])
    a_d, w_d = np.array([0.04, 0.06, 0.05]), np.array([1.7, 1.1, 2.3])

    def q(t):
        return q0 + a_q * np.sin(w_q * t), a_q * w_q * np.cos(w_q * t)

    def q_des(t):
        return (q0 + a_d * np.sin(w_d * t), a_d * w_d * np.cos(w_d * t),
                -a_d * w_d**2 * np.sin(w_d * t))

    def forces(t):
        lam_des = 30.0 + 5.0 * t
        dF = 0.8 + 2.0 * math.sin(1.5 * t)
        lam_hat = lam_des + 3.0 * math.cos(1.5 * t)  # dF' = lam_hat - lam_des
        return lam_hat, lam_des, dF

    def qd_r(t):
        q_des_t, qd_des_t, _ = q_des(t)
        return reference_qd_r(surface, gains, q(t)[0], q_des_t, qd_des_t, forces(t)[2])

    t0, h = 0.7, 1e-5
    qdd_r_numeric = (qd_r(t0 + h) - qd_r(t0 - h)) / (2.0 * h)
    q_t, qd_t = q(t0)
    q_des_t, qd_des_t, qdd_des_t = q_des(t0)
    lam_hat, lam_des, dF = forces(t0)
    case = dict(p_hat=robot.p_nominal.copy(), dF=dF, q=q_t, qd_hat=qd_t, lam_hat=lam_hat,
                q_des=q_des_t, qd_des=qd_des_t, qdd_des=qdd_des_t, lam_des=lam_des)
    tau, _, _ = kernel_control(gains, surface=surface, **case)
    tau_ref, _, _ = reference_control(robot, surface, gains, qdd_r=qdd_r_numeric, **case)
    # time FD with h = 1e-5 s: truncation h^2 |q̇_r'''| ~ 1e-9, rounding eps/h ~ 1e-11,
    # multiplied by H (~1 kg m^2); torques ~10 N m
    np.testing.assert_allclose(tau, tau_ref, rtol=1e-7, atol=1e-7)


def test_no_adaptation_keeps_p_hat_constant(robot):
    sc = Scenario(duration=2.0, controller=ControllerConfig(Gamma_inv=(0.0,) * 15))
    result = simulate(sc)
    assert result.complete
    assert np.all(result.p_hat == robot.p_nominal)  # exactly: the update adds 0 * (...)


def test_adaptation_moves_p_hat(robot):
    """Counterpart of the test above, so that it can fail: with the spec's Γ⁻¹, p̂ moves."""
    result = simulate(Scenario(duration=2.0))
    assert result.complete
    np.testing.assert_array_equal(result.p_hat[0], robot.p_nominal)  # p_hat(0) = p_nominal
    assert np.max(abs(result.p_hat[-1] / robot.p_nominal - 1.0)) > 1e-4


@pytest.mark.parametrize("name, value", [("K_d", (1.0, -1.0, 1.0)), ("L", (0.0, 1.0, 1.0)),
                                         ("Gamma_inv", (-1.0,) + (1.0,) * 14),
                                         ("K_d", (1.0, 2.0))])
def test_gain_validation(name, value):
    from sensorless import ConfigError

    with pytest.raises(ConfigError, match=f"controller.{name}"):
        # signs are checked by the config itself, the number of entries against the robot
        AdaptiveHybridGains(**{name: value}).validate(3, 15)
