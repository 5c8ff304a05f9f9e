"""What a user gets from a spatial run (issue 12): the 3-D animation, the summary table,
`plot`, `report` and `export` on short runs of the three spatial scenarios.

The expectations are computed independently of the drawing code: joint origins by
Pinocchio (`oMi`, `oMf`), the constraint normals from the scenario's own numbers, the
per-constraint maxima and the .mat columns from the saved CSV."""

from __future__ import annotations

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from sensorless import animate, animate_spatial, cli, metrics, scenarios  # noqa: E402
from sensorless.export import export  # noqa: E402
from sensorless.report import page  # noqa: E402
from sensorless.results import Result  # noqa: E402
from sensorless.simulate import simulate  # noqa: E402

# 0.3 s: the observer's start-up (forces of 10-20 N, the tool moving): enough to draw, fast
DURATION = 0.3
# float64 forward kinematics of a 7-joint chain (products of O(1) rotations and O(1 m)
# offsets, in another association order than Pinocchio's): agreement to ~1e-15 m
KINEMATICS_TOL = 1e-12


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """{scenario: (Result, saved folder)} for the three spatial scenarios, DURATION s."""
    root = tmp_path_factory.mktemp("spatial")
    out = {}
    for name in ("panda-table-circle", "ur5-sphere-arc", "panda-groove"):
        result = simulate(scenarios.load(name, [f"duration={DURATION}"]))
        assert result.complete
        result.save(root / name)
        out[name] = (Result.load(root / name), root / name)
    return out


def _csv(folder):
    header = (folder / "timeseries.csv").read_text().split("\n", 1)[0].split(",")
    data = np.loadtxt(folder / "timeseries.csv", delimiter=",", skiprows=1)
    return {name: data[:, i] for i, name in enumerate(header)}


def _pinocchio_points(arm, q):
    """Base origin, oMi.translation of joints 1..n, the tool point oMf * tool_offset."""
    model, data = arm.pin_model, arm.pin_model.createData()
    pin.forwardKinematics(model, data, arm.pin_q(q))
    pin.updateFramePlacements(model, data)
    tool = data.oMf[arm.tool_frame_id].act(np.asarray(arm.config.tool_offset, float))
    return np.vstack([np.zeros(3), [data.oMi[j].translation for j in range(1, model.njoints)],
                      tool])


# ---- the chain ---------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["panda-table-circle", "ur5-sphere-arc"])
def test_joint_points_are_pinocchios_joint_origins(name, rng):
    arm = scenarios.load(name).robot.build()
    q = rng.uniform(np.maximum(arm.q_min, -np.pi), np.minimum(arm.q_max, np.pi), (25, arm.n))
    points = arm.joint_points(q)
    for k in range(len(q)):
        np.testing.assert_allclose(points[k], _pinocchio_points(arm, q[k]), rtol=0,
                                   atol=KINEMATICS_TOL)
    np.testing.assert_array_equal(arm.joint_points(q[3]), points[3])  # one q, same numbers


def test_joint_points_of_a_chain_with_a_prismatic_and_a_locked_joint(tmp_path, rng):
    from test_urdf_robot import random_chain_urdf

    from sensorless.robots.urdf import UrdfRobotConfig

    path = random_chain_urdf(tmp_path / "chain.urdf")
    arm = UrdfRobotConfig(urdf=path, tool_frame="tool", tool_offset=(0.02, -0.01, 0.03),
                          locked={"lockme": 0.4}).build()
    q = rng.uniform(arm.q_min, arm.q_max, (25, arm.n))
    points = arm.joint_points(q)
    for k in range(len(q)):
        np.testing.assert_allclose(points[k], _pinocchio_points(arm, q[k]), rtol=0,
                                   atol=KINEMATICS_TOL)


# ---- the animation -----------------------------------------------------------------------

def _scene(result):
    import matplotlib

    with matplotlib.rc_context():
        return animate_spatial.spatial_scene(result)


@pytest.mark.parametrize("name", ["panda-table-circle", "ur5-sphere-arc", "panda-groove"])
def test_the_drawn_arm_and_tool_point_are_the_runs(name, runs):
    result, _ = runs[name]
    fig, draw = _scene(result)
    art = draw.artists
    arm = result.scenario.robot.build()
    for k in (0, len(result.t) // 2, len(result.t) - 1):
        draw(k)
        tool = np.array(art.tool.get_data_3d()).ravel()
        np.testing.assert_array_equal(tool, [result.x[k], result.y[k], result.z[k]])
        chain = np.array(art.arm.get_data_3d()).T
        np.testing.assert_allclose(chain, _pinocchio_points(arm, result.q[k]), rtol=0,
                                   atol=KINEMATICS_TOL)
        trace = np.array(art.trace.get_data_3d()).T
        assert len(trace) == k + 1
        np.testing.assert_array_equal(trace[-1], tool)


def _arrows(draw):
    """{(which, r): (start, end)} of the drawn force arrows."""
    return {(which, r): tuple(np.array(line.get_data_3d()).T[:2])
            for which, r, line in draw.artists.arrows}


def test_groove_animation_has_one_arrow_per_plane_along_its_normal(runs):
    result, _ = runs["panda-groove"]
    sc = result.scenario.surface
    normals = [np.asarray(n, float) / np.linalg.norm(n) for n in (sc.normal1, sc.normal2)]
    fig, draw = _scene(result)
    k = len(result.t) - 1
    draw(k)
    arrows = _arrows(draw)
    assert sorted(arrows) == [("lam", 0), ("lam", 1), ("lam_hat", 0), ("lam_hat", 1)]
    tool = np.array([result.x[k], result.y[k], result.z[k]])
    for (which, r), (start, end) in arrows.items():
        force = getattr(result, which)[k, r]
        assert which == "lam_hat" or force > 5.0  # both flanks pressed (15 N and 10 N wanted)
        # the force on the surface: into plane r, FORCE_SCALE m per N
        np.testing.assert_allclose(end - start, -animate_spatial.FORCE_SCALE * force * normals[r],
                                   rtol=1e-12, atol=1e-15)
        assert np.linalg.norm(start - tool) <= animate_spatial.ARROW_GAP  # beside the tool
    assert abs(normals[0] @ normals[1]) < 0.9  # two directions, not one arrow drawn twice


def test_sphere_arrows_point_to_the_centre(runs):
    result, _ = runs["ur5-sphere-arc"]
    centre = np.asarray(result.scenario.surface.centre, float)
    fig, draw = _scene(result)
    for k in (0, len(result.t) - 1):
        draw(k)
        tool = np.array([result.x[k], result.y[k], result.z[k]])
        inward = (centre - tool) / np.linalg.norm(centre - tool)  # the tool is outside
        for (which, r), (start, end) in _arrows(draw).items():
            length = animate_spatial.FORCE_SCALE * getattr(result, which)[k]
            np.testing.assert_allclose(end - start, length * inward, rtol=1e-9, atol=1e-12)


def test_animate_command_writes_a_gif_of_a_groove_run(runs, tmp_path, capsys):
    from PIL import Image

    _, folder = runs["panda-groove"]
    out = tmp_path / "a.gif"
    assert cli.main(["animate", str(folder), "--out", str(out), "--fps", "10",
                     "--speed", "0.1"]) == 0
    # 0.3 s at 0.1 simulated s per s and 10 fps: a frame every 0.01 s, both ends -> 31
    assert "31 frames" in capsys.readouterr().out
    with Image.open(out) as gif:
        assert gif.n_frames == 31
        assert gif.size == tuple(int(v * animate.FRAME_DPI) for v in animate.FRAME_SIZE)
        gif.seek(0)
        first = np.asarray(gif.convert("RGB")).astype(int)
        gif.seek(gif.n_frames - 1)
        last = np.asarray(gif.convert("RGB")).astype(int)
    assert np.count_nonzero(np.any(first != last, axis=-1)) > 50  # the clock and the forces
    assert [p.name for p in tmp_path.iterdir()] == ["a.gif"]  # no temporary left


def test_a_surface_that_cannot_be_drawn_is_one_line(runs, tmp_path, monkeypatch, capsys):
    _, folder = runs["panda-table-circle"]
    monkeypatch.delitem(animate_spatial.SURFACE_DRAWINGS, "Plane")
    assert cli.main(["animate", str(folder), "--out", str(tmp_path / "a.gif")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sensorless: error: surface.kind: ") and err.count("\n") == 1
    assert "plane" not in err.split("allowed:")[1] and list(tmp_path.iterdir()) == []


# ---- the summary table -------------------------------------------------------------------

def test_table_says_what_is_computed_for_a_spatial_run(runs):
    result, folder = runs["panda-table-circle"]
    text = metrics.format_table(result)
    assert "orient err" in text.splitlines()[0] and "phi err" not in text
    assert "(x, y, z) from (x_des, y_des, z_des)" in text and "R_des^T R" in text
    c = _csv(folder)
    tip_mm = 1e3 * np.max(np.sqrt((c["x"] - c["x_des"]) ** 2 + (c["y"] - c["y_des"]) ** 2
                                  + (c["z"] - c["z_des"]) ** 2))  # the 0-0.5 s window: all
    assert f"{tip_mm:.3f}" in text.splitlines()[2]


def test_table_of_two_constraints_gives_each_constraints_maxima(runs):
    result, folder = runs["panda-groove"]
    text = metrics.format_table(result)
    c = _csv(folder)
    row = text.splitlines()[2].split("|")  # the 0-0.5 s window (the whole 0.3 s run)
    tracking = [np.max(np.abs(c[f"lam{r}"] - c[f"lam_des{r}"])) for r in (1, 2)]
    estimation = [np.max(np.abs(c[f"lam_hat{r}"] - c[f"lam{r}"])) for r in (1, 2)]
    assert row[1].strip() == " / ".join(f"{v:.3f}" for v in tracking)
    assert row[2].strip() == " / ".join(f"{v:.3f}" for v in estimation)
    assert "m = 2 constraints" in text.splitlines()[-1]


def test_planar_table_is_unchanged():
    from types import SimpleNamespace

    t = np.linspace(0.0, 1.0, 11)
    zero = np.zeros_like(t)
    run = SimpleNamespace(t=t, lam=zero + 1.0, lam_des=zero + 1.0, lam_hat=zero + 1.0,
                          x=zero, y=zero, x_des=zero, y_des=zero, phi_tool=zero,
                          phi_tool_des=zero, qd=np.zeros((11, 3)), qd_hat=np.zeros((11, 3)))
    lines = metrics.format_table(run).splitlines()
    assert lines[0] == (" window [s] |  max|lam-lam_des| N |  max|lam_hat-lam| N |  "
                        "max tip err mm |  max|phi err| deg")
    assert lines[-1] == ("tip err: Euclidean distance of the tool point (x, y) from "
                         "(x_des, y_des); phi err: phi_tool - phi_tool_des")


# ---- plot, report, export ----------------------------------------------------------------

def test_plot_command_draws_the_groove_per_constraint_and_in_space(runs, tmp_path):
    from sensorless.plots import folder_figures

    result, folder = runs["panda-groove"]
    assert cli.main(["plot", str(folder), "--out", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["force.png", "tool.png"]
    figures = folder_figures(folder)
    lines = figures["force"].axes[0].lines  # per constraint: desired, true, estimate
    for r in range(2):
        np.testing.assert_array_equal(lines[3 * r + 1].get_ydata(), result.lam[:, r])
        np.testing.assert_array_equal(lines[3 * r + 2].get_ydata(), result.lam_hat[:, r])
    space = [ax for ax in figures["tool"].axes if ax.name == "3d"]
    assert len(space) == 1
    actual = np.array(space[0].lines[1].get_data_3d())
    np.testing.assert_array_equal(actual, 1e3 * np.array([result.x, result.y, result.z]))


def test_report_of_a_groove_run_has_its_figures_and_per_constraint_table(runs):
    result, folder = runs["panda-groove"]
    text = page(folder)
    assert text.count("<img ") == 2 and "per constraint" in text.lower()
    c = _csv(folder)
    for r in (1, 2):
        assert f"<td>{np.max(np.abs(c[f'lam{r}'] - c[f'lam_des{r}'])):.3f}</td>" in text
    assert "angle of R_dᵀR" in text and "(x, y, z) from (x_des, y_des, z_des)" in text


@pytest.mark.parametrize("name", ["panda-table-circle", "panda-groove"])
def test_mat_export_has_the_documented_columns(name, runs):
    from scipy.io import loadmat

    result, folder = runs[name]
    (path,) = export(folder, "mat")
    mat = loadmat(path, squeeze_me=True, struct_as_record=False)
    n, m = result.q.shape[1], (1 if result.lam.ndim == 1 else result.lam.shape[1])
    documented = ([f"q{j}" for j in range(1, n + 1)] + [f"lam{r}" for r in range(1, m + 1)]
                  + [f"lam_hat{r}" for r in range(1, m + 1)]
                  + [f"phi{r}" for r in range(1, m + 1)]
                  + ["x", "y", "z", "rx", "ry", "rz", "rx_des", "ry_des", "rz_des"])
    c = _csv(folder)
    for column in documented:
        np.testing.assert_array_equal(mat[column], c[column], err_msg=column)
    np.testing.assert_array_equal(mat["q1"], result.q[:, 0])
    np.testing.assert_array_equal(np.column_stack([mat["rx"], mat["ry"], mat["rz"]]), result.rot)
    units = mat["units"]
    assert units.rx == "rad" and units.rz_des == "rad" and units.z == "m"
    assert units.lam1 == "N" and units.phi1 == "m"


def test_chromium_shows_the_spatial_report(runs, tmp_path, monkeypatch):
    from test_report import ARTIFACTS, CHROMEDRIVER, CHROMIUM, assert_loads_cleanly

    if CHROMIUM is None or CHROMEDRIVER is None:
        pytest.skip("headless Chromium is not installed (.ci/run installs Debian's "
                    "'chromium' and 'chromium-driver')")
    _, folder = runs["panda-groove"]
    html_path = tmp_path / "report.html"
    assert cli.main(["report", str(folder), "--out", str(html_path), "--quiet"]) == 0
    assert html_path.read_text().count("<img ") == 2  # force and tool figures
    assert_loads_cleanly(html_path, ARTIFACTS / "report-spatial.png", monkeypatch)


def test_compare_outputs_of_the_groove_draw_and_name_each_constraint(runs, tmp_path):
    """compare's table and overlays on m = 2 (rows made from the saved run: no simulation)."""
    from sensorless import compare

    result, _ = runs["panda-groove"]
    rows = [compare.run_one(result.scenario, compare.Combination(e, compare.PAPER_CONTROLLER),
                            lambda s, **_: result) for e in ("gpi-k2", "momentum")]
    compare.write_outputs(rows, result.scenario, tmp_path)
    text = (tmp_path / "comparison.md").read_text()
    assert "orientation error deg" in text and "abs(ϕ error)" not in text
    assert "m = 2 constraints" in text and "(x, y, z)" in text
    figure = compare.figures(rows, result.scenario)["force_tracking.png"]
    # the estimators' row: 2 runs x 2 constraints, each series' first part from t = 0
    first = {}
    for ax in figure.axes:
        for line in ax.lines:
            if (line.get_gid() or "").startswith("row0/"):
                first.setdefault(line.get_gid(), line.get_ydata())
    drawn = [first[gid] for gid in sorted(first)]
    assert len(drawn) == 4
    for r in range(2):
        expected = (result.lam - result.lam_des)[:len(drawn[r]), r]
        np.testing.assert_array_equal(drawn[r], expected)
    labels = [t.get_text() for ax in figure.axes if ax.get_legend() for t in ax.get_legend().get_texts()]
    assert any(label.endswith("constraint 2") for label in labels)
