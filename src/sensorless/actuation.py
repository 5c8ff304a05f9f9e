"""What the drives apply: the commanded torque, saturated and quantised (both optional).

    tau_applied = quantise(clip(tau_cmd, -limit, limit)),  quantise(v) = step round(v / step)

rounded towards zero where rounding would leave [-limit, limit], so the applied torque
never exceeds the limit (a DAC's top code is at most full scale).

The controller and the observer know only the torque they commanded; the plant receives
the applied one; both are logged, and so is every saturated sample.
Parameter layout: limit (n, N m; inf = none), step (n, N m; 0 = off).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import validate
from .errors import ConfigError, nonnegative_per_joint

TORQUE_LIMITS = ("robot", "none")


@njit(cache=True, inline="always")
def actuate(params, tau_cmd, tau):
    """Write the applied torque into `tau`; return the number of saturated joints."""
    n = tau_cmd.shape[0]
    saturated = 0
    for j in range(n):
        limit = params[j]
        value = tau_cmd[j]
        if value > limit:
            value = limit
            saturated += 1
        elif value < -limit:
            value = -limit
            saturated += 1
        step = params[n + j]
        if step > 0.0:
            value = step * math.floor(value / step + 0.5)
            if value > limit:
                value = step * math.floor(limit / step)
            elif value < -limit:
                value = -step * math.floor(limit / step)
        tau[j] = value
    return saturated


@dataclass(frozen=True)
class ActuationConfig:
    """Drive model: the robot's own torque limits (if its file gives them), no quantisation.

    torque_limit: per joint, N m (0 = unlimited); "robot" (the default): the robot's own
    limits where its file gives them (a URDF's <limit effort>, an MJCF's actuator force
    range; none for the A465 and the planar arms); "none": unlimited. torque_step:
    quantisation, N m (0 = off).
    """

    SECTION = "actuation"

    torque_limit: tuple | str = "robot"
    torque_step: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        if not (isinstance(self.torque_limit, str) and self.torque_limit in TORQUE_LIMITS):
            if isinstance(self.torque_limit, str):
                raise ConfigError("actuation.torque_limit", self.torque_limit,
                                  f"allowed: {' or '.join(map(repr, TORQUE_LIMITS))}, or finite "
                                  "numbers >= 0 per joint (0 = off)")
            validate.numbers_list(self, "torque_limit", minimum=0.0,
                                  allowed="allowed: finite numbers >= 0 per joint (0 = off), "
                                          "\"robot\" or \"none\"")
        validate.numbers_list(self, "torque_step", minimum=0.0,
                              allowed="allowed: finite numbers >= 0 per joint (0 = off)")

    def limits(self, n, robot_limits=None) -> np.ndarray:
        """The per-joint torque limits, N m (inf = none): robot_limits are the robot's own
        (`torque_limits()` of a URDF or MJCF arm), used for "robot"."""
        if self.torque_limit == "none" or (self.torque_limit == "robot" and robot_limits is None):
            return np.full(n, np.inf)
        if self.torque_limit == "robot":
            return np.asarray(robot_limits, float).copy()
        limit = nonnegative_per_joint("actuation.torque_limit", self.torque_limit, n, "0 = off")
        return np.where(limit > 0, limit, np.inf)

    def build(self, n, robot_limits=None):
        step = nonnegative_per_joint("actuation.torque_step", self.torque_step, n, "0 = off")
        return np.concatenate([self.limits(n, robot_limits), step])
