"""Continuous joints (no limits, compared modulo a turn), the tool's yaw about the surface
normal (`task.yaw_deg`), and the example-robot-data arms `sensorless robots` lists."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from sensorless.robots import erd  # noqa: E402
from sensorless.robots.urdf import UrdfRobotConfig  # noqa: E402
from sensorless.surfaces_spatial import Plane  # noqa: E402
from sensorless.tasks_spatial import PlaneCircle, spatial_references  # noqa: E402

KINOVA = dict(urdf="example-robot-data/j2s6s200", tool_frame="j2s6s200_end_effector")


@pytest.fixture(scope="module")
def kinova():
    return UrdfRobotConfig(**KINOVA).build()


def test_continuous_joints_have_no_limits(kinova):
    assert kinova.continuous.tolist() == [True, False, False, True, False, True]
    assert np.all(np.isinf(kinova.q_min[kinova.continuous]))
    assert np.all(np.isinf(kinova.q_max[kinova.continuous]))
    assert np.all(np.isfinite(kinova.q_min[~kinova.continuous]))
    q = np.radians([-184.3, 180.0, 180.0, 500.0, 180.0, -700.0])
    assert kinova.within_limits(q)  # joints 1, 4, 6 anywhere; the others inside theirs
    # the arm is the same a whole turn further: the kernels see (cos, sin) of the angle
    turned = q + 2 * math.pi * np.array([1, 0, 0, -2, 0, 3])
    assert np.allclose(kinova.tool_pose(q), kinova.tool_pose(turned), rtol=0, atol=1e-12)


def test_ik_on_the_kinova_starts_continuous_joints_within_a_turn(kinova):
    """A circle on a table: the IK converges without limits on joints 1, 4, 6, starts them
    within [-180, 180) deg (whole turns removed), and the tool follows the path."""
    surface = Plane((0.0, 0.0, 0.2), (0.0, 0.0, 1.0))
    # a first guess whole turns away on the continuous joints (the same arm as
    # (30, 180, 90, 0, 120, 0) deg, from which the IK converges)
    task = PlaneCircle(centre=(0.3, -0.3, 0.2), radius=0.05, duration=1.0,
                       q_start_deg=(360.0 + 30.0, 180.0, 90.0, -360.0, 120.0, 720.0))
    t = np.arange(0.0, 1.0 + 1e-9, 1e-3)
    x_des, q_des, _, _ = spatial_references(kinova, surface, task, t)
    cont = kinova.continuous
    assert np.all(q_des[0, cont] >= -math.pi) and np.all(q_des[0, cont] < math.pi)
    err = max(np.abs(kinova.tool_pose(q)[:3] - x[:3]).max() for q, x in zip(q_des[::50], x_des[::50]))
    assert err < 1e-9  # the IK's tolerance (1e-12 rad steps) times the arm's reach


def test_yaw_turns_the_tool_about_the_normal():
    """yaw_deg = 30: the held tool's z axis is still into the surface and its x axis is
    turned by 30 deg about it from the yaw-0 pose; the IK's tool has that rotation."""
    panda = UrdfRobotConfig(urdf="example-robot-data/panda", tool_frame="panda_hand_tcp",
                            locked={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}).build()
    surface = Plane((0.0, 0.0, 0.1), (0.0, 0.0, 1.0))
    t = np.arange(0.0, 0.5 + 1e-9, 1e-3)
    base = PlaneCircle(centre=(0.45, 0.0, 0.1), radius=0.05, duration=0.5)
    turned = PlaneCircle(centre=(0.45, 0.0, 0.1), radius=0.05, duration=0.5, yaw_deg=30.0)
    _, R0 = base.poses(surface, t)
    _, R1 = turned.poses(surface, t)
    assert np.allclose(R1[:, :, 2], R0[:, :, 2], atol=1e-15)  # z: into the surface, -n
    angle = math.degrees(math.atan2(np.cross(R0[0][:, 0], R1[0][:, 0]) @ R0[0][:, 2],
                                    R0[0][:, 0] @ R1[0][:, 0]))
    assert abs(angle - 30.0) < 1e-12
    x_des, q_des, _, _ = spatial_references(panda, surface, turned, t)
    R_tool = panda.tool_pose(q_des[0])[3:].reshape(3, 3)
    assert np.abs(R_tool - R1[0]).max() < 1e-9
    assert PlaneCircle().yaw_deg == 0.0  # default: the pose as before


@pytest.mark.parametrize("name", ["panda", "ur3", "ur5", "ur10", "kinova", "xarm7", "z1"])
def test_the_issues_arms_load(name):
    """The arms the gain design needs load from their example-robot-data names."""
    arm = next(a for a in erd.ARMS if a.name == name)
    robot = UrdfRobotConfig(urdf=f"example-robot-data/{name}", tool_frame=arm.tool_frame,
                            locked=arm.locked).build()
    assert robot.n == {"panda": 7, "xarm7": 7}.get(name, 6)
    assert np.all(np.isfinite(robot.torque_limits()))  # every file gives effort limits
    H = robot.H(np.zeros(robot.n))
    assert np.all(np.linalg.eigvalsh(H) > 0)


def test_robots_command_lists_the_arms():
    out = subprocess.run([sys.executable, "-m", "sensorless", "robots"], capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    for arm in erd.ARMS:
        assert any(line.startswith(arm.name + " ") and arm.tool_frame in line for line in lines)
    assert "cannot be loaded" not in out.stdout
