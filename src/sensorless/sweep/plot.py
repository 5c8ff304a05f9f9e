"""Figures of a stored sweep (DIR/study.json + DIR/results): never runs a simulation.

One varied value axis: each kept metric against the axis value, the median over the other
axes (random draws included) with 5-95 % and 25-75 % quantile bands. Two or more: a
heatmap over the first two varied value axes (the median over the others; a red x where a
member diverged, a star at the smallest value of each row). Monte Carlo (random axes and no
varied value axis): a histogram and the empirical CDF of each metric, with the 95th
percentile marked. Diverged members are left out of the figures and counted in titles.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from .store import MANIFEST, read

FORMATS = ("png", "pdf", "svg")


def _manifest(directory):
    path = Path(directory) / MANIFEST
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError("DIR", str(directory), f"is not a sweep folder (no {MANIFEST})") from None
    except (OSError, ValueError) as exc:
        raise ConfigError("DIR", str(directory), f"{MANIFEST} cannot be read ({exc.__class__.__name__})") from None


def _numeric(series):
    return series.dtype.kind in "if"


def _label(metric):
    name, _, window = metric.partition("@")
    return f"{name} ({'whole run' if window == 'run' else window + ' s'})"


def _log_axis(values, kind):
    values = np.asarray(values, float)
    return kind in ("logspace", "loguniform") and np.all(values > 0)


def plot_line(ax, frame, axis, metric, kind):
    groups = frame.groupby(axis, sort=True)[metric]
    x = np.array(list(groups.groups))
    if not _numeric(frame[axis]):
        positions = np.arange(len(x))
    else:
        positions = x.astype(float)
    q = np.array([[np.nanpercentile(g, p) if np.isfinite(g).any() else np.nan
                   for p in (5, 25, 50, 75, 95)] for _, g in groups])
    ax.fill_between(positions, q[:, 0], q[:, 4], alpha=0.2, color="C0", label="5-95 %")
    ax.fill_between(positions, q[:, 1], q[:, 3], alpha=0.35, color="C0", label="25-75 %")
    ax.plot(positions, q[:, 2], "o-", color="C0", label="median")
    if not _numeric(frame[axis]):
        ax.set_xticks(positions, [str(v) for v in x], rotation=30)
    elif _log_axis(positions, kind):
        ax.set_xscale("log")
    ax.set_xlabel(axis)
    ax.set_ylabel(_label(metric))
    ax.grid(True, alpha=0.3)
    if len(frame) > len(x):
        ax.legend(fontsize=8)


def plot_heatmap(fig, ax, frame, xaxis, yaxis, metric):
    """Median of the ok members per cell; a red x where some member diverged."""
    from matplotlib.colors import LogNorm

    ok = frame[frame["status"] == "ok"]
    table = ok.pivot_table(index=yaxis, columns=xaxis, values=metric, aggfunc="median").reindex(
        index=sorted(frame[yaxis].unique()), columns=sorted(frame[xaxis].unique()))
    diverged = (frame.assign(bad=frame["status"] != "ok")
                .pivot_table(index=yaxis, columns=xaxis, values="bad", aggfunc="any")
                .reindex(index=table.index, columns=table.columns, fill_value=False))
    grid = table.to_numpy(float)
    finite = grid[np.isfinite(grid)]
    norm = (LogNorm(finite.min(), finite.max()) if len(finite) and finite.min() > 0
            and finite.max() > 30 * finite.min() else None)
    image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis", norm=norm)
    rows, cols = np.nonzero(diverged.to_numpy(bool))
    if len(rows):
        ax.plot(cols, rows, "x", color="red", markersize=8, mew=2, ls="none",
                label="a member diverged")
    ax.set_xticks(range(len(table.columns)), [f"{v:.3g}" if isinstance(v, float) else str(v)
                                              for v in table.columns], rotation=45, fontsize=8)
    ax.set_yticks(range(len(table.index)), [f"{v:.3g}" if isinstance(v, float) else str(v)
                                            for v in table.index], fontsize=8)
    ax.set_xlabel(xaxis)
    ax.set_ylabel(yaxis)
    has = np.isfinite(grid).any(axis=1)
    if has.any():  # the smallest value in each row
        best = np.nanargmin(np.where(np.isfinite(grid), grid, np.inf), axis=1)
        ax.plot(best[has], np.arange(len(grid))[has], "*", color="white", mec="black", markersize=12, ls="none",
                label="smallest per row")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=2, frameon=False)
    fig.colorbar(image, ax=ax, label=_label(metric))


def plot_monte_carlo(axes, values, metric):
    values = np.sort(values[np.isfinite(values)])
    p95 = float(np.percentile(values, 95))
    hist, cdf = axes
    hist.hist(values, bins=min(50, max(10, len(values) // 20)), color="C0", alpha=0.8)
    hist.axvline(p95, color="C3", ls="--", label=f"95th percentile {p95:.4g}")
    hist.set_xlabel(_label(metric))
    hist.set_ylabel("members")
    hist.legend(fontsize=8)
    cdf.step(values, np.arange(1, len(values) + 1) / len(values), where="post", color="C0")
    cdf.axvline(p95, color="C3", ls="--")
    cdf.axhline(0.95, color="C3", ls=":", lw=0.8)
    cdf.set_xlabel(_label(metric))
    cdf.set_ylabel("empirical CDF")
    for ax in axes:
        ax.grid(True, alpha=0.3)


def sweep_figures(directory, metrics=None, frame=None) -> dict:
    """{metric: Figure}, one per kept metric (whole run, or `metrics` NAME@WINDOW), drawn
    from the stored chunks (`frame`: them as `read` gives them, if already read)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory = Path(directory)
    manifest = _manifest(directory)
    frame = read(directory) if frame is None else frame
    keep = manifest["signature"]["keep"]
    metrics = metrics or [f"{name}@run" for name in keep]
    for metric in metrics:
        if metric not in frame.columns or metric in manifest["signature"]["axes"]:
            known = [c for c in frame.columns if "@" in c]
            raise ConfigError("--metric", metric, f"allowed: {', '.join(known)}")
    ok = frame[frame["status"] == "ok"]
    axes_info = manifest["axes"]
    random = any(a["random"] for a in axes_info)
    varied = [a for a in axes_info if not a["random"] and frame[a["setting"]].nunique() > 1]
    figures = {}
    for metric in metrics:
        name = manifest.get("name", "sweep")
        if len(varied) >= 2:
            fig, ax = plt.subplots(figsize=(7, 5))
            plot_heatmap(fig, ax, frame, varied[0]["setting"], varied[1]["setting"], metric)
            fig.suptitle(f"{name} (median over other axes)" if len(frame) > len(
                frame.groupby([varied[0]["setting"], varied[1]["setting"]])) else name)
        elif varied or not random:
            axis = (varied or axes_info)[0]
            fig, ax = plt.subplots(figsize=(7, 4.5))
            plot_line(ax, ok, axis["setting"], metric, axis["kind"])
            ax.set_title(name)
        else:
            fig, axes = plt.subplots(1, 2, figsize=(10, 4))
            plot_monte_carlo(axes, ok[metric].to_numpy(float), metric)
            fig.suptitle(f"{name}: {len(ok)} members ok, {len(frame) - len(ok)} diverged")
        fig.tight_layout()
        figures[metric] = fig
    return figures


def sweep_plot(directory, *, fmt="png", metrics=None) -> list[Path]:
    """Write one figure per kept metric (whole run, or `metrics` NAME@WINDOW) to DIR/plots."""
    import matplotlib.pyplot as plt

    from ..atomic import atomic_write

    if fmt not in FORMATS:
        raise ConfigError("--format", fmt, f"allowed: {', '.join(FORMATS)}")
    directory = Path(directory)
    figures = sweep_figures(directory, metrics)
    out = directory / "plots"
    out.mkdir(exist_ok=True)
    paths = []
    for metric, fig in figures.items():
        path = out / f"{metric.replace('@', '_at_')}.{fmt}"
        with atomic_write(path) as fh:
            fig.savefig(fh, format=fmt, dpi=120)
        plt.close(fig)
        paths.append(path)
    return paths


__all__ = ["FORMATS", "sweep_figures", "sweep_plot"]
