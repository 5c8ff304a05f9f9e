"""The examples run (short versions) and show what they claim: the notebook draws Figs. 2-4
and the nominal observer's bias, the 1 kHz loop reproduces `simulate`, the custom scenario
holds its force, and the batch shows a slower observer estimating worse."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from sensorless import Result, scenarios, simulate

pytestmark = pytest.mark.slow  # runs the notebooks and example scripts

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _example(name):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_realtime_loop_at_1khz_reproduces_simulate(capsys):
    ctrl, _ = _example("realtime_1khz").main(["--duration", "1.0"])
    reference = simulate(scenarios.load("paper-fig2-3", ["duration=1.0"]))
    # the same observer, controller and RK4 plant, stepped from Python instead of the
    # compiled loop: equal up to the start pose's IK round-off
    assert ctrl.lam_hat == pytest.approx(reference.lam_hat[-1], abs=1e-6)
    np.testing.assert_allclose(ctrl.p_hat, reference.p_hat[-1], rtol=1e-9)
    assert "controller step median" in capsys.readouterr().out


def test_custom_scenario_holds_its_constant_force(tmp_path):
    result = _example("custom_scenario").main([str(tmp_path / "run"), "--duration", "1.5"])
    after = result.t >= 0.5
    # a constant 30 N with the force integral: within 0.1 N on average after the start-up
    assert np.mean(result.lam[after]) == pytest.approx(30.0, abs=0.1)
    assert result.scenario.surface.angle_deg == 60.0
    saved = Result.load(tmp_path / "run")
    np.testing.assert_array_equal(saved.lam, result.lam)


def test_batch_shows_a_slower_observer_estimating_worse():
    omega0, _, rms_est = _example("batch").main(["--duration", "1.5", "--seeds", "2"])
    assert list(omega0) == sorted(omega0)
    # same model errors, column by column: the 25 rad/s observer lags more than 75 rad/s
    assert np.all(rms_est[0] > rms_est[-1])


def test_notebook_executes_and_draws_the_figures(monkeypatch, tmp_path):
    nbformat = pytest.importorskip("nbformat", reason="nbformat is in the test extra")
    nbclient = pytest.importorskip("nbclient", reason="nbclient is in the test extra")
    monkeypatch.setenv("SENSORLESS_NOTEBOOK_DURATION", "5.0")  # past the change and 4.5 s
    nb = nbformat.read(EXAMPLES / "reproduce-paper.ipynb", as_version=4)
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) == 3  # Figs. 2, 3 and 4
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert text.count(", complete") == 3
    # the realistic reading of README: a bias of a few newtons after the change
    bias = float(text.split("mean lam - lam_des = ")[1].split(" N")[0])
    assert 2.0 < bias < 8.0


def test_online_targets_in_mujoco_draw_the_square_and_step_the_force(capsys):
    """The Panda in MuJoCo (drives the model lacks) with targets given on line: at the end
    the tool is back at the square's first corner within 1 mm (the steady tracking error
    is a fraction of that) and the true force is the last step's 5 N within 0.2 N."""
    pytest.importorskip("mujoco")
    example = _example("realtime_targets_mujoco")
    ctrl = example.main(["--duration", "7.0"])
    out = capsys.readouterr().out
    assert "step latency median" in out
    last = [line for line in out.splitlines() if line.startswith("t =  6.50")][0]
    tool, desired = (tuple(float(v) for v in part.split("(")[1].split(")")[0].split(","))
                     for part in last.split("desired"))
    assert np.hypot(tool[0] - desired[0], tool[1] - desired[1]) <= 1e-3
    true = float(last.split("true")[1].split("N")[0])
    assert abs(true - 5.0) <= 0.2 and ctrl.lam_des(6.999) == pytest.approx(5.0)
