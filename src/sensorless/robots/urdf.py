"""Robots from URDF: any serial chain of revolute and prismatic joints ([robot] kind "urdf").

    [robot]
    kind = "urdf"
    urdf = "example-robot-data/panda"     # or a path to a .urdf file
    tool_frame = "panda_hand_tcp"         # a frame of the URDF (link or joint name)
    tool_offset = [0.0, 0.0, 0.0]         # the tool point in that frame, m
    tool_rotation_deg = [0.0, 0.0, 0.0]   # the tool frame turned about its x, y', z'' (deg)
    joints = ["panda_joint1", ..., "panda_joint7"]   # actuated, in chain order
    locked = { panda_finger_joint1 = 0.0, panda_finger_joint2 = 0.0 }  # the others, m / rad
    friction = [...]                      # viscous, per actuated joint, N m s/rad (N s/m)

Pinocchio (`pin`, extra `urdf`) parses the file and folds the locked joints into their
parent links (`pin.buildReducedModel`); it is the parser and the test oracle, never called
in the compiled loop. "example-robot-data/NAME" names a robot of the `example-robot-data`
package (same extra): panda, ur3, ur5, ur10, or a path below its robots/ directory.
Joints not listed in `joints` nor `locked` are locked at 0 (clipped into their limits).
`joints` defaults to every movable joint not in `locked`, in the URDF's order; `friction`
to the URDF's <dynamics damping>. `tool_rotation_deg` = (r_x, r_y, r_z) turns the tool
frame by R_tool = R_x(r_x) R_y(r_y) R_z(r_z) (about its own x, then the new y, then the new
z) before the tool point is placed in it: the tool frame is then the named frame's
placement times R_tool, its z axis the tool's approach axis (`orientation = "held"` points
it into the surface), and `tool_offset` is in the turned frame (for an arm whose flange
frame approaches along x, [0, 90, 0] makes x the approach axis). `armature`, `damping` (= `friction`), `coulomb` and
`coulomb_speed`: the drives ("drives" below). A continuous joint has no limits.

Conventions (SPATIAL_INTERFACE.md, `robots.urdf_kernels` for the algorithms): world axes
are the URDF root link's; the base is fixed. task_dim = 6, pose_size = 12, spatial = True:

    tool_pose        x (12,) = tool point p (m), then R (3x3 row-major, tool -> world)
    jacobian         J (6, n): (v, w) = J qd, v the tool point's velocity, w the angular
                     velocity, world axes (Pinocchio's LOCAL_WORLD_ALIGNED frame Jacobian)
    jacobian_dot     dJ/dt (6, n) along qd;  jacobian_dot_qd  Jdot qd (6,)
    inertia / coriolis / gravity / nonlinear_forces / regressor: eq. (1), (11), (30)

Parameter vector p (n_params = 11 n), joint/link i = 1..n in chain order:

    p[10 (i-1) : 10 i] = (m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz) of
        link i in its joint frame: Pinocchio's dynamic parameters (`Inertia.
        toDynamicParameters`), the inertia about the joint frame ORIGIN (not the centre of
        mass); a locked joint's links are included in its parent link;
    p[10 n + i - 1] = viscous friction of joint i (D = diag(p[10 n:11 n]));
    then, where declared ("drives" below): the armatures (n) and the Coulomb frictions (n).

p_nominal is read from the URDF (and `friction`). The regressor is the Slotine-Li one of
eq. (30): Y(q, qd, v, a) p = H(q) a + C(q, qd) v + D qd + g(q), C in Christoffel form.
These are not base parameters: some columns are zero or dependent (e.g. the first link's
m and m c); the identity holds for every p.
"""

from __future__ import annotations

import contextlib
import math
import numbers
import os
import sys
import tempfile
import threading
from collections import namedtuple
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit

from ..borrow import borrowed
from ..errors import ConfigError
from ..kinds import implement, register
from . import interface as rb
from . import urdf_kernels as uk
from .base import REGISTRY, RobotModel
from .erd import files as erd_files

ERD = "example-robot-data/"
# v_s of the model's Coulomb friction f tanh(qd / v_s), rad/s ("Drives" below)
COULOMB_SPEED = 0.05
# robots of example-robot-data by name (the files its own loaders read)
ERD_ROBOTS = {
    "panda": "panda_description/urdf/panda.urdf",
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
}


def _pinocchio():
    try:
        import pinocchio
    except ImportError:
        raise ConfigError("robot.kind", "urdf", "needs the optional package pin (Pinocchio): "
                                                "pip install 'sensorless[urdf]'") from None
    return pinocchio


def erd_robots_dir() -> str:
    """The robots/ directory of the installed example-robot-data package."""
    from importlib import metadata
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise ConfigError("robot.urdf", "example-robot-data/...",
                          "needs the optional package example-robot-data: "
                          "pip install 'sensorless[urdf]'") from None
    return str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))


def resolve_urdf(name: str) -> str:
    """The file a `urdf` setting names (see the module docstring), or a ConfigError."""
    if not isinstance(name, str) or not name:
        raise ConfigError("robot.urdf", name, "allowed: a path to a .urdf file or "
                                              f"'{ERD}NAME' ({', '.join(ERD_ROBOTS)})")
    if name.startswith(ERD):
        rest = name[len(ERD):]
        robots = erd_robots_dir()
        path = os.path.join(robots, ERD_ROBOTS.get(rest, rest))
        inside = os.path.realpath(robots) + os.sep
        if not os.path.realpath(path).startswith(inside):
            raise ConfigError("robot.urdf", name, "a path that leaves example-robot-data's "
                                                  f"robots/ directory; allowed: "
                                                  f"{', '.join(ERD + r for r in ERD_ROBOTS)}"
                                                  f" or {ERD}<path below its robots/ directory>")
        if not os.path.isfile(path):
            raise ConfigError("robot.urdf", name, f"not a robot of example-robot-data; "
                                                  f"allowed: {', '.join(ERD + r for r in ERD_ROBOTS)}"
                                                  f" or {ERD}<path below its robots/ directory>")
        return path
    if not os.path.isfile(name):
        raise ConfigError("robot.urdf", name, "no such file; allowed: a path to a .urdf file "
                                              f"or '{ERD}NAME' ({', '.join(ERD_ROBOTS)})")
    return name


def _float(field, value, what="a finite number"):
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real) \
            or not math.isfinite(float(value)):
        raise ConfigError(field, value, f"allowed: {what}")
    return float(value)


def _names(field, value):
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") \
            or not all(isinstance(v, str) for v in value):
        raise ConfigError(field, value, "allowed: a list of joint names")
    return tuple(value)


@register("robot", "urdf")
@dataclass(frozen=True)
class UrdfRobotConfig:
    """A serial arm read from a URDF file by Pinocchio (extra `urdf`): the URDF tutorial and
    robots/urdf.py's docstring. The file is read when the arm is built; a field it
    contradicts is refused then, in one line naming the field.
    """

    urdf: str
    tool_frame: str
    tool_offset: tuple = (0.0, 0.0, 0.0)
    joints: tuple | None = None
    locked: tuple = ()
    friction: tuple | None = None
    tool_rotation_deg: tuple = (0.0, 0.0, 0.0)
    # the drives (robots.urdf: "Drives"): None = as the file says
    armature: float | tuple | None = None
    damping: float | tuple | None = None
    coulomb: float | tuple | None = None
    coulomb_speed: float = COULOMB_SPEED

    def __post_init__(self):
        set_ = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        if not isinstance(self.urdf, str) or not self.urdf:
            raise ConfigError("robot.urdf", self.urdf, "allowed: a path to a .urdf file or "
                                                       f"'{ERD}NAME' ({', '.join(ERD_ROBOTS)})")
        if not isinstance(self.tool_frame, str) or not self.tool_frame:
            raise ConfigError("robot.tool_frame", self.tool_frame, "allowed: a frame name")
        off = self.tool_offset
        if isinstance(off, (str, bytes)) or not hasattr(off, "__len__") or len(off) != 3:
            raise ConfigError("robot.tool_offset", off, "allowed: 3 numbers (m)")
        set_("tool_offset", tuple(_float(f"robot.tool_offset[{i}]", v) for i, v in enumerate(off)))
        set_("tool_rotation_deg", check_tool_rotation(self.tool_rotation_deg))
        if self.joints is not None:
            set_("joints", _names("robot.joints", self.joints))
        locked = self.locked
        if isinstance(locked, dict):
            locked = tuple(locked.items())
        if isinstance(locked, (str, bytes)) or not hasattr(locked, "__len__") or not all(
                hasattr(e, "__len__") and len(e) == 2 and isinstance(e[0], str) for e in locked):
            raise ConfigError("robot.locked", locked,
                              "allowed: a table { joint_name = value (rad or m) }")
        set_("locked", tuple((k, _float(f"robot.locked.{k}", v)) for k, v in locked))
        if self.friction is not None:
            fr = self.friction
            if isinstance(fr, (str, bytes)) or not hasattr(fr, "__len__"):
                raise ConfigError("robot.friction", fr, "allowed: a list of numbers >= 0, "
                                                        "one per actuated joint")
            vals = tuple(_float(f"robot.friction[{i}]", v, "a finite number >= 0")
                         for i, v in enumerate(fr))
            for i, v in enumerate(vals):
                if v < 0:
                    raise ConfigError(f"robot.friction[{i}]", v, "allowed: a number >= 0")
            set_("friction", vals)
        check_drive_settings(self)

    def build(self) -> "UrdfArm":
        """Read the URDF and build the arm the compiled kernels use.

        Returns
        -------
        UrdfArm
            The arm: ``H``, ``C``, ``g``, ``Y``, ``fk`` (tool point and rotation), ``jacobian``
            (6 x n, world axes), ``p_nominal``, ``joint_names`` and the reduced Pinocchio model
            ``pin_model``.

        Raises
        ------
        ConfigError
            The file, a frame or a joint name is refused (the allowed names are listed).
        """
        return UrdfArm(self)


# --- parsing -------------------------------------------------------------------------------

URDF_MAX_BYTES = 64 * 2 ** 20  # a URDF is text without meshes; larger is not one
_NOT_URDF = "allowed: a URDF file (XML with a <robot> root element)"
_PARSER_LOCK = threading.Lock()


@contextlib.contextmanager
def captured_fds():
    """Redirect file descriptors 1 and 2 to a temporary file for the duration (the C++
    parser, urdfdom via Pinocchio, writes its errors there, past sys.stdout); yields a
    list that holds the captured text afterwards. Other threads' output to those
    descriptors during the block is captured too (and dropped), hence the lock."""
    text = []
    with _PARSER_LOCK, tempfile.TemporaryFile() as sink:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (AttributeError, OSError, ValueError):
                pass
        saved = [os.dup(1), os.dup(2)]
        try:
            os.dup2(sink.fileno(), 1)
            os.dup2(sink.fileno(), 2)
            yield text
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            sink.seek(0)
            text.append(sink.read(1 << 16).decode("utf-8", "replace"))


def _parser_errors(output: str) -> list:
    """The messages of the parser's "Error:" lines (console_bridge's format: "Error:   msg"
    then "at line N in file.cpp"), in order."""
    return [line.split(":", 1)[1].strip() for line in output.splitlines()
            if line.startswith("Error:")]


def _finite_floats(text, count):
    try:
        values = [float(v) for v in str(text).split()]
    except ValueError:
        return None
    return values if len(values) == count and all(map(math.isfinite, values)) else None


def check_urdf_text(path: str, name: str) -> None:
    """Refuse, in one ConfigError naming robot.urdf, what the C++ parser would reject with
    several lines or accept and run to a divergence: an empty, binary or malformed file,
    XML that is not a <robot>, a link or joint defined twice, a non-finite origin or axis,
    and a link's inertial values that are non-finite, a negative mass or an inertia matrix
    that is not positive semi-definite (a mass of 0, as example-robot-data's dummy links
    have, is allowed; a chain that moves no mass is refused by `check_inertia_matrix`)."""
    import xml.etree.ElementTree as ET

    fail = lambda why: ConfigError("robot.urdf", name, why)  # noqa: E731
    try:
        with open(path, "rb") as f:
            data = f.read(URDF_MAX_BYTES + 1)
    except OSError as e:
        raise fail(f"cannot be read ({e.strerror})") from None
    if not data.strip():
        raise fail(f"an empty file; {_NOT_URDF}")
    if len(data) > URDF_MAX_BYTES:
        raise fail(f"larger than {URDF_MAX_BYTES >> 20} MiB; {_NOT_URDF}")
    if b"\0" in data:
        raise fail(f"a binary file, not XML; {_NOT_URDF}")
    try:
        root = ET.fromstring(data)
    except ET.ParseError as e:
        raise fail(f"malformed XML ({e}); {_NOT_URDF}") from None
    if root.tag != "robot":
        raise fail(f"XML whose root element is <{str(root.tag)[:40]}>, not <robot>; {_NOT_URDF}")
    for kind in ("link", "joint"):
        seen = set()
        for element in root.findall(kind):
            label = element.get("name")
            if label in seen:
                raise fail(f"{kind} {label!r} is defined twice; allowed: unique {kind} names")
            seen.add(label)
    for joint in root.findall("joint"):
        label = joint.get("name")
        for tag, attr in (("origin", "xyz"), ("origin", "rpy"), ("axis", "xyz")):
            element = joint.find(tag)
            if element is not None and element.get(attr) is not None \
                    and _finite_floats(element.get(attr), 3) is None:
                raise fail(f"joint {label!r} has <{tag} {attr}={element.get(attr)!r}>; "
                           "allowed: 3 finite numbers")
    for link in root.findall("link"):
        _check_inertial(link, fail)


def _check_inertial(link, fail):
    """One link's <inertial> (see check_urdf_text)."""
    inertial = link.find("inertial")
    if inertial is None:
        return
    label = link.get("name")
    origin = inertial.find("origin")
    for attr in ("xyz", "rpy"):
        if origin is not None and origin.get(attr) is not None \
                and _finite_floats(origin.get(attr), 3) is None:
            raise fail(f"link {label!r} has <inertial><origin {attr}={origin.get(attr)!r}>; "
                       "allowed: 3 finite numbers")
    mass = inertial.find("mass")
    value = None if mass is None else mass.get("value")
    m = _finite_floats(value, 1)
    if m is None or m[0] < 0:
        raise fail(f"link {label!r} has <mass value={value!r}>; allowed: a finite mass >= 0 kg")
    inertia = inertial.find("inertia")
    if inertia is None:
        return
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    values = {k: inertia.get(k, "0") for k in keys}
    numbers_ = {k: _finite_floats(v, 1) for k, v in values.items()}
    for k in keys:
        if numbers_[k] is None:
            raise fail(f"link {label!r} has <inertia {k}={values[k]!r}>; allowed: finite "
                       "numbers (kg m^2)")
    xx, xy, xz, yy, yz, zz = (numbers_[k][0] for k in keys)
    I = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    # a rotational inertia is positive semi-definite; round-off of a printed one is ~1e-12
    # of its largest moment
    if np.linalg.eigvalsh(I)[0] < -1e-9 * max(np.max(np.abs(I)), 1e-300):
        raise fail(f"link {label!r} has an inertia matrix with a negative principal moment "
                   f"(ixx={values['ixx']}, iyy={values['iyy']}, izz={values['izz']}, ...); "
                   "allowed: a positive semi-definite inertia (kg m^2)")


def read_urdf(pin, name: str):
    """The full Pinocchio model of the file `name` names: checked (`check_urdf_text`), then
    parsed with the C++ parser's output captured; any error it reports is refused in one
    line with its first message, even when it returns a model (it drops what it cannot
    parse, e.g. a link's inertia, and the run would diverge)."""
    path = resolve_urdf(name)
    check_urdf_text(path, name)
    failure = None
    with captured_fds() as output:
        try:
            full = pin.buildModelFromUrdf(path)
        except (RuntimeError, ValueError) as e:
            failure = str(e).splitlines()[0] if str(e) else type(e).__name__
    errors = _parser_errors(output[0])
    if errors or failure is not None:
        why = errors[0] if errors else failure
        raise ConfigError("robot.urdf", name, f"not a URDF Pinocchio can read ({why[:160]}); "
                                              f"{_NOT_URDF}")
    for j in range(1, full.njoints):
        M = full.jointPlacements[j]
        if not (np.all(np.isfinite(M.translation)) and np.all(np.isfinite(M.rotation))):
            raise ConfigError("robot.urdf", name, f"joint {full.names[j]!r} has a non-finite "
                                                  "origin; allowed: finite numbers")
    return full


def check_inertia_matrix(pin, model, name):
    """Refuse a chain whose joint-space inertia H is not positive definite at the neutral
    configuration (a joint that moves no mass or inertia: the dynamics H^-1 (...) would
    divide by zero)."""
    data = model.createData()
    H = np.array(pin.crba(model, data, pin.neutral(model)))
    H = np.triu(H) + np.triu(H, 1).T
    diag = np.diag(H)
    scale = max(float(np.max(np.abs(diag))), 1e-300)
    if not np.all(np.isfinite(H)):
        raise ConfigError("robot.urdf", name, "the arm's inertia matrix is not finite; "
                                              "allowed: finite inertial values")
    weakest = int(np.argmin(diag))
    # a joint moving a real link sees ~1e-6 of the largest inertia at least; below 1e-12
    # is round-off of nothing
    if diag[weakest] <= 1e-12 * scale or np.linalg.eigvalsh(H)[0] <= 1e-14 * scale:
        raise ConfigError("robot.urdf", name, f"joint {model.names[weakest + 1]!r} moves no "
                                              "mass or inertia (the inertia matrix is "
                                              "singular); allowed: links with a mass > 0 "
                                              "beyond every actuated joint")


_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
             "JointModelRUBX", "JointModelRUBY", "JointModelRUBZ",
             "JointModelRevoluteUnboundedUnaligned"}
_PRISMATIC = {"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}


def _joint_axis(pin, model, data, j):
    """(type, local axis) of joint j from its motion subspace (Pinocchio: [v; w])."""
    S = np.asarray(data.joints[j].S).reshape(6)
    kind = model.joints[j].shortname()
    if kind in _REVOLUTE and np.allclose(S[:3], 0.0):
        return uk.REVOLUTE, S[3:] / np.linalg.norm(S[3:])
    if kind in _PRISMATIC and np.allclose(S[3:], 0.0):
        return uk.PRISMATIC, S[:3] / np.linalg.norm(S[:3])
    raise ConfigError("robot.joints", model.names[j], f"joint type {kind} is not supported; "
                      "allowed: revolute, continuous or prismatic joints")


def load_model(config: UrdfRobotConfig, full=None):
    """(reduced Pinocchio model, tool frame id, actuated joint names) for the config;
    `full`: the file's Pinocchio model if read already (an MJCF, robots.mjcf)."""
    pin = _pinocchio()
    if full is None:
        full = read_urdf(pin, config.urdf)
    movable = [full.names[j] for j in range(1, full.njoints)]
    mimic = [full.names[j] for j in range(1, full.njoints) if full.joints[j].nv == 0]
    movable = [m for m in movable if m not in mimic]
    allowed = ", ".join(movable)
    locked = dict(config.locked)
    for name in locked:
        if name not in movable:
            raise ConfigError(f"robot.locked.{name}", locked[name],
                              f"not a movable joint of the URDF; allowed: {allowed}")
    joints = config.joints if config.joints is not None else tuple(
        m for m in movable if m not in locked)
    if not joints:
        raise ConfigError("robot.joints", list(joints), f"allowed: joint names among {allowed}")
    seen = set()
    for i, name in enumerate(joints):
        if name not in movable:
            raise ConfigError(f"robot.joints[{i}]", name,
                              f"not a movable joint of the URDF; allowed: {allowed}")
        if name in locked:
            raise ConfigError(f"robot.joints[{i}]", name, "is also in robot.locked; a joint "
                                                          "is either actuated or locked")
        if name in seen:
            raise ConfigError(f"robot.joints[{i}]", name, "listed twice")
        seen.add(name)
    if len(joints) > uk.N_MAX:
        raise ConfigError("robot.joints", f"{len(joints)} joints",
                          f"allowed: at most {uk.N_MAX} actuated joints")
    q_ref = pin.neutral(full)
    lock_ids = []
    for name in movable:
        if name in joints:
            continue
        j = full.getJointId(name)
        jm = full.joints[j]
        lo = full.lowerPositionLimit[jm.idx_q]
        hi = full.upperPositionLimit[jm.idx_q]
        if name in locked:
            value = locked[name]
            if jm.nq == 1 and np.isfinite(lo) and np.isfinite(hi) and lo < hi \
                    and not lo <= value <= hi:
                raise ConfigError(f"robot.locked.{name}", value,
                                  f"outside the joint's limits [{lo:g}, {hi:g}]")
        else:
            value = float(np.clip(0.0, lo, hi)) if jm.nq == 1 and lo <= hi else 0.0
        if jm.nq == 2:  # continuous: (cos, sin)
            q_ref[jm.idx_q], q_ref[jm.idx_q + 1] = math.cos(value), math.sin(value)
        elif jm.nq == 1:
            q_ref[jm.idx_q] = value
        else:
            raise ConfigError(f"robot.locked.{name}", value,
                              f"joint type {jm.shortname()} cannot be locked here")
        lock_ids.append(j)
    try:
        model = pin.buildReducedModel(full, lock_ids, q_ref) if lock_ids else full
    except ValueError as exc:  # Pinocchio looks a locked joint's frame up by name
        for j in lock_ids:
            name = full.names[j]
            if len(_frames_named(full, name)) > 1:
                raise ConfigError(f"robot.locked.{name}", locked.get(name, 0.0),
                                  f"Pinocchio cannot lock this joint: its name is shared by "
                                  f"{_frame_list(full, name)}; rename one of them in the "
                                  f"file") from None
        raise ConfigError("robot.locked", dict(locked), f"Pinocchio refused to lock the "
                          f"joints: {exc}") from None
    # a serial chain, in the order given
    names = [model.names[j] for j in range(1, model.njoints)]
    for j in range(1, model.njoints):
        if model.parents[j] != j - 1:
            raise ConfigError("robot.joints", model.names[j],
                              f"not a serial chain: its parent is {model.names[model.parents[j]]},"
                              f" not {model.names[j - 1]}; lock the joints of other branches")
    if list(joints) != names:
        raise ConfigError("robot.joints", list(joints),
                          f"list the actuated joints in chain order: {', '.join(names)}")
    check_inertia_matrix(pin, model, getattr(config, "urdf", None) or getattr(config, "mjcf", ""))
    if not model.existFrame(config.tool_frame):
        frames = [f.name for f in model.frames if f.name != "universe"]
        raise ConfigError("robot.tool_frame", config.tool_frame,
                          f"not a frame of the URDF; allowed: {', '.join(frames)}")
    tool = _tool_frame_id(model, config.tool_frame)
    if model.frames[tool].parentJoint == 0:
        raise ConfigError("robot.tool_frame", config.tool_frame,
                          "is fixed to the base (no actuated joint moves it)")
    return model, tool, tuple(names)


def _frames_named(model, name) -> list:
    return [i for i, f in enumerate(model.frames) if f.name == name]


def _frame_list(model, name) -> str:
    return " and ".join(f"the {str(model.frames[i].type).rsplit('.', 1)[-1]} frame on joint "
                        f"'{model.names[model.frames[i].parentJoint]}'"
                        for i in _frames_named(model, name))


def _tool_frame_id(model, name) -> int:
    """The id of the tool frame `name`. Several frames of one name (a link and the fixed
    joint it hangs from, as URDF exporters write them) are one frame if they sit on the same
    joint at the same placement (then the link's); otherwise the name is refused in one
    line that lists them (Pinocchio's lookup by name raises a ValueError)."""
    ids = _frames_named(model, name)
    if len(ids) == 1:
        return ids[0]
    first = model.frames[ids[0]]
    same = all(model.frames[i].parentJoint == first.parentJoint and np.allclose(
        model.frames[i].placement.homogeneous, first.placement.homogeneous, atol=1e-12)
        for i in ids)
    if same:
        bodies = [i for i in ids if str(model.frames[i].type).endswith("BODY")]
        return (bodies or ids)[0]
    raise ConfigError("robot.tool_frame", name,
                      f"ambiguous: {len(ids)} frames of the file have this name "
                      f"({_frame_list(model, name)}) at different places; name a frame "
                      f"whose name is unique")


def chain_constants(pin, model, tool, tool_offset) -> np.ndarray:
    """The kernels' constants (layout in `urdf_kernels`) from a reduced serial model."""
    n = model.njoints - 1
    c = np.zeros(uk.constants_size(n))
    c[uk.C_N] = n
    frame = model.frames[tool]
    c[uk.C_TOOL_JOINT] = frame.parentJoint - 1
    c[uk.C_GRAVITY:uk.C_GRAVITY + 3] = np.asarray(model.gravity.linear)
    R = np.asarray(frame.placement.rotation)
    c[uk.C_TOOL_R:uk.C_TOOL_R + 9] = R.reshape(9)
    c[uk.C_TOOL_T:uk.C_TOOL_T + 3] = np.asarray(frame.placement.translation) + R @ tool_offset
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    for j in range(1, n + 1):
        o = uk.C_JOINTS + uk.C_STRIDE * (j - 1)
        M = model.jointPlacements[j]
        c[o + uk.J_ROT:o + uk.J_ROT + 9] = np.asarray(M.rotation).reshape(9)
        c[o + uk.J_POS:o + uk.J_POS + 3] = np.asarray(M.translation)
        typ, axis = _joint_axis(pin, model, data, j)
        c[o + uk.J_AXIS:o + uk.J_AXIS + 3] = axis
        aligned = np.flatnonzero(np.abs(axis) == 1.0)
        if typ == uk.REVOLUTE and len(aligned) == 1:
            typ = (uk.REVOLUTE_X, uk.REVOLUTE_Y, uk.REVOLUTE_Z)[aligned[0]]
            axis = np.where(np.abs(axis) == 1.0, axis, 0.0)  # exactly +-e_k
        c[o + uk.J_AXIS:o + uk.J_AXIS + 3] = axis
        c[o + uk.J_TYPE] = typ
        c[o + uk.J_PLACE] = _placement_kind(np.asarray(M.rotation))
    return c


def _placement_kind(R) -> float:
    """urdf_kernels.PLACE_*: which entries of a joint placement's rotation are exactly 0
    and 1 (a rotation about one coordinate axis, or none), so that the forward pass skips
    the products that are exactly 0."""
    if np.array_equal(R, np.eye(3)):
        return uk.PLACE_IDENTITY
    for k, kind in enumerate((uk.PLACE_X, uk.PLACE_Y, uk.PLACE_Z)):
        off = [i for i in range(3) if i != k]
        if R[k, k] == 1.0 and not np.any(R[k, off]) and not np.any(R[off, k]):
            return kind
    return uk.PLACE_GENERAL


# --- the bundle and its per-thread kinematics slots ----------------------------------------

# joints: a tuple of n zeros, whose length numba knows when it types the loop, so that n is
# a compile-time constant of the compiled loop (`rb.n_joints`), as for the planar arm: the
# default plant's, H^-1 (tau - N)'s and eq. (25)'s views have constant shapes and LLVM
# unrolls their Cholesky factorisations and solves; the loop is compiled once per n.
UrdfBundle = namedtuple("UrdfBundle", "constants slots joints")

_threads_launched = False


def _launch_threads():
    """numba.get_thread_id() needs the threading layer loaded before a function using it is
    read from the cache (else that function crashes the process, numba 0.68)."""
    global _threads_launched
    if not _threads_launched:
        from numba.np.ufunc.parallel import _launch_threads as launch
        launch()
        _threads_launched = True


def new_slots() -> np.ndarray:
    """One kinematics slot per numba thread (prange), NaN = holds no configuration."""
    return np.full((numba.config.NUMBA_NUM_THREADS, uk.SLOT), np.nan)


@implement(rb.n_joints, UrdfBundle)
def _n_joints(robot, q):
    return len(robot.joints)  # a constant


@implement(rb.at, UrdfBundle)
def _at(robot, q):
    kin = robot.slots[numba.get_thread_id()]
    uk.forward_kinematics_if_new(robot.constants, kin, q)
    return borrowed(kin)  # the slot lives as long as the bundle


@implement(rb.task_dim, UrdfBundle)
def _task_dim(robot, q):
    return 6


@implement(rb.pose_size, UrdfBundle)
def _pose_size(robot, q):
    return 12


@implement(rb.inertia, UrdfBundle)
def _inertia(robot, kin, q, p, H):
    uk.inertia(robot.constants, kin, q, p, H)


@implement(rb.gravity, UrdfBundle)
def _gravity(robot, kin, q, p, g):
    uk.gravity(robot.constants, kin, q, p, g)


@implement(rb.nonlinear_forces, UrdfBundle)
def _nonlinear_forces(robot, kin, q, qd, p, N):
    uk.nonlinear_forces(robot.constants, kin, q, qd, p, N)


@implement(rb.coriolis, UrdfBundle)
def _coriolis(robot, kin, q, qd, p, C):
    uk.coriolis(robot.constants, kin, q, qd, p, C)


@implement(rb.regressor, UrdfBundle)
def _regressor(robot, kin, q, qd, v, a, Y):
    uk.regressor(robot.constants, kin, q, qd, v, a, Y)


@implement(rb.regressor_products, UrdfBundle)
def _regressor_products(robot, kin, q, qd, v, a, p, s, Y, tau, grad):
    uk.regressor_products(robot.constants, kin, q, qd, v, a, p, s, tau, grad)


@implement(rb.contact_terms, UrdfBundle)
def _contact_terms(robot, kin, q, qd, p, x, H, N, J, jdqd):
    uk.contact_terms(robot.constants, kin, q, qd, p, x, H, N, J, jdqd)


@implement(rb.tool_pose, UrdfBundle)
def _tool_pose(robot, kin, q, x):
    uk.tool_pose(robot.constants, kin, q, x)


@implement(rb.jacobian, UrdfBundle)
def _jacobian(robot, kin, q, J):
    uk.jacobian(robot.constants, kin, q, J)


@implement(rb.jacobian_dot, UrdfBundle)
def _jacobian_dot(robot, kin, q, qd, Jd):
    uk.jacobian_dot(robot.constants, kin, q, qd, Jd)


@implement(rb.jacobian_dot_qd, UrdfBundle)
def _jacobian_dot_qd(robot, kin, q, qd, a):
    uk.jacobian_dot_qd(robot.constants, kin, q, qd, a)


# Python entry points: one compiled function per kernel, for every UrdfArm (one bundle type)
@njit(cache=True)
def _call_inertia(robot, q, p, out):
    rb.inertia(robot, rb.at(robot, q), q, p, out)


@njit(cache=True)
def _call_gravity(robot, q, p, out):
    rb.gravity(robot, rb.at(robot, q), q, p, out)


@njit(cache=True)
def _call_nonlinear_forces(robot, q, qd, p, out):
    rb.nonlinear_forces(robot, rb.at(robot, q), q, qd, p, out)


@njit(cache=True)
def _call_coriolis(robot, q, qd, p, out):
    rb.coriolis(robot, rb.at(robot, q), q, qd, p, out)


@njit(cache=True)
def _call_regressor(robot, q, qd, v, a, out):
    rb.regressor(robot, rb.at(robot, q), q, qd, v, a, out)


@njit(cache=True)
def _call_free_acceleration(robot, q, qd, tau, p, work, out):
    rb.free_acceleration(robot, rb.at(robot, q), q, qd, tau, p, work, out)


@njit(cache=True)
def _call_tool_pose(robot, q, out):
    rb.tool_pose(robot, rb.at(robot, q), q, out)


@njit(cache=True)
def _call_jacobian(robot, q, out):
    rb.jacobian(robot, rb.at(robot, q), q, out)


@njit(cache=True)
def _call_jacobian_dot(robot, q, qd, out):
    rb.jacobian_dot(robot, rb.at(robot, q), q, qd, out)


@njit(cache=True)
def _call_jacobian_dot_qd(robot, q, qd, out):
    rb.jacobian_dot_qd(robot, rb.at(robot, q), q, qd, out)


@njit(cache=True)
def joint_origins(c, qs, out):
    """The points of the arm's drawing for each row of qs (samples, n): the world origin
    (the root link, where the chain is fixed), the origin of every joint frame (Pinocchio's
    oMi.translation, i = 1..n) and the tool point, into out (samples, n + 2, 3), m, world
    axes. One forward-kinematics pass (urdf_kernels.forward_kinematics) per sample."""
    n = int(c[uk.C_N])
    kin = np.full(uk.SLOT, np.nan)
    for k in range(qs.shape[0]):
        uk.forward_kinematics(c, qs[k], kin)
        for a in range(3):
            out[k, 0, a] = 0.0
            for j in range(n):
                out[k, j + 1, a] = kin[uk.K_JOINTS + uk.K_STRIDE * j + uk.K_O + a]
            out[k, n + 1, a] = kin[uk.K_TOOL_P + a]


class UrdfArm(RobotModel):
    """A serial arm from a URDF (module docstring): its compiled kernels for interactive
    use, its bundle for the loop, and the reduced Pinocchio model (`pin_model`, oracle)."""

    name = "urdf"
    task_dim = 6
    pose_size = 12
    spatial = True

    def __init__(self, config: UrdfRobotConfig, full=None):
        pin = _pinocchio()
        model, tool, names = load_model(config, full)
        tool = rotated_tool_frame(pin, model, tool, getattr(config, "tool_rotation_deg",
                                                            (0.0, 0.0, 0.0)))
        self.config = config
        self.pin_model = model
        self.tool_frame_id = tool
        self.joint_names = names
        n = len(names)
        self.n = n
        if config.friction is not None and len(config.friction) != n:
            raise ConfigError("robot.friction", list(config.friction),
                              f"allowed: a list of {n} numbers >= 0, one per actuated joint "
                              f"({', '.join(names)})")
        self.constants = chain_constants(pin, model, tool, np.asarray(config.tool_offset))
        drives = drive_parameters(config, model, names)
        set_drive_constants(self.constants, n, drives)
        p = np.empty(11 * n)
        for j in range(1, n + 1):
            p[10 * (j - 1):10 * j] = model.inertias[j].toDynamicParameters()
        p[10 * n:] = drives.viscous
        self.p_nominal = np.concatenate([p] + [x for x in (drives.armature, drives.coulomb)
                                               if x is not None])
        self.n_params = len(self.p_nominal)
        self.drives = drives
        self._nq_pin = model.nq
        cont = [j for j in range(1, n + 1) if model.joints[j].nq == 2]
        self.q_min, self.q_max = self._angle_limits(model, n)
        self._continuous = cont
        self.continuous = continuous_mask(model, n, self.q_min, self.q_max)
        self.g0 = float(np.linalg.norm(model.gravity.linear))
        _launch_threads()
        self._bundle = UrdfBundle(self.constants, new_slots(), (0.0,) * n)

    @staticmethod
    def _angle_limits(model, n):
        lo, hi = np.empty(n), np.empty(n)
        for j in range(1, n + 1):
            jm = model.joints[j]
            if jm.nq == 2:  # continuous joint: no limits (its angle compared modulo a turn)
                lo[j - 1], hi[j - 1] = -math.inf, math.inf
            else:
                lo[j - 1] = model.lowerPositionLimit[jm.idx_q]
                hi[j - 1] = model.upperPositionLimit[jm.idx_q]
        return lo, hi

    def bundle(self) -> UrdfBundle:
        """What the compiled kernels read (see `robots.interface`)."""
        return self._bundle

    def pin_q(self, q):
        """Pinocchio's configuration vector for joint angles q (continuous joints as
        (cos, sin))."""
        q = np.asarray(q, float)
        if not self._continuous:
            return q.copy()
        out = np.empty(self._nq_pin)
        for j in range(1, self.n + 1):
            jm = self.pin_model.joints[j]
            if jm.nq == 2:
                out[jm.idx_q], out[jm.idx_q + 1] = math.cos(q[j - 1]), math.sin(q[j - 1])
            else:
                out[jm.idx_q] = q[j - 1]
        return out

    def friction(self, p):
        """D = diag(p[10 n:11 n]), N m s/rad (N s/m for a prismatic joint)."""
        return np.diag(np.asarray(p, float)[10 * self.n:11 * self.n])

    def drive_values(self, p=None):
        """(viscous, armature, Coulomb) per joint in p (zeros where not declared)."""
        p = self._p(p)
        n = self.n
        out = [p[10 * n:11 * n].copy(), np.zeros(n), np.zeros(n)]
        o = 11 * n
        for k, declared in ((1, self.drives.armature), (2, self.drives.coulomb)):
            if declared is not None:
                out[k] = p[o:o + n].copy()
                o += n
        return tuple(out)

    def drive_slices(self):
        """{"armature": slice, "coulomb": slice} of the declared drive columns of p."""
        out, o = {}, 11 * self.n
        for name in ("armature", "coulomb"):
            if getattr(self.drives, name) is not None:
                out[name] = slice(o, o + self.n)
                o += self.n
        return out

    def torque_limits(self):
        """Per joint torque limits from the file (URDF <limit effort>, MJCF actuator force
        range), N m; inf where it gives none."""
        return self.drives.effort.copy()

    def _a(self, x):
        return np.ascontiguousarray(x, dtype=float)

    def H(self, q, p=None):
        out = np.empty((self.n, self.n))
        _call_inertia(self._bundle, self._a(q), self._a(self._p(p)), out)
        return out

    def g(self, q, p=None):
        out = np.empty(self.n)
        _call_gravity(self._bundle, self._a(q), self._a(self._p(p)), out)
        return out

    def N(self, q, qd, p=None):
        out = np.empty(self.n)
        _call_nonlinear_forces(self._bundle, self._a(q), self._a(qd), self._a(self._p(p)), out)
        return out

    def C(self, q, qd, p=None):
        out = np.empty((self.n, self.n))
        _call_coriolis(self._bundle, self._a(q), self._a(qd), self._a(self._p(p)), out)
        return out

    def Y(self, q, qd, qd_r, qdd_r):
        out = np.empty((self.n, self.n_params))
        _call_regressor(self._bundle, self._a(q), self._a(qd), self._a(qd_r), self._a(qdd_r),
                        out)
        return out

    def free_acceleration(self, q, qd, tau, p=None):
        """qdd = H^-1 (tau - N(q, qd)) (no contact)."""
        out = np.empty(self.n)
        work = np.empty(rb.work_size(self.n))
        _call_free_acceleration(self._bundle, self._a(q), self._a(qd), self._a(tau),
                                self._a(self._p(p)), work, out)
        return out

    def tool_pose(self, q):
        """(12,): tool point (m), then R row-major."""
        out = np.empty(12)
        _call_tool_pose(self._bundle, self._a(q), out)
        return out

    def fk(self, q):
        """(p (3,), R (3, 3)) of the tool."""
        x = self.tool_pose(q)
        return x[:3], x[3:].reshape(3, 3)

    def jacobian(self, q):
        out = np.empty((6, self.n))
        _call_jacobian(self._bundle, self._a(q), out)
        return out

    def jacobian_dot(self, q, qd):
        out = np.empty((6, self.n))
        _call_jacobian_dot(self._bundle, self._a(q), self._a(qd), out)
        return out

    def jacobian_dot_qd(self, q, qd):
        out = np.empty(6)
        _call_jacobian_dot_qd(self._bundle, self._a(q), self._a(qd), out)
        return out

    def joint_points(self, q):
        """The chain for drawing: the base origin, every joint frame's origin, the tool
        point; (n + 2, 3) for q (n,), (samples, n + 2, 3) for q (samples, n); m, world."""
        q = np.asarray(q, float)
        qs = np.ascontiguousarray(q.reshape(-1, self.n))
        out = np.empty((qs.shape[0], self.n + 2, 3))
        joint_origins(self.constants, qs, out)
        return out.reshape(q.shape[:-1] + (self.n + 2, 3))

    def _inverse_kinematics(self, x, y, phi, elbow):
        raise ConfigError("robot", "urdf", "planar (x, y, phi) inverse kinematics does not "
                                           "apply to a spatial arm")


REGISTRY["urdf"] = UrdfArm  # named in the scenario reference; built from a [robot] table only


# --- drives ---------------------------------------------------------------------------------
# What a geared joint has besides its links: reflected rotor inertia (armature a, H +
# diag(a)), viscous damping (D qd) and Coulomb friction. In the model the Coulomb torque is
# f tanh(qd / v_s): smooth (the controller evaluates it on the observer's qd_hat, whose noise
# a sign(qd) would turn into torque chatter at every zero crossing), odd, bounded by f and
# linear in f (one regressor column per joint); within |qd| > 2 v_s it is within 4 % of
# f sign(qd). The plant keeps its stiffer stick-slip model (plant.joint_coulomb's tanh over
# plant.joint_friction_speed; MuJoCo's frictionloss).
#
# Sources, first given wins: [robot] armature / damping (or the older name friction) /
# coulomb (one number for every joint, or one per actuated joint); the file's values
# (URDF <dynamics damping friction>, MJCF joint damping / frictionloss / armature, as
# Pinocchio reads them). Columns of p: viscous always (as before); armature and Coulomb
# only where declared: set in [robot] (0 included: a column that adaptation or
# identification can learn from 0) or nonzero in the file, so that an arm whose file
# declares none has the parameters it always had.

Drives = namedtuple("Drives", "viscous armature coulomb speed effort")


def _per_joint_value(field, value, allowed):
    if isinstance(value, (list, tuple, np.ndarray)):
        if isinstance(value, (str, bytes)) or not len(value):
            raise ConfigError(field, value, allowed)
        out = tuple(_float(f"{field}[{i}]", v, "a finite number >= 0") for i, v in enumerate(value))
    else:
        out = _float(field, value, allowed)
    for v in (out if isinstance(out, tuple) else (out,)):
        if v < 0:
            raise ConfigError(field, value, allowed)
    return out


def check_tool_rotation(value) -> tuple:
    """robot.tool_rotation_deg as 3 floats in [-360, 360] deg, or a ConfigError naming it."""
    field = "robot.tool_rotation_deg"
    allowed = "allowed: 3 numbers (deg, each in [-360, 360]): turns about the tool frame's x, y', z''"
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 3:
        raise ConfigError(field, value, allowed)
    out = tuple(_float(f"{field}[{i}]", v, "a finite number of degrees") for i, v in enumerate(value))
    for i, v in enumerate(out):
        if not -360.0 <= v <= 360.0:
            raise ConfigError(f"{field}[{i}]", v, allowed)
    return out


def tool_rotation(degrees) -> np.ndarray:
    """R_tool = R_x(r_x) R_y(r_y) R_z(r_z) of robot.tool_rotation_deg (turns about the frame's
    own axes, in that order)."""
    out = np.eye(3)
    for axis, angle in enumerate(degrees):
        c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
        i, j = (axis + 1) % 3, (axis + 2) % 3
        turn = np.eye(3)
        turn[i, i], turn[i, j], turn[j, i], turn[j, j] = c, -s, s, c
        out = out @ turn
    return out


def rotated_tool_frame(pin, model, tool, degrees) -> int:
    """The id of the tool frame turned by robot.tool_rotation_deg: a frame added to `model`
    on the tool frame's joint at its placement times R_tool (so that Pinocchio's frame
    placement, the oracle, is the tool frame the kernels use); `tool` itself if no turn."""
    if not any(degrees):
        return tool
    frame = model.frames[tool]
    placement = frame.placement * pin.SE3(tool_rotation(degrees), np.zeros(3))
    name = f"{frame.name}+tool_rotation"
    return model.addFrame(pin.Frame(name, frame.parentJoint, tool, placement,
                                    pin.FrameType.OP_FRAME))


def check_drive_settings(config):
    """The [robot] drive settings of a URDF or MJCF arm: numbers >= 0, one or per joint."""
    set_ = lambda name, value: object.__setattr__(config, name, value)  # noqa: E731
    for name, unit in (("armature", "kg m^2"), ("damping", "N m s/rad"), ("coulomb", "N m")):
        value = getattr(config, name)
        if value is not None:
            set_(name, _per_joint_value(f"robot.{name}", value,
                                        f"allowed: a number >= 0 ({unit}) for every joint, or "
                                        "a list of them, one per actuated joint"))
    if config.damping is not None and getattr(config, "friction", None) is not None:
        raise ConfigError("robot.friction", list(config.friction),
                          "robot.damping is also given: set the viscous friction once "
                          "(damping; friction is its older name)")
    speed = _float("robot.coulomb_speed", config.coulomb_speed, "a number > 0 (rad/s)")
    if not speed > 0:
        raise ConfigError("robot.coulomb_speed", config.coulomb_speed, "allowed: a number > 0 "
                                                                       "(rad/s)")
    set_("coulomb_speed", speed)


def _joints_values(field, value, n, names):
    if isinstance(value, tuple):
        if len(value) != n:
            raise ConfigError(field, list(value), f"allowed: one number for every joint or "
                                                  f"{n}, one per actuated joint "
                                                  f"({', '.join(names)})")
        return np.asarray(value, float)
    return np.full(n, float(value))


def drive_parameters(config, model, names) -> Drives:
    """The arm's drives (see "drives" above) from the config and the reduced Pinocchio
    model (whose damping, friction, armature and effortLimit Pinocchio read from the file);
    armature / coulomb None where not declared."""
    n = len(names)
    viscous = config.damping if config.damping is not None else getattr(config, "friction", None)
    if viscous is not None:
        field = "robot.damping" if config.damping is not None else "robot.friction"
        viscous = _joints_values(field, viscous, n, names)
    else:
        viscous = np.asarray(model.damping, float)[:n].copy()
    out = {}
    for name, file_values in (("armature", model.armature), ("coulomb", model.friction)):
        value = getattr(config, name)
        if value is not None:
            out[name] = _joints_values(f"robot.{name}", value, n, names)
        else:
            from_file = np.asarray(file_values, float)[:n].copy()
            out[name] = from_file if np.any(from_file != 0.0) else None
    effort = np.asarray(model.effortLimit, float)[:n].copy()
    effort[~(effort > 0)] = np.inf  # 0 or NaN: the file gives no limit
    return Drives(viscous, out["armature"], out["coulomb"], float(config.coulomb_speed), effort)


def continuous_mask(model, n, q_min, q_max) -> np.ndarray:
    """(n,) bool: the continuous joints, revolute without limits (URDF "continuous",
    Pinocchio's unbounded revolute with (cos, sin); an MJCF hinge without a range)."""
    out = np.zeros(n, bool)
    for j in range(1, n + 1):
        revolute = model.joints[j].shortname() in _REVOLUTE
        out[j - 1] = revolute and not (np.isfinite(q_min[j - 1]) and np.isfinite(q_max[j - 1]))
    return out


def set_drive_constants(constants, n, drives):
    """The drive block of the kernels' constants (urdf_kernels.D_*)."""
    d = uk.drives_offset(n)
    constants[d + uk.D_ARMATURE] = 1.0 if drives.armature is not None else 0.0
    constants[d + uk.D_COULOMB] = 1.0 if drives.coulomb is not None else 0.0
    constants[d + uk.D_SPEED] = drives.speed


# the serial arms of example-robot-data by name (robots.erd: `sensorless robots`)
ERD_ROBOTS.update({name: path for name, path in erd_files().items() if name not in ERD_ROBOTS})
