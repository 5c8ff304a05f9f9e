"""CRS A465, joints 2, 3 and 5, as a planar 3R arm in a vertical plane (spec §3).

Dynamics with exactly 15 parameters: 12 inertial/gravity groups and 3 viscous friction
coefficients (spec §3.1), written in closed form. The kernels below are numba-compiled
plain functions over float64 arrays that write into caller-provided outputs (no
allocation), so that the compiled closed loop calls them directly; `CRSA465` wraps them
for interactive use. Each is a thin wrapper of a `*_from_trig` kernel that returns floats,
which the plant, the observer and the controller call with the trigonometry of q computed
once (`link_trig`).

Kernels are compiled with error_model="numpy": a division by zero gives inf or NaN, which
the loop's divergence check reports, instead of raising; a kernel that cannot raise also
spares its callers numba's reference counting of their arrays.

Conventions (spec §2): task frame on the base plate, x towards the surface, y up, gravity
g0 along -y; shoulder at (0, D1); q1 from the horizontal, q2 and q3 relative; tool
orientation phi = q1 + q2 + q3.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from ..borrow import flat
from ..kinds import implement, inline_into_callers
from ..linalg import cramer3, spd_inverse3, symmetric_matvec3
from ..surfaces import LineSurface
from . import interface as rb
from .base import RobotModel, register

# The compiled kernels' view of this robot (see `robots.interface`): no data besides the
# closed forms below, so `constants` is a size-1 dummy.
CRSA465Bundle = namedtuple("CRSA465Bundle", "constants")

# Kinematics [sourced]: public CRS A465 DH data (spec §3), metres.
D1 = 0.3302  # base plate -> shoulder (joint 2 axis)
L1 = 0.3048  # upper arm, J2 -> J3
L2 = 0.3302  # forearm, J3 -> J5
L3 = 0.0762  # wrist -> flange (tool point, no tool)
G0 = 9.81  # m/s^2

# Planar joint limits in radians (CRS limits mapped by q1 = 90deg - J2, q2 = -J3, q3 = -J5).
Q_MIN = np.radians(np.array([0.0, -110.0, -105.0]))
Q_MAX = np.radians(np.array([180.0, 110.0, 105.0]))

# Physical values behind the nominal parameter vector (spec §3.1).
MASSES = (6.0, 4.0, 1.2)  # kg
COM_AXIAL = (0.15, 0.12, 0.05)  # lc1, lc2, lc3 in m
COM_LATERAL_3 = 0.01  # d3 in m
INERTIAS = (0.25, 0.14, 0.02)  # kg m^2 about each centre of mass, rotor inertia included
VISCOUS = (2.0, 1.5, 0.5)  # N m s/rad


def parameters_from_physical(masses, com_axial, com_lateral_3, inertias, viscous, g0=G0):
    """The 15-vector p of spec §3.1 from link masses, centres of mass, inertias, friction."""
    m1, m2, m3 = masses
    lc1, lc2, lc3 = com_axial
    d3 = com_lateral_3
    i1, i2, i3 = inertias
    return np.array([
        i1 + m1 * lc1**2 + (m2 + m3) * L1**2,
        i2 + m2 * lc2**2 + m3 * L2**2,
        i3 + m3 * (lc3**2 + d3**2),
        L1 * (m2 * lc2 + m3 * L2),
        m3 * L2 * lc3,
        m3 * L2 * d3,
        m3 * L1 * lc3,
        m3 * L1 * d3,
        g0 * (m1 * lc1 + (m2 + m3) * L1),
        g0 * (m2 * lc2 + m3 * L2),
        g0 * m3 * lc3,
        g0 * m3 * d3,
        viscous[0],
        viscous[1],
        viscous[2],
    ])


P_NOMINAL = parameters_from_physical(MASSES, COM_AXIAL, COM_LATERAL_3, INERTIAS, VISCOUS)


# Two forms: `inertia(q, p, out)` and its siblings (further down) are the robot's interface
# (`RobotModel.kernels`): arrays in, outputs written. Each wraps a `*_from_trig` kernel that
# takes the sines and cosines of the link angles (`link_trig`) and returns its entries as a
# tuple of floats, so that one evaluation of the dynamics computes the trigonometry once
# and keeps every intermediate in registers.

LinkTrig = namedtuple("LinkTrig", "c1 s1 c2 s2 c3 s3 c12 s12 c23 s23 c123 s123")


@njit(cache=True, error_model="numpy")
def link_trig(q):
    """Cosines and sines of q1, q2, q3 and of the sums q1+q2, q2+q3, q1+q2+q3 (a LinkTrig).

    Three sin/cos pairs and the angle-addition formulas: every term of the model at q is
    built from these twelve numbers.
    """
    c1, s1 = math.cos(q[0]), math.sin(q[0])
    c2, s2 = math.cos(q[1]), math.sin(q[1])
    c3, s3 = math.cos(q[2]), math.sin(q[2])
    c12 = c1 * c2 - s1 * s2
    s12 = s1 * c2 + c1 * s2
    c23 = c2 * c3 - s2 * s3
    s23 = s2 * c3 + c2 * s3
    c123 = c12 * c3 - s12 * s3
    s123 = s12 * c3 + c12 * s3
    return LinkTrig(c1, s1, c2, s2, c3, s3, c12, s12, c23, s23, c123, s123)


@njit(cache=True, error_model="numpy")
def inertia_from_trig(t, p):
    """(H11, H12, H13, H22, H23, H33) of the inertia matrix, eq. (1), spec §3.1."""
    a3 = p[4] * t.c3 - p[5] * t.s3
    a23 = p[6] * t.c23 - p[7] * t.s23
    return (p[0] + p[1] + p[2] + 2.0 * p[3] * t.c2 + 2.0 * a3 + 2.0 * a23,
            p[1] + p[2] + p[3] * t.c2 + 2.0 * a3 + a23,
            p[2] + a3 + a23,
            p[1] + p[2] + 2.0 * a3,
            p[2] + a3,
            p[2])


@njit(cache=True, error_model="numpy")
def coriolis_coefficients(t, p):
    """(h2, h3, h23) of spec §3.1: the Christoffel symbols are sums of these times qd."""
    return (p[3] * t.s2,
            p[4] * t.s3 + p[5] * t.c3,
            p[6] * t.s23 + p[7] * t.c23)


@njit(cache=True, error_model="numpy")
def gravity_from_trig(t, p):
    """(g1, g2, g3), the gravity torque of eq. (1): the gradient of the potential energy."""
    g3 = p[10] * t.c123 - p[11] * t.s123
    return (p[8] * t.c1 + p[9] * t.c12 + g3, p[9] * t.c12 + g3, g3)


@njit(cache=True, error_model="numpy")
def nonlinear_forces_from_trig(t, qd, p):
    """(N1, N2, N3) = C(q, qd) qd + D qd + g(q), eq. (11)."""
    h2, h3, h23 = coriolis_coefficients(t, p)
    w1 = qd[0]
    w12 = qd[0] + qd[1]
    w123 = w12 + qd[2]
    # C(q, qd) qd, the rows of the Christoffel matrix of `coriolis` multiplied out.
    cqd0 = -(h2 + h23) * qd[1] * (w1 + w12) - (h3 + h23) * qd[2] * (w12 + w123)
    cqd1 = (h2 + h23) * w1 * w1 - h3 * qd[2] * (w12 + w123)
    cqd2 = (h3 + h23) * w1 * w1 + h3 * qd[1] * (w1 + w12)
    g1, g2, g3 = gravity_from_trig(t, p)
    return (cqd0 + p[12] * qd[0] + g1, cqd1 + p[13] * qd[1] + g2, cqd2 + p[14] * qd[2] + g3)


@njit(cache=True, error_model="numpy")
def regressor_from_trig(t, qd, v, a, out):
    """Slotine-Li regressor Y(q, qd, v, a) of eq. (30), row-major into the flat `out` (45,):
    Y[i, c] = out[15 i + c]. See `regressor`.
    """
    c2, s2, c3, s3, c23, s23 = t.c2, t.s2, t.c3, t.s3, t.c23, t.s23
    a1, a2, a3 = a[0], a[1], a[2]
    v1, v2, v3 = v[0], v[1], v[2]
    w1 = qd[0]
    w12 = qd[0] + qd[1]
    S = w12 + qd[2]
    a12 = a1 + a2
    a123 = a12 + a3
    R1, R2, R3 = 0, 15, 30  # rows 1, 2, 3; out[R2 + c] = Y[2, c + 1] in the spec's numbering
    out[0:45] = 0.0
    # p1 .. p3: the constant inertia groups
    out[R1 + 0] = a1
    out[R1 + 1] = a12
    out[R2 + 1] = a12
    out[R1 + 2] = a123
    out[R2 + 2] = a123
    out[R3 + 2] = a123
    # p4: l1 (m2 lc2 + m3 l2), through c2 / s2
    out[R1 + 3] = (2.0 * a1 + a2) * c2 - qd[1] * v1 * s2 - v2 * w12 * s2
    out[R2 + 3] = a1 * c2 + w1 * v1 * s2
    # p5, p6: wrist offsets through q3
    e5 = (2.0 * a1 + 2.0 * a2 + a3) * c3 - qd[2] * (v1 + v2) * s3 - v3 * S * s3
    e6 = -(2.0 * a1 + 2.0 * a2 + a3) * s3 - qd[2] * (v1 + v2) * c3 - v3 * S * c3
    out[R1 + 4] = e5
    out[R2 + 4] = e5
    out[R3 + 4] = a12 * c3 + (v1 + v2) * w12 * s3
    out[R1 + 5] = e6
    out[R2 + 5] = e6
    out[R3 + 5] = -a12 * s3 + (v1 + v2) * w12 * c3
    # p7, p8: wrist offsets through q2 + q3
    out[R1 + 6] = (2.0 * a1 + a2 + a3) * c23 - v1 * (qd[1] + qd[2]) * s23 - (v2 + v3) * S * s23
    out[R2 + 6] = a1 * c23 + w1 * v1 * s23
    out[R3 + 6] = out[R2 + 6]
    out[R1 + 7] = -(2.0 * a1 + a2 + a3) * s23 - v1 * (qd[1] + qd[2]) * c23 - (v2 + v3) * S * c23
    out[R2 + 7] = -a1 * s23 + w1 * v1 * c23
    out[R3 + 7] = out[R2 + 7]
    # p9 .. p12: gravity groups
    out[R1 + 8] = t.c1
    out[R1 + 9] = t.c12
    out[R2 + 9] = t.c12
    out[R1 + 10] = t.c123
    out[R2 + 10] = t.c123
    out[R3 + 10] = t.c123
    out[R1 + 11] = -t.s123
    out[R2 + 11] = -t.s123
    out[R3 + 11] = -t.s123
    # p13 .. p15: viscous friction acts on the (estimated) joint velocity, D qd as in eq. (30)
    out[R1 + 12] = qd[0]
    out[R2 + 13] = qd[1]
    out[R3 + 14] = qd[2]


@njit(cache=True, error_model="numpy")
def tool_point_from_trig(t):
    """Tool point (x, y) on the base-plate frame (spec §3), m."""
    return (L1 * t.c1 + L2 * t.c12 + L3 * t.c123,
            D1 + L1 * t.s1 + L2 * t.s12 + L3 * t.s123)


@njit(cache=True, error_model="numpy")
def jacobian_from_trig(t):
    """(J11, J12, J13, J21, J22, J23): the rows of J(q) for x and y (the phi row is ones)."""
    j13 = -L3 * t.s123
    j12 = j13 - L2 * t.s12
    j23 = L3 * t.c123
    j22 = j23 + L2 * t.c12
    return (j12 - L1 * t.s1, j12, j13, j22 + L1 * t.c1, j22, j23)


@njit(cache=True, error_model="numpy")
def jacobian_dot_from_trig(t, qd):
    """The x and y rows of dJ/dt along qd, as `jacobian_from_trig` (the phi row is zero)."""
    w1 = qd[0]
    w12 = qd[0] + qd[1]
    w123 = w12 + qd[2]
    d13 = -L3 * t.c123 * w123
    d12 = d13 - L2 * t.c12 * w12
    d23 = -L3 * t.s123 * w123
    d22 = d23 - L2 * t.s12 * w12
    return (d12 - L1 * t.c1 * w1, d12, d13, d22 - L1 * t.s1 * w1, d22, d23)


@njit(cache=True, error_model="numpy")
def jacobian_dot_qd_from_trig(t, qd):
    """(x, y) of the velocity-product acceleration Jdot(q, qd) qd of the tool point."""
    w1 = qd[0]
    w12 = qd[0] + qd[1]
    w123 = w12 + qd[2]
    return (-(L1 * t.c1 * w1 * w1 + L2 * t.c12 * w12 * w12 + L3 * t.c123 * w123 * w123),
            -(L1 * t.s1 * w1 * w1 + L2 * t.s12 * w12 * w12 + L3 * t.s123 * w123 * w123))


@njit(cache=True, error_model="numpy")
def write_symmetric(terms, out):
    """The symmetric 3x3 matrix with upper triangle (m11, m12, m13, m22, m23, m33) into out."""
    m11, m12, m13, m22, m23, m33 = terms
    out[0, 0] = m11
    out[0, 1] = m12
    out[0, 2] = m13
    out[1, 1] = m22
    out[1, 2] = m23
    out[2, 2] = m33
    out[1, 0] = m12
    out[2, 0] = m13
    out[2, 1] = m23


@njit(cache=True, error_model="numpy")
def _write_task_rows(rows, phi_row, out):
    """Rows x and y of a 3x3 task-space matrix from `rows`, and the phi row all `phi_row`."""
    for j in range(3):
        out[0, j] = rows[j]
        out[1, j] = rows[3 + j]
        out[2, j] = phi_row


@njit(cache=True, error_model="numpy")
def inertia(q, p, out):
    """Inertia matrix H(q) of eq. (1), spec §3.1; writes the symmetric 3x3 into `out`."""
    write_symmetric(inertia_from_trig(link_trig(q), p), out)


@njit(cache=True, error_model="numpy")
def coriolis(q, qd, p, out):
    """Coriolis/centrifugal matrix C(q, qd) in Christoffel form, so that Hdot - 2C is skew."""
    coriolis_from_trig(link_trig(q), qd, p, out)


@njit(cache=True, error_model="numpy")
def coriolis_from_trig(t, qd, p, out):
    """`coriolis` at the q whose trigonometry is t."""
    h2, h3, h23 = coriolis_coefficients(t, p)
    w12 = qd[0] + qd[1]
    w123 = w12 + qd[2]
    out[0, 0] = -(h2 + h23) * qd[1] - (h3 + h23) * qd[2]
    out[0, 1] = -(h2 + h23) * w12 - (h3 + h23) * qd[2]
    out[0, 2] = -(h3 + h23) * w123
    out[1, 0] = (h2 + h23) * qd[0] - h3 * qd[2]
    out[1, 1] = -h3 * qd[2]
    out[1, 2] = -h3 * w123
    out[2, 0] = (h3 + h23) * qd[0] + h3 * qd[1]
    out[2, 1] = h3 * w12
    out[2, 2] = 0.0


@njit(cache=True, error_model="numpy")
def gravity(q, p, out):
    """Gravity torque g(q) of eq. (1); the gradient of the potential energy."""
    out[0], out[1], out[2] = gravity_from_trig(link_trig(q), p)


@njit(cache=True, error_model="numpy")
def nonlinear_forces(q, qd, p, out):
    """N(q, qd) = C(q, qd) qd + D qd + g(q), eq. (11)."""
    out[0], out[1], out[2] = nonlinear_forces_from_trig(link_trig(q), qd, p)


@njit(cache=True, error_model="numpy")
def regressor(q, qd, v, a, out):
    """Slotine-Li regressor Y(q, qd, v, a), eq. (30): Y p = H a + C(q, qd) v + D qd + g.

    `v` is the reference velocity qd_r, `a` the reference acceleration qdd_r; `out` is a
    C-contiguous 3x15.
    """
    regressor_from_trig(link_trig(q), qd, v, a, out.reshape(45))


@njit(cache=True, error_model="numpy")
def forward_kinematics(q, out):
    """Tool point and orientation (x, y, phi) on the base-plate frame (spec §3)."""
    out[0], out[1], out[2] = pose_from_trig(link_trig(q), q)


@njit(cache=True, error_model="numpy")
def pose_from_trig(t, q):
    """(x, y, phi) of the tool from t = link_trig(q): the tool point and q1 + q2 + q3."""
    x, y = tool_point_from_trig(t)
    return x, y, q[0] + q[1] + q[2]


@njit(cache=True, error_model="numpy")
def jacobian(q, out):
    """Task Jacobian J(q) = d(x, y, phi)/dq (spec §3)."""
    _write_task_rows(jacobian_from_trig(link_trig(q)), 1.0, out)


@njit(cache=True, error_model="numpy")
def jacobian_dot(q, qd, out):
    """Time derivative of the task Jacobian along qd."""
    _write_task_rows(jacobian_dot_from_trig(link_trig(q), qd), 0.0, out)


@njit(cache=True, error_model="numpy")
def jacobian_dot_qd(q, qd, out):
    """The velocity-product acceleration Jdot(q, qd) qd of the tool point."""
    out[0], out[1] = jacobian_dot_qd_from_trig(link_trig(q), qd)
    out[2] = 0.0


def _wrap(angle):
    """Angle in (-pi, pi]: every joint range of the A465 lies inside one turn."""
    return np.pi - np.mod(np.pi - angle, 2.0 * np.pi)


def inverse_kinematics(x, y, phi, elbow="up"):
    """Joint angles for the tool pose (x, y, phi); arrays broadcast. No limit check here.

    Returns (q, reachable) where `reachable` is False where the wrist point is out of reach.
    Elbow "up" is the branch with q2 < 0 (the elbow above the shoulder-wrist line).
    """
    x, y, phi = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float),
                                    np.asarray(phi, float))
    wx = x - L3 * np.cos(phi)
    wy = y - D1 - L3 * np.sin(phi)
    cos_q2 = (wx**2 + wy**2 - L1**2 - L2**2) / (2.0 * L1 * L2)
    reachable = np.abs(cos_q2) <= 1.0
    sign = -1.0 if elbow == "up" else 1.0
    q2 = sign * np.arccos(np.clip(cos_q2, -1.0, 1.0))
    q1 = _wrap(np.arctan2(wy, wx) - np.arctan2(L2 * np.sin(q2), L1 + L2 * np.cos(q2)))
    q3 = _wrap(phi - q1 - q2)
    return np.stack([q1, q2, q3], axis=-1), reachable


# --- the generic robot kernels (robots.interface) for this robot, on its closed forms ---

@implement(rb.n_joints, CRSA465Bundle)
def _n_joints(robot, q):
    return 3


@implement(rb.at, CRSA465Bundle)
def _at(robot, q):
    return link_trig(q)


@implement(rb.inertia, CRSA465Bundle)
def _inertia(robot, kin, q, p, H):
    write_symmetric(inertia_from_trig(kin, p), H)


@implement(rb.coriolis, CRSA465Bundle)
def _coriolis(robot, kin, q, qd, p, C):
    coriolis_from_trig(kin, qd, p, C)


@implement(rb.gravity, CRSA465Bundle)
def _gravity(robot, kin, q, p, g):
    g[0], g[1], g[2] = gravity_from_trig(kin, p)


@implement(rb.nonlinear_forces, CRSA465Bundle)
def _nonlinear_forces(robot, kin, q, qd, p, N):
    N[0], N[1], N[2] = nonlinear_forces_from_trig(kin, qd, p)


@implement(rb.regressor, CRSA465Bundle)
def _regressor(robot, kin, q, qd, v, a, Y):
    regressor_from_trig(kin, qd, v, a, flat(Y))


@implement(rb.tool_pose, CRSA465Bundle)
def _tool_pose(robot, kin, q, x):
    x[0], x[1], x[2] = pose_from_trig(kin, q)


@implement(rb.jacobian, CRSA465Bundle)
def _jacobian(robot, kin, q, J):
    _write_task_rows(jacobian_from_trig(kin), 1.0, J)


@implement(rb.jacobian_dot, CRSA465Bundle)
def _jacobian_dot(robot, kin, q, qd, Jd):
    _write_task_rows(jacobian_dot_from_trig(kin, qd), 0.0, Jd)


@implement(rb.jacobian_dot_qd, CRSA465Bundle)
def _jacobian_dot_qd(robot, kin, q, qd, a):
    a[0], a[1] = jacobian_dot_qd_from_trig(kin, qd)
    a[2] = 0.0


@implement(rb.free_acceleration, CRSA465Bundle)
def _free_acceleration(robot, kin, q, qd, tau, p, work, out):
    """H^-1 (tau - N) by the cofactor inverse, on floats (as the observer always did)."""
    inline_into_callers()
    H_inv, _ = spd_inverse3(inertia_from_trig(kin, p))
    N = nonlinear_forces_from_trig(kin, (qd[0], qd[1], qd[2]), p)
    out[0], out[1], out[2] = symmetric_matvec3(H_inv, (tau[0] - N[0], tau[1] - N[1],
                                                       tau[2] - N[2]))


@implement(rb.force_from_disturbance, CRSA465Bundle, LineSurface)
def _force_from_disturbance(robot, surface, kin, q, p, z, work):
    """lam_hat = J_phi_x J^-T(q) H(q) z, eq. (25), on floats."""
    inline_into_callers()
    J11, J12, J13, J21, J22, J23 = jacobian_from_trig(kin)
    w = symmetric_matvec3(inertia_from_trig(kin, p), (z[0], z[1], z[2]))
    # solve J^T u = H z, then project on the surface normal
    u1, u2, _, _ = cramer3(((J11, J21, 1.0), (J12, J22, 1.0), (J13, J23, 1.0)), w)
    return surface.params[0] * u1 + surface.params[1] * u2


@register("crs-a465")
class CRSA465(RobotModel):
    """The CRS A465's joints 2, 3, 5 as a planar 3R arm with 15-parameter dynamics (spec §3).

    The paper's robot: n = 3 joints, ``p_nominal`` the 15 parameters of eq. (27) (the last
    three the viscous frictions), closed-form kernels compiled with numba. The methods take
    and return numpy arrays in SI units and radians.
    """

    n = 3
    n_params = 15
    link_lengths = (L1, L2, L3)
    shoulder_height = D1
    g0 = G0
    q_min = Q_MIN
    q_max = Q_MAX
    # its parameters include what the drives add (spec: link plus reflected rotor inertia;
    # viscous friction p13-p15): identification adds no drive columns by default
    drives_in_model = True
    p_nominal = P_NOMINAL
    kernels = {
        "inertia": inertia,
        "coriolis": coriolis,
        "gravity": gravity,
        "nonlinear_forces": nonlinear_forces,
        "regressor": regressor,
        "forward_kinematics": forward_kinematics,
        "jacobian": jacobian,
        "jacobian_dot": jacobian_dot,
        "jacobian_dot_qd": jacobian_dot_qd,
    }

    def bundle(self):
        """What the compiled kernels read (see `robots.interface`)."""
        return CRSA465Bundle(np.zeros(1))

    def friction(self, p):
        """Viscous friction matrix from a parameter vector.

        Parameters
        ----------
        p : array_like, shape (15,)
            Dynamic parameters of eq. (27).

        Returns
        -------
        ndarray, shape (3, 3)
            D = diag(p13, p14, p15), N m s/rad.
        """
        return np.diag(np.asarray(p, float)[12:15])

    def _inverse_kinematics(self, x, y, phi, elbow):
        return inverse_kinematics(x, y, phi, elbow)
