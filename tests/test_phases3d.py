"""A task of phases on an arm in 3-D: panda-approach-wipe (the Panda finds its table,
presses 10 N, wipes, leaves) with the phased-hybrid controller on its on-line references.

The controller switches on its estimates alone; the truth (lam, phi, the tool point) is read
here only to score it (`phase_metrics`). The bounds are issue 26's targets (docs/tasks.md);
the reason of each tolerance is beside it. The loop tests compile the Panda's phased loop
(minutes from a cold cache), so they are slow; the runs themselves take about a second.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest

from sensorless import scenarios
from sensorless.errors import ConfigError, IncompatibleError
from sensorless.phase_metrics import phase_figures, switch_steps
from sensorless.phases import NAMES, switch_times
from sensorless.simulate import simulate
from sensorless.tasks_wipe import PlaneWipe
from sensorless.surfaces_spatial import Plane

BASE = scenarios.load("panda-approach-wipe")
LAM_D = 10.0  # the scenario's constant force, N
SPEED = BASE.controller.approach_speed


def drives(sc):
    """The Panda's unmodelled drives (armature 0.1 kg m^2, damping 1 N m s/rad per joint,
    as panda-table-circle-drives), in the plant only."""
    return dc.replace(sc, plant=dc.replace(sc.plant, unmodelled=dc.replace(
        sc.plant.unmodelled, armature=0.1, damping=1.0)))


def offset(sc, value):
    return dc.replace(sc, surface=dc.replace(sc.surface, offset_error=value))


def check_bounds(r):
    f = phase_figures(r)
    assert r.complete, r.status
    assert [name for name, _ in switch_times(r.phase, 1e-3)] == list(NAMES)
    assert not f["false_touch"]
    assert f["detection_ms"] <= 10.0 + 1e-9  # the target; whole samples of 1 ms
    assert f["peak_force"] <= 1.5 * LAM_D
    assert f["lift_off_samples"] == 0  # no lift-off from confirmation until leave
    assert f["force_error_settled"] <= 1.0  # |lam - lam_d| <= 1 N from 0.5 s after touch
    assert f["min_slide_force"] >= 0.5 * LAM_D
    assert f["leave_ms"] is not None and f["leave_ms"] <= 50.0
    assert f["leave_shift_mm"] <= 1.0
    return f


@pytest.fixture(scope="module")
def ideal():
    return simulate(BASE)


@pytest.mark.slow
def test_task_bounds(ideal):
    f = check_bounds(ideal)
    # the first contact where the table is: 3 cm at 2 cm/s after the half ramp (quintic
    # speed ramp over ramp_time: its distance lags by ramp_time / 2), within 2 samples
    expected = 0.03 / SPEED + BASE.controller.ramp_time / 2
    assert abs(f["first_contact_s"] - expected) <= 2e-3


@pytest.mark.slow
def test_orientation_held_and_wipe_length(ideal):
    """The hand stays pointing down (the held rotation) and the slide covers the wipe's
    10 cm back and forth: the tool's y spans 10 cm within 1 mm (the tracking error)."""
    steps = switch_steps(ideal.phase)
    slide = slice(steps["slide"], steps["leave"])
    from scipy.spatial.transform import Rotation

    # the tool z axis R[:, 2] points down: R[2, 2] = -1, within 1e-4 (a 0.8 deg tilt; the
    # held rotation's tracking error)
    R = Rotation.from_rotvec(np.asarray(ideal.rot)).as_matrix()
    assert np.max(np.abs(R[:, 2, 2] + 1.0)) <= 1e-4
    y = np.asarray(ideal.y)[slide]
    assert abs((y.max() - y.min()) - 0.10) <= 1e-3
    # the Result's tool-point reference is the on-line one: 3 cm above the table at the
    # start (the IK's converged pose, to 1e-9 m), and the tool within 1 mm of it over the
    # slide (the tracking error; the loop's precomputed path would be off by the wipe)
    assert abs(float(ideal.z_des[0]) - (0.2 + BASE.controller.start_height)) <= 1e-9
    tip = np.sqrt((np.asarray(ideal.x) - ideal.x_des) ** 2 + (np.asarray(ideal.y) - ideal.y_des) ** 2
                  + (np.asarray(ideal.z) - ideal.z_des) ** 2)
    assert np.max(tip[slide]) <= 1e-3


@pytest.mark.slow
def test_unmodelled_drives():
    check_bounds(simulate(drives(BASE)))


@pytest.mark.slow
@pytest.mark.parametrize("error", [0.005, -0.005])
def test_table_offset_found(ideal, error):
    """With the table 5 mm off its nominal height the same bounds hold, and the touch is
    found where the real table is: the first contact moves by error / speed (0.25 s),
    within 2 samples."""
    f = check_bounds(simulate(offset(BASE, error)))
    shift = f["first_contact_s"] - phase_figures(ideal)["first_contact_s"]
    assert abs(shift + error / SPEED) <= 2e-3
    r = simulate(offset(drives(BASE), error))
    check_bounds(r)


@pytest.mark.slow
def test_no_false_touch_when_the_table_is_out_of_reach():
    """The table 6 cm below the model (beyond the approach's 3 + 2 cm): no contact, the
    detector never fires in free motion, and the tool holds at the approach's deepest
    point, 2 cm below the model table, within 1 mm (the position loop's error)."""
    sc = dc.replace(offset(BASE, -0.06), duration=3.0)
    r = simulate(sc)
    assert r.complete
    assert np.all(np.asarray(r.phase) == 0)  # approach throughout
    assert np.max(np.asarray(r.lam)) == 0.0
    z = np.asarray(r.z)
    assert abs(z[-1] - (0.2 - BASE.controller.approach_depth)) <= 1e-3


def test_wipe_strokes():
    """plane-wipe goes start -> end -> start ... `strokes` times, at rest at every turn
    (each stroke a quintic), the points on the plane."""
    task = PlaneWipe(start=(0.45, -0.05, 0.2), end=(0.45, 0.05, 0.2), strokes=4, duration=4.0)
    plane = Plane((0.0, 0.0, 0.2), (0.0, 0.0, 1.0))
    t = np.arange(4001) * 1e-3
    p, R = task.poses(plane, t)
    assert np.allclose(p[:, 2], 0.2, atol=1e-15) and np.allclose(p[:, 0], 0.45, atol=1e-15)
    for k, y in zip((0, 1000, 2000, 3000, 4000), (-0.05, 0.05, -0.05, 0.05, -0.05)):
        assert abs(p[k, 1] - y) <= 1e-15
    v = np.gradient(p[:, 1], 1e-3)
    # at each turn the speed is that of one quintic step away: 30 u^2 (1 - u)^2 0.1 m/s
    # with u = 1e-3, about 3e-6 m/s (central differences of a sample each side)
    for k in (1000, 2000, 3000):
        assert abs(v[k]) <= 1e-5
    assert abs(np.max(np.abs(v)) - 1.875 * 0.1) <= 1e-4  # the quintic's peak, 15/8 L/T
    assert np.allclose(R, R[0])  # the rotation held


def test_refusals():
    with pytest.raises(IncompatibleError, match="surface.offset_error"):
        simulate(dc.replace(offset(BASE, 0.005), controller=scenarios.load(
            "panda-table-circle").controller))
    with pytest.raises(ConfigError, match="surface.offset_error"):
        dc.replace(BASE.surface, offset_error=0.2)
    # on an arm in 3-D the phases run on a plane only: a sphere is refused in one line,
    # before any loop is compiled
    sphere = scenarios.load("ur5-sphere-arc")
    sphere = dc.replace(sphere, controller=BASE.controller,
                        plant=dc.replace(sphere.plant, contact=BASE.plant.contact))
    with pytest.raises(ConfigError, match="surface.kind.*allowed: 'plane'"):
        simulate(sphere)
