"""The one compiled closed loop: sample -> observe -> control -> hold (see `closed_loop`).

Besides the full logs (optional), the loop accumulates per-window error statistics as it
goes (`STAT_*` below), so that batch runs can keep memory proportional to the number of
scenarios rather than their length; `metrics.py` computes the same figures from logs.
"""

from __future__ import annotations

import math
import sys
import threading
from collections import OrderedDict, namedtuple

import numpy as np
from numba import njit

from . import plant as _plant  # noqa: F401  (the n-joint default plant kernels)
from .actuation import actuate
from .borrow import borrowed
from .controllers import control
from .errors import ConfigError
from .brakes import brake_step
from .faults import corrupt_sample, plant_fault
from .kinds import NO_NRT, WorkContext, work_of
from .observers import advance, estimate, read_truth
from .per_constraint import finite, force_errors, max_abs, store, zero_like
from .reference_sources import Precomputed, reference_row, reference_steps, reference_update
from .robots import interface as rb
from .sensing import measure
from .supervisor import supervise
from .surfaces import constraint_value

# The loop's argument groups: every field has a name, defined once here.
Plant = namedtuple("Plant", "q qd p_schedule change_step params actuation control_period "
                            "substeps max_joint_speed max_force work")
Sensing = namedtuple("Sensing", "params buffer")
ObserverModel = namedtuple("ObserverModel", "code schedule p_adaptive")
# the references computed before the run: the "precomputed" reference source
# (`reference_sources`); the loop reads any source's rows through its kernels
References = Precomputed
Logs = namedtuple("Logs", "keep q qd qd_hat tau lam lam_hat p_hat phi tau_applied saturated "
                          "pose")
Stats = namedtuple("Stats", "windows values")
Estimates = namedtuple("Estimates", "qd_hat z_hat tau")
# the loop's own per-step arrays: the sample, the estimates and torque, the torque applied
# (zero before t_0), the true tool pose, the plant's next state
Scratch = namedtuple("Scratch", "y qd_hat z_hat tau tau_applied x q_next qd_next")
# supervisor, faults, brakes: their bundles (`supervisor`, `faults`, `brakes`), None when
# off (nothing of them is compiled in then)
LoopArguments = namedtuple("LoopArguments", "robot surface plant sensing observer "
                                            "observer_model controller references logs stats "
                                            "scratch supervisor faults brakes",
                           defaults=(None, None, None))

# Status codes of a run; the Python side turns them into messages (simulate.DIVERGENCE).
OK = 0
NON_FINITE = 1
JOINT_SPEED = 2
CONTACT_FORCE = 3
REFERENCE = 4  # the reference source failed (status of `reference_update` as the joint)
FOLLOW_SCHEDULE = 0  # observer model codes: the scenario's schedule (true / nominal)
ADAPTIVE = 1  # the controller's p_hat

# Per-window streamed statistics, columns of `stats` (W, N_STATS).
STAT_COUNT = 0
# m > 1 constraints: max over the constraints, sums of squares and sums over them
STAT_MAX_FORCE_TRACKING = 1  # max |lam - lam_des|, N
STAT_SSQ_FORCE_TRACKING = 2
STAT_MAX_FORCE_ESTIMATION = 3  # max |lam_hat - lam|, N
STAT_SSQ_FORCE_ESTIMATION = 4
STAT_SUM_FORCE_ESTIMATION = 5
STAT_MAX_TIP = 6  # max tip position error, m
STAT_SSQ_TIP = 7
STAT_MAX_ORIENTATION = 8  # max |phi_tool error|, rad
STAT_SSQ_VELOCITY = 9  # sum of |qd_hat - qd|^2
STAT_MIN_LAM = 10
STAT_MAX_TORQUE = 11  # max |tau_j| over joints, N m
STAT_SSQ_TORQUE = 12  # sum over samples of |tau|^2
STAT_MAX_CONSTRAINT = 13  # max |phi(q)|, m
STAT_SATURATED = 14  # samples with at least one saturated joint
N_STATS = 15


def check_scratch(args: LoopArguments, n_params: int, kinds: dict, task_dim: int = 3,
                  pose_size: int = 3) -> None:
    """Refuse with one ConfigError a group whose scratch arrays hold fewer floats than the
    kernels the loop runs on it declare (`kinds.implement(..., work=...)`): the observer's
    (estimate, advance, read_truth), the controller's (control) and the plant's (plant_step
    with the robot and the surface). The compiled kernels check no bounds, so an undersized
    array would be overrun silently. kinds: {"observer": name, ...} for the message;
    task_dim, pose_size: the robot's (`robots.interface.task_sizes`).
    """
    c = WorkContext(args.plant.q.shape[0], n_params, task_dim, pose_size, args.robot,
                    args.surface)
    users = (("observer", args.observer, [(k, (args.observer,))
                                          for k in (estimate, advance, read_truth)]),
             ("controller", args.controller, [(control, (args.controller,))]),
             ("robot", args.plant, [(rb.plant_step, (args.robot, args.surface))]))
    for section, group, kernels in users:
        for field in group._fields:
            need = max(work_of(stub, c, *on, field=field) for stub, on in kernels)
            if not need:
                continue
            array = getattr(group, field)
            size = array.size if isinstance(array, np.ndarray) else 0
            if size < need:
                raise ConfigError(f"{section}.kind", kinds.get(section, type(group).__name__),
                                  f"its scratch '{field}' holds {size} floats but its kernels "
                                  f"declare {need} for n = {c.n}, {n_params} parameters "
                                  "(the builder must allocate at least that)")


# Where the loop's arrays live (see `carve`): a cache line, and the span of address bits a
# core compares first when it checks a load against the stores in flight (loads and stores
# whose addresses differ by a multiple of it are taken as dependent: "4K aliasing").
LINE = 64
PAGE = 4096
LOG_STAGGER = 5 * LINE  # log i starts at byte i * LOG_STAGGER of a page (i < 12: all distinct)


def _layout(specs, stagger: int = 0) -> tuple:
    """(offsets in bytes, total bytes, alignment of the block) of `carve`'s layout."""
    offsets, end = [], 0
    for i, (shape, dtype) in enumerate(specs):
        if stagger:
            end = -(-end // PAGE) * PAGE + (i * stagger) % PAGE
        else:
            end = -(-end // LINE) * LINE
        offsets.append(end)
        end += math.prod(shape) * np.dtype(dtype).itemsize
    return offsets, end, PAGE if stagger else LINE


def _block(nbytes: int, align: int) -> tuple:
    """(raw, start): uninitialised memory, raw[start:start + nbytes] starting on a multiple
    of `align`. Arrays carved from it are views whose base is raw (numpy collapses bases)."""
    raw = np.empty(nbytes + align, np.uint8)
    return raw, -raw.ctypes.data % align


def _views(raw, start, specs, offsets) -> list:
    return [np.ndarray(shape, dtype, buffer=raw, offset=start + offset)
            for (shape, dtype), offset in zip(specs, offsets)]


def carve(specs, stagger: int = 0, recycle: bool = False, zeroed: bool = True) -> list:
    """Zeroed arrays of `specs` [(shape, dtype)] carved out of one block, each starting on a
    cache line, in the same layout in every process.

    Every byte of the block is written here, so every page of it is mapped before the loop
    runs: numpy's `np.zeros` (calloc) leaves a fresh allocation unmapped, and the loop then
    took one page fault per 4 KiB of logs it wrote (about 380 for paper-fig2-3, 1 ms of
    its 8); whether malloc handed out fresh pages or reused ones depended on the process's
    allocation history, which made the loop's time differ between processes by that much
    (benchmarks/README.md, issue 11). stagger > 0 (for large arrays): the block starts on a
    page and array i on a new page at byte (i * stagger) mod PAGE, so that arrays written
    at the same row in the same step (the logs) never alias modulo PAGE; otherwise the
    block starts on a cache line and the arrays follow each other.
    recycle: the block is one of `_recycled`'s (the logs): mapped already if reused; and
    with zeroed=False a reused block is not written again (its arrays hold an earlier
    run's values: for logs the loop overwrites, in every row it reports).
    """
    offsets, end, align = _layout(specs, stagger)
    raw, start, reused = _recycled(end, align) if recycle else (*_block(end, align), False)
    if zeroed or not reused:
        raw[start:start + end].fill(0)
    return _views(raw, start, specs, offsets)


# The blocks of the last few logs of each size, kept so that a later run's logs reuse one
# whose arrays are all gone (its pages stay mapped: writing it takes no page fault) rather
# than whatever malloc hands out; fresh pages cost about 1.5 ms per 1.6 MB here (page
# faults), mapped ones 0.04 ms. A block is free when the pool holds the only reference to
# it: every array carved from it (a Result's too) refers to it as its base.
_RECYCLED: OrderedDict = OrderedDict()  # (bytes, alignment) -> [raw block, ...], oldest first
RECYCLED_PER_SIZE = 4
RECYCLED_SIZES = 8  # sizes kept, the most recently used
_RECYCLED_LOCK = threading.Lock()
_FREE_REFERENCES = 3  # sys.getrefcount of a free block: the list, the loop variable, the call


def _recycled(nbytes: int, align: int) -> tuple:
    """(raw, start, reused): `_block(nbytes, align)`, or a pooled block no array refers to
    any more (reused=True). A new
    block joins the pool, whose oldest beyond RECYCLED_PER_SIZE (and sizes beyond
    RECYCLED_SIZES) are dropped: freed with their last array."""
    with _RECYCLED_LOCK:
        blocks = _RECYCLED.setdefault((nbytes, align), [])
        _RECYCLED.move_to_end((nbytes, align))
        if len(_RECYCLED) > RECYCLED_SIZES:
            _RECYCLED.popitem(last=False)
        for raw in blocks:
            if sys.getrefcount(raw) == _FREE_REFERENCES:
                return raw, -raw.ctypes.data % align, True
        raw, start = _block(nbytes, align)
        blocks.append(raw)
        if len(blocks) > RECYCLED_PER_SIZE:
            blocks.pop(0)
        return raw, start, False


def new_logs(keep: bool, n_steps: int, n: int, n_params: int, constraints: int,
             pose_size: int = 3, zeroed: bool = True) -> Logs:
    """The loop's logs for n_steps instants (`carve`d; staggered if keep): q, qd, qd_hat,
    tau, tau_applied (n_steps, n), p_hat (n_steps, n_params), lam, lam_hat, phi (n_steps,)
    for one constraint or (n_steps, m), saturated (n_steps,) int64, pose (n_steps,
    pose_size): the true tool pose (`robots.interface.tool_pose`), which the loop computes
    at every instant anyway (for phi and the statistics).
    zeroed=False: logs for `closed_loop` alone, which writes every row it reports; in a
    reused block (`carve`, recycle) the rows after those hold an earlier run's values."""
    per_constraint = (n_steps,) if constraints == 1 else (n_steps, constraints)
    joints, f8 = ((n_steps, n), np.float64), np.float64
    (q, qd, qd_hat, tau, lam, lam_hat, p_hat, phi, tau_applied, saturated, pose) = carve(
        [joints, joints, joints, joints, (per_constraint, f8), (per_constraint, f8),
         ((n_steps, n_params), f8), (per_constraint, f8), joints, ((n_steps,), np.int64),
         ((n_steps, pose_size), f8)],
        stagger=LOG_STAGGER if keep else 0, recycle=keep, zeroed=zeroed)
    return Logs(keep, q, qd, qd_hat, tau, lam, lam_hat, p_hat, phi, tau_applied, saturated,
                pose)


def new_scratch(n: int, pose_size: int) -> Scratch:
    """The loop's own per-step arrays (`Scratch`), zeroed (to be `gathered`)."""
    return Scratch(*(np.zeros(size) for size in (n, n, n, n, n, pose_size, n, n)))


class Gathered:
    """`groups` (namedtuples, nested) with every array copied into one `carve`d block
    (`.groups`), and fresh copies of them as they were then (`fresh()`).

    For the per-run state, parameters and scratch of the loop, which the kinds' builders
    allocate one by one wherever malloc puts them: gathered, they sit together, each on a
    cache line, in the same layout in every process. An array that occurs twice is copied
    once (it stays shared); one that is not writeable stays so. Arrays that are views of
    one another are left as they are (copying would separate them; `fresh` then is None).

    `fresh()`: the groups again with their arrays in a new block holding the values they
    had when gathered (one copy of the block, every page of it written), for a run of the
    same scenario that need not call the builders again (`simulate`).
    """

    def __init__(self, groups: tuple):
        arrays = {}

        def collect(value):
            if isinstance(value, np.ndarray):
                arrays.setdefault(id(value), value)
            elif isinstance(value, tuple):
                for item in value:
                    collect(item)

        collect(groups)
        if _overlapping(arrays.values()):
            self.groups, self._pristine = groups, None
            return
        index = {key: i for i, key in enumerate(arrays)}

        def plan(value):  # the groups' tree with each array replaced by its index
            if isinstance(value, np.ndarray):
                return index[id(value)]
            if isinstance(value, tuple):
                return (type(value), tuple(plan(item) for item in value))
            return _Constant(value)

        self._plan = plan(groups)
        self._specs = [(a.shape, a.dtype) for a in arrays.values()]
        self._writeable = [a.flags.writeable for a in arrays.values()]
        self._offsets, end, self._align = _layout(self._specs)
        raw, start = _block(end, self._align)
        block = raw[start:start + end]
        block.fill(0)  # the padding between the arrays too
        copies = _views(raw, start, self._specs, self._offsets)
        for copy, array in zip(copies, arrays.values()):
            copy[...] = array
        self._pristine = block.copy()  # what `fresh` starts from (never given to a loop)
        self.groups = self._rebuilt(copies)

    def _rebuilt(self, copies):
        for copy, writeable in zip(copies, self._writeable):
            copy.flags.writeable = writeable

        def rebuilt(node):
            if isinstance(node, int):
                return copies[node]
            if isinstance(node, _Constant):
                return node.value
            kind, items = node
            items = [rebuilt(item) for item in items]
            return kind(*items) if hasattr(kind, "_fields") else kind(items)

        return rebuilt(self._plan)

    @property
    def reusable(self) -> bool:
        return self._pristine is not None

    def fresh(self) -> tuple:
        raw, start = _block(self._pristine.size, self._align)
        raw[start:start + self._pristine.size] = self._pristine
        return self._rebuilt(_views(raw, start, self._specs, self._offsets))


class _Constant:
    """A value in a gathered tree that is not an array (kept as it is)."""

    __slots__ = ("value",)

    def __init__(self, value):
        self.value = value


def _overlapping(arrays) -> bool:
    """Whether any two of `arrays` have overlapping memory bounds (np.may_share_memory's
    test), sorting their bounds instead of comparing every pair."""
    reach = -1  # the highest end of the bounds seen so far, in order of their start
    for low, high in sorted(_byte_bounds(a) for a in arrays if a.nbytes):
        if low < reach:
            return True
        reach = max(reach, high)
    return False


def _byte_bounds(a):
    if a.flags.c_contiguous:
        start = a.__array_interface__["data"][0]
        return start, start + a.nbytes
    return _BYTE_BOUNDS(a)


# numpy >= 2 moved byte_bounds to numpy.lib.array_utils; 1.26 (our minimum) has np.byte_bounds
_BYTE_BOUNDS = getattr(getattr(np.lib, "array_utils", np), "byte_bounds")


def gathered(groups: tuple) -> tuple:
    """`Gathered(groups).groups`: the arrays of `groups` copied into one `carve`d block."""
    return Gathered(groups).groups


def empty_stats(windows) -> np.ndarray:
    stats = np.zeros((len(windows), N_STATS))
    stats[:, STAT_MIN_LAM] = np.inf
    return stats


@njit(cache=True, inline="always")
def accumulate(stats, windows, t, lam, lam_des, lam_hat, tip_error, orientation_error,
               velocity_error_sq, tau, phi, saturated):
    """Add one sample at time t to every window start <= t < end of `windows`.

    lam, lam_des, lam_hat, phi: per constraint (`per_constraint`: floats for m = 1)."""
    for w in range(windows.shape[0]):
        if t < windows[w, 0] or t >= windows[w, 1]:
            continue
        row = stats[w]
        row[STAT_COUNT] += 1.0
        track_max, track_ssq, est_max, est_ssq, est_sum, lam_min = force_errors(
            lam, lam_des, lam_hat)
        row[STAT_MAX_FORCE_TRACKING] = max(row[STAT_MAX_FORCE_TRACKING], track_max)
        row[STAT_SSQ_FORCE_TRACKING] += track_ssq
        row[STAT_MAX_FORCE_ESTIMATION] = max(row[STAT_MAX_FORCE_ESTIMATION], est_max)
        row[STAT_SSQ_FORCE_ESTIMATION] += est_ssq
        row[STAT_SUM_FORCE_ESTIMATION] += est_sum
        row[STAT_MAX_TIP] = max(row[STAT_MAX_TIP], tip_error)
        row[STAT_SSQ_TIP] += tip_error * tip_error
        row[STAT_MAX_ORIENTATION] = max(row[STAT_MAX_ORIENTATION], abs(orientation_error))
        row[STAT_SSQ_VELOCITY] += velocity_error_sq
        row[STAT_MIN_LAM] = min(row[STAT_MIN_LAM], lam_min)
        ssq = 0.0
        for j in range(tau.shape[0]):
            row[STAT_MAX_TORQUE] = max(row[STAT_MAX_TORQUE], abs(tau[j]))
            ssq += tau[j] * tau[j]
        row[STAT_SSQ_TORQUE] += ssq
        row[STAT_MAX_CONSTRAINT] = max(row[STAT_MAX_CONSTRAINT], max_abs(phi))
        if saturated > 0:
            row[STAT_SATURATED] += 1.0


@njit(cache=True, inline="always")
def pose_errors(x, x_des):
    """(tool point error, m; orientation error, rad) of the pose x against x_des.

    Planar (3 floats): the distance in (x, y) and phi_tool - phi_tool_des (signed).
    Spatial (12: p, R row-major): |p - p_des| and the angle of R_des^T R (>= 0).
    """
    if x.shape[0] != 12:
        return math.hypot(x[0] - x_des[0], x[1] - x_des[1]), x[2] - x_des[2]
    d0, d1, d2 = x[0] - x_des[0], x[1] - x_des[1], x[2] - x_des[2]
    trace = 0.0  # trace of M = R_des^T R: sum_ij R_des[i, j] R[i, j]
    for i in range(9):
        trace += x_des[3 + i] * x[3 + i]
    # M[a, b] = sum_i R_des[i, a] R[i, b]; w = vee(M - M^T) = 2 sin(angle) axis
    w0 = 0.0
    w1 = 0.0
    w2 = 0.0
    for i in range(3):
        r = 3 + 3 * i
        w0 += x_des[r + 1] * x[r + 2] - x_des[r + 2] * x[r + 1]
        w1 += x_des[r + 2] * x[r + 0] - x_des[r + 0] * x[r + 2]
        w2 += x_des[r + 0] * x[r + 1] - x_des[r + 1] * x[r + 0]
    angle = math.atan2(0.5 * math.sqrt(w0 * w0 + w1 * w1 + w2 * w2), 0.5 * (trace - 1.0))
    return math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), angle


@njit(cache=True, inline="always")
def observer_model(model, after, ctrl_state):
    """The parameter vector the observer's model uses over [t_k, t_k+1).

    ADAPTIVE: a copy of the controller's p_hat at t_k (into `model.p_adaptive`), held for
    the whole period; otherwise the scenario's schedule before / after the change (`after`).
    """
    if model.code == ADAPTIVE:
        p_adaptive = model.p_adaptive
        for c in range(p_adaptive.shape[0]):
            p_adaptive[c] = ctrl_state[c]
        return p_adaptive
    return model.schedule[after]


@njit(cache=True, inline="always")
def control_step(robot, surface, observer, controller, p_model, y, q_des, qd_des, qdd_des,
                 lam_des, T, out, supervisor=None, k=0):
    """Steps 2-4 of `closed_loop` at one instant t_k; returns lam_hat_k.

    2. observe: qd_hat, z_hat and lam_hat from the observer state and the sample y;
    3. control: tau from y, the estimates and the references at t_k; the controller
       advances its own state (p_hat, dF) over [t_k, t_k+1);
    4. the observer advances over [t_k, t_k+1) with (y, tau).
    observer, controller: the kinds' bundles; p_model the observer's model parameters
    (`observer_model`); out = Estimates(qd_hat, z_hat, tau), written; supervisor: its
    bundle or None, k the instant (for the supervisor's clock).
    `closed_loop` and the per-step API (`realtime`) both call this one kernel, so that
    they agree bit for bit.
    """
    kin = rb.at(robot, y)  # once per instant, shared by the observer and the controller
    lam_hat = estimate(observer, robot, surface, kin, y, p_model, out.qd_hat, out.z_hat)
    control(controller, robot, surface, kin, y, out.qd_hat, lam_hat, out.z_hat, q_des,
            qd_des, qdd_des, lam_des, T, out.tau)
    # the safety supervisor after the control law (`supervisor`; None: nothing): tau_k is
    # the safe action's once it has tripped, and the observer moves on with that
    supervise(supervisor, robot, surface, y, out.qd_hat, lam_hat, out.tau, q_des, lam_des,
              p_model, k, T)
    advance(observer, robot, kin, y, out.tau, p_model, T)  # the observer moves on with tau_k
    return lam_hat


@njit(cache=True)
def closed_loop(args):
    """Run the closed loop for reference_steps(args.references) control instants t_k = k T.

    At each t_k, in this order:
      1. sample: y_k from the encoders (q(t_k), or quantised / noisy / delayed, `sensing`);
         the reference source (`reference_sources`: the precomputed path's arrays, or a
         kind that computes its rows on line) is advanced to t_k and its row read;
      2. observe: qd_hat_k, z_hat_k and lam_hat_k from the observer state and y_k;
      3. control: tau_k from (y_k, qd_hat_k, lam_hat_k, z_hat_k, references at t_k); the
         controller advances its own state (p_hat, dF) over [t_k, t_k+1);
      4. the observer advances over [t_k, t_k+1) with (y_k, tau_k), the commanded torque;
      5. hold: the drives apply tau_k (saturated / quantised, `actuation`) and the plant
         integrates over [t_k, t_k+1) with it held (RK4 substeps).
    Steps 2-4 are `control_step`, shared with the per-step API.
    Truth (q, qd, lam, phi, p) goes only to `logs` and `stats` - and, through
    `observers.read_truth`, to the oracle observer, which stands for ideal sensors.

    args = LoopArguments(robot, surface, plant, sensing, observer, observer_model,
    controller, references, logs, stats, scratch), the named groups above; robot, surface,
    observer and controller are the kinds' bundles, whose types select the kernels
    compiled in. plant.q and plant.qd are updated in place; logs (leading axis time) are
    written only if logs.keep; stats.values is accumulated in place over the half-open
    windows stats.windows (W, 2) in s.
    scratch (`new_scratch`: tau_applied zero) is the loop's own, overwritten.
    Returns (number of instants done, status, index of the offending joint or -1).
    """
    return _closed_loop(args)


@njit(**NO_NRT)
def _closed_loop(args):
    """`closed_loop` on borrowed views of its arguments (see `borrow`)."""
    args = borrowed(args)
    scratch = args.scratch
    robot, surface, plant, sensing = args.robot, args.surface, args.plant, args.sensing
    observer, model, controller = args.observer, args.observer_model, args.controller
    refs, logs, stats = args.references, args.logs, args.stats
    q, qd, p_schedule = plant.q, plant.qd, plant.p_schedule
    ctrl_state = controller.state
    (y, qd_hat, z_hat, tau, tau_applied, x, q_next, qd_next) = scratch
    # tau_applied = 0: before t_0 nothing has been applied
    out = Estimates(qd_hat, z_hat, tau)
    n = q.shape[0]
    n_p = p_schedule.shape[1]
    T = plant.control_period
    substeps = plant.substeps
    h = T / substeps
    # every array the loop writes is taken out of its group once, here: numba (0.68) loses
    # stores made through `group.field[i] = v` on borrowed namedtuples inside a loop
    (keep, log_q, log_qd, log_qd_hat, log_tau, log_lam, log_lam_hat, log_p_hat, log_phi,
     log_tau_applied, log_saturated, log_pose) = logs
    windows, window_stats = stats.windows, stats.values
    plant_params, plant_work, actuation = plant.params, plant.work, plant.actuation
    sensing_params, sensing_buffer = sensing.params, sensing.buffer
    n_steps = reference_steps(refs)
    supervisor, faults, brakes = args.supervisor, args.faults, args.brakes

    for k in range(n_steps):
        t = k * T
        after = 1 if k >= plant.change_step else 0
        measure(sensing_params, sensing_buffer, k, q, y)  # 1. sample
        corrupt_sample(faults, k, y)  # the encoder faults (`faults`; none: nothing)
        failed = reference_update(refs, robot, surface, k, T, y)  # the references at t_k
        if failed:
            return k + 1, REFERENCE, failed
        q_des, qd_des, qdd_des, lam_des, x_des = reference_row(refs, k)
        p_model = observer_model(model, after, ctrl_state)
        # ideal sensors read the truth at t_k under the torque applied until t_k
        read_truth(observer, robot, surface, q, qd, tau_applied, p_schedule[after],
                   plant_params)
        if keep:  # the p_hat tau_k is computed with (before this period's update)
            for c in range(n_p):
                log_p_hat[k, c] = ctrl_state[c] if c < ctrl_state.shape[0] else 0.0
        lam_hat = control_step(robot, surface, observer, controller, p_model, y,
                               q_des, qd_des, qdd_des, lam_des, T,
                               out, supervisor, k)  # 2.-4. observe, control (supervised), update
        saturated = actuate(actuation, tau, tau_applied)  # 5. hold tau_k
        q_kin = rb.at(robot, q)  # the true pose at t_k, for the statistics and RK4's first stage
        rb.tool_pose(robot, q_kin, q, x)
        phi = constraint_value(surface, x)
        vel_err_sq = 0.0
        for j in range(n):
            vel_err_sq += (qd_hat[j] - qd[j]) ** 2
        if keep:
            store(log_phi, k, phi)
            store(log_lam_hat, k, lam_hat)
            log_saturated[k] = saturated
            for j in range(n):
                log_q[k, j] = q[j]
                log_qd[k, j] = qd[j]
                log_qd_hat[k, j] = qd_hat[j]
                log_tau[k, j] = tau[j]
                log_tau_applied[k, j] = tau_applied[j]
            for i in range(x.shape[0]):
                log_pose[k, i] = x[i]
            # lam_k, known after the plant step: 0 if the run stops before it, so that
            # every row the loop reports is written by it (`new_logs`, zeroed=False)
            store(log_lam, k, zero_like(phi))
        for j in range(n):  # divergence checks on the state at t_k and what it produced
            if not (math.isfinite(q[j]) and math.isfinite(qd[j]) and math.isfinite(tau[j])
                    and math.isfinite(qd_hat[j])):
                return k + 1, NON_FINITE, j
            if abs(qd[j]) > plant.max_joint_speed:
                return k + 1, JOINT_SPEED, j
        p = p_schedule[after]
        # the plant's faults over [t_k, t_k+1): push, vanishing surface (`faults`)
        plant_fault(faults, robot, surface, q_kin, q, k, plant_params, tau_applied)
        lam = zero_like(phi)  # per constraint, as phi
        for sub in range(substeps):
            lam_sub = rb.plant_step(robot, surface, q_kin if sub == 0 else rb.at(robot, q), q,
                                    qd, tau_applied, p, plant_params, h, plant_work, q_next,
                                    qd_next)
            if sub == 0:
                lam = lam_sub
            # the holding brakes, once the supervisor commands them (`brakes`; none: nothing)
            brake_step(brakes, supervisor, k, h, q, q_next, qd_next)
            for j in range(n):
                q[j] = q_next[j]
                qd[j] = qd_next[j]
        if keep:
            store(log_lam, k, lam)
        tip, orientation_error = pose_errors(x, x_des)
        accumulate(window_stats, windows, t, lam, lam_des, lam_hat, tip,
                   orientation_error, vel_err_sq, tau, phi, saturated)
        if not (finite(lam) and finite(lam_hat)):
            return k + 1, NON_FINITE, -1
        if max_abs(lam) > plant.max_force:
            return k + 1, CONTACT_FORCE, -1
    return n_steps, OK, -1
