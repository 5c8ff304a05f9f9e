"""The one compiled closed loop: sample -> observe -> control -> hold (see `closed_loop`).

Besides the full logs (optional), the loop accumulates per-window error statistics as it
goes (`STAT_*` below), so that batch runs can keep memory proportional to the number of
scenarios rather than their length; `metrics.py` computes the same figures from logs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import controllers, observers
from .actuation import actuate
from .borrow import borrowed
from .plant import contact_dynamics, lumped_disturbance, rk4_step_at
from .robots.crs_a465 import link_trig, pose_from_trig
from .sensing import measure
from .surfaces import constraint_value

# Status codes of a run; the Python side turns them into messages (simulate.DIVERGENCE).
OK = 0
NON_FINITE = 1
JOINT_SPEED = 2
CONTACT_FORCE = 3
ADAPTIVE = 1  # observer model code: use the controller's p_hat

# Per-window streamed statistics, columns of `stats` (W, N_STATS).
STAT_COUNT = 0
STAT_MAX_FORCE_TRACKING = 1  # max |lam - lam_des|, N
STAT_SSQ_FORCE_TRACKING = 2
STAT_MAX_FORCE_ESTIMATION = 3  # max |lam_hat - lam|, N
STAT_SSQ_FORCE_ESTIMATION = 4
STAT_SUM_FORCE_ESTIMATION = 5
STAT_MAX_TIP = 6  # max tip position error, m
STAT_SSQ_TIP = 7
STAT_MAX_ORIENTATION = 8  # max |phi_tool error|, rad
STAT_SSQ_VELOCITY = 9  # sum of |qd_hat - qd|^2
STAT_MIN_LAM = 10
STAT_MAX_TORQUE = 11  # max |tau_j| over joints, N m
STAT_SSQ_TORQUE = 12  # sum over samples of |tau|^2
STAT_MAX_CONSTRAINT = 13  # max |phi(q)|, m
STAT_SATURATED = 14  # samples with at least one saturated joint
N_STATS = 15


def empty_stats(windows) -> np.ndarray:
    stats = np.zeros((len(windows), N_STATS))
    stats[:, STAT_MIN_LAM] = np.inf
    return stats


@njit(cache=True, inline="always")
def accumulate(stats, windows, t, lam, lam_des, lam_hat, tip_error, orientation_error,
               velocity_error_sq, tau, phi, saturated):
    """Add one sample at time t to every window start <= t < end of `windows`."""
    for w in range(windows.shape[0]):
        if t < windows[w, 0] or t >= windows[w, 1]:
            continue
        row = stats[w]
        row[STAT_COUNT] += 1.0
        e = abs(lam - lam_des)
        row[STAT_MAX_FORCE_TRACKING] = max(row[STAT_MAX_FORCE_TRACKING], e)
        row[STAT_SSQ_FORCE_TRACKING] += e * e
        e = lam_hat - lam
        row[STAT_MAX_FORCE_ESTIMATION] = max(row[STAT_MAX_FORCE_ESTIMATION], abs(e))
        row[STAT_SSQ_FORCE_ESTIMATION] += e * e
        row[STAT_SUM_FORCE_ESTIMATION] += e
        row[STAT_MAX_TIP] = max(row[STAT_MAX_TIP], tip_error)
        row[STAT_SSQ_TIP] += tip_error * tip_error
        row[STAT_MAX_ORIENTATION] = max(row[STAT_MAX_ORIENTATION], abs(orientation_error))
        row[STAT_SSQ_VELOCITY] += velocity_error_sq
        row[STAT_MIN_LAM] = min(row[STAT_MIN_LAM], lam)
        ssq = 0.0
        for j in range(tau.shape[0]):
            row[STAT_MAX_TORQUE] = max(row[STAT_MAX_TORQUE], abs(tau[j]))
            ssq += tau[j] * tau[j]
        row[STAT_SSQ_TORQUE] += ssq
        row[STAT_MAX_CONSTRAINT] = max(row[STAT_MAX_CONSTRAINT], abs(phi))
        if saturated > 0:
            row[STAT_SATURATED] += 1.0


# The registries' dispatch functions (any registered kind), compiled inline into
# `control_step`: numba then sees that the arrays it passes are borrowed (see `borrow`) and
# drops the reference counting it would otherwise do at each dispatch, about 40 calls and
# a tenth of a control step. (With NUMBA_DISABLE_JIT=1 these are the functions themselves.)
# The kernels of the paper's path they call (GPI observer, adaptive hybrid controller) and
# sensing, actuation and the statistics are inline="always" as well: each numba call costs
# its arguments passed as scalars plus a status check, and once inlined LLVM also shares
# what observer and controller both compute at y (H, J). Together: 5.5 -> 4.3 ms per run.
_estimate = njit(cache=True, inline="always")(getattr(observers.estimate, "py_func",
                                                       observers.estimate))
_advance = njit(cache=True, inline="always")(getattr(observers.advance, "py_func",
                                                      observers.advance))
_control = njit(cache=True, inline="always")(getattr(controllers.control, "py_func",
                                                      controllers.control))


@njit(cache=True, inline="always")
def observer_model(obs_model, p_model_schedule, after, ctrl_state, p_adaptive):
    """The parameter vector the observer's model uses over [t_k, t_k+1).

    ADAPTIVE: a copy of the controller's p_hat at t_k (into `p_adaptive`), held for the
    whole period; otherwise the scenario's schedule before / after the change (`after`).
    """
    if obs_model == ADAPTIVE:
        for c in range(p_adaptive.shape[0]):
            p_adaptive[c] = ctrl_state[c]
        return p_adaptive
    return p_model_schedule[after]


@njit(cache=True, inline="always")
def control_step(observer, controller, p_model, y, reference, surface, T, work, out,
                 lam_oracle):
    """Steps 2-4 of `closed_loop` at one instant t_k; returns lam_hat_k.

    2. observe: qd_hat, z_hat and lam_hat from the observer state and the sample y;
    3. control: tau from y, the estimates and the references at t_k; the controller
       advances its own state (p_hat, dF) over [t_k, t_k+1);
    4. the observer advances over [t_k, t_k+1) with (y, tau).
    observer   = (kind, params, state), controller = (kind, params, state), as built by
                 the registries; p_model the observer's model parameters (`observer_model`).
    reference  = (q_des_k, qd_des_k, qdd_des_k, lam_des_k).
    work       = (observer scratch, controller scratch); out = (qd_hat, z_hat, tau), written.
    The ORACLE observer (ideal sensors) is served by the caller from truth: qd_hat and z_hat
    then already hold it, lam_oracle is the true force, and steps 2 and 4 are skipped.
    `closed_loop` and the per-step API (`realtime`) both call this one kernel, so that
    they agree bit for bit.
    """
    obs_kind, obs_params, obs_state = observer
    ctrl_kind, ctrl_params, ctrl_state = controller
    q_des, qd_des, qdd_des, lam_des = reference
    obs_work, ctrl_work = work
    qd_hat, z_hat, tau = out
    y_trig = link_trig(y)  # once per instant, shared by the observer and the controller
    if obs_kind == observers.ORACLE:
        lam_hat = lam_oracle
    else:
        lam_hat = _estimate(obs_kind, obs_params, obs_state, y, y_trig, p_model, surface,
                            obs_work, qd_hat, z_hat)
    _control(ctrl_kind, ctrl_params, ctrl_state, y, y_trig, qd_hat, lam_hat, z_hat, q_des,
             qd_des, qdd_des, lam_des, surface, T, ctrl_work, tau)
    if obs_kind != observers.ORACLE:  # the observer moves on with tau_k
        _advance(obs_kind, obs_params, obs_state, y, y_trig, tau, p_model, T, obs_work)
    return lam_hat


@njit(cache=True)
def closed_loop(plant, sensing, observer, controller, references, logs, stats):
    """Run the closed loop for len(references[0]) control instants t_k = k T.

    At each t_k, in this order:
      1. sample: y_k from the encoders (q(t_k), or quantised / noisy / delayed, `sensing`);
      2. observe: qd_hat_k, z_hat_k and lam_hat_k from the observer state and y_k;
      3. control: tau_k from (y_k, qd_hat_k, lam_hat_k, z_hat_k, references at t_k); the
         controller advances its own state (p_hat, dF) over [t_k, t_k+1);
      4. the observer advances over [t_k, t_k+1) with (y_k, tau_k), the commanded torque;
      5. hold: the drives apply tau_k (saturated / quantised, `actuation`) and the plant
         integrates over [t_k, t_k+1) with it held (RK4 substeps).
    Steps 2-4 are `control_step`, shared with the per-step API.
    Truth (q, qd, lam, phi, p) goes only to `logs` and `stats` - and to the ORACLE
    observer, which stands for ideal sensors and is labelled so everywhere.

    plant      = (q, qd, p_schedule (2, n_p), change_step, surface, plant_params,
                  actuation_params, T, substeps, max_joint_speed, max_force);
                 q and qd are updated in place.
    sensing    = (params, buffer) of `sensing.measure`.
    observer   = (kind, params, state, model, p_model_schedule (2, n_p))
    controller = (kind, params, state)
    references = (q_des, qd_des, qdd_des, lam_des, x_des), leading axis time.
    logs       = (keep, q, qd, qd_hat, tau, lam, lam_hat, p_hat, phi, tau_applied, saturated):
                 arrays with leading axis time, written only if keep.
    stats      = (windows (W, 2) in s, half-open [start, end), stats (W, N_STATS)),
                 accumulated in place.
    Returns (number of instants done, status, index of the offending joint or -1).
    """
    n = plant[0].shape[0]
    n_p = plant[2].shape[1]
    scratch = (np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.zeros(n), np.empty(3),
               np.empty(n), np.empty(n), np.empty(observers.WORK_SIZE),
               np.empty(controllers.WORK_SIZE), np.empty(n), np.empty(n_p))
    return _closed_loop(plant, sensing, observer, controller, references, logs, stats, scratch)


@njit(cache=True)
def _closed_loop(plant, sensing, observer, controller, references, logs, stats, scratch):
    """`closed_loop` on borrowed views of its arguments (see `borrow`) and `scratch`."""
    plant, sensing, observer, controller, references, logs, stats, scratch = borrowed(
        (plant, sensing, observer, controller, references, logs, stats, scratch))
    (q, qd, p_schedule, change_step, surface, plant_params, actuation_params, T, substeps,
     max_speed, max_force) = plant
    sensing_params, sensing_buffer = sensing
    obs_kind, obs_params, obs_state, obs_model, p_model_schedule = observer
    ctrl_kind, ctrl_params, ctrl_state = controller
    q_des, qd_des, qdd_des, lam_des, x_des = references
    (keep, log_q, log_qd, log_qd_hat, log_tau, log_lam, log_lam_hat, log_p_hat, log_phi,
     log_tau_applied, log_saturated) = logs
    windows, window_stats = stats
    (y, qd_hat, z_hat, tau, tau_applied, x, q_next, qd_next, obs_work, ctrl_work, qdd_probe,
     p_adaptive) = scratch  # tau_applied = 0: before t_0 nothing has been applied
    n = q.shape[0]
    n_p = p_schedule.shape[1]
    n_steps = q_des.shape[0]
    h = T / substeps

    for k in range(n_steps):
        t = k * T
        after = 1 if k >= change_step else 0
        measure(sensing_params, sensing_buffer, k, q, y)  # 1. sample
        p_model = observer_model(obs_model, p_model_schedule, after, ctrl_state, p_adaptive)
        lam_oracle = 0.0
        if obs_kind == observers.ORACLE:  # ideal sensors read the truth
            for j in range(n):
                qd_hat[j] = qd[j]
            # a force sensor reads the force at t_k under the torque applied until t_k
            lam_oracle = contact_dynamics(q, qd, tau_applied, p_schedule[after], surface,
                                          plant_params, qdd_probe)
            lumped_disturbance(q, p_schedule[after], surface, lam_oracle, z_hat)
        if keep:  # the p_hat tau_k is computed with (before this period's update)
            for c in range(n_p):
                log_p_hat[k, c] = ctrl_state[c] if c < ctrl_state.shape[0] else 0.0
        lam_hat = control_step((obs_kind, obs_params, obs_state),
                               (ctrl_kind, ctrl_params, ctrl_state), p_model, y,
                               (q_des[k], qd_des[k], qdd_des[k], lam_des[k]), surface, T,
                               (obs_work, ctrl_work), (qd_hat, z_hat, tau),
                               lam_oracle)  # 2.-4. observe, control, observer update
        saturated = actuate(actuation_params, tau, tau_applied)  # 5. hold tau_k
        q_trig = link_trig(q)  # the true pose at t_k, for the statistics and RK4's first stage
        x[0], x[1], x[2] = pose_from_trig(q_trig, q)
        phi = constraint_value(surface, x)
        vel_err_sq = 0.0
        for j in range(n):
            vel_err_sq += (qd_hat[j] - qd[j]) ** 2
        if keep:
            log_phi[k] = phi
            log_lam_hat[k] = lam_hat
            log_saturated[k] = saturated
            for j in range(n):
                log_q[k, j] = q[j]
                log_qd[k, j] = qd[j]
                log_qd_hat[k, j] = qd_hat[j]
                log_tau[k, j] = tau[j]
                log_tau_applied[k, j] = tau_applied[j]
        for j in range(n):  # divergence checks on the state at t_k and what it produced
            if not (math.isfinite(q[j]) and math.isfinite(qd[j]) and math.isfinite(tau[j])
                    and math.isfinite(qd_hat[j])):
                return k + 1, NON_FINITE, j
            if abs(qd[j]) > max_speed:
                return k + 1, JOINT_SPEED, j
        p = p_schedule[after]
        lam = 0.0
        for sub in range(substeps):
            lam_sub = rk4_step_at(q_trig if sub == 0 else link_trig(q), q, qd, tau_applied, p,
                                  surface, plant_params, h, q_next, qd_next)
            if sub == 0:
                lam = lam_sub
            for j in range(n):
                q[j] = q_next[j]
                qd[j] = qd_next[j]
        if keep:
            log_lam[k] = lam
        tip = math.hypot(x[0] - x_des[k, 0], x[1] - x_des[k, 1])
        accumulate(window_stats, windows, t, lam, lam_des[k], lam_hat, tip, x[2] - x_des[k, 2],
                   vel_err_sq, tau, phi, saturated)
        if not (math.isfinite(lam) and math.isfinite(lam_hat)):
            return k + 1, NON_FINITE, -1
        if abs(lam) > max_force:
            return k + 1, CONTACT_FORCE, -1
    return n_steps, OK, -1
