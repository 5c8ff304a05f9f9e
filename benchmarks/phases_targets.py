"""The targets of a task of phases on a465-approach-line (docs/tasks.md): touch detection
over approach speeds 1-5 cm/s and surface stiffness 1e4-1e6 N/m, ideal and paper-realistic
sensing, then the full task at 2 cm/s on 1e5 N/m with and without a 5 mm / 2 deg surface
error and on a plant with unmodelled drives; then panda-approach-wipe (the arm in 3-D on
its table) ideal, with the table 5 mm off its nominal height (both ways) and on a plant
with unmodelled drives (--panda: that part only).

Two reference figures beside the targets: what the paper's controller without phases
achieves on paper-realistic itself (the force window statistic of the phased task, from
0.5 s on: the sensing's own bound), and the detection bound of the encoders (`bound`:
the matched-filter signal-to-noise ratio that the first 10 ms of a contact can give).

    PYTHONPATH=src python benchmarks/phases_targets.py [--out benchmarks/phases_targets.json]
    PYTHONPATH=src python benchmarks/phases_targets.py --panda
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import json

import numpy as np

from sensorless import scenarios
from sensorless.phase_metrics import phase_figures, torque_steps
from sensorless.simulate import simulate


def realistic(sc):
    """sc with paper-realistic's sensing, actuation, model error, joint friction and
    nominal observer model; the acceleration detector off (the encoders are too coarse)."""
    pr = scenarios.load("paper-realistic")
    return dc.replace(sc, sensing=pr.sensing, actuation=pr.actuation, model_error=pr.model_error,
                      observer=dc.replace(sc.observer, model="nominal"),
                      controller=dc.replace(sc.controller, accel_threshold=0.0),
                      plant=dc.replace(sc.plant, joint_coulomb=pr.plant.joint_coulomb,
                                       joint_friction_speed=pr.plant.joint_friction_speed))


def contact(sc, stiffness, speed, height=0.02, extra=0.3):
    """sc on a surface of `stiffness` (damping ratio about 0.35 on ~5 kg, as
    paper-realistic's), approached from `height` at `speed`, run until `extra` s after the
    nominal contact."""
    damping = 0.7 * float(np.sqrt(5.0 * stiffness))
    substeps = 4 if stiffness <= 1e5 else 8
    return dc.replace(sc, duration=round(height / speed + sc.controller.ramp_time + extra, 3),
                      controller=dc.replace(sc.controller, start_height=height,
                                            approach_speed=speed),
                      plant=dc.replace(sc.plant, substeps=substeps, contact=dc.replace(
                          sc.plant.contact, stiffness=stiffness, damping=damping)))


def surface_error(sc, offset=0.005, tilt=2.0):
    return dc.replace(sc, surface=dc.replace(sc.surface, offset_error=offset,
                                             tilt_error_deg=tilt, error_pivot=0.35))


def unmodelled_drives(sc):
    """Armature and damping in the plant that the model lacks (the orders of the A465's
    rotor inertias through its 100:1 drives and of their viscous losses)."""
    return dc.replace(sc, plant=dc.replace(sc.plant, unmodelled=dc.replace(
        sc.plant.unmodelled, armature=[0.05, 0.05, 0.01], damping=[0.5, 0.5, 0.1])))


def panda_drives(sc):
    """The Panda's unmodelled drives, as panda-table-circle-drives: armature 0.1 kg m^2
    and viscous damping 1 N m s/rad per joint, in the plant only."""
    return dc.replace(sc, plant=dc.replace(sc.plant, unmodelled=dc.replace(
        sc.plant.unmodelled, armature=0.1, damping=1.0)))


def plane_offset(sc, offset):
    return dc.replace(sc, surface=dc.replace(sc.surface, offset_error=offset))


def panda_tasks():
    """{name: figures} of panda-approach-wipe, ideal, with the table off by +-5 mm and on
    the plant with unmodelled drives."""
    base = scenarios.load("panda-approach-wipe")
    out = {}
    for name, sc in (("ideal", base), ("table 5 mm higher", plane_offset(base, 0.005)),
                     ("table 5 mm lower", plane_offset(base, -0.005)),
                     ("unmodelled drives", panda_drives(base)),
                     ("unmodelled drives + table 5 mm lower",
                      panda_drives(plane_offset(base, -0.005)))):
        f = figures(sc)
        out[name] = f
        print("panda-approach-wipe", name,
              {k: (round(v, 3) if isinstance(v, float) else v) for k, v in f.items()}, flush=True)
    return out


def paper_realistic_force_error(settle=0.5):
    """max |lam - lam_d| of paper-realistic (the paper's controller, no phases: the tool
    starts on the surface at lam_d) from `settle` s on, the window of the phased target."""
    r = simulate(scenarios.load("paper-realistic"))
    after = np.asarray(r.t) >= settle
    return float(np.max(np.abs(np.asarray(r.lam)[after] - np.asarray(r.lam_des)[after])))


def _run_with_trace(sc):
    """(lam, the controller's per-step trace) of a phased run."""
    from sensorless.loop import closed_loop
    from sensorless.simulate import prepare_with_arguments, _pack

    prep, args = prepare_with_arguments(sc, keep=True)
    n_done, status, _ = closed_loop(args)
    r = _pack(prep, args.logs, args.stats, n_done, status, -1, True)
    return np.asarray(r.lam), args.controller.trace[:n_done].copy()


def detection_bound(base, within_ms=10, samples=3):
    """{grid point: signal-to-noise ratio} of the best detector the encoders allow: a
    matched filter that knows the contact's onset and the shape of its deviation.

    The deviation is the measured height's departure from free motion in the ideal run
    (its last 20 free samples extrapolated linearly), over the plant samples that a
    confirmation `within_ms` after the first contact can have seen (one period of delay,
    `samples` - 1 for the confirmation); the noise is paper-realistic's white height noise
    in free motion (the first difference of the residual over sqrt 2). A test whose false
    alarms stay below one in a run needs about 5 (its threshold is sqrt 30 = 5.5)."""
    from sensorless import phases as ph

    lam, trace = _run_with_trace(contact(realistic(base), 1e5, 0.02))
    first = int(np.flatnonzero(lam > 0.0)[0])
    free = trace[300:first, ph.T_MEASURED] - trace[300:first, ph.T_HEIGHT]
    sigma = float(np.std(np.diff(free)) / np.sqrt(2.0))
    seen = within_ms - (samples - 1) - 1  # the last plant sample a flag in time has seen
    out = {"noise_m": sigma}
    for stiffness in (1e4, 1e5, 1e6):
        for speed in (0.01, 0.02, 0.05):
            lam, trace = _run_with_trace(contact(base, stiffness, speed))
            c = int(np.flatnonzero(lam > 0.0)[0])
            r = trace[:, ph.T_MEASURED] - trace[:, ph.T_HEIGHT]
            j = np.arange(-20, 0)
            a, b = np.polyfit(j, r[c + j], 1)
            m = np.arange(0, seen + 1)
            dev = r[c + m] - (a * m + b)
            out[f"k={stiffness:g} v={speed:g}"] = float(np.sqrt(np.sum(dev ** 2)) / sigma)
    return out


def figures(sc):
    r = simulate(sc)
    f = phase_figures(r)
    f.update(torque_steps(r), complete=r.complete)
    return f


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", default=None)
    parser.add_argument("--quick", action="store_true", help="only the full tasks")
    parser.add_argument("--panda", action="store_true", help="only panda-approach-wipe")
    args = parser.parse_args()
    if args.panda:
        out = {"panda-approach-wipe": panda_tasks()}
        if args.out:
            with open(args.out, "w") as fh:
                json.dump(out, fh, indent=1)
        return
    base = scenarios.load("a465-approach-line")
    out = {"detection": {}, "task": {}}
    out["paper-realistic without phases: max |lam - lam_d| from 0.5 s"] = \
        paper_realistic_force_error()
    print("paper-realistic without phases", out[
        "paper-realistic without phases: max |lam - lam_d| from 0.5 s"], flush=True)
    if not args.quick:
        out["detection bound (SNR within 10 ms)"] = detection_bound(base)
        print("detection bound", out["detection bound (SNR within 10 ms)"], flush=True)
        for sensing, sc in (("ideal", base), ("paper-realistic", realistic(base))):
            for stiffness in (1e4, 1e5, 1e6):
                for speed in (0.01, 0.02, 0.05):
                    f = figures(contact(sc, stiffness, speed))
                    out["detection"][f"{sensing} k={stiffness:g} v={speed:g}"] = f
                    print(sensing, f"k={stiffness:g} v={speed:g}", "detection",
                          f["detection_ms"], "ms; false touch", f["false_touch"], flush=True)
    for name, sc in (("ideal", base), ("surface error 5 mm / 2 deg", surface_error(base)),
                     ("surface error -5 mm / -2 deg", surface_error(base, -0.005, -2.0)),
                     ("unmodelled drives", unmodelled_drives(base)),
                     ("unmodelled drives + surface error", unmodelled_drives(surface_error(base))),
                     ("paper-realistic", realistic(base)),
                     ("paper-realistic + surface error", realistic(surface_error(base)))):
        f = figures(sc)
        out["task"][name] = f
        print(name, {k: (round(v, 3) if isinstance(v, float) else v) for k, v in f.items()},
              flush=True)
    out["panda-approach-wipe"] = panda_tasks()
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
