"""Tuning searches with the same budget for every method of `sensorless compare` (issue 17).

    python research/comparison/tune.py --out research/comparison/results

Each method is one estimator or one controller; the other half of the loop stays the
paper's (estimators run with the paper's adaptive-hybrid controller at its spec §8 gains,
controllers with the paper's GPI k = 2 observer at omega0 = 50 rad/s), as in compare's
default matrix. For every method BUDGET gain sets are evaluated: the method's own default
(the equal-gain point of README's table) plus BUDGET - 1 points of a seeded Latin hypercube
in log space over the ranges of SPACES (a log-spaced grid for one-gain methods). Every gain
set runs on both SCENARIOS under both sensing CONDITIONS (4 runs) with
sensorless.simulate_batch(keep="metrics"), and is scored per condition by

    J = mean over the two scenarios of [ RMS(lam - lam_des) over 0.5-10 s  (N)
                                         + 1 N/mm * max tip error over 0.5-10 s  (mm) ]

(tip error: Euclidean distance of the tool point from its reference, as metrics.errors);
a run that diverges, loses contact (lam <= 0 at a sample after 0.5 s) or is refused by
the package (e.g. an observer too fast for the 1 ms period) scores inf and still counts in
the budget. The chosen gains per method and condition are the argmin.

Outputs in --out: search_<method>.csv (every evaluated gain set with its per-run figures),
tuned.json (search space, budget, chosen gains as --set overrides, scores, ranking per
condition), evaluation.csv (compare's metrics of the default and tuned gains, each under
both conditions, from keep="all" runs, with torque chattering; plus the oracle estimator
with the paper's controller as an untuned reference), sliding_mode_layer.csv
(a boundary-layer sweep of the sliding-mode controller: switching fraction and chattering),
holdout.csv (default vs tuned on runs the search did not see).
CPU: about 4,800 runs of 10 s on one thread (under a minute and a half at ~140 runs/s).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy import signal
from scipy.stats import qmc

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import CONDITIONS, SCENARIOS, TIP_WEIGHT, WINDOW, combine_windows, score  # noqa: E402

from sensorless import ConfigError, metrics, scenarios, simulate_batch  # noqa: E402

BUDGET = 128  # evaluated gain sets per method (default included), 4 runs each
SEED = 17  # the number
PAPER_K_D = (20.0, 10.0, 2.0)  # spec §8
PAPER_K_S = (2.0, 1.0, 0.2)  # config.ControllerConfig.switching_gain


def vec(values):
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


# Each method: what it sets (fixed overrides) and its gains: (name, low, high, default,
# how a value becomes --set overrides). Ranges are searched in log space.
SPACES = {
    "pd-pi": {
        "fixed": ["controller.kind=pd-pi"],
        "gains": [
            ("K_d_scale", 0.5, 16.0, 1.0, lambda v: [f"controller.K_d={vec(np.multiply(PAPER_K_D, v))}"]),
            ("L", 5.0, 80.0, 20.0, lambda v: [f"controller.L={vec([v] * 3)}"]),
            ("mu", 1.0, 100.0, 10.0, lambda v: [f"controller.mu={v!r}"]),
            ("force_kp", 0.05, 4.0, 0.5, lambda v: [f"controller.force_kp={v!r}"]),
        ]},
    "adaptive-hybrid": {
        "fixed": ["controller.kind=adaptive-hybrid"],
        "gains": [
            ("K_d_scale", 0.5, 16.0, 1.0, lambda v: [f"controller.K_d={vec(np.multiply(PAPER_K_D, v))}"]),
            ("L", 5.0, 80.0, 20.0, lambda v: [f"controller.L={vec([v] * 3)}"]),
            ("eta", 0.002, 0.2, 0.02, lambda v: [f"controller.eta={v!r}"]),
            ("mu", 1.0, 100.0, 10.0, lambda v: [f"controller.mu={v!r}"]),
        ]},
    "sliding-mode": {
        "fixed": ["controller.kind=sliding-mode"],
        "gains": [
            ("K_s_scale", 0.1, 10.0, 1.0, lambda v: [f"controller.switching_gain={vec(np.multiply(PAPER_K_S, v))}"]),
            ("boundary_layer", 1e-4, 0.1, 0.05, lambda v: [f"controller.boundary_layer={v!r}"]),
        ]},
    "momentum": {
        "fixed": ["observer.kind=momentum"],
        "gains": [
            ("momentum_gain", 20.0, 900.0, 100.0, lambda v: [f"observer.momentum_gain={v!r}"]),
            ("cutoff", 20.0, 2000.0, 200.0, lambda v: [f"observer.cutoff={v!r}"]),
        ]},
    "high-gain": {
        "fixed": ["observer.kind=high-gain"],
        "gains": [("epsilon", 6e-4, 2e-2, 2e-3, lambda v: [f"observer.epsilon={v!r}"])]},
    **{f"gpi-k{k}": {
        "fixed": ["observer.kind=gpi", f"observer.order={k}"],
        "gains": [("omega0", 10.0, 1000.0, 50.0, lambda v: [f"observer.omega0={v!r}"])]}
       for k in (1, 2, 3, 4)},
}


def candidates(method):
    """BUDGET gain sets: the default first, then a seeded log-space design."""
    gains = SPACES[method]["gains"]
    low = np.log([g[1] for g in gains])
    high = np.log([g[2] for g in gains])
    if len(gains) == 1:
        unit = np.linspace(0.0, 1.0, BUDGET - 1)[:, None]
    else:
        unit = qmc.LatinHypercube(d=len(gains), seed=SEED).random(BUDGET - 1)
    points = np.exp(low + unit * (high - low))
    default = [g[3] for g in gains]
    return [dict(zip([g[0] for g in gains], default))] + [
        {g[0]: float(f"{v:.4g}") for g, v in zip(gains, row)} for row in points]


def overrides_for(method, point):
    out = list(SPACES[method]["fixed"])
    for name, _, _, _, make in SPACES[method]["gains"]:
        out += make(point[name])
    return out


def evaluate(method, point):
    """{condition: {scenario: figures or None, 'J': score}} for one gain set (4 runs)."""
    members, keys = [], []
    try:
        for cond, extra in CONDITIONS.items():
            for name in SCENARIOS:
                members.append(scenarios.load(name, overrides_for(method, point) + extra))
                keys.append((cond, name))
        batch = simulate_batch(members, keep="metrics", threads=1)
        rows = [batch[i] for i in range(len(batch))]
        error = None
    except ConfigError as exc:  # the package refuses this gain set (counts in the budget)
        rows, error = [None] * len(keys), str(exc)
    out = {cond: {} for cond in CONDITIONS}
    for (cond, name), row in zip(keys, rows):
        figures = (combine_windows(row["windows"]) if row is not None and row["complete"]
                   else None)
        out[cond][name] = figures
        out[cond][name + ".status"] = error or (row["status"] if row else "not run")
    for cond in CONDITIONS:
        out[cond]["J"] = float(np.mean([score(out[cond][n]) for n in SCENARIOS]))
    return out


def search(method, out_dir, log):
    points = candidates(method)
    results = []
    start = time.perf_counter()
    for point in points:
        results.append(evaluate(method, point))
    log(f"{method}: {len(points)} gain sets x {len(CONDITIONS) * len(SCENARIOS)} runs "
        f"in {time.perf_counter() - start:.1f} s")
    names = [g[0] for g in SPACES[method]["gains"]]
    figs = ("rms_force_tracking_N", "rms_force_estimation_N", "max_tip_position_error_mm", "min_lam_N")
    with open(out_dir / f"search_{method}.csv", "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["index", *names] + [f"{c}.J" for c in CONDITIONS]
                   + [f"{c}.{s}.{f}" for c in CONDITIONS for s in SCENARIOS for f in figs]
                   + [f"{c}.{s}.status" for c in CONDITIONS for s in SCENARIOS])
        for i, (p, r) in enumerate(zip(points, results)):
            w.writerow([i, *[p[n] for n in names]] + [f"{r[c]['J']:.6g}" for c in CONDITIONS]
                       + [("" if r[c][s] is None else f"{r[c][s][f]:.6g}")
                          for c in CONDITIONS for s in SCENARIOS for f in figs]
                       + [r[c][s + ".status"] for c in CONDITIONS for s in SCENARIOS])
    chosen = {}
    for cond in CONDITIONS:
        scores = [r[cond]["J"] for r in results]
        best = int(np.argmin(scores))
        finite = [s for s in scores if math.isfinite(s)]
        chosen[cond] = {"index": best, "gains": points[best],
                        "overrides": overrides_for(method, points[best]),
                        "J": scores[best], "J_default": scores[0],
                        "per_scenario": {s: results[best][cond][s] for s in SCENARIOS},
                        "finite_gain_sets": len(finite),
                        "at_range_bound": [g[0] for g in SPACES[method]["gains"]
                                           if points[best][g[0]] in (float(f"{g[1]:.4g}"), float(f"{g[2]:.4g}"))
                                           and best != 0]}
    return {"space": [{"gain": g[0], "low": g[1], "high": g[2], "default": g[3], "spacing": "log"}
                      for g in SPACES[method]["gains"]],
            "fixed_overrides": SPACES[method]["fixed"], "budget": len(points),
            "design": "log-spaced grid" if len(names) == 1 else f"Latin hypercube in log space, seed {SEED}",
            "chosen": chosen}


# ---- evaluation of the chosen gains with full time series -----------------------------

def chattering(result, start=WINDOW[0], cutoff_hz=50.0):
    """RMS over t >= start of the Euclidean norm of the torque's part above cutoff_hz
    (zero-phase 2nd-order Butterworth high-pass of the commanded torque), N m."""
    T = result.scenario.control_period
    sos = signal.butter(2, cutoff_hz, "highpass", fs=1.0 / T, output="sos")
    hp = signal.sosfiltfilt(sos, np.asarray(result.tau), axis=0)
    m = np.asarray(result.t) >= start
    return float(np.sqrt(np.mean(np.sum(hp[m] ** 2, axis=1))))


def sliding_variable(result):
    """s of eq. (29) per sample, rebuilt from the log (valid for ideal sensing, where the
    controller's sample is the logged q): s = Q (qd_hat - qd_des + L e) - eta J_phi^T dF."""
    from sensorless import CRSA465, InclinedLine

    sc = result.scenario
    robot = CRSA465()
    surface = InclinedLine(sc.surface.angle_deg, sc.surface.offset)
    T = sc.control_period
    L = np.asarray(sc.controller.L)
    q, q_des, qd_hat = map(np.asarray, (result.q, result.q_des, result.qd_hat))
    qd_des = np.gradient(q_des, T, axis=0)  # quintic reference: central-difference error ~1e-6 rad/s
    dF = np.concatenate([[0.0], np.cumsum(T * (result.lam_hat - result.lam_des))[:-1]])
    s = np.empty_like(q)
    for k in range(len(q)):
        J_phi = surface.J_phi(robot, q[k])
        v = qd_hat[k] - qd_des[k] + L * (q[k] - q_des[k])
        s[k] = v - J_phi * (J_phi @ v) / (J_phi @ J_phi) - sc.controller.eta * J_phi * dF[k]
    return s


def full_metrics(result):
    m = metrics.comparison_metrics(result, WINDOW[0])
    if m["samples"] == 0:  # diverged during the start-up
        return {"J": float("inf")}
    keep = ("rms_force_tracking_N", "max_abs_force_tracking_N", "rms_force_estimation_N",
            "max_abs_force_estimation_N", "mean_force_estimation_N_", "rms_tip_position_error_mm",
            "max_tip_position_error_mm", "rms_torque_Nm", "min_lam_N")
    out = {k: m[k] for k in keep if k in m}
    mask = np.asarray(result.t) >= WINDOW[0]
    out["mean_force_estimation_N"] = float(np.mean((result.lam_hat - result.lam)[mask]))
    out["chattering_Nm"] = chattering(result)
    sc = result.scenario
    ideal = sc.sensing.delay_periods == 0 and not any(sc.sensing.noise_std_deg) and not any(sc.sensing.counts_per_rev)
    if sc.controller.kind == "sliding-mode" and ideal and result.complete:
        s = sliding_variable(result)[mask]
        out["outside_layer_fraction"] = float(np.mean(np.abs(s) > sc.controller.boundary_layer))
        out["max_abs_s_rad_s"] = float(np.max(np.abs(s)))
    out["J"] = (m["rms_force_tracking_N"] + TIP_WEIGHT * m["max_tip_position_error_mm"]
                if result.complete and m["min_lam_N"] > 0 else float("inf"))
    return out


def evaluation(summary, out_dir, log):
    """Default and tuned gains of every method, each evaluated under both conditions."""
    jobs = []
    for method, entry in summary.items():
        gain_sets = {"default": candidates(method)[0]}
        gain_sets.update({f"tuned@{c}": entry["chosen"][c]["gains"] for c in CONDITIONS})
        for label, point in gain_sets.items():
            for cond, extra in CONDITIONS.items():
                for name in SCENARIOS:
                    jobs.append(((method, label, cond, name),
                                 scenarios.load(name, overrides_for(method, point) + extra)))
    for cond, extra in CONDITIONS.items():  # reference, not tuned: ideal velocity and force
        for name in SCENARIOS:
            jobs.append((("oracle", "default", cond, name),
                         scenarios.load(name, ["observer.kind=oracle"] + extra)))
    start = time.perf_counter()
    rows = []
    for i in range(0, len(jobs), 16):
        chunk = jobs[i:i + 16]
        results = simulate_batch([s for _, s in chunk], keep="all", threads=1)
        for (key, _), result in zip(chunk, results):
            rows.append((key, result.complete, full_metrics(result)))
    log(f"evaluation: {len(jobs)} runs in {time.perf_counter() - start:.1f} s")
    cols = ["J", "rms_force_tracking_N", "max_abs_force_tracking_N", "rms_force_estimation_N",
            "max_abs_force_estimation_N", "mean_force_estimation_N", "rms_tip_position_error_mm",
            "max_tip_position_error_mm", "rms_torque_Nm", "chattering_Nm", "min_lam_N", "outside_layer_fraction", "max_abs_s_rad_s"]
    with open(out_dir / "evaluation.csv", "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["method", "gains", "condition", "scenario", "complete"] + cols)
        for key, complete, m in rows:
            w.writerow([*key, str(complete).lower()] + [f"{m.get(c, float('nan')):.6g}" for c in cols])
    write_ranking(summary, rows, out_dir)
    return rows


def write_ranking(summary, rows, out_dir):
    """ranking.md: per condition, methods by tuned J, with default J and per-scenario figures."""
    table = {key: m for key, _, m in rows}
    lines = ["# Ranking after equal-budget tuning (research/comparison/tune.py)", "",
             f"Score J = RMS(lam - lam_des) N + {TIP_WEIGHT:g} N/mm x max tip error mm over "
             f"{WINDOW[0]:g}-{WINDOW[1]:g} s, mean of {' and '.join(SCENARIOS)}. "
             "Figures of the tuned gains per scenario: RMS force tracking N / RMS force "
             "estimation N / max tip error mm / torque chattering N m (RMS of the part above 50 Hz).", ""]
    for cond in CONDITIONS:
        lines += [f"## {cond}", "", "| rank | method | J default | J tuned | tuned gains | "
                  + " | ".join(SCENARIOS) + " |", "|---:|---|---:|---:|---|" + "---:|" * len(SCENARIOS)]
        order = sorted(summary, key=lambda m: summary[m]["chosen"][cond]["J"])
        for rank, method in enumerate(order, 1):
            e = summary[method]["chosen"][cond]
            gains = ", ".join(f"{k} {v:g}" for k, v in e["gains"].items())
            cells = []
            for name in SCENARIOS:
                m = table[(method, f"tuned@{cond}", cond, name)]
                cells.append("diverged" if not math.isfinite(m["J"]) else
                             f"{m['rms_force_tracking_N']:.3f} / {m['rms_force_estimation_N']:.3f} / "
                             f"{m['max_tip_position_error_mm']:.3f} / {m['chattering_Nm']:.3g}")
            lines.append(f"| {rank} | {method} | {e['J_default']:.3f} | {e['J']:.3f} | {gains} | "
                         + " | ".join(cells) + " |")
        lines.append("")
    (out_dir / "ranking.md").write_text("\n".join(lines) + "\n")


def layer_sweep(summary, out_dir, log):
    """Sliding-mode boundary layer Phi from 1e-4 to 0.1 rad/s at the default K_s, on
    paper-fig2-3 under both conditions: fraction of samples outside the layer (ideal only:
    s is rebuilt from the log), sign changes of sat(s/Phi) between -1 and +1, chattering."""
    layers = [float(f"{v:.4g}") for v in np.geomspace(1e-4, 0.1, 10)]
    jobs = []
    for cond, extra in CONDITIONS.items():
        for phi in layers:
            jobs.append((cond, float(phi), scenarios.load(
                "paper-fig2-3", ["controller.kind=sliding-mode", f"controller.boundary_layer={phi!r}"] + extra)))
    results = simulate_batch([j[2] for j in jobs], keep="all", threads=1)
    with open(out_dir / "sliding_mode_layer.csv", "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["condition", "boundary_layer", "complete", "outside_layer_fraction",
                    "full_switches", "max_abs_s_rad_s", "chattering_Nm", "rms_force_tracking_N", "max_tip_position_error_mm"])
        for (cond, phi, _), r in zip(jobs, results):
            m = metrics.comparison_metrics(r, WINDOW[0])
            outside, switches, smax = "", "", ""
            if cond == "ideal" and r.complete:
                s = sliding_variable(r)[np.asarray(r.t) >= WINDOW[0]]
                outside = f"{np.mean(np.abs(s) > phi):.4f}"
                smax = f"{np.max(np.abs(s)):.4g}"
                sat = np.clip(s / phi, -1, 1)
                saturated = np.where(np.abs(sat) >= 1.0, np.sign(sat), 0.0)
                flips = 0
                for j in range(s.shape[1]):
                    seq = saturated[:, j][saturated[:, j] != 0]
                    flips += int(np.sum(seq[1:] != seq[:-1]))
                switches = str(flips)
            w.writerow([cond, f"{phi:.4g}", str(r.complete).lower(), outside, switches, smax,
                        f"{chattering(r):.4g}", f"{m.get('rms_force_tracking_N', float('nan')):.4g}",
                        f"{m.get('max_tip_position_error_mm', float('nan')):.4g}"])
    log(f"sliding-mode layer sweep: {len(jobs)} runs")


HOLDOUT = {"ideal": [("paper-fig4", [])],
           "realistic-sensing": [("paper-fig4", []), ("paper-fig2-3", ["sensing.seed=8"])]}


def holdout(summary, out_dir, log):
    """Default vs tuned gains on runs the search never saw: paper-fig4 (observer model
    'true', the same +/-5 % change) under both conditions, and paper-fig2-3 with another
    noise seed under realistic sensing. holdout.csv; J as in the search (one scenario)."""
    jobs = []
    for method, entry in summary.items():
        for cond, extra in CONDITIONS.items():
            for label, point in (("default", candidates(method)[0]),
                                 (f"tuned@{cond}", entry["chosen"][cond]["gains"])):
                for name, more in HOLDOUT[cond]:
                    jobs.append(((method, label, cond, name + "".join(f" {m}" for m in more)),
                                 scenarios.load(name, overrides_for(method, point) + extra + more)))
    batch = simulate_batch([s for _, s in jobs], keep="metrics", threads=1)
    out = {}
    with open(out_dir / "holdout.csv", "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["method", "gains", "condition", "run", "J", "rms_force_tracking_N",
                    "max_tip_position_error_mm"])
        for i, (key, _) in enumerate(jobs):
            row = batch[i]
            figures = combine_windows(row["windows"]) if row["complete"] else None
            J = score(figures)
            out[key] = J
            w.writerow([*key, f"{J:.6g}"] + ([f"{figures['rms_force_tracking_N']:.6g}",
                                              f"{figures['max_tip_position_error_mm']:.6g}"]
                                             if figures else ["", ""]))
    log(f"held-out runs: {len(jobs)}")
    return out


def ranking(summary, key):
    out = {}
    for cond in CONDITIONS:
        scores = {m: e["chosen"][cond][key] for m, e in summary.items()}
        out[cond] = [{"method": m, key: scores[m]} for m in sorted(scores, key=lambda m: scores[m])]
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="research/comparison/results")
    parser.add_argument("--methods", nargs="*", default=list(SPACES))
    parser.add_argument("--budget", type=int, default=BUDGET, help="for smoke tests only")
    args = parser.parse_args(argv)
    globals()["BUDGET"] = args.budget
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    log = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731
    summary = {m: search(m, out_dir, log) for m in args.methods}
    rows = evaluation(summary, out_dir, log)
    layer_sweep(summary, out_dir, log)
    holdout(summary, out_dir, log)
    doc = {
        "what": "tuning searches of issue 17 (research/comparison/tune.py)",
        "command": "python research/comparison/tune.py --out research/comparison/results",
        "score": ("J = mean over scenarios of RMS(lam - lam_des) [N] + "
                  f"{TIP_WEIGHT:g} N/mm * max tip error [mm], both over t in [{WINDOW[0]:g}, {WINDOW[1]:g}] s; "
                  "inf if a run diverges, loses contact or is refused"),
        "scenarios": list(SCENARIOS),
        "conditions": {c: o for c, o in CONDITIONS.items()},
        "pairing": ("estimators with adaptive-hybrid at spec §8 gains; controllers with GPI k=2, "
                    "omega0 = 50 rad/s (compare's default matrix)"),
        "budget_per_method": BUDGET, "seed": SEED,
        "methods": summary,
        "ranking_tuned": ranking(summary, "J"),
        "ranking_default": ranking(summary, "J_default"),
    }
    (out_dir / "tuned.json").write_text(json.dumps(doc, indent=1, default=float) + "\n")
    log(f"wrote {out_dir}/tuned.json")
    for cond in CONDITIONS:
        log(f"[{cond}] method: J default -> tuned (gains)")
        for item in doc["ranking_tuned"][cond]:
            e = summary[item["method"]]["chosen"][cond]
            log(f"  {item['method']:16s} {e['J_default']:.4g} -> {e['J']:.4g}  {e['gains']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
