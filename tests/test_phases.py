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
from sensorless import phases as ph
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
    accelerates; the force integral's gain mu from 5 to 20 leaves it at 1.24-1.25 N
    without the surface error): bounded at 1.5 N here, the miss stated in docs/tasks.md."""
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
    """The whole task under paper-realistic conditions (the accelerometer-like test off):
    no false touch; touch confirmed <= 10 ms after the first contact (target; measured
    8 ms, by the height test); peak force and lift-off bounds hold; leave off the surface
    <= 50 ms (28 ms measured) and <= 1 mm along it (target; 0.54 mm measured with the
    tangential hold). The settled force error is the sensing's: 13.0 N measured, below the
    16.4 N the paper's controller itself leaves on paper-realistic
    (test_paper_realistic_bounds_the_force_error); bounded at 14 N as a regression guard."""
    f = phase_figures(simulate(realistic(BASE)))
    assert not f["false_touch"]
    assert f["detection_ms"] <= 10.0
    assert f["peak_force"] <= 1.5 * LAM_D
    assert f["lift_off_samples"] == 0
    assert f["leave_ms"] <= 50.0
    assert f["leave_shift_mm"] <= 1.0
    assert f["force_error_settled"] <= 14.0


@pytest.mark.slow
def test_realistic_leave_needs_the_hold():
    """Without the tangential hold the leave under paper-realistic shifts the tool along
    the surface by more than 1 mm (2.06 mm measured: the joints' Coulomb friction, 1-2 N m,
    over the position loop's stiffness K_d L of 200-400 N m/rad is a deadband of
    5-7.5 mrad per joint): the hold is what meets the bound."""
    sc = realistic(BASE)
    f = phase_figures(simulate(dc.replace(sc, controller=dc.replace(sc.controller,
                                                                    hold_gain=0.0))))
    assert f["leave_shift_mm"] > 1.0


@pytest.mark.slow
def test_paper_realistic_bounds_the_force_error():
    """The 1 N force target under paper-realistic sensing is bounded by the sensing: the
    paper's own controller, without phases, started on the surface at lam_d, leaves
    max |lam - lam_d| = 16.4 N from 0.5 s on (the phased task's window statistic) on
    paper-realistic itself; bounded below at 10 N (so that the claim fails if the
    sensing ever allows 1 N there)."""
    r = simulate(scenarios.load("paper-realistic"))
    after = r.t >= 0.5
    assert np.max(np.abs(r.lam[after] - r.lam_des[after])) > 10.0


@pytest.mark.slow
@pytest.mark.parametrize("stiffness, speed, bound", [
    (1e5, 0.02, 10.0),  # the target, at the scenario's speed and stiffness (9 ms measured)
    (1e6, 0.05, 10.0),  # the stiff fast corner (6 ms measured)
    (1e4, 0.05, 10.0 + 4.0),  # soft: 13 ms measured; a known-onset matched filter would
    # have an SNR of 11 within 10 ms, the test must also learn the onset and the trend
    (1e4, 0.01, 10.0 + 6.0)])  # soft and slow: 15 ms measured; within 10 ms the best
# detector the encoders allow has a signal-to-noise ratio of 2.2 (docs/tasks.md)
def test_touch_under_realistic_sensing(stiffness, speed, bound):
    """paper-realistic's encoders: no false touch, and the touch confirmed within the
    bound after the first contact sample (the lam_hat test alone took 15, 12, 17 and
    34 ms at these four points)."""
    f = phase_figures(simulate(contact(realistic(BASE), stiffness, speed)))
    assert not f["false_touch"]
    assert f["detection_ms"] is not None and f["detection_ms"] <= bound


def _glr_state(sigma_floor=1e-7):
    settings = np.zeros(ph.N_SETTINGS)
    settings[ph.S_GLR_THRESHOLD] = 30.0
    settings[ph.S_GLR_FLOOR] = sigma_floor
    settings[ph.S_GLR_U:] = ph.glr_templates().ravel()
    return np.zeros(ph.phase_size(3)), settings


def test_glr_templates_ignore_drift_and_measure_onsets():
    """Each template is blind to the free-motion trend (a + b t: zero output to 1e-12 of
    a unit response) and returns the amplitude of a quadratic deviation with its onset
    exactly (the least-squares estimate: 1 to 1e-12)."""
    U = ph.glr_templates()
    j = np.arange(ph.GLR_HISTORY, dtype=float) - (ph.GLR_HISTORY - 1)
    assert np.max(np.abs(U @ np.ones_like(j))) < 1e-12
    assert np.max(np.abs(U @ j)) < 1e-12 * ph.GLR_HISTORY
    for i in range(ph.GLR_ONSETS):
        m = j + i + 1
        assert U[i] @ np.where(m > 0, m * m, 0.0) == pytest.approx(1.0, abs=1e-12)


def test_glr_signal_on_synthetic_heights():
    """The height test on white noise of 4 um (paper-realistic's height noise) over a
    drifting and slowly curving free-motion error: no flag in 20 s at the threshold of 30;
    a force step seen as a quadratic deviation of 1 um per ms^2 (a 10 N step on about 5 kg,
    the 1e5 N/m, 2 cm/s contact) is flagged within 8 samples of its onset, and 0.15 um per
    ms^2 (1e4 N/m at 1 cm/s) not within 8: its 10 ms is below what the noise allows."""
    rng = np.random.default_rng(3)
    T, sigma = 1e-3, 4e-6
    for amplitude, expect in ((1e-6, True), (0.15e-6, False)):
        phase, settings = _glr_state()
        free = 20000
        t = np.arange(free + 8) * T
        heights = (1e-3 + 2e-4 * t + 5e-5 * np.sin(2 * np.pi * 0.5 * t)
                   + sigma * rng.standard_normal(t.size))
        heights[free:] += amplitude * np.arange(1, 9) ** 2
        flags = [ph.glr_signal(phase, settings, heights[k], k, T, k < free, k >= 250, 30.0)
                 for k in range(t.size)]
        assert not any(flags[:free])
        assert any(flags[free:]) == expect


def test_refusals():
    """Refused with one line naming the field: a surface error with a controller that
    uses the loop's surface as its model, an acceleration threshold under coarse
    encoders' noise floor, a zero threshold, a height-test threshold that free motion
    alone passes (the MuJoCo plant runs the phases: test_mujoco_phases.py)."""
    with pytest.raises(IncompatibleError, match="surface.offset_error"):
        simulate(dc.replace(surface_error(BASE), controller=scenarios.load(
            "paper-fig2-3").controller))
    with pytest.raises(ConfigError, match="controller.accel_threshold"):
        simulate(dc.replace(realistic(BASE), controller=dc.replace(
            BASE.controller, accel_threshold=0.05)))
    with pytest.raises(ConfigError, match="controller.touch_threshold"):
        dc.replace(BASE.controller, touch_threshold=0.0)
    with pytest.raises(ConfigError, match="controller.glr_threshold"):
        dc.replace(BASE.controller, glr_threshold=5.0)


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
