"""Fault injection (`[faults]`): what goes wrong in the plant and the sensing, so that the
supervisor (`supervisor`) can be tested in simulation and sweeps.

Faults, each off ("never") unless its time is given:

- surface_vanishes (s): from this instant the surface is gone (the tool loses contact).
  The compliant contact's stiffness and damping become 0 (the builtin plant; a rigid,
  bilateral contact cannot vanish and is refused); in MuJoCo the surface geom stops
  colliding.
- push_time (s), push_duration (s), push_force (N), push_direction: an external force on
  the tool point, held over each control period like the drives' torque (J(q_k)^T F added
  to the applied torque), along push_direction (world (x, y) or (x, y, z), normalised) or,
  by default, into the surface (-n at the tool).
- glitch_time (s), glitch_joint (1-based), glitch_offset (rad): one sample of one encoder
  off by the offset.
- freeze_time (s): from this instant every encoder repeats its last sample.

The model error (`[model_error]`), torque saturation (`[actuation]`) and unmodelled drives
(`[plant.unmodelled]`) have their own sections. Faults act on the plant and on the samples
only: the observer and the controller see them only through the samples.
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass

import numpy as np

from . import plantlayout, validate
from .borrow import matrix
from .errors import ConfigError, IncompatibleError
from .kinds import generic_on, implement
from .robots import interface as rb
from .surfaces import normal
from numba import njit

FAULTS = ("surface_vanishes", "push_time", "glitch_time", "freeze_time")

# params: the instants (control steps, -1: never), the push's force and direction
(F_VANISH, F_PUSH_START, F_PUSH_END, F_PUSH_FORCE, F_PUSH_X, F_PUSH_Y, F_PUSH_Z,
 F_PUSH_NORMAL, F_GLITCH, F_GLITCH_JOINT, F_GLITCH_OFFSET, F_FREEZE) = range(12)
Faults = namedtuple("Faults", "params held work")


@dataclass(frozen=True)
class FaultsConfig:
    """Faults injected into the plant and the sensing (module `faults`); none by default."""

    SECTION = "faults"

    surface_vanishes: float | str = "never"
    push_time: float | str = "never"
    push_duration: float = 0.1
    push_force: float = 50.0
    push_direction: tuple | None = None
    glitch_time: float | str = "never"
    glitch_joint: int = 1
    glitch_offset: float = 0.05
    freeze_time: float | str = "never"

    def __post_init__(self):
        for name in FAULTS:
            validate.never_or_time(self, name)
        validate.number(self, "push_duration", minimum=0.0, maximum=1e9)
        validate.number(self, "push_force", minimum=0.0, maximum=1e6)
        validate.number(self, "glitch_offset", minimum=-10.0, maximum=10.0,
                        allowed="allowed: from -10 to 10 rad")
        validate.integer(self, "glitch_joint", minimum=1, maximum=100)
        if self.push_direction is not None:
            validate.numbers_list(self, "push_direction")
            d = np.asarray(self.push_direction, float)
            if d.shape not in ((2,), (3,)) or not np.linalg.norm(d) > 0:
                raise ConfigError("faults.push_direction", list(self.push_direction),
                                  "allowed: a non-zero (x, y) or (x, y, z) direction")

    @property
    def any(self) -> bool:
        return any(getattr(self, name) != "never" for name in FAULTS)


def _step(value, T):
    return -1.0 if value == "never" else float(round(float(value) / T))


def build(config, prep):
    """The faults' bundle for a prepared scenario (None when there are none)."""
    if not config.any:
        return None
    sc, robot = prep.scenario, prep.robot
    if config.surface_vanishes != "never" and sc.plant.engine == "builtin" \
            and sc.plant.contact.model != "compliant":
        raise IncompatibleError("faults.surface_vanishes", config.surface_vanishes,
                                "needs plant.contact.model = \"compliant\" (a rigid contact "
                                "is bilateral: it cannot be lost)")
    if config.glitch_joint > robot.n:
        raise ConfigError("faults.glitch_joint", config.glitch_joint,
                          f"allowed: a joint from 1 to {robot.n}")
    T = sc.control_period
    d = np.zeros(3)
    if config.push_direction is not None:
        d[:len(config.push_direction)] = config.push_direction
        d /= np.linalg.norm(d)
    start = _step(config.push_time, T)
    end = start + round(config.push_duration / T) if start >= 0 else -1.0
    params = np.array([_step(config.surface_vanishes, T), start, end, config.push_force,
                       d[0], d[1], d[2], 1.0 if config.push_direction is None else 0.0,
                       _step(config.glitch_time, T), config.glitch_joint - 1,
                       config.glitch_offset, _step(config.freeze_time, T)])
    from .robots.interface import task_sizes
    td, ps = task_sizes(robot)
    return Faults(params, np.zeros(robot.n), np.zeros(td * robot.n + ps))


@generic_on(0)
def corrupt_sample(faults, k, y):
    """The encoder faults on the sample y_k (in place). None: no faults."""


@implement(corrupt_sample)
def _no_sample_fault(faults, k, y):
    return


@implement(corrupt_sample, Faults)
def _sample_fault(faults, k, y):
    P, held = faults.params, faults.held
    n = y.shape[0]
    freeze = P[F_FREEZE]
    if freeze >= 0.0 and k >= freeze:
        for j in range(n):
            if k == freeze:
                held[j] = y[j]
            y[j] = held[j]
    if P[F_GLITCH] >= 0.0 and k == P[F_GLITCH]:
        j = int(P[F_GLITCH_JOINT])
        y[j] += P[F_GLITCH_OFFSET]


@generic_on(0)
def plant_fault(faults, robot, surface, kin, q, k, params, tau):
    """The plant's faults over [t_k, t_k+1): the surface vanishing (params, in place) and the
    push on the tool (J(q_k)^T F added to the applied torque tau). None: no faults."""


@implement(plant_fault)
def _no_plant_fault(faults, robot, surface, kin, q, k, params, tau):
    return


@implement(plant_fault, Faults)
def _plant_fault(faults, robot, surface, kin, q, k, params, tau):
    P = faults.params
    if P[F_VANISH] >= 0.0 and k >= P[F_VANISH]:
        params[plantlayout.STIFFNESS] = 0.0
        params[plantlayout.DAMPING] = 0.0
    if P[F_PUSH_START] >= 0.0 and P[F_PUSH_START] <= k < P[F_PUSH_END]:
        n = q.shape[0]
        td = rb.task_dim(robot, q)
        ps = rb.pose_size(robot, q)
        work = faults.work
        J = matrix(work, td, n)
        x = work[td * n:td * n + ps]
        rb.jacobian(robot, kin, q, J)
        rb.tool_pose(robot, kin, q, x)
        push_force(P, surface, x, J, tau)


@njit(cache=True)
def push_force(P, surface, x, J, tau):
    """tau += J_v^T F: the push of magnitude P[F_PUSH_FORCE] along its direction (or -n at
    the tool pose x), J the robot's task Jacobian at q_k (its first rows the tool point's)."""
    if P[F_PUSH_NORMAL] != 0.0:
        n_x, n_y, n_z = normal(surface, x)
        d0, d1, d2 = -n_x, -n_y, -n_z
    else:
        d0, d1, d2 = P[F_PUSH_X], P[F_PUSH_Y], P[F_PUSH_Z]
    f = P[F_PUSH_FORCE]
    for j in range(tau.shape[0]):
        tau[j] += f * (d0 * J[0, j] + d1 * J[1, j] + d2 * J[2, j])


def vanished(faults, k) -> bool:
    """Whether the surface is gone at instant k (Python, for the MuJoCo plant)."""
    return faults is not None and 0.0 <= faults.params[F_VANISH] <= k


def python_faults(faults, robot, surface):
    """(sample fault, push torque) as Python callables for a plant outside the compiled loop
    (the MuJoCo plant): sample(k, y) corrupts y in place like `corrupt_sample`;
    push(k, q) is the torque J(q)^T F of the push at instant k (zeros outside it)."""
    P = faults.params

    def sample(k, y):
        _sample_fault(faults, k, y)

    def push(k, q):
        if not (P[F_PUSH_START] >= 0.0 and P[F_PUSH_START] <= k < P[F_PUSH_END]):
            return np.zeros(len(q))
        if P[F_PUSH_NORMAL] != 0.0:  # -n: J_phi = n^T J_v
            return -P[F_PUSH_FORCE] * np.ravel(surface.J_phi(robot, q))
        J = np.asarray(robot.jacobian(q), float)
        d = P[F_PUSH_X:F_PUSH_Z + 1]
        return P[F_PUSH_FORCE] * (d[:J.shape[0]] @ J[:min(3, J.shape[0])])[:len(q)] \
            if J.shape[0] >= 3 else np.zeros(len(q))

    return sample, push
