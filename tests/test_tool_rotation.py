"""robot.tool_rotation_deg (urdf and mjcf kinds): the tool frame turned by R_x R_y R_z
about its own axes, checked against Pinocchio's frame of the unturned tool frame times the
turn (scipy's intrinsic "XYZ" Euler rotation, an independent writing of the convention),
with the tool point placed in the turned frame. No loop is compiled."""

import os

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")
Rotation = pytest.importorskip("scipy.spatial.transform").Rotation

from sensorless.errors import ConfigError  # noqa: E402
from sensorless.robots.urdf import UrdfRobotConfig, erd_robots_dir  # noqa: E402

try:
    ROBOTS = erd_robots_dir()
except ConfigError:  # example-robot-data absent
    ROBOTS = None
needs_erd = pytest.mark.skipif(ROBOTS is None, reason="needs example-robot-data")

TURN = (10.0, 90.0, -30.0)
OFFSET = (0.01, -0.02, 0.05)
REL = 1e-10  # the kernels and Pinocchio agree to rounding (robots.urdf's own tolerance)


def _z1(**extra):
    return UrdfRobotConfig(urdf="example-robot-data/z1", tool_frame="link06",
                           locked={"jointGripper": 0.0}, **extra).build()


def _oracle(arm, plain_id, q):
    """Pinocchio's pose of the unturned frame times (R_tool from scipy, offset), and its
    Jacobian at that point (LOCAL_WORLD_ALIGNED)."""
    model = arm.pin_model.copy()
    f = model.frames[plain_id]
    R_tool = Rotation.from_euler("XYZ", TURN, degrees=True).as_matrix()
    fid = model.addFrame(pin.Frame("oracle", f.parentJoint, f.placement * pin.SE3(
        R_tool, R_tool @ np.asarray(OFFSET)), pin.FrameType.OP_FRAME))
    data = model.createData()
    qp = arm.pin_q(q)
    pin.framesForwardKinematics(model, data, qp)
    pin.computeJointJacobians(model, data, qp)
    return data.oMf[fid], pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)


@needs_erd
def test_turned_tool_frame_matches_pinocchio():
    plain = _z1()
    arm = _z1(tool_rotation_deg=TURN, tool_offset=OFFSET)
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = rng.uniform(arm.q_min, arm.q_max)
        pose, J = _oracle(arm, plain.tool_frame_id, q)
        x = arm.tool_pose(q)
        assert np.max(np.abs(x[:3] - pose.translation)) <= REL
        assert np.max(np.abs(x[3:].reshape(3, 3) - pose.rotation)) <= REL
        assert np.max(np.abs(arm.jacobian(q) - J)) <= REL * np.max(np.abs(J))
        # the turn changes where the tool points, not how the flange moves: the angular
        # rows are the unturned frame's
        assert np.array_equal(arm.jacobian(q)[3:], plain.jacobian(q)[3:])


@needs_erd
def test_a_quarter_turn_about_y_makes_the_flange_x_axis_the_approach_axis():
    plain, arm = _z1(), _z1(tool_rotation_deg=(0.0, 90.0, 0.0))
    q = np.radians([0.0, 60.0, -60.0, 0.0, 30.0, 0.0])
    R0, R = plain.tool_pose(q)[3:].reshape(3, 3), arm.tool_pose(q)[3:].reshape(3, 3)
    assert np.allclose(R[:, 2], R0[:, 0], atol=1e-15)  # the new z is the flange's x
    assert np.allclose(R[:, 1], R0[:, 1], atol=1e-15)  # about y: y kept


@needs_erd
def test_no_turn_is_the_frame_as_it_was():
    plain, zero = _z1(), _z1(tool_rotation_deg=(0, 0, 0))
    assert zero.tool_frame_id == plain.tool_frame_id
    assert np.array_equal(zero.constants, plain.constants)


@pytest.mark.parametrize("value, field", [
    ((0.0, 90.0), "robot.tool_rotation_deg"),
    ("90", "robot.tool_rotation_deg"),
    ((0.0, "x", 0.0), "robot.tool_rotation_deg[1]"),
    ((0.0, 0.0, 400.0), "robot.tool_rotation_deg[2]"),
    ((0.0, float("nan"), 0.0), "robot.tool_rotation_deg[1]"),
])
def test_bad_rotations_are_refused_by_field(value, field):
    with pytest.raises(ConfigError) as info:
        UrdfRobotConfig(urdf="arm.urdf", tool_frame="tool", tool_rotation_deg=value)
    assert info.value.field == field and "\n" not in str(info.value)


ARM_XML = """<mujoco model="arm2">
  <worldbody>
    <body name="link1" pos="0 0 0.1">
      <joint name="j1" type="hinge" axis="0 0 1" range="-2 2"/>
      <inertial pos="0.01 0 0.1" mass="2" diaginertia="0.02 0.021 0.01"/>
      <body name="link2" pos="0 0 0.2" euler="0.1 0 0.3">
        <joint name="j2" type="hinge" axis="0 1 0" range="-2 2"/>
        <inertial pos="0.15 0 0.01" mass="1.5" diaginertia="0.005 0.015 0.015"/>
        <site name="tip" pos="0.3 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_the_mjcf_kind_takes_and_checks_it(tmp_path):
    pytest.importorskip("mujoco")
    from sensorless.robots.mjcf import MjcfRobotConfig
    path = tmp_path / "arm3.xml"
    path.write_text(ARM_XML)
    plain = MjcfRobotConfig(mjcf=str(path), tool_frame="tip").build()
    arm = MjcfRobotConfig(mjcf=str(path), tool_frame="tip", tool_rotation_deg=TURN,
                          tool_offset=OFFSET).build()
    q = np.array([0.3, -0.4])
    pose, J = _oracle(arm, plain.tool_frame_id, q)
    assert np.max(np.abs(arm.tool_pose(q)[:3] - pose.translation)) <= REL
    assert np.max(np.abs(arm.tool_pose(q)[3:].reshape(3, 3) - pose.rotation)) <= REL
    with pytest.raises(ConfigError, match=r"^robot.tool_rotation_deg\[0\]"):
        MjcfRobotConfig(mjcf=str(path), tool_frame="tip", tool_rotation_deg=(1e3, 0, 0))
