"""Force recovery from a lumped disturbance: eq. 25 vs least squares vs weighted forms (issue 17).

    python research/comparison/force_recovery.py --out research/comparison/results

An observer that reconstructs the lumped joint-torque disturbance w (the GPI's z1_hat via
w = H(q) z1_hat, eq. 10; the momentum observer's residual r; the high-gain observer's
residual (a2/eps^2)(q - x1_hat) via w = H z_hat) must turn it into the scalar
contact force. With w = J_phi^T lam + d (d: whatever is not contact: model error, friction,
the observer's own lag), every recovery is a left inverse a^T of J_phi^T (a^T J_phi^T = 1):

    eq25   lam = J_phi_x J^-T w                         (a = J^-1 J_phi_x^T)
    ls     lam = J_phi w / (J_phi J_phi^T)              (a = J_phi^T / |J_phi|^2)
    hinv   lam = J_phi H^-1 w / (J_phi H^-1 J_phi^T)    (dynamically consistent, a = H^-1 J_phi^T / .)
    gls    lam = J_phi S^-1 w / (J_phi S^-1 J_phi^T),   S = Y Sigma_p Y^T + s0^2 I
           (best linear unbiased for d = Y (p_believed - p_true), p uncertain by 5 % each)

and its bias is a^T d: each assumes d lies in the null space of its own a^T.

The observers are replayed offline here, in numpy, from logged runs (q and the commanded
tau; under realistic sensing the encoder samples are rebuilt from the log and the sensing
model), and the replay is checked against the logged lam_hat before anything is used.
The true d (analysis only, it reads the plant's truth) is d = Y(q, qd, qd, qdd)(p_nom - p_plant).
Outputs: force_recovery.csv, force_recovery.json.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import CONDITIONS, SCENARIOS, WINDOW  # noqa: E402

from sensorless import CRSA465, InclinedLine, scenarios, simulate_batch  # noqa: E402

ROBOT = CRSA465()
RECOVERIES = ("eq25", "ls", "hinv", "gls")
PRIOR_RELATIVE = 0.05  # Sigma_p = diag((0.05 p_nominal)^2): paper-realistic's 5 % model error


def sampled_angles(result):
    """The encoder samples y_k the observer saw, rebuilt from the true q and the sensing model
    (sensing.measure: noise drawn at push time, delay d, quantisation at read)."""
    from sensorless.sensing import standard_normal

    sc = result.scenario.sensing
    q = np.asarray(result.q)
    n = q.shape[1]
    sigma = np.radians(np.asarray(sc.noise_std_deg, float))
    counts = np.asarray(sc.counts_per_rev, float)
    step = np.where(counts > 0, 2 * math.pi / np.where(counts > 0, counts, 1.0), 0.0)
    noisy = q.copy()
    for k in range(len(q)):
        for j in range(n):
            if sigma[j] > 0:
                noisy[k, j] += sigma[j] * standard_normal(sc.seed, k, j)
    d = sc.delay_periods
    y = np.concatenate([np.repeat(noisy[:1], d, axis=0), noisy[:len(q) - d]]) if d else noisy
    return np.where(step > 0, step * np.floor(y / np.where(step > 0, step, 1.0) + 0.5), y)


def observer_model(result):
    """The observer's p_model: nominal (no model error in these scenarios) unless 'true'
    follows a parameter change."""
    sc = result.scenario
    p = np.asarray(ROBOT.p_nominal, float)
    if sc.model_error.relative != 0.0:
        raise ValueError("the replay handles scenarios without model_error")
    return p


def plant_parameters(result):
    """The plant's p at each sample (analysis only): nominal, changed after the Fig. 4 time."""
    sc = result.scenario
    p = np.asarray(ROBOT.p_nominal, float)
    ch = sc.plant.parameter_change
    changed = p * np.where(np.arange(len(p)) % 2 == 0, ch.odd_factor, ch.even_factor)
    t = np.asarray(result.t)
    return np.where((ch.time >= 0) & (t >= ch.time))[0], p, changed


def replay_gpi(result, y):
    """w_k = H(y_k) z1_hat_k of the GPI observer (eqs. 15-17, forward Euler), and lam_hat (eq. 25)."""
    sc = result.scenario
    k_ord, w0, T = sc.observer.order, sc.observer.omega0, sc.control_period
    if sc.observer.poles is not None or sc.observer.gains is not None:
        raise ValueError("replay handles omega0 placement only")
    gains = np.real(np.poly([-w0] * (k_ord + 2)))[1:][::-1]  # lam_0 .. lam_{k+1}
    p = observer_model(result)
    tau = np.asarray(result.tau)
    n = y.shape[1]
    x = np.zeros((k_ord + 2, n))
    x[0] = np.asarray(result.q)[0]  # x1_hat(0) = q(0), the start pose (gpi.initial_state)
    w = np.empty_like(y)
    for k in range(len(y)):
        H = ROBOT.H(y[k], p)
        w[k] = H @ x[2]
        e = y[k] - x[0]
        f = np.linalg.solve(H, tau[k] - ROBOT.N(y[k], x[1], p))
        new = x.copy()
        new[0] = x[0] + T * (x[1] + gains[k_ord + 1] * e)
        new[1] = x[1] + T * (f + x[2] + gains[k_ord] * e)
        for i in range(1, k_ord):
            new[i + 1] = x[i + 1] + T * (x[i + 2] + gains[k_ord - i] * e)
        new[k_ord + 1] = x[k_ord + 1] + T * gains[0] * e
        x = new
    return w


def replay_momentum(result, y, gain=None, cutoff=None):
    """w_k = r_k, the momentum residual (observers/momentum.py's discretisation)."""
    sc = result.scenario
    T = sc.control_period
    K_o = sc.observer.momentum_gain if gain is None else gain
    a = math.exp(-(sc.observer.cutoff if cutoff is None else cutoff) * T)
    p = observer_model(result)
    tau = np.asarray(result.tau)
    y_prev, qd_f, integral = np.asarray(result.q)[0].copy(), np.zeros(y.shape[1]), np.zeros(y.shape[1])
    w = np.empty_like(y)
    for k in range(len(y)):
        qd_f = a * qd_f + (1 - a) * (y[k] - y_prev) / T
        H = ROBOT.H(y[k], p)
        r = K_o * (H @ qd_f - integral)
        w[k] = r
        C = ROBOT.C(y[k], qd_f, p)
        integral = integral + T * (tau[k] - ROBOT.N(y[k], qd_f, p) + r + (C + C.T) @ qd_f)
        y_prev = y[k]
    return w


def replay_high_gain(result, y):
    """w_k = H(y_k) z_hat_k, z_hat = (a2/eps^2)(q - x1_hat) of the high-gain observer."""
    sc = result.scenario
    T, eps = sc.control_period, sc.observer.epsilon
    a1, a2 = sc.observer.high_gain_coefficients
    g1, g2 = a1 / eps, a2 / eps / eps
    p = observer_model(result)
    tau = np.asarray(result.tau)
    x1, x2 = np.asarray(result.q)[0].copy(), np.zeros(y.shape[1])
    w = np.empty_like(y)
    for k in range(len(y)):
        H = ROBOT.H(y[k], p)
        e = y[k] - x1
        w[k] = H @ (g2 * e)
        f = np.linalg.solve(H, tau[k] - ROBOT.N(y[k], x2, p))
        x1, x2 = x1 + T * (x2 + g1 * e), x2 + T * (f + g2 * e)
    return w


REPLAYS = {"gpi": replay_gpi, "momentum": replay_momentum, "high-gain": replay_high_gain}
NATIVE = {"gpi": "eq25", "momentum": "ls", "high-gain": "eq25"}  # each kind's in-loop recovery


def recover(result, y, w, qd_hat):
    """{recovery: lam_hat series} for the disturbance series w at the samples y."""
    sc = result.scenario
    surface = InclinedLine(sc.surface.angle_deg, sc.surface.offset)
    p = observer_model(result)
    Sigma_p = np.diag((PRIOR_RELATIVE * p) ** 2)
    out = {name: np.empty(len(y)) for name in RECOVERIES}
    for k in range(len(y)):
        J = ROBOT.jacobian(y[k])
        J_phi = surface.J_phi_x @ J
        H = ROBOT.H(y[k], p)
        out["eq25"][k] = surface.J_phi_x @ np.linalg.solve(J.T, w[k])
        out["ls"][k] = J_phi @ w[k] / (J_phi @ J_phi)
        hj = np.linalg.solve(H, J_phi)
        out["hinv"][k] = hj @ w[k] / (hj @ J_phi)
        Y = ROBOT.Y(y[k], qd_hat[k], qd_hat[k], np.zeros(len(qd_hat[k])))
        S = Y @ Sigma_p @ Y.T
        S = S + 1e-6 * np.trace(S) * np.eye(len(S))  # s0: keeps S invertible where Y is thin
        sj = np.linalg.solve(S, J_phi)
        out["gls"][k] = sj @ w[k] / (sj @ J_phi)
    return out


def true_disturbance(result):
    """d = w_ideal - J_phi^T lam = Y(q, qd, qd, qdd)(p_nom - p_plant) (analysis only: truth)."""
    idx, p, changed = plant_parameters(result)
    q, qd = np.asarray(result.q), np.asarray(result.qd)
    qdd = np.gradient(qd, result.scenario.control_period, axis=0)
    d = np.zeros_like(q)
    for k in idx:
        d[k] = ROBOT.Y(q[k], qd[k], qd[k], qdd[k]) @ (p - changed)
    return d


def windows(result):
    t = np.asarray(result.t)
    out = {"t>=0.5": t >= WINDOW[0]}
    ch = result.scenario.plant.parameter_change.time
    if ch >= 0:
        out["t>=4"] = t >= 4.0  # findings.md's window: settled after the change
        out["2.5<=t<3.5"] = (t >= ch) & (t < ch + 1.0)
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="research/comparison/results")
    args = parser.parse_args(argv)
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = []
    for cond, extra in CONDITIONS.items():
        for name in SCENARIOS:
            for kind in REPLAYS:
                runs.append((cond, name, kind, scenarios.load(name, [f"observer.kind={kind}"] + extra)))
    results = simulate_batch([r[3] for r in runs], keep="all", threads=1)
    rows, checks = [], {}
    traces = {}
    for (cond, name, kind, _), result in zip(runs, results):
        y = sampled_angles(result)
        w = REPLAYS[kind](result, y)
        qd_hat = np.asarray(result.qd_hat)
        lam_hats = recover(result, y, w, qd_hat)
        native = NATIVE[kind]
        err = float(np.max(np.abs(lam_hats[native] - result.lam_hat)))
        checks[f"{cond}/{name}/{kind}"] = err
        if not err < 1e-6:  # a replay that does not reproduce the log is not used
            raise SystemExit(f"replay of {kind} on {name} ({cond}) off by {err:.3g} N")
        d = true_disturbance(result)
        d_lam = recover(result, np.asarray(result.q), d, np.asarray(result.qd))
        traces[(cond, name, kind)] = (result, lam_hats)
        for wname, mask in windows(result).items():
            for rec in RECOVERIES:
                e = (lam_hats[rec] - result.lam)[mask]
                rows.append({"condition": cond, "scenario": name, "estimator": kind,
                             "in_loop_recovery": native, "recovery": rec, "window": wname,
                             "mean_error_N": float(np.mean(e)),
                             "rms_error_N": float(np.sqrt(np.mean(e ** 2))),
                             "bias_from_true_d_N": float(np.mean(d_lam[rec][mask]))})
    # the gravity-model error at the settled pose of fig4-nominal (findings.md: (0.41, -0.39, 0.03) N m)
    example = {}
    for (cond, name, kind), (result, _) in traces.items():
        if cond == "ideal" and name == "paper-fig4-nominal-observer" and kind == "gpi":
            d = true_disturbance(result)
            m = np.asarray(result.t) >= 4.0
            example["mean_d_t>=4_Nm"] = d[m].mean(axis=0).tolist()
            q_mean = np.asarray(result.q)[m].mean(axis=0)
            d0 = d[m].mean(axis=0)
            surface = InclinedLine(result.scenario.surface.angle_deg, result.scenario.surface.offset)
            lam_d = recover(result, q_mean[None], d0[None], np.zeros((1, 3)))
            example["recovered_from_mean_d_N"] = {k: float(v[0]) for k, v in lam_d.items()}
            J = ROBOT.jacobian(q_mean)
            J_phi = surface.J_phi_x @ J
            example["J_phi_at_mean_pose"] = J_phi.tolist()
            example["J_inv_T_J_phi_x_at_mean_pose"] = np.linalg.solve(J, surface.J_phi_x).tolist()
    with open(out_dir / "force_recovery.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(rows[0]), lineterminator="\n")
        wr.writeheader()
        for r in rows:
            wr.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    doc = {"command": "python research/comparison/force_recovery.py --out research/comparison/results",
           "recoveries": {"eq25": "J_phi_x J^-T w", "ls": "J_phi w / |J_phi|^2",
                          "hinv": "J_phi H^-1 w / (J_phi H^-1 J_phi^T)",
                          "gls": f"J_phi S^-1 w / (J_phi S^-1 J_phi^T), S = Y diag(({PRIOR_RELATIVE:g} p)^2) Y^T (+1e-6 tr S I)"},
           "replay_max_abs_error_N": checks, "fig4_nominal_example": example, "rows": rows}
    (out_dir / "force_recovery.json").write_text(json.dumps(doc, indent=1) + "\n")
    print("condition scenario estimator window: mean(lam_hat - lam) N per recovery "
          + " ".join(RECOVERIES))
    for r in rows:
        if r["recovery"] == "eq25":
            same = [x for x in rows if all(x[k] == r[k] for k in ("condition", "scenario", "estimator", "window"))]
            print(f"{r['condition']:17s} {r['scenario']:28s} {r['estimator']:8s} {r['window']:11s} "
                  + " ".join(f"{x['mean_error_N']:+8.3f}" for x in same)
                  + "  | rms " + " ".join(f"{x['rms_error_N']:7.3f}" for x in same)
                  + "  | from true d " + " ".join(f"{x['bias_from_true_d_N']:+7.3f}" for x in same))
    print(json.dumps(example, indent=1))
    print("replay check (max abs lam_hat error N):", json.dumps(checks))
    return 0


if __name__ == "__main__":
    sys.exit(main())
