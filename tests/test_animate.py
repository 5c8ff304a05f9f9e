"""`sensorless plot`, `sensorless animate` and setup.png from short saved runs."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from sensorless import animate, cli, plots
from sensorless.config import Scenario
from sensorless.robots import get_robot
from sensorless.robots import crs_a465 as crs
from sensorless.simulate import simulate


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("run")
    result = simulate(Scenario(name="paper-fig2-3", duration=1.0))
    result.save(folder)
    return result, folder


def test_joint_points_end_at_the_tool_and_keep_link_lengths(rng):
    robot = get_robot("crs-a465")
    q = rng.uniform(robot.q_min, robot.q_max, size=(20, 3))
    points = animate.joint_points(robot, q)
    tool = np.array([robot.fk(qi)[:2] for qi in q])  # the compiled kernel, independently
    np.testing.assert_allclose(points[:, -1], tool, atol=1e-12)
    lengths = np.linalg.norm(np.diff(points, axis=1), axis=-1)
    np.testing.assert_allclose(lengths, np.tile([crs.D1, crs.L1, crs.L2, crs.L3], (20, 1)))
    np.testing.assert_array_equal(points[:, 0], 0.0)  # the base plate origin


def test_gif_has_the_expected_frames_and_they_change(saved_run, tmp_path):
    result, _ = saved_run
    out = animate.animate(result, tmp_path / "arm.gif", fps=10, speed=0.5)
    # 1 s shown at half speed, 10 fps: a frame every 0.05 s of the run, both ends -> 21.
    with Image.open(out) as gif:
        assert gif.n_frames == 21
        assert gif.size == tuple(int(v * animate.FRAME_DPI) for v in animate.FRAME_SIZE)
        gif.seek(0)
        first = np.asarray(gif.convert("RGB")).astype(int)
        gif.seek(gif.n_frames - 1)
        last = np.asarray(gif.convert("RGB")).astype(int)
    # The tool moves and the trace grows: many pixels differ, not just the clock text.
    assert np.count_nonzero(np.any(first != last, axis=-1)) > 500
    assert [p.name for p in tmp_path.iterdir()] == ["arm.gif"]  # no temporary left


def _colour_pixels(path, colour, tolerance=40):
    image = np.asarray(Image.open(path).convert("RGB")).astype(int)
    rgb = np.array([int(colour[i:i + 2], 16) for i in (1, 3, 5)])
    return int(np.count_nonzero(np.linalg.norm(image - rgb, axis=-1) < tolerance))


def test_setup_figure_shows_arm_surface_and_force(saved_run, tmp_path):
    result, _ = saved_run
    path = animate.write_setup_figure(result, tmp_path / "setup.png")
    # Thick arm links (~0.9 m of links at ~1100 px/m, several px wide), the surface line,
    # a force arrow: each leaves well over a few hundred / tens of pixels of its colour.
    assert _colour_pixels(path, animate.ARM_COLOR) > 2000
    assert _colour_pixels(path, animate.SURFACE_COLOR, 20) > 500
    assert _colour_pixels(path, animate.LAM_COLOR) > 30


def test_plot_command_redraws_a_saved_run(saved_run, tmp_path, capsys):
    _, folder = saved_run
    assert cli.main(["plot", str(folder), "--format", "png,svg", "--out", str(tmp_path)]) == 0
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["fig2.png", "fig2.svg", "fig3.png", "fig3.svg"]  # no change: no fig4
    assert (tmp_path / "fig3.svg").read_bytes().startswith(b"<?xml")


@pytest.mark.parametrize("argv, field", [
    (["plot", "{tmp}", "--format", "png"], "RUN_DIR"),
    (["plot", "{run}", "--format", "png,jpg"], "--format"),
    (["animate", "{tmp}"], "RUN_DIR"),
    (["animate", "{run}", "--out", "{tmp}/arm.avi"], "--out"),
    # bounded before anything is drawn or allocated: 5e6 frames, a 146 TiB index array
    (["animate", "{run}", "--out", "{tmp}/arm.gif", "--fps", "1000000"], "--fps"),
    (["animate", "{run}", "--out", "{tmp}/arm.gif", "--fps", "0"], "--fps"),
    (["animate", "{run}", "--out", "{tmp}/arm.gif", "--speed", "1e-12"], "--speed"),
    (["animate", "{run}", "--out", "{tmp}/arm.gif", "--speed", "nan"], "--speed"),
    (["animate", "{run}", "--out", "{tmp}/arm.gif", "--speed", "0.0015"], "--speed"),  # 13334 frames
    # unwritable --out: exit 2 like every other command's (was 4, after drawing)
    (["animate", "{run}", "--out", "/proc/arm.gif"], "--out"),
    (["animate", "{run}", "--out", "{tmp}"], "--out"),
])
def test_bad_input_is_one_line_exit_2(argv, field, saved_run, tmp_path, capsys):
    _, folder = saved_run
    argv = [a.format(tmp=tmp_path, run=folder) for a in argv]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"sensorless: error: {field}: ") and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []  # nothing left behind


def test_animate_names_the_range_it_allows(saved_run, tmp_path, capsys):
    _, folder = saved_run
    assert cli.main(["animate", str(folder), "--out", str(tmp_path / "a.gif"), "--fps",
                     "1000000"]) == 2
    assert "allowed: a whole number of frames per second from 1 to 100" in capsys.readouterr().err
    assert cli.main(["animate", str(folder), "--out", str(tmp_path / "a.gif"), "--speed",
                     "1e-12"]) == 2
    assert "from 0.001 to 10000" in capsys.readouterr().err
    assert cli.main(["animate", str(folder), "--out", str(tmp_path / "a.gif"), "--speed",
                     "0.0015"]) == 2
    err = capsys.readouterr().err
    assert "13334 frames for this 1 s run at 20 fps" in err and "--speed >= 0.004" in err
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert cli.main(["animate", str(folder), "--out", str(blocker / "a.gif")]) == 2
    assert "is not a folder" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_run_writes_figures_unless_told_not_to(tmp_path):
    assert cli.main(["run", "paper-fig2-3", "--set", "duration=0.6", "--out",
                     str(tmp_path / "a")]) == 0
    assert {"fig2.png", "fig3.png"} <= {p.name for p in (tmp_path / "a").iterdir()}
    assert cli.main(["run", "paper-fig2-3", "--set", "duration=0.6", "--no-plots", "--out",
                     str(tmp_path / "b")]) == 0
    assert not list((tmp_path / "b").glob("*.png"))


def test_plot_command_redraws_a_compare_folder(saved_run, tmp_path):
    from sensorless import compare

    result, _ = saved_run
    rows = [compare.run_one(result.scenario, compare.Combination(e, compare.PAPER_CONTROLLER),
                            lambda s, **_: result) for e in ("gpi-k2", "momentum")]
    compare.write_outputs(rows, result.scenario, tmp_path)
    figures = plots.folder_figures(tmp_path)
    assert sorted(figures) == ["force_estimation", "force_tracking"]
    loaded, base = compare.load_traces(tmp_path)
    assert base == result.scenario
    for row, back in zip(rows, loaded):
        assert back.combination == row.combination and back.status == row.status
        np.testing.assert_array_equal(back.force_estimation, result.lam_hat - result.lam)


def test_joint_points_of_an_n_joint_planar_arm():
    class FourLinks:  # what an n-joint planar model provides: link lengths and a base
        name = "four-links"
        link_lengths = (0.4, 0.3, 0.2, 0.1)
        base = (0.0, 0.5)

    q = np.array([[0.3, -0.2, 0.5, -0.1], [1.0, 0.5, -1.5, 0.2]])
    points = animate.joint_points(FourLinks(), q)
    assert points.shape == (2, 5, 2)
    for k in range(2):  # the tool point by hand: sum of l_i (cos, sin)(q_1 + .. + q_i)
        angles = np.cumsum(q[k])
        tool = np.array([0.0, 0.5]) + np.array(
            [np.sum(FourLinks.link_lengths * np.cos(angles)),
             np.sum(FourLinks.link_lengths * np.sin(angles))])
        np.testing.assert_allclose(points[k, -1], tool)


def test_mp4_without_ffmpeg_is_one_line_exit_2(saved_run, tmp_path, monkeypatch, capsys):
    _, folder = saved_run
    import builtins

    real_import = builtins.__import__

    def no_imageio_ffmpeg(name, *args, **kwargs):
        if name == "imageio_ffmpeg":
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_imageio_ffmpeg)
    monkeypatch.setattr(animate.shutil, "which", lambda _: None)
    assert cli.main(["animate", str(folder), "--out", str(tmp_path / "arm.mp4")]) == 2
    err = capsys.readouterr().err
    assert "needs ffmpeg" in err and "[video]" in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_mp4_with_imageio_ffmpeg(saved_run, tmp_path):
    imageio_ffmpeg = pytest.importorskip(
        "imageio_ffmpeg", reason="the optional [video] extra (imageio-ffmpeg) is not installed")
    result, _ = saved_run
    out = animate.animate(result, tmp_path / "arm.mp4", fps=10, speed=1.0)
    assert out.read_bytes()[4:8] == b"ftyp"  # an MP4 container
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    frames = sum(1 for _ in reader)
    assert frames == 11  # 1 s at real speed, 10 fps, both ends
    assert tuple(meta["size"]) == tuple(int(v * animate.FRAME_DPI) for v in animate.FRAME_SIZE)


def test_joint_points_of_the_planar_5link_scenario_end_at_its_tool_point():
    """A planar arm is drawn from its own base: the drawing's last point is the tool point
    of the compiled kinematics (1e-12 m: the same sums of sines and cosines)."""
    from sensorless import scenarios
    from sensorless.animate import joint_points
    from sensorless.simulate import prepare

    prep = prepare(scenarios.load("planar-5link-line", ["duration=0.01"]))
    q = prep.references.q_des[0]
    points = joint_points(prep.robot, q)
    assert np.allclose(points[0], prep.robot.config.base, rtol=0, atol=0)
    assert np.max(np.abs(points[-1] - np.asarray(prep.robot.fk(q))[:2])) < 1e-12
