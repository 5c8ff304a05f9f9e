"""The "online" reference source: targets streamed while the loop runs (`reference_sources`).

A target is a tool pose on the surface and a desired force lam_des, each reached from the
current desired value along the quintic sigma(u) = 10 u^3 - 15 u^4 + 6 u^5 over its
duration (zero velocity and acceleration at both ends), or at the next instant when no
duration is given (a streamed sample). Every control instant the source solves the
posture-optimal inverse kinematics of `tasks_spatial` (the same Newton steps: damped least
squares for the pose in the metric W, the posture's exact step in the null space of J) for
the desired pose one period ahead, warm-started from the second-order extrapolation of
the two previous solutions, and hands out

    q_des(t_k),  qd_des = (q(t_k+1) - q(t_k-1)) / 2T,  qdd_des = (q(t_k+1) - 2 q(t_k) + q(t_k-1)) / T^2

the central differences `tasks_spatial.differentiate` takes of a precomputed path, so that
streaming a precomputed path's poses reproduces its references (before t_0 the arm is at
rest: q(t_-1) = q(t_0)). A target given before instant k therefore shapes the references
from t_k+1 on: one period of look-ahead. Memory is three joint vectors and poses,
whatever the run time; there is no end time.

Poses: a planar arm's (x, y, phi_tool) (the first 2 for a two-joint arm, whose orientation
is free), moved linearly; an arm in 3-D the tool point p (m) and rotation R (row-major
after p, 12 numbers), p moved linearly and R as R_from exp(sigma [w]x) with w the
rotation vector of R_from^T R_to. A linear move between two points of a plane stays on it;
on a curved surface it follows the chord (stream nearby targets there).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from .borrow import borrowed
from .kinds import NO_NRT, implement
from .linalg import cholesky_in_place, cholesky_solve
from .reference_sources import (REFERENCE_FAILED, REFERENCE_OK, SOURCES, UNBOUNDED,
                                reference_row, reference_steps, reference_update)
from .robots import interface as rb

IK_ITERATIONS = 400  # Newton steps per instant at most (from the extrapolation: about 3)
IK_TOLERANCE = 1e-12  # largest step at convergence, rad (tasks_spatial's)

# index (int64): the instants the source has, the last instant solved, the instant a pose
# move starts and its length in periods, the same for the force move, task rows, failed k
(I_STEPS, I_SOLVED, I_POSE_START, I_POSE_PERIODS, I_FORCE_START, I_FORCE_PERIODS, I_ROWS,
 I_FAILED) = range(8)
N_INDEX = 8
# params (float): the IK's damping squared
P_DAMPING2 = 0

# target (float): [pose_from (P) | pose_to (P) | w (3) | lam_from, lam_to]
Online = namedtuple("Online", "index params q_centre winv turns history poses forces target "
                              "row_q row_qd row_qdd row_lam pose x J G e v null")


@njit(cache=True, inline="always")
def quintic_sigma(u):
    """sigma(u) = 10 u^3 - 15 u^4 + 6 u^5 on [0, 1], 1 beyond."""
    if u >= 1.0:
        return 1.0
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


@njit(cache=True, inline="always")
def _progress(index, start, periods, i):
    """sigma of move (start, periods) at instant i (1: done, or an immediate move)."""
    n = index[periods]
    if n <= 0:
        return 1.0
    return quintic_sigma((i - index[start]) / n)


@njit(**NO_NRT)
def _desired_pose(source, i, out):
    """The desired pose at instant i into out (P,), the desired force returned."""
    index, target = source.index, source.target
    P = out.shape[0]
    s = _progress(index, I_POSE_START, I_POSE_PERIODS, i)
    if P == 12:
        for c in range(3):
            out[c] = target[c] + s * (target[P + c] - target[c])
        # R = R_from exp(s [w]x), Rodrigues
        w0, w1, w2 = s * target[2 * P], s * target[2 * P + 1], s * target[2 * P + 2]
        angle = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
        if angle < 1e-300:
            for c in range(3, 12):
                out[c] = target[c]
        else:
            k0, k1, k2 = w0 / angle, w1 / angle, w2 / angle
            sn, cs = math.sin(angle), 1.0 - math.cos(angle)
            # E = I + sin K + (1 - cos) K^2, K = [k]x
            e00 = 1.0 - cs * (k1 * k1 + k2 * k2)
            e11 = 1.0 - cs * (k0 * k0 + k2 * k2)
            e22 = 1.0 - cs * (k0 * k0 + k1 * k1)
            e01 = -sn * k2 + cs * k0 * k1
            e10 = sn * k2 + cs * k0 * k1
            e02 = sn * k1 + cs * k0 * k2
            e20 = -sn * k1 + cs * k0 * k2
            e12 = -sn * k0 + cs * k1 * k2
            e21 = sn * k0 + cs * k1 * k2
            for r in range(3):
                a0, a1, a2 = target[3 + 3 * r], target[4 + 3 * r], target[5 + 3 * r]
                out[3 + 3 * r] = a0 * e00 + a1 * e10 + a2 * e20
                out[4 + 3 * r] = a0 * e01 + a1 * e11 + a2 * e21
                out[5 + 3 * r] = a0 * e02 + a1 * e12 + a2 * e22
    else:
        for c in range(P):
            out[c] = target[c] + s * (target[P + c] - target[c])
    f = _progress(index, I_FORCE_START, I_FORCE_PERIODS, i)
    lam_from, lam_to = target[2 * P + 3], target[2 * P + 4]
    return lam_from + f * (lam_to - lam_from)


@njit(**NO_NRT)
def _pose_error(x, pose, rows, e):
    """e (rows,) = the pose error of x against pose: spatial (p_des - p, the rotation
    error 1/2 sum_i R[:, i] x R_des[:, i], as `tasks_spatial`), planar the first `rows` of
    (x_des - x, y_des - y, phi_des - phi)."""
    if x.shape[0] == 12:
        for i in range(3):
            e[i] = pose[i] - x[i]
        w0 = 0.0
        w1 = 0.0
        w2 = 0.0
        for i in range(3):
            a0, a1, a2 = x[3 + i], x[6 + i], x[9 + i]
            b0, b1, b2 = pose[3 + i], pose[6 + i], pose[9 + i]
            w0 += a1 * b2 - a2 * b1
            w1 += a2 * b0 - a0 * b2
            w2 += a0 * b1 - a1 * b0
        e[3] = 0.5 * w0
        e[4] = 0.5 * w1
        e[5] = 0.5 * w2
    else:
        for i in range(rows):
            e[i] = pose[i] - x[i]


@njit(**NO_NRT)
def _gram(J, winv, rows, n, diagonal, G):
    """G = J W^-1 J^T + diagonal I (rows x rows)."""
    for i in range(rows):
        for c in range(rows):
            acc = diagonal if i == c else 0.0
            for j in range(n):
                acc += J[i, j] * winv[j] * J[c, j]
            G[i, c] = acc


@njit(**NO_NRT)
def ik_solve(robot, source, q, iterations):
    """Newton steps of the posture-optimal IK from q (updated) to source.pose, those of
    `tasks_spatial._ik_iterate` on the robot's first `rows` task rows; True if converged."""
    n = q.shape[0]
    rows = source.index[I_ROWS]
    q_centre, winv, damping2 = source.q_centre, source.winv, source.params[P_DAMPING2]
    x, J, e, v, null = source.x, source.J, source.e, source.v, source.null
    G = source.G[:rows, :rows]
    for it in range(iterations):
        kin = rb.at(robot, q)
        rb.tool_pose(robot, kin, q, x)
        rb.jacobian(robot, kin, q, J)
        _pose_error(x, source.pose, rows, e)
        _gram(J, winv, rows, n, 0.0, G)
        for i in range(rows):
            acc = 0.0
            for j in range(n):
                acc += J[i, j] * (q[j] - q_centre[j])
            v[i] = acc
        if cholesky_in_place(G):
            cholesky_solve(G, v[:rows], v[:rows])
            for j in range(n):
                acc = q[j] - q_centre[j]
                for i in range(rows):
                    acc -= winv[j] * J[i, j] * v[i]
                null[j] = acc
        else:
            for j in range(n):
                null[j] = 0.0
        _gram(J, winv, rows, n, damping2, G)
        cholesky_in_place(G)
        cholesky_solve(G, e[:rows], v[:rows])
        moved = 0.0
        for j in range(n):
            step = -null[j]
            for i in range(rows):
                step += winv[j] * J[i, j] * v[i]
            step = min(0.2, max(-0.2, step))
            q[j] += step
            moved = max(moved, abs(step))
        if moved < IK_TOLERANCE:
            return True
    return False


@implement(reference_update, Online)
def _online_update(source, robot, surface, k, T, y):
    index, history = source.index, source.history
    n = history.shape[1]
    while index[I_SOLVED] < k + 1:  # solve instant i = k + 1 (and any missed before it)
        i = index[I_SOLVED] + 1
        a, b, c = (i + 2) % 3, (i + 1) % 3, i % 3  # rows of q(i-1), q(i-2), q(i)
        lam = _desired_pose(source, i, source.pose)
        q = history[c]
        for j in range(n):  # second-order extrapolation (q(i-2) = q(i-1) at the start)
            q[j] = 2.0 * history[a, j] - history[b, j]
        if not ik_solve(robot, source, q, IK_ITERATIONS):
            index[I_FAILED] = i
            return REFERENCE_FAILED
        poses = source.poses[c]
        for p in range(poses.shape[0]):
            poses[p] = source.pose[p]
        source.forces[c] = lam
        index[I_SOLVED] = i
    before, now, after = (k + 2) % 3, k % 3, (k + 1) % 3
    for j in range(n):
        q0, q1, q2 = history[before, j], history[now, j], history[after, j]
        source.row_q[j] = q1 + source.turns[j]
        source.row_qd[j] = (q2 - q0) / (2 * T)
        source.row_qdd[j] = (q2 - 2 * q1 + q0) / T ** 2
    source.row_lam[0] = source.forces[now]
    return REFERENCE_OK


@implement(reference_row, Online)
def _online_row(source, k):
    return borrowed((source.row_q, source.row_qd, source.row_qdd, source.row_lam[0],
                     source.poses[k % 3]))


@implement(reference_steps, Online)
def _online_steps(source):
    return source.index[I_STEPS]


def posture_weights(robot) -> tuple:
    """(q_centre, W^-1 diagonal) of the posture cost (`tasks_spatial`'s)."""
    limited = np.isfinite(robot.q_min) & np.isfinite(robot.q_max)
    low = np.where(limited, robot.q_min, -math.pi)
    high = np.where(limited, robot.q_max, math.pi)
    return 0.5 * (low + high), (high - low) ** 2


def online(robot, q_start, pose_start, lam_start, *, steps=UNBOUNDED,
           turns=None, damping=1e-3) -> Online:
    """An "online" source at rest at q_start (the IK solution of pose_start, rad) with the
    force lam_start (N), for `steps` instants (UNBOUNDED: no end). turns (n,): whole turns
    added to the solutions on output (continuous joints, as `tasks_spatial` shifts them)."""
    from .robots.interface import task_sizes

    n = robot.n
    task_dim, P = task_sizes(robot)
    rows = 6 if P == 12 else (2 if n == 2 else 3)
    q_centre, winv = posture_weights(robot)
    q0 = np.asarray(q_start, float) - (0.0 if turns is None else np.asarray(turns, float))
    index = np.zeros(N_INDEX, np.int64)
    index[[I_STEPS, I_SOLVED, I_ROWS]] = (steps, 0, rows)
    pose0 = np.asarray(pose_start, float)
    target = np.concatenate([pose0, pose0, np.zeros(3), [lam_start, lam_start]])
    history = np.tile(q0, (3, 1))  # q(-1) = q(0): at rest before the start
    return Online(index=index, params=np.array([damping ** 2]),
                  q_centre=q_centre, winv=winv,
                  turns=np.zeros(n) if turns is None else np.asarray(turns, float).copy(),
                  history=history, poses=np.tile(pose0, (3, 1)), forces=np.full(3, lam_start),
                  target=target, row_q=np.zeros(n), row_qd=np.zeros(n), row_qdd=np.zeros(n),
                  row_lam=np.zeros(1), pose=pose0.copy(), x=np.zeros(P),
                  J=np.zeros((task_dim, n)), G=np.zeros((6, 6)), e=np.zeros(6), v=np.zeros(6),
                  null=np.zeros(n))


def next_instant(source) -> int:
    """The first instant whose references a new target can still shape."""
    return int(source.index[I_SOLVED]) + 1


def _python(kernel):
    return getattr(kernel, "py_func", kernel)  # the kernel itself without numba's JIT


def current_pose(source, i) -> tuple:
    """(the desired pose (P,), the desired force) at instant i under the moves now set:
    the compiled kernel's Python form, for `set_pose_move` (called per target, not per step)."""
    out = np.zeros(source.pose.shape[0])
    lam = _python(_desired_pose)(source, i, out)
    return out, float(lam)


def set_pose_move(source, pose_to, periods, rotation_vector=None):
    """Start a pose move to pose_to over `periods` instants from the next instant solved,
    from the desired pose there under the current move (continuous in position)."""
    P = source.pose.shape[0]
    i0 = next_instant(source)
    start = current_pose(source, i0 - 1 if periods > 0 else i0)[0]
    target = source.target
    target[:P] = start
    target[P:2 * P] = pose_to
    if P == 12:
        R_from = start[3:].reshape(3, 3)
        R_to = np.asarray(pose_to[3:], float).reshape(3, 3)
        from .tasks_spatial import rotation_vector as rotvec
        target[2 * P:2 * P + 3] = rotvec(R_from.T @ R_to)
    source.index[I_POSE_START] = i0 - 1 if periods > 0 else i0
    source.index[I_POSE_PERIODS] = periods


def set_force_move(source, lam_to, periods):
    """Start a force move to lam_to (N) over `periods` instants (see set_pose_move)."""
    P = source.pose.shape[0]
    i0 = next_instant(source)
    start = current_pose(source, i0 - 1 if periods > 0 else i0)[1]
    source.target[2 * P + 3] = start
    source.target[2 * P + 4] = lam_to
    source.index[I_FORCE_START] = i0 - 1 if periods > 0 else i0
    source.index[I_FORCE_PERIODS] = periods


SOURCES["online"] = online
