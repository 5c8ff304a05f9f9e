"""Frames of one name (a link and a joint, a link and the fixed joint it hangs from): the
tool frame is found when they are one place, and refused in one line naming the field and
the frames when they are not; a locked joint Pinocchio cannot look up is named the same
way. Only load_model runs (no loop is compiled)."""

import os

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from sensorless.errors import ConfigError  # noqa: E402
from sensorless.robots.urdf import UrdfRobotConfig, erd_robots_dir, load_model  # noqa: E402

try:
    ROBOTS = erd_robots_dir()
except ConfigError:  # example-robot-data absent
    ROBOTS = None
needs_erd = pytest.mark.skipif(ROBOTS is None, reason="needs example-robot-data")


@needs_erd
def test_a_name_shared_by_frames_in_one_place_is_that_frame():
    # Z1's gripperStator is a link and the fixed joint it hangs from (Pinocchio's
    # getFrameId raised "Several frames match"); both sit on one joint at one placement
    cfg = UrdfRobotConfig(urdf=os.path.join(ROBOTS, "z1_description/urdf/z1.urdf"),
                          tool_frame="gripperStator", locked={"jointGripper": 0.0})
    model, tool, names = load_model(cfg)
    frame = model.frames[tool]
    assert frame.name == "gripperStator" and str(frame.type).endswith("BODY")
    same = [f for f in model.frames if f.name == "gripperStator"]
    assert len(same) == 2 and all(f.parentJoint == frame.parentJoint for f in same)
    # the tool's pose is the same whichever of them is taken (placements equal to 1e-12)
    assert np.allclose(same[0].placement.homogeneous, same[1].placement.homogeneous, atol=1e-12)


@needs_erd
def test_a_name_shared_by_frames_in_two_places_is_refused_in_one_line():
    # so100: link "gripper" (on wrist_roll) and joint "gripper" share a name
    path = os.path.join(ROBOTS, "so_arm_description/urdf/so100.urdf")
    with pytest.raises(ConfigError) as tool:
        load_model(UrdfRobotConfig(urdf=path, tool_frame="gripper"))
    line = str(tool.value)
    assert "\n" not in line and line.startswith("robot.tool_frame: got 'gripper'")
    assert "ambiguous" in line and "wrist_roll" in line and "JOINT" in line
    with pytest.raises(ConfigError) as locked:
        load_model(UrdfRobotConfig(urdf=path, tool_frame="jaw", locked={"gripper": 0.0}))
    line = str(locked.value)
    assert "\n" not in line and line.startswith("robot.locked.gripper: got 0.0")
    assert "BODY frame on joint 'wrist_roll'" in line and "JOINT frame on joint 'gripper'" in line
