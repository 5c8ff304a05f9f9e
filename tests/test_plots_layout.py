"""The figures and animation frames of the spatial runs are readable: legends, axis labels
and tick labels lie inside the figure and off each other (layout.problems measures the
rendered text extents)."""

from __future__ import annotations

import matplotlib
import pytest

pytest.importorskip("pinocchio")

import layout  # noqa: E402
from sensorless import animate, animate_spatial, plots, plots_spatial, scenarios  # noqa: E402
from sensorless.simulate import simulate  # noqa: E402

# 0.3 s: the scene's limits are set by the arm and the surface patch, the figures' axes by
# the start of the path, as in a full run; enough to lay them out, fast
DURATION = 0.3
SPATIAL = ("panda-table-circle", "ur5-sphere-arc", "panda-groove")


@pytest.fixture(scope="module")
def runs():
    return {name: simulate(scenarios.load(name, [f"duration={DURATION}"])) for name in SPATIAL}


@pytest.mark.parametrize("name", SPATIAL)
def test_animation_frame_text_is_inside_and_apart(name, runs):
    result = runs[name]
    with matplotlib.rc_context(plots.STYLE | {"axes.grid": False}):  # as animate() draws
        fig, draw = animate_spatial.spatial_scene(result)
        draw(len(result.t) - 1)
        fig.set_dpi(animate.FRAME_DPI)  # the frame as the GIF writer grabs it
        assert layout.problems(fig) == []


@pytest.mark.parametrize("name", SPATIAL)
def test_spatial_run_figures_text_is_inside_and_apart(name, runs):
    for kind, fig in plots_spatial.spatial_figures(runs[name]).items():
        fig.set_dpi(plots.PNG_DPI)  # as save_figure writes it
        assert layout.problems(fig) == [], kind


@pytest.mark.parametrize("name", SPATIAL)
def test_titles_name_the_observer_its_gains_and_the_controller(name, runs):
    result = runs[name]
    sc = result.scenario
    fig, _ = animate_spatial.spatial_scene(result)
    titles = [fig.get_suptitle()] + [f.get_suptitle()
                                     for f in plots_spatial.spatial_figures(result).values()]
    for title in titles:
        assert name in title and sc.observer.design_label() in title  # k, omega0
        assert f"controller {sc.controller.kind}" in title and sc.observer.model in title


def test_planar_figures_and_frame_text_is_inside_and_apart():
    from sensorless.animate import planar_scene, setup_figure

    result = simulate(scenarios.load("planar-5link-line", [f"duration={DURATION}"]))
    figures = {"fig2": plots.figure2(result), "fig3": plots.figure3(result),
               "setup": setup_figure(result)}
    for kind, fig in figures.items():
        fig.set_dpi(plots.PNG_DPI)
        assert layout.problems(fig) == [], kind
    with matplotlib.rc_context(plots.STYLE | {"axes.grid": False}):
        fig, draw = planar_scene(result)
        draw(len(result.t) - 1)
        fig.set_dpi(animate.FRAME_DPI)
        assert layout.problems(fig) == []
