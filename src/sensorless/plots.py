"""Result -> matplotlib Figure for the paper's Figs. 2-4; `save_figure` writes them atomically.

Pure functions: nothing here runs a simulation or touches pyplot's global state (figures are
`matplotlib.figure.Figure` objects, so they render headless). Every figure states, in a small
heading, the scenario and the observer (kind, order, poles, parameter model) behind its
curves, because the observer's model decides what Fig. 4(c) looks like (spec §7).
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from .atomic import atomic_write

# One-column figures (~3.5 in wide), 8-9 pt text, as in a two-column paper.
FIGURE_SIZE = (3.5, 5.6)
PNG_DPI = 200
STYLE = {
    "font.size": 8,
    "axes.titlesize": 8,
    "axes.labelsize": 8,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "legend.fontsize": 7,
    "legend.framealpha": 0.9,
    "lines.linewidth": 1.0,
    "axes.grid": True,
    "grid.linewidth": 0.4,
    "grid.alpha": 0.5,
    "axes.formatter.useoffset": False,
}
NOTE_SIZE = 6.5  # pt, for the off-scale notes and the heading

# Okabe-Ito colours (distinguishable with colour-vision deficiency).
BLUE, ORANGE, VERMILLION, BLACK = "#0072B2", "#E69F00", "#D55E00", "#000000"

# Line styles and colours of the force panels: one run alone (Fig. 3) uses a colour per
# quantity; two runs together (Fig. 4 with overlay) use a colour per run.
DESIRED_LS = (0, (1.5, 1.5))
ESTIMATE_LS = (0, (4, 2))
# The overlay is drawn wider and underneath, so that where the runs coincide (before the
# parameter change) it shows as a halo around the first run instead of hiding it.
SINGLE_RUN = {"lam": BLUE, "lam_hat": ORANGE, "widen": 1.0, "zorder": 2}
FIRST_RUN = {"lam": BLUE, "lam_hat": BLUE, "widen": 1.0, "zorder": 2}
SECOND_RUN = {"lam": VERMILLION, "lam_hat": VERMILLION, "widen": 1.5, "zorder": 1.5}

STARTUP_WINDOW = 0.5  # s; the observer's start-up transient (spec §9, first window)

SUFFIXES = (".png", ".pdf", ".svg")

OBSERVER_MODEL_LABELS = {
    "true": "true (follows plant)",
    "nominal": "nominal",
    "adaptive": "adaptive (controller's p_hat)",
}


def observer_model_label(result) -> str:
    """'observer model: ...' naming the parameter vector the run's observer used."""
    model = result.scenario.observer.model
    return f"observer model: {OBSERVER_MODEL_LABELS.get(model, model)}"


def describe_design(result) -> str:
    """The run's estimator: 'GPI observer k = 2, ω₀ = 50 rad/s' (see ObserverConfig)."""
    return result.scenario.observer.design_label()


def describe_observer(result) -> str:
    """describe_design plus the parameter model the observer used."""
    model = result.scenario.observer.model
    return f"{describe_design(result)}, model: {OBSERVER_MODEL_LABELS.get(model, model)}"


def describe_run(result) -> str:
    """Scenario name and observer of a run, plus a warning if the run stopped early."""
    return f"scenario: {result.scenario.name}\n{describe_observer(result)}" + _partial(result)


def describe_comparison(runs) -> str:
    """Heading for several runs drawn together (colours name their observer models)."""
    names = " vs ".join(r.scenario.name for r in runs)
    designs = {describe_design(r) for r in runs}
    if len(designs) == 1:
        text = f"scenario: {names}\n{designs.pop()} in all runs"
    else:
        text = f"scenario: {names}\n" + "\n".join(
            f"{r.scenario.name}: {describe_design(r)}" for r in runs)
    return text + "".join(_partial(r) for r in runs)


def _partial(result):
    return "" if result.complete else f"\nPARTIAL RUN {result.scenario.name}: {result.status}"


def figure2(result) -> Figure:
    """Fig. 2: tool position x, y (m) and orientation phi_tool (deg) with their references.

    Each panel states its largest tracking error over the run (mm, deg) in its top right.
    """
    with matplotlib.rc_context(STYLE):
        fig, (ax_x, ax_y, ax_phi) = _panels(3)
        _pose_panel(ax_x, result.t, result.x, result.x_des, "x", "m", 1e3, "mm")
        ax_x.set_title("(a) end-effector position, x", loc="left")
        _pose_panel(ax_y, result.t, result.y, result.y_des, "y", "m", 1e3, "mm")
        ax_y.set_title("(b) end-effector position, y", loc="left")
        _pose_panel(ax_phi, result.t, np.degrees(result.phi_tool),
                    np.degrees(result.phi_tool_des), r"\phi", "deg", 1.0, "deg", decimals=3)
        ax_phi.set_title("(c) tool orientation", loc="left")
        # The orientation is held constant: give it a readable span (deg) instead of
        # zooming into its sub-degree wobble until it looks like a large error.
        _at_least_span(ax_phi, 1.0)
        ax_phi.legend(loc="upper right")
        for ax in (ax_x, ax_y):  # the moves rise left to right, so the lower right is free
            ax.legend(loc="lower right")
        _heading(fig, describe_run(result))
    return fig


def _pose_panel(ax, t, actual, desired, symbol, unit, error_scale, error_unit, decimals=2):
    ax.plot(t, actual, color=BLUE, lw=1.4, label=f"${symbol}$ (actual)")
    ax.plot(t, desired, color=BLACK, lw=0.9, ls=ESTIMATE_LS, label=f"${symbol}_d$ (desired)")
    ax.set_ylabel(f"${symbol}$ [{unit}]")
    error = error_scale * np.max(np.abs(actual - desired)) if len(t) else math.nan
    ax.set_title(f"max $|{symbol}-{symbol}_d|$ = {error:.{decimals}f} {error_unit}",
                 loc="right", fontsize=NOTE_SIZE, color="0.25")


def figure3(result, *, startup_window: float = STARTUP_WINDOW) -> Figure:
    """Fig. 3: (a) lam, lam_hat, lam_des (N); (b) lam - lam_des; (c) lam_hat - lam.

    The error panels are scaled to the data after `startup_window` (s), so that the
    converged errors are readable; the clipped start-up peak is stated in the panel.
    """
    with matplotlib.rc_context(STYLE):
        fig, axes = _panels(3)
        _force_panels(axes, [(result, SINGLE_RUN)], startup_window)
        axes[0].legend(loc="lower right")
        _heading(fig, describe_run(result))
    return fig


def figure4(result, overlay=None, *, startup_window: float = STARTUP_WINDOW) -> Figure:
    """Fig. 4: the panels of Fig. 3 for the parameter-change run, change time dashed.

    `overlay` (optional) is a second run of the same scenario with another observer model
    (e.g. the nominal one); its curves are drawn in another colour so that its bias in
    (b) and (c) is visible. A legend names each colour's observer model. The dashed line
    marks `result`'s change time.
    """
    change_time = result.scenario.plant.parameter_change.time
    if not result.scenario.plant.parameter_change.happens:
        raise ValueError(f"figure4 needs a run with a parameter change; "
                         f"{result.scenario.name!r} has parameter_change.time = {change_time}")
    with matplotlib.rc_context(STYLE):
        fig, axes = _panels(3)
        runs = [(result, SINGLE_RUN if overlay is None else FIRST_RUN)]
        if overlay is not None:
            runs.append((overlay, SECOND_RUN))
        _force_panels(axes, runs, startup_window)
        for ax in axes:
            ax.axvline(change_time, color="0.35", lw=0.8, ls=(0, (5, 3)), zorder=1)
        axes[0].annotate(f"parameter\nchange at\nt = {change_time:g} s",
                         xy=(change_time, 1.0), xycoords=("data", "axes fraction"),
                         xytext=(-3, -3), textcoords="offset points", ha="right", va="top",
                         fontsize=NOTE_SIZE, color="0.25")
        if overlay is None:
            axes[0].legend(loc="lower right")
            _heading(fig, describe_run(result))
        else:
            # Colour = run, line style = quantity: a neutral legend for the quantities in
            # (a) and, below the panels, one naming each colour's observer model.
            axes[0].legend(handles=_quantity_handles(), loc="lower right")
            fig.legend(handles=[_run_handle(r, style) for r, style in runs],
                       loc="outside lower center", ncols=1, fontsize=NOTE_SIZE + 0.5,
                       frameon=False, handlelength=2.5)
            _heading(fig, describe_comparison([r for r, _ in runs]))
    return fig


def figure_force_overlay(result, other, *, startup_window: float = STARTUP_WINDOW) -> Figure:
    """The panels of Fig. 3 for two runs of different scenarios drawn together (e.g.
    paper-fig2-3 and paper-realistic); the legend below names each colour's scenario."""
    with matplotlib.rc_context(STYLE):
        fig, axes = _panels(3)
        runs = [(result, FIRST_RUN), (other, SECOND_RUN)]
        _force_panels(axes, runs, startup_window)
        axes[0].legend(handles=_quantity_handles(), loc="lower right")
        fig.legend(handles=[Line2D([], [], color=style["lam"], lw=1.4 * style["widen"],
                                   label=f"{r.scenario.name}: {observer_model_label(r)}")
                            for r, style in runs],
                   loc="outside lower center", ncols=1, fontsize=NOTE_SIZE + 0.5,
                   frameon=False, handlelength=2.5)
        _heading(fig, describe_comparison([r for r, _ in runs]))
    return fig


def save_figure(fig: Figure, path) -> Path:
    """Write `fig` to `path` (.png at 200 dpi, .pdf or .svg, by suffix), atomically.

    The figure goes to a temporary file in the same directory, then is renamed over `path`,
    so a reader never sees a half-written file.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"unsupported figure format {path.suffix!r} for {path}; "
                         f"allowed: {', '.join(SUFFIXES)}")
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path) as fh:
        fig.savefig(fh, format=suffix[1:], dpi=PNG_DPI)
    return path


def write_paper_figures(results: dict, out_dir) -> list[Path]:
    """Write fig2.png, fig3.png (from "paper-fig2-3") and fig4.png (from "paper-fig4",
    overlaid with "paper-fig4-nominal-observer" when that run is present) into `out_dir`."""
    missing = [name for name in ("paper-fig2-3", "paper-fig4") if name not in results]
    if missing:
        raise KeyError(f"write_paper_figures needs the results {missing}; got {sorted(results)}")
    out_dir = Path(out_dir)
    figures = {
        "fig2.png": figure2(results["paper-fig2-3"]),
        "fig3.png": figure3(results["paper-fig2-3"]),
        "fig4.png": figure4(results["paper-fig4"],
                            overlay=results.get("paper-fig4-nominal-observer")),
    }
    return [save_figure(fig, out_dir / name) for name, fig in figures.items()]


def _panels(n):
    fig = Figure(figsize=FIGURE_SIZE, layout="constrained")
    fig.get_layout_engine().set(h_pad=0.02, hspace=0.04)
    axes = fig.subplots(n, 1, sharex=True)
    for ax in axes:
        ax.margins(x=0)
    axes[-1].set_xlabel("t [s]")
    return fig, axes


def _heading(fig, text):
    fig.suptitle(text, fontsize=NOTE_SIZE, color="0.25")


def _force_panels(axes, runs, startup_window):
    """Draw Fig. 3/4's three force panels for one or more (result, style) runs."""
    ax_force, ax_track, ax_est = axes
    first = runs[0][0]
    ax_force.plot(first.t, first.lam_des, color=BLACK, lw=0.9, ls=DESIRED_LS,
                  label=r"$\lambda_d$ (desired)", zorder=4)
    tracking, estimation = [], []
    for result, style in runs:
        widen, zorder = style["widen"], style["zorder"]
        ax_force.plot(result.t, result.lam, color=style["lam"], lw=1.4 * widen,
                      label=r"$\lambda$ (true)", zorder=zorder)
        ax_force.plot(result.t, result.lam_hat, color=style["lam_hat"], lw=0.9 * widen,
                      ls=ESTIMATE_LS, label=r"$\hat\lambda$ (estimate)", zorder=zorder + 0.1)
        tracking.append((result.t, result.lam - result.lam_des))
        estimation.append((result.t, result.lam_hat - result.lam))
        ax_track.plot(*tracking[-1], color=style["lam"], lw=1.0 * widen, zorder=zorder)
        ax_est.plot(*estimation[-1], color=style["lam"], lw=1.0 * widen, zorder=zorder)
    ax_force.set_title("(a) contact force", loc="left")
    ax_force.set_ylabel("force [N]")
    ax_track.set_title("(b) force tracking error", loc="left")
    ax_track.set_ylabel(r"$\lambda-\lambda_d$ [N]")
    ax_est.set_title("(c) force estimation error", loc="left")
    ax_est.set_ylabel(r"$\hat\lambda-\lambda$ [N]")
    for ax, series in ((ax_track, tracking), (ax_est, estimation)):
        ax.axhline(0.0, color="0.5", lw=0.5, zorder=1)
        _scale_after_startup(ax, series, startup_window)


def _scale_after_startup(ax, series, startup_window):
    """Set y-limits from the data after `startup_window` (with margin, zero included) and
    state in the panel's right-hand title how far the clipped start-up transient reaches."""
    late = np.concatenate([y[t >= startup_window] for t, y in series])
    if late.size == 0:
        return
    lo, hi = min(late.min(), 0.0), max(late.max(), 0.0)
    margin = 0.12 * max(hi - lo, 1e-3)
    lo, hi = lo - margin, hi + margin
    ax.set_ylim(lo, hi)
    early = np.concatenate([y[t < startup_window] for t, y in series])
    off_scale = early[(early < lo) | (early > hi)]
    if off_scale.size:
        peak = off_scale[np.argmax(np.abs(off_scale))]
        ax.axvspan(0.0, startup_window, color="0.85", lw=0, zorder=0)
        ax.set_title(f"y-scale from t ≥ {startup_window:g} s; start-up (grey)\n"
                     f"off scale, peak {_signed(peak)} N", loc="right",
                     fontsize=NOTE_SIZE, color="0.25")


def _at_least_span(ax, span):
    lo, hi = ax.get_ylim()
    if hi - lo < span:
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - span / 2, mid + span / 2)


def _run_handle(result, style):
    return Line2D([], [], color=style["lam"], lw=1.4 * style["widen"],
                  label=f"{observer_model_label(result)}  ({result.scenario.name})")


def _quantity_handles():
    return [Line2D([], [], color="0.3", lw=1.4, label=r"$\lambda$ (true)"),
            Line2D([], [], color="0.3", lw=0.9, ls=ESTIMATE_LS, label=r"$\hat\lambda$ (estimate)"),
            Line2D([], [], color=BLACK, lw=0.9, ls=DESIRED_LS, label=r"$\lambda_d$ (desired)")]


def _signed(value):
    """'+4.5' / '−13.8' with a typographic minus, as on the tick labels."""
    return f"{value:+.1f}".replace("-", "\N{MINUS SIGN}")
