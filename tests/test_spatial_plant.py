"""The constrained plant for a spatial robot (the n-joint default of plant.py with a 3-D
surface) against Pinocchio's constrained forwardDynamics, its constraint drift over a run,
and the spatial tasks' inverse kinematics on the Panda."""

import math

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")


from sensorless.errors import ConfigError  # noqa: E402
from sensorless.plant import ConstrainedPlant  # noqa: E402
from sensorless.robots.urdf import UrdfRobotConfig  # noqa: E402
from sensorless.surfaces_spatial import Cylinder, Plane, Sphere  # noqa: E402
from sensorless.tasks_spatial import (PlaneCircle, SphereArc, differentiate,  # noqa: E402
                                      quintic, spatial_references)

PANDA = dict(urdf="example-robot-data/panda", tool_frame="panda_hand_tcp",
             joints=[f"panda_joint{i}" for i in range(1, 8)],
             locked={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0})
Q_READY = np.radians([0.0, -45.0, 0.0, -135.0, 0.0, 90.0, 45.0])  # tool down at (0.31, 0, 0.49)


@pytest.fixture(scope="module")
def panda():
    return UrdfRobotConfig(**PANDA).build()


def _tool_model(arm):
    model = arm.pin_model.copy()
    f = model.frames[arm.tool_frame_id]
    fid = model.addFrame(pin.Frame("tool_point", f.parentJoint, f.placement,
                                   pin.FrameType.OP_FRAME))
    return model, fid


def _sphere_normal_and_rate(centre, side, p, v):
    """Independent of the code under test: n = s (p - c)/|p - c|, ndot = s (v - e e.v)/r."""
    d = p - centre
    r = np.linalg.norm(d)
    e = d / r
    return side * e, side * (v - e * (e @ v)) / r


@pytest.mark.parametrize("side", ["outside", "inside"])
def test_constrained_dynamics_match_pinocchio(panda, side):
    """qdd and lam of the rigid contact (Baumgarte off) on a sphere equal Pinocchio's
    forwardDynamics with the constraint Jacobian n^T J_v and drift n^T a + ndot^T v, over
    random states: the curvature term (normal_rate) included."""
    model, fid = _tool_model(panda)
    data = model.createData()
    rng = np.random.default_rng(4)
    sign = 1.0 if side == "outside" else -1.0
    for _ in range(30):
        q = Q_READY + rng.uniform(-0.3, 0.3, 7)
        qd = rng.normal(0.0, 0.5, 7)
        tau = panda.g(q) + rng.normal(0.0, 5.0, 7)
        p = panda.tool_pose(q)[:3]
        centre = p - sign * np.array([0.0, 0.0, 0.2])
        sphere = Sphere(tuple(centre), 0.2, side)  # through the tool point (phi = 0)
        plant = ConstrainedPlant(panda, sphere, baumgarte=0.0)
        qdd, lam = plant.dynamics(q, qd, tau)

        pin.forwardKinematics(model, data, q, qd, np.zeros(7))
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        a = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear
        v = J @ qd
        n, ndot = _sphere_normal_and_rate(centre, sign, data.oMf[fid].translation, v)
        J_phi = (n @ J)[None, :]
        gamma = np.array([n @ a + ndot @ v])
        qdd_pin = pin.forwardDynamics(model, data, q, qd, tau - panda.p_nominal[70:] * qd,
                                      J_phi, gamma)
        lam_pin = float(data.lambda_c[0])
        scale = max(1.0, np.abs(qdd_pin).max())
        # the same equations solved by two factorisations: agreement to rounding (~1e-13)
        assert np.abs(qdd - qdd_pin).max() / scale < 1e-9
        assert abs(lam - lam_pin) / max(1.0, abs(lam_pin)) < 1e-9


@pytest.mark.parametrize("surface_kind", ["plane", "cylinder"])
def test_constraint_drift_stays_below_a_nanometre(panda, surface_kind):
    """2 s at 1 kHz (RK4, Baumgarte 50 1/s) under a torque that presses and slides: the
    tool point stays on the surface to <= 1e-9 m."""
    q = Q_READY.copy()
    p = panda.tool_pose(q)[:3]
    surface = (Plane(tuple(p), (0.0, 0.0, 1.0)) if surface_kind == "plane" else
               Cylinder(tuple(p - [0.0, 0.0, 0.15]), (0.0, 1.0, 0.0), 0.15, "outside"))
    plant = ConstrainedPlant(panda, surface)
    qd = np.zeros(7)
    worst = 0.0
    lam_min = np.inf
    h = 1e-3
    for k in range(2000):
        t = k * h
        J = panda.jacobian(q)
        n = surface.gradient(panda.tool_pose(q)[:3])
        push = np.array([3.0 * math.sin(2 * math.pi * t), 3.0 * math.cos(2 * math.pi * t), 0.0])
        tau = panda.g(q) - 20.0 * (n @ J[:3]) + J[:3].T @ push - 2.0 * qd
        q, qd, lam = plant.step(q, qd, tau, h)
        worst = max(worst, abs(surface.phi(panda.tool_pose(q)[:3])))
        lam_min = min(lam_min, lam)
    assert worst <= 1e-9, worst
    assert lam_min > 5.0  # it kept pressing: the drift was measured in contact


def test_ik_follows_the_circle_with_the_tool_held_down(panda):
    """The joint reference puts the tool point on the 10 cm circle (to 1e-9 m) with the
    orientation held, J qd_des is the path velocity, and the redundancy is resolved by
    the posture term (its gradient has no component along the self-motion)."""
    plane = Plane((0.0, 0.0, 0.2), (0.0, 0.0, 1.0))
    task = PlaneCircle(centre=(0.45, 0.0, 0.2), radius=0.05, duration=4.0)
    T = 1e-3
    t = np.arange(5001) * T
    x_des, q_des, qd_des, qdd_des = spatial_references(panda, plane, task, t)
    p_des = x_des[:, :3]
    sigma = quintic(t, 4.0)
    angle = 2 * math.pi * sigma
    expect = np.stack([0.45 + 0.05 * np.cos(angle), 0.05 * np.sin(angle), np.full_like(t, 0.2)], 1)
    assert np.abs(p_des - expect).max() < 1e-12  # the path itself, computed independently
    p_dot, _ = differentiate(expect, T)
    q_c = 0.5 * (panda.q_min + panda.q_max)
    W = 1.0 / (panda.q_max - panda.q_min) ** 2
    for k in range(0, len(t), 97):
        x = panda.tool_pose(q_des[k])
        assert np.linalg.norm(x[:3] - expect[k]) < 1e-9
        assert np.abs(x[3:].reshape(3, 3) - x_des[0, 3:].reshape(3, 3)).max() < 1e-9
        assert x[3:].reshape(3, 3)[2, 2] == pytest.approx(-1.0, abs=1e-9)  # tool z down
        J = panda.jacobian(q_des[k])
        # central differences of a smooth path: O(T^2 |p'''|) ~ 1e-6 m/s
        assert np.abs(J[:3] @ qd_des[k] - p_dot[k]).max() < 1e-5
        assert np.abs(J[3:] @ qd_des[k]).max() < 1e-5  # no rotation
        N = np.eye(7) - np.linalg.pinv(J) @ J  # self-motion projector
        assert np.abs(N @ (W * (q_des[k] - q_c))).max() < 1e-8


def test_ik_normal_orientation_on_the_sphere(panda):
    """orientation = "normal": the tool z axis stays along -n over a great-circle arc."""
    sphere = Sphere((0.45, 0.0, 0.0), 0.3, "outside")
    task = SphereArc(start=(0.45, -0.1, 0.3), end=(0.45, 0.1, 0.3), duration=2.0,
                     orientation="normal")
    t = np.arange(2501) * 1e-3
    x_des, q_des, _, _ = spatial_references(panda, sphere, task, t)
    for k in range(0, len(t), 250):
        x = panda.tool_pose(q_des[k])
        assert abs(sphere.phi(x[:3])) < 1e-9
        z = x[3:].reshape(3, 3)[:, 2]
        assert np.abs(z + sphere.gradient(x[:3])).max() < 1e-9


def test_ik_out_of_reach_is_one_clear_line(panda):
    plane = Plane((0.0, 0.0, 0.2), (0.0, 0.0, 1.0))
    task = PlaneCircle(centre=(1.5, 0.0, 0.2), radius=0.05, duration=1.0)
    with pytest.raises(ConfigError) as err:
        spatial_references(panda, plane, task, np.arange(101) * 1e-3)
    text = str(err.value)
    assert text.startswith("task: got 'sample 0 (t=0.000 s)'; the path ")
    # the whole pose is kept (the value is short, so the cut never drops where it is) and
    # the first sample's refusal says which setting changes the IK's start
    assert "at the pose (x=1.5500, y=0.0000, z=0.2000 m, r=[" in text and "] deg)" in text
    assert "task.q_start_deg" in text
    assert "\n" not in text and ("workspace" in text or "limits" in text or "singular" in text)


def test_the_singularity_check_compares_sqrt_det_j_jt(panda):
    """min_manipulability is a bound on sqrt det(J J^T) (Yoshikawa's measure, 6 x n J):
    a path whose smallest value is m passes with the bound 0.9 m and is refused with
    1.1 m (the check once took a second square root, det^(1/4), about 5x larger here)."""
    plane = Plane((0.0, 0.0, 0.2), (0.0, 0.0, 1.0))
    task = PlaneCircle(centre=(0.45, 0.0, 0.2), radius=0.05, duration=1.0)
    t = np.arange(101) * 1e-3
    _, q_des, _, _ = spatial_references(panda, plane, task, t)
    measure = min(math.sqrt(np.linalg.det(panda.jacobian(q) @ panda.jacobian(q).T))
                  for q in q_des)
    spatial_references(panda, plane, task, t, min_manipulability=0.9 * measure)
    with pytest.raises(ConfigError, match=r"singular configuration: manipulability"):
        spatial_references(panda, plane, task, t, min_manipulability=1.1 * measure)
