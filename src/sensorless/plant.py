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
from .kinds import NO_NRT, implement, inline_into_callers, work_of
from .linalg import cholesky_in_place, cholesky_solve, cholesky_solve2
from .plantlayout import (BAUMGARTE, COMPLIANT, CONTACT, DAMPING, FRICTION_COEFFICIENT,
                          FRICTION_VELOCITY, JOINT_COULOMB, MODE_BY_STATE, MODE_OFF, MODE_ON,
                          RIGID, STIFFNESS, VISCOUS, add_unmodelled_drives, contact_modes,
                          friction_speed)
from .robots import interface as rb
from .contact import friction_force, normal_force
from .surfaces import constraint_rows, constraint_value, n_constraints, normal, normal_rate
from .per_constraint import component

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
    modes = np.full(plantlayout.MAX_CONTACTS, plantlayout.MODE_BY_STATE)
    out = np.concatenate([head, joint, [joint_friction_speed], arm, damp, modes]).astype(float)
    assert out.shape == (plantlayout.size(n),)
    return out


def work_size(n: int, task_dim: int = 3, pose_size: int = 3) -> int:
    """Floats of scratch the n-joint default plant needs (RK4 stages included)."""
    return (n * n + (task_dim + 12) * n + pose_size + task_dim + 3 + n * n + n
            + (task_dim + 6) * n + pose_size + rb.work_size(n, task_dim, pose_size))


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
        # planar surfaces: tangent (n_y, -n_x), increasing arc length (a 3-D surface's
        # friction: the compliant contact's below; the rigid one's is refused at prepare)
        J_t[j] = n_y * J[0, j] - n_x * J[1, j]
        phi_dot += J_phi[j] * qd[j]
        v_t += J_t[j] * qd[j]
        a[j] = tau[j] - a[j] - _joint_friction(params[JOINT_COULOMB + j], qd[j], w_s)
    add_unmodelled_drives(params, n, qd, H, a)
    mu = params[FRICTION_COEFFICIENT]
    b_t = params[VISCOUS]
    slip = math.tanh(v_t / params[FRICTION_VELOCITY]) if mu > 0.0 else 0.0
    inertia_ok = cholesky_in_place(H)
    if params[CONTACT] == COMPLIANT and td > 3:  # a 3-D surface: friction in its tangent plane
        v_x = v_y = v_z = 0.0
        for j in range(n):
            v_x += J[0, j] * qd[j]
            v_y += J[1, j] * qd[j]
            v_z += J[2, j] * qd[j]
        mode = params[contact_modes(n)]
        lam = normal_force(phi, phi_dot, params[STIFFNESS], params[DAMPING], mode)
        f_x, f_y, f_z = friction_force(lam, n_x, n_y, n_z, v_x, v_y, v_z, mu, b_t,
                                       params[FRICTION_VELOCITY], mode)
        for j in range(n):
            a[j] += J_phi[j] * lam + J[0, j] * f_x + J[1, j] * f_y + J[2, j] * f_z
        cholesky_solve(H, a, qdd)
    elif params[CONTACT] == COMPLIANT:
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


# Event location of the compliant contact (`contact`). Constraint r's force is on where
# g_r = k delta_r + b min(0, deltadot_r) > 0 (delta_r = -phi_r: in the surface, and the
# damper not pulling), a function continuous in the state whose zeros are the contact's
# switches: touch (delta = 0 moving in, where lam jumps from 0 to b deltadot) and the
# damper's release (k delta + b deltadot = 0, a kink). RK4 across a switch is first order
# (a stage that sees the other side's law is weighted over the whole step), so the plant
# step integrates each constraint in a fixed mode (on: the spring-damper unclipped; off:
# no force; plantlayout.MODE_*), set from the sign of g_r at the step's start: a smooth
# right-hand side. Where some g_r has changed sign at the step's end, the switch is found
# by regula falsi (Illinois) on g_r after an RK4 step of a fraction of the step, to k
# EVENT_TOLERANCE and past the switch; the mode flips there and the step is completed
# from that state. At most MAX_EVENTS switches per plant step, each with at most
# EVENT_ITERATIONS tries. Outside the step the modes are MODE_BY_STATE (the clipped law).
EVENT_TOLERANCE = 1e-10  # m of spring (1e-5 N on 1e5 N/m), far below the damper's jump
EVENT_ITERATIONS = 40
MAX_EVENTS = 3


def _switch_work(c):
    from .surfaces import constraint_count

    return c.pose_size + c.task_dim * c.n + 2 * constraint_count(c.surface) * c.n


def _step_work(c):
    return (10 * c.n + _switch_work(c) + work_of(rb.contact_acceleration, c, c.robot, c.surface))


@njit(**NO_NRT)
def _rk4(robot, surface, kin, q, qd, tau, p, params, h, work, q_next, qd_next):
    """One classical RK4 step of h with tau held; lam at the start (returned)."""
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


@njit(**NO_NRT)
def _switch(robot, surface, q, qd, params, work, r):
    """g_r = k delta_r + b min(0, deltadot_r) at (q, qd), N: > 0 where constraint r's force
    is on (see EVENT_TOLERANCE)."""
    n = rb.n_joints(robot, q)
    td = rb.task_dim(robot, q)
    ps = rb.pose_size(robot, q)
    m = n_constraints(surface)
    o = 0
    x = work[o:o + ps]; o += ps
    J = matrix(work[o:], td, n); o += td * n
    J_phi = work[o:o + m * n]; o += m * n
    J_phi_dot = work[o:o + m * n]
    kin = rb.at(robot, q)
    rb.tool_pose(robot, kin, q, x)
    rb.jacobian(robot, kin, q, J)
    constraint_rows(surface, x, J, J, qd, J_phi, J_phi_dot)  # (J as Jd: its rate unused)
    phi_dot = 0.0
    for j in range(n):
        phi_dot += J_phi[r * n + j] * qd[j]
    # deltadot = -phi_dot: b min(0, deltadot) = -b max(0, phi_dot)
    return -params[STIFFNESS] * component(constraint_value(surface, x), r) \
        - params[DAMPING] * max(0.0, phi_dot)


@njit(**NO_NRT)
def _set_modes(robot, surface, q, qd, params, work):
    """Each constraint's mode from the sign of its switch g_r at (q, qd)."""
    o = contact_modes(rb.n_joints(robot, q))
    for r in range(n_constraints(surface)):
        params[o + r] = MODE_BY_STATE  # g_r does not depend on the mode
        g = _switch(robot, surface, q, qd, params, work, r)
        params[o + r] = MODE_ON if g > 0.0 else MODE_OFF


@njit(**NO_NRT)
def _crossing(robot, surface, q, qd, params, work):
    """(r, g_r) of the first constraint whose switch g_r at (q, qd) has the other sign
    than its mode, or (-1, 0)."""
    o = contact_modes(rb.n_joints(robot, q))
    for r in range(n_constraints(surface)):
        g = _switch(robot, surface, q, qd, params, work, r)
        if (g > 0.0) != (params[o + r] == MODE_ON):
            return r, g
    return -1, 0.0


@njit(**NO_NRT)
def event_step(robot, surface, kin, q, qd, tau, p, params, h, work, q_next, qd_next):
    """One plant step of h with the compliant contact's switches located (see
    EVENT_TOLERANCE); lam at the start (returned, by the clipped law of the state)."""
    n = rb.n_joints(robot, q)
    o = 0
    qa = work[o:o + n]; o += n  # the start of the part of the step left
    qda = work[o:o + n]; o += n
    scratch = work[o:]; o += (rb.pose_size(robot, q) + rb.task_dim(robot, q) * n
                              + 2 * n_constraints(surface) * n)
    sub = work[o:]
    for j in range(n):
        qa[j] = q[j]
        qda[j] = qd[j]
    modes = contact_modes(n)
    # the modes of the start; lam there is the same in its mode as by the clipped law (on:
    # g > 0 implies k delta + b deltadot > 0, off: the clipped law gives 0)
    _set_modes(robot, surface, qa, qda, params, scratch)
    lam = _rk4(robot, surface, kin, qa, qda, tau, p, params, h, sub, q_next, qd_next)
    tol = params[STIFFNESS] * EVENT_TOLERANCE
    left = h
    for event in range(MAX_EVENTS):
        r, g_b = _crossing(robot, surface, q_next, qd_next, params, scratch)
        if r < 0:
            break
        on = params[modes + r] == MODE_ON
        g_a = tol if on else -tol  # the start is on the mode's side (or within tol of it)
        s_a, s_b = 0.0, 1.0  # the bracket, as fractions of `left`
        side = 0
        s = 1.0
        for it in range(EVENT_ITERATIONS):
            s = (s_a * g_b - s_b * g_a) / (g_b - g_a)
            _rk4(robot, surface, rb.at(robot, qa), qa, qda, tau, p, params, s * left, sub,
                 q_next, qd_next)
            g = _switch(robot, surface, q_next, qd_next, params, scratch, r)
            past = (g > 0.0) != on
            if past and abs(g) <= tol:
                break
            if not past:
                s_a, g_a = s, g
                if side == -1:  # Illinois: halve the end kept twice
                    g_b *= 0.5
                side = -1
            else:
                s_b, g_b = s, g
                if side == 1:
                    g_a *= 0.5
                side = 1
        for j in range(n):  # restart at the switch, in the other mode
            qa[j] = q_next[j]
            qda[j] = qd_next[j]
        params[modes + r] = MODE_OFF if on else MODE_ON
        left *= 1.0 - s
        _rk4(robot, surface, rb.at(robot, qa), qa, qda, tau, p, params, left, sub, q_next,
             qd_next)
    for r in range(n_constraints(surface)):
        params[modes + r] = MODE_BY_STATE
    return lam


@implement(rb.plant_step, work=lambda c: _step_work(c))
def _plant_step(robot, surface, kin, q, qd, tau, p, params, h, work, q_next, qd_next):
    inline_into_callers()
    if params[CONTACT] == COMPLIANT and rb.task_dim(robot, q) > 3:  # an arm in 3-D
        return event_step(robot, surface, kin, q, qd, tau, p, params, h, work, q_next,
                          qd_next)
    return _rk4(robot, surface, kin, q, qd, tau, p, params, h, work, q_next, qd_next)


@njit(cache=True)
def rk4_only_step(robot, surface, q, qd, tau, p, params, h, work, q_next, qd_next):
    """One RK4 step without event location (the baseline event_step is measured against)."""
    return _rk4(robot, surface, rb.at(robot, q), q, qd, tau, p, params, h, work, q_next,
                qd_next)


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
    """The robot on the surface (spec §6): forward dynamics with the contact force.

    The rigid constraint is enforced by a Lagrange multiplier with Baumgarte stabilisation
    (eq. 1 with phi = 0, eq. 2), or, through `options`, a compliant unilateral surface with
    friction. For interactive use and tests: the compiled loop calls the plant kernels
    directly; this wrapper allocates and is not for per-step use in a fast loop.

    Parameters
    ----------
    robot : RobotModel
        The arm (e.g. ``CRSA465()``).
    surface : surface geometry
        The surface (e.g. ``InclinedLine()``).
    baumgarte : float, optional
        alpha of the constraint stabilisation phidd + 2 alpha phid + alpha^2 phi = 0, 1/s
        (default 50).
    options : tuple, optional
        ``plant_params`` keywords as (name, value) pairs: contact model, friction.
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
        p = np.asarray(self.robot.p_nominal if p is None else p, float).view()
        # read-only, as the closed loop passes its parameter schedule: the flag is part of
        # numba's type, so these calls load the plant kernels a run compiled (and cached)
        # instead of compiling the same kernels again for a writable p
        p.flags.writeable = False
        return (self.robot.bundle(), self.surface.bundle(), np.asarray(q, float),
                np.asarray(qd, float), np.asarray(tau, float), p, self.params())

    def dynamics(self, q, qd, tau, p=None):
        """Joint accelerations and contact force at a state under a torque.

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles, rad.
        qd : array_like, shape (n,)
            Joint velocities, rad/s.
        tau : array_like, shape (n,)
            Joint torque, N m.
        p : array_like, shape (n_params,), optional
            The plant's dynamic parameters; default ``robot.p_nominal``.

        Returns
        -------
        qdd : ndarray, shape (n,)
            Joint accelerations, rad/s^2.
        lam : float
            Contact force lam of eq. (1), N (> 0: the tool presses on the surface).
        """
        qdd = np.zeros(self.robot.n)
        lam = contact_dynamics(*self._args(q, qd, tau, p), np.zeros(self.work_size()), qdd)
        return qdd, lam

    def step(self, q, qd, tau, h, p=None):
        """One RK4 step of h seconds with the torque held (zero-order hold).

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles, rad.
        qd : array_like, shape (n,)
            Joint velocities, rad/s.
        tau : array_like, shape (n,)
            Joint torque held over the step, N m.
        h : float
            Step length, s (e.g. the control period).
        p : array_like, shape (n_params,), optional
            The plant's dynamic parameters; default ``robot.p_nominal``.

        Returns
        -------
        q_next : ndarray, shape (n,)
            Joint angles after the step, rad.
        qd_next : ndarray, shape (n,)
            Joint velocities after the step, rad/s.
        lam : float
            Contact force at the start of the step, N.
        """
        q_next = np.zeros(self.robot.n)
        qd_next = np.zeros(self.robot.n)
        robot, surface, q, qd, tau, p, params = self._args(q, qd, tau, p)
        lam = rk4_step(robot, surface, q, qd, tau, p, params, float(h),
                       np.zeros(self.work_size()), q_next, qd_next)
        return q_next, qd_next, lam
