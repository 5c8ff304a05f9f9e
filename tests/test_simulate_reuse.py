"""simulate() reuses what does not change between runs of one scenario (issue 11, item 7):
the loop's state as the builders made it (`loop.Gathered`), kept per scenario. A reused
run must be the run a fresh process gives, bit for bit, and every Result must own its
arrays: a later run never writes into an earlier Result's memory.
"""

from __future__ import annotations

import dataclasses
import importlib
import itertools
from collections import namedtuple

import numpy as np
import pytest

from sensorless import scenarios
from sensorless.loop import Gathered, _overlapping
from sensorless.results import ARRAYS

sim = importlib.import_module("sensorless.simulate")  # the package's `simulate` is the function

# short runs of kinds with different state: the A465 with the GPI observer and the adaptive
# law on the rigid line, and the 5-link planar arm (n-joint plant scratch)
SHORT = {name: dataclasses.replace(scenarios.load(name), duration=0.3)
         for name in ("paper-fig2-3", "planar-5link-line")}


def _arrays(result):
    return {name: np.array(getattr(result, name)) for name in ARRAYS}


@pytest.mark.parametrize("name", sorted(SHORT))
def test_a_reused_run_is_the_fresh_run_and_results_own_their_arrays(name, monkeypatch):
    monkeypatch.setattr(sim, "_RUNS", type(sim._RUNS)())  # no state from an earlier test
    scenario = SHORT[name]
    first = sim.simulate(scenario)  # prepared and built: the reference
    assert scenario in sim._RUNS
    kept = _arrays(first)
    second = sim.simulate(scenario)  # from the kept state
    third = sim.simulate(scenario)
    for name_ in ARRAYS:
        for later in (second, third):
            a, b = kept[name_], getattr(later, name_)
            assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name_
        # the first Result was not written by the runs after it
        assert kept[name_].tobytes() == getattr(first, name_).tobytes(), name_
        # what the loop wrote is each Result's own; the references (t, q_des, ...) are
        # shared between runs of a path, read-only (simulate._PROCESS_CACHE)
        for x, y in ((first, second), (second, third)):
            a, b = getattr(x, name_), getattr(y, name_)
            assert not np.shares_memory(a, b) or not (a.flags.writeable or b.flags.writeable), name_
    assert first.status == second.status == third.status


def test_a_changed_scenario_is_prepared_anew(monkeypatch):
    """The kept state belongs to one scenario: another seed of the model error (same path,
    other believed parameters) runs with its own observer and controller."""
    monkeypatch.setattr(sim, "_RUNS", type(sim._RUNS)())
    base = SHORT["paper-fig2-3"]
    errors = [dataclasses.replace(base, model_error=dataclasses.replace(
        base.model_error, relative=0.1, seed=seed)) for seed in (1, 2)]
    a, b = sim.simulate(errors[0]), sim.simulate(errors[1])
    assert not np.array_equal(a.tau, b.tau)  # different believed models
    monkeypatch.setattr(sim, "_RUNS", type(sim._RUNS)())
    assert np.array_equal(sim.simulate(errors[1]).tau, b.tau)  # b was b's own run


def test_fresh_state_holds_the_values_gathered_not_what_a_run_wrote():
    a, b = np.arange(3.0), np.ones((2, 2))
    frozen = np.zeros(4)
    frozen.flags.writeable = False
    Group = namedtuple("Group", "a b frozen scalar nested")
    state = Gathered((Group(a, b, frozen, 2.5, (a, 7)),))
    (group,) = state.groups
    assert group.a is group.nested[0]  # an array that occurs twice stays one array
    group.a[:] = -1.0  # what a run does to its state
    group.b[:] = -1.0
    (again,) = state.fresh()
    assert np.array_equal(again.a, np.arange(3.0)) and np.array_equal(again.b, np.ones((2, 2)))
    assert again.a is again.nested[0] and again.scalar == 2.5 and again.nested[1] == 7
    assert not again.frozen.flags.writeable and again.a.flags.writeable
    assert not np.shares_memory(again.a, group.a)


def test_overlap_test_agrees_with_numpy_on_views():
    """`_overlapping` (sorted bounds) gives np.may_share_memory's answer over all pairs."""
    rng = np.random.default_rng(3)
    base = np.zeros(64)
    grid = np.zeros((8, 8))
    for _ in range(300):
        views = []
        for _ in range(rng.integers(2, 6)):
            if rng.random() < 0.5:
                lo = int(rng.integers(0, 60))
                views.append(base[lo:lo + int(rng.integers(0, 8)):int(rng.integers(1, 3))])
            else:
                r, c = (int(v) for v in rng.integers(0, 8, 2))
                views.append(grid[r:r + 2, c] if rng.random() < 0.5 else grid[r, c:c + 3])
        expected = any(np.may_share_memory(x, y) for x, y in itertools.combinations(views, 2))
        assert _overlapping(views) == expected


def test_the_logs_of_a_dropped_result_are_reused_and_those_of_a_kept_one_are_not():
    """A run's logs go to a block of already written pages when an earlier run's Result is
    gone (`loop._recycled`: no page faults for the loop, whatever malloc would hand out),
    and to new memory while it is kept."""
    scenario = SHORT["planar-5link-line"]
    sim.simulate(scenario)

    def address(result):
        return result.q.__array_interface__["data"][0]

    first = sim.simulate(scenario)
    where = address(first)
    kept = sim.simulate(scenario)  # first is alive: another block
    assert not np.shares_memory(first.q, kept.q)
    q = first.q.copy()
    del first, kept
    again = sim.simulate(scenario)
    assert address(again) == where  # the first block, free again, was reused
    assert again.q.tobytes() == q.tobytes()


def test_a_diverging_run_in_a_reused_unzeroed_log_block_is_the_fresh_run(monkeypatch):
    """A reused run's logs are not zeroed (the loop writes every row it reports): a run
    that stops early, in a block a complete run filled, gives the run of a fresh process,
    down to the contact force of its last instant (the plant step it did not take: 0)."""
    loop = importlib.import_module("sensorless.loop")
    monkeypatch.setattr(sim, "_RUNS", type(sim._RUNS)())
    monkeypatch.setattr(loop, "_RECYCLED", type(loop._RECYCLED)())  # one block, below
    base = SHORT["paper-fig2-3"]
    # K_d T / H ~ 1e6 * 1e-3 / 0.02: violently unstable, stopped by plant.max_joint_speed
    diverging = dataclasses.replace(base, controller=dataclasses.replace(
        base.controller, K_d=(1e6, 1e6, 1e6)))
    first = sim.simulate(diverging, check=False)  # prepared: zeroed logs (run anyway)
    assert not first.complete and "qd" in first.status
    where, kept = first.q.__array_interface__["data"][0], _arrays(first)
    del first
    filled = sim.simulate(base)  # prepared too; complete: it writes every row of the block
    assert filled.complete and filled.q.__array_interface__["data"][0] == where
    del filled
    again = sim.simulate(diverging, check=False)  # reused state, reused block holding the complete run
    assert again.q.__array_interface__["data"][0] == where
    for name in ARRAYS:
        assert kept[name].tobytes() == getattr(again, name).tobytes(), name


def test_threads_running_more_scenarios_than_the_cache_holds_get_the_serial_runs():
    """simulate() from several threads at once (the loop releases the GIL), over more
    scenarios than `_RUNS` keeps, so that entries are evicted while other threads look them
    up: every run equals the serial run of its scenario bit for bit, and none raises."""
    import threading

    variants = [dataclasses.replace(scenarios.load(
        "paper-fig2-3", ["model_error.relative=0.01", f"model_error.seed={i}"]), duration=0.3)
        for i in range(sim._RUNS_SIZE + 4)]
    serial = [sim.simulate(v).lam_hat.copy() for v in variants]
    failures = []

    def work(k):
        try:
            for r in range(2 * len(variants)):
                i = (5 * k + r) % len(variants)
                if not np.array_equal(sim.simulate(variants[i]).lam_hat, serial[i]):
                    failures.append(f"thread {k}, variant {i}: differs")
        except Exception as error:  # noqa: BLE001 - any exception is the failure reported
            failures.append(f"thread {k}: {error!r}")

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert failures == []
