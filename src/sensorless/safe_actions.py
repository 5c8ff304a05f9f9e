"""The supervisor's safe actions: what the arm is commanded once the supervisor has tripped.

A safe action kind is a config class registered in section "supervisor.action", a bundle
(a namedtuple of the arrays its kernel reads) and its implementation of the generic kernel
`safe_torque`, like the observer and controller kinds. Every kind works from what the
controller has: the sample y, the observer's velocity estimate qd_hat and the observer's
model parameters p (for the gravity torque g(y, p)); never the plant's truth.

Kinds (gains K_p, K_d: n x n matrices, N m/rad and N m s/rad; by default from the robot's
model, see `default_gains`; a gain given per joint is the diagonal matrix of it):

- "hold": freeze the references at the pose held when the supervisor tripped and damp,
  tau = g(y) + K_p (q_hold - y) - K_d qd_hat;
- "float": gravity compensation with damping, tau = g(y) - K_d qd_hat;
- "retract": move the tool away from the surface along its normal by `distance` m at
  `speed` m/s, then hold: q_ref(t) = q_hold + s(t) J_phi^T / |J_phi|^2 (J_phi at q_hold,
  the first-order joint motion that raises phi by s), s(t) = min(speed t, distance),
  tau = g(y) + K_p (q_ref - y) + K_d (qd_ref - qd_hat);
- "brake": stop category 0 (IEC 60204-1): tau = 0 and the arm's holding brakes engaged
  (`brakes`; the supervisor commands them, the plant applies them).
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass

import numpy as np

from . import validate
from .borrow import matrix
from .kinds import KindConfig, generic_on, implement, register
from .robots import interface as rb
from .surfaces import constraint_jacobian

# Default closed-loop bandwidth of the safe action's joint servo (rad/s) and its damping
# ratio: K_p = w^2 H, K_d = 2 zeta w H on the model's inertia matrix H at the start pose
# (every mode of the arm gets bandwidth w: gains from the diagonal H_jj alone give a mode
# of two nearly parallel joints - the Panda's 1 and 3 at q2 = 0 - a tiny inertia and a
# damping that the 1 kHz sampling makes unstable), slow enough for the observer's velocity
# estimate (poles at 50 rad/s in the paper) and fast enough to bring the arm to rest well
# within a second (settling ~ 4 / (zeta w) s).
BANDWIDTH = 20.0
DAMPING_RATIO = 1.0

HoldAction = namedtuple("HoldAction", "stiffness damping")
FloatAction = namedtuple("FloatAction", "damping")
RetractAction = namedtuple("RetractAction", "stiffness damping motion direction")
BrakeAction = namedtuple("BrakeAction", "unused")


def default_gains(robot, q0, p) -> tuple:
    """(K_p, K_d), n x n, of the safe servo from the model's inertia matrix H(q0, p)."""
    inertia = np.array(robot.H(np.asarray(q0, float), np.asarray(p, float)), float)
    return inertia * BANDWIDTH**2, 2.0 * DAMPING_RATIO * BANDWIDTH * inertia


def _gains(field, value, n, default):
    """The n x n gain matrix: the default, or the diagonal one of the value per joint."""
    if value is None:
        return np.ascontiguousarray(default, float).copy()
    from .errors import scalar_or_per_joint
    return np.diag(scalar_or_per_joint(field, value, n, "per joint"))


@dataclass(frozen=True)
class SafeActionConfig(KindConfig):
    """The supervisor's safe action (`[supervisor.action]`): `kind` picks the registered
    kind; stiffness (N m/rad) and damping (N m s/rad) of its joint servo, one number for
    every joint or one per joint, default from the robot's model (`default_gains`)."""

    SECTION = "supervisor.action"
    DEFAULT_KIND = "hold"

    kind: str = "hold"
    damping: float | tuple | None = None

    def __post_init__(self):
        validate.string(self, "kind")
        if self.damping is not None:
            validate.number_or_numbers(self, "damping", minimum=0.0)


@register("supervisor.action", "hold")
@dataclass(frozen=True)
class HoldConfig(SafeActionConfig):
    """Freeze the references at the pose of the trip and damp."""

    kind: str = "hold"
    stiffness: float | tuple | None = None

    def __post_init__(self):
        super().__post_init__()
        if self.stiffness is not None:
            validate.number_or_numbers(self, "stiffness", minimum=0.0)

    def build(self, robot, q0, p, n):
        K_p, K_d = default_gains(robot, q0, p)
        return HoldAction(_gains(f"{self.SECTION}.stiffness", self.stiffness, n, K_p),
                          _gains(f"{self.SECTION}.damping", self.damping, n, K_d))


@register("supervisor.action", "float")
@dataclass(frozen=True)
class FloatConfig(SafeActionConfig):
    """Gravity compensation with damping (the arm floats; a person can push it away)."""

    kind: str = "float"

    def build(self, robot, q0, p, n):
        _, K_d = default_gains(robot, q0, p)
        return FloatAction(_gains(f"{self.SECTION}.damping", self.damping, n, K_d))


@register("supervisor.action", "retract")
@dataclass(frozen=True)
class RetractConfig(SafeActionConfig):
    """Move the tool away from the surface along its normal (distance m at speed m/s)."""

    kind: str = "retract"
    stiffness: float | tuple | None = None
    distance: float = 0.02
    speed: float = 0.05

    def __post_init__(self):
        super().__post_init__()
        if self.stiffness is not None:
            validate.number_or_numbers(self, "stiffness", minimum=0.0)
        validate.number(self, "distance", minimum=0.0, maximum=1.0,
                        allowed="allowed: from 0 to 1 m")
        validate.number(self, "speed", minimum=1e-6, maximum=10.0,
                        allowed="allowed: from 1e-6 to 10 m/s")

    def build(self, robot, q0, p, n):
        K_p, K_d = default_gains(robot, q0, p)
        return RetractAction(_gains(f"{self.SECTION}.stiffness", self.stiffness, n, K_p),
                             _gains(f"{self.SECTION}.damping", self.damping, n, K_d),
                             np.array([self.distance, self.speed]), np.zeros(n))


@register("supervisor.action", "brake")
@dataclass(frozen=True)
class BrakeConfig(SafeActionConfig):
    """Stop category 0: the drives' torque removed and the holding brakes engaged
    (`[plant.brakes]`)."""

    kind: str = "brake"

    def build(self, robot, q0, p, n):
        return BrakeAction(np.zeros(1))


# --- kernels ----------------------------------------------------------------------------


@generic_on(0)
def start_action(action, robot, surface, kin, q_hold, work):
    """Once, at the trip: whatever the action computes from the held pose q_hold."""


@implement(start_action)
def _start_nothing(action, robot, surface, kin, q_hold, work):
    return


@generic_on(0)
def safe_torque(action, robot, kin, y, qd_hat, p, q_hold, elapsed, work, tau):
    """The safe action's torque into tau at `elapsed` s after the trip. work: n floats."""


@implement(safe_torque, HoldAction)
def _hold(action, robot, kin, y, qd_hat, p, q_hold, elapsed, work, tau):
    n = y.shape[0]
    rb.gravity(robot, kin, y, p, work)
    K_p, K_d = action.stiffness, action.damping
    for j in range(n):
        acc = work[j]
        for i in range(n):
            acc += K_p[j, i] * (q_hold[i] - y[i]) - K_d[j, i] * qd_hat[i]
        tau[j] = acc


@implement(safe_torque, FloatAction)
def _float(action, robot, kin, y, qd_hat, p, q_hold, elapsed, work, tau):
    n = y.shape[0]
    rb.gravity(robot, kin, y, p, work)
    K_d = action.damping
    for j in range(n):
        acc = work[j]
        for i in range(n):
            acc -= K_d[j, i] * qd_hat[i]
        tau[j] = acc


@implement(start_action, RetractAction)
def _retract_start(action, robot, surface, kin, q_hold, work):
    """direction = J_phi^T / |J_phi|^2 at q_hold (work: task_dim n + pose_size floats)."""
    n = q_hold.shape[0]
    td = rb.task_dim(robot, q_hold)
    ps = rb.pose_size(robot, q_hold)
    J = matrix(work, td, n)
    x = work[td * n:td * n + ps]
    rb.jacobian(robot, kin, q_hold, J)
    rb.tool_pose(robot, kin, q_hold, x)
    direction = action.direction
    constraint_jacobian(surface, x, J, direction)
    norm2 = 0.0
    for j in range(n):
        norm2 += direction[j] * direction[j]
    for j in range(n):
        direction[j] = direction[j] / norm2 if norm2 > 0.0 else 0.0


@implement(safe_torque, RetractAction)
def _retract(action, robot, kin, y, qd_hat, p, q_hold, elapsed, work, tau):
    n = y.shape[0]
    rb.gravity(robot, kin, y, p, work)
    distance, speed = action.motion[0], action.motion[1]
    s = min(speed * elapsed, distance)
    v = speed if speed * elapsed < distance else 0.0
    K_p, K_d, direction = action.stiffness, action.damping, action.direction
    for j in range(n):
        acc = work[j]
        for i in range(n):
            acc += (K_p[j, i] * (q_hold[i] + s * direction[i] - y[i])
                    + K_d[j, i] * (v * direction[i] - qd_hat[i]))
        tau[j] = acc


@implement(safe_torque, BrakeAction)
def _brake(action, robot, kin, y, qd_hat, p, q_hold, elapsed, work, tau):
    for j in range(y.shape[0]):
        tau[j] = 0.0


KINDS = ("hold", "float", "retract", "brake")
