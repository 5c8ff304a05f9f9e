"""Is every plotted series visible? Render with Agg, hide one line, render again: a visible
series changes pixels inside its own axes, and some of them have its colour.

A series drawn in parts (plots.Row: a start-up panel and a main panel, the parts sharing a
gid) is visible if one of its parts is. Only the axes under test is drawn while its lines
are checked (the others are hidden), which keeps the many re-renders fast; a line can only
be hidden by what is drawn in its own axes.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgb

DPI = 100  # the re-renders stay fast; a 1 pt line is 1.4 px wide
MIN_PIXELS = 8  # a visible series draws at least a few pixels of its own colour
COLOUR_TOLERANCE = 60  # RGB distance: antialiased line pixels stay close to the colour


def _render(canvas):
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].astype(int)


def _all_axes(fig):
    out = []
    for ax in fig.axes:
        out += [ax] + list(ax.child_axes)
    return out


def series(fig):
    """(axes, line) of every data series: lines with more than two samples (axvline,
    axhline and legend handles have two or none)."""
    return [(ax, line) for ax in _all_axes(fig) for line in ax.lines
            if len(np.atleast_1d(line.get_xdata())) > 2 and line.get_visible()]


def pixels_per_line(fig):
    """{line: number of pixels of its colour that disappear when it is hidden}."""
    fig.set_dpi(DPI)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    fig.set_layout_engine("none")  # keep the laid-out positions; no re-layout per render
    everything = _all_axes(fig)
    out = {}
    by_axes = defaultdict(list)
    for ax, line in series(fig):
        by_axes[ax].append(line)
    for ax, lines in by_axes.items():
        others = [a for a in everything if a is not ax and a.get_visible()]
        for a in others:
            a.set_visible(False)
        base = _render(canvas)
        box = ax.get_window_extent()
        height = base.shape[0]
        rows = slice(max(int(height - box.y1), 0), int(height - box.y0))
        cols = slice(max(int(box.x0), 0), int(box.x1))
        for line in lines:
            line.set_visible(False)
            without = _render(canvas)
            line.set_visible(True)
            changed = np.any(base[rows, cols] != without[rows, cols], axis=-1)
            colour = 255 * np.array(to_rgb(line.get_color()))
            near = np.linalg.norm(base[rows, cols] - colour, axis=-1) < COLOUR_TOLERANCE
            out[line] = int(np.count_nonzero(changed & near))
        for a in others:
            a.set_visible(True)
    return out


def invisible_series(fig):
    """[(axes title, gid or label, pixels)] of the series that cannot be seen anywhere."""
    counts = pixels_per_line(fig)
    groups = defaultdict(list)
    for ax, line in series(fig):
        groups[line.get_gid() or id(line)].append((ax, line))
    missing = []
    for parts in groups.values():
        best = max(counts[line] for _, line in parts)
        if best < MIN_PIXELS:
            ax, line = parts[0]
            missing.append((ax.get_title(loc="left") or ax.get_title(),
                            line.get_gid() or line.get_label(), best))
    return missing
