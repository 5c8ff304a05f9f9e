"""Tuned baselines for `sensorless compare`: every method's gains by the same search.

    python -m sensorless.tuning --out src/sensorless/tuning/presets.json

(BUDGET x 4 runs of 10 s per method, 1,024 runs for the 8 methods of TUNED: 596 s measured
on the shared 2-core machine, compilation included). Each method is one
estimator (run with the paper's `adaptive-hybrid` at its spec §8 gains) or one controller
(run with the paper's GPI k = 2 at omega0 = 50 rad/s), as in compare's default matrix; the
paper's own observer and controller are tuned under the same rules as the baselines. For
every method BUDGET gain sets are evaluated: the method's default (the equal-gain row of
compare) plus BUDGET - 1 points of a seeded Latin hypercube in log space over SPACES (a
log-spaced grid for a one-gain method). Every gain set runs on both SCENARIOS under both
sensing CONDITIONS (compare's `ideal` and `paper-realistic`), with ONE force recovery for
every estimator (RECOVERY, compare's default), and is scored by

    J = mean over the 2 scenarios x 2 conditions of
        [ RMS(lam - lam_des) (N) + 1 N/mm x max tip error (mm) ],  both over t >= 0.5 s

(tip error: the Euclidean distance of the tool point from its reference, as everywhere);
a run that diverges, loses contact (lam <= 0 at a sample after 0.5 s) or is refused by the
package scores inf and still counts in the budget. The chosen gains are the argmin; they
are written as compare's presets NAME@tuned (presets.json, read by `load_presets`).

The sliding-mode controller searches only boundary layers its sliding variable leaves
(Phi <= 5e-3 rad/s; with wider layers s never leaves the layer on these scenarios, so the
law never switches and is the paper's law plus damping: docs/comparison-method.md) and
keeps its switching gain K_s at the kind's bound on the unmodelled torque (with a smaller
K_s the term stops switching too); it searches the layer and K_d. The chosen layer's
switching and torque chattering are measured and reported in presets.json.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

PRESETS = Path(__file__).with_name("presets.json")
SCENARIOS = ("paper-fig2-3", "paper-fig4-nominal-observer")
CONDITIONS = ("ideal", "paper-realistic")
RECOVERY = "eq25"  # compare.DEFAULT_RECOVERY: one recovery for every estimator row
START = 0.5  # s: compare.STARTUP
TIP_WEIGHT = 1.0  # N per mm: 1 mm of peak tip error counts like 1 N of RMS force error
BUDGET = 32  # gain sets per method, default included (x 4 runs)
SEED = 17  # the number
PAPER_K_D = (20.0, 10.0, 2.0)  # spec §8
PAPER_K_S = (2.0, 1.0, 0.2)  # sliding_mode.SlidingModeConfig.switching_gain


def _scaled(base):
    return lambda v: [round(b * v, 6) for b in base]


def _law_gains(force_gain):
    """K_d (scaled from the paper's), L, and the force gain of the paper's law's family."""
    return [("K_d_scale", 0.5, 16.0, 1.0, "K_d", _scaled(PAPER_K_D)),
            ("L", 5.0, 80.0, 20.0, "L", lambda v: [v] * 3),
            force_gain,
            ("mu", 1.0, 100.0, 10.0, "mu", float)]


# method -> (section, fixed settings, gains: (name, low, high, default, field, value -> field value))
SPACES = {
    "adaptive-hybrid": ("controller", {"kind": "adaptive-hybrid"},
                        _law_gains(("eta", 0.002, 0.2, 0.02, "eta", float))),
    "fixed-parameter": ("controller", {"kind": "fixed-parameter"},
                        _law_gains(("eta", 0.002, 0.2, 0.02, "eta", float))),
    "gpi-rejection": ("controller", {"kind": "gpi-rejection"},
                      _law_gains(("eta", 0.002, 0.2, 0.02, "eta", float))),
    "pd-pi": ("controller", {"kind": "pd-pi"},
              _law_gains(("force_kp", 0.05, 4.0, 0.5, "force_kp", float))),
    # K_s stays the kind's bound on the unmodelled torque (a design requirement, not a knob:
    # lowered, the term stops switching); the layer and the damping are searched
    "sliding-mode": ("controller", {"kind": "sliding-mode", "switching_gain": PAPER_K_S},
                     [("K_d_scale", 0.5, 16.0, 1.0, "K_d", _scaled(PAPER_K_D)),
                      ("boundary_layer", 1e-4, 5e-3, 5e-3, "boundary_layer", float)]),
    "momentum": ("observer", {"kind": "momentum"},
                 [("momentum_gain", 20.0, 900.0, 100.0, "momentum_gain", float),
                  ("cutoff", 20.0, 2000.0, 200.0, "cutoff", float)]),
    "high-gain": ("observer", {"kind": "high-gain"},
                  [("epsilon", 6e-4, 2e-2, 2e-3, "epsilon", float)]),
    **{f"gpi-k{k}": ("observer", {"kind": "gpi", "order": k},
                     [("omega0", 10.0, 1000.0, 50.0, "omega0", float)]) for k in (1, 2, 3, 4)},
}


# the methods with a preset: every baseline and the paper's own observer and controller
# (fixed-parameter and gpi-rejection are ablations of the paper's law at its gains, gpi-k4
# is by name only: searchable with --methods, not tuned by default)
TUNED = ("adaptive-hybrid", "pd-pi", "sliding-mode", "momentum", "high-gain", "gpi-k1",
         "gpi-k2", "gpi-k3")


def load_presets(path=PRESETS) -> dict:
    """{'note': ..., 'estimators': {name: {'settings': ...}}, 'controllers': {...}} as
    written by `main`; empty if the file is absent."""
    path = Path(path)
    if not path.exists():
        return {}
    return json.loads(path.read_text(encoding="utf-8"))


def candidates(method, budget=BUDGET, seed=SEED) -> list[dict]:
    """`budget` gain sets: the default first, then a seeded log-space design."""
    from scipy.stats import qmc

    gains = SPACES[method][2]
    low = np.log([g[1] for g in gains])
    high = np.log([g[2] for g in gains])
    default = {g[0]: g[3] for g in gains}
    if budget <= 1:
        return [default]
    if len(gains) == 1:
        unit = np.linspace(0.0, 1.0, budget - 1)[:, None]
    else:
        unit = qmc.LatinHypercube(d=len(gains), seed=seed).random(budget - 1)
    points = np.exp(low + unit * (high - low))
    return [default] + [{g[0]: float(f"{v:.4g}") for g, v in zip(gains, row)} for row in points]


def settings_for(method, point) -> dict:
    """The config fields (kind first) of `method` at the gain set `point`."""
    section, fixed, gains = SPACES[method]
    out = dict(fixed)
    for name, _, _, _, field, make in gains:
        out[field] = make(point[name])
    if section == "observer" and fixed["kind"] != "oracle":
        out["force_recovery"] = RECOVERY
    return out


def scenario(method, point, scenario_name, condition, duration=None):
    """The run of `method` at `point` on `scenario_name` under sensing `condition`."""
    import dataclasses

    from .. import compare, scenarios
    from ..kinds import with_kind

    base = scenarios.load(scenario_name)
    if duration is not None:
        base = dataclasses.replace(base, duration=duration)
    section, _, _ = SPACES[method]
    settings = {k: tuple(v) if isinstance(v, list) else v
                for k, v in settings_for(method, point).items()}
    kind = settings.pop("kind")
    paper_e = dict(compare.estimators()[compare.PAPER_ESTIMATOR])
    other = {}
    if section == "observer":
        other["observer"] = with_kind(base.observer, kind, **settings)
        other["controller"] = with_kind(base.controller, compare.PAPER_CONTROLLER)
    else:
        e_kind = paper_e.pop("kind")
        other["observer"] = with_kind(base.observer, e_kind, force_recovery=RECOVERY, **paper_e)
        other["controller"] = with_kind(base.controller, kind, **settings)
    other["sensing"] = compare.sensing_for(base, condition)
    return dataclasses.replace(base, **other)


def figures_of(row, start=START):
    """RMS force tracking, max tip error and min lam over t >= start from the streamed spec
    windows of a BatchMetrics member (the windows starting at or after `start`)."""
    rows = [w for w in row["windows"] if w["window"][0] >= start and w.get("samples", 0) > 0]
    if not row["complete"] or not rows:
        return None
    count = sum(w["samples"] for w in rows)
    return {"rms_force_tracking_N": float(np.sqrt(sum(w["rms_force_tracking_N"] ** 2 * w["samples"]
                                                      for w in rows) / count)),
            "max_tip_position_error_mm": max(w["max_tip_position_error_mm"] for w in rows),
            "min_lam_N": min(w["min_lam_N"] for w in rows)}


def run_score(figures) -> float:
    """J of one run: RMS(lam - lam_des) + TIP_WEIGHT x max tip error; inf if it diverged,
    lost contact or was refused."""
    if figures is None or not figures["min_lam_N"] > 0:
        return math.inf
    return figures["rms_force_tracking_N"] + TIP_WEIGHT * figures["max_tip_position_error_mm"]


def evaluate(method, point, scenario_names=SCENARIOS, conditions=CONDITIONS, duration=None):
    """(J, {condition/scenario: J of the run}) of one gain set."""
    from .. import ConfigError, simulate_batch

    keys = [(c, s) for c in conditions for s in scenario_names]
    try:
        members = [scenario(method, point, s, c, duration) for c, s in keys]
        batch = simulate_batch(members, keep="metrics")
        per_run = {f"{c}/{s}": run_score(figures_of(batch[i])) for i, (c, s) in enumerate(keys)}
    except ConfigError:  # the package refuses this gain set: it counts in the budget
        per_run = {f"{c}/{s}": math.inf for c, s in keys}
    return float(np.mean(list(per_run.values()))), per_run


def search(method, budget=BUDGET, **kwargs) -> dict:
    """Evaluate `budget` gain sets of `method`; the chosen one minimises J."""
    points = candidates(method, budget)
    scored = [evaluate(method, p, **kwargs) for p in points]
    scores = [j for j, _ in scored]
    best = int(np.argmin(scores))
    section, fixed, gains = SPACES[method]
    return {"section": section, "settings": settings_for(method, points[best]),
            "gains": points[best], "index": best, "J": scores[best], "J_default": scores[0],
            "J_per_run": scored[best][1], "J_default_per_run": scored[0][1],
            "finite": int(sum(math.isfinite(j) for j in scores)), "budget": len(points),
            "space": [{"gain": g[0], "low": g[1], "high": g[2], "default": g[3]} for g in gains],
            "at_bound": [g[0] for g in gains if best and points[best][g[0]] in
                         (float(f"{g[1]:.4g}"), float(f"{g[2]:.4g}"))],
            "evaluated": [{"gains": p, "J": j} for p, j in zip(points, scores)]}


def sliding_variable(result):
    """s of eq. (29) per sample, rebuilt from the log of an ideal-sensing run (where the
    controller's sample is the logged q): s = Q (qd_hat - qd_des + L e) - eta J_phi^T dF.
    Analysis only (it reads the logged run, not the loop)."""
    from ..robots import get_robot

    sc = result.scenario
    robot = get_robot(sc.robot)
    surface = sc.surface.build()
    T = sc.control_period
    L = np.asarray(sc.controller.L, float)
    q, q_des, qd_hat = map(np.asarray, (result.q, result.q_des, result.qd_hat))
    qd_des = np.gradient(q_des, T, axis=0)  # quintic reference: central-difference error ~1e-6 rad/s
    dF = np.concatenate([[0.0], np.cumsum(T * (result.lam_hat - result.lam_des))[:-1]])
    s = np.empty_like(q)
    for k in range(len(q)):
        J_phi = surface.J_phi(robot, q[k])
        v = qd_hat[k] - qd_des[k] + L * (q[k] - q_des[k])
        s[k] = v - J_phi * (J_phi @ v) / (J_phi @ J_phi) - sc.controller.eta * J_phi * dF[k]
    return s


def switching(method, point, scenario_name="paper-fig2-3", duration=None) -> dict:
    """Of a sliding-mode gain set on `scenario_name` (ideal sensing), over t >= START: the
    fraction of samples with |s_i| outside the layer, the sign switches of the saturated
    term, and the torque chattering (compare.chattering)."""
    from .. import compare
    from ..simulate import simulate

    result = simulate(scenario(method, point, scenario_name, "ideal", duration), check=False)
    if not result.complete:
        return {"complete": False, "status": result.status}
    phi = result.scenario.controller.boundary_layer
    s = sliding_variable(result)[np.asarray(result.t) >= START]
    sat = np.clip(s / phi, -1.0, 1.0)
    full = np.where(np.abs(sat) >= 1.0, np.sign(sat), 0.0)
    flips = sum(int(np.sum(seq[1:] != seq[:-1])) for seq in (full[:, j][full[:, j] != 0]
                                                              for j in range(s.shape[1])))
    return {"complete": True, "boundary_layer_rad_s": phi,
            "outside_layer_fraction": float(np.mean(np.abs(s) > phi)),
            "max_abs_s_rad_s": float(np.max(np.abs(s))), "full_switches": flips,
            "chattering_Nm": compare.chattering(result, START),
            "rms_force_tracking_N": float(np.sqrt(np.mean((result.lam - result.lam_des)
                                                          [np.asarray(result.t) >= START] ** 2)))}


def note(doc) -> str:
    """The one paragraph compare prints about the @tuned rows."""
    return (f"gains from `python -m sensorless.tuning` ({doc['budget']} gain sets per method, "
            f"default included, each run on {' and '.join(doc['scenarios'])} under "
            f"{' and '.join(doc['conditions'])} sensing with force recovery "
            f"`{doc['recovery']}`; chosen by the lowest mean J = RMS(λ − λ_d) N + "
            f"{doc['tip_weight']:g} N/mm × max tip error mm over t ≥ {doc['start']:g} s; "
            "docs/comparison.md).")


def main(argv=None) -> int:
    import argparse
    import sys
    import time

    parser = argparse.ArgumentParser(prog="python -m sensorless.tuning",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(PRESETS), help="presets file to write "
                        "(default: the package's own, which compare reads)")
    parser.add_argument("--methods", nargs="+", default=list(TUNED), choices=list(SPACES))
    parser.add_argument("--budget", type=int, default=BUDGET, help=f"gain sets per method (default {BUDGET})")
    parser.add_argument("--duration", type=float, default=None,
                        help="shorten every run (s; for smoke tests only: the presets are tuned at full length)")
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    args = parser.parse_args(argv)
    log = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731
    doc = {"what": "tuned presets of sensorless compare (NAME@tuned)",
           "command": "python -m sensorless.tuning --out src/sensorless/tuning/presets.json",
           "budget": args.budget, "seed": SEED, "scenarios": args.scenarios,
           "conditions": list(CONDITIONS), "recovery": RECOVERY, "start": START,
           "tip_weight": TIP_WEIGHT, "duration": args.duration,
           "pairing": "estimators with adaptive-hybrid at spec §8 gains; controllers with "
                      "GPI k = 2, omega0 = 50 rad/s",
           "estimators": {}, "controllers": {}}
    start = time.perf_counter()
    for method in args.methods:
        t0 = time.perf_counter()
        found = search(method, args.budget, scenario_names=tuple(args.scenarios),
                       duration=args.duration)
        doc["estimators" if found["section"] == "observer" else "controllers"][method] = found
        log(f"{method:16s} J {found['J_default']:.4f} -> {found['J']:.4f} "
            f"({found['finite']}/{found['budget']} finite, {time.perf_counter() - t0:.1f} s) "
            f"{found['gains']}")
    if "sliding-mode" in doc["controllers"]:
        sm = doc["controllers"]["sliding-mode"]
        sm["switching"] = {
            "tuned": switching("sliding-mode", sm["gains"], args.scenarios[0], args.duration),
            "default": switching("sliding-mode", candidates("sliding-mode", 1)[0],
                                 args.scenarios[0], args.duration),
            "equal_gain_kind_default": switching(
                "sliding-mode", {"K_d_scale": 1.0, "boundary_layer": 0.05},
                args.scenarios[0], args.duration)}
    doc["runtime_s"] = time.perf_counter() - start
    doc["note"] = note(doc)
    Path(args.out).write_text(json.dumps(doc, indent=1, default=float) + "\n", encoding="utf-8")
    log(f"wrote {args.out} in {doc['runtime_s']:.0f} s")
    return 0
