"""The controller's Jdot_phi on curved surfaces: the curvature term ndot^T J_v.

On a sphere or cylinder the normal n turns as the tool point moves, so the time derivative
of J_phi = n^T J_v is n^T Jdot_v + ndot^T J_v; the controller's qdd_r (the derivative of
eq. 28) needs both. Checked three ways: the compiled rows against central differences of
J_phi at random states (every curved kind), against central differences of J_phi along a
logged closed-loop run (the term the run actually used), and a replay of the documented law
(eqs. 28-31, with Jdot_phi and Qdot by differences) on the logged torque.
"""

import dataclasses

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from sensorless import scenarios  # noqa: E402
from sensorless.controllers.adaptive_hybrid import constraint_rates  # noqa: E402
from sensorless.simulate import prepare, simulate  # noqa: E402
from sensorless.surfaces_spatial import Cylinder, Plane, Sphere  # noqa: E402

DURATION = 5.0  # s: the whole arc (4 s) and a second of pressing at rest


# the gains the replay below writes out (diagonal K_d), given explicitly so that the
# scenario's own (designed or listed) gains do not change what is replayed
GAINS = dict(K_d=(18.0, 43.0, 22.0, 6.4, 6.0, 0.43), L=(20.0,) * 6, eta=0.02, mu=10.0,
             Gamma_inv=(0.5,) * 66)


@pytest.fixture(scope="module")
def arc():
    """ur5-sphere-arc shortened to 5 s, with the gains above: its preparation and its
    logged run."""
    sc = scenarios.load("ur5-sphere-arc")
    sc = dataclasses.replace(sc, duration=DURATION,
                             controller=dataclasses.replace(sc.controller, **GAINS))
    prep = prepare(sc)
    result = simulate(sc)
    assert result.complete
    return prep, result


def _fd_along(surface, robot, q, qd, h=1e-6):
    """d/dt J_phi(q + t qd) at t = 0 by central differences of the Python geometry."""
    return (surface.J_phi(robot, q + h * qd) - surface.J_phi(robot, q - h * qd)) / (2.0 * h)


@pytest.mark.parametrize("surface", [
    Sphere((0.45, 0.1, 0.0), 0.25, "outside"),
    Sphere((0.45, 0.1, 0.0), 0.6, "inside"),
    Cylinder((0.45, 0.1, 0.0), (0.3, 1.0, 0.2), 0.2, "outside"),
    Plane((0.4, 0.0, 0.2), (0.1, 0.2, 1.0)),
], ids=["sphere", "sphere-inside", "cylinder", "plane"])
def test_rows_are_the_time_derivative_of_J_phi(arc, surface):
    """The compiled Jdot_phi equals d/dt J_phi (Python geometry: n(p) and Pinocchio-tested
    J) at random states; without ndot^T J_v it would not (but on the plane, where ndot = 0)."""
    prep, _ = arc
    robot = prep.robot
    bundle, surface_bundle = robot.bundle(), surface.bundle()
    rng = np.random.default_rng(3)
    q0 = prep.references.q_des[0]
    for _ in range(5):
        q = q0 + rng.normal(scale=0.2, size=robot.n)
        qd = rng.normal(scale=0.8, size=robot.n)
        J_phi, J_phi_dot = constraint_rates(bundle, surface_bundle, q, qd)
        np.testing.assert_allclose(J_phi[0], surface.J_phi(robot, q), rtol=0, atol=1e-13)
        reference = _fd_along(surface, robot, q, qd)
        # h = 1e-6: truncation h^2 |J_phi'''| ~ 1e-12, rounding eps |J_phi| / h ~ 1e-10
        np.testing.assert_allclose(J_phi_dot[0], reference, rtol=0, atol=1e-8)
        p = robot.tool_pose(q)[0:3]
        v = robot.jacobian(q)[0:3] @ qd
        curvature = surface.gradient_rate(p, v) @ robot.jacobian(q)[0:3]
        if not isinstance(surface, Plane):  # the term is far above the tolerance
            assert np.max(np.abs(curvature)) > 1e-2


def test_controller_rate_matches_differences_along_the_logged_run(arc):
    """Along the logged run (the plant's q at 1 kHz), the controller's Jdot_phi at q_k along
    v_k = (q_k+1 - q_k-1) / 2T equals D_T = (J_phi(q_k+1) - J_phi(q_k-1)) / 2T to the
    difference's truncation error, which is (1/2) J_phi''(qdd, v) h^2 + O(h^2 v^3) and so
    estimated from the same check at h = 2T as a quarter of its error (measured: the ratio
    is 1.000 in motion). The velocity is the difference's, not the logged qd_k: the held
    torque makes qdd jump at every sample, so (q_k+1 - q_k-1) / 2T differs from qd_k by
    O(T |jump|) (4e-7 rad/s here), and Jdot_phi is linear in the velocity. The curvature
    term alone is many times the tolerance."""
    prep, r = arc
    bundle, surface = prep.robot.bundle(), prep.surface.bundle()
    T = prep.scenario.control_period
    worst, curvature_min = 0.0, np.inf
    for k in range(500, len(r.t) - 2, 25):  # after the observer's start-up, 180 states
        J = {i: constraint_rates(bundle, surface, r.q[k + i], r.qd[k + i])[0][0]
             for i in (-2, -1, 1, 2)}
        errors = []
        for h in (1, 2):
            v = (r.q[k + h] - r.q[k - h]) / (2.0 * h * T)
            D = (J[h] - J[-h]) / (2.0 * h * T)
            errors.append(np.abs(constraint_rates(bundle, surface, r.q[k], v)[1][0] - D))
        # 2x the h^2-scaled estimate, plus rounding eps |J_phi| / T (J_phi ~ 1 m)
        tolerance = 2.0 * np.max(errors[1]) / 4.0 + 1e-12
        worst = max(worst, np.max(errors[0]) / tolerance)
        p = prep.robot.tool_pose(r.q[k])[0:3]
        J_v = prep.robot.jacobian(r.q[k])[0:3]
        v_tool = J_v @ r.qd[k]
        if np.linalg.norm(v_tool) > 0.02:  # the tool moving (m/s): a curvature term
            term = prep.surface.gradient_rate(p, v_tool) @ J_v
            curvature_min = min(curvature_min, np.max(np.abs(term)) / tolerance)
    assert worst <= 1.0
    assert curvature_min > 100.0  # measured: the term is >= 1e3 times the tolerance


def _documented_torque(robot, surface, gains, p_hat, dF, q, qd_hat, lam_hat, q_des, qd_des,
                       qdd_des, lam_des, h=1e-6):
    """tau of eqs. (28)-(31) (m = 1) with J_phi from the Python geometry and Jdot_phi, Qdot
    as central differences along qd_hat (no code shared with the kernel's rates)."""
    K_d, L = np.asarray(gains.K_d), np.asarray(gains.L)

    def Q_of(x):
        J_phi = surface.J_phi(robot, x)
        return np.eye(len(x)) - np.outer(J_phi, J_phi) / (J_phi @ J_phi)

    J_phi = surface.J_phi(robot, q)
    J_phi_dot = _fd_along(surface, robot, q, qd_hat, h)
    Q = Q_of(q)
    Q_dot = (Q_of(q + h * qd_hat) - Q_of(q - h * qd_hat)) / (2.0 * h)
    e, e_dot, dlam = q - q_des, qd_hat - qd_des, lam_hat - lam_des
    qd_r = Q @ (qd_des - L * e) + gains.eta * J_phi * dF
    s = Q @ (e_dot + L * e) - gains.eta * J_phi * dF
    qdd_r = (Q_dot @ (qd_des - L * e) + Q @ (qdd_des - L * e_dot)
             + gains.eta * (J_phi_dot * dF + J_phi * dlam))
    return -K_d * s + robot.Y(q, qd_hat, qd_r, qdd_r) @ p_hat - J_phi * (lam_des - gains.mu * dF)


def test_logged_torque_is_the_documented_law(arc):
    """The logged tau of ur5-sphere-arc is eq. (31) with qdd_r the derivative of eq. (28):
    the replay (logged y = q, qd_hat, lam_hat, p_hat; dF integrated as the controller does)
    matches to the differences' accuracy; the same replay without the curvature term in
    Jdot_phi differs by far more (measured 1.2e-10 against 0.159 N m)."""
    prep, r = arc
    gains = prep.scenario.controller
    refs = prep.references
    T = prep.scenario.control_period
    lam_hat, lam_des = np.ravel(r.lam_hat), np.ravel(refs.lam_des)
    dF = np.concatenate([[0.0], np.cumsum(T * (lam_hat - lam_des[:len(lam_hat)]))])
    worst, without = 0.0, 0.0
    robot, surface = prep.robot, prep.surface
    for k in range(200, len(r.t), 97):
        case = (robot, surface, gains, r.p_hat[k], dF[k], r.q[k], r.qd_hat[k], lam_hat[k],
                refs.q_des[k], refs.qd_des[k], refs.qdd_des[k], lam_des[k])
        tau = _documented_torque(*case)
        worst = max(worst, np.max(np.abs(tau - r.tau[k])))
        # the term's share: eta dF ndot^T J_v in qdd_r and in Qdot, through Y's inertia
        flat = _flat_torque(*case)
        without = max(without, np.max(np.abs(flat - r.tau[k])))
    # differences h = 1e-6 in Qdot, Jdot_phi: ~1e-10 relative, times H (~1 kg m^2) and
    # the torques (~10 N m); measured ~1e-9 N m
    assert worst < 1e-7
    assert without > 1e-2


def _flat_torque(robot, surface, gains, p_hat, dF, q, qd_hat, *rest):
    """The documented law with the normal frozen at its value at q (ndot = 0): what the
    controller computed before the curvature term."""
    n_at_q = surface.gradient(robot.tool_pose(q)[0:3])

    class Frozen:
        def J_phi(self, robot, x):
            return n_at_q @ robot.jacobian(x)[0:3]

    return _documented_torque(robot, Frozen(), gains, p_hat, dF, q, qd_hat, *rest)
