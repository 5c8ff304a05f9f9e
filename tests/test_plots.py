"""Figures of the paper from short closed-loop runs: right data, units, legends, honest
headings, clipped start-up transients that are still reported, and atomic valid files."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys

import numpy as np
import pytest

from sensorless import plots
from sensorless.config import ObserverConfig, ParameterChange, PlantConfig, Scenario
from sensorless.simulate import simulate

import visibility

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
CHANGE = PlantConfig(parameter_change=ParameterChange(time=2.5))


@pytest.fixture(scope="module")
def run_fig23():
    return simulate(Scenario(name="paper-fig2-3", duration=1.0))


@pytest.fixture(scope="module")
def run_fig4():
    # The change happens at 2.5 s, so the run must be longer than that.
    return simulate(Scenario(name="paper-fig4", duration=3.0, plant=CHANGE))


@pytest.fixture(scope="module")
def run_fig4_nominal():
    return simulate(Scenario(name="paper-fig4-nominal-observer", duration=3.0, plant=CHANGE,
                             observer=ObserverConfig(model="nominal")))


@pytest.fixture(scope="module")
def full_fig4():
    """The paper's 10 s runs: Fig. 4's parameter estimates need the whole run to separate."""
    from sensorless import scenarios

    return (simulate(scenarios.load("paper-fig4")),
            simulate(scenarios.load("paper-fig4-nominal-observer")))


def _texts(fig):
    """All text a reader sees: heading, axis titles and labels, legends, annotations."""
    texts = [fig._suptitle.get_text()] if fig._suptitle else []
    for ax in fig.axes:
        texts += [ax.get_title(loc) for loc in ("left", "center", "right")]
        texts += [ax.get_xlabel(), ax.get_ylabel()] + [t.get_text() for t in ax.texts]
        if ax.get_legend():
            texts += [t.get_text() for t in ax.get_legend().get_texts()]
    for legend in fig.legends:
        texts += [t.get_text() for t in legend.get_texts()]
    return "\n".join(texts)


def _rows(fig):
    """(startup, main) axes pairs, top to bottom (plots._layout adds main, then startup)."""
    axes = fig.axes
    return [(axes[i + 1], axes[i]) for i in range(0, len(axes), 2)]


def _series(ax):
    return [ln for ln in ax.lines if len(ln.get_xdata()) > 2]


def _joined(pair, index):
    """The index-th series of a row, start-up and main parts joined (edge sample once)."""
    startup, main = (_series(ax)[index] for ax in pair)
    t = np.concatenate([startup.get_xdata(), main.get_xdata()[2:]])
    y = np.concatenate([startup.get_ydata(), main.get_ydata()[2:]])
    return t, y


def _outside_math(text):
    return re.sub(r"\$[^$]*\$", "", text)


def test_figure2_plots_pose_and_tracking_errors_with_units(run_fig23):
    r = run_fig23
    fig = plots.figure2(r)
    rows = _rows(fig)
    assert [main.get_title(loc="left")[:3] for _, main in rows] == [
        "(a)", "(b)", "(c)", "(d)", "(e)", "(f)"]
    assert [startup.get_ylabel() for startup, _ in rows] == [
        "$x$ [m]", "$y$ [m]", r"$\phi$ [deg]",
        "$x-x_d$ [mm]", "$y-y_d$ [mm]", r"$\phi-\phi_d$ [deg]"]
    # Pose panels: actual and desired, each drawn whole across the pair.
    t, x = _joined(rows[0], 0)
    np.testing.assert_array_equal(t, r.t)
    np.testing.assert_array_equal(x, r.x)
    np.testing.assert_array_equal(_joined(rows[1], 1)[1], r.y_des)
    # Error panels in mm and degrees, computed here from the run's arrays.
    np.testing.assert_allclose(_joined(rows[3], 0)[1], 1e3 * (r.x - r.x_des))
    np.testing.assert_allclose(_joined(rows[4], 0)[1], 1e3 * (r.y - r.y_des))
    np.testing.assert_allclose(_joined(rows[5], 0)[1],
                               np.degrees(r.phi_tool) - np.degrees(r.phi_tool_des))
    lo, hi = rows[2][1].get_ylim()
    assert lo < -22.0 < hi and hi - lo >= 1.0  # readable span, not zoomed into the wobble
    text = _texts(fig)
    assert "paper-fig2-3" in text and "model: true (follows plant)" in text
    assert "ω₀ = 50 rad/s" in text and "k = 2" in text


def test_figure3_shows_startup_and_converged_errors_unclipped(run_fig23):
    r = run_fig23
    fig = plots.figure3(r)
    force, track, est = _rows(fig)
    assert all("[N]" in pair[0].get_ylabel() for pair in (force, track, est))
    np.testing.assert_allclose(_joined(track, 0)[1], r.lam - r.lam_des)
    np.testing.assert_allclose(_joined(est, 0)[1], r.lam_hat - r.lam)
    late = r.t >= plots.STARTUP_WINDOW
    for (startup, main), error in ((track, r.lam - r.lam_des), (est, r.lam_hat - r.lam)):
        lo, hi = startup.get_ylim()
        assert lo <= error[~late].min() and error[~late].max() <= hi  # start-up in full
        lo, hi = main.get_ylim()
        assert lo <= error[late].min() and error[late].max() <= hi  # converged part in full
        note = main.get_title(loc="right")
        assert f"{np.abs(error[~late]).max():.3g} N in start-up" in note
    # The estimation error converges to ~0.1 N (spec §9), far below the ~14 N start-up
    # peak; a scale set by the whole run would hide it.
    lo, hi = est[1].get_ylim()
    assert hi - lo < 2.0


def test_figure4_has_parameter_panel_and_marks_the_change(run_fig4, run_fig4_nominal):
    from sensorless.robots.crs_a465 import P_NOMINAL

    alone = plots.figure4(run_fig4)
    both = plots.figure4(run_fig4, overlay=run_fig4_nominal)
    for fig in (alone, both):
        rows = _rows(fig)
        assert len(rows) == 4
        for _, main in rows:
            assert any(np.allclose(ln.get_xdata(), 2.5) for ln in main.lines)  # change time
        # (d): relative change of every parameter in %, from the run's p_hat.
        relative = 100.0 * (run_fig4.p_hat / P_NOMINAL - 1.0)
        for i in range(relative.shape[1]):
            np.testing.assert_allclose(_joined(rows[3], i)[1], relative[:, i])
        assert len(fig.legends) == 1 and not any(ax.get_legend() for ax in fig.axes)
    for ax_alone, ax_both in zip(alone.axes, both.axes):
        assert len(ax_both.lines) >= len(ax_alone.lines)
    text = _texts(both)
    assert "observer model true" in text and "observer model nominal" in text
    assert "paper-fig4" in text and "paper-fig4-nominal-observer" in text
    assert "t = 2.5 s: plant parameters change" in text
    # The nominal observer's bias after the change must lie inside panel (c)'s scale.
    est = _rows(both)[2][1]
    bias = run_fig4_nominal.lam_hat - run_fig4_nominal.lam
    lo, hi = est.get_ylim()
    after = run_fig4_nominal.t >= 2.5
    assert lo <= bias[after].min() and bias[after].max() <= hi


def test_events_name_the_eq47_switch_with_its_step(run_fig23):
    # A 10 s time axis: the switch at 6 s lies inside the run.
    long = dataclasses.replace(run_fig23, t=np.array([0.0, 10.0]))
    (key, t, _, text), = plots.events(long)
    # eq. 47 just before 6 s: 12 + 50 (1 - e^-3) + 15 sin(3 pi) = 59.51 N; then 60 N.
    step = 60.0 - (12.0 + 50.0 * (1.0 - np.exp(-3.0)))
    assert key == "eq47" and t == 6.0 and f"+{step:.2f} N" in text
    assert plots.events(run_fig23) == []  # a 1 s run has no switch


@pytest.mark.parametrize("name", ["figure2", "figure3", "figure4", "figure4-overlay",
                                  "force-overlay"])
def test_every_series_is_visible(name, run_fig23, run_fig4, run_fig4_nominal, full_fig4):
    fig = {"figure2": lambda: plots.figure2(run_fig4),
           "figure3": lambda: plots.figure3(run_fig23),
           "figure4": lambda: plots.figure4(full_fig4[0]),
           "figure4-overlay": lambda: plots.figure4(*full_fig4),
           "force-overlay": lambda: plots.figure_force_overlay(run_fig23, run_fig4_nominal)}[name]()
    # Per panel pair: fig2 6 rows (2, 2, 2, 1, 1, 1 series); force rows (a) 1 + 2 per run,
    # (b) and (c) 1 per run; fig4's (d) one per parameter (15).
    expected = {"figure2": 9, "figure3": 5, "figure4": 5 + 15, "figure4-overlay": 9 + 15,
                "force-overlay": 9}[name]
    assert len(visibility.series(fig)) == 2 * expected
    assert visibility.invisible_series(fig) == []


def test_labels_use_mathtext_not_literal_underscores(run_fig4, run_fig4_nominal):
    for fig in (plots.figure2(run_fig4), plots.figure4(run_fig4, overlay=run_fig4_nominal)):
        plain = _outside_math(_texts(fig))
        # Scenario names contain hyphens, not underscores; symbols go through mathtext.
        assert "_" not in plain, plain


def test_series_styles_differ_pairwise():
    looks = {(plots.series_style(i)["color"], str(plots.series_style(i)["ls"])) for i in range(42)}
    assert len(looks) == 42
    for i in range(41):  # neighbours differ in colour and in style
        a, b = plots.series_style(i), plots.series_style(i + 1)
        assert a["color"] != b["color"] and a["ls"] != b["ls"]


def test_figure4_refuses_a_run_without_parameter_change(run_fig23):
    with pytest.raises(ValueError, match="parameter change"):
        plots.figure4(run_fig23)


def test_partial_run_says_so(run_fig23):
    partial = dataclasses.replace(run_fig23, complete=False, status="stopped: joint speed")
    assert "PARTIAL RUN" in _texts(plots.figure3(partial))
    assert "stopped: joint speed" in _texts(plots.figure2(partial))


def test_figures_do_not_mutate_inputs(run_fig4, run_fig4_nominal):
    before = {name: getattr(run_fig4, name).copy() for name in ("t", "lam", "lam_hat", "x")}
    plots.figure4(run_fig4, overlay=run_fig4_nominal)
    plots.figure2(run_fig4)
    for name, value in before.items():
        np.testing.assert_array_equal(getattr(run_fig4, name), value)


@pytest.mark.parametrize("suffix, magic", [(".png", PNG_MAGIC), (".pdf", b"%PDF"),
                                           (".svg", b"<?xml")])
def test_save_figure_writes_valid_files_atomically(tmp_path, run_fig23, suffix, magic):
    path = plots.save_figure(plots.figure3(run_fig23), tmp_path / "sub" / f"fig{suffix}")
    data = path.read_bytes()
    assert data.startswith(magic)
    assert len(data) > 10_000  # three panels of 1000 samples; an empty canvas is smaller
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # no temporary left over


def test_save_figure_rejects_unknown_suffix(tmp_path, run_fig23):
    with pytest.raises(ValueError, match="unsupported"):
        plots.save_figure(plots.figure2(run_fig23), tmp_path / "fig.jpg")
    assert list(tmp_path.iterdir()) == []


def test_write_paper_figures(tmp_path, run_fig23, run_fig4, run_fig4_nominal):
    results = {"paper-fig2-3": run_fig23, "paper-fig4": run_fig4,
               "paper-fig4-nominal-observer": run_fig4_nominal}
    paths = plots.write_paper_figures(results, tmp_path)
    assert [p.name for p in paths] == ["fig2.png", "fig3.png", "fig4.png"]
    for p in paths:
        data = p.read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 10_000
    with pytest.raises(KeyError, match="paper-fig4"):
        plots.write_paper_figures({"paper-fig2-3": run_fig23}, tmp_path)


def test_plots_module_leaves_pyplot_alone():
    # Headless use: the module must not pull in pyplot (and with it a GUI backend).
    code = "import sys, sensorless.plots; sys.exit('matplotlib.pyplot' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_compare_overlays_show_six_lines_and_the_change(run_fig4):
    from sensorless import compare

    base = run_fig4.scenario  # parameter change at 2.5 s inside its 3 s
    t = run_fig4.t
    rows = []
    names = ["gpi-k1", "gpi-k2", "gpi-k3", "momentum", "high-gain", "oracle"]
    for i, name in enumerate(names):
        # Six distinct curves of similar size, so that each must be told apart by look.
        y = np.sin(2 * np.pi * (0.5 + 0.3 * i) * t + i)
        rows.append(compare.Row(compare.Combination(name, compare.PAPER_CONTROLLER), "complete",
                                "complete", None, True, 0.0, {}, t, y, 0.5 * y))
    figures = compare.figures(rows, base)
    for fig in figures.values():
        looks = {(ln.get_color(), str(ln.get_linestyle())) for _, ln in visibility.series(fig)}
        assert len(looks) == len(names)
        assert any(np.allclose(ln.get_xdata(), 2.5) for ax in fig.axes for ln in ax.lines)
        assert "_" not in _outside_math(fig.axes[1].get_ylabel())
        assert visibility.invisible_series(fig) == []


def test_compare_overlays_keep_every_method_readable():
    """No single method hides the others: with a chattering band of +-1.6 N (sliding-mode
    at tuned gains) listed last and one series reaching 200 N (high-gain (tuned) under
    realistic sensing) among five of +-0.3 N, every series is visible (pixels of its own
    colour disappear when it is hidden), the band is drawn as its 50 ms mean and range
    (its peak named), the 200 N one off the scale (named so), and the axis after start-up
    spans the 0.3 N curves (on a +-200 N axis they would use 0.15 % of its height)."""
    from sensorless import compare

    base = Scenario(name="paper-fig4", duration=3.0, plant=CHANGE)  # figures only: no run
    t = np.arange(3001) * 1e-3
    rows = []
    names = ["gpi-k1", "gpi-k2", "gpi-k3", "momentum", "oracle", "high-gain", "sliding"]
    for i, name in enumerate(names):
        y = 0.3 * np.sin(2 * np.pi * (0.5 + 0.3 * i) * t + i)
        if name == "high-gain":
            y = 200.0 * np.sin(2 * np.pi * 3.0 * t)
        if name == "sliding":
            y = 1.6 * np.sign(np.sin(2 * np.pi * 250.0 * t + 0.1))  # a band at 1 kHz
        rows.append(compare.Row(compare.Combination(name, compare.PAPER_CONTROLLER), "complete",
                                "complete", None, True, 0.0, {}, t, y, y))
    fig = compare.figures(rows, base)["force_tracking.png"]
    assert visibility.invisible_series(fig) == []
    main = fig.axes[1]
    low, high = main.get_ylim()
    assert 0.6 <= high - low <= 1.0
    labels = [text.get_text() for ax in fig.axes if ax.get_legend()
              for text in ax.get_legend().get_texts()]
    off = [label for label in labels if "off the scale" in label]
    assert len(off) == 1 and "high-gain" in off[0] and "up to 200 N" in off[0]
    band = [label for label in labels if "mean and range" in label]
    assert len(band) == 1 and band[0].startswith("sliding") and "up to 1.6 N" in band[0]
    # without an outlier nothing is off the scale and matplotlib's own limits stay
    calm = [r for r in rows if r.combination.estimator != "high-gain"]
    fig = compare.figures(calm, base)["force_tracking.png"]
    assert not any("off the scale" in text.get_text() for ax in fig.axes if ax.get_legend()
                   for text in ax.get_legend().get_texts())
    assert visibility.invisible_series(fig) == []


def test_figure4_groups_the_parameters_by_link(run_fig4):
    """Fig. 4(d): one colour per link of the CRS A465 (spec §3.1: p1, p9, p13 link 1;
    p2, p4, p10, p14 link 2; the others link 3), a different dash pattern for each
    parameter of a link, and a legend column per link headed by its name."""
    from sensorless.robots.crs_a465 import P_NOMINAL

    fig = plots.figure4(run_fig4)
    rows = _rows(fig)
    startup = rows[3][0]
    looks = {}
    for line in startup.lines:
        gid = line.get_gid() or ""
        if gid.startswith("row3/series"):
            offset, dashes = line._unscaled_dash_pattern  # the pattern matplotlib draws
            looks[int(gid[len("row3/series"):])] = (line.get_color(), offset,
                                                    tuple(dashes or ()))
    assert len(looks) == len(P_NOMINAL)
    links = plots.CRS_PARAMETER_LINKS
    for link in (1, 2, 3):
        members = [looks[i] for i in range(15) if links[i] == link]
        assert len({colour for colour, _, _ in members}) == 1
        assert len(set(members)) == len(members)  # no two parameters of a link alike
    assert len({looks[i][0] for i in range(15)}) == 3
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    for link in (1, 2, 3):
        assert f"link {link}:" in texts
    assert "$\\hat p_{13}$ (friction)" in texts


def test_folder_figures_of_reproduce_and_parameter_change_folders(
        tmp_path, run_fig23, run_fig4, run_fig4_nominal):
    for name, run in (("paper-fig2-3", run_fig23), ("paper-fig4", run_fig4),
                      ("paper-fig4-nominal-observer", run_fig4_nominal)):
        run.save(tmp_path / name)
    figures = plots.folder_figures(tmp_path)  # a reproduce folder
    assert sorted(figures) == ["fig2", "fig3", "fig4"]
    # fig4 of a reproduce folder overlays the nominal-observer run: 2 runs in panel (c).
    assert len(_series(_rows(figures["fig4"])[2][1])) == 2
    # A single run with a parameter change gets fig4 too, alone.
    alone = plots.folder_figures(tmp_path / "paper-fig4")
    assert sorted(alone) == ["fig2", "fig3", "fig4"]
    assert len(_series(_rows(alone["fig4"])[2][1])) == 1
