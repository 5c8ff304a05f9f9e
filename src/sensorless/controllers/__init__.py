"""Controllers: joint torque from sampled angles, observer estimates and references.

A controller kind is a module with a numba kernel and a Python
`build(config, robot, p_hat0) -> (params, state)`, registered in REGISTRY under its
scenario name with the integer code the compiled loop dispatches on. Kinds that are the
same kernel with different parameters share a code (style §7: variants are composition).

Interface of every controller (no plant truth):
    control(params, state, y, y_trig, qd_hat, lam_hat, z_hat, q_des, qd_des, qdd_des,
            lam_des, surface, control_period, work, tau)
        write the commanded torque tau at t_k and advance the controller's own state over
        [t_k, t_k+1). Adaptive controllers keep p_hat in state[0:n_params] (the `adaptive`
        observer model reads it there) and set `adapts`; the others keep their fixed
        p_hat there too, so that the log's p_hat is meaningful for every kind.
        y_trig = robots.crs_a465.link_trig(y), shared with the observer (see `observers`).
"""

from dataclasses import dataclass
from typing import Callable

from numba import njit

from . import adaptive_hybrid, fixed_parameter, gpi_rejection, pd_pi, sliding_mode

ADAPTIVE_HYBRID = 0  # also "fixed-parameter": the same kernel with Gamma_inv = 0
PD_PI = 1
SLIDING_MODE = 2
GPI_REJECTION = 3
WORK_SIZE = 256

PAPER = "adaptive-hybrid"  # the paper's controller (eqs. 28-32)


@dataclass(frozen=True)
class ControllerKind:
    code: int
    build: Callable
    label: str
    adapts: bool


REGISTRY = {
    "adaptive-hybrid": ControllerKind(ADAPTIVE_HYBRID, adaptive_hybrid.build,
                                      "adaptive hybrid position/force (eqs. 28-32)", True),
    "fixed-parameter": ControllerKind(ADAPTIVE_HYBRID, fixed_parameter.build,
                                      "the paper's law without adaptation (Gamma^-1 = 0)", False),
    "pd-pi": ControllerKind(PD_PI, pd_pi.build,
                            "orthogonalised PD position / PI force + gravity compensation", False),
    "sliding-mode": ControllerKind(SLIDING_MODE, sliding_mode.build,
                                   "the paper's law + boundary-layer sliding term", True),
    "gpi-rejection": ControllerKind(GPI_REJECTION, gpi_rejection.build,
                                    "fixed-parameter paper law + cancellation of z_hat's "
                                    "non-contact part", False),
}


@njit(cache=True)
def control(kind, params, state, y, y_trig, qd_hat, lam_hat, z_hat, q_des, qd_des, qdd_des,
            lam_des, surface, control_period, work, tau):
    """Write the commanded torque of controller `kind` into tau and advance its state."""
    if kind == ADAPTIVE_HYBRID:
        adaptive_hybrid.adaptive_hybrid_control(params, state, y, y_trig, qd_hat, lam_hat,
                                                q_des, qd_des, qdd_des, lam_des, surface,
                                                control_period, work, tau)
        return
    if kind == PD_PI:
        pd_pi.pd_pi_control(params, state, y, y_trig, qd_hat, lam_hat, q_des, qd_des, lam_des,
                            surface, control_period, work, tau)
        return
    if kind == SLIDING_MODE:
        sliding_mode.sliding_mode_control(params, state, y, y_trig, qd_hat, lam_hat, q_des,
                                          qd_des, qdd_des, lam_des, surface, control_period,
                                          work, tau)
        return
    if kind == GPI_REJECTION:
        gpi_rejection.gpi_rejection_control(params, state, y, y_trig, qd_hat, lam_hat, z_hat,
                                            q_des, qd_des, qdd_des, lam_des, surface,
                                            control_period, work, tau)
        return
    raise ValueError("unknown controller kind")


AdaptiveHybridGains = adaptive_hybrid.AdaptiveHybridGains

__all__ = ["ADAPTIVE_HYBRID", "GPI_REJECTION", "PAPER", "PD_PI", "REGISTRY", "SLIDING_MODE",
           "ControllerKind", "AdaptiveHybridGains", "control"]
