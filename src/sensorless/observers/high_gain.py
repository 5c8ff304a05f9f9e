"""Model-based high-gain observer of joint velocity, with the force from its own residual.

Velocity (Khalil & Praly, "High-gain observers in nonlinear feedback control", Int. J.
Robust Nonlinear Control 24, 2014; for robots e.g. Nicosia & Tomei, IEEE TAC 35, 1990):

    x1_hat' = x2_hat + (a1 / eps) (q - x1_hat)
    x2_hat' = H^-1(q) [tau - N(q, x2_hat)] + (a2 / eps^2) (q - x1_hat)

with s^2 + a1 s + a2 Hurwitz (a1, a2 > 0) and eps > 0 small: the error poles are the roots
of s^2 + (a1/eps) s + a2/eps^2. Unlike the GPI observer (eqs. 15-17) it has no state for the
lumped disturbance z1 = H^-1 J_phi^T lam (eq. 10), so in contact its velocity estimate is
biased: at steady state x2 - x2_hat = (a1 eps / a2) z1 (O(eps), as high-gain theory says).

Force (our choice, documented): from the observer's own residual. At that same steady
state the output-injection term equals the disturbance, (a2/eps^2)(q - x1_hat) = z1, so

    z_hat   = (a2 / eps^2) (q - x1_hat)
    lam_hat = J_phi_x J^-T(q) H(q) z_hat                          (as eq. 25 for the GPI)

(or by the recovery `force_recovery` names, sensorless.force_recovery),

i.e. the innovation of a high-gain observer is a (lag-free only at steady state) disturbance
estimate; we do not add a momentum observer here, so that this kind shows what a velocity
observer without a disturbance model gives on its own.

Discretisation: forward Euler at the control period T with q sampled and tau held, like the
GPI observer; `build` rejects an (a1, a2, eps) whose discrete error dynamics I + T A are
unstable. The model is the observer's `p_model` (spec §7).

State layout: state[0:n] = x1_hat, state[n:2n] = x2_hat.
Parameter layout: params = (a1 / eps, a2 / eps^2).
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np

from .. import validate
from ..errors import ConfigError
from ..borrow import matrix
from ..kinds import implement, register, work_of
from ..linalg import cholesky_in_place, cholesky_solve
from ..robots import interface as rb
from .. import force_recovery
from . import DisturbanceObserverConfig, advance, estimate

HighGainObserver = namedtuple("HighGainObserver", "params state work recovery")


def work_size(n: int, task_dim: int = 3, pose_size: int = 3) -> int:
    return n * n + 3 * n + rb.work_size(n, task_dim, pose_size)


def error_matrix(coefficients, epsilon) -> np.ndarray:
    """A of one joint's error dynamics (x1 - x1_hat, x2 - x2_hat)' = A (.) without disturbance."""
    a1, a2 = coefficients
    return np.array([[-a1 / epsilon, 1.0], [-a2 / epsilon / epsilon, 0.0]])


def discrete_spectral_radius(coefficients, epsilon, control_period) -> float:
    """Largest |eigenvalue| of the forward-Euler error dynamics I + T A."""
    A = error_matrix(coefficients, epsilon)
    return float(np.max(np.abs(np.linalg.eigvals(np.eye(2) + control_period * A))))


@register("observer", "high-gain")
@dataclass(frozen=True)
class HighGainConfig(DisturbanceObserverConfig):
    """Poles of s^2 + (a1/eps) s + a2/eps^2 with `epsilon` = eps (s) and
    `high_gain_coefficients` = (a1, a2)."""

    LABEL = "high-gain velocity observer, force from its residual"

    kind: str = "high-gain"
    # a double pole at -1/eps = -500 rad/s, eps = 2 T (forward Euler needs eps > T / 2 for
    # a = (2, 1)); its velocity bias in contact, (a1 eps / a2) z1, grows with eps.
    epsilon: float = 0.002
    high_gain_coefficients: tuple = (2.0, 1.0)

    def __post_init__(self):
        super().__post_init__()
        validate.positive(self, "epsilon", allowed="allowed: a positive number of seconds")
        coefficients = validate.numbers_list(self, "high_gain_coefficients", minimum=0.0,
                                             strict=True, allowed="allowed: two positive "
                                             "numbers a1, a2 (s^2 + a1 s + a2 Hurwitz)")
        if len(coefficients) != 2:
            raise ConfigError("observer.high_gain_coefficients", list(coefficients),
                              "allowed: two positive numbers a1, a2 (s^2 + a1 s + a2 Hurwitz)")

    def design_label(self) -> str:
        return f"high-gain observer, ε = {self.epsilon:g} s"

    def build(self, robot, control_period, q0) -> "HighGainObserver":
        return build(self, robot, control_period, q0)


def build(config, robot, control_period, q0):
    """(params, state) of the loop from an ObserverConfig (`epsilon`, `high_gain_coefficients`)."""
    eps = config.epsilon
    coefficients = tuple(config.high_gain_coefficients)
    if not (math.isfinite(eps) and eps > 0):
        raise ConfigError("observer.epsilon", eps, "allowed: a positive number of seconds")
    if len(coefficients) != 2 or not all(math.isfinite(c) and c > 0 for c in coefficients):
        raise ConfigError("observer.high_gain_coefficients", list(coefficients),
                          "allowed: two positive numbers a1, a2 (s^2 + a1 s + a2 Hurwitz)")
    a1, a2 = coefficients
    with np.errstate(all="ignore"):
        gains = np.array([a1 / eps, a2 / eps / eps])  # eps**2 would overflow for huge eps
    rho = (discrete_spectral_radius(coefficients, eps, control_period)
           if np.all(np.isfinite(gains)) and np.all(gains > 0) else np.inf)
    if not rho < 1.0:
        raise ConfigError("observer.epsilon", eps,
                          f"gives an unstable (or degenerate) forward-Euler observer at the control "
                          f"period {control_period:g} s (spectral radius {rho:.3f}, must be < 1; "
                          f"with a = (2, 1) it needs eps > T / 2)")
    state = np.zeros(2 * robot.n)
    state[:robot.n] = np.asarray(q0, float)  # x1_hat = q(0), x2_hat = 0 (spec §5)
    return HighGainObserver(gains, state, np.zeros(work_size(robot.n, *rb.task_sizes(robot))),
                            config.recovery_bundle(robot))


@implement(estimate, HighGainObserver,
           work=lambda c: work_of(rb.force_from_disturbance, c, c.robot, c.surface))
def high_gain_estimate(observer, robot, surface, kin, y, p_model, qd_hat, z_hat):
    """qd_hat = x2_hat, z_hat = (a2/eps^2)(q - x1_hat), lam_hat from z_hat by eq. (25)."""
    n = y.shape[0]
    params, state = observer.params, observer.state
    for j in range(n):
        qd_hat[j] = state[n + j]
        z_hat[j] = params[1] * (y[j] - state[j])
    return force_recovery.from_acceleration(observer.recovery, robot, surface, kin, y, p_model,
                                            z_hat)


@implement(advance, HighGainObserver, work=lambda c: c.n * c.n + 3 * c.n)
def high_gain_advance(observer, robot, kin, y, tau, p_model, control_period):
    """One forward-Euler step of the high-gain observer with the held torque tau and sample y."""
    n = y.shape[0]
    params, state, work = observer.params, observer.state, observer.work
    H = matrix(work, n, n)
    o = n * n
    N = work[o:o + n]
    f = work[o + n:o + 2 * n]
    x2 = work[o + 2 * n:o + 3 * n]
    for j in range(n):
        x2[j] = state[n + j]
    rb.inertia(robot, kin, y, p_model, H)
    rb.nonlinear_forces(robot, kin, y, x2, p_model, N)
    for j in range(n):
        f[j] = tau[j] - N[j]
    cholesky_in_place(H)
    cholesky_solve(H, f, f)
    T = control_period
    for j in range(n):
        innovation = y[j] - state[j]
        state[j] += T * (x2[j] + params[0] * innovation)
        state[n + j] = x2[j] + T * (f[j] + params[1] * innovation)
