"""A groove: two planes at once, m = 2 constraints on the tool point (issue 12).

    phi_r = n_r . p + c_r,   r = 1, 2        (unit n_r towards the tool's side)

The tool presses into both planes (the floor and the wall of a rectangular groove, or the
two flanks of a V): lam = (lam_1, lam_2) in R^2, one force per plane, and the motion left
is along the groove's line (the planes' intersection, direction u = n_1 x n_2). The paper's
quantities in general form (eqs. 1-6, 24-25): J_phi = N J_v (2 x n, N the 2 x 3 matrix of
the normals, J_v the tool point's rows of J), P = J_phi^+ J_phi, Q = I - P.

The kind's kernels (per_constraint: phi and lam are 2-tuples):

- `constraint_value` (phi_1, phi_2); `n_constraints` 2; `constraint_rows` N J and N Jd (flat: no curvature term).
- the rigid plant (`robots.interface.contact_acceleration`): the KKT system of eq. (1)
  with m Lagrange multipliers and Baumgarte stabilisation of each row,
      A lam = -(Jdot_phi qd + 2 a phidot + a^2 phi) - J_phi H^-1 (tau - N),
      A = J_phi H^-1 J_phi^T (m x m, SPD while the normals are independent),
      qdd = H^-1 (tau - N + J_phi^T lam);
  joint Coulomb friction as the default plant, no surface friction (refused on 3-D
  surfaces). The planes are flat: Jdot_phi qd = N (Jdot qd)_v.
- the compliant plant (`plant.contact.model = "compliant"`): each plane its own unilateral
  spring-damper with Coulomb and viscous friction in its own tangent plane (`contact`),
  lam_r = max(0, k delta_r + b deltadot_r); the generic plant step locates the instants
  where either gap changes sign.
- eq. (25) for m constraints (`robots.interface.force_from_disturbance`): u = (J J^T)^-1
  J H z over the task rows, lam = (N N^T)^-1 N u_v: for w = H z = J_phi^T lam exactly
  J^T (N^T lam, 0), so u_v = N^T lam and lam is recovered whatever the angle between the
  planes (for m = 1 and a unit normal, (N N^T)^-1 = 1: the paper's J_phi_x J^-T H z).
- the ideal observer's disturbance (`lumped_disturbance`): z = H^-1 J_phi^T lam.

What m = 2 cannot run (the least-squares and H-weighted recoveries, observers and
controllers written for one constraint, the MuJoCo plant) is
refused at prepare in one line (`simulate._check_constraints`).
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import validate
from .errors import ConfigError
from .kinds import implement, register
from .linalg import cholesky_in_place, cholesky_solve
from .contact import friction_force, normal_force
from .plantlayout import (BAUMGARTE, COMPLIANT, CONTACT, DAMPING, FRICTION_COEFFICIENT,
                          FRICTION_VELOCITY, JOINT_COULOMB, STIFFNESS, VISCOUS,
                          add_unmodelled_drives, contact_modes, friction_speed)
from .robots import interface as rb
from .surfaces import (SurfaceConfig, constraint_rows, constraint_value, gather,
                       n_constraints, normal)
from .surfaces_spatial import _direction, _point, _unit

GrooveSurface = namedtuple("GrooveSurface", "params")  # (n1 (3), c1, n2 (3), c2)
M = 2  # constraints
GrooveSurface.CONSTRAINTS = M  # surfaces.constraint_count


@implement(n_constraints, GrooveSurface)
def _groove_count(surface):
    return 2


@implement(gather, GrooveSurface)
def _groove_gather(surface, a, o):
    return a[o], a[o + 1]


@implement(constraint_value, GrooveSurface)
def _groove_value(surface, x):
    p = surface.params
    return (p[0] * x[0] + p[1] * x[1] + p[2] * x[2] + p[3],
            p[4] * x[0] + p[5] * x[1] + p[6] * x[2] + p[7])


@implement(normal, GrooveSurface)
def _groove_normal(surface, x):
    """The unit bisector of the two normals (as `Groove.gradient`): the direction out of
    the groove, for what needs one direction (a push on the tool, a retract)."""
    p = surface.params
    s_x, s_y, s_z = p[0] + p[4], p[1] + p[5], p[2] + p[6]
    norm = math.sqrt(s_x * s_x + s_y * s_y + s_z * s_z)
    return s_x / norm, s_y / norm, s_z / norm


@implement(constraint_rows, GrooveSurface)
def _groove_rows(surface, x, J, Jd, qd, J_phi, J_phi_dot):  # two planes: no curvature term
    p = surface.params
    n = J.shape[1]
    for r in range(2):
        n_x, n_y, n_z = p[4 * r], p[4 * r + 1], p[4 * r + 2]
        for j in range(n):
            J_phi[r * n + j] = n_x * J[0, j] + n_y * J[1, j] + n_z * J[2, j]
            J_phi_dot[r * n + j] = n_x * Jd[0, j] + n_y * Jd[1, j] + n_z * Jd[2, j]


def _contact_work(c):
    return c.n * c.n + c.task_dim * c.n + 4 * c.n + 2 * M * c.n + c.pose_size + c.task_dim + 12


@implement(rb.contact_acceleration, None, GrooveSurface, work=_contact_work)
def _groove_contact_acceleration(robot, surface, kin, q, qd, tau, p, params, work, qdd):
    n = q.shape[0]
    td = rb.task_dim(robot, q)
    ps = rb.pose_size(robot, q)
    o = 0
    H = work[o:o + n * n].reshape((n, n)); o += n * n
    J = work[o:o + td * n].reshape((td, n)); o += td * n
    a = work[o:o + n]; o += n
    J_phi = work[o:o + M * n]; o += M * n
    B = work[o:o + M * n]; o += M * n  # H^-1 J_phi^T, column r at r n
    x = work[o:o + ps]; o += ps
    jdqd = work[o:o + td]; o += td
    A = work[o:o + M * M].reshape((M, M)); o += M * M
    rhs = work[o:o + M]; o += M
    rb.contact_terms(robot, kin, q, qd, p, x, H, a, J, jdqd)
    phi = constraint_value(surface, x)
    w_s = params[friction_speed(n)]
    for j in range(n):
        f_c = params[JOINT_COULOMB + j]
        a[j] = tau[j] - a[j] - (f_c * math.tanh(qd[j] / w_s) if f_c != 0.0 else 0.0)
    add_unmodelled_drives(params, n, qd, H, a)
    sp = surface.params
    if params[CONTACT] == COMPLIANT:  # each plane its own unilateral contact (`contact`)
        return _compliant_rows(sp, n, J, qd, phi, H, a, params, qdd)
    alpha = params[BAUMGARTE]
    for r in range(M):
        n_x, n_y, n_z = sp[4 * r], sp[4 * r + 1], sp[4 * r + 2]
        phi_dot = 0.0
        for j in range(n):
            row = n_x * J[0, j] + n_y * J[1, j] + n_z * J[2, j]
            J_phi[r * n + j] = row
            phi_dot += row * qd[j]
        # flat planes: Jdot_phi qd = n_r . (Jdot qd)_v
        rhs[r] = -(n_x * jdqd[0] + n_y * jdqd[1] + n_z * jdqd[2] + 2.0 * alpha * phi_dot
                   + alpha * alpha * phi[r])
    inertia_ok = cholesky_in_place(H)
    cholesky_solve(H, a, a)  # a = H^-1 (tau - N - tau_f)
    for r in range(M):
        cholesky_solve(H, J_phi[r * n:(r + 1) * n], B[r * n:(r + 1) * n])
    for r in range(M):
        acc = rhs[r]
        for j in range(n):
            acc -= J_phi[r * n + j] * a[j]
        rhs[r] = acc
        for c in range(M):
            acc = 0.0
            for j in range(n):
                acc += J_phi[r * n + j] * B[c * n + j]
            A[r, c] = acc
    independent = cholesky_in_place(A)
    cholesky_solve(A, rhs, rhs)  # lam
    for j in range(n):
        acc = a[j]
        for r in range(M):
            acc += B[r * n + j] * rhs[r]
        qdd[j] = acc
    if not (inertia_ok and independent):
        for j in range(n):
            qdd[j] = np.nan
        return np.nan, np.nan
    return rhs[0], rhs[1]


@njit(cache=True, error_model="numpy")
def _compliant_rows(sp, n, J, qd, phi, H, a, params, qdd):
    """qdd = H^-1 (a + sum_r J_phi,r^T lam_r + J_v^T f_t,r) for the compliant contact of
    each plane r (normal force and friction in its own tangent plane, `contact`);
    (lam_1, lam_2) returned."""
    v_x = v_y = v_z = 0.0
    for j in range(n):
        v_x += J[0, j] * qd[j]
        v_y += J[1, j] * qd[j]
        v_z += J[2, j] * qd[j]
    lam_1 = lam_2 = 0.0
    for r in range(M):
        n_x, n_y, n_z = sp[4 * r], sp[4 * r + 1], sp[4 * r + 2]
        mode = params[contact_modes(n) + r]
        lam = normal_force(phi[r], n_x * v_x + n_y * v_y + n_z * v_z, params[STIFFNESS],
                           params[DAMPING], mode)
        f_x, f_y, f_z = friction_force(lam, n_x, n_y, n_z, v_x, v_y, v_z,
                                       params[FRICTION_COEFFICIENT], params[VISCOUS],
                                       params[FRICTION_VELOCITY], mode)
        for j in range(n):
            a[j] += ((n_x * lam + f_x) * J[0, j] + (n_y * lam + f_y) * J[1, j]
                     + (n_z * lam + f_z) * J[2, j])
        if r == 0:
            lam_1 = lam
        else:
            lam_2 = lam
    inertia_ok = cholesky_in_place(H)
    cholesky_solve(H, a, qdd)
    if not inertia_ok:
        for j in range(n):
            qdd[j] = np.nan
        return np.nan, np.nan
    return lam_1, lam_2


@implement(rb.lumped_disturbance, None, GrooveSurface,
           work=lambda c: c.n * c.n + c.task_dim * c.n)
def _groove_lumped_disturbance(robot, surface, kin, q, p, lam, work, z):
    n = q.shape[0]
    td = rb.task_dim(robot, q)
    H = work[0:n * n].reshape((n, n))
    J = work[n * n:n * n + td * n].reshape((td, n))
    rb.inertia(robot, kin, q, p, H)
    rb.jacobian(robot, kin, q, J)
    sp = surface.params
    for j in range(n):  # J_phi^T lam = J_v^T (N^T lam)
        f_x = sp[0] * lam[0] + sp[4] * lam[1]
        f_y = sp[1] * lam[0] + sp[5] * lam[1]
        f_z = sp[2] * lam[0] + sp[6] * lam[1]
        z[j] = f_x * J[0, j] + f_y * J[1, j] + f_z * J[2, j]
    cholesky_in_place(H)
    cholesky_solve(H, z, z)


@implement(rb.force_from_disturbance, None, GrooveSurface,
           work=lambda c: (c.n * c.n + c.task_dim * c.n + c.n + c.task_dim * c.task_dim
                           + c.task_dim))
def _groove_force_from_disturbance(robot, surface, kin, q, p, z, work):
    n = q.shape[0]
    td = rb.task_dim(robot, q)
    m = rb.task_rows(n, td)
    H = work[0:n * n].reshape((n, n))
    J = work[n * n:n * n + td * n].reshape((td, n))
    o = n * n + td * n
    w = work[o:o + n]; o += n
    A = work[o:o + td * td].reshape((td, td)); o += td * td
    b = work[o:o + td]
    rb.inertia(robot, kin, q, p, H)
    rb.jacobian(robot, kin, q, J)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += H[i, j] * z[j]
        w[i] = acc
    u = rb.task_space_wrench(J, m, w, A, b)  # the tool wrench whose J^T is w
    # lam = (N N^T)^-1 N u_v (2 x 2, Cramer)
    sp = surface.params
    g11 = sp[0] * sp[0] + sp[1] * sp[1] + sp[2] * sp[2]
    g12 = sp[0] * sp[4] + sp[1] * sp[5] + sp[2] * sp[6]
    g22 = sp[4] * sp[4] + sp[5] * sp[5] + sp[6] * sp[6]
    r1 = sp[0] * u[0] + sp[1] * u[1] + sp[2] * u[2]
    r2 = sp[4] * u[0] + sp[5] * u[1] + sp[6] * u[2]
    det = g11 * g22 - g12 * g12
    return (g22 * r1 - g12 * r2) / det, (g11 * r2 - g12 * r1) / det


# --- geometry object (Python side: prepare, paths, tests) --------------------------------

@dataclass(frozen=True)
class Groove:
    """Two planes through `point` (a point of their common line) with unit normals
    `normal1`, `normal2` towards the tool; the tool presses into both."""

    point: tuple = (0.45, 0.0, 0.2)
    normal1: tuple = (0.0, 0.0, 1.0)
    normal2: tuple = (0.0, -1.0, 0.0)
    spatial = True
    constraints = M

    @property
    def normals(self) -> np.ndarray:
        """N (2, 3): the unit normals, one per row."""
        return np.array([_unit("surface.normal1", self.normal1),
                         _unit("surface.normal2", self.normal2)])

    @property
    def direction(self) -> np.ndarray:
        """u = n_1 x n_2 / |n_1 x n_2|: the groove's line."""
        u = np.cross(*self.normals)
        return u / np.linalg.norm(u)

    def kernel_params(self) -> np.ndarray:
        N = self.normals
        c = -N @ np.asarray(self.point, float)
        return np.array([*N[0], c[0], *N[1], c[1]])

    def bundle(self) -> GrooveSurface:
        return GrooveSurface(self.kernel_params())

    def phi(self, p) -> np.ndarray:
        """(phi_1, phi_2) at the point p, m."""
        return self.normals @ (np.asarray(p, float) - np.asarray(self.point, float))

    def gradient(self, p) -> np.ndarray:
        """The unit bisector of the normals: the direction the tool points out of the
        groove (a task's `held` orientation faces along minus this)."""
        s = self.normals.sum(axis=0)
        return s / np.linalg.norm(s)

    def project(self, p) -> np.ndarray:
        """The point of the groove's line nearest p."""
        a = np.asarray(self.point, float)
        u = self.direction
        return a + u * float(u @ (np.asarray(p, float) - a))

    def J_phi(self, robot, q) -> np.ndarray:
        """J_phi(q) = N J_v(q), shape (2, n)."""
        return self.normals @ robot.jacobian(q)[0:3]

    def J_phi_dot_qd(self, robot, q, qd) -> np.ndarray:
        """Jdot_phi qd = N (Jdot qd)_v (flat planes), shape (2,)."""
        return self.normals @ robot.jacobian_dot_qd(q, qd)[0:3]

    def P(self, robot, q) -> np.ndarray:
        """P = J_phi^+ J_phi (eq. 5), n x n, rank 2."""
        J_phi = self.J_phi(robot, q)
        return np.linalg.pinv(J_phi) @ J_phi

    def Q(self, robot, q) -> np.ndarray:
        """Q = I - P (eq. 5-6): the joint motions that keep both planes."""
        return np.eye(len(q)) - self.P(robot, q)


# smallest sin(angle between the normals): below it the two planes are nearly one and
# J_phi J_phi^T nearly singular (lam_1 + lam_2 determined, not each)
MIN_SINE = 0.1


@register("surface", "groove")
@dataclass(frozen=True)
class GrooveConfig(SurfaceConfig):
    """A groove, two planes (m = 2): `point` on their common line (m), unit `normal1`,
    `normal2` towards the tool (a V-groove's flanks, or a floor and a wall)."""

    kind: str = "groove"
    point: tuple = (0.45, 0.0, 0.2)
    normal1: tuple = (0.0, 0.0, 1.0)
    normal2: tuple = (0.0, -1.0, 0.0)

    def __post_init__(self):
        super().__post_init__()
        _point(self, "point")
        _direction(self, "normal1")
        _direction(self, "normal2")
        n1 = _unit("surface.normal1", self.normal1)
        n2 = _unit("surface.normal2", self.normal2)
        if not np.linalg.norm(np.cross(n1, n2)) >= MIN_SINE:
            raise ConfigError("surface.normal2", list(self.normal2),
                              f"allowed: a direction at more than {math.degrees(math.asin(MIN_SINE)):.1f} "
                              "deg from normal1 (two planes that meet in a line)")

    def build(self) -> Groove:
        return Groove(tuple(map(float, self.point)), tuple(map(float, self.normal1)),
                      tuple(map(float, self.normal2)))


def _vec3(config, name):
    value = validate.numbers_list(config, name)
    if len(value) != 3 or max(abs(v) for v in value) > 100.0:
        raise ConfigError(f"task.{name}", list(value),
                          "allowed: three numbers (x, y, z) from -100 to 100 m")


def _register_task():
    from .tasks_spatial import TaskConfig

    @register("task", "groove-line")
    @dataclass(frozen=True)
    class GrooveLine(TaskConfig):
        """Along the groove's line from `start` to `end` (m, projected on the line)."""

        kind: str = "groove-line"
        start: tuple = (0.4, 0.0, 0.2)
        end: tuple = (0.5, 0.0, 0.2)

        def __post_init__(self):
            super().__post_init__()
            _vec3(self, "start")
            _vec3(self, "end")

        def points(self, surface, sigma):
            self._need(surface, "Groove")
            a, b = surface.project(self.start), surface.project(self.end)
            return a + np.asarray(sigma)[:, None] * (b - a)

    return GrooveLine


GrooveLine = _register_task()
