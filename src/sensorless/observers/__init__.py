"""State observers: estimate joint velocity and contact force from sampled joint angles.

An observer kind is one module: its bundle (a namedtuple class of the arrays its kernels
read, see `kinds`), a Python `build(config, robot, control_period, q0) -> bundle`, and
its implementations of the generic kernels below, registered for its bundle. The loop
calls the generic kernels; numba picks the kind's implementation from the bundle's type
when it compiles the loop for that combination (no kind codes, no branches).

Interface of every observer (what the loop passes; no plant truth):
    estimate(observer, robot, surface, kin, y, p_model, qd_hat, z_hat) -> lam_hat
        the estimates at t_k from the state, the sample y_k and the observer's model
        parameters p_model; z_hat is the lumped disturbance (H^-1 J_phi^T lam for GPI).
        `estimate` does not write the state.
    advance(observer, robot, kin, y, tau, p_model, control_period)
        one control period with the commanded torque tau held.
    read_truth(observer, robot, surface, q, qd, tau_applied, p, plant_params)
        called by the loop at every t_k before `estimate`; a no-op for every observer
        but the oracle ("ideal sensors"), which is wired to the plant's truth here and
        labelled so everywhere.
kin = robots.interface.at(robot, y): what the robot computes once per sample (the A465's
sines and cosines); the observer and the controller share it.

Kinds: "gpi" (the paper's, eqs. 15-17, order = observer.order), "momentum" (dirty-derivative
velocity + De Luca-Mattone momentum observer of the external torque), "high-gain" (velocity
by a model-based high-gain observer, force from its residual), "oracle" (ideal sensors).
"""

import dataclasses
import inspect
import importlib
import pkgutil
from dataclasses import dataclass, field

from .. import validate
from ..identification import IdentificationConfig
from ..kinds import CONFIGS, KindConfig, generic, implement

MODELS = ("true", "nominal", "adaptive", "identified")


@dataclass(frozen=True)
class ObserverConfig(KindConfig):
    """The velocity/force estimator: `kind` picks the registered kind's config class
    (`ObserverConfig(kind="momentum", cutoff=150.0)` is a MomentumConfig).

    `model` is the parameter vector the model-based observers use: "true" (follows the
    plant, reproduces Fig. 4), "nominal", "adaptive" (the controller's p_hat), or
    "identified" (the believed model plus the online identification of its error and
    joint friction, `[observer.identification]`, module `observers.identified`; only for
    kinds with DISTURBANCE_TORQUE, whose z_hat is H^-1 times their disturbance torque).
    """

    SECTION = "observer"
    DEFAULT_KIND = "gpi"
    LABEL = "observer"
    READS_TRUTH = False
    DISTURBANCE_TORQUE = False  # z_hat = H_m^-1 (disturbance torque): "identified" allowed
    CONSTRAINTS = 1  # the most constraints (m) its kernels are written for

    kind: str = "gpi"
    model: str = "true"
    identification: IdentificationConfig = field(default_factory=IdentificationConfig)

    def __post_init__(self):
        validate.string(self, "kind")
        validate.string(self, "model", choices=MODELS)
        if self.model == "identified":
            from .identified import refuse
            refuse(self)

    def settings(self) -> dict:
        """The settings of this kind, kind first and model last (for records)."""
        names = [f for f in self.__dataclass_fields__
                 if f not in ("kind", "model", "identification")]
        extra = ({"identification": dataclasses.asdict(self.identification)}
                 if self.model == "identified" else {})
        return {"kind": self.kind, **{name: getattr(self, name) for name in names},
                "model": self.model, **extra}

    def bundle(self, robot, control_period, q0, p_model, constraints=1):
        """`build`, wrapped with the identification for model "identified" (p_model: the
        believed model it starts from); `constraints` (m) is passed to a kind's build if
        it takes it (a kind whose state holds one value per constraint)."""
        takes = "constraints" in inspect.signature(self.build).parameters
        inner = self.build(robot, control_period, q0,
                           **({"constraints": constraints} if takes else {}))
        if self.model != "identified":
            return inner
        from .identified import wrap
        return wrap(self.identification, inner, robot, control_period, p_model,
                    getattr(self, "force_recovery", "eq25"), constraints=constraints)

    def design_label(self) -> str:
        return f"{self.kind} observer"

    def build(self, robot, control_period, q0):  # pragma: no cover - interface
        raise NotImplementedError


def recovery_field(default: str = "eq25"):
    """The `force_recovery` field (a kind whose own recovery is not eq. 25 redeclares it)."""
    return field(default=default, metadata={
        "unit": "—", "range": "`eq25` (J_φx J⁻ᵀ H ẑ), `least-squares` (J_φ w / ‖J_φ‖²) or "
                              "`h-weighted` (J_φ H⁻¹ w / J_φ H⁻¹ J_φᵀ); docs/comparison-method.md"})


@dataclass(frozen=True)
class DisturbanceObserverConfig(ObserverConfig):
    """An observer that reconstructs a lumped disturbance and turns it into lam_hat by the
    recovery `force_recovery` (`sensorless.force_recovery`: "eq25", "least-squares",
    "h-weighted"). Its `build` puts `self.recovery_bundle(robot)` in its bundle and its
    `estimate` calls `force_recovery.from_acceleration` / `from_torque` with it; the kernel
    is picked by the bundle's type when the loop is compiled."""

    force_recovery: str = recovery_field()

    def __post_init__(self):
        super().__post_init__()
        from ..force_recovery import RECOVERIES
        validate.string(self, "force_recovery", choices=tuple(RECOVERIES))

    def recovery_bundle(self, robot):
        """The recovery's bundle for the robot model `robot` (its n and task sizes)."""
        from .. import force_recovery
        from ..robots.interface import task_sizes
        return force_recovery.build(self.force_recovery, robot.n, *task_sizes(robot))


@generic
def estimate(observer, robot, surface, kin, y, p_model, qd_hat, z_hat):
    """Write qd_hat and z_hat and return lam_hat."""


@generic
def advance(observer, robot, kin, y, tau, p_model, control_period):
    """Advance the observer over one control period with the held torque tau."""


@generic
def read_truth(observer, robot, surface, q, qd, tau_applied, p, plant_params):
    """Hand the plant's truth to an observer that stands for ideal sensors."""


@implement(read_truth)
def _no_truth(observer, robot, surface, q, qd, tau_applied, p, plant_params):
    return None


@generic
def injected_disturbance(observer, y, z_hat, control_period, out):
    """The observer's best estimate of the disturbance acceleration at t_k, into `out` (the
    data of the online identification, `observers.identified`): by default its z_hat; the
    GPI observer's is what eq. (16) applies over the period, taken back to t_k
    (docs/identification.md §3.1)."""


@implement(injected_disturbance)
def _z_hat_itself(observer, y, z_hat, control_period, out):
    for j in range(z_hat.shape[0]):
        out[j] = z_hat[j]


@generic
def disturbance_lag(observer, z_hat, control_period, out):
    """c such that z_hat + dc/dt is the disturbance at t_k without the observer's lag, into
    `out`, from the observer's smooth states only (the low-noise data (I-2b) of the online
    identification, which differentiates c in its own low-pass filter): by default 0 (z_hat
    taken as it is); the GPI observer's is (lam_k / lam_0) zk_hat - (T / 2) z1_hat
    (docs/identification.md §3.1)."""


@implement(disturbance_lag)
def _no_lag(observer, z_hat, control_period, out):
    for j in range(z_hat.shape[0]):
        out[j] = 0.0


# Every module of this package is a kind that registers itself on import: adding one is
# adding its file (see docs/extending.md).
_FIRST = ("gpi", "momentum", "high_gain", "oracle")  # the order of the registry (CLI choices, compare)
for _name in sorted((m.name for m in pkgutil.iter_modules(__path__)),
                    key=lambda name: (_FIRST.index(name) if name in _FIRST else len(_FIRST), name)):
    importlib.import_module(f"{__name__}.{_name}")
from . import gpi, oracle  # noqa: E402  (imported above; named here for their exports)

ORACLE_LABEL = oracle.LABEL
REGISTRY = CONFIGS["observer"]  # name -> config class (its LABEL, READS_TRUTH, build)

GPIDesign = gpi.GPIDesign

__all__ = ["MODELS", "ORACLE_LABEL", "REGISTRY", "ObserverConfig", "DisturbanceObserverConfig",
           "GPIDesign", "estimate",
           "advance", "read_truth", "injected_disturbance", "disturbance_lag"]
