"""A scenario as frozen dataclasses: what `simulate` runs (spec §5-§8 defaults).

Scenario files (TOML, see `sensorless.scenarios`) map section by section onto these
classes; every field not given keeps the default written here, once. Each class checks its
own fields in `__post_init__` (`validate`), so the library and the file loader refuse the
same values with the same one-line ConfigError; checks that need physics or several
sections (the control period against the observer's poles, the plant step against the
contact stiffness, the path against the workspace) are made by `simulate.prepare`.
The observer, controller, surface, trajectory and force sections have kinds: their classes
live with their kernels or evaluation (`observers.gpi.GPIConfig`, `forces.paper_eq47`,
...), and `ObserverConfig(kind=...)` picks one.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from . import validate
from .actuation import ActuationConfig
from .brakes import BrakesConfig
from .controllers import ControllerConfig
from .errors import ConfigError, scalar_or_per_joint
from .forces import ForceConfig
from .moves import TrajectoryConfig
from .observers import ObserverConfig
from .sensing import SensingConfig
from .surfaces import SurfaceConfig
from .faults import FaultsConfig
from .supervisor import SupervisorConfig
from . import surfaces_spatial  # noqa: F401  (registers the 3-D surface kinds)
from . import surfaces_groove  # noqa: F401  (registers the groove, m = 2, and its task)
from . import tasks_wipe  # noqa: F401  (registers the plane-wipe task)

CONTACT_MODELS = ("rigid", "compliant")
MAX_NAME_CHARS = 100
NAME_PATTERN = re.compile(r"[A-Za-z0-9._-]+")
MAX_SAMPLES = 2_000_000  # control periods per run (the logs take ~300 bytes per period)
# Bounds on numbers with no physical limit of their own, far beyond any arm but small
# enough that squares, products and step counts stay finite.
MIN_TIME = 1e-9  # s: a control period, a rise time or a period of the force profile
MIN_SPEED = 1e-9  # m/s or rad/s: smoothing speeds of the friction models (divided by)
MAX_LENGTH = 100.0  # m: surface offset, path start and length (the A465 reaches ~0.7 m)
MAX_TORQUE = 1e6  # N m: joint friction
MAX_FORCE = 1e6  # N: the values of the force profile
ENGINES = ("builtin", "mujoco")


@dataclass(frozen=True)
class ParameterChange:
    """The plant's parameter change of Fig. 4: at `time` (s, or "never") the plant's
    p1, p3, ..., p15 are multiplied by `odd_factor` and p2, p4, ..., p14 by `even_factor`."""

    SECTION = "plant.parameter_change"

    time: float | str = "never"
    odd_factor: float = 1.05
    even_factor: float = 0.95

    def __post_init__(self):
        validate.never_or_time(self, "time")
        if self.happens and self.time > 1e9:
            raise ConfigError("plant.parameter_change.time", self.time,
                              'allowed: "never" or a time from 0 to 1e9 s')
        for name in ("odd_factor", "even_factor"):
            validate.number(self, name, minimum=1e-3, maximum=1e3,
                            allowed="allowed: from 0.001 to 1000 (a factor)")

    @property
    def happens(self) -> bool:
        return self.time != "never"

    @property
    def time_s(self) -> float:
        """The change time in s; inf for "never"."""
        return math.inf if self.time == "never" else float(self.time)


@dataclass(frozen=True)
class ContactConfig:
    """Contact model (see `plant`): "rigid" (the paper's bilateral constraint) or
    "compliant" (unilateral spring-damper: stiffness N/m, damping N s/m). Tangential
    surface friction for both: Coulomb coefficient, viscous N s/m, and the sliding speed
    (m/s) over which the Coulomb force is smoothed (tanh). Defaults: rigid, frictionless.
    start_gap (m, compliant only): the tool starts at rest this far off the surface along
    its normal (lam = 0); 0 starts it in contact at the desired force."""

    SECTION = "plant.contact"

    model: str = "rigid"
    stiffness: float = 1.0e5
    damping: float = 500.0
    friction_coefficient: float = 0.0
    viscous_friction: float = 0.0
    friction_velocity: float = 1.0e-3
    start_gap: float = 0.0

    def __post_init__(self):
        validate.string(self, "model", choices=CONTACT_MODELS)
        validate.number(self, "start_gap", minimum=0.0, maximum=1.0,
                        allowed="allowed: from 0 to 1 m")
        validate.positive(self, "stiffness", allowed="allowed: a positive stiffness in N/m")
        validate.nonnegative(self, "damping", "friction_coefficient", "viscous_friction")
        validate.number(self, "friction_velocity", minimum=MIN_SPEED, maximum=1e3,
                        allowed=f"allowed: from {MIN_SPEED:g} to 1000 m/s")


@dataclass(frozen=True)
class MujocoConfig:
    """The plant in MuJoCo (`plant.engine = "mujoco"`, module `mujoco_plant`): MuJoCo steps
    per control period, its integrator, the soft contact of the tool (a sphere of
    `tool_radius` m) with the surface (solref = (time constant s, damping ratio), solimp =
    (d0, d_width, width m, midpoint, power), MuJoCo's meaning). The surface friction is
    plant.contact.friction_coefficient. A tool inside a sphere is a tendon limit with the
    same solref/solimp. Defaults: a stiff contact (2 ms, critically damped, impedance 0.9
    rising to 0.95 over 1 mm of penetration) that MuJoCo's 0.25 ms step resolves."""

    SECTION = "plant.mujoco"

    substeps: int = 4
    integrator: str = "RK4"
    solref: tuple = (0.002, 1.0)
    solimp: tuple = (0.9, 0.95, 0.001, 0.5, 2.0)
    tool_radius: float = 0.005

    def __post_init__(self):  # types here; MuJoCo's own ranges in mujoco_plant
        validate.integer(self, "substeps", minimum=1, maximum=10000)
        validate.string(self, "integrator")
        validate.numbers_list(self, "solref")
        validate.numbers_list(self, "solimp")
        validate.positive(self, "tool_radius")


@dataclass(frozen=True)
class UnmodelledConfig:
    """What the plant's drives have and the controller's and observer's model does not:
    per joint (one number for every joint, or one per joint) armature a (reflected rotor
    inertia, kg m^2, added to H's diagonal: H + diag(a)), viscous damping d (N m s/rad,
    the torque -d qd) and Coulomb friction f_c (N m, added to plant.joint_coulomb: the
    plant's stiff tanh(qd / joint_friction_speed) friction). For plant.engine = "mujoco"
    they are the MJCF joints' armature, damping (added to the model's) and frictionloss
    (MuJoCo's dry-friction constraint). Defaults: none."""

    SECTION = "plant.unmodelled"

    armature: float | tuple = 0.0
    damping: float | tuple = 0.0
    coulomb: float | tuple = 0.0

    def __post_init__(self):
        for name, unit in (("armature", "kg m^2"), ("damping", "N m s/rad"),
                           ("coulomb", "N m")):
            validate.number_or_numbers(
                self, name, minimum=0.0,
                allowed=f"allowed: a finite number >= 0 ({unit}) for every joint, or a list "
                        "of them, one per joint")
            value = getattr(self, name)
            if any(v > MAX_TORQUE for v in (value if isinstance(value, tuple) else (value,))):
                raise ConfigError(f"{self.SECTION}.{name}", value,
                                  f"allowed: at most {MAX_TORQUE:g} ({unit})")

    @property
    def any(self) -> bool:
        """Whether the plant has any unmodelled drive effect."""
        return any(any(v) if isinstance(v, tuple) else v != 0.0
                   for v in (self.armature, self.damping, self.coulomb))

    def per_joint(self, n: int) -> tuple:
        """(armature, damping, coulomb), each n floats, for an n-joint arm (ConfigError if a
        list has another length)."""
        return tuple(scalar_or_per_joint(f"{self.SECTION}.{name}", getattr(self, name), n, unit)
                     for name, unit in (("armature", "kg m^2"), ("damping", "N m s/rad"),
                                        ("coulomb", "N m")))


@dataclass(frozen=True)
class PlantConfig:
    """The plant (spec §6): RK4 substeps per control period, Baumgarte rate (1/s), the
    contact model, joint Coulomb friction the controller does not model (N m per joint,
    smoothed over joint_friction_speed rad/s), the drive effects the model lacks
    (`unmodelled`), the holding brakes (`brakes`), and the bounds beyond which a run is
    declared diverged."""

    SECTION = "plant"

    substeps: int = 1
    baumgarte: float = 50.0
    parameter_change: ParameterChange = field(default_factory=ParameterChange)
    contact: ContactConfig = field(default_factory=ContactConfig)
    joint_coulomb: tuple = (0.0, 0.0, 0.0)  # zeros of any length: none on every joint
    joint_friction_speed: float = 0.01
    max_joint_speed: float = 50.0  # rad/s; the A465's joints reach a few rad/s
    max_force: float = 1.0e5  # N
    # "builtin": the compiled RK4 plant above; "mujoco": MuJoCo steps the arm and its
    # contact (`mujoco` below; needs the optional package, pip install sensorless[mujoco])
    engine: str = "builtin"
    mujoco: MujocoConfig = field(default_factory=MujocoConfig)
    unmodelled: UnmodelledConfig = field(default_factory=UnmodelledConfig)
    # the holding brakes, engaged only on the safety supervisor's command (`brakes`)
    brakes: BrakesConfig = field(default_factory=BrakesConfig)

    def __post_init__(self):
        validate.integer(self, "substeps", minimum=1, maximum=10000,
                         allowed="allowed: a whole number from 1 to 10000 of plant steps per "
                                 "control period (the control period must be a whole multiple "
                                 "of the plant step)")
        validate.positive(self, "baumgarte", allowed="allowed: a positive rate in 1/s")
        validate.positive(self, "max_joint_speed", "max_force")
        validate.number(self, "joint_friction_speed", minimum=MIN_SPEED, maximum=1e3,
                        allowed=f"allowed: from {MIN_SPEED:g} to 1000 rad/s")
        validate.numbers_list(self, "joint_coulomb", minimum=0.0,
                              allowed="allowed: finite numbers >= 0 (N m), one per joint")
        validate.string(self, "engine", choices=ENGINES)
        for name, cls in (("parameter_change", ParameterChange), ("contact", ContactConfig),
                          ("mujoco", MujocoConfig), ("unmodelled", UnmodelledConfig),
                          ("brakes", BrakesConfig)):
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(f"plant.{name}", getattr(self, name), "expected a table of settings")


@dataclass(frozen=True)
class ModelErrorConfig:
    """Model mismatch: the controller's p_hat(0), and the model of an observer whose
    `model` is "nominal" or "adaptive", is the nominal vector with each p_i scaled by
    (1 + relative u_i), u_i uniform in [-1, 1] (seeded). The plant keeps the nominal (true)
    parameters; an observer with model "true" follows the plant regardless. 0 = off."""

    SECTION = "model_error"

    relative: float = 0.0
    seed: int = 0

    def __post_init__(self):
        validate.number(self, "relative", minimum=0.0,
                        allowed="allowed: a number from 0 to below 1")
        if not self.relative < 1.0:
            raise ConfigError("model_error.relative", self.relative,
                              "allowed: a number from 0 to below 1")
        validate.integer(self, "seed", minimum=0, maximum=2**63 - 1,
                         allowed="allowed: an integer >= 0")


@dataclass(frozen=True)
class Scenario:
    """Everything one closed-loop run needs. Times in s."""

    name: str = "custom"
    description: str = ""
    robot: object = "crs-a465"  # a robot name, or a robot config (e.g. PlanarArmConfig)
    duration: float = 10.0
    control_period: float = 1.0e-3
    surface: SurfaceConfig = field(default_factory=SurfaceConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    force: ForceConfig = field(default_factory=ForceConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    sensing: SensingConfig = field(default_factory=SensingConfig)
    actuation: ActuationConfig = field(default_factory=ActuationConfig)
    model_error: ModelErrorConfig = field(default_factory=ModelErrorConfig)
    observer: ObserverConfig = field(default_factory=ObserverConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    # the safety supervisor and the faults injected to test it (modules supervisor, faults)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    faults: FaultsConfig = field(default_factory=FaultsConfig)
    # a spatial robot's task ([task], tasks_spatial.TaskConfig); planar ones use trajectory
    task: object = None

    def __post_init__(self):
        validate.string(self, "name")
        validate.string(self, "description")
        # the name is printed and is the default output folder (out/NAME): a safe plain name
        name = self.name
        if (name in (".", "..") or len(name) > MAX_NAME_CHARS
                or not NAME_PATTERN.fullmatch(name)):
            raise ConfigError("name", name, f"allowed: 1 to {MAX_NAME_CHARS} letters, digits and "
                                            "'-', '_', '.' (not '.' or '..')")
        if not (isinstance(self.robot, str) or hasattr(self.robot, "build")):
            raise ConfigError("robot", self.robot, "expected a robot name or a robot config")
        validate.positive(self, "duration", "control_period",
                          allowed="allowed: a positive number of seconds")
        validate.number(self, "control_period", minimum=MIN_TIME, maximum=1.0,
                        allowed=f"allowed: from {MIN_TIME:g} to 1 s")
        if self.control_period > self.duration:
            raise ConfigError("duration", self.duration,
                              f"allowed: at least one control period ({self.control_period:g} s)")
        periods = self.duration / self.control_period
        if not periods <= MAX_SAMPLES:  # also an overflow to inf
            raise ConfigError("duration", self.duration,
                              f"allowed: at most {MAX_SAMPLES:.0e} control periods of "
                              f"{self.control_period:g} s in one run; this is {periods:.3g}")
        if abs(periods - round(periods)) > 1e-6:
            raise ConfigError("duration", self.duration,
                              f"allowed: a whole number of control periods ({self.control_period:g} s); "
                              f"this is {periods:.6g}")
        for name, cls in (("surface", SurfaceConfig), ("trajectory", TrajectoryConfig),
                          ("force", ForceConfig), ("plant", PlantConfig),
                          ("sensing", SensingConfig), ("actuation", ActuationConfig),
                          ("model_error", ModelErrorConfig), ("observer", ObserverConfig),
                          ("controller", ControllerConfig), ("supervisor", SupervisorConfig),
                          ("faults", FaultsConfig)):
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(name, getattr(self, name), "expected a table of settings")
        from .tasks_spatial import TaskConfig
        if self.task is not None and not isinstance(self.task, TaskConfig):
            raise ConfigError("task", self.task, "expected a [task] table with a kind")
