"""The paper's inclined surface (spec §4, eq. 45) and the projectors of eq. 5.

phi is written here from the spec, phi = cos(w) y - sin(w) (x - sigma), w = 68 deg,
sigma = 0.35 m, independently of `InclinedLine`."""

from __future__ import annotations

import math

import numpy as np
from numba import njit
import pytest

from sensorless import surfaces

OMEGA = math.radians(68.0)
SIGMA = 0.35


def phi_spec(x, y):
    return math.cos(OMEGA) * y - math.sin(OMEGA) * (x - SIGMA)


def random_q(robot, rng):
    return rng.uniform(robot.q_min, robot.q_max)


@njit
def _constraint_value(surface, x):
    return surfaces.constraint_value(surface, x)


def test_phi_matches_spec(surface, rng):
    for x, y in rng.uniform(-1.0, 1.0, (100, 2)):
        # same two products in the same order up to rearrangement: round-off
        assert surface.phi(x, y) == pytest.approx(phi_spec(x, y), abs=1e-15)
        # the kernel form n_x x + n_y y + c used by the plant: round-off on ~1 m terms
        xt = np.array([x, y, 0.3])
        assert _constraint_value(surface.bundle(), xt) == pytest.approx(
            phi_spec(x, y), abs=1e-15)


def test_normal_is_unit_and_points_to_robot(surface):
    n = surface.J_phi_x
    assert np.linalg.norm(n) == pytest.approx(1.0, abs=1e-15)  # cos^2 + sin^2 round-off
    np.testing.assert_allclose(n, [-math.sin(OMEGA), math.cos(OMEGA), 0.0], atol=1e-16)
    # the robot's base (0, 0) is on the positive side, and the normal points towards it
    assert phi_spec(0.0, 0.0) > 0.0 and surface.phi(0.0, 0.0) > 0.0
    assert n[:2] @ (np.array([0.0, 0.0]) - np.array([SIGMA, 0.0])) > 0.0
    # normal is perpendicular to the tangent, tangent is unit
    assert n[:2] @ surface.tangent == pytest.approx(0.0, abs=1e-16)  # round-off
    assert np.linalg.norm(surface.tangent) == pytest.approx(1.0, abs=1e-15)  # round-off


@pytest.mark.parametrize("s", [-0.3, 0.0, 0.25, 0.45, 0.65, 1.2])
def test_points_lie_on_the_surface_at_arc_length(surface, s):
    x, y = surface.point(s)
    assert phi_spec(x, y) == pytest.approx(0.0, abs=1e-15)  # round-off on ~1 m terms
    # arc length from the foot (sigma, 0), signed along increasing height
    assert math.copysign(math.hypot(x - SIGMA, y), y) == pytest.approx(s, abs=1e-15)


def test_J_phi_is_gradient_of_phi_of_fk(robot, surface, rng):
    eps = 1e-6
    for _ in range(200):
        q = random_q(robot, rng)

        def f(qq):
            x, y, _ = robot.fk(qq)
            return phi_spec(x, y)

        grad = np.array([(f(q + eps * e) - f(q - eps * e)) / (2 * eps) for e in np.eye(3)])
        # central differences of ~1 m: round-off ~1e-10
        np.testing.assert_allclose(surface.J_phi(robot, q), grad, rtol=0, atol=1e-8)
        # the kernel used by the plant gives the same row: round-off
        out = np.zeros(3)
        surfaces.constraint_jacobian(surface.bundle(), np.zeros(3), robot.jacobian(q), out)
        np.testing.assert_allclose(out, surface.J_phi(robot, q), atol=1e-15)


def test_J_phi_dot_qd_is_time_derivative(robot, surface, rng):
    eps = 1e-6
    for _ in range(200):
        q = random_q(robot, rng)
        qd = rng.uniform(-3.0, 3.0, 3)
        # d/dt (J_phi(q(t))) qd at t = 0 along q(t) = q + t qd, central differences
        Jphi_dot = (surface.J_phi(robot, q + eps * qd)
                    - surface.J_phi(robot, q - eps * qd)) / (2 * eps)
        # FD error ~1e-9 per entry, times |qd| ~ 3
        assert surface.J_phi_dot_qd(robot, q, qd) == pytest.approx(Jphi_dot @ qd, abs=1e-8)
        # and it is the second time derivative of phi along q + t qd (phi is linear in x)
        x0 = robot.fk(q)
        xp, xm = robot.fk(q + eps * 100 * qd), robot.fk(q - eps * 100 * qd)
        d2phi = (phi_spec(*xp[:2]) - 2 * phi_spec(*x0[:2]) + phi_spec(*xm[:2])) / (eps * 100) ** 2
        # second difference, step 1e-4: round-off 1e-16/1e-8 ~ 1e-8, truncation ~1e-7
        assert surface.J_phi_dot_qd(robot, q, qd) == pytest.approx(d2phi, abs=1e-5)


def test_projectors(robot, surface, rng):
    for _ in range(200):
        q = random_q(robot, rng)
        J_phi = surface.J_phi(robot, q)
        P, Q = surface.P(robot, q), surface.Q(robot, q)
        # all entries are O(1) and the algebra is a handful of flops: round-off
        tol = 1e-14
        np.testing.assert_allclose(P @ P, P, atol=tol)
        np.testing.assert_allclose(P, P.T, atol=tol)
        np.testing.assert_allclose(Q, np.eye(3) - P, atol=tol)
        np.testing.assert_allclose(Q @ J_phi, 0.0, atol=tol)
        np.testing.assert_allclose(P @ J_phi, J_phi, atol=tol)
        # rank 1: one unit eigenvalue, two zeros
        np.testing.assert_allclose(np.linalg.eigvalsh(P), [0.0, 0.0, 1.0], atol=tol)
        assert np.linalg.matrix_rank(P) == 1
        # P = J^+ J with J^+ = J^T (J J^T)^-1 (eq. 5), through the pseudo-inverse
        np.testing.assert_allclose(P, np.linalg.pinv(J_phi[None, :]) @ J_phi[None, :], atol=tol)
        # the kernel used by the compiled loop
        Pk, Qk = np.zeros((3, 3)), np.zeros((3, 3))
        surfaces.projectors(J_phi, Pk, Qk)
        np.testing.assert_allclose(Pk, P, atol=tol)
        np.testing.assert_allclose(Qk, Q, atol=tol)


def test_projector_dot_is_time_derivative(robot, surface, rng):
    eps = 1e-6
    for _ in range(100):
        q = random_q(robot, rng)
        qd = rng.uniform(-3.0, 3.0, 3)
        J_phi = surface.J_phi(robot, q)
        J_phi_dot = surface.J_phi_x @ robot.jacobian_dot(q, qd)
        P_dot = np.zeros((3, 3))
        surfaces.projector_dot(J_phi, J_phi_dot, P_dot)
        P_dot_fd = (surface.P(robot, q + eps * qd) - surface.P(robot, q - eps * qd)) / (2 * eps)
        # FD of O(1) entries along |qd| ~ 3, amplified by 1/|J_phi|^2 near singular rows
        np.testing.assert_allclose(P_dot, P_dot_fd, rtol=0, atol=1e-6)
