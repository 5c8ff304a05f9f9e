"""`plane-wipe`: a wiping motion on a plane, from `start` to `end` and back, `strokes` times.

Each stroke is timed by the quintic sigma(u) = 10 u^3 - 15 u^4 + 6 u^5 over duration /
strokes (spec §5), so that the tool stops at both ends (no velocity step at a turn); odd
strokes go from start to end, even ones back. Orientation as every spatial task
(`tasks_spatial.TaskConfig.poses`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import validate
from .kinds import register
from .tasks_spatial import TaskConfig, _vec3, quintic


@register("task", "plane-wipe")
@dataclass(frozen=True)
class PlaneWipe(TaskConfig):
    """From `start` to `end` (m, projected on the plane) and back, `strokes` strokes in
    `duration` s, each a quintic."""

    kind: str = "plane-wipe"
    start: tuple = (0.4, -0.05, 0.0)
    end: tuple = (0.4, 0.05, 0.0)
    strokes: int = field(default=4, metadata={"unit": "—", "range": "1 to 1000 (one way each)"})

    def __post_init__(self):
        super().__post_init__()
        _vec3(self, "start")
        _vec3(self, "end")
        validate.integer(self, "strokes", minimum=1, maximum=1000,
                         allowed="allowed: an integer from 1 to 1000")

    def points(self, surface, sigma):
        """Points at the stroke fraction sigma in [0, strokes] (stroke i: [i, i + 1])."""
        self._need(surface, "Plane")
        a, b = surface.project(self.start), surface.project(self.end)
        sigma = np.asarray(sigma, float)
        stroke = np.minimum(np.floor(sigma), self.strokes - 1)
        local = np.clip(sigma - stroke, 0.0, 1.0)
        along = np.where(stroke % 2 == 0, local, 1.0 - local)
        return a + along[:, None] * (b - a)

    def poses(self, surface, t):
        stroke_time = self.duration / self.strokes
        t = np.asarray(t, float)
        stroke = np.minimum(np.floor(t / stroke_time), self.strokes - 1)
        sigma = stroke + quintic(t - stroke * stroke_time, stroke_time)
        sigma = np.where(t >= self.duration, float(self.strokes), sigma)
        return self.oriented(surface, self.points(surface, sigma))
