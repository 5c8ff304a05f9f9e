"""The paper's force profile, eq. (47): a rise with an oscillation, then a constant."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import validate
from ..kinds import register
from . import ForceConfig


@register("force", "paper-eq47")
@dataclass(frozen=True)
class PaperForceProfile(ForceConfig):
    """lam_des of eq. (47): 12 + 50 (1 - exp(-t/2)) + 15 sin(pi t / 2) up to 6 s, then 60 N.

    The defaults are the paper's; eq. (47) is discontinuous at t_switch (59.51 -> 60 N).
    """

    kind: str = "paper-eq47"
    base: float = 12.0
    rise: float = 50.0
    rise_time: float = 2.0
    amplitude: float = 15.0
    period: float = 4.0
    t_switch: float = 6.0
    final: float = 60.0

    def __post_init__(self):
        super().__post_init__()
        for name in ("base", "rise", "amplitude", "final"):
            validate.number(self, name, minimum=-1e6, maximum=1e6,
                            allowed="allowed: from -1e+06 to 1e+06 N")
        validate.number(self, "t_switch")
        for name in ("rise_time", "period"):
            validate.number(self, name, minimum=1e-9, maximum=1e9,
                            allowed="allowed: from 1e-09 to 1e+09 s")

    def __call__(self, t):
        t = np.asarray(t, float)
        shaped = (self.base + self.rise * (1.0 - np.exp(-t / self.rise_time))
                  + self.amplitude * np.sin(2.0 * math.pi * t / self.period))
        return np.where(t <= self.t_switch, shaped, self.final)
