"""GPI observer of joint velocity and contact force from joint angles (eqs. 15-17, 21, 25).

Per joint, order k (1-4): states x1_hat, x2_hat, z1_hat, ..., zk_hat,

    x1_hat' = x2_hat + lam_{k+1} (q - x1_hat)                                 (15)
    x2_hat' = H^-1(q) [tau - N(q, x2_hat)] + z1_hat + lam_k (q - x1_hat)      (16)
    zi_hat' = z(i+1)_hat + lam_{k-i} (q - x1_hat),  zk_hat' = lam_0 (q - x1_hat)  (17)

with gains from a Hurwitz polynomial s^(k+2) + lam_{k+1} s^(k+1) + ... + lam_0 (eq. 21);
the contact force is recovered as lam_hat = J_phi_x J^-T(q) H(q) z1_hat (eq. 25), or by the
recovery `force_recovery` names (sensorless.force_recovery).

Discretisation: forward Euler at the control period T with q sampled and tau held (the
continuous observer driven by the zero-order-hold torque). Without friction the
linearised error dynamics of the discrete observer are x_{k+1} = (I + T A) x_k, A the
companion matrix of eq. (21), so the discrete poles are 1 + T p_i;
`discrete_spectral_radius` checks them. Eq. (16) also feeds back N(q, x2_hat), whose
viscous part -H^-1 D x2_hat adds damping to the velocity error: with the A465's friction
the slowest error mode is about -14 1/s rather than -omega0 (measured in the tests).

The observer sees only the sampled joint angles y and the torque it was told was commanded;
its model parameters `p_model` are passed in by the loop according to the scenario's
observer model (`true`, `nominal` or `adaptive`, spec §7).

State layout (flat array, per joint blocks): state[i * n + j] is state i of joint j,
i = 0: x1_hat, 1: x2_hat, 2: z1_hat, ..., k + 1: zk_hat.
Parameter layout: params[0] = k, params[1 + j * (k + 2) + i] = lam_i of joint j.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from ..errors import ConfigError
from .. import validate
from ..kinds import implement, inline_into_callers, register, work_of
from ..robots import interface as rb
from .. import force_recovery
from . import (DisturbanceObserverConfig, advance, disturbance_lag, estimate,
               injected_disturbance)

# What the compiled kernels read: params and state as laid out above, and scratch.
GPIObserver = namedtuple("GPIObserver", "params state work recovery")


def work_size(n: int, task_dim: int = 3, pose_size: int = 3) -> int:
    """Floats of scratch `advance` and `estimate` need for an n-joint arm."""
    return 2 * n + rb.work_size(n, task_dim, pose_size)


def gains_from_poles(poles) -> np.ndarray:
    """lam_0 .. lam_{k+1} of eq. (21) for the given k + 2 poles (real or conjugate pairs)."""
    coeffs = np.real_if_close(np.poly(np.asarray(poles, complex)))
    if np.iscomplexobj(coeffs):
        raise ConfigError("observer.poles", list(poles), "complex poles must come in conjugate pairs")
    # np.poly gives [1, lam_{k+1}, ..., lam_0]; reverse to index by power of s.
    return np.asarray(coeffs[1:][::-1], float)


def companion_matrix(gains) -> np.ndarray:
    """Error-dynamics matrix A of one joint: xtilde' = A xtilde for a polynomial disturbance."""
    gains = np.asarray(gains, float)
    m = len(gains)  # k + 2 states
    A = np.zeros((m, m))
    A[:-1, 1:] = np.eye(m - 1)
    # row i of xtilde_i' has -lam_{m-1-i} on the first state (the innovation q - x1_hat)
    A[:, 0] = -gains[::-1]
    return A


def discrete_spectral_radius(gains, control_period) -> float:
    """Largest |eigenvalue| of the forward-Euler error dynamics I + T A."""
    A = companion_matrix(gains)
    return float(np.max(np.abs(np.linalg.eigvals(np.eye(len(A)) + control_period * A))))


@dataclass(frozen=True)
class GPIDesign:
    """Resolved gains of a GPI observer: order k and, per joint, lam_0 .. lam_{k+1}."""

    order: int
    gains: np.ndarray  # shape (n, k + 2)

    @classmethod
    def from_config(cls, n, order=2, omega0=50.0, poles=None, gains=None, control_period=None):
        """Gains by pole placement (all at -omega0, or `poles`) or explicit `gains`.

        Rejects a non-Hurwitz set, and a set whose forward-Euler discretisation at
        `control_period` is unstable.
        """
        if not (isinstance(order, int) and 1 <= order <= 4):
            raise ConfigError("observer.order", order, "allowed: an integer from 1 to 4")
        m = order + 2
        if gains is not None:
            row = np.asarray(gains, float)
            field = "observer.gains"
            if row.shape != (m,):
                raise ConfigError(field, [float(g) for g in np.ravel(gains)],
                                  f"expected {m} numbers lam_0 .. lam_{m - 1} for order {order}")
            given = [float(g) for g in np.ravel(gains)]
        elif poles is not None:
            field, given = "observer.poles", [complex(p) if np.iscomplexobj(p) else float(p) for p in poles]
            if len(poles) != m:
                raise ConfigError(field, given, f"expected {m} poles for order {order}")
            row = gains_from_poles(poles)
        else:
            field, given = "observer.omega0", omega0
            if not (math.isfinite(omega0) and omega0 > 0):
                raise ConfigError(field, omega0, "allowed: a positive number of rad/s")
            row = gains_from_poles([-float(omega0)] * m)
        roots = np.roots(np.concatenate([[1.0], row[::-1]]))
        if not np.all(np.real(roots) < 0):
            raise ConfigError(field, given, "the polynomial of eq. (21) must be Hurwitz "
                                            "(all roots in the open left half-plane)")
        if control_period is not None:
            rho = discrete_spectral_radius(row, control_period)
            if not rho < 1.0:
                raise ConfigError(field, given,
                                  f"too fast for the control period {control_period:g} s: the forward-Euler "
                                  f"observer has spectral radius {rho:.3f} >= 1 (slow the poles or shorten the period)")
        return cls(order=order, gains=np.tile(row, (n, 1)))

    def params(self) -> np.ndarray:
        return np.concatenate([[float(self.order)], self.gains.ravel()])

    def initial_state(self, q0) -> np.ndarray:
        return initial_state(self.order, q0)


def initial_state(order, q0) -> np.ndarray:
    """x1_hat = q(0), everything else zero (spec §5)."""
    n = len(q0)
    state = np.zeros((order + 2) * n)
    state[:n] = q0
    return state


def _design_params(n, order, omega0, poles, gains, control_period) -> np.ndarray:
    return GPIDesign.from_config(n, order=order, omega0=omega0, poles=poles, gains=gains,
                                 control_period=control_period).params()


# Batch members usually share their observer design: validate and build it once (about
# half of a member's preparation otherwise). Read-only; `build` hands out copies.
_cached_design_params = lru_cache(maxsize=256)(_design_params)


@register("observer", "gpi")
@dataclass(frozen=True)
class GPIConfig(DisturbanceObserverConfig):
    """The GPI observer (spec §7): order k (1-4), poles all at -omega0 (rad/s) unless
    `poles` (k + 2 of them) or explicit `gains` (lam_0 .. lam_{k+1}) are given. omega0
    left out (None) is designed from the control period (`sensorless.gains`: 0.1 / T,
    100 rad/s at 1 kHz; 0.05 / T with noisy or quantised encoders; the A465's is the
    paper's 50 rad/s)."""

    LABEL = "GPI observer (eqs. 15-17, 25)"
    DISTURBANCE_TORQUE = True  # H_m z_hat is the lumped disturbance torque (eq. 10)
    CONSTRAINTS = 2  # eq. (25) for m constraints (surfaces_groove)

    kind: str = "gpi"
    order: int = 2
    omega0: float | None = None
    poles: tuple | None = None
    gains: tuple | None = None

    def __post_init__(self):
        super().__post_init__()
        order = validate.integer(self, "order", minimum=1, maximum=4,
                                 allowed="allowed: an integer from 1 to 4")
        if self.omega0 is not None:
            validate.positive(self, "omega0", allowed="allowed: a positive number of rad/s")
        poles = validate.poles_list(self, "poles")
        gains = validate.numbers_list(self, "gains", optional=True)
        if poles is not None and len(poles) != order + 2:
            raise ConfigError("observer.poles", list(poles),
                              f"expected {order + 2} poles for order {order}")
        if gains is not None and len(gains) != order + 2:
            raise ConfigError("observer.gains", list(gains),
                              f"expected {order + 2} numbers lam_0 .. lam_{order + 1} for "
                              f"order {order}")

    def design_label(self) -> str:
        """One line, e.g. 'GPI observer k = 2, ω₀ = 50 rad/s'."""
        if self.gains is not None:
            placement = "gains " + ", ".join(f"{g:g}" for g in self.gains)
        elif self.poles is not None:
            placement = "poles " + ", ".join(f"{p:g}" for p in self.poles)
        elif self.omega0 is None:
            placement = "ω₀ designed from the period"
        else:
            placement = f"ω₀ = {self.omega0:g} rad/s"
        return f"GPI observer k = {self.order}, {placement}"

    def build(self, robot, control_period, q0) -> "GPIObserver":
        return build(self, robot, control_period, q0)


def build(config, robot, control_period, q0) -> GPIObserver:
    """The observer's bundle from an ObserverConfig (spec §7)."""
    omega0 = config.omega0
    if omega0 is None:  # not resolved by prepare (a bundle built directly): the designed value
        from ..gains import default_omega0
        omega0 = default_omega0(robot, control_period)
    key = (robot.n, config.order, omega0, config.poles, config.gains, control_period)
    try:
        params = _cached_design_params(*key).copy()
    except TypeError:  # unhashable poles or gains (lists from hand-made config): no reuse
        params = _design_params(*key)
    return GPIObserver(params, initial_state(config.order, q0),
                       np.zeros(work_size(robot.n, *rb.task_sizes(robot))),
                       config.recovery_bundle(robot))


@implement(estimate, GPIObserver,
           work=lambda c: work_of(rb.force_from_disturbance, c, c.robot, c.surface))
def gpi_estimate(observer, robot, surface, kin, y, p_model, qd_hat, z_hat):
    """Current estimates at q = y: qd_hat = x2_hat, z_hat = z1_hat, lam_hat from z1_hat by the
    run's force recovery (eq. (25) by default)."""
    inline_into_callers()
    n = rb.n_joints(robot, y)
    state = observer.state
    for j in range(n):
        qd_hat[j] = state[n + j]
        z_hat[j] = state[2 * n + j]
    return force_recovery.from_acceleration(observer.recovery, robot, surface, kin, y, p_model,
                                            z_hat)


@implement(injected_disturbance, GPIObserver)
def gpi_injected_disturbance(observer, y, z_hat, control_period, out):
    """z1_hat + lam_k e - (T / 2) (z2_hat + lam_{k-1} e), e = y - x1_hat: the disturbance
    eq. (16) applies over [t_k, t_k+1), taken back to t_k.

    For a disturbance z, z1_hat = (lam_{k-1} s^(k-1) + ... + lam_0) / p(s) z, so that
    z - z1_hat = O(s^k) (k = 2: (lam_2 / lam_0) s^2 z, 2.4 ms^2 for the paper's poles at
    -50 rad/s); with the innovation term lam_k e the numerator gains lam_k s^k and the error
    is O(s^(k+1)) ((lam_3 / lam_0) s^3 z, 75 / omega times smaller). The forward-Euler step
    applies it over the whole period, as the period's mean, z(t_k + T / 2): half a period
    of its rate z1_hat' = z2_hat + lam_{k-1} e (eq. 17; lam_0 e for k = 1) takes it back."""
    n = y.shape[0]
    params = observer.params
    k = int(params[0])
    state = observer.state
    for j in range(n):
        g = 1 + j * (k + 2)
        e = y[j] - state[j]
        rate = (state[3 * n + j] if k > 1 else 0.0) + params[g + k - 1] * e
        out[j] = z_hat[j] + params[g + k] * e - 0.5 * control_period * rate


@implement(disturbance_lag, GPIObserver)
def gpi_disturbance_lag(observer, z_hat, control_period, out):
    """c = (lam_k / lam_0) zk_hat - (T / 2) z1_hat: z_hat + dc/dt is (I-2a)'s disturbance
    with its innovation terms integrated. Eq. (17) gives zk_hat' = lam_0 e, so
    (lam_k / lam_0) zk_hat' = lam_k e, and z1_hat' is the rate (I-2a) takes half a period
    of; for k = 1, zk_hat is z1_hat. Exactly so in the discrete observer: each period adds
    T lam_0 e to zk_hat, so differences of c between samples are the innovation's mean
    over them, not its value at one sample."""
    n = z_hat.shape[0]
    params = observer.params
    k = int(params[0])
    state = observer.state
    for j in range(n):
        g = 1 + j * (k + 2)
        out[j] = params[g + k] / params[g] * state[(k + 1) * n + j] - 0.5 * control_period * z_hat[j]


@njit(cache=True, error_model="numpy", inline="always")
def _advance_joint(params, state, n, j, innovation, x2, f, control_period):
    """Eqs. (15)-(17) for joint j: one forward-Euler step of its k + 2 states.

    x2 = x2_hat_j and f = [H^-1 (tau - N)]_j at the start of the period.
    """
    k = int(params[0])
    g = 1 + j * (k + 2)  # params[g + i] = lam_i of joint j
    T = control_period
    z1 = state[2 * n + j]
    state[j] += T * (x2 + params[g + k + 1] * innovation)
    state[n + j] = x2 + T * (f + z1 + params[g + k] * innovation)
    for i in range(1, k):  # z_i, i = 1 .. k-1 (state index i + 1)
        state[(i + 1) * n + j] += T * (state[(i + 2) * n + j] + params[g + k - i] * innovation)
    state[(k + 1) * n + j] += T * params[g] * innovation


@implement(advance, GPIObserver,
           work=lambda c: 2 * c.n + work_of(rb.free_acceleration, c, c.robot))
def gpi_advance(observer, robot, kin, y, tau, p_model, control_period):
    """One forward-Euler step of eqs. (15)-(17) with the held torque tau and sample y."""
    inline_into_callers()
    n = rb.n_joints(robot, y)
    state = observer.state
    work = observer.work
    x2 = work[0:n]
    f = work[n:2 * n]
    for j in range(n):
        x2[j] = state[n + j]
    rb.free_acceleration(robot, kin, y, x2, tau, p_model, work[2 * n:], f)
    # each joint's update reads and writes only its own states, so the innovation
    # y_j - x1_hat_j is taken before anything of joint j moves
    for j in range(n):
        _advance_joint(observer.params, state, n, j, y[j] - state[j], x2[j], f[j],
                       control_period)
