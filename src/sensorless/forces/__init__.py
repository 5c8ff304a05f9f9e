"""Force profiles: the desired contact force lam_des(t) of a scenario's [force] section.

A force profile kind is one module of this package (or outside it, imported before the
scenario is loaded): a frozen config dataclass that subclasses `ForceConfig`, registers
itself with `kinds.register("force", name)`, validates its fields in `__post_init__` and
gives lam_des at the control instants, vectorised, with `__call__(t)`. The profile is
evaluated once before the compiled loop starts (`trajectories.build_references`): the
loop reads lam_des[k] as an input and never calls Python per step. The loader picks the
class by `kind` (default "paper-eq47", the paper's eq. 47) and refuses a setting of
another kind by naming that kind.
"""

import importlib
import pkgutil
from dataclasses import dataclass

import numpy as np

from .. import validate
from ..errors import ConfigError
from ..kinds import CONFIGS, KindConfig


@dataclass(frozen=True)
class ForceConfig(KindConfig):
    """The desired contact force lam_des(t), N: `kind` picks the registered profile."""

    SECTION = "force"
    DEFAULT_KIND = "paper-eq47"

    kind: str = "paper-eq47"
    # m > 1 constraints: lam_des of constraint r is scale[r] times the profile (one
    # number per constraint, checked against the surface at prepare); None: 1 each
    scale: tuple | None = None

    def __post_init__(self):
        validate.string(self, "kind")
        scale = validate.numbers_list(self, "scale", optional=True)
        if scale is not None and max(abs(x) for x in scale) > 1e3:
            raise ConfigError("force.scale", list(scale),
                              "allowed: numbers from -1000 to 1000, one per constraint")

    def __call__(self, t):  # pragma: no cover - interface
        """The profile at the times t (s, an array), N, as an array of the same shape."""
        raise NotImplementedError

    def values(self, t, m=1):
        """lam_des at the instants t: (K,) for m = 1, (K, m) for m constraints."""
        lam = self(t)
        if m == 1:
            return lam if self.scale is None else lam * float(self.scale[0])
        scale = np.ones(m) if self.scale is None else np.asarray(self.scale, float)
        return lam[:, None] * scale[None, :]


# Every module of this package is a kind that registers itself on import (the paper's
# first: the order of the registry, of the docs and of the allowed values in messages).
for _name in sorted((m.name for m in pkgutil.iter_modules(__path__)),
                    key=lambda name: (name != "paper_eq47", name)):
    importlib.import_module(f"{__name__}.{_name}")

REGISTRY = CONFIGS["force"]  # name -> config class

__all__ = ["ForceConfig", "REGISTRY"]
