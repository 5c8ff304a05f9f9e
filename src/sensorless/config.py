"""A scenario as frozen dataclasses: what `simulate` runs (spec §5-§8 defaults).

Scenario files (TOML, see `sensorless.scenarios`) map section by section onto these
classes; every field not given keeps the default written here, once.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .actuation import ActuationConfig
from .controllers.adaptive_hybrid import AdaptiveHybridGains
from .sensing import SensingConfig
from .trajectories import PaperForceProfile, QuinticMove


@dataclass(frozen=True)
class SurfaceConfig:
    """The paper's inclined line, eq. (45): inclination in degrees, offset sigma in m."""

    kind: str = "inclined-line"
    angle_deg: float = 68.0
    offset: float = 0.35


@dataclass(frozen=True)
class TrajectoryConfig(QuinticMove):
    """The 0.4 m quintic move along the surface (spec §5) and the IK branch."""

    elbow: str = "up"


@dataclass(frozen=True)
class ForceConfig(PaperForceProfile):
    """lam_des of eq. (47), N."""

    kind: str = "paper-eq47"


@dataclass(frozen=True)
class ParameterChange:
    """The plant's parameter change of Fig. 4: at `time` (s; negative = never) the plant's
    p1, p3, ..., p15 are multiplied by `odd_factor` and p2, p4, ..., p14 by `even_factor`."""

    time: float = -1.0
    odd_factor: float = 1.05
    even_factor: float = 0.95


@dataclass(frozen=True)
class ContactConfig:
    """Contact model (see `plant`): "rigid" (the paper's bilateral constraint) or
    "compliant" (unilateral spring-damper: stiffness N/m, damping N s/m). Tangential
    surface friction for both: Coulomb coefficient, viscous N s/m, and the sliding speed
    (m/s) over which the Coulomb force is smoothed (tanh). Defaults: rigid, frictionless."""

    model: str = "rigid"
    stiffness: float = 1.0e5
    damping: float = 500.0
    friction_coefficient: float = 0.0
    viscous_friction: float = 0.0
    friction_velocity: float = 1.0e-3


@dataclass(frozen=True)
class MujocoConfig:
    """The plant in MuJoCo (`plant.engine = "mujoco"`, module `mujoco_plant`): MuJoCo steps
    per control period, its integrator, the soft contact of the tool (a sphere of
    `tool_radius` m) with the surface (solref = (time constant s, damping ratio), solimp =
    (d0, d_width, width m, midpoint, power), MuJoCo's meaning). The surface friction is
    plant.contact.friction_coefficient. Defaults: a stiff contact (2 ms, critically
    damped, impedance 0.99) that MuJoCo's 0.25 ms step resolves."""

    substeps: int = 4
    integrator: str = "RK4"
    solref: tuple = (0.002, 1.0)
    solimp: tuple = (0.9, 0.95, 0.001, 0.5, 2.0)
    tool_radius: float = 0.005


@dataclass(frozen=True)
class PlantConfig:
    """The plant (spec §6): RK4 substeps per control period, Baumgarte rate (1/s), the
    contact model, joint Coulomb friction the controller does not model (N m per joint,
    smoothed over joint_friction_speed rad/s), and the bounds beyond which a run is
    declared diverged."""

    substeps: int = 1
    baumgarte: float = 50.0
    parameter_change: ParameterChange = field(default_factory=ParameterChange)
    contact: ContactConfig = field(default_factory=ContactConfig)
    joint_coulomb: tuple = (0.0, 0.0, 0.0)
    joint_friction_speed: float = 0.01
    max_joint_speed: float = 50.0  # rad/s; the A465's joints reach a few rad/s
    max_force: float = 1.0e5  # N
    # "builtin": the compiled RK4 plant above; "mujoco": MuJoCo steps the arm and its
    # contact (`mujoco` below; needs the optional package, pip install sensorless[mujoco])
    engine: str = "builtin"
    mujoco: MujocoConfig = field(default_factory=MujocoConfig)


@dataclass(frozen=True)
class ModelErrorConfig:
    """Model mismatch: the controller's p_hat(0), and the model of an observer whose
    `model` is "nominal" or "adaptive", is the nominal vector with each p_i scaled by
    (1 + relative u_i), u_i uniform in [-1, 1] (seeded). The plant keeps the nominal (true)
    parameters; an observer with model "true" follows the plant regardless. 0 = off."""

    relative: float = 0.0
    seed: int = 0


@dataclass(frozen=True)
class ObserverConfig:
    """The velocity/force estimator; `kind` is a name of observers.REGISTRY or "oracle".

    "gpi" (spec §7): order k, poles all at -omega0 (rad/s) unless `poles` or explicit
    `gains` (lam_0 .. lam_{k+1}) are given. "momentum": dirty-derivative velocity with
    `cutoff` (rad/s) and a generalised-momentum observer of the external torque with gain
    `momentum_gain` (1/s). "high-gain": poles of s^2 + (a1/eps) s + a2/eps^2 with
    `epsilon` = eps (s) and `high_gain_coefficients` = (a1, a2). "oracle": ideal sensors
    (the plant's true velocity and force). `model` is the parameter vector the model-based
    observers use: "true" (follows the plant, reproduces Fig. 4), "nominal", or "adaptive"
    (the controller's p_hat). Settings of other kinds are ignored.
    """

    kind: str = "gpi"
    order: int = 2
    omega0: float = 50.0
    poles: tuple | None = None
    gains: tuple | None = None
    model: str = "true"
    # "momentum": a 200 rad/s cutoff keeps the filter lag (about qdd / cutoff) near 1e-3
    # rad/s on the paper's move; momentum_gain * T = 0.1, the rule of thumb of spec §7 for
    # a forward-Euler observer (the residual lags tau_ext by 1/momentum_gain = 10 ms).
    cutoff: float = 200.0
    momentum_gain: float = 100.0
    # "high-gain": a double pole at -1/eps = -500 rad/s, eps = 2 T (forward Euler needs
    # eps > T / 2 for a = (2, 1)); its velocity bias in contact, (a1 eps / a2) z1, grows with eps.
    epsilon: float = 0.002
    high_gain_coefficients: tuple = (2.0, 1.0)

    _SETTINGS = {"gpi": ("order", "omega0", "poles", "gains"), "momentum": ("cutoff", "momentum_gain"),
                 "high-gain": ("epsilon", "high_gain_coefficients"), "oracle": ()}

    def settings(self) -> dict:
        """The settings that matter for this kind, plus kind and model (for records)."""
        names = ("kind", *self._SETTINGS.get(self.kind, ()), "model")
        return {name: getattr(self, name) for name in names}

    def design_label(self) -> str:
        """A one-line description of the estimator, e.g. 'GPI observer k = 2, ω₀ = 50 rad/s'."""
        if self.kind == "gpi":
            if self.gains is not None:
                placement = "gains " + ", ".join(f"{g:g}" for g in self.gains)
            elif self.poles is not None:
                placement = "poles " + ", ".join(f"{p:g}" for p in self.poles)
            else:
                placement = f"ω₀ = {self.omega0:g} rad/s"
            return f"GPI observer k = {self.order}, {placement}"
        if self.kind == "momentum":
            return (f"momentum observer, K_o = {self.momentum_gain:g} 1/s, "
                    f"velocity cutoff {self.cutoff:g} rad/s")
        if self.kind == "high-gain":
            return f"high-gain observer, ε = {self.epsilon:g} s"
        if self.kind == "oracle":
            return "oracle (ideal sensors)"
        return f"{self.kind} observer"


@dataclass(frozen=True)
class ControllerConfig(AdaptiveHybridGains):
    """The controller; `kind` is a name of controllers.REGISTRY. p_hat(0) is the robot's
    nominal (or model_error-perturbed) vector.

    K_d, L, eta, mu, Gamma_inv: the adaptive hybrid controller (spec §8); "fixed-parameter"
    uses them with Gamma_inv = 0, "sliding-mode" adds `switching_gain` (N m per joint) times
    sat(s / `boundary_layer`) (boundary layer in rad/s, the unit of s), "gpi-rejection" adds
    the cancellation of the observer's non-contact disturbance estimate, "pd-pi" uses K_d and
    L as the PD gains (K_d (edot + L e)), mu as the force integral gain (1/s) and
    `force_kp` (dimensionless) as the proportional force gain. Settings of other kinds are
    ignored.
    """

    kind: str = "adaptive-hybrid"
    # "pd-pi": the proportional force loop closes through the observer's lag; with GPI k=2
    # at 50 rad/s it diverges from force_kp ~ 4 on paper-fig2-3, so 0.5 leaves a margin of 8.
    force_kp: float = 0.5
    # "sliding-mode": K_s of the order of the torque the +/-5 % change of Fig. 4 causes
    # (about 1.2 N m of gravity on joint 1); inside the layer the term is a damping K_s/Phi
    # = 2 K_d, and K_s T / (Phi H_jj) << 1 keeps the 1 ms discretisation stable.
    switching_gain: tuple = (2.0, 1.0, 0.2)
    boundary_layer: float = 0.05


@dataclass(frozen=True)
class Scenario:
    """Everything one closed-loop run needs. Times in s."""

    name: str = "custom"
    description: str = ""
    robot: str = "crs-a465"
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
