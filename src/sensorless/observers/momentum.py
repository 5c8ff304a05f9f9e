"""Dirty-derivative velocity + generalised-momentum observer of the external torque.

The industrial standard for sensorless contact detection (De Luca & Mattone, "Sensorless
robot collision detection and hybrid force/motion control", ICRA 2005; De Luca, Albu-
Schäffer, Haddadin & Hirzinger, IROS 2006), paired with the simplest velocity estimate:

velocity, a filtered finite difference ("dirty derivative", first-order low-pass with
cutoff omega_c on the backward difference of the samples):

    qd_f[k] = a qd_f[k-1] + (1 - a) (y[k] - y[k-1]) / T,      a = exp(-omega_c T)

which is the exact discretisation of qd_f = s / (1 + s / omega_c) q for a ramp between samples;

external torque, the momentum residual r of the generalised momentum p = H(q) qd, whose
rate is p' = tau + tau_ext + C^T(q, qd) qd - D qd - g(q) (C in Christoffel form, so that
Hdot = C + C^T):

    r(t) = K_o [ H(q) qd_f - int_0^t (tau + C^T(q, qd_f) qd_f - D qd_f - g(q) + r) ds - p(0) ]

so that r' = K_o (tau_ext - r): r is tau_ext = J_phi^T lam filtered at K_o (1/s), with no
acceleration needed. The integral uses tau - N(q, qd_f) + (C + C^T) qd_f, the same terms.

contact force and lumped disturbance from r (m = 1; by default least squares through J_phi,
or the recovery `force_recovery` names, sensorless.force_recovery):

    lam_hat = J_phi r / (J_phi J_phi^T),        z_hat = H^-1(q) r

(z_hat is this observer's counterpart of the GPI's z1_hat = H^-1 J_phi^T lam, eq. 10).

Discretisation: r[k] from the sample y[k] and the integral up to t_k; the integral then
advances by forward Euler over [t_k, t_k+1) with tau_k held (exact for the torque), so the
residual obeys r[k+1] = (1 - K_o T) r[k] + K_o T tau_ext: `build` requires K_o T < 1.
The model is the observer's `p_model` (true / nominal / adaptive, spec §7), like the GPI's.

State layout: state[0:n] = y[k-1] (previous sample), state[n:2n] = qd_f[k-1],
state[2n:3n] = p(0) + the integral up to t_k (N m s).
Parameter layout: params = (a, T, K_o).
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit

from .. import validate
from ..errors import ConfigError
from ..borrow import matrix
from ..kinds import implement, register
from ..linalg import cholesky_in_place, cholesky_solve
from ..robots import interface as rb
from .. import force_recovery
from . import DisturbanceObserverConfig, advance, estimate, recovery_field

MomentumObserver = namedtuple("MomentumObserver", "params state work recovery")


def work_size(n: int, task_dim: int = 3, pose_size: int = 3) -> int:
    return 2 * n * n + max(task_dim * n + 2 * n + pose_size, 3 * n) + 1


@register("observer", "momentum")
@dataclass(frozen=True)
class MomentumConfig(DisturbanceObserverConfig):
    """Dirty-derivative velocity with `cutoff` (rad/s) and a generalised-momentum observer
    of the external torque with gain `momentum_gain` (1/s)."""

    LABEL = "dirty-derivative velocity + generalised-momentum observer"
    DISTURBANCE_TORQUE = True  # H_m z_hat = r, the momentum residual

    kind: str = "momentum"
    # a 200 rad/s cutoff keeps the filter lag (about qdd / cutoff) near 1e-3 rad/s on the
    # paper's move; momentum_gain * T = 0.1, the rule of thumb of spec §7 for a forward-Euler
    # observer (the residual lags tau_ext by 1/momentum_gain = 10 ms).
    cutoff: float = 200.0
    momentum_gain: float = 100.0
    # this kind's own recovery since it was added (DisturbanceObserverConfig's default is eq. 25)
    force_recovery: str = recovery_field("least-squares")

    def __post_init__(self):
        super().__post_init__()
        validate.positive(self, "cutoff", allowed="allowed: a positive number of rad/s")
        validate.positive(self, "momentum_gain", allowed="allowed: a positive number of 1/s")

    def design_label(self) -> str:
        return (f"momentum observer, K_o = {self.momentum_gain:g} 1/s, "
                f"velocity cutoff {self.cutoff:g} rad/s")

    def build(self, robot, control_period, q0) -> "MomentumObserver":
        return build(self, robot, control_period, q0)


def build(config, robot, control_period, q0):
    """(params, state) of the loop from an ObserverConfig (`cutoff`, `momentum_gain`)."""
    cutoff, gain = config.cutoff, config.momentum_gain
    if not (math.isfinite(cutoff) and cutoff > 0):
        raise ConfigError("observer.cutoff", cutoff, "allowed: a positive number of rad/s")
    if not (math.isfinite(gain) and gain > 0):
        raise ConfigError("observer.momentum_gain", gain, "allowed: a positive number of 1/s")
    if not gain * control_period < 1.0:
        raise ConfigError("observer.momentum_gain", gain,
                          f"too fast for the control period {control_period:g} s: the discrete "
                          f"residual needs momentum_gain * T < 1 (here {gain * control_period:.3g})")
    n = robot.n
    q0 = np.asarray(q0, float)
    state = np.zeros(3 * n)
    state[:n] = q0  # qd(0) = qd_f(0) = 0, so p(0) = H(q0) qd_f(0) = 0
    params = np.array([math.exp(-cutoff * control_period), float(control_period), float(gain)])
    return MomentumObserver(params, state, np.zeros(work_size(n, *rb.task_sizes(robot))),
                            config.recovery_bundle(robot))


@njit(cache=True)
def _filtered_velocity(params, state, y, qd_f):
    """qd_f[k] from the previous sample and filter state and the new sample y[k]."""
    n = y.shape[0]
    a = params[0]
    T = params[1]
    for j in range(n):
        qd_f[j] = a * state[n + j] + (1.0 - a) * (y[j] - state[j]) / T


@njit(cache=True)
def _residual(params, state, robot, kin, y, qd_f, p_model, H, r):
    """r[k] = K_o (H(y) qd_f - (p(0) + integral)); leaves H(y) in H (not factored)."""
    n = y.shape[0]
    K_o = params[2]
    rb.inertia(robot, kin, y, p_model, H)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += H[i, j] * qd_f[j]
        r[i] = K_o * (acc - state[2 * n + i])


@implement(estimate, MomentumObserver,
           work=lambda c: c.n * c.n + c.task_dim * c.n + 2 * c.n + c.pose_size)
def momentum_estimate(observer, robot, surface, kin, y, p_model, qd_hat, z_hat):
    """qd_hat = qd_f, z_hat = H^-1 r, and lam_hat from r by the run's force recovery (least
    squares, J_phi r / |J_phi|^2, by default) at the sample y."""
    n = y.shape[0]
    params, state, work = observer.params, observer.state, observer.work
    td = rb.task_dim(robot, y)
    H = matrix(work, n, n)
    r = work[n * n + td * n + n:n * n + td * n + 2 * n]
    _filtered_velocity(params, state, y, qd_hat)
    _residual(params, state, robot, kin, y, qd_hat, p_model, H, r)
    cholesky_in_place(H)
    cholesky_solve(H, r, z_hat)
    return force_recovery.from_torque(observer.recovery, robot, surface, kin, y, p_model, r, z_hat)


@implement(advance, MomentumObserver, work=lambda c: 2 * c.n * c.n + 3 * c.n)
def momentum_advance(observer, robot, kin, y, tau, p_model, control_period):
    """Advance the filter and the momentum integral over [t_k, t_k+1) with tau_k held."""
    n = y.shape[0]
    params, state, work = observer.params, observer.state, observer.work
    H = matrix(work, n, n)
    C = matrix(work[n * n:], n, n)
    o = 2 * n * n
    qd_f = work[o:o + n]
    r = work[o + n:o + 2 * n]
    N = work[o + 2 * n:o + 3 * n]
    _filtered_velocity(params, state, y, qd_f)
    _residual(params, state, robot, kin, y, qd_f, p_model, H, r)
    rb.coriolis(robot, kin, y, qd_f, p_model, C)
    rb.nonlinear_forces(robot, kin, y, qd_f, p_model, N)
    T = control_period
    for i in range(n):
        # tau + C^T qd - D qd - g = tau - N + (C + C^T) qd
        rate = tau[i] - N[i] + r[i]
        for j in range(n):
            rate += (C[i, j] + C[j, i]) * qd_f[j]
        state[2 * n + i] += T * rate
    for j in range(n):
        state[j] = y[j]
        state[n + j] = qd_f[j]
