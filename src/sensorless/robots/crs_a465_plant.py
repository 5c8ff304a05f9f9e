"""The plant kernels of the A465 on the inclined line, on floats (see `sensorless.plant`).

The specialisation of the generic plant kernels (`robots.interface.contact_acceleration`,
`plant_step`) for this robot on a straight surface: the sines and cosines of q once per
evaluation, H inverted by its cofactors, every intermediate a float, no scratch arrays;
error_model="numpy" as in the robot module. Same equations and parameter layout
(`plantlayout`) as the n-joint default in `sensorless.plant`, whose docstring states them.
`surface` below is the line's (n_x, n_y, c) (`surfaces.LineSurface.params`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..kinds import implement, inline_into_callers
from ..linalg import spd_inverse3, symmetric_matvec3
from ..plantlayout import (BAUMGARTE, COMPLIANT, CONTACT, DAMPING, FRICTION_COEFFICIENT,
                           FRICTION_VELOCITY, JOINT_COULOMB, STIFFNESS, VISCOUS, armature,
                           drive_damping, friction_speed)
from ..surfaces import LineSurface
from . import interface as rb
from .crs_a465 import (
    CRSA465Bundle,
    inertia_from_trig,
    jacobian_dot_qd_from_trig,
    jacobian_from_trig,
    link_trig,
    nonlinear_forces_from_trig,
    tool_point_from_trig,
)

# offsets of the joint friction's smoothing speed and of the unmodelled drives' armature and
# damping; the Python functions (the same integers): calling the compiled ones here would load
# numba's compiler into every import of the package
_W_S = getattr(friction_speed, "py_func", friction_speed)(3)  # plain functions under
_ARMATURE = getattr(armature, "py_func", armature)(3)           # NUMBA_DISABLE_JIT=1
_DAMPING = getattr(drive_damping, "py_func", drive_damping)(3)


@njit(cache=True, error_model="numpy", inline="always")
def _with_armature(H, params):
    """(H11, ..., H33) of inertia_from_trig with the plant's unmodelled armature on the
    diagonal (unchanged where it is 0, as `plantlayout.add_unmodelled_drives`)."""
    a1, a2, a3 = params[_ARMATURE], params[_ARMATURE + 1], params[_ARMATURE + 2]
    return (H[0] + a1 if a1 != 0.0 else H[0], H[1], H[2],
            H[3] + a2 if a2 != 0.0 else H[3], H[4],
            H[5] + a3 if a3 != 0.0 else H[5])


@njit(cache=True, error_model="numpy", inline="always")
def _drive_damping(d, qd):
    """The unmodelled drive's viscous torque d qd, N m (none when d = 0)."""
    return d * qd if d != 0.0 else 0.0


@njit(cache=True, error_model="numpy")
def _joint_friction(f_c, qd, w_s):
    """Joint Coulomb friction f_c tanh(qd / w_s), N m (none, and no tanh, when f_c = 0)."""
    return f_c * math.tanh(qd / w_s) if f_c != 0.0 else 0.0


@njit(cache=True, error_model="numpy")
def constrained_acceleration(q, qd, tau, p, surface, params):
    """(qdd1, qdd2, qdd3, lam): eq. (1) on the surface, the computation of `contact_dynamics`.

    q and qd are arrays or 3-tuples (the RK4 stages pass tuples); the sines and cosines of
    q are computed once and shared by H, N, the tool point and the Jacobians, and every
    intermediate stays a float. All NaN if H(q) is not positive definite.
    """
    return acceleration_from_trig(link_trig(q), qd, tau, p, surface, params)


@njit(cache=True, error_model="numpy", inline="always")
def acceleration_from_trig(t, qd, tau, p, surface, params):
    """`constrained_acceleration` at the q whose trigonometry is t = link_trig(q)."""
    # A non-positive-definite H gives NaNs that run through to qdd; no early return, which
    # would keep numba from pruning the reference counting of the array arguments.
    H_inv, positive = spd_inverse3(_with_armature(inertia_from_trig(t, p), params))
    N = nonlinear_forces_from_trig(t, qd, p)
    J11, J12, J13, J21, J22, J23 = jacobian_from_trig(t)
    n_x, n_y = surface[0], surface[1]
    x_tool, y_tool = tool_point_from_trig(t)
    phi = surface[0] * x_tool + surface[1] * y_tool + surface[2]
    J_phi = (n_x * J11 + n_y * J21, n_x * J12 + n_y * J22, n_x * J13 + n_y * J23)
    # tangent t = (n_y, -n_x): the direction of increasing arc length
    J_t = (n_y * J11 - n_x * J21, n_y * J12 - n_x * J22, n_y * J13 - n_x * J23)
    phi_dot = J_phi[0] * qd[0] + J_phi[1] * qd[1] + J_phi[2] * qd[2]
    v_t = J_t[0] * qd[0] + J_t[1] * qd[1] + J_t[2] * qd[2]
    w_s = params[_W_S]
    a = (tau[0] - N[0] - _joint_friction(params[JOINT_COULOMB], qd[0], w_s)
         - _drive_damping(params[_DAMPING], qd[0]),
         tau[1] - N[1] - _joint_friction(params[JOINT_COULOMB + 1], qd[1], w_s)
         - _drive_damping(params[_DAMPING + 1], qd[1]),
         tau[2] - N[2] - _joint_friction(params[JOINT_COULOMB + 2], qd[2], w_s)
         - _drive_damping(params[_DAMPING + 2], qd[2]))
    slip = math.tanh(v_t / params[FRICTION_VELOCITY]) if params[FRICTION_COEFFICIENT] > 0.0 else 0.0
    if params[CONTACT] == COMPLIANT:
        qdd, lam = _compliant_contact(H_inv, a, J_phi, J_t, phi, phi_dot, v_t, slip,
                                      params[STIFFNESS], params[DAMPING], params[FRICTION_COEFFICIENT],
                                      params[VISCOUS])
    else:
        jdqd = jacobian_dot_qd_from_trig(t, qd)
        # Jdot_phi qd = J_phi_x (Jdot qd): the surface normal is constant.
        qdd, lam = _rigid_contact(H_inv, a, J_phi, J_t, phi, phi_dot,
                                  n_x * jdqd[0] + n_y * jdqd[1], v_t, slip,
                                  params[BAUMGARTE], params[FRICTION_COEFFICIENT],
                                  params[VISCOUS])
    return qdd[0], qdd[1], qdd[2], (lam if positive else np.nan)


@njit(cache=True, error_model="numpy")
def _compliant_contact(H_inv, a, J_phi, J_t, phi, phi_dot, v_t, slip, k_e, b_e, mu, b_t):
    """(qdd, lam) with the unilateral spring-damper: lam = max(0, k_e delta + b_e deltadot)."""
    delta = -phi
    lam = k_e * delta - b_e * phi_dot if delta > 0.0 else 0.0
    if lam < 0.0:
        lam = 0.0  # the surface pushes, never pulls
    f_t = -mu * lam * slip - (b_t * v_t if lam > 0.0 else 0.0)
    qdd = symmetric_matvec3(H_inv, (a[0] + J_phi[0] * lam + J_t[0] * f_t,
                                    a[1] + J_phi[1] * lam + J_t[1] * f_t,
                                    a[2] + J_phi[2] * lam + J_t[2] * f_t))
    return qdd, lam


@njit(cache=True, error_model="numpy")
def _rigid_contact(H_inv, a, J_phi, J_t, phi, phi_dot, J_phi_dot_qd, v_t, slip, alpha, mu, b_t):
    """(qdd, lam) on the rigid surface: qdd = a + b lam, lam from phi'' + 2 a phi' + a^2 phi = 0
    (Baumgarte rate alpha). The tangential friction that lam itself causes is folded into b.
    """
    friction = b_t * v_t
    a = symmetric_matvec3(H_inv, (a[0] - J_t[0] * friction, a[1] - J_t[1] * friction,
                                  a[2] - J_t[2] * friction))
    pull = mu * slip
    b = symmetric_matvec3(H_inv, (J_phi[0] - pull * J_t[0], J_phi[1] - pull * J_t[1],
                                  J_phi[2] - pull * J_t[2]))
    rhs = -(J_phi_dot_qd + 2.0 * alpha * phi_dot + alpha * alpha * phi)
    num = rhs - J_phi[0] * a[0] - J_phi[1] * a[1] - J_phi[2] * a[2]
    lam = num / (J_phi[0] * b[0] + J_phi[1] * b[1] + J_phi[2] * b[2])
    if lam < 0.0 and mu > 0.0:  # pulling: friction grows with |lam|, so flip its sign
        b = symmetric_matvec3(H_inv, (J_phi[0] + pull * J_t[0], J_phi[1] + pull * J_t[1],
                                      J_phi[2] + pull * J_t[2]))
        lam = num / (J_phi[0] * b[0] + J_phi[1] * b[1] + J_phi[2] * b[2])
    return (a[0] + b[0] * lam, a[1] + b[1] * lam, a[2] + b[2] * lam), lam


@njit(cache=True, error_model="numpy")
def contact_dynamics(q, qd, tau, p, surface, params, qdd):
    """Joint acceleration `qdd` and the normal contact force lam (returned).

    The array form of `constrained_acceleration`. Returns NaN for lam (and qdd) if H(q) is
    not positive definite.
    """
    qdd[0], qdd[1], qdd[2], lam = constrained_acceleration(q, qd, tau, p, surface, params)
    return lam


@njit(cache=True, error_model="numpy")
def _euler3(x, h, v):
    """x + h v for 3-vectors (arrays or tuples), as a tuple."""
    return x[0] + h * v[0], x[1] + h * v[1], x[2] + h * v[2]


@njit(cache=True, error_model="numpy")
def rk4_step(q, qd, tau, p, surface, params, h, q_next, qd_next):
    """One classical RK4 step of length h (s) with the torque held; returns lam at the start.

    q_next / qd_next may alias q / qd (they are written last).
    """
    return rk4_step_at(link_trig(q), q, qd, tau, p, surface, params, h, q_next, qd_next)


@njit(cache=True, error_model="numpy", inline="always")
def rk4_step_at(q_trig, q, qd, tau, p, surface, params, h, q_next, qd_next):
    """`rk4_step` given q_trig = link_trig(q), which the loop also uses for the tool pose.

    Inlined (as `acceleration_from_trig`), so that the extra layer costs no call: numba
    counts references to the array arguments at every call that is not inlined.
    """
    a1 = acceleration_from_trig(q_trig, qd, tau, p, surface, params)
    q2 = _euler3(q, 0.5 * h, qd)
    v2 = _euler3(qd, 0.5 * h, a1)
    a2 = constrained_acceleration(q2, v2, tau, p, surface, params)
    q3 = _euler3(q, 0.5 * h, v2)
    v3 = _euler3(qd, 0.5 * h, a2)
    a3 = constrained_acceleration(q3, v3, tau, p, surface, params)
    q4 = _euler3(q, h, v3)
    v4 = _euler3(qd, h, a3)
    a4 = constrained_acceleration(q4, v4, tau, p, surface, params)
    w = h / 6.0
    q_new = (q[0] + w * (qd[0] + 2.0 * v2[0] + 2.0 * v3[0] + v4[0]),
             q[1] + w * (qd[1] + 2.0 * v2[1] + 2.0 * v3[1] + v4[1]),
             q[2] + w * (qd[2] + 2.0 * v2[2] + 2.0 * v3[2] + v4[2]))
    qd_new = (qd[0] + w * (a1[0] + 2.0 * a2[0] + 2.0 * a3[0] + a4[0]),
              qd[1] + w * (a1[1] + 2.0 * a2[1] + 2.0 * a3[1] + a4[1]),
              qd[2] + w * (a1[2] + 2.0 * a2[2] + 2.0 * a3[2] + a4[2]))
    q_next[0], q_next[1], q_next[2] = q_new
    qd_next[0], qd_next[1], qd_next[2] = qd_new
    return a1[3]


@njit(cache=True, error_model="numpy")
def lumped_disturbance(q, p, surface, lam, z):
    """z1 = H^-1(q) J_phi^T lam (eq. 10): what an ideal observer's z1_hat would be."""
    t = link_trig(q)
    H_inv, _ = spd_inverse3(inertia_from_trig(t, p))
    J11, J12, J13, J21, J22, J23 = jacobian_from_trig(t)
    n_x, n_y = surface[0], surface[1]
    z[0], z[1], z[2] = symmetric_matvec3(H_inv, ((n_x * J11 + n_y * J21) * lam,
                                                 (n_x * J12 + n_y * J22) * lam,
                                                 (n_x * J13 + n_y * J23) * lam))


@implement(rb.contact_acceleration, CRSA465Bundle, LineSurface)
def _contact_acceleration(robot, surface, kin, q, qd, tau, p, params, work, qdd):
    qdd[0], qdd[1], qdd[2], lam = acceleration_from_trig(kin, qd, tau, p, surface.params, params)
    return lam


@implement(rb.plant_step, CRSA465Bundle, LineSurface)
def _plant_step(robot, surface, kin, q, qd, tau, p, params, h, work, q_next, qd_next):
    inline_into_callers()
    return rk4_step_at(kin, q, qd, tau, p, surface.params, params, h, q_next, qd_next)


@implement(rb.lumped_disturbance, CRSA465Bundle, LineSurface)
def _lumped_disturbance(robot, surface, kin, q, p, lam, work, z):
    lumped_disturbance(q, p, surface.params, lam, z)
