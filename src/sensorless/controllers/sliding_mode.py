"""Sliding-mode variant of the paper's controller: eq. (31) plus a boundary-layer switching term.

Slotine & Li's adaptive sliding controller ("Applied Nonlinear Control", 1991, §8.5 and
§9.3; boundary layer: Slotine, Int. J. Control 40, 1984) on the paper's sliding variable
s of eq. (29):

    tau = [eq. (31): -K_d s + Y(q, qd_hat, qd_r, qdd_r) p_hat - J_phi^T (lam_des - mu dF)]
          - K_s sat(s / Phi)                       (element-wise, sat(x) = clip(x, -1, 1))
    p_hat' = -Gamma^-1 Y^T s                       (eq. 32, unchanged)

The switching term rejects bounded unmodelled torques up to K_s (N m per joint) outside the
boundary layer |s_i| <= Phi (rad/s); inside it the term is a linear gain K_s / Phi that
adds to K_d, which avoids chattering at the 1 ms control period (the layer must keep
K_s T / (Phi H_jj) well below 1 for the sampled loop). With the defaults and noise-free
sensing, |s| stays inside the layer in the paper's scenarios (max |s| ~ 0.015 rad/s), so
there the term acts as the extra damping K_s / Phi = 2 K_d. Composition: s is eq. (29)
computed here from the controller state before the paper's kernel advances it, then the
paper's kernel (`adaptive_hybrid_control`) writes its torque and the term is added.

State layout: as `adaptive_hybrid` (p_hat, dF).
Parameter layout: the adaptive hybrid parameters, then K_s (n), Phi.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from ..errors import ConfigError, nonnegative_per_joint
from dataclasses import dataclass

from .. import validate
from ..borrow import matrix
from ..kinds import implement, register
from ..robots import interface as rb
from ..surfaces import constraint_jacobian, projectors
from . import adaptive_hybrid, control

SlidingMode = namedtuple("SlidingMode", "params state work own")


def own_work_size(n: int, task_dim: int = 3, pose_size: int = 3) -> int:
    """Floats of scratch before the paper kernel's (which is `work`)."""
    return task_dim * n + 2 * n * n + 2 * n + pose_size + n


@register("controller", "sliding-mode")
@dataclass(frozen=True)
class SlidingModeConfig(adaptive_hybrid.AdaptiveHybridGains):
    """The paper's law plus `switching_gain` (N m per joint) times sat(s / `boundary_layer`)
    (boundary layer in rad/s, the unit of s)."""

    LABEL = "the paper's law + boundary-layer sliding term"
    ADAPTS = True

    kind: str = "sliding-mode"
    # K_s of the order of the torque the +/-5 % change of Fig. 4 causes (about 1.2 N m of
    # gravity on joint 1); inside the layer the term is a damping K_s/Phi = 2 K_d, and
    # K_s T / (Phi H_jj) << 1 keeps the 1 ms discretisation stable.
    switching_gain: tuple = (2.0, 1.0, 0.2)
    boundary_layer: float = 0.05

    def __post_init__(self):
        super().__post_init__()
        validate.numbers_list(self, "switching_gain")
        validate.positive(self, "boundary_layer",
                          allowed="allowed: a positive width in rad/s (the unit of s)")

    def build(self, robot, p_hat0):
        return build(self, robot, p_hat0)


def build(config, robot, p_hat0):
    """(params, state) of the loop from a ControllerConfig (+ switching_gain, boundary_layer)."""
    paper = adaptive_hybrid.build(config, robot, p_hat0)
    params, state = paper.params, paper.state
    gain = nonnegative_per_joint("controller.switching_gain", config.switching_gain, robot.n,
                                 "N m per joint")
    layer = config.boundary_layer
    if not (math.isfinite(layer) and layer > 0):
        raise ConfigError("controller.boundary_layer", layer,
                          "allowed: a positive width in rad/s (the unit of s)")
    return SlidingMode(np.concatenate([params, gain, [layer]]), state, paper.work,
                       np.zeros(own_work_size(robot.n, *rb.task_sizes(robot))))


@njit(cache=True)
def sliding_variable(params, state, robot, surface, kin, y, qd_hat, q_des, qd_des, work, s):
    """s = Q (edot + L e) - eta J_phi^T dF, eq. (29), from the current controller state."""
    n = y.shape[0]
    n_p = state.shape[0] - 1
    L = params[n:2 * n]
    eta = params[2 * n]
    dF = state[n_p]
    td = rb.task_dim(robot, y)
    o = 0
    J = matrix(work[o:], td, n); o += td * n
    P = matrix(work[o:], n, n); o += n * n
    Q = matrix(work[o:], n, n); o += n * n
    J_phi = work[o:o + n]; o += n
    v = work[o:o + n]; o += n
    x = work[o:o + rb.pose_size(robot, y)]
    rb.jacobian(robot, kin, y, J)
    rb.tool_pose(robot, kin, y, x)
    constraint_jacobian(surface, x, J, J_phi)
    projectors(J_phi, P, Q)
    for j in range(n):
        v[j] = qd_hat[j] - qd_des[j] + L[j] * (y[j] - q_des[j])
    for i in range(n):
        acc = -eta * J_phi[i] * dF
        for j in range(n):
            acc += Q[i, j] * v[j]
        s[i] = acc


@implement(control, SlidingMode,
           work={"work": lambda c: adaptive_hybrid.work_size(c.n, c.n_params, c.task_dim,
                                                             c.pose_size),
                 "own": lambda c: own_work_size(c.n, c.task_dim, c.pose_size)})
def sliding_mode_control(controller, robot, surface, kin, y, qd_hat, lam_hat, z_hat, q_des,
                         qd_des, qdd_des, lam_des, control_period, tau):
    """The paper's tau plus -K_s sat(s / Phi); p_hat and dF advance as in the paper's law."""
    n = y.shape[0]
    params, state, own = controller.params, controller.state, controller.own
    n_p = state.shape[0] - 1
    base = 2 * n + 2 + n_p + n * n  # after the paper kernel's parameters (K_d's coupling last)
    K_s = params[base:base + n]
    layer = params[base + n]
    m = own.shape[0]
    s = own[m - n:m]
    sliding_variable(params, state, robot, surface, kin, y, qd_hat, q_des, qd_des,
                     own[0:m - n], s)
    adaptive_hybrid.adaptive_hybrid_control(params, state, controller.work, robot, surface,
                                            kin, y, qd_hat, lam_hat, q_des, qd_des, qdd_des,
                                            lam_des, control_period, tau)
    for i in range(n):
        tau[i] -= K_s[i] * min(1.0, max(-1.0, s[i] / layer))
