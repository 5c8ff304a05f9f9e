"""The safety supervisor (`[supervisor]`): limits checked after the control law at every
control instant, and a safe action (`safe_actions`) once one is exceeded.

It runs in the compiled loop (`loop.closed_loop`, after `control_step`) and in the per-step
API (`realtime.RealtimeController.step`), as one generic kernel, `supervise`, dispatched
on the supervisor's bundle (None when it is off: nothing is compiled in, and the run is
bit for bit the run without it). It reads only what the controller has: the sample y_k,
the torque tau_k the control law computed, the observer's estimates (qd_hat, lam_hat), the
references at t_k and the observer's model parameters; never the plant's truth.

Checks at t_k, in this order (the first exceeded one is the reason; each can be switched
off with `inf`):

1. "non-finite": tau_k, qd_hat_k or lam_hat_k is not finite;
2. "innovation": the one-step prediction error |y_j,k - y_j,k-1 - T qd_hat_j,k-1| exceeds
   `innovation` (rad) - an encoder jump or a divergence that the observer cannot follow;
3. "frozen encoder": joint j's sample has not changed while the motion the observer
   estimates for it since its last change, sum T qd_hat_j (signed), exceeds
   frozen_angle (rad);
4. "force": |lam_hat| > force_limit (N);
5. "force error": |lam_hat - lam_des| > force_error (N), where lam_des > 0;
6. "torque": |tau_j| > the joint's torque limit (N m);
7. "torque rate": |tau_j,k - tau_j,k-1| / T > torque_rate (N m/s);
8. "joint speed": |qd_hat_j| > joint_speed (rad/s);
9. "tracking error": |y_j - q_des_j| > tracking_error (rad);
10. "constraint residual": |phi(FK(y))| > constraint_residual (m), where lam_des > 0;
11. "contact loss": the contact-loss indicator (`contact_loss`: RMS over `window` samples
    of the second difference of phi(FK(y)), the measured normal acceleration) exceeds
    contact_loss (m/s^2), where lam_des > 0.
On a surface of m = 2 constraints (the groove) checks 1, 4, 5 and 10 apply to each
constraint r (lam_hat_r, lam_des_r, phi_r) with the same limits, the first one exceeded
being the reason, and the contact-loss indicator sums the constraints' squared normal
accelerations. The per-step API also trips on a sample it refuses ("implausible sample"). For a controller
that plans its own task (`OWN_TASK`: phases, starting off the surface) checks 5 and 9-11,
which compare with the scenario's references, are off.

On the first exceeded check the supervisor trips for the rest of the run: it records the
fault (reason, time, value, joint), holds the pose y_k (for "innovation", the pose it
predicted, y_k-1 + T qd_hat_k-1), and from then on overwrites tau_k with the safe action's
torque. A frozen encoder leaves no measurement to act on: the supervisor then holds the
torque of the last instant before the trip (which held the tool pressed on the surface)
whatever the action. A torque that is not finite is never commanded: the safe action's own torque is
replaced by 0 on a joint where it is not finite.

Default limits (`SupervisorConfig`): the force limit after ISO/TS 15066 (Annex A, Table
A.2) for transient contact of the hand and fingers, the body region a collaborative tool
pressing on a work surface is most likely to meet: quasi-static 140 N, transient twice
that, 280 N. The torque limits are the robot's own (a URDF's effort, an MJCF's actuator
range) or, for a robot whose model gives none (the A465, the planar arms), three times the
largest torque the task's inverse dynamics needs along the reference path, per joint
(`task_torque_limits`); and never more than the drives' saturation limits
(`[actuation] torque_limit`), so that a command the drives would clip trips it.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass, field

import numpy as np

from . import validate
from .brakes import BRAKE_SLOT
from .errors import ConfigError, IncompatibleError
from .kinds import generic_on, implement
from .per_constraint import component, count
from .robots import interface as rb
from .safe_actions import SafeActionConfig, safe_torque, start_action
from .surfaces import constraint_value

# ISO/TS 15066:2016 Annex A, Table A.2, hand and fingers: quasi-static contact 140 N; the
# transient contact value is twice the quasi-static one.
ISO_15066_HAND_QUASI_STATIC = 140.0
ISO_15066_HAND_TRANSIENT = 2.0 * ISO_15066_HAND_QUASI_STATIC
TORQUE_MARGIN = 3.0  # default torque limit / the largest torque of the task's path

REASONS = ("", "non-finite", "force", "force error", "torque", "torque rate", "joint speed",
           "tracking error", "constraint residual", "contact loss", "innovation",
           "frozen encoder", "implausible sample")
(NONE, NON_FINITE, FORCE, FORCE_ERROR, TORQUE, TORQUE_RATE, JOINT_SPEED, TRACKING,
 RESIDUAL, CONTACT_LOSS, INNOVATION, FROZEN, IMPLAUSIBLE) = range(len(REASONS))

# params: the limits, whether the safe action engages the brakes (1) or not (0), then the
# torque limits (n)
(P_FORCE, P_FORCE_ERROR, P_TORQUE_RATE, P_SPEED, P_TRACKING, P_RESIDUAL, P_CONTACT_LOSS,
 P_INNOVATION, P_FROZEN, P_WINDOW, P_BRAKE) = range(11)
P_TORQUE = 11
# state: the record of the trip, the history the checks need, the brake command (1 + its
# instant; 0: none, read by `brakes.apply_brakes`), then per-joint arrays
(S_TRIPPED, S_REASON, S_TIME, S_VALUE, S_JOINT, S_SEEN, S_PHI1, S_PHI2, S_ACC_SUM,
 S_RING) = range(10)
S_BRAKE = BRAKE_SLOT
S_PHI1_2, S_PHI2_2 = 11, 12  # phi's history of a second constraint (a groove, m = 2)
S_HEAD = 13  # then y_prev, qd_hat_prev, tau_prev, q_hold, frozen motion (n each), ring

Supervisor = namedtuple("Supervisor", "params state work action")
# No supervisor where a bundle must hold arrays only (the per-step API's `native.Record`):
# `supervise` does nothing for it, as for None.
Off = namedtuple("Off", "state")


def off() -> Off:
    """A bundle that stands for no supervisor."""
    return Off(np.zeros(1))
Fault = namedtuple("Fault", "reason time value joint")
Fault.__doc__ = """A supervisor trip, as `Result.fault` and `RealtimeController.fault` give it.

Attributes
----------
reason : str
    One of `REASONS` (the check that was exceeded first).
time : float
    The control instant of the trip, s.
value : float
    The value that exceeded its limit, in the limit's unit.
joint : int
    The joint it concerns, 1-based; 0 where none.
"""


def _limit(obj, name, unit):
    value = getattr(obj, name)
    if value == "inf" or (isinstance(value, float) and value == math.inf):
        object.__setattr__(obj, name, math.inf)
        return
    validate.number(obj, name, minimum=0.0, strict=True,
                    allowed=f"allowed: a positive number ({unit}) or \"inf\" (off)")


@dataclass(frozen=True)
class SupervisorConfig:
    """The safety supervisor (module `supervisor`). enabled: "live" (default) runs it in a
    live controller (`RealtimeController`) and not in `simulate()` or sweeps; true runs it
    everywhere, false nowhere (`live_config`). Limits ("inf" switches a check off): force_limit (N, |lam_hat|; default the ISO/TS
    15066 transient value for the hand, 280 N), force_error (N, |lam_hat - lam_des|),
    torque_limit ("robot": the robot's own or three times the task's; or N m per joint),
    torque_rate (N m/s), joint_speed (rad/s, |qd_hat|), tracking_error (rad, |y - q_des|),
    constraint_residual (m, |phi(FK(y))|), contact_loss (m/s^2 RMS over `window` samples;
    "auto": 0.5 m/s^2, or 10 times the encoders' noise floor of the indicator where that is
    larger), innovation (rad), frozen_angle (rad; "auto": 5e-4 rad or 30 encoder counts).
    The safe action is `[supervisor.action]` (kinds hold, float, retract, brake)."""

    SECTION = "supervisor"

    enabled: bool | str = "live"
    force_limit: float | str = ISO_15066_HAND_TRANSIENT
    force_error: float | str = 40.0
    torque_limit: tuple | str = "robot"
    torque_rate: float | str = 2.0e4
    joint_speed: float | str = 2.0
    tracking_error: float | str = 0.1
    constraint_residual: float | str = 0.005
    contact_loss: float | str = "auto"
    window: int = 20
    innovation: float | str = 5.0e-3
    frozen_angle: float | str = "auto"
    action: SafeActionConfig = field(default_factory=SafeActionConfig)

    def __post_init__(self):
        if not (isinstance(self.enabled, bool) or self.enabled == "live"):
            raise ConfigError("supervisor.enabled", self.enabled,
                              "allowed: true, false or \"live\" (on in a RealtimeController "
                              "only)")
        for name, unit in (("force_limit", "N"), ("force_error", "N"), ("torque_rate", "N m/s"),
                           ("joint_speed", "rad/s"), ("tracking_error", "rad"),
                           ("constraint_residual", "m"), ("innovation", "rad")):
            _limit(self, name, unit)
        for name, unit in (("contact_loss", "m/s^2"), ("frozen_angle", "rad")):
            if getattr(self, name) != "auto":
                _limit(self, name, unit)
        if not (isinstance(self.torque_limit, str) and self.torque_limit == "robot"):
            if isinstance(self.torque_limit, str):
                raise ConfigError("supervisor.torque_limit", self.torque_limit,
                                  "allowed: \"robot\" or positive numbers (N m), one per joint")
            validate.numbers_list(self, "torque_limit", minimum=0.0, strict=True,
                                  allowed="allowed: \"robot\" or positive numbers (N m), one "
                                          "per joint")
        validate.integer(self, "window", minimum=1, maximum=10000)
        if not isinstance(self.action, SafeActionConfig):
            raise ConfigError("supervisor.action", self.action, "expected a table of settings")


def live_config(config, live: bool) -> SupervisorConfig:
    """config with `enabled` resolved to true or false for a live controller (live=True,
    `RealtimeController`) or a simulation (`simulate`, sweeps): "live" is on only in the
    first."""
    if isinstance(config.enabled, bool):
        return config
    import dataclasses
    return dataclasses.replace(config, enabled=bool(live))


def task_torque_limits(robot, references, surface) -> np.ndarray:
    """TORQUE_MARGIN x max over the reference path of |H qdd_des + N(q_des, qd_des) -
    J_phi^T lam_des|, per joint (the model's torque for the task), N m."""
    q, qd, qdd, lam = (references.q_des, references.qd_des, references.qdd_des,
                       references.lam_des)
    stride = max(1, len(q) // 500)  # the path is smooth: 500 poses resolve its maximum
    worst = np.zeros(robot.n)
    for k in range(0, len(q), stride):
        tau = robot.H(q[k]) @ qdd[k] + robot.N(q[k], qd[k])
        J_phi = np.atleast_2d(np.asarray(surface.J_phi(robot, q[k]), float))
        tau = tau - J_phi.T @ np.resize(np.ravel(lam[k]), J_phi.shape[0])
        worst = np.maximum(worst, np.abs(tau))
    return TORQUE_MARGIN * np.maximum(worst, 1e-3)


def torque_limits(config, robot, references, surface, drives=None) -> np.ndarray:
    """The supervisor's per-joint torque limits (see `SupervisorConfig.torque_limit`):
    "robot" takes the robot's own (or the task's, `task_torque_limits`), and no more than
    the drives' saturation limits `drives` (N m per joint, inf: none) where given."""
    n = robot.n
    if config.torque_limit != "robot":
        limits = np.asarray(config.torque_limit, float)
        if limits.shape != (n,):
            raise ConfigError("supervisor.torque_limit", list(config.torque_limit),
                              f"expected {n} numbers, one per joint")
        return limits
    own = getattr(robot, "torque_limits", lambda: None)()
    task = task_torque_limits(robot, references, surface)
    limits = task if own is None else np.where(np.isfinite(np.asarray(own, float))
                                               & (np.asarray(own, float) > 0), own, task)
    if drives is not None:  # what the drives can apply: a command beyond it saturates
        drives = np.asarray(drives, float)[:n]
        limits = np.where(np.isfinite(drives) & (drives > 0), np.minimum(limits, drives), limits)
    return limits


def _indicator_floor(sensing, robot, surface, q0, control_period) -> tuple:
    """(noise floor of the contact-loss indicator, m/s^2; one encoder count, rad) of the
    encoders: the second difference of phi(FK(y)) of a quantised (count c, uniform error of
    variance c^2 / 12) or noisy (sigma) sample has variance 6 var(phi) / T^4."""
    from .errors import nonnegative_per_joint
    n = robot.n
    counts = nonnegative_per_joint("sensing.counts_per_rev", sensing.counts_per_rev, n, "0 = off")
    count = np.where(counts > 0, 2.0 * np.pi / np.where(counts > 0, counts, 1.0), 0.0)
    sigma = np.radians(nonnegative_per_joint("sensing.noise_std_deg", sensing.noise_std_deg, n,
                                             "0 = off"))
    # per constraint (rows of J_phi); the indicator sums the constraints' accelerations
    J_phi = np.abs(np.atleast_2d(np.asarray(surface.J_phi(robot, q0), float))[:, :n])
    var_phi = float(np.sum((J_phi * count) ** 2 / 12.0 + (J_phi * sigma) ** 2))
    return math.sqrt(6.0 * var_phi) / control_period**2, float(np.max(count))


def build(config, prep, q0, p_model):
    """The supervisor's bundle for a prepared scenario (None when it is off)."""
    if config.enabled is not True:  # false, or "live" outside a live controller
        return None
    robot, surface, sc = prep.robot, prep.surface, prep.scenario
    if getattr(surface, "constraints", 1) > 2:
        raise IncompatibleError("supervisor.enabled", True,
                                f"surface '{sc.surface.kind}' has more than 2 constraints; "
                                "the supervisor watches up to 2")
    n = robot.n
    lam_max = float(np.max(prep.references.lam_des))
    if lam_max > config.force_limit:
        raise ConfigError("supervisor.force_limit", config.force_limit,
                          f"below the force profile's largest value {lam_max:.4g} N: the "
                          "supervisor would trip on the task itself")
    floor, count = _indicator_floor(sc.sensing, robot, surface, q0, sc.control_period)
    contact_loss = (max(0.5, 10.0 * floor) if config.contact_loss == "auto"
                    else float(config.contact_loss))
    frozen = (max(5e-4, 30.0 * count) if config.frozen_angle == "auto"
              else float(config.frozen_angle))
    # a controller that plans its own task (phases: it starts off the surface and decides
    # when it touches) is not following the scenario's references, which these checks
    # compare with: they are off for it (the absolute limits stay)
    own = getattr(sc.controller, "OWN_TASK", False)
    tracking, force_error, residual = ((math.inf, math.inf, math.inf) if own else
                                       (config.tracking_error, config.force_error,
                                        config.constraint_residual))
    contact_loss = math.inf if own else contact_loss
    params = np.concatenate([[config.force_limit, force_error, config.torque_rate,
                              config.joint_speed, tracking,
                              residual, contact_loss, config.innovation,
                              frozen, config.window,
                              1.0 if config.action.kind == "brake" else 0.0],
                             torque_limits(config, robot, prep.references, surface,
                                           sc.actuation.limits(n, getattr(
                                               robot, "torque_limits", lambda: None)()))])
    state = np.zeros(S_HEAD + 5 * n + config.window)
    from .robots.interface import task_sizes
    td, ps = task_sizes(robot)
    work = np.zeros(td * n + ps + n)
    action = config.action.build(robot, q0, p_model, n)
    return Supervisor(params.astype(float), state, work, action)


def fault_of(state, n) -> Fault | None:
    """The Fault recorded in a supervisor's state array.

    Parameters
    ----------
    state : ndarray or None
        The supervisor bundle's state (`Supervisor.state`); None: no supervisor.
    n : int
        The robot's number of joints.

    Returns
    -------
    Fault or None
        The trip, or None if it has not tripped.
    """
    if state is None or state[S_TRIPPED] == 0.0:
        return None
    return Fault(REASONS[int(state[S_REASON])], float(state[S_TIME]), float(state[S_VALUE]),
                 int(state[S_JOINT]))


def trip(state, reason, t, value, joint, q_hold, brake_at=None):
    """Record a trip from Python (the per-step API's refused samples); the compiled
    kernel sees it at the next instant and runs the safe action from q_hold. brake_at:
    the instant k from which the brakes are commanded (a safe action `brake`), or None."""
    if state[S_TRIPPED] != 0.0:
        return
    n = len(q_hold)
    if brake_at is not None:
        state[S_BRAKE] = brake_at + 1.0
    state[S_TRIPPED], state[S_REASON], state[S_TIME] = 1.0, REASONS.index(reason), t
    state[S_VALUE], state[S_JOINT] = value, joint
    state[S_HEAD + 3 * n:S_HEAD + 4 * n] = q_hold
    state[S_TRIPPED] = 2.0  # tripped from outside: the action's start is still to run


# --- the kernel -------------------------------------------------------------------------


@generic_on(0)
def supervise(sup, robot, surface, y, qd_hat, lam_hat, tau, q_des, lam_des, p, k, T):
    """After the control law at t_k = k T: check the limits, and once tripped overwrite tau
    with the safe action's torque (see the module's docstring). None: no supervisor."""


@implement(supervise)
def _no_supervisor(sup, robot, surface, y, qd_hat, lam_hat, tau, q_des, lam_des, p, k, T):
    return


@implement(supervise, Supervisor)
def _supervise(sup, robot, surface, y, qd_hat, lam_hat, tau, q_des, lam_des, p, k, T):
    P, S, W = sup.params, sup.state, sup.work
    n = y.shape[0]
    t = k * T
    y_prev = S[S_HEAD:S_HEAD + n]
    qd_prev = S[S_HEAD + n:S_HEAD + 2 * n]
    tau_prev = S[S_HEAD + 2 * n:S_HEAD + 3 * n]
    q_hold = S[S_HEAD + 3 * n:S_HEAD + 4 * n]
    motion = S[S_HEAD + 4 * n:S_HEAD + 5 * n]
    window = int(P[P_WINDOW])
    ring = S[S_HEAD + 5 * n:S_HEAD + 5 * n + window]
    kin = rb.at(robot, y)
    td = rb.task_dim(robot, y)
    ps = rb.pose_size(robot, y)
    x = W[td * n:td * n + ps]
    rb.tool_pose(robot, kin, y, x)
    phi = constraint_value(surface, x)
    m = count(phi)
    seen = int(S[S_SEEN])
    # the indicator's trailing window of squared normal accelerations (from k = 2 on),
    # summed over the constraints
    if seen >= 2:
        a2 = 0.0
        for r in range(m):
            a = (component(phi, r) - 2.0 * S[S_PHI1 if r == 0 else S_PHI1_2]
                 + S[S_PHI2 if r == 0 else S_PHI2_2]) / (T * T)
            a2 += a * a
        slot = seen % window
        S[S_ACC_SUM] += a2 - ring[slot]
        ring[slot] = a2
    rms = math.sqrt(max(S[S_ACC_SUM], 0.0) / min(max(seen - 1, 1), window))
    reason, value, joint = 0, 0.0, 0
    if S[S_TRIPPED] == 0.0:
        # per constraint: lam_hat, phi (floats for m = 1, tuples for m > 1) and lam_des (a
        # float, or one per constraint)
        m_des = count(lam_des)
        pressing = False
        for r in range(m_des):
            pressing = pressing or component(lam_des, r) > 0.0
        for r in range(m):
            if reason == 0 and not math.isfinite(component(lam_hat, r)):
                reason, value = NON_FINITE, component(lam_hat, r)
        for j in range(n):
            if reason == 0 and not (math.isfinite(tau[j]) and math.isfinite(qd_hat[j])):
                reason, value, joint = NON_FINITE, tau[j], j + 1
        for j in range(n):
            if reason == 0 and seen >= 1:
                e = y[j] - y_prev[j] - T * qd_prev[j]
                if abs(e) > P[P_INNOVATION]:
                    reason, value, joint = INNOVATION, e, j + 1
        for j in range(n):
            if seen >= 1 and y[j] == y_prev[j]:
                motion[j] += T * qd_prev[j]
            else:
                motion[j] = 0.0
            if reason == 0 and abs(motion[j]) > P[P_FROZEN]:
                reason, value, joint = FROZEN, motion[j], j + 1
        for r in range(m):
            if reason == 0 and abs(component(lam_hat, r)) > P[P_FORCE]:
                reason, value = FORCE, component(lam_hat, r)
        for r in range(m):
            l_d = component(lam_des, r if m_des > 1 else 0)
            if reason == 0 and l_d > 0.0 and abs(component(lam_hat, r) - l_d) > P[P_FORCE_ERROR]:
                reason, value = FORCE_ERROR, component(lam_hat, r) - l_d
        for j in range(n):
            if reason == 0 and abs(tau[j]) > P[P_TORQUE + j]:
                reason, value, joint = TORQUE, tau[j], j + 1
        for j in range(n):
            if reason == 0 and seen >= 1 and abs(tau[j] - tau_prev[j]) > P[P_TORQUE_RATE] * T:
                reason, value, joint = TORQUE_RATE, (tau[j] - tau_prev[j]) / T, j + 1
        for j in range(n):
            if reason == 0 and abs(qd_hat[j]) > P[P_SPEED]:
                reason, value, joint = JOINT_SPEED, qd_hat[j], j + 1
        for j in range(n):
            if reason == 0 and abs(y[j] - q_des[j]) > P[P_TRACKING]:
                reason, value, joint = TRACKING, y[j] - q_des[j], j + 1
        for r in range(m):
            l_d = component(lam_des, r if m_des > 1 else 0)
            if reason == 0 and l_d > 0.0 and abs(component(phi, r)) > P[P_RESIDUAL]:
                reason, value = RESIDUAL, component(phi, r)
        if reason == 0 and pressing and seen >= 2 and rms > P[P_CONTACT_LOSS]:
            reason, value = CONTACT_LOSS, rms
        if reason != 0:
            S[S_TRIPPED], S[S_REASON], S[S_TIME] = 2.0, reason, t
            S[S_VALUE], S[S_JOINT] = value, joint
            for j in range(n):  # the pose to hold: the sample, or the one predicted
                q_hold[j] = (y_prev[j] + T * qd_prev[j] if reason == INNOVATION
                             else y[j])
            if reason == FROZEN or P[P_BRAKE] != 0.0:  # stop category 0: brakes from now
                S[S_BRAKE] = k + 1.0
    if S[S_TRIPPED] == 2.0:  # the safe action starts
        start_action(sup.action, robot, surface, rb.at(robot, q_hold), q_hold, W)
        S[S_TRIPPED] = 1.0
        kin = rb.at(robot, y)  # at y again, for the safe action and the caller's kernels
    for r in range(m):
        if r == 0:
            S[S_PHI2] = S[S_PHI1]
            S[S_PHI1] = component(phi, r)
        else:
            S[S_PHI2_2] = S[S_PHI1_2]
            S[S_PHI1_2] = component(phi, r)
    S[S_SEEN] = seen + 1
    for j in range(n):
        y_prev[j] = y[j]
        qd_prev[j] = qd_hat[j]
    if S[S_TRIPPED] != 0.0:
        if S[S_REASON] == FROZEN:  # the samples are stale: no feedback from them; the
            for j in range(n):     # drives' torque is removed, the brakes hold the arm
                tau[j] = 0.0
        else:
            safe_torque(sup.action, robot, kin, y, qd_hat, p, q_hold, t - S[S_TIME], W,
                        tau)
        for j in range(n):
            if not math.isfinite(tau[j]):
                tau[j] = 0.0
    for j in range(n):
        tau_prev[j] = tau[j]
