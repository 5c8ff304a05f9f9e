"""Tasks in space (issue 12, item 3): a path on a 3-D surface, the tool orientation, and
the joint reference by inverse kinematics with redundancy resolution, for any spatial
robot (built on the generic kernels `tool_pose` and `jacobian` only).

Paths (registered kinds of the `task` section, `register("task", name)`), all timed by the
quintic sigma(t) = 10 u^3 - 15 u^4 + 6 u^5, u = t / duration (spec §5), then held:

    plane-segment    from `start` to `end` (both projected on the plane)
    plane-circle     a circle of `radius` around `centre` (projected) in the plane, `turns`
    sphere-arc       the great-circle arc from `start` to `end` (projected on the sphere)
    cylinder-helix   from `start` (projected), `turns` around the axis rising `rise` per turn

Orientation: "held" keeps R_des = R_0, the rotation whose tool z axis points into the
surface at the start (-n(p_0)) with its x axis as close to world x as that allows, then
turned by `yaw_deg` about that z axis (the tool's yaw about the surface normal; 0 by
default);
"normal" turns it with the surface: R_des(t) = Rot(-n(p_0) -> -n(p(t))) R_0, the smallest
rotation that keeps the tool z axis along -n.

Joint reference: at every control instant the posture-optimal IK solution

    q_des(t) = argmin 1/2 (q - q_c)^T W (q - q_c)  subject to  pose(q) = pose_des(t)

(q_c the joint-range centres, W = diag(1 / range^2); a joint without limits, a continuous
one, has centre 0 and range one turn, 2 pi), found by Newton steps from the
previous instant's solution (extrapolated): damped least squares for the pose in the
metric W (step W^-1 J^T (J W^-1 J^T + d^2 I)^-1 e, e = (p_des - p, the rotation error))
plus the posture's exact step in the null space of J (the minimiser of the posture cost
over the linearised constraint), about 3 iterations per instant for the Panda (the former
projected-gradient step on the posture took about 25: 0.29 s -> 0.035 s for a 10 s path
at 1 kHz, the same solutions to 7e-12 rad). The optimum is a smooth function of t, so qd_des and qdd_des are its central
differences (second order, O(T^2) against the exact derivative); J qd_des equals the
path's velocity to that order. A sample that leaves the joint limits, does not converge,
or passes near a singularity is refused with one ConfigError line naming the sample, its
time, the pose and the joint. A continuous joint has no limits to leave; its reference is
shifted by whole turns so that it starts within [-180, 180) deg (the same arm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import validate
from .errors import ConfigError
from .kinds import KindConfig, register
from .linalg import cholesky_in_place, cholesky_solve
from .robots import interface as rb

IK_OK = 0
IK_NOT_CONVERGED = 1
IK_SINGULAR = 2
_IK_MAX = 400  # iterations per instant (from the previous instant: typically 3)
_IK_COLD_MAX = 20000  # the first instant, from the posture centre
_IK_TOL = 1e-12  # largest step (rad) at convergence: the path's error ~ 1e-12 m


# --- rotations ---------------------------------------------------------------------------

@njit(cache=True)
def rotation_vectors(R, out):
    """out[i] = the rotation vector (axis * angle, rad, angle in [0, pi]) of the rotation
    matrix R[i] (N, 3, 3) -> (N, 3): scipy's algorithm (`Rotation.from_matrix(R).
    as_rotvec()`, against which tests/test_rotation_vectors.py checks it): the unit
    quaternion by Markley's method from the largest of the trace and the diagonal (no
    cancellation at any angle, exact at pi), its sign made w >= 0, then angle =
    2 atan2(|v|, w) and out = v angle / sin(angle / 2) (a series below 1e-3 rad)."""
    for i in range(R.shape[0]):
        M = R[i]
        trace = M[0, 0] + M[1, 1] + M[2, 2]
        choice = 3
        best = trace
        for d in range(3):
            if M[d, d] > best:
                best = M[d, d]
                choice = d
        if choice == 3:
            x = M[2, 1] - M[1, 2]
            y = M[0, 2] - M[2, 0]
            z = M[1, 0] - M[0, 1]
            w = 1.0 + trace
        else:  # q[a] from the largest diagonal entry, a, b, c cyclic
            a = choice
            b = (a + 1) % 3
            c = (b + 1) % 3
            qa = 1.0 - trace + 2.0 * M[a, a]
            qb = M[b, a] + M[a, b]
            qc = M[c, a] + M[a, c]
            w = M[c, b] - M[b, c]
            if a == 0:
                x, y, z = qa, qb, qc
            elif a == 1:
                x, y, z = qc, qa, qb
            else:
                x, y, z = qb, qc, qa
        norm = math.sqrt(x * x + y * y + z * z + w * w)
        sign = 1.0 / norm if w >= 0.0 else -1.0 / norm
        x, y, z, w = x * sign, y * sign, z * sign, w * sign
        v = math.sqrt(x * x + y * y + z * z)
        angle = 2.0 * math.atan2(v, w)
        if angle <= 1e-3:  # angle / sin(angle / 2), Taylor to O(angle^6)
            angle2 = angle * angle
            scale = 2.0 + angle2 / 12.0 + 7.0 * angle2 * angle2 / 2880.0
        else:
            scale = angle / math.sin(angle / 2.0)
        out[i, 0] = scale * x
        out[i, 1] = scale * y
        out[i, 2] = scale * z


def rotation_vector(R) -> np.ndarray:
    """The rotation vector (axis * angle, rad) of the rotation matrices R (..., 3, 3):
    `rotation_vectors` compiled, one call for all of them."""
    R = np.asarray(R, float)
    flat = np.ascontiguousarray(R.reshape(-1, 3, 3))
    out = np.empty((flat.shape[0], 3))
    rotation_vectors(flat, out)
    return out.reshape(R.shape[:-2] + (3,))


def rotation_matrix(w) -> np.ndarray:
    """R = exp([w]x) (Rodrigues)."""
    w = np.asarray(w, float)
    angle = float(np.linalg.norm(w))
    if angle < 1e-15:
        return np.eye(3)
    k = w / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _align(a, b) -> np.ndarray:
    """The smallest rotation taking the unit vector a to the unit vector b."""
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    if s < 1e-15:
        return np.eye(3)  # parallel (antiparallel paths are not produced by the kinds here)
    return rotation_matrix(axis / s * math.atan2(s, c))


def facing(normal, reference=(1.0, 0.0, 0.0)) -> np.ndarray:
    """R whose z axis is -normal (the tool points into the surface), x as close to
    `reference` as that allows."""
    z = -np.asarray(normal, float) / np.linalg.norm(normal)
    x = np.asarray(reference, float) - np.dot(reference, z) * z
    if np.linalg.norm(x) < 1e-9:
        x = np.array([0.0, 1.0, 0.0]) - z[1] * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


# --- timing and paths --------------------------------------------------------------------

def quintic(t, duration):
    """sigma(t) in [0, 1]: 10 u^3 - 15 u^4 + 6 u^5, u = t / duration, then held at 1."""
    u = np.clip(np.asarray(t, float) / duration, 0.0, 1.0)
    return 10 * u**3 - 15 * u**4 + 6 * u**5


def _vec3(config, name, bound=100.0):
    value = validate.numbers_list(config, name)
    if len(value) != 3 or max(abs(v) for v in value) > bound:
        raise ConfigError(f"task.{name}", list(value),
                          "allowed: three numbers (x, y, z) from -100 to 100 m")
    return np.asarray(value, float)


@dataclass(frozen=True)
class TaskConfig(KindConfig):
    """The desired motion of a spatial robot's tool on its surface (kinds below)."""

    SECTION = "task"
    DEFAULT_KIND = "plane-circle"

    kind: str = "plane-circle"
    duration: float = 4.0  # s, of the quintic timing
    orientation: str = "held"
    q_start_deg: tuple | None = None  # IK's first guess (default: the joint-range centres)
    yaw_deg: float = 0.0  # the tool's turn about the surface normal at the start, deg

    def __post_init__(self):
        validate.string(self, "kind")
        validate.number(self, "duration", minimum=0.0, maximum=1e9, strict=True,
                        allowed="allowed: a positive number of seconds, at most 1e9")
        validate.string(self, "orientation", choices=("held", "normal"))
        validate.numbers_list(self, "q_start_deg", optional=True)
        validate.number(self, "yaw_deg", minimum=-360.0, maximum=360.0,
                        allowed="allowed: an angle from -360 to 360 deg")

    def points(self, surface, sigma) -> np.ndarray:  # pragma: no cover - interface
        """Tool points p(sigma) (K, 3) on the surface."""
        raise NotImplementedError

    def _need(self, surface, cls_name):
        if type(surface).__name__ != cls_name:
            raise ConfigError("task.kind", self.kind,
                              f"needs a surface of kind '{cls_name.lower()}', "
                              f"not '{type(surface).__name__.lower()}'")

    def poses(self, surface, t):
        """(p_des (K, 3), R_des (K, 3, 3)) at the instants t."""
        return self.oriented(surface, self.points(surface, quintic(t, self.duration)))

    def oriented(self, surface, p):
        """(p, R_des (K, 3, 3)): the tool rotation along the points p (K, 3)."""
        n0 = surface.gradient(p[0])
        R0 = facing(n0)
        if self.yaw_deg != 0.0:  # about the tool's own z axis (its third column)
            R0 = R0 @ rotation_matrix(np.array([0.0, 0.0, math.radians(self.yaw_deg)]))
        if self.orientation == "held":  # the normal at the start only (not per sample)
            R = np.broadcast_to(R0, (len(p), 3, 3)).copy()
        else:
            R = np.array([_align(-n0, -surface.gradient(x)) @ R0 for x in p])
        return p, R


@register("task", "plane-segment")
@dataclass(frozen=True)
class PlaneSegment(TaskConfig):
    """From `start` to `end` (m, projected on the plane)."""

    kind: str = "plane-segment"
    start: tuple = (0.4, -0.05, 0.0)
    end: tuple = (0.4, 0.05, 0.0)

    def __post_init__(self):
        super().__post_init__()
        _vec3(self, "start")
        _vec3(self, "end")

    def points(self, surface, sigma):
        self._need(surface, "Plane")
        a, b = surface.project(self.start), surface.project(self.end)
        return a + np.asarray(sigma)[:, None] * (b - a)


@register("task", "plane-circle")
@dataclass(frozen=True)
class PlaneCircle(TaskConfig):
    """A circle of `radius` (m) around `centre` (projected on the plane), `turns` times,
    starting at `start_angle_deg` from the plane's first in-plane axis (world x projected)."""

    kind: str = "plane-circle"
    centre: tuple = (0.45, 0.0, 0.0)
    radius: float = 0.05
    turns: float = 1.0
    start_angle_deg: float = 0.0

    def __post_init__(self):
        super().__post_init__()
        _vec3(self, "centre")
        validate.number(self, "radius", minimum=0.0, maximum=100.0, strict=True,
                        allowed="allowed: from 0 (exclusive) to 100 m")
        validate.number(self, "turns", minimum=-1e3, maximum=1e3,
                        allowed="allowed: from -1000 to 1000")
        validate.number(self, "start_angle_deg")

    def points(self, surface, sigma):
        self._need(surface, "Plane")
        c = surface.project(self.centre)
        R = facing(-surface.gradient(c))  # columns: in-plane x, y and the normal
        e1, e2 = R[:, 0], R[:, 1]
        theta = math.radians(self.start_angle_deg) + 2 * math.pi * self.turns * np.asarray(sigma)
        return c + self.radius * (np.cos(theta)[:, None] * e1 + np.sin(theta)[:, None] * e2)


@register("task", "sphere-arc")
@dataclass(frozen=True)
class SphereArc(TaskConfig):
    """The great-circle arc from `start` to `end` (m, projected on the sphere)."""

    kind: str = "sphere-arc"
    start: tuple = (0.4, -0.1, 0.4)
    end: tuple = (0.4, 0.1, 0.4)

    def __post_init__(self):
        super().__post_init__()
        _vec3(self, "start")
        _vec3(self, "end")

    def points(self, surface, sigma):
        self._need(surface, "Sphere")
        c = np.asarray(surface.centre, float)
        a = surface.project(self.start) - c
        b = surface.project(self.end) - c
        a_u, b_u = a / np.linalg.norm(a), b / np.linalg.norm(b)
        angle = math.acos(float(np.clip(a_u @ b_u, -1.0, 1.0)))
        if not 1e-9 < angle < math.pi - 1e-6:
            raise ConfigError("task.end", list(self.end), "allowed: a point of the sphere neither at "
                              "the start nor opposite it (the great circle is not unique)")
        perp = b_u - (a_u @ b_u) * a_u
        perp /= np.linalg.norm(perp)
        alpha = angle * np.asarray(sigma)
        return c + surface.radius * (np.cos(alpha)[:, None] * a_u + np.sin(alpha)[:, None] * perp)


@register("task", "cylinder-helix")
@dataclass(frozen=True)
class CylinderHelix(TaskConfig):
    """From `start` (projected on the cylinder) `turns` times around the axis, rising `rise`
    (m) per turn along the axis direction."""

    kind: str = "cylinder-helix"
    start: tuple = (0.6, 0.0, 0.3)
    turns: float = 0.25
    rise: float = 0.1

    def __post_init__(self):
        super().__post_init__()
        _vec3(self, "start")
        validate.number(self, "turns", minimum=-1e3, maximum=1e3,
                        allowed="allowed: from -1000 to 1000")
        validate.number(self, "rise", minimum=-100.0, maximum=100.0,
                        allowed="allowed: from -100 to 100 m")

    def points(self, surface, sigma):
        self._need(surface, "Cylinder")
        u = np.asarray(surface.direction, float)
        u /= np.linalg.norm(u)
        a = np.asarray(surface.point, float)
        d = surface.project(self.start) - a
        along = float(d @ u)
        e1 = d - along * u
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(u, e1)
        theta = 2 * math.pi * self.turns * np.asarray(sigma)
        return (a + (along + self.rise * self.turns * np.asarray(sigma))[:, None] * u
                + surface.radius * (np.cos(theta)[:, None] * e1 + np.sin(theta)[:, None] * e2))


# --- inverse kinematics ------------------------------------------------------------------

@njit(cache=True, error_model="numpy")
def _pose_error(x, p_des, R_des, e):
    """e = (p_des - p, w) with w = 1/2 sum_i R[:, i] x R_des[:, i] (the rotation error in
    world axes, = the rotation vector of R_des R^T for small errors); returns max |e|."""
    for i in range(3):
        e[i] = p_des[i] - x[i]
    w0 = 0.0
    w1 = 0.0
    w2 = 0.0
    for i in range(3):  # columns: R[r, i] = x[3 + 3 r + i]
        a0, a1, a2 = x[3 + i], x[6 + i], x[9 + i]
        b0, b1, b2 = R_des[i], R_des[3 + i], R_des[6 + i]
        w0 += a1 * b2 - a2 * b1
        w1 += a2 * b0 - a0 * b2
        w2 += a0 * b1 - a1 * b0
    e[3] = 0.5 * w0
    e[4] = 0.5 * w1
    e[5] = 0.5 * w2
    worst = 0.0
    for i in range(6):
        worst = max(worst, abs(e[i]))
    return worst


@njit(cache=True, error_model="numpy", inline="always")
def _weighted_gram(J, winv, n, diagonal, G):
    """G = J W^-1 J^T + diagonal I (6 x 6), W^-1 = diag(winv)."""
    for i in range(6):
        for c in range(6):
            acc = diagonal if i == c else 0.0
            for j in range(n):
                acc += J[i, j] * winv[j] * J[c, j]
            G[i, c] = acc


@njit(cache=True, error_model="numpy")
def _manipulability(J, n, G):
    """sqrt det(J J^T), the product of its Cholesky factor's diagonal (0 if not positive
    definite)."""
    for i in range(6):
        for c in range(6):
            acc = 0.0
            for j in range(n):
                acc += J[i, j] * J[c, j]
            G[i, c] = acc
    if not cholesky_in_place(G):
        return 0.0
    det = 1.0
    for i in range(6):
        det *= G[i, i]
    return det


@njit(cache=True, error_model="numpy")
def _ik_iterate(robot, p_des, R_des, q, q_centre, winv, damping2, iterations,
                x, J, G, e, y, null):
    """Newton steps of the posture-optimal IK from q (updated): the pose error's damped
    least-squares step in the metric W, W^-1 J^T (J W^-1 J^T + d^2 I)^-1 e, and the
    posture's exact step in the null space of J, -(r - W^-1 J^T (J W^-1 J^T)^-1 J r) with
    r = q - q_c (the minimiser of 1/2 r^T W r over the linearised constraint); the fixed
    point is e = 0 with W r in the range of J^T, the optimum's condition. Returns
    (converged, sqrt det(J J^T) at the last iterate)."""
    n = q.shape[0]
    for it in range(iterations):
        kin = rb.at(robot, q)
        rb.tool_pose(robot, kin, q, x)
        rb.jacobian(robot, kin, q, J)
        _pose_error(x, p_des, R_des, e)
        _weighted_gram(J, winv, n, 0.0, G)
        for i in range(6):  # J r
            acc = 0.0
            for j in range(n):
                acc += J[i, j] * (q[j] - q_centre[j])
            y[i] = acc
        if cholesky_in_place(G):
            cholesky_solve(G, y, y)
            for j in range(n):  # r's part in the null space of J (W-orthogonal)
                acc = q[j] - q_centre[j]
                for i in range(6):
                    acc -= winv[j] * J[i, j] * y[i]
                null[j] = acc
        else:
            for j in range(n):
                null[j] = 0.0
        _weighted_gram(J, winv, n, damping2, G)
        cholesky_in_place(G)
        cholesky_solve(G, e, y)
        moved = 0.0
        for j in range(n):
            step = -null[j]
            for i in range(6):
                step += winv[j] * J[i, j] * y[i]
            step = min(0.2, max(-0.2, step))
            q[j] += step
            moved = max(moved, abs(step))
        if moved < _IK_TOL:
            return True, _manipulability(J, n, G)
    return False, _manipulability(J, n, G)


@njit(cache=True, error_model="numpy")
def solve_spatial_path(robot, p_des, R_des, q_start, q_centre, weight, damping2, q_des,
                       manip):
    """Posture-optimal IK at every instant (module docstring) into q_des (K, n), with
    sqrt(det J J^T) into manip (K,). Returns (status, sample)."""
    n = q_start.shape[0]
    x = np.empty(rb.pose_size(robot, q_start))
    J = np.empty((rb.task_dim(robot, q_start), n))
    G = np.empty((6, 6))
    e = np.empty(6)
    y = np.empty(6)
    null = np.empty(n)
    winv = np.empty(n)
    for j in range(n):
        winv[j] = 1.0 / weight[j]
    q = q_start.copy()
    for k in range(p_des.shape[0]):
        if k >= 2:  # second-order prediction from the two previous instants
            for j in range(n):
                q[j] = 2.0 * q_des[k - 1, j] - q_des[k - 2, j]
        ok, m = _ik_iterate(robot, p_des[k], R_des[k], q, q_centre, winv, damping2,
                            _IK_COLD_MAX if k == 0 else _IK_MAX, x, J, G, e, y, null)
        manip[k] = m  # _manipulability: sqrt det(J J^T) already (0 if singular)
        for j in range(n):
            q_des[k, j] = q[j]
        if not ok:
            return IK_NOT_CONVERGED, k
    return IK_OK, -1


def continuous_joints(robot) -> np.ndarray:
    """(n,) bool: the robot's continuous joints (revolute without limits; `continuous`
    of a URDF or MJCF arm), whose angles are compared modulo a turn."""
    mask = getattr(robot, "continuous", None)
    return np.zeros(robot.n, bool) if mask is None else np.asarray(mask, bool)


def wrap_angle(angle):
    """angle (rad) into [-pi, pi)."""
    return (np.asarray(angle, float) + math.pi) % (2 * math.pi) - math.pi


def differentiate(q, h):
    """(qd, qdd) of samples q (K, n) spaced h: central differences, second-order one-sided
    at the ends."""
    qd = np.empty_like(q)
    qdd = np.empty_like(q)
    qd[1:-1] = (q[2:] - q[:-2]) / (2 * h)
    qdd[1:-1] = (q[2:] - 2 * q[1:-1] + q[:-2]) / h**2
    qd[0] = (-3 * q[0] + 4 * q[1] - q[2]) / (2 * h)
    qd[-1] = (3 * q[-1] - 4 * q[-2] + q[-3]) / (2 * h)
    qdd[0] = (2 * q[0] - 5 * q[1] + 4 * q[2] - q[3]) / h**2
    qdd[-1] = (2 * q[-1] - 5 * q[-2] + 4 * q[-3] - q[-4]) / h**2
    return qd, qdd


def _pose_text(p, R):
    r = np.degrees(rotation_vector(R))
    return (f"(x={p[0]:.4f}, y={p[1]:.4f}, z={p[2]:.4f} m, "
            f"r=[{r[0]:.1f}, {r[1]:.1f}, {r[2]:.1f}] deg)")


def spatial_references(robot, surface, task: TaskConfig, t, *, damping=1e-3,
                       min_manipulability=1e-4):
    """(x_des (K, 12): p then R row-major, q_des, qd_des, qdd_des) for the task at the
    instants t (uniform spacing). Raises one ConfigError naming the sample, time, pose (and
    joint) where the path leaves the joint limits, the workspace, or passes within
    `min_manipulability` (sqrt det J J^T) of a singular configuration."""
    t = np.ascontiguousarray(t, float)
    if len(t) < 4:
        raise ConfigError("duration", float(t[-1]) if len(t) else 0.0,
                          "allowed: at least 4 control periods for a spatial task")
    p_des, R_des = task.poses(surface, t)
    limited = np.isfinite(robot.q_min) & np.isfinite(robot.q_max)
    low, high = np.where(limited, robot.q_min, -math.pi), np.where(limited, robot.q_max, math.pi)
    q_centre = 0.5 * (low + high)  # a joint without limits: centre 0, range one turn
    weight = 1.0 / (high - low) ** 2
    if task.q_start_deg is not None:
        if len(task.q_start_deg) != robot.n:
            raise ConfigError("task.q_start_deg", list(task.q_start_deg),
                              f"expected {robot.n} numbers (deg)")
        q_start = np.radians(np.asarray(task.q_start_deg, float))
    else:
        q_start = q_centre.copy()
    K = len(t)
    q_des = np.empty((K, robot.n))
    manip = np.empty(K)
    R_flat = np.ascontiguousarray(R_des.reshape(K, 9))
    status, k = solve_spatial_path(robot.bundle(), np.ascontiguousarray(p_des), R_flat,
                                   q_start, q_centre, weight, damping**2, q_des, manip)

    def fail(k, why, hint=""):
        # the value is short (the sample), so that the pose, which names where, is never
        # cut: it goes with the reason
        raise ConfigError("task", f"sample {k} (t={t[k]:.3f} s)",
                          f"the path {why} at the pose {_pose_text(p_des[k], R_des[k])}{hint}")

    start_hint = ("; set task.q_start_deg (inverse kinematics' first guess, deg per joint) "
                  "to start from another posture, or move the path")
    if status == IK_NOT_CONVERGED:
        fail(k, "leaves the arm's workspace (no inverse kinematics solution converged)",
             start_hint if k == 0 else "")
    low = manip < min_manipulability
    if np.any(low):
        k = int(np.argmax(low))
        fail(k, f"passes a singular configuration: manipulability {manip[k]:.2e} is below "
                f"{min_manipulability:g} at q={np.degrees(q_des[k]).round(2).tolist()} deg")
    turns = continuous_joints(robot)
    if np.any(turns):  # whole turns: q_des(0) of a continuous joint within [-pi, pi)
        q_des[:, turns] -= 2 * math.pi * np.floor((q_des[0, turns] + math.pi) / (2 * math.pi))
    outside = (q_des < robot.q_min) | (q_des > robot.q_max)
    if np.any(outside):
        k = int(np.argmax(outside.any(axis=1)))
        bad = [f"q{j + 1}={math.degrees(q_des[k, j]):.2f} deg not in "
               f"[{math.degrees(robot.q_min[j]):.1f}, {math.degrees(robot.q_max[j]):.1f}]"
               for j in np.flatnonzero(outside[k])]
        fail(k, f"leaves the joint limits ({', '.join(bad)})", start_hint)
    qd_des, qdd_des = differentiate(q_des, t[1] - t[0])
    x_des = np.concatenate([p_des, R_flat], axis=1)
    return x_des, q_des, qd_des, qdd_des


def task_references(robot, surface, task: TaskConfig, force, t):
    """The loop's references (trajectories.References) for a spatial robot's task: x_des
    (K, 12) the desired tool point and rotation, lam_des from the force profile."""
    from .trajectories import References

    x_des, q_des, qd_des, qdd_des = spatial_references(robot, surface, task, t)
    return References(t=np.asarray(t, float), q_des=q_des, qd_des=qd_des, qdd_des=qdd_des,
                      x_des=x_des, lam_des=(force.values(t, getattr(surface, "constraints", 1))
                                            if hasattr(force, "values") else force(t)))
