"""The paper's motion (spec §5): a quintic move of `length` along the surface, then held."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import validate
from ..errors import ConfigError
from ..kinds import register
from . import TrajectoryConfig


@register("trajectory", "quintic-line")
@dataclass(frozen=True)
class QuinticMove(TrajectoryConfig):
    """Arc length s(t) = s_start + length * (10 u^3 - 15 u^4 + 6 u^5), u = t / duration,
    then held at s_start + length (spec §5). Units: m, s; tool orientation in degrees."""

    kind: str = "quintic-line"
    s_start: float = 0.25
    length: float = 0.4
    duration: float = 5.0

    def __post_init__(self):
        super().__post_init__()
        for name in ("s_start", "length"):
            validate.number(self, name, minimum=-100.0, maximum=100.0,
                            allowed="allowed: from -100 to 100 m")
        validate.number(self, "duration", minimum=0.0, maximum=1e9, strict=True,
                        allowed="allowed: a positive number of seconds, at most 1e9")

    def arc_length(self, t):
        """(s, sdot, sddot) at times t."""
        u = np.clip(np.asarray(t, float) / self.duration, 0.0, 1.0)
        moving = (np.asarray(t) <= self.duration)
        s = self.s_start + self.length * (10 * u**3 - 15 * u**4 + 6 * u**5)
        sd = self.length / self.duration * (30 * u**2 - 60 * u**3 + 30 * u**4) * moving
        sdd = self.length / self.duration**2 * (60 * u - 180 * u**2 + 120 * u**3) * moving
        return s, sd, sdd

    def check_timing(self, control_period):
        if not control_period <= self.duration:
            raise ConfigError("trajectory.duration", self.duration,
                              f"allowed: from one control period ({control_period:g} s) to 1e9 s")
