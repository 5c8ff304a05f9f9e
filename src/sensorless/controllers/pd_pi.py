"""Orthogonalised PD position / PI force control with gravity compensation.

The "simple PID law" family the paper cites as its ref. [9] (a force/velocity observer
feeding a PD/PI hybrid law; see also Arimoto, Liu & Naniwa, "Model-based adaptive hybrid
control for geometrically constrained robots", ICRA 1993, for the orthogonalised form):

    e = q - q_des,  edot = qd_hat - qd_des,  dlam = lam_hat - lam_des,  dF = int dlam dt
    tau = g(q; p_hat) - K_d Q(q) (edot + L e) - J_phi^T (lam_des - k_F dlam - mu dF)

The position PD acts through the tangent projector Q (eq. 5) so that it does not fight the
force loop; the force PI acts along J_phi^T, the torque direction the constraint absorbs
into lam; gravity is compensated with the controller's fixed model p_hat (no inertial,
Coriolis or friction feed-forward, no adaptation). It is the paper's law (eq. 31) with
Y p_hat replaced by g(q; p_hat) and eta = 0, plus a proportional force term, so it reuses
the paper's gains: K_d (N m s/rad) and L (1/s) make the PD (stiffness K_d L), mu (1/s) is
the force integral gain, `force_kp` = k_F (dimensionless) the proportional one.

State layout: state[0:15] = p_hat (constant), state[15] = dF (N s), as `adaptive_hybrid`.
Parameter layout: K_d (n), L (n), k_F, mu.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from ..errors import ConfigError
from dataclasses import dataclass

from .. import validate
from ..borrow import matrix
from ..kinds import implement, register
from ..robots import interface as rb
from ..surfaces import constraint_jacobian, projectors
from . import ControllerConfig, control
from . import adaptive_hybrid
from .adaptive_hybrid import AdaptiveHybridGains, initial_state

PDPI = namedtuple("PDPI", "params state work")


def work_size(n: int, task_dim: int = 3, pose_size: int = 3) -> int:
    return task_dim * n + 2 * n * n + 3 * n + pose_size


@register("controller", "pd-pi")
@dataclass(frozen=True)
class PDPIConfig(ControllerConfig):
    """K_d and L as the PD gains (K_d (edot + L e)), mu as the force integral gain (1/s),
    `force_kp` (dimensionless) as the proportional force gain; defaults the paper's gains."""

    LABEL = "orthogonalised PD position / PI force + gravity compensation"

    kind: str = "pd-pi"
    K_d: tuple = adaptive_hybrid.PAPER_K_D
    L: tuple = adaptive_hybrid.PAPER_L
    mu: float = AdaptiveHybridGains.mu
    # the proportional force loop closes through the observer's lag; with GPI k=2 at
    # 50 rad/s it diverges from force_kp ~ 4 on paper-fig2-3, so 0.5 leaves a margin of 8.
    force_kp: float = 0.5

    def __post_init__(self):
        super().__post_init__()
        for name, paper in (("K_d", adaptive_hybrid.PAPER_K_D), ("L", adaptive_hybrid.PAPER_L)):
            if getattr(self, name) is None:  # carried over from a kind with designed gains
                validate._set(self, name, paper)
        for name in ("K_d", "L"):
            validate.numbers_list(self, name, minimum=0.0, strict=True,
                                  allowed="allowed: finite positive numbers (a positive-definite "
                                          "diagonal gain)")
        validate.nonnegative(self, "mu", "force_kp")

    def validate(self, n, n_params):
        for name in ("K_d", "L"):
            if len(getattr(self, name)) != n:
                raise ConfigError(f"controller.{name}", list(getattr(self, name)),
                                  f"expected {n} numbers")

    def build(self, robot, p_hat0):
        return build(self, robot, p_hat0)


def build(config, robot, p_hat0):
    """(params, state) of the loop from a ControllerConfig (K_d, L, mu, force_kp)."""
    config.validate(robot.n, len(robot.p_nominal))
    if not (math.isfinite(config.force_kp) and config.force_kp >= 0):
        raise ConfigError("controller.force_kp", config.force_kp, "allowed: a finite number >= 0")
    params = np.concatenate([config.K_d, config.L, [config.force_kp, config.mu]]).astype(float)
    return PDPI(params, initial_state(p_hat0), np.zeros(work_size(robot.n, *rb.task_sizes(robot))))


@implement(control, PDPI, work=lambda c: work_size(c.n, c.task_dim, c.pose_size))
def pd_pi_control(controller, robot, surface, kin, y, qd_hat, lam_hat, z_hat, q_des, qd_des,
                  qdd_des, lam_des, control_period, tau):
    """tau of the PD/PI law into `tau`, then advance dF by one period (forward Euler)."""
    n = y.shape[0]
    params, state, work = controller.params, controller.state, controller.work
    n_p = state.shape[0] - 1
    K_d = params[0:n]
    L = params[n:2 * n]
    k_F = params[2 * n]
    mu = params[2 * n + 1]
    p_hat = state[0:n_p]
    dF = state[n_p]
    td = rb.task_dim(robot, y)
    o = 0
    J = matrix(work[o:], td, n); o += td * n
    P = matrix(work[o:], n, n); o += n * n
    Q = matrix(work[o:], n, n); o += n * n
    J_phi = work[o:o + n]; o += n
    v = work[o:o + n]; o += n
    g = work[o:o + n]; o += n
    x = work[o:o + rb.pose_size(robot, y)]
    rb.jacobian(robot, kin, y, J)
    rb.tool_pose(robot, kin, y, x)
    constraint_jacobian(surface, x, J, J_phi)
    projectors(J_phi, P, Q)
    rb.gravity(robot, kin, y, p_hat, g)
    dlam = lam_hat - lam_des
    for j in range(n):
        v[j] = qd_hat[j] - qd_des[j] + L[j] * (y[j] - q_des[j])
    force = lam_des - k_F * dlam - mu * dF
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Q[i, j] * v[j]
        tau[i] = g[i] - K_d[i] * acc - J_phi[i] * force
    state[n_p] = dF + control_period * dlam
