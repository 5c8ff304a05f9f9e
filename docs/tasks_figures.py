"""The figures of docs/tasks.md: a465-approach-line, ideal and with a 5 mm / 2 deg surface
error, panda-approach-wipe, ideal, with the table 5 mm lower and with it 5 mm higher and
tilted 2 deg, and ur5-approach-sphere (its sphere 5 mm off); the whole run and the touch
zoomed in. Names on the command line draw only those.

    PYTHONPATH=src python docs/tasks_figures.py [name ...]
"""

import dataclasses as dc
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from sensorless import scenarios  # noqa: E402
from sensorless.plots_phases import figure_phases  # noqa: E402
from sensorless.simulate import simulate  # noqa: E402

OUT = Path(__file__).parent / "img"
base = scenarios.load("a465-approach-line")
error = dc.replace(base, surface=dc.replace(base.surface, offset_error=0.005,
                                            tilt_error_deg=2.0, error_pivot=0.35))
panda = scenarios.load("panda-approach-wipe")
lower = dc.replace(panda, surface=dc.replace(panda.surface, offset_error=-0.005))
tilted = dc.replace(panda, surface=dc.replace(panda.surface, offset_error=0.005,
                                              tilt_error_deg=2.0))
runs = (("a465-approach-line", base), ("a465-approach-line-surface-error", error),
        ("panda-approach-wipe", panda), ("panda-approach-wipe-table-lower", lower),
        ("panda-approach-wipe-table-tilted", tilted),
        ("ur5-approach-sphere", scenarios.load("ur5-approach-sphere")))
for name, sc in runs:
    if sys.argv[1:] and name not in sys.argv[1:]:
        continue
    r = simulate(sc)
    fig = figure_phases(r)
    fig.savefig(OUT / f"tasks-{name}.png", dpi=120)
    touch = r.t[r.phase == 1][0]
    fig = figure_phases(r, zoom=(touch - 0.05, touch + 0.6))
    fig.savefig(OUT / f"tasks-{name}-touch.png", dpi=120)
    print("wrote", name)
