"""State observers: estimate joint velocity and contact force from sampled joint angles.

An observer kind is a module with numba kernels for `estimate` and `advance` and a
Python `build(config, robot, control_period, q0) -> (params, state)`; it is registered
in REGISTRY under its scenario name with an integer code the compiled loop dispatches on.

Interface of every observer (what the loop passes; no plant truth):
    estimate(params, state, y, y_trig, p_model, surface, work, qd_hat, z_hat) -> lam_hat
        the estimates at t_k from the state, the sample y_k and the observer's model
        parameters p_model; z_hat is the lumped disturbance (H^-1 J_phi^T lam for GPI).
        `estimate` does not write `state`.
    advance(params, state, y, y_trig, tau, p_model, control_period, work)
        one control period with the commanded torque tau held.
y_trig is the robot's trigonometry at the sample (`robots.crs_a465.link_trig(y)`): the loop
evaluates it once per instant and the observer and the controller share it.
The one exception is ORACLE ("ideal sensors"), which the loop itself serves from truth.

Kinds: "gpi" (the paper's, eqs. 15-17, order = observer.order), "momentum" (dirty-derivative
velocity + De Luca-Mattone momentum observer of the external torque), "high-gain" (velocity
by a model-based high-gain observer, force from its residual); "oracle" is not in REGISTRY
because the loop serves it (simulate.ORACLE_NAME).
"""

from dataclasses import dataclass
from typing import Callable

from numba import njit

from . import gpi, high_gain, momentum

ORACLE = -1  # served by the loop from the plant's truth: "ideal sensors"
GPI = 0
MOMENTUM = 1
HIGH_GAIN = 2
WORK_SIZE = 64
ORACLE_LABEL = "oracle (ideal sensors)"  # the plant's true velocity and force


@dataclass(frozen=True)
class ObserverKind:
    code: int
    build: Callable
    label: str


REGISTRY = {
    "gpi": ObserverKind(GPI, gpi.build, "GPI observer (eqs. 15-17, 25)"),
    "momentum": ObserverKind(MOMENTUM, momentum.build,
                             "dirty-derivative velocity + generalised-momentum observer"),
    "high-gain": ObserverKind(HIGH_GAIN, high_gain.build,
                              "high-gain velocity observer, force from its residual"),
}


@njit(cache=True)
def estimate(kind, params, state, y, y_trig, p_model, surface, work, qd_hat, z_hat):
    """Write qd_hat and z_hat and return lam_hat for observer `kind`."""
    if kind == GPI:
        return gpi.gpi_estimate(params, state, y, y_trig, p_model, surface, work, qd_hat,
                                z_hat)
    if kind == MOMENTUM:
        return momentum.momentum_estimate(params, state, y, y_trig, p_model, surface, work,
                                          qd_hat, z_hat)
    if kind == HIGH_GAIN:
        return high_gain.high_gain_estimate(params, state, y, y_trig, p_model, surface, work,
                                            qd_hat, z_hat)
    raise ValueError("unknown observer kind")


@njit(cache=True)
def advance(kind, params, state, y, y_trig, tau, p_model, control_period, work):
    """Advance observer `kind` over one control period with the held torque tau."""
    if kind == GPI:
        gpi.gpi_advance(params, state, y, y_trig, tau, p_model, control_period, work)
        return
    if kind == MOMENTUM:
        momentum.momentum_advance(params, state, y, y_trig, tau, p_model, control_period,
                                  work)
        return
    if kind == HIGH_GAIN:
        high_gain.high_gain_advance(params, state, y, y_trig, tau, p_model, control_period,
                                    work)
        return
    raise ValueError("unknown observer kind")


GPIDesign = gpi.GPIDesign

__all__ = ["GPI", "HIGH_GAIN", "MOMENTUM", "ORACLE", "ORACLE_LABEL", "REGISTRY", "ObserverKind",
           "GPIDesign", "estimate", "advance"]
