"""The 3-D scene of `sensorless animate` for a spatial run (issue 12): a URDF arm on a
plane, sphere, cylinder or groove.

Drawn per frame: the chain through its joint origins (the robot's `joint_points`, the
compiled forward kinematics), the tool point, its trace and its desired path; fixed: the
surface (a plane patch, a sphere or cylinder wireframe, the groove's two flanks). The
force the tool applies to the surface is drawn as arrows from the tool point along minus
each constraint's unit normal n_r (into the surface for lam_r > 0), one for the true force
lam_r and one for the estimate lam_hat_r, per constraint r = 1..m, FORCE_SCALE m per N.
Pure drawing from a saved Result: nothing here simulates.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
from matplotlib.figure import Figure

from . import plots
from .animate import (ARM_COLOR, FRAME_SIZE, LAM_COLOR, LAM_HAT_COLOR, PATH_COLOR,
                      SURFACE_COLOR, TRACE_COLOR, joint_points)
from .errors import ConfigError

FORCE_SCALE = 0.004  # m of arrow per N (20 N -> 8 cm, in a scene about 1 m across)
ARROW_GAP = 0.02  # m: the true and estimated arrows of a constraint side by side
HEAD = 0.25  # arrow head length / arrow length
VIEW = (22.0, -58.0)  # elevation, azimuth of the camera, degrees
PATCH = 0.15  # m: how far the surface is drawn beyond the desired path


def tool_points(result) -> np.ndarray:
    """(K, 3): the run's tool point (x, y, z columns), m."""
    return np.column_stack([result.x, result.y, result.z])


def constraint_normals(surface, p) -> np.ndarray:
    """(m, 3): the unit normal of each constraint at the point p (grad phi_r, towards the
    tool's side): the groove's two plane normals, or the m = 1 surface's gradient."""
    normals = getattr(surface, "normals", None)  # surfaces with m > 1 give theirs
    return np.atleast_2d(normals if normals is not None else surface.gradient(p))


def _per_constraint(v, K):
    return np.reshape(np.asarray(v, float), (K, -1))


def _perpendicular(d, hint):
    """A unit vector perpendicular to d, in the plane of d and `hint` when they differ."""
    side = np.cross(d, hint)
    if np.linalg.norm(side) < 1e-9 * max(np.linalg.norm(d), 1e-300):
        side = np.cross(d, np.eye(3)[np.argmin(np.abs(d))])
    return side / np.linalg.norm(side)


def arrow_path(start, vector, view_dir) -> np.ndarray:
    """(5, 3): an arrow as one polyline, start -> end -> head barb -> end -> other barb; the
    barbs lie in the plane of the arrow and the line of sight, so they are seen open."""
    start = np.asarray(start, float)
    end = start + vector
    length = float(np.linalg.norm(vector))
    if length == 0.0:
        return np.vstack([start] * 5)
    d = vector / length
    side = np.cross(_perpendicular(d, view_dir), d)
    back = end - HEAD * length * d
    return np.vstack([start, end, back + 0.5 * HEAD * length * side, end,
                      back - 0.5 * HEAD * length * side])


def force_arrows(result, surface, k, view_dir=None) -> list[tuple[str, int, np.ndarray]]:
    """The force arrows of sample k: (which, r, path) with which 'lam' or 'lam_hat', r the
    constraint (0-based) and path `arrow_path`'s polyline, whose first two rows are the
    arrow's start and end: end - start = -FORCE_SCALE lam_r n_r (the force on the surface).
    The two arrows of a constraint start ARROW_GAP apart across it."""
    view_dir = _view_direction(*VIEW) if view_dir is None else view_dir
    K = len(result.t)
    p = tool_points(result)[k]
    normals = constraint_normals(surface, p)
    out = []
    for which, values, shift in (("lam", result.lam, -0.5), ("lam_hat", result.lam_hat, 0.5)):
        forces = _per_constraint(values, K)[k]
        for r, n in enumerate(normals):
            start = p + shift * ARROW_GAP * _perpendicular(n, view_dir)
            out.append((which, r, arrow_path(start, -FORCE_SCALE * forces[r] * n, view_dir)))
    return out


def _view_direction(elev_deg, azim_deg):
    """The unit vector from the scene towards the camera (mplot3d's elevation, azimuth)."""
    elev, azim = np.radians([elev_deg, azim_deg])
    return np.array([math.cos(elev) * math.cos(azim), math.cos(elev) * math.sin(azim),
                     math.sin(elev)])


def _plane_basis(n):
    e1 = _perpendicular(n, np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.eye(3)[0])
    return e1, np.cross(n, e1)


# ---- the surfaces (one drawing per geometry type) -------------------------------------

def _draw_plane(ax, surface, path):
    n = np.asarray(surface.gradient(path[0]))
    centre = surface.project(path.mean(axis=0))
    e1, e2 = _plane_basis(n)
    half = PATCH + 0.5 * float(np.max(np.ptp(path @ np.column_stack([e1, e2]), axis=0)))
    s = np.linspace(-half, half, 2)
    a, b = np.meshgrid(s, s)
    xyz = centre[:, None, None] + e1[:, None, None] * a + e2[:, None, None] * b
    ax.plot_surface(*xyz, color=SURFACE_COLOR, alpha=0.25, linewidth=0, shade=False)
    return xyz.reshape(3, -1).T


def _draw_sphere(ax, surface, path):
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 25), np.linspace(0, np.pi, 13))
    c, R = np.asarray(surface.centre, float), float(surface.radius)
    xyz = c[:, None, None] + R * np.array([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v),
                                           np.cos(v)])
    ax.plot_wireframe(*xyz, color=SURFACE_COLOR, lw=0.4, alpha=0.6)
    return xyz.reshape(3, -1).T


def _draw_cylinder(ax, surface, path):
    a = np.asarray(surface.point, float)
    u = np.asarray(surface.direction, float)
    u = u / np.linalg.norm(u)
    along = (path - a) @ u
    e1, e2 = _plane_basis(u)
    s, w = np.meshgrid(np.linspace(along.min() - PATCH, along.max() + PATCH, 7),
                       np.linspace(0, 2 * np.pi, 25))
    R = float(surface.radius)
    xyz = (a[:, None, None] + u[:, None, None] * s
           + R * (e1[:, None, None] * np.cos(w) + e2[:, None, None] * np.sin(w)))
    ax.plot_wireframe(*xyz, color=SURFACE_COLOR, lw=0.4, alpha=0.6)
    return xyz.reshape(3, -1).T


def _draw_groove(ax, surface, path):
    """The two flanks: each plane from the groove's line towards the other plane's tool
    side (where phi of the other constraint >= 0)."""
    N = surface.normals
    u = surface.direction
    a = np.asarray(surface.point, float)
    along = (path - a) @ u
    s = np.linspace(along.min() - PATCH, along.max() + PATCH, 2)
    corners = []
    for r in range(2):
        w = np.cross(N[r], u)
        w = w if w @ N[1 - r] > 0 else -w  # into the other plane's tool side
        S, T = np.meshgrid(s, np.linspace(0.0, PATCH, 2))
        xyz = a[:, None, None] + u[:, None, None] * S + w[:, None, None] * T
        ax.plot_surface(*xyz, color=("0.45", "0.7")[r], alpha=0.4, linewidth=0, shade=False)
        edge = xyz.reshape(3, -1).T[[0, 1, 3, 2, 0]]  # the flank's outline
        ax.plot(*edge.T, color=SURFACE_COLOR, lw=0.8)
        corners.append(xyz.reshape(3, -1).T)
    # look 20 deg off the groove's line: its V cross-section is seen, not its side
    ax.view_init(VIEW[0], math.degrees(math.atan2(u[1], u[0])) - 20.0)
    return np.vstack(corners)


# by the geometry's class (the surface kinds plane, sphere, cylinder, groove build them)
SURFACE_DRAWINGS = {"Plane": _draw_plane, "Sphere": _draw_sphere,
                    "Cylinder": _draw_cylinder, "Groove": _draw_groove}


def draw_surface(ax, result, surface, path) -> np.ndarray:
    """Draw the run's surface near `path` (K, 3); returns points that bound the drawing."""
    drawing = SURFACE_DRAWINGS.get(type(surface).__name__)
    if drawing is None:
        raise ConfigError("surface.kind", getattr(result.scenario.surface, "kind", "?"),
                          "cannot be drawn in 3-D; allowed: "
                          + ", ".join(name.lower() for name in SURFACE_DRAWINGS))
    return drawing(ax, surface, path)


def _equal_limits(ax, points):
    lo, hi = np.nanmin(points, axis=0), np.nanmax(points, axis=0)  # a diverged run's NaN
    centre, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) + 0.05
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))


# ---- the scene ---------------------------------------------------------------------------

def spatial_scene(result):
    """(figure, draw) of a spatial run: draw(k) shows sample k. `draw.artists` names what
    it updates: `arm`, `tool`, `trace` (Line3D) and `arrows`, a list of (which, r, Line3D)
    in `force_arrows`' order."""
    robot = result.scenario.robot.build()
    if not hasattr(robot, "joint_points"):
        raise ConfigError("robot", getattr(robot, "name", "?"),
                          "cannot be drawn in 3-D: the model has no joint_points(q)")
    points = joint_points(robot, result.q)
    surface = result.scenario.surface.build()
    tool = tool_points(result)
    desired = np.column_stack([result.x_des, result.y_des, result.z_des])
    fig = Figure(figsize=FRAME_SIZE, layout="constrained")
    # drawn in the order added (surface first), not depth-sorted: the arm and the arrows
    # stay visible in front of a translucent surface patch they are under
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    ax.view_init(*VIEW)
    art = SimpleNamespace()
    bounds = draw_surface(ax, result, surface, desired)  # may turn the camera
    view_dir = _view_direction(ax.elev, ax.azim)
    lam_all = np.concatenate([np.ravel(result.lam), np.ravel(result.lam_hat), [0.0]])
    reach = min(FORCE_SCALE * float(np.nanmax(np.abs(lam_all))), 0.3)
    reach = reach if math.isfinite(reach) else 0.3  # a diverged run's force must not
    # stretch the scene to nothing
    ax.plot(*desired.T, color=PATH_COLOR, ls=(0, (4, 2)), lw=0.9, label="desired path")
    _equal_limits(ax, np.vstack([points.reshape(-1, 3), bounds, tool + reach, tool - reach]))
    (art.arm,) = ax.plot([], [], [], "-o", color=ARM_COLOR, lw=2.5, ms=3.5, mfc="white",
                        label="arm (joint origins)")
    (art.trace,) = ax.plot([], [], [], color=TRACE_COLOR, lw=1.2, label="tool trace")
    (art.tool,) = ax.plot([], [], [], "o", color=TRACE_COLOR, ms=4.0, label="tool point")
    colours = {"lam": LAM_COLOR, "lam_hat": LAM_HAT_COLOR}
    art.arrows = [(which, r, ax.plot([], [], [], color=colours[which], lw=1.6)[0])
                 for which, r, _ in force_arrows(result, surface, 0, view_dir)]
    ax.plot([], [], color=LAM_COLOR, lw=1.6, label=r"$\lambda$ (true force)")
    ax.plot([], [], color=LAM_HAT_COLOR, lw=1.6, label=r"$\hat\lambda$ (estimate)")
    fig.legend(loc="outside lower center", ncols=3, fontsize=6)
    ax.set_xlabel("x [m]", fontsize=7)
    ax.set_ylabel("y [m]", fontsize=7)
    ax.set_zlabel("z [m]", fontsize=7)
    ax.tick_params(labelsize=6)
    from matplotlib.ticker import MaxNLocator

    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):  # at most 5 ticks: no crowded labels
        axis.set_major_locator(MaxNLocator(5))
    fig.suptitle(plots.describe_run(result, brief=True), fontsize=7)
    clock = ax.text2D(0.02, 0.98, "", transform=ax.transAxes, va="top", fontsize=7,
                      family="monospace")
    K = len(result.t)
    lam, lam_hat = _per_constraint(result.lam, K), _per_constraint(result.lam_hat, K)
    m = lam.shape[1]

    def draw(k):
        art.arm.set_data_3d(*points[k].T)
        art.trace.set_data_3d(*tool[:k + 1].T)
        art.tool.set_data_3d(*tool[k:k + 1].T)
        for (_, _, line), (_, _, path) in zip(art.arrows, force_arrows(result, surface, k,
                                                                      view_dir)):
            line.set_data_3d(*path.T)
        sub = (lambda r: "") if m == 1 else (lambda r: str(r + 1))
        clock.set_text(f"t = {result.t[k]:5.2f} s\n" + "\n".join(
            f"lam{sub(r)} {lam[k, r]:6.1f} N  est. {lam_hat[k, r]:6.1f} N" for r in range(m)))

    if K:
        draw(0)
    # the layout, once, then frozen: frames only move artists, and re-solving the
    # constrained layout per frame cost a third of the time
    plots.fit_3d_axis_labels(fig)
    draw.artists = art
    return fig, draw
