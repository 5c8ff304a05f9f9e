"""Python entry points to the compiled generic kernels, one call at a time.

For tests, notebooks and tools that replay an observer or a controller on logged samples
(`simulate` and `RealtimeController` use `loop.control_step` instead). Each call compiles
once per combination of bundle types and then costs a numba dispatch.
"""

from __future__ import annotations

from numba import njit

from .controllers import control
from .observers import advance, estimate
from .robots import interface as rb


@njit(cache=True)
def observer_estimate(observer, robot, surface, y, p_model, qd_hat, z_hat):
    """`observers.estimate` at the sample y; returns lam_hat (qd_hat, z_hat written)."""
    return estimate(observer, robot, surface, rb.at(robot, y), y, p_model, qd_hat, z_hat)


@njit(cache=True)
def observer_advance(observer, robot, y, tau, p_model, control_period):
    """`observers.advance` over one control period with tau held."""
    advance(observer, robot, rb.at(robot, y), y, tau, p_model, control_period)


@njit(cache=True)
def controller_control(controller, robot, surface, y, qd_hat, lam_hat, z_hat, q_des, qd_des,
                       qdd_des, lam_des, control_period, tau):
    """`controllers.control`: tau written, the controller's state advanced one period."""
    control(controller, robot, surface, rb.at(robot, y), y, qd_hat, lam_hat, z_hat, q_des,
            qd_des, qdd_des, lam_des, control_period, tau)
