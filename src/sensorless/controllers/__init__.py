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

from dataclasses import dataclass
from typing import Callable

from ..kinds import generic


@generic
def control(controller, robot, surface, kin, y, qd_hat, lam_hat, z_hat, q_des, qd_des,
            qdd_des, lam_des, control_period, tau):
    """Write the commanded torque into tau and advance the controller's state."""


from . import adaptive_hybrid, fixed_parameter, gpi_rejection, pd_pi, sliding_mode  # noqa: E402

PAPER = "adaptive-hybrid"  # the paper's controller (eqs. 28-32)


@dataclass(frozen=True)
class ControllerKind:
    build: Callable
    label: str
    adapts: bool


REGISTRY = {
    "adaptive-hybrid": ControllerKind(adaptive_hybrid.build,
                                      "adaptive hybrid position/force (eqs. 28-32)", True),
    "fixed-parameter": ControllerKind(fixed_parameter.build,
                                      "the paper's law without adaptation (Gamma^-1 = 0)", False),
    "pd-pi": ControllerKind(pd_pi.build,
                            "orthogonalised PD position / PI force + gravity compensation", False),
    "sliding-mode": ControllerKind(sliding_mode.build,
                                   "the paper's law + boundary-layer sliding term", True),
    "gpi-rejection": ControllerKind(gpi_rejection.build,
                                    "fixed-parameter paper law + cancellation of z_hat's "
                                    "non-contact part", False),
}

AdaptiveHybridGains = adaptive_hybrid.AdaptiveHybridGains

__all__ = ["PAPER", "REGISTRY", "ControllerKind", "AdaptiveHybridGains", "control"]
