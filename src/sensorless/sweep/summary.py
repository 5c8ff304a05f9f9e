"""The table `sensorless sweep` prints at the end: counts, rate, and the kept metrics."""

from __future__ import annotations

import numpy as np


def best_per_level(frame, study, metric):
    """For a two-axis value grid: the first axis's value with the smallest `metric` at
    each value of the second axis (ok members only); [] otherwise."""
    value_axes = [a.setting for a in study.axes if not a.random]
    if len(value_axes) != 2 or study.monte_carlo:
        return []
    tuned, level = value_axes
    ok = frame[frame["status"] == "ok"]
    out = []
    for value, group in ok.groupby(level, sort=True):
        if group[metric].notna().any():
            best = group.loc[group[metric].idxmin()]
            out.append((value, best[tuned], float(best[metric])))
    return out


def format_summary(frame, study, stats) -> str:
    lines = []
    rate = stats["ran"] / stats["elapsed_s"] if stats.get("elapsed_s") else float("nan")
    ok = frame["status"] == "ok"
    lines.append(f"{study.name}: {stats['members']} members, {stats['ran']} run "
                 f"({stats['chunks']} chunks, {stats.get('elapsed_s', 0.0):.1f} s, "
                 f"{rate:.3g} members/s), {stats['skipped']} already stored; "
                 f"{int(ok.sum())} ok, {int((frame['status'] == 'diverged').sum())} diverged"
                 + (f", {int(tripped)} tripped the supervisor"
                    if (tripped := (frame["status"] == "tripped").sum()) else ""))
    head = f"{'metric (whole run)':<34} {'min':>10} {'p5':>10} {'median':>10} {'p95':>10} {'max':>10}"
    lines += [head, "-" * len(head)]
    for name in study.keep:
        values = frame.loc[ok, f"{name}@run"].to_numpy(float)
        values = values[np.isfinite(values)]
        if not len(values):
            lines.append(f"{name:<34} {'(none)':>10}")
            continue
        q = np.percentile(values, [0, 5, 50, 95, 100])
        lines.append(f"{name:<34} " + " ".join(f"{v:>10.4g}" for v in q))
    best = best_per_level(frame, study, f"{study.keep[0]}@run")
    if best:
        tuned, level = [a.setting for a in study.axes if not a.random]
        lines.append(f"best {tuned} per {level} (smallest {study.keep[0]} over the run):")
        lines += [f"  {level} = {value:<10g} -> {tuned} = {arg:<10.4g} ({study.keep[0]} = {m:.4g})"
                  for value, arg, m in best]
    return "\n".join(lines)


__all__ = ["best_per_level", "format_summary"]
