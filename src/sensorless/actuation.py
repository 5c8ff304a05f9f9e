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
from .errors import nonnegative_per_joint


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
    """Drive model; defaults are ideal actuation (off).

    torque_limit: per joint, N m (0 = unlimited); torque_step: quantisation, N m (0 = off).
    """

    SECTION = "actuation"

    torque_limit: tuple = (0.0, 0.0, 0.0)  # zeros of any length: off on every joint
    torque_step: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        for name in ("torque_limit", "torque_step"):
            validate.numbers_list(self, name, minimum=0.0,
                                  allowed="allowed: finite numbers >= 0 per joint (0 = off)")

    def build(self, n):
        limit, step = (nonnegative_per_joint(f"actuation.{name}", getattr(self, name), n, "0 = off")
                       for name in ("torque_limit", "torque_step"))
        return np.concatenate([np.where(limit > 0, limit, np.inf), step])
