"""Prototype: the package's closed loop (GPI observer + adaptive hybrid controller) with
online identification of the model error from the directions the contact cannot push.

NOT part of the package (design prototype for docs/identification.md). It reuses the
package's public kernels and replicates `sensorless.loop._closed_loop` step by step; with
identification off it must reproduce `sensorless.simulate` (checked by check_replica.py).

Estimator (equation numbers of docs/identification.md, I-n):
  w      = H_m(q) z1_hat                         lumped disturbance torque          (I-2)
  Phi    = [Y(q, qd_hat, qd_hat, qdd_f), tanh(qd_hat / v_c)]  regressor (15 + 3)    (I-4)
  filtered: w_f = F[w], Phi_f = F[Y(q,qd_hat,qd_hat,0) | tanh] + Y_H(q) qdd_f,
            F = a / (s + a), qdd_f = a (qd_hat - F[qd_hat])                           (I-5)
  Q(q) w_f = -Q(q) Phi_f theta + e     (annihilator of J_phi^T: the contact drops out) (I-6)
  R <- lam R + (1 - lam) R0 + Phi_f^T Q Phi_f,  b <- lam b - Phi_f^T Q w_f,
  theta = R^-1 b                          (regularised exponentially weighted LS)     (I-7)
  lam_hat_id = J_phi_x J^-T (w + Phi theta)                                           (I-8)
Observer and controller read only y (sampled angles), their own tau and their estimates.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from sensorless.actuation import actuate
from sensorless.controllers.adaptive_hybrid import adaptive_hybrid_control
from sensorless.linalg import cholesky_in_place, cholesky_solve, cramer3, symmetric_matvec3
from sensorless.observers.gpi import gpi_advance, gpi_estimate
from sensorless.plant import rk4_step_at
from sensorless.robots.crs_a465 import (inertia_from_trig, jacobian_from_trig, link_trig,
                                        pose_from_trig, regressor_from_trig)
from sensorless.sensing import measure
from sensorless.simulate import loop_arguments, prepare

N_P = 15
N_TH = 19  # 15 rigid-body parameters + 3 joint Coulomb levels + surface friction mu

# ident params layout
I_ON, I_A, I_FORGET, I_M, I_VC, I_TSTART, I_CTRL, I_COULOMB, I_GATE, I_VTS, I_REC, I_FGATE, I_RESET = range(13)
I_HEAD = 13  # then R0 diagonal (N_TH), then p_model (N_P)
CTRL_NONE, CTRL_IDENTIFIED, CTRL_COULOMB_ONLY = 0, 1, 2


@njit(cache=True)
def _phi_rows(t, qd, a, vc, use_coulomb, Y, out, surface, lam_abs, vt_s):
    """out (3, N_TH) = [Y(q, qd, qd, a), tanh(qd / vc), J_t^T |lam_hat| tanh(v_t / vt_s)]
    (I-4); Y scratch (45,). The last column only if lam_abs > 0 and vt_s > 0."""
    regressor_from_trig(t, qd, qd, a, Y)
    for i in range(3):
        for c in range(N_P):
            out[i, c] = Y[i * N_P + c]
        for c in range(3, N_TH - N_P):
            out[i, N_P + c] = 0.0
        for c in range(3):
            out[i, N_P + c] = 0.0
        if use_coulomb:
            out[i, N_P + i] = math.tanh(qd[i] / vc)
    if lam_abs > 0.0 and vt_s > 0.0:
        J11, J12, J13, J21, J22, J23 = jacobian_from_trig(t)
        tx, ty = surface[1], -surface[0]  # the surface tangent
        Jt = (tx * J11 + ty * J21, tx * J12 + ty * J22, tx * J13 + ty * J23)
        slip = math.tanh((Jt[0] * qd[0] + Jt[1] * qd[1] + Jt[2] * qd[2]) / vt_s)
        for i in range(3):
            out[i, N_TH - 1] = Jt[i] * lam_abs * slip


@njit(cache=True)
def _project(t, surface, rows, w, out_rows, out_w):
    """Q(q) rows and Q(q) w, Q = I - J_phi^T J_phi / |J_phi|^2 (eq. 5): the annihilator
    of J_phi^T applied before any filtering, so that the contact drops out exactly (I-6)."""
    J11, J12, J13, J21, J22, J23 = jacobian_from_trig(t)
    Jp = (surface[0] * J11 + surface[1] * J21, surface[0] * J12 + surface[1] * J22,
          surface[0] * J13 + surface[1] * J23)
    nrm = Jp[0] ** 2 + Jp[1] ** 2 + Jp[2] ** 2
    for c in range(rows.shape[1]):
        r = (Jp[0] * rows[0, c] + Jp[1] * rows[1, c] + Jp[2] * rows[2, c]) / nrm
        for i in range(3):
            out_rows[i, c] = rows[i, c] - Jp[i] * r
    r = (Jp[0] * w[0] + Jp[1] * w[1] + Jp[2] * w[2]) / nrm
    for i in range(3):
        out_w[i] = w[i] - Jp[i] * r


@njit(cache=True)
def ident_loop(plant, sensing, observer, controller, references, logs, ident):
    (q, qd, p_schedule, change_step, surface, plant_params, actuation_params, T, substeps,
     max_speed, max_force) = plant
    sensing_params, sensing_buffer = sensing
    obs_kind, obs_params, obs_state, obs_model, p_model_schedule = observer
    ctrl_kind, ctrl_params, ctrl_state = controller
    q_des, qd_des, qdd_des, lam_des, x_des = references
    (log_q, log_qd, log_qd_hat, log_tau, log_lam, log_lam_hat, log_lam_hat_raw, log_theta,
     log_phi) = logs
    ip, R, b, theta, filt = ident  # filt: qd_f(3), w_f(3), Phi_f(3*N_TH)
    n = 3
    y = np.empty(n); qd_hat = np.empty(n); z_hat = np.empty(n); tau = np.empty(n)
    tau_applied = np.zeros(n); q_next = np.empty(n); qd_next = np.empty(n)
    work = np.empty(64); cwork = np.empty(160); Yw = np.empty(45)
    rows = np.empty((3, N_TH)); rows0 = np.empty((3, N_TH)); QP = np.empty((3, N_TH))
    zero3 = np.zeros(3); qdd_f = np.zeros(3); qw = np.zeros(3)
    Lw = np.zeros((N_TH, N_TH))
    on = ip[I_ON] > 0.0
    a = ip[I_A]; forget = ip[I_FORGET]; M = int(ip[I_M]); vc = ip[I_VC]
    t_start = ip[I_TSTART]; ctrl_mode = int(ip[I_CTRL]); use_coulomb = ip[I_COULOMB] > 0.0
    gate = ip[I_GATE]
    vt_s = ip[I_VTS]
    recovery_ls = ip[I_REC] > 0.0
    fgate = ip[I_FGATE]
    reset_ratio = ip[I_RESET]
    s_fast = 0.0; s_slow = 0.0; last_reset = -1e9
    R0 = ip[I_HEAD:I_HEAD + N_TH]
    p_nom = ip[I_HEAD + N_TH:I_HEAD + N_TH + N_P]
    qd_f = filt[0:3]; w_f = filt[3:6]; Pf = filt[6:6 + 3 * N_TH].reshape((3, N_TH))
    started = False
    h = T / substeps
    n_steps = q_des.shape[0]
    for k in range(n_steps):
        tk = k * T
        after = 1 if k >= change_step else 0
        measure(sensing_params, sensing_buffer, k, q, y)
        if obs_model == 1:
            p_model = ctrl_state[0:N_P].copy()
        else:
            p_model = p_model_schedule[after]
        yt = link_trig(y)
        lam_raw = gpi_estimate(obs_params, obs_state, y, yt, p_model, surface, work, qd_hat, z_hat)
        lam_hat = lam_raw
        if on:
            Hm = inertia_from_trig(yt, p_model)
            w = symmetric_matvec3(Hm, (z_hat[0], z_hat[1], z_hat[2]))
            if tk >= t_start:
                if not started:  # filters start on the current values
                    started = True
                    for j in range(3):
                        qd_f[j] = qd_hat[j]
                        w_f[j] = w[j]
                    _phi_rows(yt, qd_hat, zero3, vc, use_coulomb, Yw, rows0, surface, abs(lam_raw), vt_s)
                    _project(yt, surface, rows0, w, Pf, w_f)
                for j in range(3):
                    qdd_f[j] = a * (qd_hat[j] - qd_f[j])
                # unfiltered regressor rows at (q, qd_hat), acceleration part from qdd_f
                _phi_rows(yt, qd_hat, zero3, vc, use_coulomb, Yw, rows0, surface, abs(lam_raw), vt_s)
                _phi_rows(yt, zero3, qdd_f, vc, False, Yw, rows, surface, 0.0, 0.0)
                _phi_rows(yt, zero3, zero3, vc, False, Yw, QP, surface, 0.0, 0.0)
                # rows - QP = Y_H(q) qdd_f (the inertia part only)
                for i in range(3):
                    for c in range(N_TH):
                        rows[i, c] -= QP[i, c]
                # correction with the current theta (I-8): J_phi^T lam = w + Phi theta
                wc0, wc1, wc2 = w[0], w[1], w[2]
                for c in range(N_TH):
                    wc0 += (rows0[0, c] + rows[0, c]) * theta[c]
                    wc1 += (rows0[1, c] + rows[1, c]) * theta[c]
                    wc2 += (rows0[2, c] + rows[2, c]) * theta[c]
                J11, J12, J13, J21, J22, J23 = jacobian_from_trig(yt)
                u1, u2, _, _ = cramer3(((J11, J21, 1.0), (J12, J22, 1.0), (J13, J23, 1.0)),
                                       (wc0, wc1, wc2))
                lam_hat = surface[0] * u1 + surface[1] * u2
                if recovery_ls:  # (I-9): the residual's tangent part is not contact
                    Jp0 = surface[0] * J11 + surface[1] * J21
                    Jp1 = surface[0] * J12 + surface[1] * J22
                    Jp2 = surface[0] * J13 + surface[1] * J23
                    lam_hat = (Jp0 * wc0 + Jp1 * wc1 + Jp2 * wc2) / (Jp0 * Jp0 + Jp1 * Jp1 + Jp2 * Jp2)
                # identification update every M steps (I-6, I-7)
                if (k % M) == 0:
                    Jp = (surface[0] * J11 + surface[1] * J21, surface[0] * J12 + surface[1] * J22,
                          surface[0] * J13 + surface[1] * J23)
                    nrm = Jp[0] ** 2 + Jp[1] ** 2 + Jp[2] ** 2
                    moving = True
                    if gate > 0.0:
                        moving = (abs(qd_hat[0]) > gate or abs(qd_hat[1]) > gate
                                  or abs(qd_hat[2]) > gate)
                    if fgate > 0.0:  # a slow joint with identified friction: its torque is
                        for j in range(3):  # unknown in [-f_c, f_c] (section 4): skip the sample
                            if abs(qd_hat[j]) < 3.0 * vc and abs(theta[N_P + j]) > fgate:
                                moving = False
                    if moving:
                        # Phi_total = F[Q Phi] + Q Y_H qdd_f (inertia part)
                        _project(yt, surface, rows, zero3, QP, qw)
                        for i in range(3):
                            for c in range(N_TH):
                                QP[i, c] += Pf[i, c]
                        qw0, qw1, qw2 = w_f[0], w_f[1], w_f[2]
                        if reset_ratio > 0.0:  # covariance resetting on a jump of the prediction error
                            e0, e1, e2 = qw0, qw1, qw2
                            for c in range(N_TH):
                                e0 += QP[0, c] * theta[c]
                                e1 += QP[1, c] * theta[c]
                                e2 += QP[2, c] * theta[c]
                            ee = e0 * e0 + e1 * e1 + e2 * e2
                            dt_u = M * T
                            s_fast += dt_u / 0.05 * (ee - s_fast)
                            s_slow += dt_u / (ip[I_FORGET + 0] * 0.0 + 2.0) * (ee - s_slow)
                            if (tk > t_start + 1.0 and tk - last_reset > 2.0
                                    and s_fast > reset_ratio * s_slow + 1e-6):
                                last_reset = tk
                                for c in range(N_TH):
                                    b[c] *= 0.05
                                    for d in range(c + 1):
                                        R[c, d] *= 0.05
                                    R[c, c] += 0.95 * R0[c]
                        for c in range(N_TH):
                            b[c] = forget * b[c] - (QP[0, c] * qw0 + QP[1, c] * qw1 + QP[2, c] * qw2)
                            for d in range(c + 1):
                                R[c, d] = forget * R[c, d] + (QP[0, c] * QP[0, d] + QP[1, c] * QP[1, d]
                                                              + QP[2, c] * QP[2, d])
                            R[c, c] += (1.0 - forget) * R0[c]
                        for c in range(N_TH):  # symmetric: only the lower triangle is factored
                            for d in range(c + 1):
                                Lw[c, d] = R[c, d]
                        if cholesky_in_place(Lw):
                            cholesky_solve(Lw, b, theta)
                # advance the filters (forward Euler at T)
                _project(yt, surface, rows0, w, QP, qw)  # Q Phi, Q w at this instant
                for j in range(3):
                    qd_f[j] += T * a * (qd_hat[j] - qd_f[j])
                    w_f[j] += T * a * (qw[j] - w_f[j])
                for i in range(3):
                    for c in range(N_TH):
                        Pf[i, c] += T * a * (QP[i, c] - Pf[i, c])
            if ctrl_mode == CTRL_IDENTIFIED:  # certainty-equivalent feed-forward
                for c in range(N_P):
                    ctrl_state[c] = p_nom[c] + theta[c]
        adaptive_hybrid_control(ctrl_params, ctrl_state, y, yt, qd_hat, lam_hat, q_des[k],
                                qd_des[k], qdd_des[k], lam_des[k], surface, T, cwork, tau)
        if on and ctrl_mode != CTRL_NONE and use_coulomb and tk >= t_start:
            for j in range(3):
                tau[j] += theta[N_P + j] * math.tanh(qd_hat[j] / vc)
        gpi_advance(obs_params, obs_state, y, yt, tau, p_model, T, work)
        actuate(actuation_params, tau, tau_applied)
        q_trig = link_trig(q)
        log_phi[k] = pose_from_trig(q_trig, q)[0]
        log_lam_hat[k] = lam_hat
        log_lam_hat_raw[k] = lam_raw
        for j in range(n):
            log_q[k, j] = q[j]
            log_qd[k, j] = qd[j]
            log_qd_hat[k, j] = qd_hat[j]
            log_tau[k, j] = tau[j]
        for c in range(N_TH):
            log_theta[k, c] = theta[c]
        for j in range(n):
            if not (math.isfinite(q[j]) and math.isfinite(qd[j]) and math.isfinite(tau[j])):
                return k + 1
            if abs(qd[j]) > max_speed:
                return k + 1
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
        log_lam[k] = lam
        if not math.isfinite(lam) or abs(lam) > max_force:
            return k + 1
    return n_steps


DEFAULTS = dict(on=True, a=5.0, horizon=2.0, M=5, vc=0.02, t_start=0.3, ctrl="none",
                coulomb=True, gate=0.0, prior_rel=0.2, prior_coulomb=3.0, noise=0.5,
                surface_friction=False, vt_s=0.005, prior_mu=0.3,
                recovery="eq25", friction_gate=0.0, reset_ratio=0.0)


def run(scenario, **opts):
    """Run `scenario` (a Scenario) through the prototype loop; dict of logs."""
    o = dict(DEFAULTS, **opts)
    prep = prepare(scenario)
    if o.get("change_only") is not None:  # diagnostic: the parameter change on these indices only
        keep = np.ones(N_P, bool)
        keep[list(o["change_only"])] = False
        prep.p_schedule[1][keep] = prep.p_schedule[0][keep]
    plant, sensing, observer, controller, references, _, _ = loop_arguments(prep, keep=False)
    n_steps = len(prep.t)
    T = float(scenario.control_period)
    ctrl_mode = {"none": CTRL_NONE, "identified": CTRL_IDENTIFIED, "coulomb": CTRL_COULOMB_ONLY}[o["ctrl"]]
    ctrl_params = controller[1].copy()
    if o["on"] and ctrl_mode == CTRL_IDENTIFIED:
        ctrl_params[2 * 3 + 2:] = 0.0  # Gamma^-1 = 0: the identified model replaces adaptation
    controller = (controller[0], ctrl_params, controller[2])
    p_model0 = observer[4][0]
    # prior information R0 = (sigma_r / sigma_theta)^2: physical prior on the model error
    sig = np.concatenate([o["prior_rel"] * np.abs(p_model0), [o["prior_coulomb"]] * 3, [o["prior_mu"]]])
    R0 = (o["noise"] / sig) ** 2
    upd_per_s = 1.0 / (o["M"] * T)
    forget = 1.0 - 1.0 / (o["horizon"] * upd_per_s)
    ip = np.concatenate([[1.0 if o["on"] else 0.0, o["a"], forget, o["M"], o["vc"], o["t_start"],
                          ctrl_mode, 1.0 if o["coulomb"] else 0.0, o["gate"],
                          o["vt_s"] if o["surface_friction"] else 0.0,
                          1.0 if o["recovery"] == "ls" else 0.0, o["friction_gate"], o["reset_ratio"]], R0, p_model0])
    R = np.diag(R0).copy()
    ident = (ip, R, np.zeros(N_TH), np.zeros(N_TH), np.zeros(6 + 3 * N_TH))
    logs = (np.zeros((n_steps, 3)), np.zeros((n_steps, 3)), np.zeros((n_steps, 3)),
            np.zeros((n_steps, 3)), np.zeros(n_steps), np.zeros(n_steps), np.zeros(n_steps),
            np.zeros((n_steps, N_TH)), np.zeros(n_steps))
    t0 = time.perf_counter()
    done = ident_loop(plant, sensing, observer, controller, references, logs, ident)
    loop_seconds = time.perf_counter() - t0
    q, qd, qd_hat, tau, lam, lam_hat, lam_raw, theta, _ = logs
    return dict(t=prep.t[:done], q=q[:done], qd=qd[:done], qd_hat=qd_hat[:done], tau=tau[:done],
                lam=lam[:done], lam_hat=lam_hat[:done], lam_hat_raw=lam_raw[:done],
                theta=theta[:done], lam_des=prep.references.lam_des[:done], complete=done == n_steps,
                p_true=prep.p_schedule, p_model=p_model0, prep=prep,
                loop_seconds=loop_seconds)


def window(r, key, a, b, stat):
    t = r["t"]
    m = (t >= a) & (t < b)
    if key == "track":
        e = r["lam"][m] - r["lam_des"][m]
    else:
        e = r["lam_hat"][m] - r["lam"][m]
    return {"max": np.max(np.abs(e)), "mean": np.mean(np.abs(e)), "rms": np.sqrt(np.mean(e * e)),
            "bias": np.mean(e)}[stat]
