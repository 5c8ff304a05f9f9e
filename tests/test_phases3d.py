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
    assert f["leave_jump_mm"] <= 1.0  # the tangential jump while leaving the surface
    # over the whole 3 cm retreat the tool drifts along the surface by the retreat's
    # tracking error (1.2 mm at most with unmodelled drives, 1.5 mm on the sphere 5 mm off)
    assert f["leave_shift_mm"] <= 2.0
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
def test_retreat_back_to_the_start_height(ideal):
    """leave retreats to the start height: the tool ends 3 cm above the table (where it
    started), within 0.1 mm (the position loop's error at rest), and off it 24 ms after
    leave's start although the retreat takes 0.65 s (its speed ramp is 50 ms)."""
    z = np.asarray(ideal.z)
    assert abs(z[-1] - z[0]) <= 1e-4
    assert abs(z[-1] - (0.2 + BASE.controller.retreat_height)) <= 1e-4
    steps = switch_steps(ideal.phase)
    assert (steps["done"] - steps["leave"]) * 1e-3 >= 0.6  # 20 ms ramp + 0.65 s retreat


def test_retreat_profile():
    """retreat_travel covers the height in height / speed + ramp, its speed the derivative
    of its distance (to 1e-7 m/s, the finite difference's error over 0.1 ms) and never above
    the set speed; its first 4 ms rise as far as the 5 mm quintic it replaces did (0.2 to
    0.5 um), so that the tool leaves as soon."""
    from sensorless.controllers.phased_spatial import retreat_travel

    f = retreat_travel.py_func
    h, v, ramp = 0.03, 0.05, 0.05
    dt = 1e-4
    t = np.arange(0.0, 0.8, dt)
    d = np.array([f(x, h, v, ramp) for x in t])
    assert d[0, 3] == pytest.approx(h / v + ramp, rel=1e-15)
    assert d[-1, 0] == h and d[-1, 1] == 0.0
    assert np.max(np.abs(np.gradient(d[:, 0], dt)[1:-1] - d[1:-1, 1])) <= 1e-6
    assert np.max(d[:, 1]) <= v * (1 + 1e-12)
    assert 2e-7 <= f(4e-3, h, v, ramp)[0] <= 5e-7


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
    with pytest.raises(ConfigError, match="surface.tilt_axis"):
        dc.replace(BASE.surface, tilt_error_deg=2.0, tilt_axis=(0.0, 0.0, 2.0))
    with pytest.raises(ConfigError, match="surface.tilt_error_deg"):
        dc.replace(BASE.surface, tilt_error_deg=12.0)
    sphere = scenarios.load("ur5-approach-sphere").surface
    with pytest.raises(ConfigError, match="surface.offset_direction"):
        dc.replace(sphere, offset_direction=(0.0, 0.0, 0.0))
    # the phases hold the tool's start rotation: a turning one is refused, not dropped
    with pytest.raises(ConfigError, match="task.orientation.*allowed: 'held'"):
        simulate(dc.replace(SPHERE, task=dc.replace(SPHERE.task, orientation="normal")),
                 check=False)
    # on an arm in 3-D the phases run on one surface: a groove (two constraints) is
    # refused in one line, before any loop is compiled
    groove = scenarios.load("panda-groove")
    groove = dc.replace(groove, controller=BASE.controller,
                        plant=dc.replace(groove.plant, contact=BASE.plant.contact))
    with pytest.raises(ConfigError, match="controller.kind.*m = 2 constraints"):
        simulate(groove, check=False)
    # the planar phase machine's height test and leave hold are not run in 3-D: a value
    # other than their default is refused, not silently dropped
    for name, value in (("glr_threshold", 50.0), ("glr_floor", 1e-6), ("hold_gain", 10.0)):
        with pytest.raises(IncompatibleError, match=f"controller.{name}.*planar arms only"):
            simulate(dc.replace(BASE, controller=dc.replace(BASE.controller, **{name: value})),
                     check=False)


def test_tilted_plane():
    """surface.tilt_error_deg turns the plant's plane about tilt_axis (projected into the
    plane) through its point: the normal turns by the angle (to 1e-12 rad), about that axis
    (the axis stays in both planes), and the point stays on it."""
    config = dc.replace(BASE.surface, tilt_error_deg=2.0, tilt_axis=(1.0, 0.0, 0.3))
    real = config.real_surface()
    n0, n1 = np.array([0.0, 0.0, 1.0]), np.asarray(real.normal)
    assert abs(np.arccos(n0 @ n1) - np.radians(2.0)) <= 1e-12
    assert abs(n1 @ np.array([1.0, 0.0, 0.0])) <= 1e-15
    assert abs(real.phi(config.point)) <= 1e-15
    assert real.phi((0.45, 0.05, 0.2)) == pytest.approx(-0.05 * np.sin(np.radians(2.0)), rel=1e-9)


def test_plane_fit_spans():
    """The path's plane fit (`plane_fit`): points along a line on a plane tilted 2 deg about
    both tangents (a wipe along one line) give the slope along the line to 3e-3 of it (the
    ridge of span^2 / 12 = 2.1e-6 m^2 against the line's variance, 8.3e-4 m^2 for 10 cm,
    shrinks it by 0.25 %)
    and keep the model's slope across it (the path spans nothing there): the fitted normal
    is the real one turned back about t1 only."""
    from sensorless.controllers.phased_spatial import FIT_SIZE, plane_fit, plane_frame

    fit = np.zeros(FIT_SIZE)
    model = np.array([0.0, 0.0, 1.0, -0.2])  # z = 0.2
    start = np.array([0.45, -0.05, 0.2])
    plane_frame.py_func(fit, model, start)
    t1, t2 = fit[16:19], fit[19:22]
    slope1, slope2 = np.tan(np.radians(2.0)), np.tan(np.radians(2.0))
    direction = np.array([0.0, 1.0, 0.0])  # the wipe's line
    s1, s2 = direction @ t1, direction @ t2
    for u in np.linspace(0.0, 0.1, 2001):
        x = start + u * direction
        x = x + (slope1 * u * s1 + slope2 * u * s2) * np.array([0.0, 0.0, 1.0])
        plane_fit.py_func(fit, model, x, 0.005)
    m = model[:3]
    slope_along = -(m @ direction) / m[2]  # dz / du along the line
    assert slope_along == pytest.approx(slope1 * s1 + slope2 * s2, rel=3e-3)
    across = np.cross([0.0, 0.0, 1.0], direction)
    assert abs(m @ across) <= 1e-12  # the untouched direction keeps the model's slope (0)
    # through the path's start within 1e-5 m: the shrunk slope's offset at the mean point
    # (0.25 % of the 1.75 mm rise there, 4.4 um)
    assert abs(model[:3] @ start + model[3]) <= 1e-5


# --- a curved surface: ur5-approach-sphere --------------------------------------------

SPHERE = scenarios.load("ur5-approach-sphere")


@pytest.fixture(scope="module")
def sphere_run():
    return simulate(SPHERE)


@pytest.mark.slow
def test_sphere_task_bounds(sphere_run):
    """The UR5 finds a sphere 5 mm off its nominal place (its centre moved along (1, 1, 0)),
    presses 10 N and slides 26 cm along an arc over it: the same bounds as on the table,
    10 N throughout (the same lam_d)."""
    assert SPHERE.force.base == LAM_D
    check_bounds(sphere_run)


@pytest.mark.slow
def test_sphere_found_where_it_is(sphere_run):
    """The first contact comes where the real sphere is: later than on the nominal sphere
    by the real sphere's height below the nominal touch point over the approach speed
    (2.1 mm at 2 cm/s: 0.106 s), within 2 samples; the tool slides on the real sphere
    (its height above it within 0.5 mm of the static deflection -lam_d / k = -0.1 mm
    through the slide: the sphere's error is 4.7 mm along the arc)."""
    nominal = simulate(dc.replace(SPHERE, surface=dc.replace(SPHERE.surface, offset_error=0.0)))
    real = SPHERE.surface.real_surface()
    p0 = np.asarray(SPHERE.task.start, float)
    p0 = SPHERE.surface.build().project(p0)
    shift = (phase_figures(sphere_run)["first_contact_s"]
             - phase_figures(nominal)["first_contact_s"])
    assert abs(shift - real.phi(p0) / SPHERE.controller.approach_speed) <= 2e-3
    steps = switch_steps(sphere_run.phase)
    phi = np.asarray(sphere_run.phi)[steps["slide"]:steps["leave"]]
    deflection = -LAM_D / SPHERE.plant.contact.stiffness
    assert np.max(np.abs(phi - deflection)) <= 5e-4


@pytest.mark.slow
def test_sphere_with_unmodelled_drives():
    check_bounds(simulate(drives(SPHERE)))


# --- a tilted table: the model plane corrected from the touch and the wipe's path ---------

def tilt(sc, degrees, axis=(1.0, 0.0, 0.0)):
    return dc.replace(sc, surface=dc.replace(sc.surface, tilt_error_deg=degrees, tilt_axis=axis))


@pytest.mark.slow
@pytest.mark.parametrize("degrees, axis, error", [(2.0, (1.0, 0.0, 0.0), 0.005),
                                                  (-2.0, (1.0, 0.0, 0.0), -0.005),
                                                  (2.0, (1.0, 1.0, 0.0), 0.005)])
def test_tilted_table(degrees, axis, error):
    """The table tilted 2 deg (about x: its height changes by 3.5 mm along the 10 cm wipe;
    about (1, 1, 0): along and across it) and 5 mm off: the same bounds, the tool pressing
    >= 0.5 lam_d throughout the slide, also with unmodelled drives."""
    sc = offset(tilt(BASE, degrees, axis), error)
    check_bounds(simulate(sc))
    check_bounds(simulate(drives(sc)))
