"""Result -> matplotlib Figure for the paper's Figs. 2-4; `save_figure` writes them atomically.

Pure functions: nothing here runs a simulation or touches pyplot's global state (figures are
`matplotlib.figure.Figure` objects, so they render headless). Every figure states, in a small
heading, the scenario and the observer (kind, order, poles, parameter model) behind its
curves, because the observer's model decides what Fig. 4(c) looks like (spec §7).

Layout shared by every time-series figure: each row is a pair of panels, a narrow one for
the observer's start-up (0 <= t <= STARTUP_WINDOW) and a wide one for the rest of the run.
Each panel is scaled to its own data, so the start-up transient is drawn in full and the
converged errors are readable, and no curve is clipped at a frame. Rows of the same quantity
(pose, force, p_hat) share their y-scale across the pair; error rows do not. One legend per
figure, below the panels; every series has its own colour and line style (Okabe-Ito colours,
distinguishable with colour-vision deficiency), used for the same quantity in every panel.
Events that explain features of the curves are marked by thin grey lines and named in the
top panel: the switch of lam_des in eq. (47) and the plant's parameter change (Fig. 4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.transforms import Bbox

from .atomic import atomic_write

WIDTH = 6.0  # in; two panels per row need more than one paper column
ROW_HEIGHT = 1.35  # in per row of panels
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
NOTE_SIZE = 6.5  # pt, for the notes and the heading

# Okabe-Ito colours (Okabe & Ito 2008), in the order used for series without a fixed role.
BLUE, ORANGE, GREEN, VERMILLION = "#0072B2", "#E69F00", "#009E73", "#D55E00"
PURPLE, SKY, BLACK, YELLOW = "#CC79A7", "#56B4E9", "#000000", "#F0E442"
PALETTE = (BLUE, ORANGE, GREEN, VERMILLION, PURPLE, SKY, BLACK)  # yellow: too pale on white
LINESTYLES = ("-", (0, (5, 1.5)), (0, (1.2, 1.2)), (0, (6, 1.5, 1.2, 1.5)),
              (0, (2.5, 1.2)), (0, (6, 1.2, 1.2, 1.2, 1.2, 1.2)))
EVENT_COLOR = "0.55"  # the vertical lines at events: grey, solid, thin -> not a data series


def series_style(i: int) -> dict:
    """Colour and line style of the i-th of several comparable series: both change from
    one series to the next (7 colours, 6 styles: no two of the first 42 look alike)."""
    return {"color": PALETTE[i % len(PALETTE)], "ls": LINESTYLES[i % len(LINESTYLES)]}


@dataclass(frozen=True)
class Look:
    """How one series is drawn (and named in the figure's legend)."""

    color: str
    ls: object = "-"
    lw: float = 1.2
    zorder: float = 2.0

    def kw(self):
        return {"color": self.color, "ls": self.ls, "lw": self.lw, "zorder": self.zorder}


# Force panels: one look per (run, quantity). The desired force is black dots on top; the
# true force a wide solid line; the estimate a narrower dashed line on top of it, so that
# where they agree both stay visible.
DESIRED = Look(BLACK, (0, (1.2, 1.2)), 1.0, 4.0)
# A second run is drawn wide and underneath, so that where the two runs coincide (before
# Fig. 4's parameter change) it shows as a halo around the first run instead of hiding it.
RUN_LOOKS = (
    {"lam": Look(BLUE, "-", 1.3, 2.2), "lam_hat": Look(ORANGE, (0, (4, 1.5)), 1.1, 3.2)},
    {"lam": Look(VERMILLION, "-", 3.0, 2.0), "lam_hat": Look(SKY, "-", 3.0, 1.9)},
)
POSE_ACTUAL = Look(BLUE, "-", 1.8, 2.0)
POSE_DESIRED = Look(BLACK, (0, (4, 2)), 0.9, 3.0)
POSE_ERROR = Look(VERMILLION, "-", 1.1, 2.0)

STARTUP_WINDOW = 0.5  # s; the observer's start-up transient (spec §9, first window)

SUFFIXES = (".png", ".pdf", ".svg")

OBSERVER_MODEL_LABELS = {
    "true": "true (follows plant)",
    "nominal": "nominal",
    "adaptive": r"adaptive (controller's $\hat p$)",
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


def describe_setup(result) -> str:
    """describe_observer plus the controller: what produced the run's numbers."""
    return f"{describe_observer(result)}; controller {result.scenario.controller.kind}"


def describe_run(result, brief=False) -> str:
    """Scenario name, observer and controller of a run, plus a warning if the run stopped
    early (with its status; `brief`: without, for a small animation frame)."""
    partial = "\nPARTIAL RUN" if brief and not result.complete else "" if brief else _partial(result)
    return f"scenario: {result.scenario.name}\n{describe_setup(result)}" + partial


def describe_comparison(runs) -> str:
    """Heading for several runs drawn together (the legend names each run's looks)."""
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


# ---- layout: rows of (start-up, rest of run) panel pairs -----------------------------------

class Row:
    """One row of the figure: `startup` (0..window) and `main` (window..end) axes.

    `plot` draws a series on both, each with its part of the samples (the sample at the
    window's edge in both, so the curve is continuous across the pair).
    """

    def __init__(self, startup, main, shared_y, name):
        self.startup, self.main, self.shared_y = startup, main, shared_y
        self.name, self.count = name, 0

    @property
    def axes(self):
        return (self.startup, self.main)

    def plot(self, t, y, look: Look, window):
        edge = np.searchsorted(t, window, side="right")
        lines = []
        gid = f"{self.name}/series{self.count}"  # both parts of one series share it
        self.count += 1
        for ax, part in ((self.startup, slice(0, min(edge + 1, len(t)))),
                         (self.main, slice(max(edge - 1, 0), len(t)))):
            if len(t[part]) and (ax is self.startup or t[-1] > window):
                lines += ax.plot(t[part], y[part], gid=gid, **look.kw())
        return lines

    def hline(self, y):
        for ax in self.axes:
            ax.axhline(y, color="0.5", lw=0.5, zorder=1)


def _layout(shared, t_end, window, *, extra_height=1.3, heights=None, width=WIDTH):
    """A figure of len(shared) rows; shared[i]: row i's pair share their y-scale."""
    n_rows = len(shared)
    heights = heights or (1,) * n_rows
    fig = Figure(figsize=(width, ROW_HEIGHT * sum(heights) + extra_height), layout="constrained")
    fig.get_layout_engine().set(h_pad=0.02, hspace=0.03, wspace=0.02)
    grid = fig.add_gridspec(n_rows, 2, width_ratios=(1, 4), height_ratios=heights)
    rows = []
    for i in range(n_rows):
        main = fig.add_subplot(grid[i, 1], sharex=rows[0].main if rows else None)
        startup = fig.add_subplot(grid[i, 0], sharex=rows[0].startup if rows else None,
                                  sharey=main if shared[i] else None)
        if shared[i]:
            main.tick_params(labelleft=False)
        for ax in (startup, main):
            ax.margins(x=0)
            if i < n_rows - 1:
                ax.tick_params(labelbottom=False)
        rows.append(Row(startup, main, shared[i], f"row{i}"))
    rows[0].startup.set_xlim(0.0, window)
    rows[0].main.set_xlim(window, max(t_end, window + 1e-3))
    rows[0].startup.set_title("start-up", loc="left", fontsize=NOTE_SIZE, color="0.25")
    rows[-1].startup.set_xlabel("t [s]")
    rows[-1].main.set_xlabel("t [s]")
    return fig, rows


def _title(row, text, note=None):
    row.main.set_title(text, loc="left")
    if note:
        row.main.set_title(note, loc="right", fontsize=NOTE_SIZE, color="0.25")


def _heading(fig, text):
    fig.suptitle(text, fontsize=NOTE_SIZE, color="0.25")


def _legend(fig, entries, ncols=3, compact=False):
    """The figure's one legend, below its panels: [(Look, label), ...]. `compact`: shorter
    handles and column gaps, for a legend of many columns that must fit the figure's width."""
    handles = [Line2D([], [], label=label, **look.kw()) for look, label in entries]
    fig.legend(handles=handles, loc="outside lower center", ncols=ncols, frameon=False,
               handlelength=2.0 if compact else 3.0, fontsize=NOTE_SIZE + 0.5,
               columnspacing=0.8 if compact else 1.5)


# ---- events: lam_des switch of eq. 47, parameter change -------------------------------------

EVENT_LOOKS = {"eq47": Look(EVENT_COLOR, "-", 0.8, 1.0),
               "change": Look(EVENT_COLOR, (0, (5, 1.5, 1, 1.5)), 0.8, 1.0),
               "note": Look(EVENT_COLOR, (0, (1, 1)), 0.9, 1.0)}


def events(result) -> list[tuple[str, float, str, str]]:
    """(key, time, short label, legend text) of the scenario's events inside the run."""
    scenario = result.scenario
    t_end = float(result.t[-1]) if len(result.t) else 0.0
    out = []
    force = scenario.force
    if getattr(force, "kind", None) == "paper-eq47" and 0.0 < force.t_switch < t_end:
        ts, dt = force.t_switch, 1e-6
        step = float(force(ts + dt)) - float(force(ts))
        slope = (float(force(ts)) - float(force(ts - dt))) / dt
        out.append(("eq47", ts, "eq. 47",
                    f"t = {ts:g} s: eq. 47 switches $\\lambda_d$ to {force.final:g} N\n"
                    f"(step {_signed(step, 2)} N, slope {_signed(slope, 0)} N/s $\\to$ 0)"))
    change = scenario.plant.parameter_change
    if change.time_s < t_end:
        out.append(("change", change.time, r"$\Delta p$",
                    f"t = {change.time:g} s: plant parameters change\n(odd $p_i$ "
                    f"{_percent(change.odd_factor - 1)}, even $p_i$ "
                    f"{_percent(change.even_factor - 1)})"))
    return out


def _mark_events(rows, marks, window):
    """Grey lines at each event in every row, a short label on the top row; returns the
    legend entries that explain them."""
    entries = []
    for key, t, short, text in sorted(marks, key=lambda m: m[1]):
        look = EVENT_LOOKS[key]
        for row in rows:
            ax = row.main if t >= window else row.startup
            ax.axvline(t, **look.kw())
        ax = rows[0].main if t >= window else rows[0].startup
        # At the foot of the line: the top rows' curves (pose, force) end high on the right.
        ax.annotate(short, xy=(t, 0.0), xycoords=("data", "axes fraction"), xytext=(2, 2),
                    textcoords="offset points", ha="left", va="bottom", fontsize=NOTE_SIZE,
                    color="0.25", bbox={"boxstyle": "square,pad=0.1", "fc": "white",
                                        "ec": "none", "alpha": 0.8}, zorder=5)
        entries.append((look, text))
    return entries


# ---- Fig. 2 ---------------------------------------------------------------------------------

def figure2(result, *, startup_window: float = STARTUP_WINDOW) -> Figure:
    """Fig. 2: (a-c) tool position x, y (m) and orientation phi_tool (deg) with their
    references; (d-f) the tracking errors x - x_des, y - y_des (mm), phi - phi_des (deg)."""
    r, w = result, startup_window
    with matplotlib.rc_context(STYLE):
        fig, rows = _layout([True] * 3 + [False] * 3, _t_end(r, w), w, extra_height=1.3)
        poses = ((r.x, r.x_des, "x", "m", 1e3, "mm", "(a) end-effector position $x$"),
                 (r.y, r.y_des, "y", "m", 1e3, "mm", "(b) end-effector position $y$"),
                 (np.degrees(r.phi_tool), np.degrees(r.phi_tool_des), r"\phi", "deg", 1.0,
                  "deg", r"(c) tool orientation $\phi$"))
        for i, (actual, desired, sym, unit, scale, eunit, title) in enumerate(poses):
            pose, err = rows[i], rows[3 + i]
            pose.plot(r.t, actual, POSE_ACTUAL, w)
            pose.plot(r.t, desired, POSE_DESIRED, w)
            pose.startup.set_ylabel(f"${sym}$ [{unit}]")
            _title(pose, title)
            error = scale * (actual - desired)
            err.hline(0.0)
            err.plot(r.t, error, POSE_ERROR, w)
            err.startup.set_ylabel(f"${sym}-{sym}_d$ [{eunit}]")
            _title(err, f"({'def'[i]}) tracking error", _error_note([(r.t, error)], w, eunit))
        # The orientation is held constant: give it a readable span (deg) instead of
        # zooming into its sub-degree wobble until it looks like a large error.
        _at_least_span(rows[2].main, 1.0)
        marks = _mark_events(rows, events(r), w)
        _legend(fig, [(POSE_ACTUAL, r"actual ($x$, $y$, $\phi$)"),
                      (POSE_DESIRED, r"desired ($x_d$, $y_d$, $\phi_d$)"),
                      (POSE_ERROR, r"tracking error (actual $-$ desired)")] + marks, ncols=2)
        _heading(fig, describe_run(r))
    return fig


# ---- Figs. 3 and 4 --------------------------------------------------------------------------

def _force_rows(rows, runs, window):
    """Rows (a) force, (b) lam - lam_des, (c) lam_hat - lam for [(result, looks, name)]."""
    force, track, est = rows
    for row in (track, est):
        row.hline(0.0)
    first = runs[0][0]
    force.plot(first.t, first.lam_des, DESIRED, window)
    for result, looks, _ in runs:
        force.plot(result.t, result.lam, looks["lam"], window)
        force.plot(result.t, result.lam_hat, looks["lam_hat"], window)
        track.plot(result.t, result.lam - result.lam_des, looks["lam"], window)
        est.plot(result.t, result.lam_hat - result.lam, looks["lam_hat"], window)
    force.startup.set_ylabel("force [N]")
    _title(force, r"(a) contact force")
    track.startup.set_ylabel(r"$\lambda-\lambda_d$ [N]")
    _title(track, "(b) force tracking error",
           _error_note([(r.t, r.lam - r.lam_des) for r, _, _ in runs], window, "N"))
    est.startup.set_ylabel(r"$\hat\lambda-\lambda$ [N]")
    _title(est, "(c) force estimation error",
           _error_note([(r.t, r.lam_hat - r.lam) for r, _, _ in runs], window, "N"))


def _error_note(series, window, unit):
    """'max |e|: 13.8 N in start-up, 0.99 N after 0.5 s' over all the series of a panel."""
    early = np.concatenate([np.abs(e[t < window]) for t, e in series])
    late = np.concatenate([np.abs(e[t >= window]) for t, e in series])
    parts = []
    if early.size:
        parts.append(f"{_num(early.max())} {unit} in start-up")
    if late.size:
        parts.append(f"{_num(late.max())} {unit} after {window:g} s")
    return "max abs: " + ", ".join(parts)


def _force_entries(runs):
    entries = [(DESIRED, r"$\lambda_d$, desired (eq. 47)")]
    for _, looks, name in runs:
        suffix = f": {name}" if name else ""
        entries += [(looks["lam"], f"$\\lambda$ and $\\lambda-\\lambda_d${suffix}"),
                    (looks["lam_hat"], f"$\\hat\\lambda$ and $\\hat\\lambda-\\lambda${suffix}")]
    return entries


def figure3(result, *, startup_window: float = STARTUP_WINDOW) -> Figure:
    """Fig. 3: (a) lam, lam_hat, lam_des (N); (b) lam - lam_des; (c) lam_hat - lam."""
    w = startup_window
    with matplotlib.rc_context(STYLE):
        fig, rows = _layout([True, False, False], _t_end(result, w), w)
        runs = [(result, RUN_LOOKS[0], "")]
        _force_rows(rows, runs, w)
        marks = _mark_events(rows, events(result), w)
        _legend(fig, _force_entries(runs) + marks, ncols=3)
        _heading(fig, describe_run(result))
    return fig


def figure4(result, overlay=None, *, startup_window: float = STARTUP_WINDOW) -> Figure:
    """Fig. 4: the panels of Fig. 3 for the parameter-change run, plus (d) the controller's
    parameter estimates p_hat / p_nominal - 1 (%), with the plant's change for reference.

    `overlay` (optional) is a second run of the same scenario with another observer model
    (e.g. the nominal one); its force curves get their own looks, named in the legend.
    """
    change = result.scenario.plant.parameter_change
    if not change.happens:
        raise ValueError(f"figure4 needs a run with a parameter change; "
                         f"{result.scenario.name!r} has parameter_change.time = {change.time}")
    w = startup_window
    with matplotlib.rc_context(STYLE):
        fig, rows = _layout([True, False, False, True], _t_end(result, w), w,
                            extra_height=2.2, heights=(1, 1, 1, 1.7))
        runs = [(result, RUN_LOOKS[0], "" if overlay is None else _run_name(result))]
        if overlay is not None:
            runs.append((overlay, RUN_LOOKS[1], _run_name(overlay)))
        _force_rows(rows[:3], runs, w)
        p_columns = _parameter_row(rows[3], result, w)
        marks = _mark_events(rows, events(result), w)
        # One legend: a first column for the force curves and events, then one column of
        # parameters per link (the plant's change under the last one)
        first = _force_entries(runs) + marks
        if len(p_columns) > 1 and len(p_columns[-1]) == 1:
            p_columns = p_columns[:-2] + [p_columns[-2] + p_columns[-1]]
        per_column = max([len(first)] + [len(c) for c in p_columns])
        if len(p_columns) == 1:  # no link grouping: the parameters in two columns
            per_column = max(len(first), math.ceil(len(p_columns[0]) / 2))
        blank = (Look("none", "-", 0.0), " ")
        entries = first + [blank] * (per_column - len(first))
        for column in p_columns:
            column = column + [blank] * (-len(column) % per_column)
            entries += column
        _legend(fig, entries, ncols=len(entries) // per_column, compact=True)
        heading = describe_run(result) if overlay is None else describe_comparison(
            [r for r, _, _ in runs])
        _heading(fig, heading)
    return fig


PLANT_CHANGE = Look("0.35", (0, (1, 2.5)), 1.0, 1.5)
PERCENT_TICKS = (-30, -10, -3, -1, 0, 1, 3, 10, 30)
# The link each of the CRS A465's 15 parameters belongs to (spec §3.1): the innermost link
# whose mass or inertia it contains (p4 = l1 (m2 lc2 + m3 l2): link 2), friction p13..p15
# its joint's.
CRS_PARAMETER_LINKS = (1, 2, 3, 2, 3, 3, 3, 3, 1, 2, 3, 3, 1, 2, 3)
# within one link's colour, each parameter its own dash pattern (8 for the CRS's link 3)
LINK_LINESTYLES = LINESTYLES + ((0, (1.2, 2.8)), (0, (9, 2)), (0, (3, 1, 1, 1, 1, 1, 1, 1)))


def parameter_links(robot) -> np.ndarray | None:
    """The link (1..n) each entry of robot.p_nominal belongs to, friction to its joint's
    link; None for a layout not known here. The CRS A465: CRS_PARAMETER_LINKS; a planar
    arm (5 n: 4 per link, then n frictions, robots.planar) and a URDF arm (11 n: 10 per
    link, then n frictions, robots.urdf) by their documented layouts."""
    n, size = int(robot.n), len(robot.p_nominal)
    if getattr(robot, "name", "") == "crs-a465" or type(robot).__name__ == "CRSA465":
        return np.array(CRS_PARAMETER_LINKS) if size == len(CRS_PARAMETER_LINKS) else None
    for per_link in (4, 10):
        if size == (per_link + 1) * n and robot.n_params == size \
                and {"planar": 4, "urdf": 10}.get(getattr(robot, "name", "")) == per_link:
            return np.concatenate([np.repeat(np.arange(1, n + 1), per_link),
                                   np.arange(1, n + 1)])
    return None


def _parameter_looks(links, usable):
    """(Look, label) per usable parameter: one colour per link, a dash pattern per
    parameter within it; labels name the parameter (and friction)."""
    looks = []
    seen = {}
    for i in usable:
        if links is None:
            looks.append(Look(**series_style(len(looks)), lw=1.0, zorder=2.0))
            continue
        link = int(links[i])
        k = seen.get(link, 0)
        seen[link] = k + 1
        looks.append(Look(PALETTE[(link - 1) % len(PALETTE)],
                          LINK_LINESTYLES[k % len(LINK_LINESTYLES)], 1.0, 2.0))
    return looks


def _parameter_row(row, result, window):
    """p_hat / p_nominal - 1 in %, per parameter, on a symmetric-log scale (linear within
    +-1 %: some parameters move by 30 %, others by 0.1 %), one colour per link (a dash
    pattern per parameter within it). Returns the legend's columns: per link its
    heading and entries, then the plant's change."""
    from matplotlib.ticker import FixedLocator, FuncFormatter

    from .robots import get_robot

    robot = get_robot(result.scenario.robot)
    p_nominal = robot.p_nominal
    usable = np.flatnonzero(p_nominal != 0.0)  # a zero nominal has no relative change
    relative = 100.0 * (result.p_hat[:, usable] / p_nominal[usable] - 1.0)
    links = parameter_links(robot)
    n_inertial = len(p_nominal) - robot.n  # the last n entries are the joints' friction
    looks = _parameter_looks(links, usable)
    groups = {}
    for j, i in enumerate(usable):
        row.plot(result.t, relative[:, j], looks[j], window)
        label = f"$\\hat p_{{{i + 1}}}$" + (" (friction)" if i >= n_inertial else "")
        groups.setdefault(None if links is None else int(links[i]), []).append((looks[j], label))
    # the legend's columns: one per link, headed by its name
    entries = []
    for link, items in groups.items():
        entries.append([(Look("none", "-", 0.0), f"link {link}:")] + items
                       if link is not None else items)
    change = result.scenario.plant.parameter_change
    t_end = _t_end(result, window)
    if change.time_s < t_end:
        for factor in sorted({change.odd_factor, change.even_factor}):
            row.main.hlines(100.0 * (factor - 1.0), change.time, t_end, **PLANT_CHANGE.kw())
        entries.append([(PLANT_CHANGE, "the plant's change")])
    for ax in row.axes:
        ax.set_yscale("symlog", linthresh=1.0, linscale=0.6)
        ax.yaxis.set_major_locator(FixedLocator(PERCENT_TICKS))
        ax.yaxis.set_minor_locator(FixedLocator([]))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: _num(v) if v else "0"))
    limit = max(float(np.max(np.abs(relative))) if relative.size else 1.0, 6.0) * 1.25
    row.main.set_ylim(-limit, limit)
    row.startup.set_ylabel(r"$\hat p_i/p_{i,nom}-1$ [%]")
    _title(row, r"(d) parameter estimates $\hat p$",
           f"{result.scenario.name}; linear within ±1 %, log beyond")
    return entries


def _run_name(result):
    return f"{result.scenario.name}\n(observer model {result.scenario.observer.model})"


def figure_force_overlay(result, other, *, startup_window: float = STARTUP_WINDOW,
                         notes=()) -> Figure:
    """The panels of Fig. 3 for two runs of different scenarios drawn together (e.g.
    paper-fig2-3 and paper-realistic). `notes`: extra (time, short label, legend text)
    events to mark, e.g. what a jump in one of the runs comes from."""
    w = startup_window
    with matplotlib.rc_context(STYLE):
        fig, rows = _layout([True, False, False], max(_t_end(r, w) for r in (result, other)), w)
        runs = [(result, RUN_LOOKS[0], _run_name(result)), (other, RUN_LOOKS[1], _run_name(other))]
        _force_rows(rows, runs, w)
        marks = {m[:2]: m for m in events(result) + events(other)}  # shared events once
        marks = sorted(marks.values(), key=lambda m: m[1])
        marks += [("note", t, short, text) for t, short, text in notes]
        entries = _mark_events(rows, marks, w)
        _legend(fig, _force_entries(runs) + entries, ncols=2)
        _heading(fig, describe_comparison([result, other]))
    return fig


def _t_end(result, window):
    return float(result.t[-1]) if len(result.t) else window


def fit_3d_axis_labels(fig: Figure, rounds: int = 4) -> None:
    """Lay `fig` out (its constrained layout, once) with the axis labels of its 3-D axes
    inside the space the layout gave each of them, so that they stay in the figure and off
    their neighbours (a legend, the next panel's labels); the layout is then frozen.

    The constrained layout leaves mplot3d's axis labels out of the boxes it fits
    (Axis3D.get_tightbbox for layout), so each 3-D axes is scaled down about its centre and
    moved until its axes, tick labels and axis labels fit in that box (its title, centred
    above it, stays where the layout put it); the labels' offsets are
    in points, not in axes units, hence a few rounds."""
    if not hasattr(fig.canvas, "get_renderer"):
        FigureCanvasAgg(fig)  # a bare Figure's canvas has no renderer to measure with
    fig.draw_without_rendering()
    fig.set_layout_engine("none")
    renderer = fig.canvas.get_renderer()
    spaces = {ax: ax.get_tightbbox(renderer, for_layout_only=True)
              for ax in fig.axes if hasattr(ax, "zaxis")}
    width, height = fig.bbox.width, fig.bbox.height
    for _ in range(rounds):
        moved = False
        for ax, space in spaces.items():
            pos = ax.get_position()
            full = Bbox.union([ax.get_window_extent(renderer)] + [
                axis.get_tightbbox(renderer) for axis in (ax.xaxis, ax.yaxis, ax.zaxis)])
            if (full.x0 >= space.x0 and full.y0 >= space.y0 and full.x1 <= space.x1
                    and full.y1 <= space.y1):
                continue
            scale = min(space.width / full.width, space.height / full.height, 1.0)
            x = pos.x0 + 0.5 * pos.width * (1 - scale) + (space.x0 + space.x1 - full.x0 - full.x1) / (2 * width)
            y = pos.y0 + 0.5 * pos.height * (1 - scale) + (space.y0 + space.y1 - full.y0 - full.y1) / (2 * height)
            ax.set_position([x, y, scale * pos.width, scale * pos.height])
            moved = True
        if not moved:
            break
        fig.draw_without_rendering()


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


def paper_figures(results: dict) -> dict:
    """{'fig2': Figure, 'fig3': ..., 'fig4': ...} from the results "paper-fig2-3" and
    "paper-fig4" (overlaid with "paper-fig4-nominal-observer" when that run is present)."""
    missing = [name for name in ("paper-fig2-3", "paper-fig4") if name not in results]
    if missing:
        raise KeyError(f"paper figures need the results {missing}; got {sorted(results)}")
    return {"fig2": figure2(results["paper-fig2-3"]),
            "fig3": figure3(results["paper-fig2-3"]),
            "fig4": figure4(results["paper-fig4"],
                            overlay=results.get("paper-fig4-nominal-observer"))}


def write_paper_figures(results: dict, out_dir, formats=("png",)) -> list[Path]:
    """Write fig2, fig3 and fig4 (see paper_figures) into `out_dir`, one file per format."""
    out_dir = Path(out_dir)
    return [save_figure(fig, out_dir / f"{name}.{fmt}")
            for name, fig in paper_figures(results).items() for fmt in formats]


def run_figures(result) -> dict:
    """A single run's figures: fig2 and fig3, and fig4 if its plant's parameters change;
    a task of phases its force and height with the phases shaded (`plots_phases`)."""
    if getattr(result, "phase", None) is not None:  # a task of phases: its own figures
        from .plots_phases import phase_run_figures
        return phase_run_figures(result)
    if getattr(result, "spatial", False):  # a spatial robot's run (issue 12)
        from .plots_spatial import spatial_figures
        return spatial_figures(result)
    figures = {"fig2": figure2(result), "fig3": figure3(result)}
    change = result.scenario.plant.parameter_change.time_s
    if change < (result.t[-1] if len(result.t) else 0.0):
        figures["fig4"] = figure4(result)
    return figures


def _at_least_span(ax, span):
    lo, hi = ax.get_ylim()
    if hi - lo < span:
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - span / 2, mid + span / 2)


def _num(value):
    """Three significant digits, typographic minus."""
    if not np.isfinite(value):
        return "n/a"
    return f"{value:.3g}".replace("-", "\N{MINUS SIGN}")


def _signed(value, decimals=1):
    """'+4.5' / '−13.8' with a typographic minus, as on the tick labels."""
    return f"{value:+.{decimals}f}".replace("-", "\N{MINUS SIGN}")


def _percent(fraction):
    return f"{_signed(100 * fraction, 0)} %"


# ---- `sensorless plot RUN_DIR` --------------------------------------------------------------

def parse_formats(text: str) -> tuple[str, ...]:
    """'png,pdf' -> ('png', 'pdf'); ConfigError naming --format for anything else."""
    from .errors import ConfigError

    allowed = [s[1:] for s in SUFFIXES]
    formats = tuple(dict.fromkeys(f.strip().lower().lstrip(".") for f in text.split(",")))
    bad = [f for f in formats if f not in allowed]
    if bad or not formats:
        raise ConfigError("--format", text, f"allowed: a comma-separated list of {', '.join(allowed)}")
    return formats


def _is_run(folder: Path) -> bool:
    return all((folder / name).is_file() for name in ("result.npz", "run.json", "scenario.toml"))


def folder_figures(folder) -> dict:
    """{name: Figure} for a saved folder: a run (fig2, fig3, fig4 with a parameter change),
    a `reproduce` folder (the paper's fig2-4 from its scenario folders) or a `compare`
    folder (force_tracking, force_estimation from its traces.npz). ConfigError otherwise."""
    from .errors import ConfigError
    from .results import Result

    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError("RUN_DIR", str(folder), "not a folder")
    if _is_run(folder):
        return run_figures(Result.load(folder))
    if (folder / "traces.npz").is_file() and (folder / "comparison.csv").is_file():
        from . import compare

        rows, base = compare.load_traces(folder)
        return {Path(name).stem: fig for name, fig in compare.figures(rows, base).items()}
    runs = {p.name: p for p in sorted(folder.iterdir()) if p.is_dir() and _is_run(p)}
    if "paper-fig2-3" in runs and "paper-fig4" in runs:
        return paper_figures({name: Result.load(path) for name, path in runs.items()})
    raise ConfigError("RUN_DIR", str(folder),
                      "not a saved run (result.npz, run.json, scenario.toml), a 'reproduce' "
                      "folder or a 'compare' folder (comparison.csv, traces.npz)")


def write_folder_figures(folder, formats=("png",), out=None) -> list[Path]:
    """Draw `folder`'s figures (folder_figures) into `out` (default: the folder itself)."""
    from .outdir import check_output_dir

    if out is not None:
        check_output_dir(out)  # before drawing: a device or a path through a file is refused
    figures = folder_figures(folder)
    out = Path(out) if out is not None else Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    return [save_figure(fig, out / f"{name}.{fmt}") for name, fig in figures.items()
            for fmt in formats]


def add_plot_command(sub):
    """Register `sensorless plot` on the CLI's subparsers; returns its handler."""
    parser = sub.add_parser(
        "plot", help="draw a saved run's figures (run, reproduce or compare folder)",
        description="Draw the figures of a saved folder without simulating: a run folder "
                    "(fig2, fig3, and fig4 if its plant's parameters change), a 'reproduce' "
                    "folder (the paper's fig2-4) or a 'compare' folder (its overlays).")
    parser.add_argument("run_dir", metavar="RUN_DIR", help="folder written by run, reproduce or compare")
    parser.add_argument("--format", default="png", metavar="FORMATS",
                        help="comma-separated list of png, pdf, svg (default: png)")
    parser.add_argument("--out", default=None, help="output folder (default: RUN_DIR)")
    return plot_command


def plot_command(args) -> int:
    formats = parse_formats(args.format)
    paths = write_folder_figures(args.run_dir, formats, args.out)
    print(f"wrote {', '.join(p.name for p in paths)} in {paths[0].parent if paths else args.run_dir}")
    return 0
