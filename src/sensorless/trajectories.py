"""Desired motion along the surface by inverse kinematics, with the force profile (spec §5).

Everything here is evaluated once, vectorised over the control instants, before the
compiled loop starts: the references are inputs of the loop, not computed per step. The
motion and the force profile are registered kinds (`moves`, `forces`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .errors import ConfigError
from .forces.paper_eq47 import PaperForceProfile  # noqa: F401  (re-exported)
from .moves.quintic_line import QuinticMove  # noqa: F401  (re-exported)
from .linalg import solve3
from .robots import interface as rb


@njit(cache=True)
def joint_rates(robot, q, xd, xdd, qd, qdd, det):
    """qd = J^-1 xd and qdd = J^-1 (xdd - Jdot qd) along a path (square J, n = 3);
    det J into `det`."""
    n = q.shape[1]
    J = np.empty((3, n))
    Jdot = np.empty((3, n))
    rhs = np.empty(n)
    for k in range(q.shape[0]):
        kin = rb.at(robot, q[k])
        rb.jacobian(robot, kin, q[k], J)
        det[k] = solve3(J, xd[k], qd[k])
        rb.jacobian_dot(robot, kin, q[k], qd[k], Jdot)
        for i in range(n):
            acc = xdd[k, i]
            for j in range(n):
                acc -= Jdot[i, j] * qd[k, j]
            rhs[i] = acc
        solve3(J, rhs, qdd[k])


@njit(cache=True)
def poses(robot, q, out):
    """Forward kinematics along a trajectory: out[k] = (x, y, phi_tool) at q[k]."""
    for k in range(q.shape[0]):
        rb.tool_pose(robot, rb.at(robot, q[k]), q[k], out[k])


@dataclass(frozen=True)
class References:
    """Desired values at the control instants t_k (arrays with a leading time axis)."""

    t: np.ndarray
    q_des: np.ndarray
    qd_des: np.ndarray
    qdd_des: np.ndarray
    x_des: np.ndarray  # (x, y, phi_tool)
    lam_des: np.ndarray


def build_references(robot, surface, move, force, t, *, elbow="up",
                     min_manipulability=1e-3) -> References:
    """Joint references by inverse kinematics along the surface (spec §5).

    qd_des = J^-1 xd_des and qdd_des = J^-1 (xdd_des - Jdot qd_des). Raises ConfigError
    naming the time and pose where the path leaves the workspace or the joint limits, or
    passes within `min_manipulability` (|det J|, m^2) of a singular configuration.
    """
    if hasattr(robot, "line_references"):  # the robot's own path IK (e.g. redundant arms)
        x_des, q_des, qd_des, qdd_des = robot.line_references(surface, move, t, elbow=elbow)
        return References(t=t, q_des=q_des, qd_des=qd_des, qdd_des=qdd_des, x_des=x_des,
                          lam_des=force.values(t))
    s, sd, sdd = move.arc_length(t)
    px, py = surface.point(s)
    direction = surface.tangent
    phi_tool = np.full_like(s, math.radians(move.phi_tool_deg))
    x_des = np.stack([px, py, phi_tool], axis=-1)
    xd = np.stack([sd * direction[0], sd * direction[1], np.zeros_like(s)], axis=-1)
    xdd = np.stack([sdd * direction[0], sdd * direction[1], np.zeros_like(s)], axis=-1)

    q_des, reachable = robot._inverse_kinematics(px, py, phi_tool, elbow)
    within = robot.within_limits(q_des)
    for ok, why in ((reachable, "leaves the arm's reach (the wrist point is too far)"),
                    (within, "leaves the joint limits")):
        if not np.all(ok):
            k = int(np.argmin(ok))
            pose = f"(x={px[k]:.4f} m, y={py[k]:.4f} m, phi={move.phi_tool_deg:.2f} deg)"
            if ok is within:
                bad = [f"q{j + 1}={math.degrees(q_des[k, j]):.2f} deg not in "
                       f"[{math.degrees(lo):.1f}, {math.degrees(hi):.1f}]"
                       for j, (lo, hi) in enumerate(zip(robot.q_min, robot.q_max))
                       if not lo <= q_des[k, j] <= hi]
                why = f"{why}: {'; '.join(bad)}"
            raise ConfigError("trajectory", f"t={t[k]:.3f} s, pose {pose}", f"the path {why}")
    qd_des = np.empty_like(q_des)
    qdd_des = np.empty_like(q_des)
    det = np.empty(len(t))
    joint_rates(robot.bundle(), q_des, xd, xdd, qd_des, qdd_des, det)
    singular = np.abs(det) < min_manipulability
    if np.any(singular):
        k = int(np.argmax(singular))
        raise ConfigError("trajectory", f"t={t[k]:.3f} s, q={np.degrees(q_des[k]).round(2).tolist()} deg",
                          f"|det J| = {abs(det[k]):.2e} m^2 is below {min_manipulability:g}: "
                          "a path through a singular configuration")
    return References(t=t, q_des=q_des, qd_des=qd_des, qdd_des=qdd_des, x_des=x_des,
                      lam_des=force.values(t))
