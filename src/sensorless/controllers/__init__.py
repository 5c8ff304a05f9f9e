"""Controllers: joint torque from sampled angles, observer estimates and references.

A controller kind is one module: its bundle (a namedtuple class of the arrays its kernel
reads, see `kinds`), a Python `build(config, robot, p_hat0) -> bundle`, and its
implementation of the generic kernel `control` for its bundle. Kinds that are the same
kernel with different parameters share a bundle (style §7: variants are composition).

Interface of every controller (no plant truth):
    control(controller, robot, surface, kin, y, qd_hat, lam_hat, z_hat, q_des, qd_des,
            qdd_des, lam_des, control_period, tau)
        write the commanded torque tau at t_k and advance the controller's own state over
        [t_k, t_k+1). Every controller keeps p_hat in state[0:n_params] (the `adaptive`
        observer model reads it there; `adapts` says whether it moves), so that the log's
        p_hat is meaningful for every kind. kin = robots.interface.at(robot, y), shared
        with the observer.
"""

import importlib
import pkgutil
from dataclasses import dataclass

from .. import validate
from ..kinds import CONFIGS, KindConfig, generic


@dataclass(frozen=True)
class ControllerConfig(KindConfig):
    """The controller: `kind` picks the registered kind's config class
    (`ControllerConfig(kind="pd-pi")` is a PDPIConfig). p_hat(0) is the robot's nominal
    (or model_error-perturbed) vector. ADAPTS: whether p_hat moves."""

    SECTION = "controller"
    DEFAULT_KIND = "adaptive-hybrid"
    LABEL = "controller"
    ADAPTS = False
    CONSTRAINTS = 1  # the most constraints (m) its kernel is written for (own class only)
    # True: the kind plans its own task (a start off the surface, phases) and runs only on
    # scenarios written for it; the comparison's rows and the conformance runs on the
    # paper's task (`task_free`) leave it out
    OWN_TASK = False

    kind: str = "adaptive-hybrid"

    def __post_init__(self):
        validate.string(self, "kind")

    def build(self, robot, p_hat0):  # pragma: no cover - interface
        raise NotImplementedError


@generic
def control(controller, robot, surface, kin, y, qd_hat, lam_hat, z_hat, q_des, qd_des,
            qdd_des, lam_des, control_period, tau):
    """Write the commanded torque into tau and advance the controller's state."""


# Every module of this package is a kind that registers itself on import: adding one is
# adding its file (see docs/extending.md).
_FIRST = ("adaptive_hybrid", "fixed_parameter", "pd_pi", "sliding_mode", "gpi_rejection")  # the order of the registry (CLI choices, compare)
for _name in sorted((m.name for m in pkgutil.iter_modules(__path__)),
                    key=lambda name: (_FIRST.index(name) if name in _FIRST else len(_FIRST), name)):
    importlib.import_module(f"{__name__}.{_name}")
from . import adaptive_hybrid  # noqa: E402  (imported above; named here for its exports)

PAPER = "adaptive-hybrid"  # the paper's controller (eqs. 28-32)
REGISTRY = CONFIGS["controller"]  # name -> config class (its LABEL, ADAPTS, build)


def task_free() -> list:
    """The registered controller kinds that run any scenario's task (not OWN_TASK): those the
    comparison and the conformance tests run on the paper's task."""
    return [kind for kind, cls in REGISTRY.items() if not cls.OWN_TASK]

AdaptiveHybridGains = adaptive_hybrid.AdaptiveHybridGains

__all__ = ["PAPER", "REGISTRY", "ControllerConfig", "AdaptiveHybridGains", "control",
           "task_free"]
