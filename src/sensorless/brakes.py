"""The arm's holding brakes (`[plant.brakes]`): what stops an arm whose controller has no
feedback left (a frozen encoder), after IEC 60204-1's stop category 0: the drives' torque
is removed and the brakes hold the joints.

The brakes are the plant's: the controller side only commands "engage" (the safety
supervisor, `supervisor`, once it has tripped with the safe action `brake` or on a frozen
encoder); it never reads their torque. Engaged, joint j's brake is a Coulomb torque of at most B_j:

- builtin plant: applied as an impulse after each plant step (operator splitting, as a
  time-stepping scheme treats dry friction): a joint whose speed after the step the brake
  can take away within the step, H_jj |qd_j| <= B_j h (h the plant step, H_jj the plant's
  joint inertia at the start pose), sticks - it keeps its angle and stops - and a faster
  one loses B_j h / H_jj of its speed. A held joint does not creep (a smoothed Coulomb law,
  B tanh(qd / w), would be stiff for RK4 at any w that holds);
- MuJoCo: B_j is added to the joint's frictionloss, MuJoCo's dry friction (a constraint,
  which holds a joint at rest below it).

`torque` = "auto" (default) takes B from the robot's torque limits as the supervisor does
(`supervisor.torque_limits`: a URDF's effort, an MJCF's actuator range, or three times the
task's largest torque): a brake that holds what the drives can apply. `engage_delay` (s,
default 0) is the time from the command to the brake holding (real brakes take 10-50 ms);
the brake is applied from the first control period that starts at least that long after
the command.
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass

import numpy as np

from . import validate
from .errors import ConfigError
from .kinds import generic_on, implement

# the supervisor's state slot holding 1 + the instant of its brake command (0: none),
# `supervisor.S_BRAKE`
BRAKE_SLOT = 10
# torque: B per joint (N m); inertia: the plant's H_jj at the start pose (kg m^2); delay:
# [engage delay in control periods]
Brakes = namedtuple("Brakes", "torque inertia delay")


@dataclass(frozen=True)
class BrakesConfig:
    """The arm's holding brakes (module `brakes`), engaged only on the supervisor's
    command: torque ("auto": the robot's torque limits, as the supervisor's; or N m, one
    for every joint or one per joint) and engage_delay (s from the command to the brake holding)."""

    SECTION = "plant.brakes"

    torque: float | tuple | str = "auto"
    engage_delay: float = 0.0

    def __post_init__(self):
        if isinstance(self.torque, str):
            if self.torque != "auto":
                raise ConfigError("plant.brakes.torque", self.torque,
                                  "allowed: \"auto\" or numbers >= 0 (N m), one per joint")
        else:
            validate.number_or_numbers(self, "torque", minimum=0.0,
                                       allowed="allowed: \"auto\", a number >= 0 (N m) for "
                                               "every joint, or one per joint")
        validate.number(self, "engage_delay", minimum=0.0, maximum=10.0,
                        allowed="allowed: from 0 to 10 s")


def brake_torques(config, prep) -> np.ndarray:
    """B per joint (N m) of `config` (a BrakesConfig) for a prepared scenario."""
    robot = prep.robot
    if config.torque != "auto":
        torque = np.asarray(config.torque, float)
        if torque.ndim == 0:  # one number: the same brake on every joint
            return np.full(robot.n, float(torque))
        if torque.shape != (robot.n,):
            raise ConfigError("plant.brakes.torque", list(config.torque),
                              f"expected {robot.n} numbers, one per joint")
        return torque
    from .supervisor import SupervisorConfig, torque_limits
    return torque_limits(SupervisorConfig(), robot, prep.references, prep.surface)


def build(prep, q0, p_plant):
    """The brakes' bundle for a prepared scenario starting at q0 with the plant's parameters
    p_plant (None when the supervisor is off: nothing can command them)."""
    sc = prep.scenario
    if sc.supervisor.enabled is not True:
        return None
    robot = prep.robot
    inertia = np.diag(np.asarray(robot.H(np.asarray(q0, float), np.asarray(p_plant, float)),
                                 float)).copy()
    inertia = inertia + np.asarray(sc.plant.unmodelled.per_joint(robot.n)[0], float)
    delay = int(np.ceil(sc.plant.brakes.engage_delay / sc.control_period - 1e-9))
    return Brakes(brake_torques(sc.plant.brakes, prep), inertia, np.array([float(delay)]))


@generic_on(0)
def brake_step(brakes, supervisor, k, h, q, q_next, qd_next):
    """After a plant step of h s from q (in [t_k, t_k+1)) to (q_next, qd_next): the engaged
    brakes' impulse (in place; see the module's docstring), once the supervisor has
    commanded them at least the engage delay ago. None: no brakes."""


@implement(brake_step)
def _no_brakes(brakes, supervisor, k, h, q, q_next, qd_next):
    return


@implement(brake_step, Brakes)
def _brake_step(brakes, supervisor, k, h, q, q_next, qd_next):
    from_k = supervisor.state[BRAKE_SLOT] - 1.0  # the command's instant; -1: none
    if from_k < 0.0 or k < from_k + brakes.delay[0]:
        return
    for j in range(brakes.torque.shape[0]):
        stop = brakes.torque[j] * h / brakes.inertia[j]  # the speed it takes in a step
        if abs(qd_next[j]) <= stop:
            qd_next[j] = 0.0
            q_next[j] = q[j]
        elif qd_next[j] > 0.0:
            qd_next[j] -= stop
        else:
            qd_next[j] += stop
