"""Batch runs: many scenario variants in parallel threads inside one compiled call.

    results = simulate_batch(variants, keep="all")       # a Result per scenario, as simulate
    rows = simulate_batch(variants, keep="metrics")      # figures only, memory O(scenarios)

Each member runs the same compiled `loop.closed_loop` as `simulate`, on its own state and
log arrays, so its numbers are identical to running it alone; threads only decide which
member runs where (numba's prange, dynamically scheduled). Members that follow the same
path (robot, surface, trajectory, force profile, timing) share one set of reference
arrays, which the loop only reads, and which the process keeps for its next batch or
simulate() on the same path (`simulate.SharedWithProcess`). With keep="metrics" the loop
keeps no time series, only its streamed per-window statistics (`loop.STAT_*`), and members
are prepared and run in chunks, so that memory grows with the number of scenarios, not
with their length.
A member that diverges stops at once and is reported as such; the others are unaffected.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from contextlib import contextmanager

import numba
import numpy as np
from numba import njit, prange
from numba.typed import List

from .errors import ConfigError
from .loop import N_STATS, OK, closed_loop
from .metrics import SPEC_WINDOWS, from_streamed
from .simulate import (DIVERGENCE, SharedWithProcess, _pack, loop_arguments,
                       prepare_with_arguments)

KEEP = ("metrics", "all")
CHUNK = 256  # members prepared and run together with keep="metrics"


@njit(parallel=True, cache=True)
def _run_members(members, outcome):
    """closed_loop on every member, in parallel; outcome[i] = (instants done, status, joint)."""
    for i in prange(len(members)):
        n_done, status, joint = closed_loop(members[np.int64(i)])
        outcome[i, 0] = n_done
        outcome[i, 1] = status
        outcome[i, 2] = joint


@contextmanager
def _thread_count(threads):
    if threads is None:
        threads = numba.config.NUMBA_NUM_THREADS
    available = numba.config.NUMBA_NUM_THREADS
    if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= available:
        raise ConfigError("threads", threads, f"allowed: a whole number from 1 to {available} "
                                              "(NUMBA_NUM_THREADS), or None for all")
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        with numba.parallel_chunksize(1):  # members differ in length: hand them out one by one
            yield
    finally:
        numba.set_num_threads(before)


@njit(cache=True)
def _new_members(first):
    members = List()
    members.append(first)
    return members


@njit(cache=True)
def _add_member(members, args):
    members.append(args)


def _run(args_list):
    """Run closed_loop on every argument tuple; (instants done, status, joint) per member.

    Members of different kinds have different types (the loop is compiled per combination):
    each group of one type runs as one parallel call.
    """
    outcome = np.zeros((len(args_list), 3), dtype=np.int64)
    groups = {}
    for i, args in enumerate(args_list):
        groups.setdefault(numba.typeof(args), []).append(i)
    for members_of_type in groups.values():
        # the typed list is built by cached kernels: numba.typed.List's own methods would be
        # compiled afresh in every process (about a second)
        members = _new_members(args_list[members_of_type[0]])
        for i in members_of_type[1:]:
            _add_member(members, args_list[i])
        done = np.zeros((len(members_of_type), 3), dtype=np.int64)
        _run_members(members, done)
        outcome[members_of_type] = done
    return outcome


def _independent(result):
    """The Result with its own copies of the (shared) reference arrays it shows."""
    return dataclasses.replace(result, lam_des=result.lam_des.copy(), x_des=result.x_des.copy(),
                               y_des=result.y_des.copy(), phi_tool_des=result.phi_tool_des.copy(),
                               q_des=result.q_des.copy())


class BatchMetrics(Sequence):
    """What simulate_batch(keep="metrics") returns: a sequence with one dict per member.

    Stored compactly (the loop's streamed statistics, about 1 kB per member); `self[i]`
    builds member i's dict on demand: "scenario" (its name), "complete", "status" (the time
    and cause of a divergence), "t_end" (s), "windows" (the spec §9 windows as
    `metrics.window_table` rows, see `metrics.from_streamed`) and "run" (the whole run as
    one such row). `column(key, window)` gathers one figure over all members.
    """

    def __init__(self, names, stats, t_end, status, joint, faults=None):
        self.names = tuple(names)
        self.stats = stats  # (members, len(SPEC_WINDOWS) + 1, loop.N_STATS)
        self.t_end = t_end  # (members,) time of the last sample, s
        self.status = status  # (members,) loop status codes (loop.OK, ...)
        self.joint = joint  # (members,) offending joint of a divergence, or -1
        self.complete = status == OK
        # per member: the safety supervisor's trip as "reason at t = ... s", or ""
        self.faults = tuple(faults) if faults is not None else ("",) * len(self.names)

    def __len__(self):
        return len(self.names)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        i = range(len(self))[i]
        t_end, status, joint = float(self.t_end[i]), int(self.status[i]), int(self.joint[i])
        windows = from_streamed(self.stats[i], SPEC_WINDOWS, end_time=t_end)
        run = from_streamed(self.stats[i, len(SPEC_WINDOWS):], [(0.0, np.inf)], end_time=t_end)[0]
        run["window"] = (0.0, t_end)
        if status == OK:
            message = "complete"
        else:
            which = f" (joint {joint + 1})" if joint >= 0 else ""
            message = f"diverged at t = {t_end:.4f} s: {DIVERGENCE[status]}{which}"
        return {"scenario": self.names[i], "complete": status == OK, "status": message,
                "t_end": t_end, "windows": windows, "run": run, "fault": self.faults[i]}

    def column(self, key, window=None) -> np.ndarray:
        """One figure of every member: in SPEC_WINDOWS[window], or the whole run if None.

        NaN where that window holds no samples (a member that stopped before it).
        """
        out = np.full(len(self), np.nan)
        for i in range(len(self)):
            row = self[i]["run"] if window is None else next(
                (r for r in self[i]["windows"] if r["window"] == SPEC_WINDOWS[window]), {})
            out[i] = row.get(key, np.nan)
        return out


def simulate_batch(scenarios, *, keep="metrics", threads=None):
    """Run every scenario in the compiled closed loop, in parallel threads.

    Every scenario is validated before any runs; runs are bit-identical to ``simulate``.

    Parameters
    ----------
    scenarios : sequence of Scenario
        The members, in order.
    keep : {"metrics", "all"}, optional
        ``"metrics"`` (default): a BatchMetrics, one dict of window figures per member,
        O(1) memory per run; ``"all"``: a list of Result, each identical to
        ``simulate(scenario)``'s.
    threads : int, optional
        Threads to run on, 1 to NUMBA_NUM_THREADS; None (default) for all.

    Returns
    -------
    BatchMetrics or list of Result
        One entry per scenario, in order.

    Raises
    ------
    ConfigError
        Names the field of the first bad scenario (nothing has run).
    """
    if keep not in KEEP:
        raise ConfigError("keep", keep, f"allowed: {', '.join(repr(k) for k in KEEP)}")
    all_logs = keep == "all"
    shared = SharedWithProcess()
    # validate (and prepare) every member before running any; a Prepared is small, the
    # references it holds are shared, and kept for the process (a later batch of variants
    # on the same paths skips their inverse kinematics)
    chunk = max(1, len(scenarios)) if all_logs else CHUNK  # keep="all": memory grows with length anyway
    # the arguments without logs that prepare builds to validate a member are what
    # keep="metrics" runs: kept for the first chunk (memory stays bounded by the chunk)
    preps, first_args = [], []
    for scenario in scenarios:
        prep, args = prepare_with_arguments(scenario, shared=shared)
        preps.append(prep)
        if not all_logs and len(first_args) < chunk:
            first_args.append(args)
    for prep in preps:
        if prep.scenario.plant.engine != "builtin":
            raise ConfigError("plant.engine", prep.scenario.plant.engine,
                              "simulate_batch runs the compiled plant ('builtin') only; "
                              "run other engines one by one with simulate()")
    results = []
    n_windows = len(SPEC_WINDOWS) + 1
    stats = np.zeros((len(preps), n_windows, N_STATS))
    faults = [""] * len(preps)
    outcome = np.zeros((len(preps), 3), dtype=np.int64)
    with _thread_count(threads):
        for start in range(0, len(preps), chunk):
            group = preps[start:start + chunk]
            args_list = (first_args if start == 0 and first_args else
                         [loop_arguments(prep, keep=all_logs) for prep in group])
            done = _run(args_list)
            outcome[start:start + len(group)] = done
            for i, (prep, args, (n_done, status, joint)) in enumerate(zip(group, args_list, done)):
                if all_logs:
                    results.append(_independent(_pack(prep, args.logs, args.stats, int(n_done),
                                                      int(status), int(joint),
                                                      pose_logged=True,
                                                      supervisor=args.supervisor)))
                else:
                    stats[start + i] = args.stats.values
                    faults[start + i] = _fault_text(args.supervisor, prep.robot.n)
    if all_logs:
        return results
    t_end = np.array([float(prep.t[max(0, n_done - 1)])
                      for prep, n_done in zip(preps, outcome[:, 0])])
    return BatchMetrics([prep.scenario.name for prep in preps], stats, t_end, outcome[:, 1],
                        outcome[:, 2], faults)


def _fault_text(supervisor, n) -> str:
    """A member's supervisor trip as one line ("" if none or no supervisor)."""
    from .supervisor import fault_of

    fault = None if supervisor is None else fault_of(supervisor.state, n)
    if fault is None:
        return ""
    joint = f" (joint {fault.joint})" if fault.joint else ""
    return f"supervisor tripped at t = {fault.time:.4f} s: {fault.reason}{joint}, value {fault.value:.4g}"


__all__ = ["KEEP", "BatchMetrics", "simulate_batch"]
