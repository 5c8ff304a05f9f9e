"""Robots from MuJoCo MJCF files ([robot] kind "mjcf"): a serial chain of hinge and slide
joints with its drives.

    [robot]
    kind = "mjcf"
    mjcf = "path/to/arm.xml"
    tool_frame = "tip"                    # a body, joint or site of the file
    tool_offset = [0.0, 0.0, 0.0]         # the tool point in that frame, m
    tool_rotation_deg = [0.0, 0.0, 0.0]   # the tool frame turned (robots.urdf), deg
    joints = ["j1", "j2", "j3"]           # actuated, in chain order (default: all)
    locked = { gripper = 0.0 }            # the others, m / rad
    armature = 0.1                        # optional: override the file's, as for urdf
    damping = [0.5, 0.3, 0.1]
    coulomb = 0.2

Pinocchio's MJCF reader (`pin.buildModelFromMJCF`) gives the bodies, joints, inertials and
the joints' armature, damping and frictionloss (Pinocchio's model.armature, damping,
friction); from there the arm is the `urdf` kind's (`robots.urdf.UrdfArm`: the same
reduction of locked joints, kernels, parameter vector and drive rules, "drives" there).
The torque limits are the actuators' (Pinocchio's reader does not read them): MuJoCo's
compiler gives each joint actuator's forcerange (when force-limited) or, for a motor
(force = gear x control), its ctrlrange times |gear| (when control-limited); the joint's
limit is the smaller magnitude of the range's ends (what the drive can give either way),
inf without an actuator limit. A test compares Pinocchio's and MuJoCo's readings of the
same file (H, bias forces, armature, damping, frictionloss).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..kinds import register
from .base import REGISTRY
from .urdf import COULOMB_SPEED, UrdfArm, UrdfRobotConfig, _pinocchio


@register("robot", "mjcf")
@dataclass(frozen=True)
class MjcfRobotConfig:
    """A serial arm read from an MJCF file by Pinocchio (extras `urdf` and `mujoco`):
    robots/mjcf.py's docstring. The settings are the urdf kind's, with `mjcf` for the file;
    the file is read when the arm is built."""

    mjcf: str
    tool_frame: str
    tool_offset: tuple = (0.0, 0.0, 0.0)
    joints: tuple | None = None
    locked: tuple = ()
    armature: float | tuple | None = None
    damping: float | tuple | None = None
    coulomb: float | tuple | None = None
    coulomb_speed: float = COULOMB_SPEED
    tool_rotation_deg: tuple = (0.0, 0.0, 0.0)

    friction = None  # the urdf kind's older name of `damping`: not a setting here

    def __post_init__(self):
        if not isinstance(self.mjcf, str) or not self.mjcf:
            raise ConfigError("robot.mjcf", self.mjcf, "allowed: a path to an MJCF (.xml) file")
        # the urdf kind's checks of the shared settings, and their normalised values
        checked = UrdfRobotConfig(urdf=self.mjcf, tool_frame=self.tool_frame,
                                  tool_offset=self.tool_offset, joints=self.joints,
                                  locked=self.locked, armature=self.armature,
                                  damping=self.damping, coulomb=self.coulomb,
                                  coulomb_speed=self.coulomb_speed,
                                  tool_rotation_deg=self.tool_rotation_deg)
        for name in ("tool_offset", "joints", "locked", "armature", "damping", "coulomb",
                     "coulomb_speed", "tool_rotation_deg"):
            object.__setattr__(self, name, getattr(checked, name))

    def build(self) -> "MjcfArm":
        return MjcfArm(self)


@contextlib.contextmanager
def quiet_native_output():
    """Capture what native parsers print to the process's stdout and stderr (file
    descriptors 1 and 2: C++ warnings bypass Python's sys.stdout); dropped."""
    saved = [os.dup(1), os.dup(2)]
    try:
        with tempfile.TemporaryFile() as sink:
            os.dup2(sink.fileno(), 1)
            os.dup2(sink.fileno(), 2)
            try:
                yield
            finally:
                os.dup2(saved[0], 1)
                os.dup2(saved[1], 2)
    finally:
        for fd in saved:
            os.close(fd)


def read_mjcf(path: str):
    """Pinocchio's model of the MJCF file, or a ConfigError naming robot.mjcf."""
    pin = _pinocchio()
    if not os.path.isfile(path):
        raise ConfigError("robot.mjcf", path, "no such file; allowed: a path to an MJCF file")
    try:
        with quiet_native_output():
            return pin.buildModelFromMJCF(path)
    except (RuntimeError, ValueError) as e:
        raise ConfigError("robot.mjcf", path, f"not an MJCF Pinocchio can read "
                                              f"({str(e).splitlines()[0][:120]})") from None


def actuator_torque_limits(path: str, joint_names) -> np.ndarray:
    """Per joint in `joint_names`, the torque limit of the file's actuators (module
    docstring), N m; inf where none. Needs MuJoCo (its compiler reads the actuators)."""
    try:
        import mujoco
    except ImportError:
        raise ConfigError("robot.kind", "mjcf", "needs the optional package mujoco for the "
                                                "actuators' torque limits: pip install "
                                                "'sensorless[mujoco]'") from None
    try:
        with quiet_native_output():
            model = mujoco.MjModel.from_xml_path(path)
    except ValueError as e:
        raise ConfigError("robot.mjcf", path, f"not an MJCF MuJoCo can compile "
                                              f"({str(e).splitlines()[0][:120]})") from None
    limits = np.full(len(joint_names), np.inf)
    index = {name: k for k, name in enumerate(joint_names)}
    for a in range(model.nu):
        if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            continue
        name = model.joint(model.actuator_trnid[a, 0]).name
        if name not in index:
            continue
        bound = np.inf
        if model.actuator_forcelimited[a]:
            lo, hi = model.actuator_forcerange[a]
            bound = min(-lo, hi)
        motor = (model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
                 and model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
                 and model.actuator_gainprm[a, 0] == 1.0)
        if model.actuator_ctrllimited[a] and motor:
            lo, hi = model.actuator_ctrlrange[a]
            bound = min(bound, min(-lo, hi) * abs(model.actuator_gear[a, 0]))
        k = index[name]
        limits[k] = min(limits[k], bound) if bound > 0 else limits[k]
    return limits


class MjcfArm(UrdfArm):
    """A serial arm from an MJCF file: the urdf kind's arm built on Pinocchio's model of it,
    with the actuators' torque limits."""

    name = "mjcf"

    def __init__(self, config: MjcfRobotConfig):
        full = read_mjcf(config.mjcf)
        super().__init__(config, full)
        effort = actuator_torque_limits(config.mjcf, self.joint_names)
        self.drives = self.drives._replace(effort=effort)


REGISTRY["mjcf"] = MjcfArm  # built from a [robot] table only
