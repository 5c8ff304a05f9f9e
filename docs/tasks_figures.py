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


def height_test_figure():
    """The touch under paper-realistic sensing (1e5 N/m at 2 cm/s): the measured height's
    residual, the height test's statistic against its threshold, and lam_hat less its
    baseline, from the controller's own trace; the first contact (truth) marked."""
    import sys

    import matplotlib.pyplot as plt
    import numpy as np

    from sensorless import phases as ph

    sys.path.insert(0, str(Path(__file__).parent.parent / "benchmarks"))
    from phases_targets import _run_with_trace, realistic

    sc = realistic(base)
    lam, trace = _run_with_trace(sc)
    t = np.arange(len(lam)) * sc.control_period
    first = int(np.flatnonzero(lam > 0.0)[0])
    span = slice(first - 60, first + 25)
    ms = (t[span] - t[first]) * 1e3
    fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
    residual = trace[span, ph.T_MEASURED] - trace[span, ph.T_HEIGHT]
    axes[0].plot(ms, (residual - residual[0]) * 1e6, lw=1)
    axes[0].set_ylabel("height residual, um")
    axes[1].semilogy(ms, np.maximum(trace[span, ph.T_GLR], 1e-2), lw=1, label="statistic")
    axes[1].axhline(sc.controller.glr_threshold, color="k", ls="--", lw=0.8, label="threshold")
    axes[1].set_ylabel("height test")
    axes[1].legend(loc="upper left")
    axes[2].plot(ms, trace[span, ph.T_SIGNAL], lw=1)
    axes[2].axhline(sc.controller.touch_threshold, color="k", ls="--", lw=0.8)
    axes[2].set_ylabel("lam_hat - baseline, N")
    axes[2].set_xlabel("ms after the first contact sample")
    codes = trace[span, ph.T_CODE]
    for ax in axes:
        ax.axvline(0.0, color="r", lw=0.8)
        touch = ms[np.flatnonzero(codes == ph.TOUCH)]
        if touch.size:
            ax.axvspan(touch[0], ms[-1], color="0.9", zorder=0)
    fig.suptitle("a465-approach-line under paper-realistic sensing: the touch")
    fig.tight_layout()
    fig.savefig(OUT / "tasks-height-test-realistic.png", dpi=120)
    print("wrote the height test")


height_test_figure()
