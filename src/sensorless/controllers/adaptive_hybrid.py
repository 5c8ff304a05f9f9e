"""Adaptive hybrid position/force controller of the paper, built on Slotine-Li (eqs. 28-32).

    e = q - q_des,  edot = qd_hat - qd_des,  dlam = lam_hat - lam_des,  dF = int dlam dt
    qd_r  = Q (qd_des - L e) + eta J_phi^T dF                                         (28)
    s     = Q (edot + L e) - eta J_phi^T dF                                           (29)
    qdd_r = Qdot (qd_des - L e) + Q (qdd_des - L edot) + eta (Jdot_phi^T dF + J_phi^T dlam)
    tau   = -K_d s + Y(q, qd_hat, qd_r, qdd_r) p_hat - J_phi^T (lam_des - mu dF)     (31)
    p_hat' = -Gamma^-1 Y^T(q, qd_hat, qd_r, qdd_r) s                                 (32)

qdd_r is the analytic time derivative of eq. (28) (spec §8), with Qdot and Jdot_phi
evaluated at the estimated velocity. The controller uses only the sampled angles q, the
observer's qd_hat and lam_hat, and the references. p_hat and dF are discretised by
forward Euler at the control period, after tau has been computed from their current values.

State layout: state[0:15] = p_hat, state[15] = dF (N s).
Parameter layout: K_d (n), L (n), eta, mu, Gamma^-1 (n_params).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..errors import ConfigError
from ..robots.crs_a465 import (
    jacobian_dot_from_trig,
    jacobian_from_trig,
    regressor_from_trig,
)

N_PARAMS = 15
WORK_SIZE = 160


@dataclass(frozen=True)
class AdaptiveHybridGains:
    """Gains of eqs. (28)-(32); defaults from spec §8.

    K_d: N m s/rad per joint; L: 1/s per joint; eta: rad/(N s^2) scale of the force
    integral in qd_r; mu: 1/s; Gamma_inv: adaptation rates per parameter.
    """

    K_d: tuple = (20.0, 10.0, 2.0)
    L: tuple = (20.0, 20.0, 20.0)
    eta: float = 0.02
    mu: float = 10.0
    Gamma_inv: tuple = (0.5,) * 8 + (5.0,) * 4 + (1.0,) * 3

    def validate(self, n, n_params):
        for name, size in (("K_d", n), ("L", n), ("Gamma_inv", n_params)):
            values = np.asarray(getattr(self, name), float)
            if values.shape != (size,):
                raise ConfigError(f"controller.{name}", list(getattr(self, name)), f"expected {size} numbers")
            positive = values >= 0 if name == "Gamma_inv" else values > 0
            if not np.all(np.isfinite(values) & positive):
                allowed = "non-negative (0 switches adaptation off)" if name == "Gamma_inv" else "positive"
                raise ConfigError(f"controller.{name}", list(getattr(self, name)),
                                  f"allowed: finite {allowed} numbers (a positive-definite diagonal gain)")
        for name in ("eta", "mu"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ConfigError(f"controller.{name}", value, "allowed: a finite number >= 0")

    def params(self) -> np.ndarray:
        return np.concatenate([self.K_d, self.L, [self.eta, self.mu], self.Gamma_inv]).astype(float)


def initial_state(p_hat0) -> np.ndarray:
    return np.concatenate([np.asarray(p_hat0, float), [0.0]])


def build(config, robot, p_hat0):
    """(params, state) of the loop from a ControllerConfig; p_hat(0) = p_hat0."""
    config.validate(robot.n, len(robot.p_nominal))
    return config.params(), initial_state(p_hat0)


@njit(cache=True, error_model="numpy")
def tangent_projection(J_phi, norm2, x):
    """Q x = x - J_phi^T (J_phi x) / |J_phi|^2 (eq. 5, m = 1), without forming Q."""
    r = (J_phi[0] * x[0] + J_phi[1] * x[1] + J_phi[2] * x[2]) / norm2
    return x[0] - J_phi[0] * r, x[1] - J_phi[1] * r, x[2] - J_phi[2] * r


@njit(cache=True, error_model="numpy")
def normal_projection_rate(J_phi, J_phi_dot, norm2, x):
    """Pdot x for P = J_phi^T J_phi / |J_phi|^2 (so Qdot x = -Pdot x), as surfaces.projector_dot."""
    along = (J_phi[0] * x[0] + J_phi[1] * x[1] + J_phi[2] * x[2]) / norm2
    rate = (J_phi_dot[0] * x[0] + J_phi_dot[1] * x[1] + J_phi_dot[2] * x[2]) / norm2
    cross = (J_phi[0] * J_phi_dot[0] + J_phi[1] * J_phi_dot[1] + J_phi[2] * J_phi_dot[2]) / norm2
    return (J_phi_dot[0] * along + J_phi[0] * (rate - 2.0 * cross * along),
            J_phi_dot[1] * along + J_phi[1] * (rate - 2.0 * cross * along),
            J_phi_dot[2] * along + J_phi[2] * (rate - 2.0 * cross * along))


@njit(cache=True, error_model="numpy", inline="always")
def adaptive_hybrid_control(params, state, y, y_trig, qd_hat, lam_hat, q_des, qd_des,
                            qdd_des, lam_des, surface, control_period, work, tau):
    """tau of eq. (31) into `tau`, then advance p_hat (eq. 32) and dF by one period.

    y_trig = link_trig(y), evaluated once per instant by the loop.

    `work` holds the regressor Y (3 x n_p, row-major); everything else stays in registers.
    """
    n = y.shape[0]
    n_p = state.shape[0] - 1
    eta = params[2 * n]
    mu = params[2 * n + 1]
    G = 2 * n + 2  # params[G + c] = Gamma^-1 of parameter c
    dF = state[n_p]
    t = y_trig
    J11, J12, J13, J21, J22, J23 = jacobian_from_trig(t)
    D11, D12, D13, D21, D22, D23 = jacobian_dot_from_trig(t, qd_hat)
    n_x, n_y = surface[0], surface[1]
    J_phi = (n_x * J11 + n_y * J21, n_x * J12 + n_y * J22, n_x * J13 + n_y * J23)
    J_phi_dot = (n_x * D11 + n_y * D21, n_x * D12 + n_y * D22, n_x * D13 + n_y * D23)
    norm2 = J_phi[0] * J_phi[0] + J_phi[1] * J_phi[1] + J_phi[2] * J_phi[2]
    dlam = lam_hat - lam_des
    e = (y[0] - q_des[0], y[1] - q_des[1], y[2] - q_des[2])
    edot = (qd_hat[0] - qd_des[0], qd_hat[1] - qd_des[1], qd_hat[2] - qd_des[2])
    L = (params[n], params[n + 1], params[n + 2])
    ref = (qd_des[0] - L[0] * e[0], qd_des[1] - L[1] * e[1], qd_des[2] - L[2] * e[2])
    u = tangent_projection(J_phi, norm2, ref)  # Q (qd_des - L e)
    du = normal_projection_rate(J_phi, J_phi_dot, norm2, ref)  # -Qdot (qd_des - L e)
    v = tangent_projection(J_phi, norm2, (edot[0] + L[0] * e[0], edot[1] + L[1] * e[1],
                                          edot[2] + L[2] * e[2]))  # Q (edot + L e)
    w = tangent_projection(J_phi, norm2, (qdd_des[0] - L[0] * edot[0],
                                          qdd_des[1] - L[1] * edot[1],
                                          qdd_des[2] - L[2] * edot[2]))  # Q (qdd_des - L edot)
    qd_r = (u[0] + eta * J_phi[0] * dF, u[1] + eta * J_phi[1] * dF,
            u[2] + eta * J_phi[2] * dF)  # (28)
    s = (v[0] - eta * J_phi[0] * dF, v[1] - eta * J_phi[1] * dF,
         v[2] - eta * J_phi[2] * dF)  # (29)
    qdd_r = (w[0] - du[0] + eta * (J_phi_dot[0] * dF + J_phi[0] * dlam),
             w[1] - du[1] + eta * (J_phi_dot[1] * dF + J_phi[1] * dlam),
             w[2] - du[2] + eta * (J_phi_dot[2] * dF + J_phi[2] * dlam))
    Y = work[0:n * n_p]  # Y[i, c] = Y[i * n_p + c], row-major
    regressor_from_trig(t, qd_hat, qd_r, qdd_r, Y)
    force = lam_des - mu * dF
    for i in range(3):  # (31); three joints, like the tuples above
        acc = -params[i] * s[i] - J_phi[i] * force
        for c in range(n_p):
            acc += Y[i * n_p + c] * state[c]
        tau[i] = acc
    T = control_period
    for c in range(n_p):  # (32), p_hat = state[0:n_p]
        state[c] -= T * params[G + c] * (Y[c] * s[0] + Y[n_p + c] * s[1] + Y[2 * n_p + c] * s[2])
    state[n_p] = dF + T * dlam
