"""The register-level kernels behind the fast loop (issue 4) against independent numpy:
the shared link trigonometry, the 3x3 tuple linear algebra, the projector products of the
controller, the tuple form of the plant, and borrowed (reference-count free) views."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from sensorless.borrow import borrowed
from sensorless.controllers.adaptive_hybrid import normal_projection_rate, tangent_projection
from sensorless.linalg import cramer3, spd_inverse3, symmetric_matvec3
from sensorless.plant import plant_params
from sensorless.robots.crs_a465_plant import constrained_acceleration, contact_dynamics
from sensorless.robots import crs_a465 as crs
from sensorless.surfaces import projector_dot, projectors


def upper(M):
    return (M[0, 0], M[0, 1], M[0, 2], M[1, 1], M[1, 2], M[2, 2])


def test_link_trig_equals_direct_sines_and_cosines(rng):
    for q in rng.uniform(-math.pi, math.pi, (200, 3)):
        t = crs.link_trig(q)
        angles = {"1": q[0], "2": q[1], "3": q[2], "12": q[0] + q[1], "23": q[1] + q[2],
                  "123": q[0] + q[1] + q[2]}
        for name, angle in angles.items():
            # angle-addition formulas: a few ulp of absolute error on numbers of order 1
            assert getattr(t, "c" + name) == pytest.approx(math.cos(angle), abs=1e-15)
            assert getattr(t, "s" + name) == pytest.approx(math.sin(angle), abs=1e-15)


def test_spd_inverse3_and_products(rng):
    for _ in range(200):
        A = rng.normal(size=(3, 3))
        H = A @ A.T + 0.1 * np.eye(3)
        inverse, positive = spd_inverse3(upper(H))
        assert positive
        H_inv = np.linalg.inv(H)
        # cofactors of a matrix with condition number up to ~1e3: relative round-off
        np.testing.assert_allclose(inverse, upper(H_inv), rtol=1e-10, atol=1e-12 * np.abs(H_inv).max())
        b = rng.normal(size=3)
        np.testing.assert_allclose(symmetric_matvec3(upper(H), b), H @ b, rtol=1e-13, atol=1e-13)
        M = rng.normal(size=(3, 3))
        *x, det = cramer3(tuple(map(tuple, M)), tuple(b))
        np.testing.assert_allclose(x, np.linalg.solve(M, b), rtol=1e-9, atol=1e-9)
        assert det == pytest.approx(np.linalg.det(M), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("H", [np.diag([1.0, -1.0, 1.0]), np.zeros((3, 3)),
                               np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]])])
def test_spd_inverse3_refuses_indefinite(H):
    inverse, positive = spd_inverse3(upper(H))
    assert not positive and np.all(np.isnan(inverse))


def test_projector_products_equal_the_surface_projectors(rng):
    P, Q, P_dot = np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3))
    for _ in range(200):
        J_phi, J_phi_dot, x = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        projectors(J_phi, P, Q)
        projector_dot(J_phi, J_phi_dot, P_dot)
        norm2 = float(J_phi @ J_phi)
        np.testing.assert_allclose(tangent_projection(J_phi, norm2, x), Q @ x, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(normal_projection_rate(J_phi, J_phi_dot, norm2, x), P_dot @ x,
                                   rtol=1e-11, atol=1e-11)


@pytest.mark.parametrize("contact", ["rigid", "compliant"])
def test_tuple_and_array_plant_evaluations_agree_bit_for_bit(rng, surface, contact):
    # the RK4 stages pass tuples, contact_dynamics arrays: the same arithmetic
    params = plant_params(3, contact=contact, friction_coefficient=0.3, viscous_friction=2.0,
                          joint_coulomb=(0.5, 0.3, 0.1))
    kernel_surface = surface.kernel_params()
    qdd = np.zeros(3)
    for _ in range(50):
        q = rng.uniform(crs.Q_MIN, crs.Q_MAX)
        qd, tau = rng.normal(size=3), rng.normal(size=3) * 5.0
        lam = contact_dynamics(q, qd, tau, crs.P_NOMINAL, kernel_surface, params, qdd)
        *qdd_tuple, lam_tuple = constrained_acceleration(tuple(q), tuple(qd), tau, crs.P_NOMINAL,
                                                         kernel_surface, params)
        assert np.array_equal(qdd, qdd_tuple) and (lam == lam_tuple or math.isnan(lam))


@njit
def _write_through(a, value):
    view = borrowed(a)
    view[1] = value
    return view[0] + view[1]


@njit
def _nested(pair):
    (a, b), c = borrowed(pair)
    return a[0] + b[2] + c


def test_borrowed_views_share_the_memory():
    a = np.array([1.0, 2.0, 3.0])
    assert _write_through(a, 5.0) == 6.0
    assert a[1] == 5.0
    assert _nested(((a, np.arange(3.0)), 0.5)) == 1.0 + 2.0 + 0.5
    assert borrowed.__module__ == "sensorless.borrow" and borrowed(a) is a  # Python: identity
