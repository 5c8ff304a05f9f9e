"""A scenario as frozen dataclasses: what `simulate` runs (spec §5-§8 defaults).

Scenario files (TOML, see `sensorless.scenarios`) map section by section onto these
classes; every field not given keeps the default written here, once. Each class checks its
own fields in `__post_init__` (`validate`), so the library and the file loader refuse the
same values with the same one-line ConfigError; checks that need physics or several
sections (the control period against the observer's poles, the plant step against the
contact stiffness, the path against the workspace) are made by `simulate.prepare`.
The observer and controller sections have kinds: their classes live with their kernels
(`observers.gpi.GPIConfig`, ...), and `ObserverConfig(kind=...)` picks one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from . import validate
from .actuation import ActuationConfig
from .controllers import ControllerConfig
from .errors import ConfigError
from .observers import ObserverConfig
from .sensing import SensingConfig
from .surfaces import SurfaceConfig
from .trajectories import PaperForceProfile, QuinticMove

CONTACT_MODELS = ("rigid", "compliant")
MAX_SAMPLES = 2_000_000  # control periods per run (the logs take ~300 bytes per period)


@dataclass(frozen=True)
class TrajectoryConfig(QuinticMove):
    """The 0.4 m quintic move along the surface (spec §5) and the IK branch."""

    SECTION = "trajectory"

    elbow: str = "up"

    def __post_init__(self):
        super().__post_init__()
        validate.string(self, "elbow", choices=("up", "down"))


@dataclass(frozen=True)
class ForceConfig(PaperForceProfile):
    """lam_des of eq. (47), N."""

    SECTION = "force"

    kind: str = "paper-eq47"

    def __post_init__(self):
        super().__post_init__()
        validate.string(self, "kind", choices=("paper-eq47",))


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
            validate.positive(self, name)

    @property
    def happens(self) -> bool:
        return self.time != "never"


@dataclass(frozen=True)
class ContactConfig:
    """Contact model (see `plant`): "rigid" (the paper's bilateral constraint) or
    "compliant" (unilateral spring-damper: stiffness N/m, damping N s/m). Tangential
    surface friction for both: Coulomb coefficient, viscous N s/m, and the sliding speed
    (m/s) over which the Coulomb force is smoothed (tanh). Defaults: rigid, frictionless."""

    SECTION = "plant.contact"

    model: str = "rigid"
    stiffness: float = 1.0e5
    damping: float = 500.0
    friction_coefficient: float = 0.0
    viscous_friction: float = 0.0
    friction_velocity: float = 1.0e-3

    def __post_init__(self):
        validate.string(self, "model", choices=CONTACT_MODELS)
        validate.positive(self, "stiffness", allowed="allowed: a positive stiffness in N/m")
        validate.nonnegative(self, "damping", "friction_coefficient", "viscous_friction")
        validate.positive(self, "friction_velocity")


@dataclass(frozen=True)
class PlantConfig:
    """The plant (spec §6): RK4 substeps per control period, Baumgarte rate (1/s), the
    contact model, joint Coulomb friction the controller does not model (N m per joint,
    smoothed over joint_friction_speed rad/s), and the bounds beyond which a run is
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

    def __post_init__(self):
        validate.integer(self, "substeps", minimum=1, maximum=10000,
                         allowed="allowed: a whole number from 1 to 10000 of plant steps per "
                                 "control period (the control period must be a whole multiple "
                                 "of the plant step)")
        validate.positive(self, "baumgarte", allowed="allowed: a positive rate in 1/s")
        validate.positive(self, "max_joint_speed", "max_force", "joint_friction_speed")
        validate.numbers_list(self, "joint_coulomb", minimum=0.0,
                              allowed="allowed: finite numbers >= 0 (N m), one per joint")
        for name, cls in (("parameter_change", ParameterChange), ("contact", ContactConfig)):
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

    def __post_init__(self):
        validate.string(self, "name")
        validate.string(self, "description")
        # the name is the default output folder (out/NAME): it must be one plain folder name
        name = self.name
        if name.strip() in ("", ".", "..") or any(c in name for c in "/\\\0"):
            raise ConfigError("name", name, "allowed: a folder name (not empty, '.' or '..'; "
                                            "no '/', '\\' or NUL)")
        if not (isinstance(self.robot, str) or hasattr(self.robot, "build")):
            raise ConfigError("robot", self.robot, "expected a robot name or a robot config")
        validate.positive(self, "duration", "control_period",
                          allowed="allowed: a positive number of seconds")
        if self.control_period > self.duration:
            raise ConfigError("control_period", self.control_period,
                              f"allowed: at most the duration ({self.duration:g} s)")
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
                          ("controller", ControllerConfig)):
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(name, getattr(self, name), "expected a table of settings")
