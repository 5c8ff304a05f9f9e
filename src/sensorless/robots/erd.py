"""The serial arms of example-robot-data usable as `urdf = "example-robot-data/NAME"`.

Each entry names the file below the package's robots/ directory, a tool frame to start
from (the flange or the tool centre point the file defines) and the joints to lock (the
fingers of a gripper, so that the actuated joints form one chain). `sensorless robots`
lists them with what loading them gives (`arms()`): the actuated joints, the continuous
ones, the torque limits of the file. Not listed: so100 (its joint "gripper" and its link
"gripper" share a name, which Pinocchio's frame lookup by name refuses as ambiguous), the
legged robots, humanoids and hands.
"""

from __future__ import annotations

from collections import namedtuple

Arm = namedtuple("Arm", "name file tool_frame locked description")

ARMS = (
    Arm("panda", "panda_description/urdf/panda.urdf", "panda_hand_tcp",
        {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}, "Franka Emika Panda"),
    Arm("ur3", "ur_description/urdf/ur3_robot.urdf", "tool0", {}, "Universal Robots UR3"),
    Arm("ur5", "ur_description/urdf/ur5_robot.urdf", "tool0", {}, "Universal Robots UR5"),
    Arm("ur10", "ur_description/urdf/ur10_robot.urdf", "tool0", {}, "Universal Robots UR10"),
    Arm("kinova", "kinova_description/robots/kinova.urdf", "j2s6s200_end_effector", {},
        "Kinova Jaco2 j2s6s200 (3 continuous joints)"),
    Arm("xarm7", "xarm_description/urdf/xarm7.urdf", "link_eef", {}, "UFactory xArm7"),
    Arm("z1", "z1_description/urdf/z1.urdf", "link06", {"jointGripper": 0.0},
        "Unitree Z1 (its flange approaches along x: tool_rotation_deg = [0, 90, 0])"),
    Arm("so101", "so_arm_description/urdf/so101.urdf", "gripper_frame_link", {"gripper": 0.0},
        "SO-ARM101 (5 joints)"),
)
ALIASES = {"j2s6s200": "kinova", "xarm": "xarm7"}


def files() -> dict:
    """NAME -> file below robots/ for every arm and alias."""
    out = {arm.name: arm.file for arm in ARMS}
    out.update({alias: out[name] for alias, name in ALIASES.items()})
    return out


Loaded = namedtuple("Loaded", "arm n continuous torque_limits joints problem")


def arms() -> list:
    """Each arm of ARMS loaded with its tool frame and locked joints (Loaded; `problem`
    the one-line reason where it cannot be loaded, else None)."""
    from ..errors import ConfigError
    from .urdf import UrdfRobotConfig

    out = []
    for arm in ARMS:
        try:
            robot = UrdfRobotConfig(urdf=f"example-robot-data/{arm.name}",
                                    tool_frame=arm.tool_frame, locked=arm.locked).build()
        except (ConfigError, ValueError, RuntimeError) as exc:  # Pinocchio's own, one line
            out.append(Loaded(arm, 0, (), (), (), str(exc).splitlines()[0][:160]))
            continue
        out.append(Loaded(arm, robot.n, tuple(robot.continuous.tolist()),
                          tuple(robot.torque_limits().tolist()), robot.joint_names, None))
    return out
