"""Figures of a spatial run (issue 12): the force and its estimate, and the tool in space.

    force   (a) lam, lam_hat, lam_des (N); (b) lam - lam_des and lam_hat - lam (N)
    tool    (a) the tool point's path in 3-D with the desired one; (b) from above (x, y);
            (c) from the side (x, z); (d) |p - p_des| (mm) and the orientation error (deg,
            the angle of R_des^T R); (e) the constraint value phi (m): the drift of the
            rigid contact
With m > 1 constraints (a groove) every force and constraint value is drawn per
constraint (subscripts 1..m; the first in the colours of m = 1).
"""

from __future__ import annotations

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from . import plots


def _columns(v, K):
    """A per-constraint series as (K, m) columns (m = 1 for a 1-D one)."""
    return np.reshape(v, (K, -1))


# (true, estimate) colours per constraint, and the desired value's line style
COLOURS = (("C0", "C3"), ("C2", "C1"), ("C4", "C5"))
DASHES = ("k--", "k:", "k-.")


def force_figure(r) -> Figure:
    fig = Figure(figsize=(8.0, 5.6), layout="constrained")
    a, b = fig.subplots(2, 1, sharex=True)
    K = len(r.t)
    lam, lam_hat, lam_des = (_columns(v, K) for v in (r.lam, r.lam_hat, r.lam_des))
    m = lam.shape[1]
    sub = (lambda i: "") if m == 1 else (lambda i: f"_{i + 1}")
    for i in range(m):
        true, estimate = COLOURS[i % len(COLOURS)]
        a.plot(r.t, lam_des[:, i], DASHES[i % len(DASHES)], lw=1.0, label=rf"$\lambda{sub(i)}^d$"
               if m > 1 else r"$\lambda_d$")
        a.plot(r.t, lam[:, i], color=true, lw=1.2, label=rf"$\lambda{sub(i)}$ (true)")
        a.plot(r.t, lam_hat[:, i], color=estimate, lw=0.9, alpha=0.8,
               label=rf"$\hat\lambda{sub(i)}$ (estimate)")
    a.set_ylabel("force [N]")
    a.set_title("(a) contact force, desired and estimated", loc="left", fontsize=10)
    lo, hi = np.percentile(r.lam_des, [0, 100])
    a.set_ylim(lo - 0.5 * max(hi - lo, 4.0), hi + 0.5 * max(hi - lo, 4.0))
    # one column per constraint (its desired, true and estimated force), placed off the lines
    a.legend(fontsize=8, ncols=3 if m == 1 else m, loc="lower right" if m == 1 else "best")
    b.axhline(0.0, color="0.6", lw=0.6)
    for i in range(m):
        true, estimate = COLOURS[i % len(COLOURS)]
        b.plot(r.t, lam[:, i] - lam_des[:, i], color=true, lw=1.0,
               label=rf"$\lambda{sub(i)}-\lambda{sub(i)}^d$" if m > 1 else r"$\lambda-\lambda_d$")
        b.plot(r.t, lam_hat[:, i] - lam[:, i], color=estimate, lw=0.8, alpha=0.8,
               label=rf"$\hat\lambda{sub(i)}-\lambda{sub(i)}$")
    late = r.t >= 0.5
    if np.any(late):
        span = max(np.max(np.abs(r.lam - r.lam_des)[late]), np.max(np.abs(r.lam_hat - r.lam)[late]))
        b.set_ylim(-1.5 * span - 1e-3, 1.5 * span + 1e-3)
    b.set_ylabel("error [N]")
    b.set_xlabel("t [s]")
    b.set_title("(b) tracking and estimation errors (after the 0.5 s observer start-up: "
                "the axis is scaled to t >= 0.5 s)", loc="left", fontsize=10)
    b.legend(fontsize=8, ncols=2, loc="upper right")
    fig.suptitle(plots.describe_run(r), fontsize=9)
    return fig


def tool_figure(r) -> Figure:
    fig = Figure(figsize=(10.0, 7.5), layout="constrained")
    grid = fig.add_gridspec(3, 3, height_ratios=[1.6, 1, 1], width_ratios=[1.2, 1, 1])
    top = fig.add_subplot(grid[0, 1])
    side = fig.add_subplot(grid[0, 2])
    err = fig.add_subplot(grid[1, :])
    drift = fig.add_subplot(grid[2, :], sharex=err)
    top.plot(1e3 * r.x_des, 1e3 * r.y_des, "k--", lw=1.0, label="desired")
    top.plot(1e3 * r.x, 1e3 * r.y, color="C0", lw=1.0, label="actual")
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x [mm]")
    top.set_ylabel("y [mm]")
    top.set_title("(b) tool point from above", loc="left", fontsize=10)
    top.legend(fontsize=8)
    side.plot(1e3 * r.x_des, 1e3 * r.z_des, "k--", lw=1.0)
    side.plot(1e3 * r.x, 1e3 * r.z, color="C0", lw=1.0)
    # equal axes: a flat path looks flat, not its round-off magnified to the axis height
    side.set_aspect("equal", adjustable="datalim")
    side.set_xlabel("x [mm]")
    side.set_ylabel("z [mm]")
    side.set_title("(c) from the side", loc="left", fontsize=10)
    tip = np.sqrt((r.x - r.x_des) ** 2 + (r.y - r.y_des) ** 2 + (r.z - r.z_des) ** 2)
    err.plot(r.t, 1e3 * tip, color="C0", lw=1.0, label=r"$|p-p_d|$ [mm]")
    err2 = err.twinx()
    err2.plot(r.t, np.degrees(r.phi_tool), color="C2", lw=0.9, label="orientation error [deg]")
    err.set_ylabel(r"$|p-p_d|$ [mm]", color="C0")  # the axes of each line in its colour
    err2.set_ylabel("orientation [deg]", color="C2")
    err.set_yscale("log")
    err2.set_yscale("log")
    err.set_title("(d) tool point error (log) and orientation error (angle of "
                  r"$R_d^T R$, log)", loc="left", fontsize=10)
    phi = _columns(r.phi, len(r.t))
    for i in range(phi.shape[1]):
        drift.plot(r.t, phi[:, i], color=("C1", "C2", "C4")[i % 3], lw=0.9,
                   label=rf"$\phi_{i + 1}$")
    if phi.shape[1] > 1:
        drift.legend(fontsize=8, ncols=phi.shape[1])
    drift.set_ylabel(r"$\phi(q)$ [m]")
    drift.set_xlabel("t [s]")
    drift.set_title(f"(e) constraint value (max |phi| = {np.max(np.abs(r.phi)):.2g} m)",
                    loc="left", fontsize=10)
    space = fig.add_subplot(grid[0, 0], projection="3d")
    space.plot(1e3 * r.x_des, 1e3 * r.y_des, 1e3 * r.z_des, "k--", lw=1.0)
    space.plot(1e3 * r.x, 1e3 * r.y, 1e3 * r.z, color="C0", lw=1.0)
    path = 1e3 * np.column_stack([r.x_des, r.y_des, r.z_des, r.x, r.y, r.z]).reshape(-1, 3)
    lo, hi = path.min(axis=0), path.max(axis=0)
    centre, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) + 1.0  # mm, equal axes
    space.set_xlim(centre[0] - half, centre[0] + half)
    space.set_ylim(centre[1] - half, centre[1] + half)
    space.set_zlim(centre[2] - half, centre[2] + half)
    space.set_box_aspect((1.0, 1.0, 1.0))
    for axis in (space.xaxis, space.yaxis, space.zaxis):  # 3 ticks: their labels apart
        axis.set_major_locator(MaxNLocator(3))
    space.set_xlabel("x [mm]", fontsize=8)
    space.set_ylabel("y [mm]", fontsize=8, labelpad=8)  # its slant box off the tick labels
    space.set_zlabel("z [mm]", fontsize=8)
    space.tick_params(labelsize=7)
    space.set_title("(a) in space", loc="left", fontsize=10)
    fig.suptitle(plots.describe_run(r), fontsize=9)
    plots.fit_3d_axis_labels(fig)  # (a)'s z label off (b)'s y label
    return fig


# captions of spatial_figures' figures (report, README)
CAPTIONS = {
    "force": "contact force per constraint: true λ, the estimate λ̂, desired λ_d and the "
             "errors λ − λ_d, λ̂ − λ",
    "tool": "tool point: path from above, from the side and in space with the desired one; "
            "position error |p − p_d| and orientation error (angle of R_dᵀR); constraint "
            "drift φ",
}


def spatial_figures(result) -> dict:
    with matplotlib.rc_context({"font.size": 9}):
        return {"force": force_figure(result), "tool": tool_figure(result)}
