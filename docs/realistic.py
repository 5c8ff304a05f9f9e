"""Regenerate README's 'paper-realistic' section: window tables and docs/img/realistic.png.

    python docs/realistic.py
"""

from pathlib import Path

import numpy as np

import sensorless
from sensorless import metrics
from sensorless.plots import figure_force_overlay, save_figure


def coulomb_flips(result, after=0.5):
    """(t, label, text) where a joint with Coulomb friction first reverses after the start-up:
    the friction torque flips sign there, which the GPI observer reads as a force step."""
    notes = []
    for j, tau_c in enumerate(result.scenario.plant.joint_coulomb):
        late = np.flatnonzero(result.t > after)
        flips = late[np.flatnonzero(np.diff(np.sign(result.qd[late, j])))]
        if tau_c > 0 and flips.size:
            t = float(result.t[flips[0] + 1])
            notes.append((t, f"$\\dot q_{j + 1}$ = 0",
                          f"t = {t:.2f} s: joint {j + 1} reverses, its Coulomb friction\n"
                          f"({tau_c:g} N m, not modelled) flips sign ({result.scenario.name})"))
    return notes[:1]


def main():
    runs = {name: sensorless.simulate(sensorless.scenarios.load(name))
            for name in ("paper-fig2-3", "paper-realistic")}
    for name, result in runs.items():
        print(f"\n{name}: {result.scenario.observer.design_label()}, "
              f"model '{result.scenario.observer.model}'")
        print(metrics.format_table(result))
        print(metrics.lift_off_report(result))
    out = Path(__file__).parent / "img" / "realistic.png"
    realistic = runs["paper-realistic"]
    save_figure(figure_force_overlay(runs["paper-fig2-3"], realistic,
                                     notes=coulomb_flips(realistic)), out)
    print(f"\nwrote {out}")


if __name__ == "__main__":
    main()
