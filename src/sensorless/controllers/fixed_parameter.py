"""The paper's adaptive hybrid controller with the adaptation switched off (Gamma^-1 = 0).

Same law as `adaptive_hybrid` (eqs. 28-31, the same kernel), with eq. (32) disabled:

    p_hat' = -Gamma^-1 Y^T s  with  Gamma^-1 = 0,   so  p_hat(t) = p_hat(0)

i.e. a Slotine-Li passivity-based hybrid controller on a fixed (nominal or model_error-
perturbed) parameter vector: what the adaptation buys is the difference to the paper's.
Composition, not a copy (style §7): only `build` differs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..kinds import register
from . import adaptive_hybrid


@register("controller", "fixed-parameter")
@dataclass(frozen=True)
class FixedParameterConfig(adaptive_hybrid.AdaptiveHybridGains):
    """The paper's gains; Gamma_inv is ignored (zeroed at build)."""

    LABEL = "the paper's law without adaptation (Gamma^-1 = 0)"
    ADAPTS = False

    CONSTRAINTS = 2  # the kernel's, for m constraints
    kind: str = "fixed-parameter"

    def build(self, robot, p_hat0, constraints=1):
        return build(self, robot, p_hat0, constraints)


def build(config, robot, p_hat0, constraints=1):
    """(params, state) of the adaptive hybrid kernel with Gamma_inv zeroed."""
    fixed = dataclasses.replace(config, Gamma_inv=(0.0,) * len(robot.p_nominal))
    return adaptive_hybrid.build(fixed, robot, p_hat0, constraints)
