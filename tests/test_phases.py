"""A task of phases (approach, touch, press, slide, leave) on the A465's compliant line.

Every test runs the compiled loop with the phased-hybrid controller, which switches on its
estimates alone; the truth (lam, phi) is read here only to score it (`phase_metrics`).
The bounds are the targets of docs/tasks.md; the reason of each tolerance is beside it.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest

from sensorless import scenarios
from sensorless.errors import ConfigError, IncompatibleError
from sensorless.loop import closed_loop
from sensorless.phase_metrics import phase_figures, switch_steps, torque_steps
from sensorless.phases import NAMES, switch_times
from sensorless.results import Result
from sensorless.simulate import prepare_with_arguments, simulate

BASE = scenarios.load("a465-approach-line")
LAM_D = 20.0  # the scenario's constant force, N


def contact(sc, stiffness, speed, height=0.02, extra=0.3):
    """sc on a surface of `stiffness` (damping ratio ~0.35 on ~5 kg, as paper-realistic),
    approached from `height` at `speed`, run until `extra` s after the nominal contact."""
    substeps = 4 if stiffness <= 1e5 else 8  # 1e6 N/m: the plant's resolution check asks 8
    return dc.replace(sc, duration=round(height / speed + sc.controller.ramp_time + extra, 3),
                      controller=dc.replace(sc.controller, start_height=height,
                                            approach_speed=speed),
                      plant=dc.replace(sc.plant, substeps=substeps, contact=dc.replace(
                          sc.plant.contact, stiffness=stiffness,
                          damping=0.7 * math.sqrt(5.0 * stiffness))))


def surface_error(sc, offset=0.005, tilt=2.0):
    return dc.replace(sc, surface=dc.replace(sc.surface, offset_error=offset,
                                             tilt_error_deg=tilt, error_pivot=0.35))


def unmodelled_drives(sc):
    return dc.replace(sc, plant=dc.replace(sc.plant, unmodelled=dc.replace(
        sc.plant.unmodelled, armature=[0.05, 0.05, 0.01], damping=[0.5, 0.5, 0.1])))


def realistic(sc):
    pr = scenarios.load("paper-realistic")
    return dc.replace(sc, sensing=pr.sensing, actuation=pr.actuation, model_error=pr.model_error,
                      observer=dc.replace(sc.observer, model="nominal"),
                      controller=dc.replace(sc.controller, accel_threshold=0.0),
                      plant=dc.replace(sc.plant, joint_coulomb=pr.plant.joint_coulomb,
                                       joint_friction_speed=pr.plant.joint_friction_speed))


@pytest.fixture(scope="module")
def task():
    return simulate(BASE)


@pytest.mark.parametrize("stiffness, speed", [(1e4, 0.01), (1e5, 0.02), (1e6, 0.05),
                                              (1e4, 0.05), (1e6, 0.01)])
def test_touch_detected_within_10_ms(stiffness, speed):
    """The corners of the target range: confirmed <= 10 ms after the first contact sample
    (the target), and no touch phase before the tool really touched."""
    r = simulate(contact(BASE, stiffness, speed))
    f = phase_figures(r)
    assert not f["false_touch"]
    assert f["detection_ms"] is not None and f["detection_ms"] <= 10.0


def test_task_bounds(task):
    """a465-approach-line: every phase in order, peak force <= 1.5 lam_d (target), no
    lift-off between touch and leave, |lam - lam_d| <= 1 N from 0.5 s after touch on,
    leave off the surface within 50 ms and <= 1 mm along it."""
    assert task.complete
    assert [name for name, _ in switch_times(task.phase, BASE.control_period)] == list(NAMES)
    f = phase_figures(task)
    assert f["detection_ms"] <= 10.0 and not f["false_touch"]
    assert f["peak_force"] <= 1.5 * LAM_D
    assert f["lift_off_samples"] == 0
    assert f["force_error_settled"] <= 1.0
    assert f["leave_ms"] is not None and f["leave_ms"] <= 50.0
    assert f["leave_shift_mm"] <= 1.0


def test_switches_are_bumpless(task):
    """No torque step at a switch larger than 1 N m, the largest step the continuous law
    itself makes anywhere else in the run (0.99 N m, measured): the switch adds no jolt."""
    steps = torque_steps(task)
    assert steps["at_switches"] <= 1.0
    assert steps["elsewhere"] <= 1.5  # a regression guard on the reference (measured 0.99)


def test_free_motion_has_no_contact_before_touch(task):
    """The approach is free motion: the first contact lies after the approach started and
    no force acts before it; the done phase is free again (lam = 0)."""
    steps = switch_steps(task.phase)
    first = int(np.flatnonzero(task.lam > 0)[0])
    assert first > 0 and np.all(task.lam[:first] == 0.0)
    assert np.all(task.lam[steps["done"]:] == 0.0)


def test_the_result_references_are_the_ones_the_loop_tracked(task):
    """x_des, y_des, phi_tool_des are the forward kinematics of the on-line q_des, so the
    window table measures the tool against what the loop tracked: within 3 mm throughout
    (measured 2.0 mm, at the touch's impact; the scenario's slide path, which the loop does
    not follow in free space, was 230 mm away)."""
    tip = np.hypot(task.x - task.x_des, task.y - task.y_des)
    assert np.max(tip) < 3e-3
    assert np.max(np.abs(task.phi_tool - task.phi_tool_des)) < np.radians(0.5)  # 0.19 deg


@pytest.mark.parametrize("offset, tilt", [(0.005, 2.0), (-0.005, -2.0)])
def test_surface_error_found_and_followed(offset, tilt):
    """With the real surface 5 mm / 2 deg off the model: the same bounds, the normal force
    >= 0.5 lam_d throughout the slide (target), and the controller's corrected model within
    0.1 deg and 0.25 mm of the real surface at the end (the line fit of the measured tool
    points over 0.3 m: the tool sits lam_d / k = 0.2 mm inside the surface while it
    slides, and the fit follows it; 0.05 mm for the fit itself)."""
    sc = surface_error(BASE, offset, tilt)
    prep, args = prepare_with_arguments(sc, keep=True)
    n_done, status, _ = closed_loop(args)
    from sensorless.simulate import _pack
    r = sc.controller.annotate(_pack(prep, args.logs, args.stats, n_done, status, -1, True),
                               args.controller, prep.robot)
    f = phase_figures(r)
    assert f["detection_ms"] <= 10.0 and not f["false_touch"]
    assert f["peak_force"] <= 1.5 * LAM_D
    assert f["lift_off_samples"] == 0
    assert f["force_error_settled"] <= 1.0
    assert f["min_slide_force"] >= 0.5 * LAM_D
    assert f["leave_ms"] <= 50.0 and f["leave_shift_mm"] <= 1.0
    model, real = args.controller.model, prep.surface.kernel_params()
    angle = math.degrees(math.atan2(model[1], model[0]) - math.atan2(real[1], real[0]))
    assert abs(angle) <= 0.1
    point = np.array([r.x[-1], r.y[-1]])  # the two lines' offsets at the final tool point
    assert abs((model[:2] @ point + model[2]) - (real[:2] @ point + real[2])) <= 2.5e-4


def test_without_correction_the_leave_jumps():
    """The correction matters: with it off, the retreat starts from a model 14 mm off the
    real surface at the slide's end and the tool jumps along it (15.7 mm measured), so the
    1 mm bound fails; a test that the correction is what meets it."""
    sc = surface_error(BASE)
    sc = dc.replace(sc, controller=dc.replace(sc.controller, correct_surface=False))
    f = phase_figures(simulate(sc))
    assert f["leave_shift_mm"] > 5.0


def test_unmodelled_drives():
    """A plant with armature and damping the model lacks (and the surface error): the
    same bounds but the settled force error, 1.07 N measured against the 1 N target (the
    observer's model lacks the drives, so lam_hat carries their torque while the slide
    accelerates): bounded at 1.5 N here, the miss stated in docs/tasks.md."""
    f = phase_figures(simulate(unmodelled_drives(surface_error(BASE))))
    assert f["detection_ms"] <= 10.0 and not f["false_touch"]
    assert f["peak_force"] <= 1.5 * LAM_D
    assert f["lift_off_samples"] == 0
    assert f["force_error_settled"] <= 1.5
    assert f["min_slide_force"] >= 0.5 * LAM_D
    assert f["leave_ms"] <= 50.0 and f["leave_shift_mm"] <= 1.0


@pytest.mark.slow
def test_no_false_touch_under_realistic_sensing():
    """paper-realistic's quantised, noisy, delayed encoders, torque limits, joint friction
    and 5 % model error, in free motion only (the surface 5 cm beyond the model's, the
    approach stopping 2 cm past the model): lam_hat's bias (about 10 N) is taken out by
    its baseline and no touch is ever flagged."""
    sc = realistic(surface_error(BASE, -0.05, 0.0))
    sc = dc.replace(sc, duration=2.5)
    r = simulate(sc)
    assert np.all(r.lam == 0.0)  # the tool never touched
    assert not np.any(r.phase == NAMES.index("touch"))


@pytest.mark.slow
def test_realistic_task():
    """The whole task under paper-realistic conditions (lam_hat detector only, 1 N above
    its baseline): no false touch; the detection takes longer than the 10 ms target
    (15 ms measured: lam_hat's lag through the observer's poles; see docs/tasks.md),
    bounded here at 30 ms; peak force (28.97 N measured) and lift-off bounds hold."""
    f = phase_figures(simulate(realistic(BASE)))
    assert not f["false_touch"]
    assert f["detection_ms"] <= 30.0
    assert f["peak_force"] <= 1.5 * LAM_D
    assert f["lift_off_samples"] == 0
    assert f["leave_ms"] <= 50.0


def test_refusals():
    """Refused with one line naming the field: a surface error with a controller that
    uses the loop's surface as its model, an acceleration threshold under coarse
    encoders' noise floor, a zero threshold (the MuJoCo plant runs the phases:
    test_mujoco_phases.py)."""
    with pytest.raises(IncompatibleError, match="surface.offset_error"):
        simulate(dc.replace(surface_error(BASE), controller=scenarios.load(
            "paper-fig2-3").controller))
    with pytest.raises(ConfigError, match="controller.accel_threshold"):
        simulate(dc.replace(realistic(BASE), controller=dc.replace(
            BASE.controller, accel_threshold=0.05)))
    with pytest.raises(ConfigError, match="controller.touch_threshold"):
        dc.replace(BASE.controller, touch_threshold=0.0)


def test_phase_column_saved(task, tmp_path):
    """The phase column reaches timeseries.csv and result.npz and reads back."""
    task.save(tmp_path / "run")
    back = Result.load(tmp_path / "run")
    assert np.array_equal(back.phase, task.phase)
    header = (tmp_path / "run" / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[-1] == "phase"


def test_run_figures_and_summary(task):
    """A phased run draws its own figures (force with the phases shaded, the touch
    zoomed in) and its summary lists the phases' start times in order and the figures."""
    from sensorless.metrics import summary
    from sensorless.plots import run_figures

    figures = run_figures(task)
    assert sorted(figures) == ["phases", "phases-touch"]
    spans = [p for p in figures["phases"].axes[0].patches]
    assert len(spans) >= len(NAMES)  # one shaded span per phase at least
    s = summary(task)
    starts = [p["start_s"] for p in s["phases"]]
    assert [p["phase"] for p in s["phases"]] == list(NAMES) and starts == sorted(starts)
    assert s["phase_figures"]["detection_ms"] == phase_figures(task)["detection_ms"]
