"""`sensorless animate RUN_DIR --out arm.gif`, and the Fig. 1-like `setup.png`.

Both draw the arm from the joint positions of the robot's forward kinematics (`joint_points`),
the surface (eq. 45), the desired path and, in the animation, the tool's trace, arrows for
lam and lam_hat along the surface normal (pressing into the surface for lam > 0) and the time.
Pure drawing from a saved Result: nothing here simulates.

GIF needs only Pillow (a dependency of matplotlib); .mp4 needs an ffmpeg executable, found on
PATH or through imageio-ffmpeg (`pip install 'sensorless[video]'`).
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from . import plots
from .errors import ConfigError
from .outdir import check_output_file

ARM_COLOR = plots.BLUE
SURFACE_COLOR = "#555555"
PATH_COLOR = plots.BLACK
TRACE_COLOR = plots.VERMILLION
LAM_COLOR = plots.GREEN
LAM_HAT_COLOR = plots.ORANGE
FORCE_SCALE = 0.002  # m of arrow per N (60 N -> 12 cm)
FRAME_SIZE = (5.0, 4.6)  # in
FRAME_DPI = 160  # -> 800 x 736 pixels: 7-point text is 15 pixels high
FPS = 20
SPEED = 2.0  # simulated seconds per second of video (a 10 s run -> 5 s, 101 frames)
FPS_RANGE = (1, 100)  # a GIF's frame delay is counted in 1/100 s
SPEED_RANGE = (1e-3, 1e4)  # simulated seconds per second of video
MAX_FRAMES = 5000  # 4 minutes at 20 fps; each frame is drawn (~0.1 s) and kept in memory
VIDEO_SUFFIXES = (".gif", ".mp4")


# ---- kinematics of every joint --------------------------------------------------------------
# Kept apart so that a robot model that provides its own `joint_points(q)` replaces it.

def joint_points(robot, q) -> np.ndarray:
    """Points of the arm's drawing for joint angles q (n,) or (samples, n): shape
    (..., points, 2) for a planar arm, (..., points, 3) for a spatial one (world axes),
    from the base up to the tool point (m).

    Uses `robot.joint_points(q)` when the model has it; for the CRS A465 its constants (base
    plate, shoulder at (0, D1), links L1, L2, L3); otherwise the planar chain of
    `robot.link_lengths` from `robot.base` (default (0, 0)).
    """
    q = np.asarray(q, float)
    if hasattr(robot, "joint_points"):
        return np.asarray(robot.joint_points(q), float)
    if getattr(robot, "name", None) == "crs-a465":
        from .robots import crs_a465 as crs

        return _planar_chain(q, [(0.0, 0.0), (0.0, crs.D1)], np.array([crs.L1, crs.L2, crs.L3]))
    if hasattr(robot, "link_lengths"):
        base = np.asarray(getattr(robot, "base", (0.0, 0.0)), float)
        return _planar_chain(q, [base], np.asarray(robot.link_lengths, float))
    raise ConfigError("robot", getattr(robot, "name", robot),
                      "cannot be drawn: the model has neither joint_points(q) nor link_lengths")


def _robot_name(robot) -> str:
    """A registered robot's name, or the kind of a robot given as a [robot] table."""
    return robot if isinstance(robot, str) else f"{getattr(robot, 'kind', 'robot')} arm"


def _planar_chain(q, fixed, lengths):
    """Fixed points, then each joint of a planar revolute chain with relative angles q."""
    angles = np.cumsum(q, axis=-1)
    if angles.shape[-1] != len(lengths):
        raise ConfigError("robot", f"{angles.shape[-1]} joints",
                          f"the drawing has {len(lengths)} link lengths")
    steps = lengths * np.stack([np.cos(angles), np.sin(angles)], axis=-1).swapaxes(-1, -2)
    start = np.asarray(fixed[-1], float)
    chain = start + np.cumsum(steps.swapaxes(-1, -2), axis=-2)
    head = np.broadcast_to(np.asarray(fixed, float), q.shape[:-1] + (len(fixed), 2))
    return np.concatenate([head, chain], axis=-2)


# ---- the scene ------------------------------------------------------------------------------

def _surface(result):
    from .surfaces import InclinedLine

    s = result.scenario.surface
    return InclinedLine(s.angle_deg, s.offset)


def _scene_limits(points, surface, result):
    xy = np.concatenate([points.reshape(-1, 2), np.column_stack([result.x_des, result.y_des])])
    reach = FORCE_SCALE * float(np.nanmax(np.abs(np.concatenate([result.lam, result.lam_hat,
                                                               [0.0]]))))
    reach = min(reach, 0.3) if np.isfinite(reach) else 0.3  # m: a diverged run's huge
    # (or non-finite) force must not shrink the scene to nothing
    lo, hi = xy.min(axis=0) - 0.08, xy.max(axis=0) + 0.08 + reach * np.abs(surface.J_phi_x[:2])
    lo[1] = min(lo[1], -0.05)
    return lo, hi


def _draw_static(ax, result, surface, lo, hi):
    """Surface (hatched on the far side), base plate, desired path; returns nothing."""
    normal = surface.J_phi_x[:2]
    span = np.hypot(*(hi - lo)) * 1.5
    s = np.array([-span, span])
    sx, sy = surface.point(s)
    ax.plot(sx, sy, color=SURFACE_COLOR, lw=2.0, zorder=1)
    far = np.column_stack([sx, sy]) - 0.03 * normal
    poly = np.vstack([np.column_stack([sx, sy]), far[::-1]])
    ax.fill(poly[:, 0], poly[:, 1], facecolor="0.85", edgecolor="0.6", hatch="////", lw=0,
            zorder=0.5)
    ax.axhline(0.0, color="0.4", lw=1.0, zorder=0.6)
    ax.plot(result.x_des, result.y_des, color=PATH_COLOR, ls=(0, (4, 2)), lw=0.9, zorder=2,
            label="desired path")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def _force_arrow(ax, tip, normal, tangent, lam, offset, color, label):
    """The force the tool applies to the surface: an arrow from the tool point (shifted by
    `offset` along the surface) along -normal, i.e. into the surface for lam > 0."""
    start = tip + offset * tangent
    end = start - FORCE_SCALE * lam * normal
    return ax.annotate("", xy=end, xytext=start,
                       arrowprops={"arrowstyle": "-|>", "color": color, "lw": 1.6,
                                   "shrinkA": 0, "shrinkB": 0}, zorder=6, annotation_clip=False)


def _sample_frames(t, fps, speed):
    """Sample indices for a video at `fps` frames per second showing `speed` simulated
    seconds per second: one frame every speed / fps seconds of the run, ends included."""
    if len(t) == 0:
        return np.zeros(0, int)
    t_end = float(t[-1])
    n = int(math.floor(t_end / speed * fps + 1e-9)) + 1
    times = np.minimum(np.arange(n) * speed / fps, t_end)
    return np.minimum(np.searchsorted(t, times - 1e-12), len(t) - 1)


def check_video_settings(result, fps, speed) -> int:
    """The number of frames of the video, or a ConfigError naming --fps or --speed and its
    allowed range before anything is drawn or allocated (--speed 1e-12 would ask for 1e13
    frames)."""
    low, high = FPS_RANGE
    if isinstance(fps, bool) or not isinstance(fps, (int, np.integer)) or not low <= fps <= high:
        raise ConfigError("--fps", fps, f"allowed: a whole number of frames per second from "
                                        f"{low} to {high}")
    low, high = SPEED_RANGE
    if isinstance(speed, bool) or not isinstance(speed, (int, float, np.number)) \
            or not math.isfinite(speed) or not low <= speed <= high:
        raise ConfigError("--speed", speed, f"allowed: simulated seconds per second of video "
                                            f"from {low:g} to {high:g}")
    t_end = float(result.t[-1]) if len(result.t) else 0.0
    frames = int(math.floor(t_end / speed * fps + 1e-9)) + 1
    if frames > MAX_FRAMES:
        raise ConfigError("--speed", speed, f"{frames} frames for this {t_end:g} s run at "
                                            f"{fps} fps; allowed: at most {MAX_FRAMES} frames, "
                                            f"--speed >= {t_end * fps / (MAX_FRAMES - 1):.3g}")
    return frames


def animation_frames(result, *, fps=FPS, speed=SPEED):
    """The sample indices animate() draws (see _sample_frames)."""
    return _sample_frames(result.t, fps, speed)


def animate(result, out, *, fps: int = FPS, speed: float = SPEED, dpi: int = FRAME_DPI) -> Path:
    """Write an animation of `result` to `out` (.gif, or .mp4 with ffmpeg); atomic.

    A planar run is drawn in its plane (`planar_scene`), a spatial one (issue 12) in 3-D
    (`animate_spatial.spatial_scene`)."""
    from matplotlib.animation import FFMpegWriter, PillowWriter

    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ConfigError("--out", str(out), f"allowed suffixes: {', '.join(VIDEO_SUFFIXES)}")
    check_video_settings(result, fps, speed)
    check_output_file(out)
    rc = plots.STYLE | {"axes.grid": False}
    if suffix == ".mp4":
        rc["animation.ffmpeg_path"] = _ffmpeg(out)  # inside rc_context: no global change
        writer = FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
    else:
        writer = PillowWriter(fps=fps)
    if getattr(result, "spatial", False):
        from .animate_spatial import spatial_scene as scene
    else:
        scene = planar_scene
    frames = animation_frames(result, fps=fps, speed=speed)
    with matplotlib.rc_context(rc):
        fig, draw = scene(result)  # refuses what it cannot draw before anything is written
        out.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.stem}.", suffix=suffix)
        os.close(fd)
        try:
            with writer.saving(fig, tmp, dpi):
                for k in frames:
                    draw(k)
                    writer.grab_frame()
            os.chmod(tmp, 0o644)
            os.replace(tmp, out)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    return out


def planar_scene(result):
    """(figure, draw) of a planar run: draw(k) shows sample k (arm, trace, force arrows
    along the surface normal, clock)."""
    from .robots import get_robot

    robot = get_robot(result.scenario.robot)
    points = joint_points(robot, result.q)
    surface = _surface(result)
    normal, tangent = surface.J_phi_x[:2], surface.tangent
    lo, hi = _scene_limits(points, surface, result)
    fig = Figure(figsize=FRAME_SIZE, layout="constrained")
    ax = fig.add_subplot()
    _draw_static(ax, result, surface, lo, hi)
    (arm,) = ax.plot([], [], "-o", color=ARM_COLOR, lw=3.0, ms=4.5, mfc="white",
                     zorder=4, label="arm")
    (trace,) = ax.plot([], [], color=TRACE_COLOR, lw=1.4, zorder=3, label="tool trace")
    clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=8,
                    family="monospace")
    ax.plot([], [], color=LAM_COLOR, lw=1.6, label=r"$\lambda$ (true force)")
    ax.plot([], [], color=LAM_HAT_COLOR, lw=1.6, label=r"$\hat\lambda$ (estimate)")
    ax.legend(loc="lower right", fontsize=7)
    ax.set_title(plots.describe_run(result, brief=True), fontsize=7)
    arrows = []

    def draw(k):
        arm.set_data(points[k, :, 0], points[k, :, 1])
        trace.set_data(result.x[:k + 1], result.y[:k + 1])
        for a in arrows:
            a.remove()
        tip = np.array([result.x[k], result.y[k]])
        arrows[:] = [_force_arrow(ax, tip, normal, tangent, result.lam[k], -0.012,
                                  LAM_COLOR, "lam"),
                     _force_arrow(ax, tip, normal, tangent, result.lam_hat[k], 0.012,
                                  LAM_HAT_COLOR, "lam_hat")]
        clock.set_text(f"t = {result.t[k]:5.2f} s\n"
                       f"force    {result.lam[k]:6.1f} N\nestimate {result.lam_hat[k]:6.1f} N")

    return fig, draw


def _ffmpeg(out):
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        found = shutil.which("ffmpeg")
        if found:
            return found
    raise ConfigError("--out", str(out), "writing .mp4 needs ffmpeg: pip install "
                      "'sensorless[video]' (or write a .gif)")


# ---- setup.png: the paper's Fig. 1 ----------------------------------------------------------

def setup_figure(result, sample: int = 0) -> Figure:
    """A Fig. 1-like picture: the arm at `sample` on the surface, the base frame (x0, y0),
    the surface frame (tangent t, normal n), the joint angles, the surface inclination and
    the direction of the contact force on the surface."""
    from .robots import get_robot

    robot = get_robot(result.scenario.robot)
    points = joint_points(robot, result.q)
    surface = _surface(result)
    normal, tangent = surface.J_phi_x[:2], surface.tangent
    lo, hi = _scene_limits(points, surface, result)
    with matplotlib.rc_context(plots.STYLE | {"axes.grid": False}):
        fig = Figure(figsize=(4.5, 4.5), layout="constrained")
        ax = fig.add_subplot()
        _draw_static(ax, result, surface, lo, hi)
        arm = points[sample]
        ax.plot(arm[:, 0], arm[:, 1], "-o", color=ARM_COLOR, lw=3.5, ms=5, mfc="white",
                zorder=4, label="arm at t = 0")
        arrow = {"arrowstyle": "-|>", "lw": 1.2, "shrinkA": 0, "shrinkB": 0}
        for vec, name in ((np.array([0.1, 0.0]), "$x_0$"), (np.array([0.0, 0.1]), "$y_0$")):
            ax.annotate("", xy=vec, xytext=(0, 0), arrowprops=arrow | {"color": "k"}, zorder=5)
            ax.text(*(vec * 1.2 + np.array([0.03, 0.0])), name, ha="center", va="center",
                    fontsize=8)
        tip = arm[-1]
        # The surface frame sits a little below the tool along the surface: at the tool
        # its normal would lie on the wrist link (the tool is held normal to the surface).
        origin = tip - 0.12 * tangent
        for vec, name, at in ((0.09 * tangent, "$t$", 0.5 * 0.09 * tangent - 0.035 * normal),
                              (0.09 * normal, "$n$", 1.3 * 0.09 * normal)):
            ax.annotate("", xy=origin + vec, xytext=origin,
                        arrowprops=arrow | {"color": plots.PURPLE, "lw": 1.6}, zorder=5)
            ax.text(*(origin + at), name, ha="center", va="center", fontsize=8,
                    color=plots.PURPLE, zorder=6)
        lam = float(result.lam_des[sample])
        _force_arrow(ax, tip, normal, tangent, max(lam, 20.0), 0.0, LAM_COLOR, "lam")
        ax.plot([], [], color=LAM_COLOR, lw=1.6,
                label=r"contact force $\lambda$ (into the surface for $\lambda > 0$)")
        first_joint = arm.shape[0] - 1 - result.q.shape[1]  # points before joint 1
        for j in range(result.q.shape[1]):
            ax.text(*(arm[first_joint + j] + np.array([0.018, -0.035])), f"$q_{{{j + 1}}}$",
                    fontsize=7, color=ARM_COLOR)
        w = result.scenario.surface.angle_deg
        corner = np.array(surface.point(0.0))
        ax.text(corner[0] + 0.05, corner[1] + 0.012, f"$\\omega$ = {w:g}°", fontsize=7)
        ax.legend(loc="upper left", fontsize=6.5)
        ax.set_title(f"setup: {_robot_name(result.scenario.robot)}, surface eq. 45 at {w:g}°, "
                     f"desired path dashed", fontsize=7)
    return fig


def write_setup_figure(result, path) -> Path:
    return plots.save_figure(setup_figure(result), path)


# ---- command --------------------------------------------------------------------------------

def add_animate_command(sub):
    """Register `sensorless animate` on the CLI's subparsers; returns its handler."""
    parser = sub.add_parser(
        "animate", help="animate a saved run: arm, surface, path, forces (.gif or .mp4)",
        description="Animate a saved run folder: the arm, the surface, the desired path, the "
                    "tool's trace and arrows for the true and estimated contact force.")
    parser.add_argument("run_dir", metavar="RUN_DIR", help="folder written by 'sensorless run'")
    parser.add_argument("--out", default=None,
                        help="output .gif or .mp4 (.mp4 needs ffmpeg; default RUN_DIR/arm.gif)")
    parser.add_argument("--fps", type=int, default=FPS, help=f"frames per second (default {FPS})")
    parser.add_argument("--speed", type=float, default=SPEED,
                        help=f"simulated seconds per second of video (default {SPEED:g})")
    return animate_command


def animate_command(args) -> int:
    from .results import Result

    folder = Path(args.run_dir)
    if not all((folder / n).is_file() for n in ("result.npz", "run.json", "scenario.toml")):
        raise ConfigError("RUN_DIR", str(folder),
                          "not a saved run (needs result.npz, run.json, scenario.toml)")
    out = Path(args.out) if args.out else folder / "arm.gif"
    if out.suffix.lower() not in VIDEO_SUFFIXES:
        raise ConfigError("--out", str(out), f"allowed suffixes: {', '.join(VIDEO_SUFFIXES)}")
    check_output_file(out)
    result = Result.load(folder)
    path = animate(result, out, fps=args.fps, speed=args.speed)
    print(f"wrote {path} ({len(animation_frames(result, fps=args.fps, speed=args.speed))} "
          f"frames at {args.fps} fps)")
    return 0
