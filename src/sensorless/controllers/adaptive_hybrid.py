"""Adaptive hybrid position/force controller of the paper, built on Slotine-Li (eqs. 28-32).

    e = q - q_des,  edot = qd_hat - qd_des,  dlam = lam_hat - lam_des,  dF = int dlam dt
    qd_r  = Q (qd_des - L e) + eta J_phi^T dF                                         (28)
    s     = Q (edot + L e) - eta J_phi^T dF                                           (29)
    qdd_r = Qdot (qd_des - L e) + Q (qdd_des - L edot) + eta (Jdot_phi^T dF + J_phi^T dlam)
    tau   = -K_d s + Y(q, qd_hat, qd_r, qdd_r) p_hat - J_phi^T (lam_des - mu dF)     (31)
    p_hat' = -Gamma^-1 Y^T(q, qd_hat, qd_r, qdd_r) s                                 (32)

qdd_r is the analytic time derivative of eq. (28) (spec §8), with Qdot and Jdot_phi
evaluated at the estimated velocity; Jdot_phi = J_phi_x Jdot + ndot^T J_v includes the
curvature term of a curved surface (`surfaces.constraint_rows`: ndot the normal's rate along
the tool point's estimated velocity J_v qd_hat; 0 on a line or plane). The controller uses only the sampled angles q, the
observer's qd_hat and lam_hat, and the references. p_hat and dF are discretised by
forward Euler at the control period, after tau has been computed from their current values.

For m constraints (`surfaces.n_constraints`: 1 but on a groove) J_phi is m x n, dlam
and dF are in R^m, P = J_phi^+ J_phi and Q = I - P (eq. 5): each J_phi^T term is a sum
over the m rows, and the projections solve with the m x m J_phi J_phi^T (for m = 1 the
paper's formulas, computed as before).

K_d is a symmetric positive-definite matrix: its diagonal (per-joint gains, the paper's
form) and, where it couples joints, its off-diagonal part (`gains.design` makes K_d a
multiple of H(q) at the start, the same rate in every direction of H). Omitted gains are
designed from the arm's model and the control period when the scenario is prepared
(`sensorless.gains`).

State layout: state[0:n_params] = p_hat, state[n_params:n_params + m] = dF (N s).
Parameter layout: K_d's diagonal (n), L (n), eta, mu, Gamma^-1 (n_params), K_d's
off-diagonal part (n x n row-major, zero diagonal; all zeros for a diagonal K_d).
"""

from __future__ import annotations

import dataclasses
import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit

from .. import validate
from ..errors import ConfigError
from ..borrow import matrix
from ..kinds import implement, inline_into_callers, register
from ..linalg import cholesky_in_place, cholesky_solve
from ..per_constraint import component
from ..robots import interface as rb
from ..surfaces import constraint_count, constraint_rows, n_constraints
from . import ControllerConfig, control

# What the compiled kernel reads (params and state as laid out above, and scratch); the
# "fixed-parameter" kind is this bundle with Gamma_inv = 0.
AdaptiveHybrid = namedtuple("AdaptiveHybrid", "params state work")


def work_size(n: int, n_params: int, task_dim: int = 3, pose_size: int = 3, m: int = 1) -> int:
    """Floats of scratch the kernel needs for n joints, n_params parameters, m constraints."""
    return 2 * task_dim * n + (10 + 2 * (m - 1)) * n + n * n_params + n_params + pose_size + (
        m * m + m if m > 1 else 0)


# spec §8: the paper's gains for its arm, the A465 (what `params()` uses for omitted gains
# when no arm is given; an arm's omitted gains are designed, `sensorless.gains`)
PAPER_K_D = (20.0, 10.0, 2.0)
PAPER_L = (20.0, 20.0, 20.0)
PAPER_GAMMA_INV = (0.5,) * 8 + (5.0,) * 4 + (1.0,) * 3


@register("controller", "adaptive-hybrid")
@dataclass(frozen=True)
class AdaptiveHybridGains(ControllerConfig):
    """The paper's controller, eqs. (28)-(32).

    K_d: N m s/rad, per joint (a list, the diagonal), one number for every joint, or a
    symmetric positive-definite n x n matrix (a list of rows); L: 1/s per joint (or one
    number); eta: rad/(N s^2) scale of the force integral in qd_r; mu: 1/s; Gamma_inv:
    adaptation rates per parameter (or one number; 0 = off). K_d, L and Gamma_inv left
    out (None) are designed from the arm's model at the start pose and the control period
    when the scenario is prepared (`sensorless.gains`; on the A465 they are spec §8's).
    """

    LABEL = "adaptive hybrid position/force (eqs. 28-32)"
    ADAPTS = True
    CONSTRAINTS = 2  # m its kernel is written for (any; 2 is the most a surface kind has)

    kind: str = "adaptive-hybrid"
    K_d: object = None
    L: object = None
    eta: float = 0.02
    mu: float = 10.0
    Gamma_inv: object = None

    def __post_init__(self):
        super().__post_init__()
        gain_field(self, "K_d", positive=True, matrix=True)
        gain_field(self, "L", positive=True)
        gain_field(self, "Gamma_inv", positive=False)
        validate.nonnegative(self, "eta", "mu")

    def build(self, robot, p_hat0, constraints=1):
        return build(self, robot, p_hat0, constraints)

    def validate(self, n, n_params):
        for name, size in (("K_d", n), ("L", n), ("Gamma_inv", n_params)):
            given = getattr(self, name)
            values = np.asarray(given, float)
            if name == "K_d" and values.ndim == 2:
                if values.shape != (n, n):
                    raise ConfigError("controller.K_d", _plain(given),
                                      f"expected {n} numbers, one number, or a {n} x {n} matrix")
                if not (np.all(np.isfinite(values)) and np.array_equal(values, values.T)
                        and np.linalg.eigvalsh(values)[0] > 0):
                    raise ConfigError("controller.K_d", _plain(given),
                                      "allowed: a symmetric positive-definite matrix")
                continue
            if values.shape != (size,):
                raise ConfigError(f"controller.{name}", _plain(given),
                                  f"expected {size} numbers (or one number for all)")
            positive = values >= 0 if name == "Gamma_inv" else values > 0
            if not np.all(np.isfinite(values) & positive):
                allowed = "non-negative (0 switches adaptation off)" if name == "Gamma_inv" else "positive"
                raise ConfigError(f"controller.{name}", _plain(given),
                                  f"allowed: finite {allowed} numbers (a positive-definite diagonal gain)")
        for name in ("eta", "mu"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ConfigError(f"controller.{name}", value, "allowed: a finite number >= 0")

    def params(self) -> np.ndarray:
        """The kernel's parameters (layout above). Omitted gains: the A465's (spec §8);
        one number: that value on every joint / parameter."""
        K_d = PAPER_K_D if self.K_d is None else self.K_d
        L = PAPER_L if self.L is None else self.L
        Gamma_inv = PAPER_GAMMA_INV if self.Gamma_inv is None else self.Gamma_inv
        K = np.asarray(K_d, float)
        n = K.shape[0] if K.ndim else np.asarray(L, float).size
        if K.ndim == 0:
            K = np.full(n, float(K))
        L = np.broadcast_to(np.asarray(L, float), (n,))
        diagonal = np.diagonal(K).copy() if K.ndim == 2 else K
        coupling = K - np.diag(diagonal) if K.ndim == 2 else np.zeros((n, n))
        Gamma_inv = np.atleast_1d(np.asarray(Gamma_inv, float))
        return np.concatenate([diagonal, L, [self.eta, self.mu], Gamma_inv,
                               coupling.ravel()]).astype(float)


def _plain(value):
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return value


def gain_field(obj, name, *, positive, matrix=False):
    """A gain field: None (designed), one number, a list of numbers, or (matrix) a list of
    equally long lists of numbers. Normalised to a float or (nested) tuples of floats."""
    value = getattr(obj, name)
    field = validate.path(obj, name)
    what = ("positive" if positive else "non-negative (0 switches adaptation off)")
    shape = "one number or a list of finite numbers" + (" or a matrix (a list of rows)" if matrix else "")
    if value is None:
        return
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, (list, tuple, np.ndarray))
                                                          for v in value) and matrix:
        rows = [list(v) for v in value]
        if len({len(r) for r in rows}) != 1 or len(rows) != len(rows[0]):
            raise ConfigError(field, _plain(value), "expected a square matrix (n lists of n numbers)")
        numbers = [x for r in rows for x in r]
    elif isinstance(value, (list, tuple)):
        rows, numbers = None, list(value)
    else:
        rows, numbers = None, [value]
    if not numbers or not all(validate._is_number(x) and math.isfinite(float(x)) for x in numbers):
        raise ConfigError(field, _plain(value), f"expected {shape}")
    floats = [float(x) for x in numbers]
    if not isinstance(value, (list, tuple)):
        if not (floats[0] > 0 if positive else floats[0] >= 0):
            raise ConfigError(field, value, f"allowed: a finite {what} number")
        validate._set(obj, name, floats[0])
        return
    if rows is None:
        if not all(x > 0 if positive else x >= 0 for x in floats):
            raise ConfigError(field, _plain(value), f"allowed: finite {what} numbers (a "
                                                    "positive-definite diagonal gain)")
        validate._set(obj, name, tuple(floats))
        return
    n = len(rows)
    validate._set(obj, name, tuple(tuple(floats[i * n:(i + 1) * n]) for i in range(n)))


def initial_state(p_hat0, constraints=1) -> np.ndarray:
    return np.concatenate([np.asarray(p_hat0, float), np.zeros(constraints)])


def build(config, robot, p_hat0, constraints=1) -> AdaptiveHybrid:
    """The controller's bundle from a ControllerConfig; p_hat(0) = p_hat0; dF(0) = 0 for
    each of the `constraints` (m). Gains left out are the paper's on the A465 (spec §8,
    as `gains.resolve` gives them); on another arm `simulate.prepare` designs them first."""
    from ..gains import is_paper_arm

    if is_paper_arm(robot) and any(getattr(config, f, 0) is None for f in ("K_d", "L", "Gamma_inv")):
        paper = {"K_d": PAPER_K_D, "L": PAPER_L, "Gamma_inv": PAPER_GAMMA_INV}
        config = dataclasses.replace(config, **{f: tuple(np.ravel(v)) for f, v in paper.items()
                                                if getattr(config, f) is None})
    config.validate(robot.n, len(robot.p_nominal))
    return AdaptiveHybrid(config.params(), initial_state(p_hat0, constraints),
                          np.zeros(work_size(robot.n, len(robot.p_nominal),
                                             *rb.task_sizes(robot), constraints)))


@njit(cache=True, error_model="numpy", inline="always")
def _dot(a, b, n):
    acc = 0.0
    for j in range(n):
        acc += a[j] * b[j]
    return acc


@njit(cache=True, error_model="numpy", inline="always")
def _tangent_projection(J_phi, norm2, x, out, n):
    """out = Q x = x - J_phi^T (J_phi x) / |J_phi|^2 (eq. 5, m = 1), without forming Q."""
    r = _dot(J_phi, x, n) / norm2
    for j in range(n):
        out[j] = x[j] - J_phi[j] * r


@njit(cache=True, error_model="numpy", inline="always")
def _normal_projection_rate(J_phi, J_phi_dot, norm2, x, out, n):
    """out = Pdot x for P = J_phi^T J_phi / |J_phi|^2 (Qdot x = -Pdot x)."""
    along = _dot(J_phi, x, n) / norm2
    rate = _dot(J_phi_dot, x, n) / norm2
    cross = _dot(J_phi, J_phi_dot, n) / norm2
    for j in range(n):
        out[j] = J_phi_dot[j] * along + J_phi[j] * (rate - 2.0 * cross * along)


@njit(cache=True, error_model="numpy")
def tangent_projection(J_phi, norm2, x):
    """Q x for 3-vectors (tuples), as `_tangent_projection`."""
    r = (J_phi[0] * x[0] + J_phi[1] * x[1] + J_phi[2] * x[2]) / norm2
    return x[0] - J_phi[0] * r, x[1] - J_phi[1] * r, x[2] - J_phi[2] * r


@njit(cache=True, error_model="numpy")
def normal_projection_rate(J_phi, J_phi_dot, norm2, x):
    """Pdot x for 3-vectors (tuples), as `_normal_projection_rate`."""
    along = (J_phi[0] * x[0] + J_phi[1] * x[1] + J_phi[2] * x[2]) / norm2
    rate = (J_phi_dot[0] * x[0] + J_phi_dot[1] * x[1] + J_phi_dot[2] * x[2]) / norm2
    cross = (J_phi[0] * J_phi_dot[0] + J_phi[1] * J_phi_dot[1] + J_phi[2] * J_phi_dot[2]) / norm2
    return (J_phi_dot[0] * along + J_phi[0] * (rate - 2.0 * cross * along),
            J_phi_dot[1] * along + J_phi[1] * (rate - 2.0 * cross * along),
            J_phi_dot[2] * along + J_phi[2] * (rate - 2.0 * cross * along))


@njit(cache=True, error_model="numpy", inline="always")
def _projection_rows(J_phi, G, x, out, n, m, c):
    """out = Q x = x - J_phi^T G^-1 J_phi x (eq. 5, m rows; G = chol(J_phi J_phi^T));
    c (m) receives G^-1 J_phi x. out may alias x."""
    for r in range(m):
        c[r] = _dot(J_phi[r * n:(r + 1) * n], x, n)
    cholesky_solve(G, c, c)
    for j in range(n):
        acc = x[j]
        for r in range(m):
            acc -= J_phi[r * n + j] * c[r]
        out[j] = acc


@njit(cache=True, error_model="numpy", inline="always")
def _projection_rate_rows(J_phi, J_phi_dot, G, x, out, n, m, c, d):
    """out = Pdot x for P = J_phi^T (J_phi J_phi^T)^-1 J_phi (m rows, G its Cholesky factor):
    Pdot x = Jd^T c + J^T (G^-1 (Jd x - (Jd J^T + J Jd^T) c)), c = G^-1 J x. c, d (m): scratch."""
    for r in range(m):
        c[r] = _dot(J_phi[r * n:(r + 1) * n], x, n)
    cholesky_solve(G, c, c)
    for r in range(m):
        acc = _dot(J_phi_dot[r * n:(r + 1) * n], x, n)
        for k in range(m):
            acc -= (_dot(J_phi_dot[r * n:(r + 1) * n], J_phi[k * n:(k + 1) * n], n)
                    + _dot(J_phi[r * n:(r + 1) * n], J_phi_dot[k * n:(k + 1) * n], n)) * c[k]
        d[r] = acc
    cholesky_solve(G, d, d)
    for j in range(n):
        acc = 0.0
        for r in range(m):
            acc += J_phi_dot[r * n + j] * c[r] + J_phi[r * n + j] * d[r]
        out[j] = acc


@njit(cache=True, error_model="numpy", inline="always")
def adaptive_hybrid_control(params, state, work, robot, surface, kin, y, qd_hat, lam_hat,
                            q_des, qd_des, qdd_des, lam_des, control_period, tau):
    """tau of eq. (31) into `tau`, then advance p_hat (eq. 32) and dF by one period.

    n joints, m = n_constraints(surface), n_params = len(state) - m parameters;
    kin = robots.interface.at(robot, y); lam_hat, lam_des per constraint (`per_constraint`).
    """
    n = rb.n_joints(robot, y)
    m = n_constraints(surface)
    n_p = state.shape[0] - m
    eta = params[2 * n]
    mu = params[2 * n + 1]
    G = 2 * n + 2  # params[G + c] = Gamma^-1 of parameter c
    td = rb.task_dim(robot, y)
    o = 0
    J = matrix(work[o:], td, n); o += td * n
    Jd = matrix(work[o:], td, n); o += td * n
    J_phi = work[o:o + m * n]; o += m * n  # row r at r n
    J_phi_dot = work[o:o + m * n]; o += m * n
    ref = work[o:o + n]; o += n
    u = work[o:o + n]; o += n
    du = work[o:o + n]; o += n
    v = work[o:o + n]; o += n
    w = work[o:o + n]; o += n
    qd_r = work[o:o + n]; o += n
    s = work[o:o + n]; o += n
    qdd_r = work[o:o + n]; o += n
    ps = rb.pose_size(robot, y)
    x = work[o:o + ps]; o += ps
    Y = matrix(work[o:], n, n_p); o += n * n_p
    grad = work[o:o + n_p]; o += n_p
    rb.jacobian(robot, kin, y, J)
    rb.jacobian_dot(robot, kin, y, qd_hat, Jd)
    rb.tool_pose(robot, kin, y, x)
    # J_phi = J_phi_x J[0:3], eq. (24); its rate along qd_hat, with the curvature term
    # ndot^T J[0:3] on a curved surface
    constraint_rows(surface, x, J, Jd, qd_hat, J_phi, J_phi_dot)
    for j in range(n):  # e = y - q_des, edot = qd_hat - qd_des
        e = y[j] - q_des[j]
        edot = qd_hat[j] - qd_des[j]
        L = params[n + j]
        ref[j] = qd_des[j] - L * e
        v[j] = edot + L * e
        w[j] = qdd_des[j] - L * edot
    if m == 1:  # the paper's m = 1 formulas
        norm2 = _dot(J_phi, J_phi, n)
        _tangent_projection(J_phi, norm2, ref, u, n)  # Q (qd_des - L e)
        _normal_projection_rate(J_phi, J_phi_dot, norm2, ref, du, n)  # -Qdot (qd_des - L e)
        _tangent_projection(J_phi, norm2, v, v, n)  # Q (edot + L e)
        _tangent_projection(J_phi, norm2, w, w, n)  # Q (qdd_des - L edot)
    else:
        Gram = matrix(work[o:], m, m); o += m * m
        c = work[o:o + m]; o += m
        d = u[0:m]  # free until u is written below
        for r in range(m):
            for k in range(m):
                Gram[r, k] = _dot(J_phi[r * n:(r + 1) * n], J_phi[k * n:(k + 1) * n], n)
        cholesky_in_place(Gram)
        _projection_rate_rows(J_phi, J_phi_dot, Gram, ref, du, n, m, c, d)
        _projection_rows(J_phi, Gram, ref, u, n, m, c)
        _projection_rows(J_phi, Gram, v, v, n, m, c)
        _projection_rows(J_phi, Gram, w, w, n, m, c)
    for j in range(n):
        qd_r[j] = u[j]
        s[j] = v[j]
        qdd_r[j] = w[j] - du[j]
    for r in range(m):  # the force terms, row by row (eqs. 28, 29 and qdd_r)
        dF = state[n_p + r]
        dlam = component(lam_hat, r) - component(lam_des, r)
        for j in range(n):
            qd_r[j] += eta * J_phi[r * n + j] * dF  # (28)
            s[j] -= eta * J_phi[r * n + j] * dF  # (29)
            qdd_r[j] += eta * (J_phi_dot[r * n + j] * dF + J_phi[r * n + j] * dlam)
    for i in range(n):  # (31): -K_d s, its diagonal first (the paper's per-joint form)
        tau[i] = -params[i] * s[i]
    K_off = G + n_p  # K_d's off-diagonal part, row-major (zeros for a diagonal K_d)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += params[K_off + i * n + j] * s[j]
        tau[i] -= acc
    for r in range(m):
        force = component(lam_des, r) - mu * state[n_p + r]
        for i in range(n):
            tau[i] -= J_phi[r * n + i] * force
    # (31): tau += Y p_hat; (32): grad = Y^T s (p_hat = state[0:n_p])
    rb.regressor_products(robot, kin, y, qd_hat, qd_r, qdd_r, state, s, Y, tau, grad)
    T = control_period
    for c_ in range(n_p):
        state[c_] -= T * params[G + c_] * grad[c_]
    for r in range(m):
        state[n_p + r] += T * (component(lam_hat, r) - component(lam_des, r))


@njit(cache=True)
def constraint_rates(robot, surface, q, qd):
    """(J_phi, Jdot_phi) at q along qd, each (m, n), as the controller computes them (its
    Jacobian, Jdot and `surfaces.constraint_rows`): a Python entry point for tests and tools."""
    n = q.shape[0]
    m = n_constraints(surface)
    kin = rb.at(robot, q)
    td = rb.task_dim(robot, q)
    J = np.zeros((td, n))
    Jd = np.zeros((td, n))
    x = np.zeros(rb.pose_size(robot, q))
    J_phi = np.zeros(m * n)
    J_phi_dot = np.zeros(m * n)
    rb.jacobian(robot, kin, q, J)
    rb.jacobian_dot(robot, kin, q, qd, Jd)
    rb.tool_pose(robot, kin, q, x)
    constraint_rows(surface, x, J, Jd, qd, J_phi, J_phi_dot)
    return J_phi.reshape((m, n)), J_phi_dot.reshape((m, n))


@implement(control, AdaptiveHybrid, work=lambda c: work_size(
    c.n, c.n_params, c.task_dim, c.pose_size, constraint_count(c.surface)))
def _control(controller, robot, surface, kin, y, qd_hat, lam_hat, z_hat, q_des, qd_des,
             qdd_des, lam_des, control_period, tau):
    inline_into_callers()
    adaptive_hybrid_control(controller.params, controller.state, controller.work, robot,
                            surface, kin, y, qd_hat, lam_hat, q_des, qd_des, qdd_des,
                            lam_des, control_period, tau)


AdaptiveHybridConfig = AdaptiveHybridGains
