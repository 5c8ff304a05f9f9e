"""The figures of docs/tasks.md: a465-approach-line, ideal and with a 5 mm / 2 deg surface
error, and panda-approach-wipe, ideal and with the table 5 mm lower; the whole run and the
touch zoomed in.

    PYTHONPATH=src python docs/tasks_figures.py
"""

import dataclasses as dc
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
for name, sc in (("a465-approach-line", base), ("a465-approach-line-surface-error", error),
                 ("panda-approach-wipe", panda), ("panda-approach-wipe-table-lower", lower)):
    r = simulate(sc)
    fig = figure_phases(r)
    fig.savefig(OUT / f"tasks-{name}.png", dpi=120)
    touch = r.t[r.phase == 1][0]
    fig = figure_phases(r, zoom=(touch - 0.05, touch + 0.6))
    fig.savefig(OUT / f"tasks-{name}-touch.png", dpi=120)
    print("wrote", name)
