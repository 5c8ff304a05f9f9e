"""The plant: the arm on the surface, forward dynamics and one RK4 step (spec §6).

Two contact models, both with optional tangential surface friction and joint Coulomb
friction the controller does not model:

rigid (default, the paper's): a bilateral holonomic constraint phi(q) = 0 (eq. 2),
index-reduced to the acceleration level with Baumgarte stabilisation,

    N   = C(q, qd) qd + D qd + g(q)                                   (eq. 11)
    lam = -[J_phi H^-1 (tau - N) + Jdot_phi qd + 2 a phidot + a^2 phi] / (J_phi H^-1 J_phi^T)
    qdd = H^-1 (tau - N + J_phi^T lam)                                (eq. 1)

compliant: a unilateral spring-damper normal to the surface; with penetration
delta = -phi > 0, lam = max(0, k_e delta + b_e deltadot), and lam = 0 off the surface.

Surface friction acts along the tangent t of the surface on the tool point with
f_t = -mu |lam| tanh(v_t / v_s) - b_t v_t (v_t = J_t qd, J_t = t^T J(q)[0:2]); for the rigid
contact it enters the constraint equation, which stays linear in lam once the sign of
lam is known. Joint friction: tau_f = f_c tanh(qd / w_s). The drives' armature a and viscous damping d
that the model lacks (`plant.unmodelled`) make H + diag(a) and N + diag(d) qd.

lam is the true contact force (ground truth for logs and metrics only); lam <= 0 on the
rigid surface means the tool would lift off, and the plant reports it rather than hiding it.

The parameter array's layout is `plantlayout` (named offsets). The kernels here are the
n-joint defaults of the generic plant kernels `robots.interface.contact_acceleration` and
`plant_step`, written on the robot's and the surface's generic kernels (arrays, a Cholesky
solve); a robot may specialise them (the A465 does, on floats: `robots.crs_a465_plant`).
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import plantlayout
from .errors import nonnegative_per_joint, scalar_or_per_joint
from .borrow import matrix
from .kinds import implement, inline_into_callers, work_of
from .linalg import cholesky_in_place, cholesky_solve, cholesky_solve2
from .plantlayout import (BAUMGARTE, COMPLIANT, CONTACT, DAMPING, FRICTION_COEFFICIENT,
                          FRICTION_VELOCITY, JOINT_COULOMB, RIGID, STIFFNESS, VISCOUS,
                          add_unmodelled_drives, friction_speed)
from .robots import interface as rb
from .surfaces import constraint_value, normal, normal_rate

__all__ = ["COMPLIANT", "RIGID", "ConstrainedPlant", "plant_params", "work_size"]


def plant_params(n, contact="rigid", baumgarte=50.0, stiffness=1e5, damping=500.0,
                 friction_coefficient=0.0, viscous_friction=0.0, friction_velocity=1e-3,
                 joint_coulomb=None, joint_friction_speed=1e-2, armature=None,
                 drive_damping=None) -> np.ndarray:
    """The plant's parameter array (layout: `plantlayout`). armature (kg m^2) and
    drive_damping (N m s/rad): the unmodelled drives, one number for every joint or n."""
    joint = (np.zeros(n) if joint_coulomb is None else
             nonnegative_per_joint("plant.joint_coulomb", joint_coulomb, n, "N m"))
    arm = scalar_or_per_joint("plant.unmodelled.armature",
                              0.0 if armature is None else armature, n, "kg m^2")
    damp = scalar_or_per_joint("plant.unmodelled.damping",
                               0.0 if drive_damping is None else drive_damping, n, "N m s/rad")
    head = [RIGID if contact == "rigid" else COMPLIANT, baumgarte, stiffness, damping,
            friction_coefficient, viscous_friction, friction_velocity]
    out = np.concatenate([head, joint, [joint_friction_speed], arm, damp]).astype(float)
    assert out.shape == (plantlayout.size(n),)
    return out


def work_size(n: int, task_dim: int = 3, pose_size: int = 3) -> int:
    """Floats of scratch the n-joint default plant needs (RK4 stages included)."""
    return (n * n + (task_dim + 12) * n + pose_size + task_dim + 3 + n * n + n
            + rb.work_size(n, task_dim, pose_size))


@njit(cache=True, error_model="numpy")
def _joint_friction(f_c, qd, w_s):
    """Joint Coulomb friction f_c tanh(qd / w_s), N m (none, and no tanh, when f_c = 0)."""
    return f_c * math.tanh(qd / w_s) if f_c != 0.0 else 0.0


@implement(rb.contact_acceleration, work=lambda c: (c.n * c.n + c.task_dim * c.n + 4 * c.n
                                                    + c.pose_size + c.task_dim + 3))
def _contact_acceleration(robot, surface, kin, q, qd, tau, p, params, work, qdd):
    inline_into_callers()
    n = rb.n_joints(robot, q)
    td = rb.task_dim(robot, q)
    ps = rb.pose_size(robot, q)
    o = 0
    H = matrix(work[o:], n, n); o += n * n
    J = matrix(work[o:], td, n); o += td * n
    a = work[o:o + n]; o += n
    b = work[o:o + n]; o += n
    J_phi = work[o:o + n]; o += n
    J_t = work[o:o + n]; o += n
    x = work[o:o + ps]; o += ps
    jdqd = work[o:o + td]; o += td
    xd = work[o:o + 3]; o += 3
    # tool pose, H, N (into a), J and Jdot qd (also for the compliant contact, which does
    # not use it: one call lets the robot share its trigonometry)
    rb.contact_terms(robot, kin, q, qd, p, x, H, a, J, jdqd)
    phi = constraint_value(surface, x)
    n_x, n_y, n_z = normal(surface, x)
    phi_dot = 0.0
    v_t = 0.0
    w_s = params[friction_speed(n)]
    for j in range(n):
        J_phi[j] = n_x * J[0, j] + n_y * J[1, j] + n_z * J[2, j]
        # planar surfaces: tangent (n_y, -n_x), increasing arc length (spatial surfaces
        # have no surface friction: refused at prepare)
        J_t[j] = n_y * J[0, j] - n_x * J[1, j]
        phi_dot += J_phi[j] * qd[j]
        v_t += J_t[j] * qd[j]
        a[j] = tau[j] - a[j] - _joint_friction(params[JOINT_COULOMB + j], qd[j], w_s)
    add_unmodelled_drives(params, n, qd, H, a)
    mu = params[FRICTION_COEFFICIENT]
    b_t = params[VISCOUS]
    slip = math.tanh(v_t / params[FRICTION_VELOCITY]) if mu > 0.0 else 0.0
    inertia_ok = cholesky_in_place(H)
    if params[CONTACT] == COMPLIANT:
        lam = params[STIFFNESS] * -phi - params[DAMPING] * phi_dot if phi < 0.0 else 0.0
        if lam < 0.0:
            lam = 0.0  # the surface pushes, never pulls
        f_t = -mu * lam * slip - (b_t * v_t if lam > 0.0 else 0.0)
        for j in range(n):
            a[j] += J_phi[j] * lam + J_t[j] * f_t
        cholesky_solve(H, a, qdd)
    else:
        alpha = params[BAUMGARTE]
        for r in range(3):  # the tool point's velocity (planar: x, y, orientation rate)
            acc = 0.0
            for j in range(n):
                acc += J[r, j] * qd[j]
            xd[r] = acc
        dn_x, dn_y, dn_z = normal_rate(surface, x, xd)
        # Jdot_phi qd = sum_k n_k (Jdot qd)_k + ndot_k (J qd)_k: the curvature term
        J_phi_dot_qd = (n_x * jdqd[0] + n_y * jdqd[1] + n_z * jdqd[2]
                        + dn_x * xd[0] + dn_y * xd[1] + dn_z * xd[2])
        friction = b_t * v_t
        pull = mu * slip
        for j in range(n):
            a[j] -= J_t[j] * friction
            b[j] = J_phi[j] - pull * J_t[j]
        cholesky_solve2(H, a, a, b, b)  # H^-1 of both in one pass
        rhs = -(J_phi_dot_qd + 2.0 * alpha * phi_dot + alpha * alpha * phi)
        num = rhs
        den = 0.0
        for j in range(n):
            num -= J_phi[j] * a[j]
            den += J_phi[j] * b[j]
        lam = num / den
        if lam < 0.0 and mu > 0.0:  # pulling: friction grows with |lam|, so flip its sign
            for j in range(n):
                b[j] = J_phi[j] + pull * J_t[j]
            cholesky_solve(H, b, b)
            den = 0.0
            for j in range(n):
                den += J_phi[j] * b[j]
            lam = num / den
        for j in range(n):
            qdd[j] = a[j] + b[j] * lam
    if not inertia_ok:
        for j in range(n):
            qdd[j] = np.nan
        return np.nan
    return lam


@implement(rb.plant_step, work=lambda c: 8 * c.n + work_of(rb.contact_acceleration, c,
                                                               c.robot, c.surface))
def _plant_step(robot, surface, kin, q, qd, tau, p, params, h, work, q_next, qd_next):
    inline_into_callers()
    n = rb.n_joints(robot, q)
    o = 0
    a1 = work[o:o + n]; o += n
    a2 = work[o:o + n]; o += n
    a3 = work[o:o + n]; o += n
    a4 = work[o:o + n]; o += n
    qs = work[o:o + n]; o += n
    v2 = work[o:o + n]; o += n
    v3 = work[o:o + n]; o += n
    v4 = work[o:o + n]; o += n
    sub = work[o:]
    lam = rb.contact_acceleration(robot, surface, kin, q, qd, tau, p, params, sub, a1)
    for j in range(n):
        qs[j] = q[j] + 0.5 * h * qd[j]
        v2[j] = qd[j] + 0.5 * h * a1[j]
    rb.contact_acceleration(robot, surface, rb.at(robot, qs), qs, v2, tau, p, params, sub, a2)
    for j in range(n):
        qs[j] = q[j] + 0.5 * h * v2[j]
        v3[j] = qd[j] + 0.5 * h * a2[j]
    rb.contact_acceleration(robot, surface, rb.at(robot, qs), qs, v3, tau, p, params, sub, a3)
    for j in range(n):
        qs[j] = q[j] + h * v3[j]
        v4[j] = qd[j] + h * a3[j]
    rb.contact_acceleration(robot, surface, rb.at(robot, qs), qs, v4, tau, p, params, sub, a4)
    w = h / 6.0
    for j in range(n):  # q_next / qd_next may alias q / qd: q[j], qd[j] are read first
        q_new = q[j] + w * (qd[j] + 2.0 * v2[j] + 2.0 * v3[j] + v4[j])
        qd_new = qd[j] + w * (a1[j] + 2.0 * a2[j] + 2.0 * a3[j] + a4[j])
        q_next[j] = q_new
        qd_next[j] = qd_new
    return lam


@implement(rb.lumped_disturbance, work=lambda c: c.n * c.n + c.task_dim * c.n + c.pose_size)
def _lumped_disturbance(robot, surface, kin, q, p, lam, work, z):
    n = rb.n_joints(robot, q)
    td = rb.task_dim(robot, q)
    H = matrix(work, n, n)
    J = matrix(work[n * n:], td, n)
    x = work[n * n + td * n:n * n + td * n + rb.pose_size(robot, q)]
    rb.inertia(robot, kin, q, p, H)
    rb.jacobian(robot, kin, q, J)
    rb.tool_pose(robot, kin, q, x)
    n_x, n_y, n_z = normal(surface, x)
    for j in range(n):
        z[j] = (n_x * J[0, j] + n_y * J[1, j] + n_z * J[2, j]) * lam
    cholesky_in_place(H)
    cholesky_solve(H, z, z)


@njit(cache=True)
def contact_dynamics(robot, surface, q, qd, tau, p, params, work, qdd):
    """qdd on the surface (written) and the contact force lam (returned), at (q, qd, tau)."""
    return rb.contact_acceleration(robot, surface, rb.at(robot, q), q, qd, tau, p, params,
                                   work, qdd)


@njit(cache=True)
def rk4_step(robot, surface, q, qd, tau, p, params, h, work, q_next, qd_next):
    """One RK4 step of length h (s) with tau held; lam at the start (returned)."""
    return rb.plant_step(robot, surface, rb.at(robot, q), q, qd, tau, p, params, h, work,
                         q_next, qd_next)


@dataclass(frozen=True)
class ConstrainedPlant:
    """The robot on the surface (spec §6), for interactive use and tests.

    The compiled loop calls the plant kernels directly; this wrapper allocates and is not
    for per-step use in a loop. `options` are `plant_params` keywords (contact model,
    friction).
    """

    robot: object
    surface: object
    baumgarte: float = 50.0
    options: tuple = ()

    def work_size(self):
        return work_size(self.robot.n, *rb.task_sizes(self.robot))

    def params(self):
        return plant_params(self.robot.n, baumgarte=self.baumgarte, **dict(self.options))

    def _args(self, q, qd, tau, p):
        p = self.robot.p_nominal if p is None else np.asarray(p, float)
        return (self.robot.bundle(), self.surface.bundle(), np.asarray(q, float),
                np.asarray(qd, float), np.asarray(tau, float), p, self.params())

    def dynamics(self, q, qd, tau, p=None):
        """(qdd, lam) at state (q, qd) under torque tau."""
        qdd = np.zeros(self.robot.n)
        lam = contact_dynamics(*self._args(q, qd, tau, p), np.zeros(self.work_size()), qdd)
        return qdd, lam

    def step(self, q, qd, tau, h, p=None):
        """(q_next, qd_next, lam) after one RK4 step of h seconds with tau held."""
        q_next = np.zeros(self.robot.n)
        qd_next = np.zeros(self.robot.n)
        robot, surface, q, qd, tau, p, params = self._args(q, qd, tau, p)
        lam = rk4_step(robot, surface, q, qd, tau, p, params, float(h),
                       np.zeros(self.work_size()), q_next, qd_next)
        return q_next, qd_next, lam
