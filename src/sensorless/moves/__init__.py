"""Trajectory profiles: the desired motion of a planar arm's tool along the surface, the
[trajectory] section of a scenario (spatial robots use [task], `tasks_spatial`).

A trajectory kind is one module of this package (or outside it, imported before the
scenario is loaded): a frozen config dataclass that subclasses `TrajectoryConfig`,
registers itself with `kinds.register("trajectory", name)`, validates its fields in
`__post_init__` and gives, vectorised over the control instants t,

    arc_length(t) -> (s, sdot, sddot)   the tool point's arc length along the surface
                                        from its reference point (m, m/s, m/s^2)

and the tool orientation `phi_tool_deg` (degrees, held; a field of every kind here).
`trajectories.build_references` turns them into joint references by inverse kinematics,
once, before the compiled loop starts. `elbow` picks the inverse-kinematics branch of a
non-redundant arm. The loader picks the class by `kind` (default "quintic-line", spec
§5) and refuses a setting of another kind by naming that kind.
"""

import importlib
import pkgutil
from dataclasses import dataclass

from .. import validate
from ..kinds import CONFIGS, KindConfig


@dataclass(frozen=True)
class TrajectoryConfig(KindConfig):
    """The desired motion along the surface: `kind` picks the registered profile; the
    tool orientation (degrees) and the IK branch are common to every kind."""

    SECTION = "trajectory"
    DEFAULT_KIND = "quintic-line"

    kind: str = "quintic-line"
    phi_tool_deg: float = -22.0
    elbow: str = "up"

    def __post_init__(self):
        validate.string(self, "kind")
        validate.number(self, "phi_tool_deg")
        validate.string(self, "elbow", choices=("up", "down"))

    def arc_length(self, t):  # pragma: no cover - interface
        """(s, sdot, sddot) at the times t (arrays of t's shape), m, m/s, m/s^2."""
        raise NotImplementedError

    def check_timing(self, control_period: float) -> None:
        """Refuse (ConfigError) a profile the control period cannot resolve; default: none."""


# Every module of this package is a kind that registers itself on import.
for _name in sorted(m.name for m in pkgutil.iter_modules(__path__)):
    importlib.import_module(f"{__name__}.{_name}")

REGISTRY = CONFIGS["trajectory"]  # name -> config class

__all__ = ["REGISTRY", "TrajectoryConfig"]
