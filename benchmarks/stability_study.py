"""The stability check's verdict against the simulation on a random study.

    python benchmarks/stability_study.py [--members 100] [--seed 24] [--out benchmarks/stability_study.json]

Each member is one arm's scenario (the A465 of paper-fig2-3, the Panda of
panda-table-circle, the UR5 of ur5-table-circle, the Kinova Jaco2 of kinova-table-circle),
10 s, with random gains (the designed or
spec gains scaled: K_d x 0.2-100 or the per-joint rule K_d = 25 1/s x H_jj, L x 0.25-8,
omega0 x 0.3-4, Gamma^-1 x 0.01-100 or off) and a plant with random drive armature
(0-0.2 kg m^2) and viscous damping (0-2 N m s/rad) per joint that the model does not
have. The check (`stability.check`) says stable or unstable. The simulation (check=False)
is unstable if it diverges (non-finite, a joint faster than plant.max_joint_speed, a force
beyond plant.max_force) or if its joint error grows at rest: max abs(q - q_des) over
9-10 s above 1e-6 rad and more than GROWTH_RATIO times that over 6-7 s (a growth rate
above ln(GROWTH_RATIO) / 3 s = 0.1 1/s: a mode growing more slowly from the start-up's
excitation shows in neither within 10 s). The result JSON lists every member and the
agreement; the check's time per member is its wall time on this host (load printed).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from sensorless import scenarios, stability
from sensorless.simulate import prepare, simulate

ARMS = ("paper-fig2-3", "panda-table-circle", "ur5-table-circle", "kinova-table-circle")
DURATION = 10.0
GROWTH_RATIO = 1.35  # error at 9-10 s over that at 6-7 s: growth rate ln(1.35) / 3 s = 0.1 1/s
GROWTH_FLOOR = 1e-6  # rad: errors below this are round-off, not a mode


def log_uniform(rng, low, high):
    return float(np.exp(rng.uniform(np.log(low), np.log(high))))


def member(rng, index):
    """(scenario, settings) of one member."""
    arm = ARMS[index % len(ARMS)]
    base = dataclasses.replace(scenarios.load(arm), duration=DURATION)
    resolved = prepare(base)  # the designed (or spec) gains of the arm as shipped
    sc = resolved.scenario
    c, o = sc.controller, sc.observer
    settings = {"arm": arm}
    K_d = np.asarray(c.K_d, float)
    if rng.uniform() < 0.25:  # the per-joint rule 25 1/s x H_jj the 3-D arms shipped with
        H0 = resolved.robot.H(resolved.references.q_des[0], resolved.p_believed)
        K_d = 25.0 * np.diag(H0).copy()
        settings["K_d"] = "25 H_jj"
    else:
        scale = log_uniform(rng, 0.2, 100.0)
        K_d = K_d * scale
        settings["K_d"] = f"x {scale:.3g}"
    L_scale = log_uniform(rng, 0.25, 8.0)
    omega_scale = log_uniform(rng, 0.3, 4.0)
    gamma_scale = 0.0 if rng.uniform() < 0.2 else log_uniform(rng, 0.01, 100.0)
    armature = float(rng.choice([0.0, log_uniform(rng, 0.005, 0.2)]))
    damping = float(rng.choice([0.0, rng.uniform(0.0, 2.0)]))
    settings.update(L=f"x {L_scale:.3g}", omega0=round(o.omega0 * omega_scale, 3),
                    Gamma_inv=f"x {gamma_scale:.3g}", armature=round(armature, 4),
                    damping=round(damping, 4))
    K_value = (tuple(map(tuple, K_d.tolist())) if K_d.ndim == 2 else tuple(K_d.tolist()))
    controller = dataclasses.replace(
        c, K_d=K_value, L=tuple((np.asarray(c.L) * L_scale).tolist()),
        Gamma_inv=tuple((np.asarray(c.Gamma_inv) * gamma_scale).tolist()))
    observer = dataclasses.replace(o, omega0=settings["omega0"])
    plant = dataclasses.replace(sc.plant, unmodelled=dataclasses.replace(
        sc.plant.unmodelled, armature=armature, damping=damping))
    return dataclasses.replace(sc, controller=controller, observer=observer, plant=plant), settings


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--members", type=int, default=100)
    parser.add_argument("--seed", type=int, default=24)
    parser.add_argument("--out", default=str(Path(__file__).with_name("stability_study.json")))
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    rows = []
    for i in range(args.members):
        sc, settings = member(rng, i)
        start = time.perf_counter()
        try:
            report = stability.check_prepared(prepare(sc))
        except Exception as exc:  # a member the loader refuses is reported, not hidden
            rows.append({**settings, "refused": str(exc)})
            print(i, "refused:", exc, flush=True)
            continue
        seconds = time.perf_counter() - start
        run = simulate(sc, check=False)
        worst = report.worst.growing
        ratio = None
        if run.complete:
            error = np.max(np.abs(np.asarray(run.q) - np.asarray(run.q_des)), axis=1)
            early = error[(run.t >= 6.0) & (run.t < 7.0)].max()
            late = error[run.t >= 9.0].max()
            ratio = float(late / early) if early > 0 else float("inf")
        grows = ratio is not None and ratio > GROWTH_RATIO and late > GROWTH_FLOOR
        sim_stable = run.complete and not grows
        row = {**settings, "check_stable": report.stable, "growth_rate": worst.rate,
               "frequency_Hz": worst.frequency, "joints": [j + 1 for j in worst.joints],
               "simulation_complete": run.complete, "status": run.status,
               "error_growth_ratio": ratio, "simulation_stable": sim_stable,
               "check_seconds": seconds, "agree": report.stable == sim_stable}
        rows.append(row)
        print(i, settings["arm"], "check", "stable" if report.stable else "UNSTABLE",
              f"{worst.rate:+.3g}/s", "sim", ("complete" if run.complete else run.status[:40]),
              "" if ratio is None else f"growth x{ratio:.3g}",
              "" if row["agree"] else "DISAGREE", flush=True)
    judged = [r for r in rows if "agree" in r]
    diverged = [r for r in judged if not r["simulation_stable"]]
    summary = {
        "members": len(rows), "judged": len(judged),
        "agreement": sum(r["agree"] for r in judged) / max(1, len(judged)),
        "unstable_in_simulation": len(diverged),
        "diverging": sum(not r["simulation_complete"] for r in judged),
        "unstable_predicted": sum(not r["check_stable"] for r in diverged),
        "diverging_predicted": sum(not r["check_stable"] for r in judged if not r["simulation_complete"]),
        "false_alarms": sum((not r["check_stable"]) and r["simulation_stable"] for r in judged),
        "check_seconds_median": float(np.median([r["check_seconds"] for r in judged])) if judged else None,
        "load_average": os.getloadavg()[0], "seed": args.seed, "duration_s": DURATION,
        "growth_tolerance": stability.GROWTH_TOL,
        "amplification_tolerance": stability.AMPLIFICATION,
    }
    Path(args.out).write_text(json.dumps({"summary": summary, "members": rows}, indent=1) + "\n")
    print(json.dumps(summary, indent=1))
    return 0 if summary["agreement"] >= 0.95 and summary["diverging_predicted"] == summary["diverging"] else 1


if __name__ == "__main__":
    sys.exit(main())
