"""The targets of a task of phases on arms in 3-D and on MuJoCo (docs/tasks.md):
panda-approach-wipe with its table tilted 2 deg and 5 mm off (about the wipe's normal
axis, and about an axis 45 deg to it), ur5-approach-sphere (the sphere 5 mm off), each
ideal and with unmodelled drives, and a465-approach-line and panda-approach-wipe with
MuJoCo as the plant. One line of figures per run (phase_metrics.phase_figures).

    PYTHONPATH=src python benchmarks/phases3d_targets.py [--out FILE] [--no-mujoco] [--cylinder]

--cylinder adds the UR5 on a cylinder (ur5-approach-sphere with its sphere replaced by a
horizontal cylinder of the same radius and the arc by a helix, cylinder-helix: -0.05
turns rising 0.5 m a turn), which compiles a loop of its own (about 15 min on a loaded
host).
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import json

from sensorless import scenarios

from phases_targets import figures  # the same figures of one run as the A465's benchmark


def drives(sc):
    """Armature 0.1 kg m^2 and damping 1 N m s/rad per joint in the plant only (as
    panda-table-circle-drives)."""
    return dc.replace(sc, plant=dc.replace(sc.plant, unmodelled=dc.replace(
        sc.plant.unmodelled, armature=0.1, damping=1.0)))


def tilted(sc, degrees=2.0, axis=(1.0, 0.0, 0.0), offset=0.005):
    return dc.replace(sc, surface=dc.replace(sc.surface, tilt_error_deg=degrees,
                                             tilt_axis=axis, offset_error=offset))


def uncorrected(sc):
    return dc.replace(sc, controller=dc.replace(sc.controller, correct_surface=False))


def mujoco(sc):
    return dc.replace(sc, plant=dc.replace(sc.plant, engine="mujoco"))


def cylinder():
    from sensorless.surfaces_spatial import CylinderConfig
    from sensorless.tasks_spatial import CylinderHelix

    sc = scenarios.load("ur5-approach-sphere")
    surface = CylinderConfig(point=(0.45, 0.0, 0.0), direction=(0.0, 1.0, 0.0), radius=0.25)
    task = CylinderHelix(start=(0.35, 0.0, 0.3), turns=-0.05, rise=0.5, duration=4.0,
                         orientation="held", q_start_deg=sc.task.q_start_deg)
    return dc.replace(sc, surface=surface, task=task)


def runs(with_mujoco=True):
    panda = scenarios.load("panda-approach-wipe")
    sphere = scenarios.load("ur5-approach-sphere")
    out = [("panda-approach-wipe", "ideal", panda),
           ("panda-approach-wipe", "unmodelled drives", drives(panda)),
           ("panda-approach-wipe", "+5 mm, 2 deg about x", tilted(panda)),
           ("panda-approach-wipe", "-5 mm, -2 deg about x", tilted(panda, -2.0, offset=-0.005)),
           ("panda-approach-wipe", "+5 mm, 2 deg about x, drives", drives(tilted(panda))),
           ("panda-approach-wipe", "+5 mm, 2 deg about (1, 1, 0)", tilted(panda, axis=(1.0, 1.0, 0.0))),
           ("panda-approach-wipe", "+5 mm, 2 deg about (1, 1, 0), drives",
            drives(tilted(panda, axis=(1.0, 1.0, 0.0)))),
           ("panda-approach-wipe", "+5 mm, 2 deg about (1, 1, 0), not corrected",
            uncorrected(tilted(panda, axis=(1.0, 1.0, 0.0)))),
           ("ur5-approach-sphere", "sphere 5 mm off", sphere),
           ("ur5-approach-sphere", "sphere 5 mm off, drives", drives(sphere)),
           ("ur5-approach-sphere", "sphere where the model says",
            dc.replace(sphere, surface=dc.replace(sphere.surface, offset_error=0.0)))]
    if with_mujoco:
        out += [("a465-approach-line", "MuJoCo", mujoco(scenarios.load("a465-approach-line"))),
                ("panda-approach-wipe", "MuJoCo", mujoco(panda))]
    return out


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", default=None)
    parser.add_argument("--no-mujoco", action="store_true")
    parser.add_argument("--cylinder", action="store_true")
    args = parser.parse_args()
    out = {}
    extra = [("ur5-approach-sphere", "on a cylinder instead", cylinder())] if args.cylinder else []
    for scenario, case, sc in runs(not args.no_mujoco) + extra:
        f = figures(sc)
        out.setdefault(scenario, {})[case] = f
        print(scenario, case, {k: (round(v, 3) if isinstance(v, float) else v)
                               for k, v in f.items()}, flush=True)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
