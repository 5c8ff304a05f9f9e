"""Is every piece of text in a figure readable? Render with Agg and compare the window
extents (pixels) of the text a reader needs: axis labels, the tick labels inside the view
limits, offset texts, titles, legends, free texts. A label must lie inside the figure, and
no two of these may overlap (a legend over tick labels, one panel's axis label on the
next panel's), except pairs a caller allows.

Ticks outside an axis' view interval are not drawn, so they are not counted; nor are empty
texts.
"""

from __future__ import annotations

import itertools

from matplotlib.backends.backend_agg import FigureCanvasAgg

SLACK = 0.5  # px: extents are float; half a pixel of a glyph's box is not visible


def _axes(ax):
    return [ax.xaxis, ax.yaxis] + ([ax.zaxis] if hasattr(ax, "zaxis") else [])


def _ticks_in_view(axis):
    lo, hi = sorted(axis.get_view_interval())
    tol = 1e-9 * max(abs(lo), abs(hi), 1e-300)  # a tick at the limit, up to round-off
    return [t for t in axis.get_major_ticks() if lo - tol <= t.get_loc() <= hi + tol]


def texts(fig) -> list[tuple[str, object]]:
    """(name, Bbox in pixels) of every drawn text of `fig` (rendered here with Agg)."""
    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    out = []

    def add(name, artist):
        if artist.get_visible() and artist.get_text():
            out.append((name, artist.get_window_extent(renderer)))

    for i, ax in enumerate(fig.axes):
        for axis in _axes(ax):
            add(f"axes {i} {axis.axis_name} label", axis.label)
            add(f"axes {i} {axis.axis_name} offset", axis.get_offset_text())
            for tick in _ticks_in_view(axis):
                for label in (tick.label1, tick.label2):
                    add(f"axes {i} {axis.axis_name} tick {label.get_text()}", label)
        for title in (ax.title, ax._left_title, ax._right_title):
            add(f"axes {i} title", title)
        for text in ax.texts:
            add(f"axes {i} text {text.get_text()[:20]!r}", text)
        if ax.get_legend() is not None:
            out.append((f"axes {i} legend", ax.get_legend().get_window_extent(renderer)))
    for j, legend in enumerate(fig.legends):
        out.append((f"figure legend {j}", legend.get_window_extent(renderer)))
    if fig._suptitle is not None:
        add("suptitle", fig._suptitle)
    return out


def problems(fig, allowed=()) -> list[str]:
    """What a reader cannot read: texts clipped by the figure's edge and overlapping pairs
    (`allowed`: pairs of name prefixes that may overlap, e.g. a text drawn on purpose
    over an axes' grid)."""
    found = texts(fig)
    edge = fig.bbox
    out = [f"clipped: {name} {box.bounds}" for name, box in found
           if box.x0 < edge.x0 - SLACK or box.y0 < edge.y0 - SLACK
           or box.x1 > edge.x1 + SLACK or box.y1 > edge.y1 + SLACK]
    for (a, box_a), (b, box_b) in itertools.combinations(found, 2):
        if any(a.startswith(p) and b.startswith(q) or a.startswith(q) and b.startswith(p)
               for p, q in allowed):
            continue
        overlap = (min(box_a.x1, box_b.x1) - max(box_a.x0, box_b.x0),
                   min(box_a.y1, box_b.y1) - max(box_a.y0, box_b.y0))
        if min(overlap) > SLACK:
            out.append(f"overlap: {a} | {b}")
    return out
