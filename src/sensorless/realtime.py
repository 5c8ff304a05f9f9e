"""Per-step API: a scenario's observer + controller for a real control loop.

    ctrl = RealtimeController(scenarios.load("paper-fig2-3"))
    ctrl.warm_up()                               # compile and exercise; the state is untouched
    ctrl.start(read_encoders())                  # optional: observer from the first measurement
    for k in range(ctrl.n_steps):                # every T seconds, in your real-time loop
        try:
            tau = ctrl.step(k * ctrl.control_period, read_encoders())
        except ImplausibleSample:                # a glitched sample: nothing changed,
            tau = ctrl.miss(k * ctrl.control_period)   # hold the last torque over the period
        send_torque(tau)                         # copy it if you keep it: see `step`

Or as a robot controller, with targets given while it runs and no end time:

    ctrl = RealtimeController(scenario, references="online").warm_up()
    ctrl.set_target(position=0.3, duration=1.0)   # the tool 0.3 m along the surface in 1 s
    ctrl.set_target(force=20.0, force_rate=50.0)  # press 20 N, changing at 50 N/s
    tau = ctrl.step(t, read_encoders())           # as above; timing faults raise TimingError

The references come from a reference source (`reference_sources`): the scenario's
precomputed path, or (`reference_online`) targets turned into joint references on line,
by the posture-optimal inverse kinematics one period ahead; memory O(1) in run time.

Each call runs steps 2-4 of the closed loop (`loop.control_step`: observe, control, advance
the observer) on the angles you measured, with the same compiled kernel `simulate` uses,
and then step 5's drive model (`actuation.actuate`: the scenario's torque limits and
quantisation), so that fed with the plant's samples it reproduces `simulate` bit for bit:
`tau_commanded` is simulate's `tau`, the returned torque its `tau_applied`. The scenario's
sensing model is not applied: `q_measured` is what your encoders give.

Guarantees of `step` (all checked inside the one compiled call; a refused call changes
nothing, so the same instant can be retried or declared missed):
- the sample is plausible: finite, within the robot's joint limits widened by `q_margin`
  (0.1 rad unless given), and no joint moved faster than `max_joint_speed` (the
  scenario's plant.max_joint_speed unless given) since the last sample; else
  `ImplausibleSample` (a ConfigError naming q_measured);
- the torque it returns is finite and within the torque limits: `saturation="clip"` (the
  default) applies the scenario's actuation.torque_limit as the drives would and counts
  the saturated joints (`saturated`); `saturation="refuse"` raises DivergenceError for a
  commanded torque beyond a limit instead. A non-finite torque or estimate always raises
  DivergenceError naming the quantity and its value. No NaN ever comes out.

A call at the wrong time (not the next control instant, past the end) raises
`TimingError` (a ConfigError naming t) and changes nothing.

Missed samples: `miss(t)` declares that the sample of instant t did not arrive (or was
refused). The drives hold the last torque over [t, t + T) - what they do when a loop
misses its deadline - and the observer is propagated across the period with that torque
and the last good sample held; the controller's own integrators (p_hat, the force
integral) hold too. Skipping an instant without declaring it is refused.

Safety supervisor: with the scenario's `[supervisor]` enabled, `step` runs it after the
control law in the same compiled call (`supervisor`): once a limit is exceeded the returned
torque is the safe action's, and `fault` says why and when. A sample `step` refuses trips it
too ("implausible sample"); declare that instant missed as usual.

Budget: with `budget` (s) given, each `step` is timed (two clock reads, ~0.2 us) and a call
longer than the budget is counted (`overruns`, `worst_call_s`) and, by `on_overrun`,
also warned about ("warn") or raised as an error after its torque is computed ("raise",
BudgetOverrun carrying the torque).

A call allocates no arrays and runs one compiled function: the state lives in one
preallocated buffer and in the kinds' bundles, which the compiled call reaches from one
address (`native.Record`: numba's dispatch would type and unbox every array of them at
every call, which cost more than the step itself); the torque and the estimates are
read-only views into the buffer. A controller cannot be copied or pickled.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings

from collections import namedtuple

import numpy as np
from numba import njit, types

from . import observers
from .actuation import actuate
from .borrow import borrowed
from .errors import ConfigError, DivergenceError, IncompatibleError, SensorlessError, TimingError
from .kinds import NO_NRT
from .loop import Estimates, control_step, observer_model
from .native import Record, entry_point, load
from .observers import advance
from . import reference_online as online
from .reference_sources import UNBOUNDED, precomputed, reference_row, reference_steps, reference_update
from .robots import interface as rb
from .surfaces import constraint_jacobian, constraint_value, normal
from .simulate import loop_arguments, prepare

# Status codes of the compiled kernels, turned into exceptions by `_reject`.
_OK = 0
_NON_FINITE = 1
_OFF_GRID = 2
_BACKWARDS = 3
_SKIPPED = 4
_PAST_END = 5
_OUT_OF_LIMITS = 6
_JUMP = 7
_TAU_NON_FINITE = 8
_TAU_LIMIT = 9
_ESTIMATE_NON_FINITE = 10
_NOTHING_TO_HOLD = 11
_BAD_SHAPE = 12
_REFERENCE = 13

# Header of the integer index array; the segment bounds of `buffer` follow it.
(_OBS_KIND, _OBS_MODEL, _CTRL_KIND, _CHANGE_STEP, _LAST_K, _N_P, _LAST_SAMPLE_K, _REFUSE,
 _BAD, _STATE_START, _STATE_END, _BACKUP_START, _SATURATED) = range(13)
_HEADER = 13
# Parameters, then the mutable state (contiguous, so that one copy backs it up), its
# backup. The observer's and controller's own state is in their bundles (`Kinds`), backed
# up alongside.
# "refused": the value a refused call computed (the state itself is restored).
_PARAMS = ("period", "q_low", "q_high", "max_step", "actuation", "tau_bound", "refused")
_STATE = ("y", "qd_hat", "z_hat", "tau_cmd", "tau", "p_hat", "lam_hat")
_SEGMENTS = _PARAMS + _STATE + ("backup",)
(S_PERIOD, S_Q_LOW, S_Q_HIGH, S_MAX_STEP, S_ACTUATION, S_TAU_BOUND, S_REFUSED, S_Y, S_QD_HAT,
 S_Z_HAT, S_TAU_CMD, S_TAU, S_P_HAT, S_LAM_HAT, S_BACKUP) = range(len(_SEGMENTS))

# The kinds' bundles one step uses, and backups of the observer's and controller's state.
# supervisor: the safety supervisor's bundle (`supervisor`; `supervisor.Off` when off)
Kinds = namedtuple("Kinds", "robot surface observer observer_model controller obs_backup "
                            "ctrl_backup supervisor")

Q_MARGIN = 0.1  # rad beyond the joint limits before a sample is implausible (~5.7 deg)


SurfaceTerms = namedtuple("SurfaceTerms", "phi J_phi normal")
SurfaceTerms.__doc__ = """The surface at a pose (`RealtimeController.surface_at`).

Parameters
----------
phi : float
    The constraint value, m (> 0 on the robot's side, 0 on the surface).
J_phi : ndarray, shape (n,)
    The constraint gradient J_phi(q) = n^T J(q) (eq. 4), m/rad.
normal : ndarray, shape (3,)
    The unit normal in task coordinates, pointing to the robot's side.
"""


@njit(cache=True)
def _surface_terms(robot, surface, q, x, J, J_phi, n_vec):
    """phi at q (returned); J_phi = n^T J (eq. 4) and the unit normal into J_phi, n_vec."""
    kin = rb.at(robot, q)
    rb.tool_pose(robot, kin, q, x)
    rb.jacobian(robot, kin, q, J)
    n_vec[0], n_vec[1], n_vec[2] = normal(surface, x)
    constraint_jacobian(surface, x, J, J_phi)
    return constraint_value(surface, x)


def _finite_vector(field, value, size, unit):
    """value as `size` finite floats, or a ConfigError naming the field."""
    try:
        array = np.asarray(value, float).reshape(-1)
    except (TypeError, ValueError):
        array = None
    if array is None or array.size != size or not np.all(np.isfinite(array)):
        what = "a finite number" if size == 1 else f"{size} finite numbers"
        raise ConfigError(field, value, f"allowed: {what}, {unit}")
    return array


def _periods(field, duration, rate_field, rate, distance, T):
    """The periods a move of `distance` takes: by its duration (s) or its mean rate."""
    if duration is not None and rate is not None:
        raise ConfigError(rate_field, rate, f"give {field} or {rate_field}, not both")
    for name, value in ((field, duration), (rate_field, rate)):
        if value is not None and not (isinstance(value, (int, float)) and not isinstance(value, bool)
                                      and math.isfinite(value) and value >= 0):
            raise ConfigError(name, value, "allowed: a finite number >= 0")
    if rate is not None:
        if rate == 0:
            raise ConfigError(rate_field, rate, "allowed: a positive rate")
        duration = distance / rate
    return 0 if not duration else max(1, int(math.ceil(duration / T - 1e-9)))


class ImplausibleSample(ConfigError):
    """A measured sample the controller refuses; nothing changed.

    Raised by `RealtimeController.step` for a sample that is non-finite, outside the joint
    limits plus the margin, or a jump faster than the speed limit. A ConfigError: its
    ``field`` is ``"q_measured"``. Declare the instant missed with
    `RealtimeController.miss` to hold the last torque.
    """


class BudgetOverrun(SensorlessError):
    """A `step` took longer than its budget (on_overrun="raise"); `tau` holds its torque.

    Parameters
    ----------
    elapsed : float
        How long the call took, s.
    budget : float
        The budget, s.
    tau : ndarray, shape (n,)
        The torque the call computed, N m (the read-only buffer `step` returns).
    """

    def __init__(self, elapsed, budget, tau):
        self.elapsed, self.budget, self.tau = elapsed, budget, tau
        super().__init__(f"step: took {elapsed * 1e6:.1f} us; the budget is {budget * 1e6:.1f} us")


@njit(cache=True, inline="always")  # inlined: a kernel without NRT returns no view
def _segment(buffer, index, i):
    """Segment i of buffer (a view)."""
    return buffer[index[_HEADER + 2 * i]:index[_HEADER + 2 * i + 1]]


@njit(cache=True, inline="always")
def _check_time(t, buffer, index, n_steps):
    """The status of t against the next control instant k T (k = last + 1), and k."""
    T = _segment(buffer, index, S_PERIOD)[0]
    k = index[_LAST_K] + 1
    if not abs(t - k * T) <= 1e-6 * T:
        if t < k * T:
            return _BACKWARDS, k
        if abs(t / T - math.floor(t / T + 0.5)) <= 1e-6:
            return _SKIPPED, k
        return _OFF_GRID, k
    if k >= n_steps:
        return _PAST_END, k
    return _OK, k


@njit(cache=True, inline="always")
def _copy(src, dst):
    for i in range(src.shape[0]):
        dst[i] = src[i]


@njit(cache=True, inline="always")
def _backup(buffer, index, kinds, restore):
    """Back up (restore=False) or restore the mutable state: the state segments of buffer,
    the observer's and the controller's state. Element loops, not slice assignments: numba
    copies a slice assigned from an overlapping array (the same buffer) through a
    temporary it allocates."""
    a, b, c = index[_STATE_START], index[_STATE_END], index[_BACKUP_START]
    obs_state, ctrl_state = kinds.observer.state, kinds.controller.state
    obs_backup, ctrl_backup = kinds.obs_backup, kinds.ctrl_backup
    if restore:
        for i in range(b - a):
            buffer[a + i] = buffer[c + i]
        _copy(obs_backup, obs_state)
        _copy(ctrl_backup, ctrl_state)
    else:
        for i in range(b - a):
            buffer[c + i] = buffer[a + i]
        _copy(obs_state, obs_backup)
        _copy(ctrl_state, ctrl_backup)


@njit(cache=True)
def _realtime_step(t, q_measured, address, state):
    """`step` in one compiled call: `_step` on the controller's arrays, loaded from its
    `native.Record` at address (state: the record's type); returns a status code."""
    buffer, index, source, kinds = load(address, state)
    return _step(t, borrowed(q_measured), buffer, index, source, kinds)


@njit(**NO_NRT)
def _step(t, q_measured, buffer, index, source, kinds):
    """One control instant t_k = k T of the per-step API; returns a status code.

    In this order: (1) check the sample and the time (`_check_sample`; nothing changes on
    a refusal); (2) the references at t_k from the reference source (`reference_sources`:
    the precomputed path, or streamed targets); (3) observe and control
    (`loop.control_step`); (4) check the torque and the estimates (`_check_output`),
    restoring the state if they fail; (5) the drive model. Compiled without reference
    counting (`kinds.NO_NRT`): its arrays are borrowed and it allocates nothing.
    """
    status, k = _check_sample(t, q_measured, buffer, index, reference_steps(source))
    if status != _OK:
        return status
    y = _segment(buffer, index, S_Y)
    n = y.shape[0]
    T = _segment(buffer, index, S_PERIOD)[0]
    _backup(buffer, index, kinds, False)
    ctrl_state = kinds.controller.state
    n_p = index[_N_P]
    qd_hat = _segment(buffer, index, S_QD_HAT)
    z_hat = _segment(buffer, index, S_Z_HAT)
    tau_cmd = _segment(buffer, index, S_TAU_CMD)
    p_hat = _segment(buffer, index, S_P_HAT)
    for j in range(n):
        y[j] = q_measured[j]  # ideal sensing in `simulate` copies q(t_k) the same way
    if reference_update(source, kinds.robot, kinds.surface, k, T, y):
        _backup(buffer, index, kinds, True)
        return _REFERENCE
    q_des, qd_des, qdd_des, lam_des, x_des = reference_row(source, k)
    after = 1 if k >= index[_CHANGE_STEP] else 0
    p_model = observer_model(kinds.observer_model, after, ctrl_state)
    for c in range(n_p):  # the p_hat tau_k is computed with, as simulate logs it
        p_hat[c] = ctrl_state[c] if c < ctrl_state.shape[0] else 0.0
    lam_hat = control_step(kinds.robot, kinds.surface, kinds.observer, kinds.controller,
                           p_model, y, q_des, qd_des, qdd_des, lam_des, T,
                           Estimates(qd_hat, z_hat, tau_cmd), kinds.supervisor, k)
    _segment(buffer, index, S_LAM_HAT)[0] = lam_hat
    status = _check_output(buffer, index, tau_cmd, qd_hat, lam_hat)
    if status != _OK:
        _backup(buffer, index, kinds, True)
        return status
    index[_SATURATED] = actuate(_segment(buffer, index, S_ACTUATION), tau_cmd,
                                _segment(buffer, index, S_TAU))
    index[_LAST_K] = k
    index[_LAST_SAMPLE_K] = k
    return _OK


@njit(cache=True, inline="always")
def _check_sample(t, q_measured, buffer, index, n_steps):
    """(status, k): q_measured's length, t (the next control instant) and q_measured
    (finite, within the widened joint limits, no jump beyond max_step per elapsed period),
    before anything changes."""
    y = _segment(buffer, index, S_Y)
    n = y.shape[0]
    if q_measured.shape[0] != n:
        return _BAD_SHAPE, 0
    status, k = _check_time(t, buffer, index, n_steps)
    if status != _OK:
        return status, k
    q_low = _segment(buffer, index, S_Q_LOW)
    q_high = _segment(buffer, index, S_Q_HIGH)
    last = index[_LAST_SAMPLE_K]
    max_step = _segment(buffer, index, S_MAX_STEP)[0] * (k - last)
    for j in range(n):
        value = q_measured[j]
        index[_BAD] = j
        if not math.isfinite(value):
            return _NON_FINITE, k
        if not q_low[j] <= value <= q_high[j]:
            return _OUT_OF_LIMITS, k
        if last >= 0 and not abs(value - y[j]) <= max_step:
            return _JUMP, k
    return _OK, k


@njit(cache=True, inline="always")
def _check_output(buffer, index, tau_cmd, qd_hat, lam_hat):
    """The status of what the control law computed: a finite torque and estimates, and
    (saturation="refuse") a torque within the bound; the offending value into "refused"."""
    n = tau_cmd.shape[0]
    bound = _segment(buffer, index, S_TAU_BOUND)
    refused = _segment(buffer, index, S_REFUSED)
    for j in range(n):
        index[_BAD] = j
        if not math.isfinite(tau_cmd[j]):
            refused[0] = tau_cmd[j]
            return _TAU_NON_FINITE
        if not (math.isfinite(qd_hat[j]) and math.isfinite(lam_hat)):
            refused[0] = qd_hat[j]
            if math.isfinite(qd_hat[j]):
                index[_BAD] = n  # lam_hat
                refused[0] = lam_hat
            return _ESTIMATE_NON_FINITE
        if index[_REFUSE] and abs(tau_cmd[j]) > bound[j]:
            refused[0] = tau_cmd[j]
            return _TAU_LIMIT
    return _OK


@njit(cache=True)
def _realtime_miss(t, address, state):
    """Declare instant t = k T missed: the observer advances over [t_k, t_k+1) with the last
    good sample and the held commanded torque; the controller holds. Returns a status.
    The controller's arrays are loaded from its record at address, as in `_realtime_step`."""
    buffer, index, source, kinds = load(address, state)
    status, k = _check_time(t, buffer, index, reference_steps(source))
    if status != _OK:
        return status
    if index[_LAST_SAMPLE_K] < 0:
        return _NOTHING_TO_HOLD
    _backup(buffer, index, kinds, False)
    T = _segment(buffer, index, S_PERIOD)[0]
    y = _segment(buffer, index, S_Y)
    obs_state = kinds.observer.state
    ctrl_state = kinds.controller.state
    after = 1 if k >= index[_CHANGE_STEP] else 0
    p_model = observer_model(kinds.observer_model, after, ctrl_state)
    advance(kinds.observer, kinds.robot, rb.at(kinds.robot, y), y,
            _segment(buffer, index, S_TAU_CMD), p_model, T)
    for i in range(obs_state.shape[0]):
        if not math.isfinite(obs_state[i]):
            index[_BAD] = i
            _segment(buffer, index, S_REFUSED)[0] = obs_state[i]
            _backup(buffer, index, kinds, True)
            return _ESTIMATE_NON_FINITE
    index[_LAST_K] = k
    return _OK


_FLOAT64 = np.dtype(np.float64)
_SAMPLE = types.Array(types.float64, 1, "A")  # q_measured as the step's entry point takes it
_ENTRIES = {}


def _entries(state):
    """The compiled entry points of `_realtime_step` and `_realtime_miss` for a record of
    numba type `state` (a TypeRef); looked up once per process and type."""
    if state not in _ENTRIES:
        _ENTRIES[state] = (entry_point(_realtime_step, (types.float64, _SAMPLE, types.intp, state)),
                           entry_point(_realtime_miss, (types.float64, types.intp, state)))
    return _ENTRIES[state]


def _supervisor_off():
    from .supervisor import off
    return off()


def _copied(item):
    """A bundle (namedtuple) with copies of its arrays; an array copied; else as is."""
    if isinstance(item, np.ndarray):
        return item.copy()
    if isinstance(item, tuple) and hasattr(item, "_fields"):
        return type(item)(*[_copied(value) for value in item])
    return item


def _read_only(array):
    view = array.view()
    view.flags.writeable = False
    return view


def _per_joint(field, values, n, default, unit):
    """`values` (a number or n numbers, > 0, inf allowed) as a float array; None: default."""
    if values is None:
        return np.asarray(default, float)
    try:
        array = np.broadcast_to(np.asarray(values, float), (n,)).copy()
    except (TypeError, ValueError):
        array = None
    if array is None or not np.all(array > 0) or np.any(np.isnan(array)):
        many = f" or {n} of them" if n > 1 else ""
        raise ConfigError(field, values, f"allowed: a positive number{many} ({unit})")
    return array


class RealtimeController:
    """The observer and controller of a scenario, one control instant per `step` call.

    Built from the scenario's observer, controller, surface, trajectory, force profile and
    actuation (validated as `simulate` validates them). Calls come at consecutive control
    instants t_k = k T, k = 0, 1, ..., n_steps - 1, each either `step` (a sample) or `miss`
    (no sample). Fed with the plant's samples it reproduces `simulate` bit for bit. Not
    thread-safe: one object per control loop; it cannot be copied or pickled.

    Parameters
    ----------
    scenario : Scenario
        Whose observer, controller, references and drive model to run.
    q_margin : float, optional
        How far beyond the robot's joint limits a sample may lie, rad (default 0.1).
    max_joint_speed : float, optional
        The fastest a joint may have moved between two samples, rad/s (default: the
        scenario's ``plant.max_joint_speed``).
    torque_limit : array_like, shape (n,), optional
        Per-joint limit, N m (default: the scenario's ``actuation.torque_limit``; none there
        means unlimited).
    saturation : {"clip", "refuse"}, optional
        ``"clip"`` (default) the returned torque to the limit, as the drives would, counting
        the saturated joints; ``"refuse"`` a commanded torque beyond it (DivergenceError).
    budget : float, optional
        Time budget of one `step` call, s (None, the default: calls are not timed).
    on_overrun : {"count", "warn", "raise"}, optional
        What a call over the budget does besides being counted in ``overruns``.
    references : {"precomputed", "online"}, optional
        Where the references come from (`reference_sources`): ``"precomputed"`` (the
        default) the scenario's path, computed before the first step; ``"online"``
        targets given while it runs (`set_target`), starting at rest at the scenario's
        start pose and force, turned into joint references on line, one period ahead.
    duration : float, optional
        How long the controller runs, s. Precomputed: the scenario's duration unless
        given (its path is computed for it); online: no end unless given (memory does
        not grow with it).

    Raises
    ------
    ConfigError
        The scenario or an argument is refused (one line: field, value, what is allowed).
    """

    def __init__(self, scenario, *, q_margin=Q_MARGIN, max_joint_speed=None, torque_limit=None,
                 saturation="clip", budget=None, on_overrun="count", references="precomputed",
                 duration=None):
        if scenario.observer.READS_TRUTH:
            raise ConfigError("observer.kind", scenario.observer.kind,
                              "the per-step API needs an observer that works from joint "
                              "angles: one of " + ", ".join(
                                  k for k, v in observers.REGISTRY.items() if not v.READS_TRUTH))
        if saturation not in ("clip", "refuse"):
            raise ConfigError("saturation", saturation, "allowed: 'clip' or 'refuse'")
        if on_overrun not in ("count", "warn", "raise"):
            raise ConfigError("on_overrun", on_overrun, "allowed: 'count', 'warn' or 'raise'")
        if budget is not None and not (isinstance(budget, (int, float)) and not isinstance(budget, bool)
                                       and math.isfinite(budget) and budget > 0):
            raise ConfigError("budget", budget, "allowed: a positive number of seconds, or None")
        if not (isinstance(q_margin, (int, float)) and math.isfinite(q_margin) and q_margin >= 0):
            raise ConfigError("q_margin", q_margin, "allowed: a finite number of rad >= 0")
        if references not in ("precomputed", "online"):
            raise ConfigError("references", references, "allowed: 'precomputed' or 'online'")
        if duration is not None and not (isinstance(duration, (int, float))
                                         and not isinstance(duration, bool)
                                         and math.isfinite(duration) and duration > 0):
            raise ConfigError("duration", duration, "allowed: a positive number of seconds, "
                                                    "or None")
        if duration is not None and references == "precomputed":
            scenario = dataclasses.replace(scenario, duration=float(duration))
        # a live controller runs the safety supervisor unless the scenario switches it off
        from .supervisor import live_config
        scenario = dataclasses.replace(scenario, supervisor=live_config(scenario.supervisor,
                                                                       True))
        prep = prepare(scenario)
        if getattr(prep.surface, "constraints", 1) != 1:
            raise IncompatibleError("surface.kind", scenario.surface.kind,
                                    "the per-step API has one force (m = 1); allowed: a surface "
                                    "kind with one constraint")
        args = loop_arguments(prep, keep=False)
        plant, observer, controller = args.plant, args.observer, args.controller
        q_des, qd_des, qdd_des, lam_des, x_des = args.references
        n, n_p = q_des.shape[1], plant.p_schedule.shape[1]
        robot = prep.robot
        self.scenario = scenario
        self.robot = robot
        self.control_period = T = float(plant.control_period)
        self.references = references
        if references == "online":
            steps = UNBOUNDED if duration is None else int(round(duration / T)) + 1
            self._source = online.online(robot, q_des[0], x_des[0], float(lam_des[0]),
                                         steps=steps)
        else:
            self._source = precomputed(args.references)
        self.n_steps = steps if references == "online" else len(q_des)
        speed = _per_joint("max_joint_speed", max_joint_speed, 1,
                           scenario.plant.max_joint_speed, "rad/s")
        actuation = np.array(plant.actuation, float)
        limit = _per_joint("torque_limit", torque_limit, n, actuation[:n], "N m")
        actuation[:n] = limit
        self._torque_limit = _read_only(limit)
        self.saturation = saturation
        contents = {
            "period": [T], "q_low": robot.q_min - q_margin, "q_high": robot.q_max + q_margin,
            "max_step": [float(np.min(speed)) * T], "actuation": actuation, "tau_bound": limit,
            "refused": [0.0],
            "y": np.zeros(n), "qd_hat": np.zeros(n), "z_hat": np.zeros(n),
            "tau_cmd": np.zeros(n), "tau": np.zeros(n), "p_hat": np.zeros(n_p),
            "lam_hat": [0.0],
        }
        self._kinds = Kinds(args.robot, args.surface, observer, args.observer_model, controller,
                            np.zeros(len(observer.state)), np.zeros(len(controller.state)),
                            _supervisor_off() if args.supervisor is None else args.supervisor)
        self._initial_kinds = (observer.state.copy(), controller.state.copy(),
                               self._kinds.supervisor.state.copy())
        contents["backup"] = np.zeros(sum(len(contents[name]) for name in _STATE))
        sizes = [len(contents[name]) for name in _SEGMENTS]
        bounds = np.concatenate([[0], np.cumsum(sizes)])
        self._buffer = np.concatenate([np.asarray(contents[name], float) for name in _SEGMENTS])
        self._index = np.zeros(_HEADER + 2 * len(_SEGMENTS), dtype=np.int64)
        change_step = plant.change_step if plant.change_step < len(q_des) else self.n_steps
        self._index[[_CHANGE_STEP, _LAST_K, _N_P, _LAST_SAMPLE_K, _REFUSE]] = (
            change_step, -1, n_p, -1, saturation == "refuse")
        self._index[[_STATE_START, _STATE_END, _BACKUP_START]] = (
            bounds[S_Y], bounds[S_LAM_HAT + 1], bounds[S_BACKUP])
        self._index[_HEADER::2] = bounds[:-1]
        self._index[_HEADER + 1::2] = bounds[1:]
        self._initial = (self._buffer.copy(), self._index.copy())
        # an online source's state, to reset it (a precomputed one is never written)
        self._initial_source = _copied(self._source) if references == "online" else None
        self._start_pose = _read_only(plant.q.copy())
        self._n = n
        self._task_dim, self._pose_size = rb.task_sizes(robot)
        view = {name: self._buffer[bounds[i]:bounds[i + 1]] for i, name in enumerate(_SEGMENTS)}
        self._tau = _read_only(view["tau"])
        self._tau_cmd = _read_only(view["tau_cmd"])
        self._qd_hat = _read_only(view["qd_hat"])
        self._p_hat = _read_only(view["p_hat"])
        self._lam_hat = view["lam_hat"]
        self._obs_state = observer.state
        # the arrays every call uses, reached by the kernels from one address (`native`)
        self._record = Record((self._buffer, self._index, self._source, self._kinds))
        self._address = self._record.address
        self._step_entry, self._miss_entry = self._first_step, self._first_miss
        self._sample = np.zeros(n)
        self._obs_build = scenario.observer.build
        self._prep = prep
        self.budget = None if budget is None else float(budget)
        self._budget_ns = None if budget is None else budget * 1e9
        self.on_overrun = on_overrun
        self.overruns = 0
        self.missed = 0
        self.worst_call_s = 0.0

    # --- the loop ---------------------------------------------------------------------------

    def step(self, t, q_measured):
        """The torque for the drives at control instant t from the measured joint angles.

        Runs the observer and controller (steps 2-4 of the closed loop) and the drive model in
        one compiled call. Every refusal leaves the controller's state as before the call, so
        the instant can be retried or declared missed.

        Parameters
        ----------
        t : float
            The control instant t_k = k T, s: the next one after the last call.
        q_measured : array_like, shape (n,)
            The measured joint angles, rad (fastest as a float64 numpy array).

        Returns
        -------
        ndarray, shape (n,)
            The torque, N m, after the drive model (saturation, quantisation); a read-only view
            of a buffer the next call overwrites: send it, or copy it to keep it.
            `tau_commanded` is the controller's own torque.

        Raises
        ------
        ImplausibleSample
            q_measured is not n plausible angles (non-finite, beyond the limits, a jump).
        TimingError
            t is not the next control instant, or past the end (a ConfigError).
        ConfigError
            Online references: the target's pose is out of reach (the IK did not converge).
        DivergenceError
            A non-finite torque or estimate, or (``saturation="refuse"``) a torque beyond the limit.
        """
        if self._budget_ns is not None:
            return self._timed_step(t, q_measured)
        # the body is repeated in _timed_step on purpose: one Python call less per step
        # (the per-call latency is a benchmark target), so keep the two in step. The
        # entry point trusts its argument types: q must be a 1-d float64 array (its
        # length, layout and values are checked in the compiled call), t a float.
        q = q_measured
        if not (type(q) is np.ndarray and q.dtype is _FLOAT64 and q.ndim == 1):
            q = self._as_sample(q_measured)
        if type(t) is not float:
            t = self._as_time(t)
        status = self._step_entry(t, q, self._address, None)
        if status:
            self._reject(status, t, q)
        return self._tau

    def _timed_step(self, t, q_measured):
        clock = time.perf_counter_ns
        start = clock()
        q = q_measured
        if not (type(q) is np.ndarray and q.dtype is _FLOAT64 and q.ndim == 1):
            q = self._as_sample(q_measured)
        if type(t) is not float:
            t = self._as_time(t)
        status = self._step_entry(t, q, self._address, None)
        if status:
            self._reject(status, t, q)
        elapsed = clock() - start
        if elapsed > self._budget_ns:
            self._overrun(elapsed * 1e-9)
        return self._tau

    def miss(self, t):
        """Declare the sample of instant t missed (or refused): the drives hold the last torque.

        The observer is propagated over [t, t + T) with the last good sample and the held
        torque; the controller's integrators hold.

        Parameters
        ----------
        t : float
            The control instant, s: the next one after the last call.

        Returns
        -------
        ndarray, shape (n,)
            The held torque, N m (the same read-only buffer `step` returns).

        Raises
        ------
        TimingError
            Before the first sample (there is no torque to hold), or t is not the next instant.
        """
        if type(t) is not float:
            t = self._as_time(t)
        status = self._miss_entry(t, self._address, None)
        if status:
            self._reject(status, t, None)
        self.missed += 1
        return self._tau

    # The compiled entry points are looked up (compiled, or loaded from numba's cache) at
    # the first call or at warm_up, then bound: no check per call.
    def _first_step(self, t, q, address, state):
        self._bind()
        return self._step_entry(t, q, address, state)

    def _first_miss(self, t, address, state):
        self._bind()
        return self._miss_entry(t, address, state)

    def _bind(self):
        self._step_entry, self._miss_entry = _entries(self._record.type_ref)

    def start(self, q_measured):
        """Reset, and start the observer from measured angles instead of the scenario's start pose.

        The observer's position states become q_measured, its velocity and disturbance states
        zero. The next call is then ``step(0.0, ...)``.

        Parameters
        ----------
        q_measured : array_like, shape (n,)
            The first measured joint angles, rad (checked as `step` checks a sample).

        Raises
        ------
        ImplausibleSample
            The sample is not n plausible angles.
        """
        q = np.array(self._as_sample(q_measured))
        self.reset()
        low, high = self._segment_view(S_Q_LOW), self._segment_view(S_Q_HIGH)
        for j in range(self._n):
            if not math.isfinite(q[j]):
                self._reject(_NON_FINITE, 0.0, q, joint=j)
            if not low[j] <= q[j] <= high[j]:
                self._reject(_OUT_OF_LIMITS, 0.0, q, joint=j)
        sc = self.scenario
        self._obs_state[:] = self._obs_build(self.robot, self.control_period, q).state

    def reset(self):
        """Back to the state right after construction (time before t = 0, counters zero)."""
        self._buffer[:] = self._initial[0]
        self._index[:] = self._initial[1]
        self._kinds.observer.state[:] = self._initial_kinds[0]
        self._kinds.controller.state[:] = self._initial_kinds[1]
        self._kinds.supervisor.state[:] = self._initial_kinds[2]
        if self._initial_source is not None:
            for now, initial in zip(self._source, self._initial_source):
                now[...] = initial
        self.overruns = 0
        self.missed = 0
        self.worst_call_s = 0.0

    def warm_up(self, calls=100):
        """Compile (if needed) and exercise the compiled kernels on a copy of the state.

        Runs `calls` steps, including a missed sample and a refused one, so that the first real
        call is as fast as the others. The controller's own state is not touched.

        Parameters
        ----------
        calls : int, optional
            How many control instants to run (default 100).

        Returns
        -------
        RealtimeController
            This controller, for chaining: ``ctrl = RealtimeController(s).warm_up()``.
        """
        record = self._scratch_record()
        step, miss = _entries(record.type_ref)  # the controller's own (a test checks)
        self._bind()
        T = self.control_period
        start = np.ascontiguousarray(self._start_pose, dtype=float)
        for k in range(min(calls, self.n_steps)):
            q = start
            if self.references == "precomputed" and k > 0:
                q = np.ascontiguousarray(self._source.q_des[k])
            if k == 2:
                miss(k * T, record.address, None)
            else:
                step(k * T, q, record.address, None)
        step(0.0, start, record.address, None)  # a refused call
        return self

    def _scratch_record(self):
        """A record of copies of the controller's arrays in their initial state."""
        buffer, index = self._initial[0].copy(), self._initial[1].copy()
        kinds = Kinds(*[_copied(item) for item in self._kinds])
        kinds.observer.state[:] = self._initial_kinds[0]
        kinds.controller.state[:] = self._initial_kinds[1]
        kinds.supervisor.state[:] = self._initial_kinds[2]
        source = self._source if self._initial_source is None else _copied(self._initial_source)
        return Record((buffer, index, source, kinds))

    # --- references and estimates ------------------------------------------------------------

    def _instant(self, t):
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise ConfigError("t", t, "allowed: a time in s") from None
        k = t / self.control_period
        if self.references == "online":  # only the last instant's row is kept
            last = int(self._index[_LAST_K])
            if not (last >= 0 and math.isfinite(k) and abs(k - last) <= 1e-6):
                now = "no step yet" if last < 0 else f"t = {last * self.control_period:.6g} s"
                raise ConfigError("t", t, "allowed: the last instant stepped (online "
                                          f"references keep only it): {now}")
            return last
        if not (math.isfinite(k) and abs(k - round(k)) <= 1e-6 and 0 <= round(k) < self.n_steps):
            raise ConfigError("t", t, f"allowed: a control instant k * {self.control_period:g} s, "
                                      f"0 <= k < {self.n_steps}")
        return int(round(k))

    def _row(self, t):
        """(q_des, qd_des, qdd_des, lam_des, x_des) at instant t (copies)."""
        k = self._instant(t)
        src = self._source
        if self.references == "online":
            return (src.row_q.copy(), src.row_qd.copy(), src.row_qdd.copy(),
                    float(src.row_lam[0]), src.poses[k % 3].copy())
        return (src.q_des[k].copy(), src.qd_des[k].copy(), src.qdd_des[k].copy(),
                float(src.lam_des[k]), np.array(src.x_des[k]))

    def q_des(self, t) -> np.ndarray:
        """The desired joint angles q_d(t) at a control instant.

        Parameters
        ----------
        t : float
            A control instant, s (online references: the last one stepped).

        Returns
        -------
        ndarray, shape (n,)
            q_d(t), rad (a copy).
        """
        return self._row(t)[0]

    def qd_des(self, t) -> np.ndarray:
        """The desired joint velocities at a control instant.

        Parameters
        ----------
        t : float
            A control instant, s (online references: the last one stepped).

        Returns
        -------
        ndarray, shape (n,)
            qd_d(t), rad/s (a copy).
        """
        return self._row(t)[1]

    def x_des(self, t) -> np.ndarray:
        """The desired tool pose at a control instant.

        Parameters
        ----------
        t : float
            A control instant, s (online references: the last one stepped).

        Returns
        -------
        ndarray, shape (3,) or (12,)
            A planar arm's (x, y, phi_tool) in m, m, rad; an arm in 3-D the tool point p
            (m) then its rotation matrix R row-major (12 numbers; R = x_des[3:].reshape(3,
            3)). A copy.
        """
        return self._row(t)[4]

    def lam_des(self, t) -> float:
        """The desired contact force lam_d(t) (eq. 47 for the paper's profile) at a control instant.

        Parameters
        ----------
        t : float
            A control instant, s (online references: the last one stepped).

        Returns
        -------
        float
            lam_d(t), N.
        """
        return self._row(t)[3]

    def set_target(self, position=None, orientation=None, force=None, *, duration=None,
                   speed=None, force_duration=None, force_rate=None):
        """Give the tool a new target on the surface and / or a new desired force (online
        references only).

        Each is reached from its current desired value along a quintic in time (zero
        velocity and acceleration at both ends) over its duration, or given by its rate;
        with neither, at the next instant (a streamed sample: stream a smooth path, e.g.
        a sample per period). A target given before ``step(t_k)`` shapes the references
        from t_k+1 on (the inverse kinematics runs one period ahead). A new target
        interrupting a move starts from where that move is (the position is continuous,
        the velocity may jump). Takes no time in the compiled step: the pose is solved
        there, once per period, warm-started.

        Parameters
        ----------
        position : float or array_like, optional
            Planar arm: the arc length s along the surface, m (the surface's `point(s)`);
            arm in 3-D: the tool point (x, y, z), m, projected onto the surface.
        orientation : float or array_like, optional
            Planar arm: phi_tool, rad; arm in 3-D: the tool's rotation matrix (3, 3).
            Default: the current target's.
        force : float, optional
            The desired contact force lam_d, N (one constraint).
        duration : float, optional
            Time to reach the pose, s.
        speed : float, optional
            Mean speed of the tool point towards the position, m/s (the peak of the
            quintic is 15/8 of it); instead of duration.
        force_duration : float, optional
            Time to reach the force, s (default: `duration`).
        force_rate : float, optional
            Mean rate of the force change, N/s; instead of force_duration.

        Raises
        ------
        ConfigError
            Precomputed references, or an argument out of range (one line naming it).
        """
        if self.references != "online":
            raise ConfigError("references", self.references,
                              "set_target needs RealtimeController(..., references='online')")
        src, T = self._source, self.control_period
        spatial = src.pose.shape[0] == 12
        surface = self._prep.surface
        pose_now = online.current_pose(src, online.next_instant(src))[0]
        pose = pose_now.copy()
        if position is not None:
            if spatial:
                point = _finite_vector("position", position, 3, "m")
                pose[:3] = surface.project(point)
            else:
                s = _finite_vector("position", position, 1, "m (arc length along the surface)")
                pose[0], pose[1] = (float(v) for v in surface.point(s[0]))
        if orientation is not None:
            if spatial:
                R = _finite_vector("orientation", orientation, 9, "a rotation matrix (3, 3)")
                Rm = R.reshape(3, 3)
                if not (np.allclose(Rm @ Rm.T, np.eye(3), atol=1e-9)
                        and np.linalg.det(Rm) > 0):
                    raise ConfigError("orientation", np.asarray(orientation).tolist(),
                                      "allowed: a rotation matrix (orthonormal, det +1)")
                pose[3:] = R
            else:
                pose[2] = _finite_vector("orientation", orientation, 1, "rad (phi_tool)")[0]
        if speed is not None and position is None:
            raise ConfigError("speed", speed, "a speed times a move of the position: give "
                                              "duration for an orientation alone")
        if position is not None or orientation is not None:
            distance = float(np.linalg.norm(pose[:3 if spatial else 2] - pose_now[:3 if spatial else 2]))
            periods = _periods("duration", duration, "speed", speed, distance, T)
            online.set_pose_move(src, pose, periods)
        if force is not None:
            lam = _finite_vector("force", force, 1, "N")[0]
            lam_now = online.current_pose(src, online.next_instant(src))[1]
            if force_duration is None and force_rate is None:
                force_duration = duration
            periods = _periods("force_duration", force_duration, "force_rate", force_rate,
                               abs(lam - lam_now), T)
            online.set_force_move(src, lam, periods)

    def surface_at(self, q=None):
        """The surface at a pose: phi, J_phi and the normal, for settling the tool onto it.

        Parameters
        ----------
        q : array_like, shape (n,), optional
            Joint angles, rad (default: the last sample stepped).

        Returns
        -------
        SurfaceTerms
            ``phi`` (m, > 0 on the robot's side), ``J_phi`` (n,) the constraint gradient
            J_phi(q) = n^T J(q) (eq. 4, m/rad), ``normal`` (3,) the unit normal in task
            coordinates, pointing to the robot's side (planar: (x, y, phi_tool); in 3-D:
            world x, y, z).
        """
        y = self._segment_view(S_Y) if q is None else self._as_sample(q)
        y = np.array(y, float)
        x = np.zeros(self._pose_size)
        J = np.zeros((self._task_dim, self._n))
        J_phi = np.zeros(self._n)
        n_vec = np.zeros(3)
        phi = _surface_terms(self._kinds.robot, self._kinds.surface, y, x, J, J_phi, n_vec)
        return SurfaceTerms(float(phi), J_phi, n_vec)

    @property
    def torque_limit(self) -> np.ndarray:
        """The torque limits in force, N m per joint (read-only; inf: none): the returned
        torque is clipped to them (saturation="clip") or refused beyond them ("refuse")."""
        return self._torque_limit

    @property
    def start_pose(self) -> np.ndarray:
        """The joint angles the scenario starts at (q_d(0), pressed in on a compliant
        surface) and the observer assumes unless `start` is given a measurement (read-only)."""
        return self._start_pose

    @property
    def supervised(self) -> bool:
        """Whether the safety supervisor runs (`[supervisor]` enabled)."""
        from .supervisor import Supervisor
        return isinstance(self._kinds.supervisor, Supervisor)

    @property
    def supervisor_bundle(self):
        """The supervisor's compiled bundle (None when off); its state holds the trip."""
        return self._kinds.supervisor if self.supervised else None

    @property
    def fault(self):
        """The safety supervisor's trip (`supervisor.Fault`: reason, time, value, joint), or
        None: it has not tripped, or the scenario runs without it."""
        from .supervisor import fault_of
        return fault_of(self.supervisor_bundle.state, self._n) if self.supervised else None

    @property
    def brakes(self) -> bool:
        """Whether the safety supervisor commands the arm's holding brakes (`brakes`: after
        a trip with the safe action `brake`, or on a frozen encoder; the returned torque is
        then 0): an adapter forwards this to the robot's brake output each period."""
        if not self.supervised:
            return False
        from .supervisor import S_BRAKE
        return bool(self.supervisor_bundle.state[S_BRAKE] > 0.0)

    @property
    def tau_commanded(self) -> np.ndarray:
        """The controller's torque before the drive model at the last step (read-only)."""
        return self._tau_cmd

    @property
    def saturated(self) -> int:
        """How many joints the drive model saturated at the last step."""
        return int(self._index[_SATURATED])

    @property
    def qd_hat(self) -> np.ndarray:
        """The observer's joint velocity estimate at the last step, rad/s (read-only view)."""
        return self._qd_hat

    @property
    def lam_hat(self) -> float:
        """The estimated contact force at the last step, N."""
        return float(self._lam_hat[0])

    @property
    def p_hat(self) -> np.ndarray:
        """The parameter estimate the last torque was computed with (read-only view)."""
        return self._p_hat

    @property
    def t(self) -> float | None:
        """The time of the last instant (stepped or missed), s (None before the first)."""
        k = int(self._index[_LAST_K])
        return None if k < 0 else k * self.control_period

    # --- helpers ---------------------------------------------------------------------------

    def _segment_view(self, i):
        return self._buffer[self._index[_HEADER + 2 * i]:self._index[_HEADER + 2 * i + 1]]

    def _overrun(self, elapsed):
        self.overruns += 1
        self.worst_call_s = max(self.worst_call_s, elapsed)
        if self.on_overrun == "warn":
            warnings.warn(f"step: took {elapsed * 1e6:.1f} us; the budget is "
                          f"{self.budget * 1e6:.1f} us", RuntimeWarning, stacklevel=3)
        elif self.on_overrun == "raise":
            raise BudgetOverrun(elapsed, self.budget, self._tau)

    def _as_sample(self, q_measured):
        try:
            q = np.asarray(q_measured, dtype=float)
        except (TypeError, ValueError):
            raise ImplausibleSample("q_measured", q_measured,
                                    f"allowed: {self._n} joint angles in rad") from None
        if q.shape != (self._n,):
            raise ImplausibleSample("q_measured", np.asarray(q_measured).tolist(),
                                    f"allowed: {self._n} joint angles in rad (shape ({self._n},), "
                                    f"got shape {q.shape})")
        np.copyto(self._sample, q)
        return self._sample

    def _as_time(self, t):
        if isinstance(t, bool):
            raise ConfigError("t", t, "allowed: the next control instant in s")
        try:
            return float(t)
        except (TypeError, ValueError):
            raise ConfigError("t", t, "allowed: the next control instant in s") from None

    def _reject(self, status, t, q, joint=None):
        if status == _BAD_SHAPE:
            self._as_sample(q)  # raises, naming the shape
        j = int(self._index[_BAD]) if joint is None else joint
        k = int(self._index[_LAST_K]) + 1
        expected = f"the next control instant is t = {k * self.control_period:.6g} s"
        if status in (_NON_FINITE, _OUT_OF_LIMITS, _JUMP):
            values = np.array(q).tolist()
            supervisor = self.supervisor_bundle
            if supervisor is not None:  # a refused sample trips it; the safe action holds
                from .supervisor import trip  # the last good sample from the next instant on
                last = self._segment_view(S_Y)  # value: the jump, or the sample itself
                value = float(q[j]) - (float(last[j]) if status == _JUMP else 0.0)
                from .supervisor import P_BRAKE
                trip(supervisor.state, "implausible sample", k * self.control_period, value,
                     j + 1, last.copy(), k if supervisor.params[P_BRAKE] != 0.0 else None)
            if status == _NON_FINITE:
                raise ImplausibleSample("q_measured", values,
                                        f"allowed: finite joint angles in rad (q{j + 1} is not)")
            if status == _OUT_OF_LIMITS:
                low, high = self._segment_view(S_Q_LOW)[j], self._segment_view(S_Q_HIGH)[j]
                raise ImplausibleSample("q_measured", values,
                                        f"q{j + 1} outside the joint limits plus the margin, "
                                        f"[{low:.4g}, {high:.4g}] rad")
            last = int(self._index[_LAST_SAMPLE_K])
            step = self._segment_view(S_MAX_STEP)[0]
            dt = (k - last) * self.control_period
            previous = self._segment_view(S_Y)[j]
            raise ImplausibleSample("q_measured", values,
                                    f"q{j + 1} jumped {q[j] - previous:.4g} rad in {dt:.6g} s, "
                                    f"faster than the limit {step / self.control_period:.4g} rad/s")
        # the value the refused call computed (the state has been restored since)
        refused = float(self._segment_view(S_REFUSED)[0])
        if status == _TAU_NON_FINITE:
            raise DivergenceError(f"tau{j + 1}", refused,
                                  "a torque must be finite; the controller's state is unchanged")
        if status == _ESTIMATE_NON_FINITE:
            if q is None:  # miss(): j indexes the observer's state, not the joints
                which = f"observer state[{j}]"
            else:
                which = f"qd_hat{j + 1}" if j < self._n else "lam_hat"
            raise DivergenceError(which, refused, "estimates must be finite; the controller's "
                                                  "state is unchanged")
        if status == _TAU_LIMIT:
            raise DivergenceError(f"tau{j + 1}", refused,
                                  f"beyond the torque limit {self.torque_limit[j]:g} N m "
                                  "(saturation='refuse'); the controller's state is unchanged")
        if status == _REFERENCE:
            src = self._source
            pose = np.round(src.pose, 4).tolist()
            raise ConfigError("target", pose,
                              "the inverse kinematics did not converge for the desired pose at "
                              f"t = {int(src.index[online.I_FAILED]) * self.control_period:.6g} s "
                              "(out of reach, or too far in one period): set a reachable target, "
                              "or a duration or speed to move there; the state is unchanged")
        if status == _NOTHING_TO_HOLD:
            raise TimingError("t", t, "no sample has been stepped yet, so there is no torque "
                                      "to hold: call step() first")
        if status == _PAST_END:
            raise TimingError("t", t, f"past the scenario's last control instant "
                                      f"t = {(self.n_steps - 1) * self.control_period:.6g} s")
        why = {_BACKWARDS: "time went backwards or repeated",
               _SKIPPED: "control instants were skipped (declare them with miss(t))",
               _OFF_GRID: f"not on the control grid t = k * {self.control_period:g} s"}[status]
        raise TimingError("t", t, f"{why}; {expected} (one call per control period)")


__all__ = ["BudgetOverrun", "ImplausibleSample", "RealtimeController", "Q_MARGIN",
           "SurfaceTerms", "TimingError"]
