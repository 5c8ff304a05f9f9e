"""A constant desired force: lam_des(t) = value."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import validate
from ..kinds import register
from . import ForceConfig


@register("force", "constant")
@dataclass(frozen=True)
class ConstantForce(ForceConfig):
    """lam_des(t) = value, N (for the whole run)."""

    kind: str = "constant"
    value: float = 20.0

    def __post_init__(self):
        super().__post_init__()
        validate.number(self, "value", minimum=-1e6, maximum=1e6,
                        allowed="allowed: from -1e+06 to 1e+06 N")

    def __call__(self, t):
        return np.full(np.shape(t), self.value, dtype=float)
