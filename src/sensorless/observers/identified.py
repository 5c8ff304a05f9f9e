"""`observer.model = "identified"`: any observer whose z_hat is H_m^-1 times its lumped
disturbance torque (gpi, momentum), wrapped with the online identification of the model
error and joint friction from the directions the contact cannot push.

Not a kind of its own: `wrap(config, inner, robot, control_period, p_model)` returns an
`IdentifiedObserver` bundle holding the observer kind's bundle (`inner`), and the generic
`estimate` / `advance` below call the inner kind's kernels first, so the loop compiles the
combination like any other bundle (it never branches on the model). Equations: (I-n) of
docs/identification.md, (n) the paper's.

The drive columns (I-14) are the torques of a per-joint armature a_j qdd_j (an inertia
column, in H_Y qdd_f) and viscous damping d_j qd_hat_j, for arms whose model leaves out
what their drives add (`armature`, `damping`: "auto" = unless the robot model's own
parameters include the drives, `drives_in_model`, as the A465's do).

Every M control periods (an update instant t_k), `estimate` samples into the scratch
    w      = H_m(y) z_I                                       disturbance torque      (I-2)
             z_I, by `disturbance_data`: "applied" (I-2a), `injected_disturbance` of the
             inner observer (for GPI the disturbance eq. 16 applies, without z1_hat's lag;
             for momentum its z_hat); "lag-corrected" (I-2b), z_hat + (c - c_prev) / (M T),
             c = `disturbance_lag` of the inner observer at this and the last update (GPI:
             the same terms with the innovation averaged over the M periods); the first
             update instant only records c. A kind without its own `disturbance_lag`
             (momentum) runs as "applied": both data are its z_hat
    Phi    = [Y(y, qd_hat, qd_hat, qdd_f) | diag tanh(qd_hat / v_c)]   regressor      (I-3)
             (| J_t^T |lam_hat| tanh(v_t / v_ts) if surface_friction: (I-11))
    qdd_f  = a (qd_hat - F[qd_hat])       filtered derivative of the velocity estimate (I-5)
and updates, with Phi_f = F[Q Phi(y, qd_hat, 0)] + Q H_Y(y) qdd_f, w_f = F[Q w],
    R <- rho R + (1 - rho) R0 + gamma Phi_f^T Phi_f,  b <- rho b - gamma Phi_f^T w_f,
    theta = R^-1 b, gamma = M T / T_e (the information of M periods)                  (I-6)
    d = the run's force recovery of the torque Phi theta (force_recovery's bundle of
        observer.force_recovery: eq. 25, least squares or h-weighted)                  (I-7)
(gamma times (I-12) if static_weighting) and advances the filters F = a / (s + a) over
the M periods (forward Euler, step M T). lam_hat = (the observer's own lam_hat) + d, i.e.
the recovery of w + Phi theta (I-7) with the correction held for the M periods after the
update (so that the per-step cost is the observer's). A joint slower than the friction
gate (default 3 v_c) does not update its Coulomb column: there the sign of its friction is
not defined by qd_hat (docs §5).
Q = I - J_phi^T J_phi / |J_phi|^2 (eq. 5) is applied before filtering (§2.4 of the doc).

The update runs in `estimate` (it has the surface the recovery needs) after the inner
observer's estimate; `advance` only counts the periods. Nothing here reads the plant:
only y, the observer's own qd_hat, z_hat and lam_hat, and its model p_model.

Layouts (n joints, n_p model parameters, n_s = 1 with surface_friction else 0, n_a and
n_d = n with the drive columns armature / damping else 0, n_theta = n_p + n + n_s + n_a +
n_d; theta = (Delta_p, f_c, [mu], [armature], [damping])):
params = (T, a, rho, M, v_c, start step, coulomb 0/1, n_p, friction gate, n_s, v_ts,
          tangential gate, sigma_e^2, static weighting 0/1, M T / T_e,
          lag-corrected 0/1, armature 0/1, damping 0/1, hidden weighting 0/1), then R0
          (n_theta)
ident  = (k, started, correction d, v_t, |lam_hat|, |J_t|^2, c_prev recorded), theta (n_theta),
         theta applied (n_theta), b (n_theta), qd_f (n), w_f (n), c_prev (n),
         R (n_theta^2), Phi_f (n n_theta)
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, types
from numba.extending import overload

from .. import force_recovery as recoveries
from ..borrow import matrix
from ..errors import ConfigError
from ..kinds import implement, implementation
from ..linalg import cholesky_in_place, cholesky_solve
from ..robots import interface as rb
from ..surfaces import constraint_rows, n_constraints, normal
from . import advance, disturbance_lag, estimate, injected_disturbance

# `state` is the inner observer's state (the same array), so that resetting an observer's
# state (realtime) re-initialises its estimates and keeps the identified model.
# `recovery` is a bundle of sensorless.force_recovery (observer.force_recovery): numba picks
# its kernel when it compiles the loop, as for the observer kinds themselves.
IdentifiedObserver = namedtuple("IdentifiedObserver", "inner state params ident work recovery")

(P_T, P_A, P_RHO, P_M, P_VC, P_START, P_COULOMB, P_NP, P_GATE, P_NS, P_VT, P_TGATE,
 P_SE2, P_STATIC, P_DW, P_LAG, P_ARM, P_DAMP, P_HIDDEN) = range(19)
P_HEAD = 19
I_K, I_STARTED, I_DLAM, I_VT, I_LAM, I_JT2, I_PRIMED = range(7)
I_HEAD = 7


def ident_size(n, n_p, n_s=0, m=1):
    """Floats of `ident` (n_s: the columns beyond Delta_p and f_c); for m > 1 constraints
    the m corrections d follow its layout."""
    nth = n_p + n + n_s
    return _ident_layout(n, nth)[-1] + n * nth + (m if m > 1 else 0)


@njit(cache=True, inline="always")
def _ident_layout(n, nth):
    """Offsets in `ident` of th, th_applied, b, qd_f, w_f, c_prev (vectors), R (nth x nth)
    and Pf (n x nth, the last)."""
    th = I_HEAD
    th_applied = th + nth
    b = th_applied + nth
    qd_f = b + nth
    w_f = qd_f + n
    c_prev = w_f + n
    R = c_prev + n
    return th, th_applied, b, qd_f, w_f, c_prev, R, R + nth * nth


def work_size(n, n_p, n_s=0, task_dim=3, pose_size=3, m=1):
    """Floats of scratch: the rows J_phi (m n) and their rates (m n); for m > 1 the Cholesky
    factor of J_phi J_phi^T and m more (`_work_views`)."""
    nth = n_p + n + n_s
    return (2 * n * n_p + 3 * n * nth + nth * nth + n * n + task_dim * n + 7 * n + pose_size
            + nth + m * n + (m - 1) * n + (m * m + m if m > 1 else 0))


def wrap(config, inner, robot, control_period, p_model, force_recovery="eq25", *,
         constraints=1) -> IdentifiedObserver:
    """The bundle of `inner` (an observer kind's) with the estimator of `config`
    (an IdentificationConfig) on the observer's model p_model; the correction of (I-7) goes
    through the observer's own force recovery (`observer.force_recovery`: "eq25",
    "least-squares" or "h-weighted"); `constraints`: m of the surface."""
    task_dim, pose_size = rb.task_sizes(robot)
    m = int(constraints)
    if config.surface_friction and (task_dim != 3 or m != 1):
        # (I-11)'s column is the planar tangent (n_y, -n_x), as the builtin plant's friction
        raise ConfigError("observer.identification.surface_friction", True,
                          f"allowed: false on a spatial arm (robot '{robot.name}'): the "
                          "surface-friction column is written for planar arms")
    n, n_p = robot.n, len(robot.p_nominal)
    n_s = 1 if config.surface_friction else 0
    armature, damping = config.drive_columns(robot)
    n_x = n_s + (n if armature else 0) + (n if damping else 0)  # beyond Delta_p and f_c
    rho = config.forgetting(control_period)
    R0 = config.prior_information(p_model, n, armature, damping)
    start = int(math.ceil(config.start / control_period - 1e-9))
    # (I-2b) for a kind with a lag model of its own; without one (momentum: c = 0) both
    # data are its z_hat, and the priming update of (I-2b) would only delay the fit
    lag_corrected = (config.disturbance_data == "lag-corrected"
                     and implementation(disturbance_lag, type(inner)) is not None)
    params = np.concatenate([[control_period, config.filter_rate, rho, float(config.update_every),
                              config.coulomb_speed, float(start), 1.0 if config.coulomb else 0.0,
                              float(n_p), config.friction_gate, float(n_s), config.surface_speed,
                              3.0 * config.surface_speed if config.friction_gate > 0 else 0.0,
                              config.residual_level ** 2,
                              1.0 if config.static_weighting else 0.0,
                              config.update_weight(control_period),
                              1.0 if lag_corrected else 0.0, 1.0 if armature else 0.0,
                              1.0 if damping else 0.0,
                              1.0 if config.weights_hidden(robot, m) else 0.0], R0])
    ident = np.zeros(ident_size(n, n_p, n_x, m))
    nth = n_p + n + n_x
    R = _ident_layout(n, nth)[6]
    ident[R:R + nth * nth:nth + 1] = R0  # the diagonal of R
    return IdentifiedObserver(inner, inner.state, params, ident,
                              np.zeros(work_size(n, n_p, n_x, task_dim, pose_size, m)),
                              recoveries.build(force_recovery, n, *rb.task_sizes(robot)))


def theta(observer: IdentifiedObserver) -> np.ndarray:
    """theta = (Delta_p, f_c[, mu][, armature][, damping]) as identified so far (a copy)."""
    params = observer.params
    nth = len(params) - P_HEAD
    drives = int(params[P_ARM] > 0.0) + int(params[P_DAMP] > 0.0)
    n = (nth - int(params[P_NP]) - int(params[P_NS])) // (1 + drives)
    th = _ident_layout(n, nth)[0]
    return observer.ident[th:th + nth].copy()


# The matrix views of ident and work are made by pointer arithmetic (`borrow.matrix`:
# borrowed, no reference count), as the other kernels' are, not by numba's reshape (a call
# per view); both arrays are the observer's, alive for the whole run.
@njit(cache=True, error_model="numpy")
def _ident_views(ident, n, nth):
    o_th, o_applied, o_b, o_qd, o_w, o_c, o_R, o_Pf = _ident_layout(n, nth)
    return (ident[o_th:o_th + nth], ident[o_applied:o_applied + nth], ident[o_b:o_b + nth],
            ident[o_qd:o_qd + n], ident[o_w:o_w + n], ident[o_c:o_c + n],
            matrix(ident[o_Pf:], n, nth), matrix(ident[o_R:], nth, nth))


@njit(cache=True, error_model="numpy")
def _work_views(work, n, n_p, nth, td, ps, m):
    o = 0
    Y = matrix(work[o:], n, n_p); o += n * n_p
    Y0 = matrix(work[o:], n, n_p); o += n * n_p
    rows0 = matrix(work[o:], n, nth); o += n * nth
    rowsH = matrix(work[o:], n, nth); o += n * nth
    QP = matrix(work[o:], n, nth); o += n * nth
    L = matrix(work[o:], nth, nth); o += nth * nth
    H = matrix(work[o:], n, n); o += n * n
    J = matrix(work[o:], td, n); o += td * n
    J_phi = work[o:o + m * n]; o += m * n  # row r at r n
    w = work[o:o + n]; o += n
    qdd_f = work[o:o + n]; o += n
    qw = work[o:o + n]; o += n
    qd_copy = work[o:o + n]; o += n
    zero = work[o:o + n]; o += n
    lag = work[o:o + n]; o += n
    x = work[o:o + ps]; o += ps
    col = work[o:o + nth]; o += nth
    J_phi_dot = work[o:o + m * n]; o += m * n  # the rows' rates (not used)
    # m > 1 only (else empty): chol(J_phi J_phi^T), m scratch
    big = m if m > 1 else 0
    G = matrix(work[o:], big, big); o += big * big
    c = work[o:o + big]
    return (Y, Y0, rows0, rowsH, QP, L, H, J, J_phi, w, qdd_f, qw, qd_copy, zero, lag, x, col,
            J_phi_dot, G, c)


@njit(cache=True, error_model="numpy")
def _project(J_phi, rows, out):
    """out = Q rows, Q = I - J_phi^T J_phi / |J_phi|^2 (eq. 5), column by column."""
    n = J_phi.shape[0]
    norm2 = 0.0
    for j in range(n):
        norm2 += J_phi[j] * J_phi[j]
    for c in range(rows.shape[1]):
        r = 0.0
        for i in range(n):
            r += J_phi[i] * rows[i, c]
        r /= norm2
        for i in range(n):
            out[i, c] = rows[i, c] - J_phi[i] * r


@njit(cache=True, error_model="numpy")
def _project_vector(J_phi, v, out):
    n = J_phi.shape[0]
    norm2 = 0.0
    r = 0.0
    for j in range(n):
        norm2 += J_phi[j] * J_phi[j]
        r += J_phi[j] * v[j]
    r /= norm2
    for i in range(n):
        out[i] = v[i] - J_phi[i] * r


@njit(cache=True, error_model="numpy")
def _project_rows(J_phi, G, c, rows, out, m):
    """out = Q rows for m constraints, Q = I - J_phi^T (J_phi J_phi^T)^-1 J_phi (eq. 5;
    G = chol(J_phi J_phi^T), c: m scratch); for m = 1 `_project`."""
    if m == 1:
        _project(J_phi, rows, out)
        return
    n = rows.shape[0]
    for col in range(rows.shape[1]):
        for r in range(m):
            acc = 0.0
            for i in range(n):
                acc += J_phi[r * n + i] * rows[i, col]
            c[r] = acc
        cholesky_solve(G, c, c)
        for i in range(n):
            acc = rows[i, col]
            for r in range(m):
                acc -= J_phi[r * n + i] * c[r]
            out[i, col] = acc


@njit(cache=True, error_model="numpy")
def _project_vector_rows(J_phi, G, c, v, out, m):
    """out = Q v for m constraints (as `_project_rows`); for m = 1 `_project_vector`."""
    if m == 1:
        _project_vector(J_phi, v, out)
        return
    n = v.shape[0]
    for r in range(m):
        acc = 0.0
        for i in range(n):
            acc += J_phi[r * n + i] * v[i]
        c[r] = acc
    cholesky_solve(G, c, c)
    for i in range(n):
        acc = v[i]
        for r in range(m):
            acc -= J_phi[r * n + i] * c[r]
        out[i] = acc


def _plus(lam_hat, ident, o):
    """lam_hat + d, d the correction held in ident[o:o + m] (per constraint)."""


def _put(ident, o, d):
    """ident[o:o + m] = d (a per-constraint value)."""


@overload(_plus, inline="always", jit_options={"cache": True, "error_model": "numpy"})
def _plus_impl(lam_hat, ident, o):
    if isinstance(lam_hat, types.Float):
        return lambda lam_hat, ident, o: lam_hat + ident[o]
    if isinstance(lam_hat, types.UniTuple):
        return _PLUS.get(lam_hat.count)
    return None


# written out per m (numba caches only functions defined in a file)
_PLUS = {2: lambda lam_hat, ident, o: (lam_hat[0] + ident[o], lam_hat[1] + ident[o + 1]),
         3: lambda lam_hat, ident, o: (lam_hat[0] + ident[o], lam_hat[1] + ident[o + 1],
                                       lam_hat[2] + ident[o + 2])}


@overload(_put, inline="always", jit_options={"cache": True, "error_model": "numpy"})
def _put_impl(ident, o, d):
    if isinstance(d, types.Float):
        def impl(ident, o, d):
            ident[o] = d
        return impl
    if isinstance(d, types.UniTuple):
        def impl(ident, o, d):
            for r in range(len(d)):
                ident[o + r] = d[r]
        return impl
    return None


@njit(cache=True, inline="always")
def _correction_offset(n, nth, m):
    """Where the held correction d is: ident[I_DLAM] for m = 1, after the layout for m > 1."""
    return I_DLAM if m == 1 else _ident_layout(n, nth)[-1] + n * nth


@njit(cache=True, error_model="numpy")
def _recover_torque(observer, robot, surface, kin, y, p_model, H, v, z):
    """The run's force recovery (force_recovery.from_torque of observer.force_recovery's
    bundle) of the joint torque v, with z = H^-1 v; H (the model inertia at y) is factored
    in place."""
    cholesky_in_place(H)
    cholesky_solve(H, v, z)
    return recoveries.from_torque(observer.recovery, robot, surface, kin, y, p_model, v, z)


@njit(cache=True)
def recover_torque(observer, robot, surface, q, p, v):
    """`_recover_torque` at q on the model p: a Python entry point for tests (lam_hat of a
    disturbance torque v as the correction of (I-7) computes it)."""
    n = q.shape[0]
    kin = rb.at(robot, q)
    H = np.zeros((n, n))
    rb.inertia(robot, kin, q, p, H)
    return _recover_torque(observer, robot, surface, kin, q, p, H, v.copy(), np.zeros(n))


@implement(estimate, IdentifiedObserver)
def _identified_estimate(observer, robot, surface, kin, y, p_model, qd_hat, z_hat):
    ident = observer.ident
    # (I-7): the correction of the last update, held
    params = observer.params
    nth = len(params) - P_HEAD
    lam_hat = _plus(estimate(observer.inner, robot, surface, kin, y, p_model, qd_hat, z_hat),
                    ident, _correction_offset(y.shape[0], nth, n_constraints(surface)))
    k = ident[I_K]
    if k >= params[P_START] and int(k - params[P_START]) % int(params[P_M]) == 0:
        if params[P_LAG] > 0.0 and ident[I_PRIMED] == 0.0:
            _prime(observer, z_hat)  # (I-2b): the first update only records c
        else:
            _sample(observer, robot, surface, kin, y, p_model, qd_hat, z_hat, lam_hat)
            _learn(observer, robot, surface, kin, y, p_model)
    return lam_hat


@njit(cache=True, error_model="numpy")
def _prime(observer, z_hat):
    """(I-2b): c at the first update instant, so that every update's data has the interval
    behind it; the fit starts at the next (M periods later)."""
    params = observer.params
    n = z_hat.shape[0]
    nth = len(params) - P_HEAD
    c_prev = _ident_views(observer.ident, n, nth)[5]
    disturbance_lag(observer.inner, z_hat, params[P_T], c_prev)
    observer.ident[I_PRIMED] = 1.0


def _surface_friction_rows(observer, surface, x, J, qd_hat, lam_hat, rows0, rowsH, qw):
    """(I-11)'s column J_t^T |lam_hat| tanh(v_t / v_ts) into rows0 (planar, m = 1 only:
    refused elsewhere by `wrap`; for m > 1, a tuple lam_hat, nothing to compile)."""


@overload(_surface_friction_rows, jit_options={"cache": True, "error_model": "numpy"})
def _surface_friction_rows_impl(observer, surface, x, J, qd_hat, lam_hat, rows0, rowsH, qw):
    if isinstance(lam_hat, types.UniTuple):
        return lambda observer, surface, x, J, qd_hat, lam_hat, rows0, rowsH, qw: None
    return _surface_friction_rows_m1


def _surface_friction_rows_m1(observer, surface, x, J, qd_hat, lam_hat, rows0, rowsH, qw):
    params = observer.params
    n = qd_hat.shape[0]
    n_p = int(params[P_NP])
    n_x, n_y, _ = normal(surface, x)
    v_t = 0.0
    for j in range(n):
        qw[j] = n_y * J[0, j] - n_x * J[1, j]  # J_t, tangent (n_y, -n_x) as the plant's
        v_t += qw[j] * qd_hat[j]
    slip = abs(lam_hat) * math.tanh(v_t / params[P_VT])
    observer.ident[I_VT] = v_t
    observer.ident[I_LAM] = abs(lam_hat)
    jt2 = 0.0
    for j in range(n):
        jt2 += qw[j] * qw[j]
    observer.ident[I_JT2] = jt2
    for i in range(n):
        rows0[i, n_p + n] = qw[i] * slip
        rowsH[i, n_p + n] = 0.0


@njit(cache=True, error_model="numpy")
def _sample(observer, robot, surface, kin, y, p_model, qd_hat, z_hat, lam_hat):
    """At an update instant: w (I-2), the regressor rows (I-3) at (y, qd_hat, qdd_f), their
    projections by Q (I-4), into the scratch."""
    n = y.shape[0]
    params = observer.params
    n_p = int(params[P_NP])
    nth = len(params) - P_HEAD
    th, th_applied, b, qd_f, w_f, c_prev, Pf, R = _ident_views(observer.ident, n, nth)
    (Y, Y0, rows0, rowsH, QP, L, H, J, J_phi, w, qdd_f, qw, qd_copy, zero, lag, x,
     col, J_phi_dot, G, cm) = _work_views(observer.work, n, n_p, nth, rb.task_dim(robot, y),
                                          rb.pose_size(robot, y), n_constraints(surface))
    rb.inertia(robot, kin, y, p_model, H)
    # the lag of z1_hat behind H_m^-1 J_phi^T lam would leak the contact into Q w (§3.1):
    # removed by what eq. (16) applies at t_k (I-2a), or by the same with its innovation
    # terms averaged over the M periods since the last update (I-2b): z_hat plus the
    # difference quotient of the observer's c (`disturbance_lag`), which sensor noise at
    # one sample does not reach (c_prev: `_prime` or the last update)
    started = observer.ident[I_STARTED] > 0.0
    if params[P_LAG] > 0.0:
        disturbance_lag(observer.inner, z_hat, params[P_T], lag)
        span = params[P_M] * params[P_T]
        for j in range(n):
            qw[j] = z_hat[j] + (lag[j] - c_prev[j]) / span
    else:
        injected_disturbance(observer.inner, y, z_hat, params[P_T], qw)
    for i in range(n):  # (I-2)
        acc = 0.0
        for j in range(n):
            acc += H[i, j] * qw[j]
        w[i] = acc
        qd_copy[i] = qd_hat[i]
    rb.jacobian(robot, kin, y, J)
    rb.tool_pose(robot, kin, y, x)
    m = n_constraints(surface)
    # the m rows of J_phi (their rates, along a zero velocity, are not used)
    constraint_rows(surface, x, J, J, zero, J_phi, J_phi_dot)
    if m > 1:  # the Cholesky factor of J_phi J_phi^T for the projections
        for r in range(m):
            for s_ in range(m):
                acc = 0.0
                for j in range(n):
                    acc += J_phi[r * n + j] * J_phi[s_ * n + j]
                G[r, s_] = acc
        cholesky_in_place(G)
    a = params[P_A]
    for j in range(n):  # (I-5): no acceleration estimate, the filtered derivative of qd_hat
        qdd_f[j] = a * (qd_hat[j] - qd_f[j]) if started else 0.0
    rb.regressor(robot, kin, y, qd_hat, qd_hat, zero, Y0)  # Phi(y, qd_hat, 0)
    rb.regressor(robot, kin, y, qd_hat, qd_hat, qdd_f, Y)  # Phi(y, qd_hat, qdd_f)
    v_c = params[P_VC]
    coulomb = params[P_COULOMB] > 0.0
    for i in range(n):
        for c in range(n_p):
            rows0[i, c] = Y0[i, c]
            rowsH[i, c] = Y[i, c] - Y0[i, c]  # the inertia part H_Y(y) qdd_f
        for j in range(n):
            rows0[i, n_p + j] = math.tanh(qd_hat[j] / v_c) if (coulomb and i == j) else 0.0
            rowsH[i, n_p + j] = 0.0
    if params[P_NS] > 0.0:  # (I-11): surface Coulomb friction, J_t^T |lam_hat| tanh(v_t / v_ts)
        _surface_friction_rows(observer, surface, x, J, qd_hat, lam_hat, rows0, rowsH, qw)
    o = n_p + n + int(params[P_NS])
    if params[P_ARM] > 0.0:  # (I-14): armature torque a_j qdd_j, an inertia column
        for i in range(n):
            for j in range(n):
                rows0[i, o + j] = 0.0
                rowsH[i, o + j] = qdd_f[j] if i == j else 0.0
        o += n
    if params[P_DAMP] > 0.0:  # (I-14): viscous damping torque d_j qd_j
        for i in range(n):
            for j in range(n):
                rows0[i, o + j] = qd_hat[j] if i == j else 0.0
                rowsH[i, o + j] = 0.0


@njit(cache=True, error_model="numpy")
def _learn(observer, robot, surface, kin, y, p_model):
    """At an update instant, after `_sample`: (I-6), the correction of (I-7) for the next M
    periods, and the filters of (I-5) over those M periods (forward Euler, step M T)."""
    n = y.shape[0]
    params = observer.params
    ident = observer.ident
    n_p = int(params[P_NP])
    nth = len(params) - P_HEAD
    th, th_applied, b, qd_f, w_f, c_prev, Pf, R = _ident_views(ident, n, nth)
    (Y, Y0, rows0, rowsH, QP, L, H, J, J_phi, w, qdd_f, qw, qd_copy, zero, lag, x,
     col, J_phi_dot, G, cm) = _work_views(observer.work, n, n_p, nth, rb.task_dim(robot, y),
                                          rb.pose_size(robot, y), n_constraints(surface))
    m = n_constraints(surface)
    if ident[I_STARTED] == 0.0:  # the filters start on the current values
        ident[I_STARTED] = 1.0
        for j in range(n):
            qd_f[j] = qd_copy[j]
        _project_vector_rows(J_phi, G, cm, w, w_f, m)
        _project_rows(J_phi, G, cm, rows0, Pf, m)
    rho = params[P_RHO]
    R0 = params[P_HEAD:P_HEAD + nth]
    _project_rows(J_phi, G, cm, rowsH, QP, m)  # Phi_f = F[Q Phi] + Q H_Y qdd_f
    for i in range(n):
        for c in range(nth):
            QP[i, c] += Pf[i, c]
    gate = params[P_GATE]
    if gate > 0.0:  # a joint near rest: its Coulomb column is not its friction (§5)
        for j in range(n):
            if abs(qd_copy[j]) < gate:
                for i in range(n):
                    QP[i, n_p + j] = 0.0
        if params[P_NS] > 0.0 and abs(ident[I_VT]) < params[P_TGATE]:  # the tool near rest
            for i in range(n):
                QP[i, n_p + n] = 0.0
    gamma = params[P_DW]  # M T / T_e: the information of M periods (I-6)
    if params[P_STATIC] > 0.0:
        # (I-12): near rest the friction holds the arm with any torque its levels allow,
        # a term of no regressor: its variance s^2 (from the identified levels) lowers the
        # weight of the update to sigma_e^2 / (sigma_e^2 + s^2)
        v_c = params[P_VC]
        s2 = 0.0
        for j in range(n):
            s_j = max(th[n_p + j], 0.0) * (1.0 - abs(math.tanh(qd_copy[j] / v_c)))
            s2 += s_j * s_j
        if params[P_NS] > 0.0:
            s_t = (max(th[n_p + n], 0.0) * ident[I_LAM]
                   * (1.0 - abs(math.tanh(ident[I_VT] / params[P_VT]))))
            s2 += s_t * s_t * ident[I_JT2]
        gamma *= params[P_SE2] / (params[P_SE2] + s2)
    for r in range(nth):
        acc = 0.0
        for i in range(n):
            acc += QP[i, r] * w_f[i]
        b[r] = rho * b[r] - gamma * acc
        for s_i in range(r + 1):
            acc = 0.0
            for i in range(n):
                acc += QP[i, r] * QP[i, s_i]
            R[r, s_i] = rho * R[r, s_i] + gamma * acc
        R[r, r] += (1.0 - rho) * R0[r]
    for r in range(nth):
        for s_i in range(r + 1):
            L[r, s_i] = R[r, s_i]
    factored = cholesky_in_place(L)
    if factored:
        cholesky_solve(L, b, th)
    # (I-7): d = the recovery of Phi(y, qd_hat, qdd_f) theta, held until the next update
    for i in range(n):
        acc = 0.0
        for c in range(nth):
            acc += (rows0[i, c] + rowsH[i, c]) * th[c]
        qw[i] = acc
    if params[P_HIDDEN] > 0.0 and factored and m == 1:
        _weigh_hidden(params, rows0, rowsH, J_phi, L, col, qw, nth)
    d = _recover_torque(observer, robot, surface, kin, y, p_model, H, qw, col[0:n])
    _put(ident, _correction_offset(n, nth, m), d)
    step = params[P_M] * params[P_T] * params[P_A]
    _project_vector_rows(J_phi, G, cm, w, qw, m)
    _project_rows(J_phi, G, cm, rows0, QP, m)
    for j in range(n):
        qd_f[j] += step * (qd_copy[j] - qd_f[j])
        w_f[j] += step * (qw[j] - w_f[j])
        c_prev[j] = lag[j]
    for i in range(n):
        for c in range(nth):
            Pf[i, c] += step * (QP[i, c] - Pf[i, c])


@njit(cache=True, error_model="numpy")
def _weigh_hidden(params, rows0, rowsH, J_phi, L, a, u, nth):
    """(I-15): the correction torque u = Phi theta with its hidden part, the component
    along J_phi^T that Q removes from this pose's data (the one that biases lam_hat), kept
    in the share of its variance the data explain: u <- u - (1 - s) h J_phi / |J_phi|,
    h = a . theta, a = Phi^T J_phi / |J_phi|, s = (1 - a^T R^-1 a / a^T R0^-1 a) (0: the
    prior alone; 1: determined by the data) times max(0, 1 - sigma_e^2 a^T R^-1 a / h^2)
    (h against its posterior variance: positive-part James-Stein). L = chol(R); a: nth
    scratch (overwritten)."""
    n = J_phi.shape[0]
    R0 = params[P_HEAD:P_HEAD + nth]
    norm = 0.0
    for i in range(n):
        norm += J_phi[i] * J_phi[i]
    norm = math.sqrt(norm)
    if not norm > 0.0:
        return
    h = 0.0
    for i in range(n):
        h += J_phi[i] * u[i]
    h /= norm
    prior = 0.0
    for c in range(nth):
        acc = 0.0
        for i in range(n):
            acc += (rows0[i, c] + rowsH[i, c]) * J_phi[i]
        a[c] = acc / norm
        prior += a[c] * a[c] / R0[c]
    if not prior > 0.0:
        return
    posterior = 0.0  # |L^-1 a|^2 = a^T R^-1 a, forward substitution in place
    for i in range(nth):
        acc = a[i]
        for k in range(i):
            acc -= L[i, k] * a[k]
        a[i] = acc / L[i, i]
        posterior += a[i] * a[i]
    share = 1.0 - min(posterior / prior, 1.0)
    # and only where it stands out of its own posterior spread sigma_e^2 a^T R^-1 a
    # (positive-part James-Stein): a hidden part smaller than its standard error is dropped
    if h != 0.0:
        share *= max(0.0, 1.0 - params[P_SE2] * posterior / (h * h))
    else:
        share = 0.0
    for i in range(n):
        u[i] -= (1.0 - share) * h * J_phi[i] / norm


@implement(advance, IdentifiedObserver)
def _identified_advance(observer, robot, kin, y, tau, p_model, control_period):
    advance(observer.inner, robot, kin, y, tau, p_model, control_period)
    observer.ident[I_K] += 1.0  # the update itself runs in `estimate`, on its sample


def refuse(config):
    """ConfigError unless the observer kind of `config` can be identified."""
    from . import REGISTRY
    if not getattr(type(config), "DISTURBANCE_TORQUE", False):
        able = ", ".join(repr(name) for name, cls in REGISTRY.items()
                         if getattr(cls, "DISTURBANCE_TORQUE", False))
        raise ConfigError("observer.model", "identified",
                          f"needs an observer whose z_hat is H^-1 times its disturbance torque "
                          f"({able}); '{config.kind}' is not one")


__all__ = ["IdentifiedObserver", "theta", "wrap"]
