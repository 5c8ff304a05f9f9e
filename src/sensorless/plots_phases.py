"""Figures of a task of phases: the contact force with the phases shaded, the tool height.

Result -> matplotlib Figure; nothing here runs a simulation (style §1).
"""

from __future__ import annotations

import numpy as np

from .phases import NAMES

# one light colour per phase (approach, touch, press, slide, leave, done)
COLOURS = ("#dbe9f6", "#fdd0a2", "#fcbba1", "#d9f0d3", "#e5d8ec", "#eeeeee")


def shade_phases(ax, t, phase) -> None:
    """Shade the spans of each phase of `phase` (codes per sample) on the axes `ax`."""
    phase = np.asarray(phase)
    starts = np.flatnonzero(np.r_[True, phase[1:] != phase[:-1]])
    ends = np.r_[starts[1:], len(phase) - 1]
    seen = set()
    for a, b in zip(starts, ends):
        code = int(phase[a])
        ax.axvspan(t[a], t[b], color=COLOURS[code], lw=0,
                   label=None if code in seen else NAMES[code])
        seen.add(code)


def figure_phases(result, zoom=None):
    """Two panels over time: lam (truth), lam_hat and lam_des with the phases shaded; the
    tool's height above the real surface (phi, mm). zoom: (t0, t1) s, or None: the run.

    Parameters
    ----------
    result : Result
        A run of a task of phases (``result.phase`` set).
    zoom : tuple of float, optional
        The time window to draw, s.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    import matplotlib.pyplot as plt

    t = np.asarray(result.t)
    window = slice(None) if zoom is None else (t >= zoom[0]) & (t <= zoom[1])
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.0, 5.0), sharex=True,
                                      constrained_layout=True)
    for ax in (top, bottom):
        shade_phases(ax, t[window], np.asarray(result.phase)[window])
    top.plot(t[window], np.asarray(result.lam)[window], color="k", lw=1.0, label="λ (true)")
    top.plot(t[window], np.asarray(result.lam_hat)[window], color="C0", lw=1.0,
             label="λ̂ (estimate)")
    top.plot(t[window], np.asarray(result.lam_des)[window], color="C3", lw=1.0, ls="--",
             label="λ_d")
    top.set_ylabel("normal force, N")
    top.legend(loc="upper left", fontsize=7, ncol=3, frameon=False)
    bottom.plot(t[window], 1e3 * np.asarray(result.phi)[window], color="k", lw=1.0)
    bottom.axhline(0.0, color="0.4", lw=0.6)
    bottom.set_ylabel("tool height above\nthe real surface, mm")
    bottom.set_xlabel("t, s")
    top.set_title(result.scenario.name, fontsize=9)
    return fig


def phase_run_figures(result) -> dict:
    """{"phases": the whole run, "phases-touch": the touch and press zoomed in} (the
    paper's fig2 / fig3 compare with a path planned in advance, which a task of phases
    does not follow: its references are made on-line)."""
    figures = {"phases": figure_phases(result)}
    touch = np.flatnonzero(np.asarray(result.phase) == NAMES.index("touch"))
    if touch.size:
        t0 = float(result.t[touch[0]])
        figures["phases-touch"] = figure_phases(result, zoom=(t0 - 0.05, t0 + 0.6))
    return figures
