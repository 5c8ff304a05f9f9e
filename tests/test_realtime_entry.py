"""The per-step API's fast path (issue 16's latency): `step` calls its compiled kernel
through the kernel's entry point, which trusts its argument types, with the controller's
arrays reached from one address (`native.Record`). Whatever a user passes must either be
converted to what the kernel was compiled for or refused before it gets there, and the
record must stay valid for as long as the controller lives."""

from __future__ import annotations

import copy
import gc
import pickle

import numpy as np
import pytest
from numba import njit
from numba.core.errors import TypingError
from numba.typed import List

from sensorless import realtime, scenarios, simulate
from sensorless.config import Scenario
from sensorless.native import Record, load
from sensorless.realtime import ImplausibleSample, RealtimeController

SHORT = Scenario(duration=0.05)


@pytest.fixture(scope="module")
def run():
    return simulate(SHORT)


def replay(run, sample, time=float):
    ctrl = RealtimeController(SHORT)
    return np.array([ctrl.step(time(t), sample(q)).copy() for t, q in zip(run.t, run.q)])


def read_only(q):
    view = q.copy().view()
    view.flags.writeable = False
    return view


@pytest.mark.parametrize("sample", [
    lambda q: np.repeat(q, 2)[::2],                       # a strided view of the same values
    read_only,
    lambda q: q.astype(">f8"),                            # big-endian: converted
    lambda q: q.tolist(),
    lambda q: tuple(q),
], ids=["strided", "read-only", "big-endian", "list", "tuple"])
def test_every_form_of_the_same_sample_gives_the_same_torque(run, sample):
    """The torque depends on the values only; simulate's tau_applied is the reference."""
    assert np.array_equal(replay(run, sample), run.tau)


def test_numpy_and_integer_times_are_the_same_instants(run):
    assert np.array_equal(replay(run, lambda q: q, time=np.float64), run.tau)
    ctrl, reference = RealtimeController(SHORT), RealtimeController(SHORT)
    assert np.array_equal(ctrl.step(0, run.q[0]), reference.step(0.0, run.q[0]))


@pytest.mark.parametrize("bad", [np.zeros((1, 3)), np.zeros((3, 3)), np.array(1.0),
                                 np.zeros(0), np.zeros(2), np.zeros(4)],
                         ids=["1x3", "3x3", "0-d", "empty", "short", "long"])
def test_a_sample_of_the_wrong_shape_is_refused_and_changes_nothing(run, bad):
    ctrl = RealtimeController(SHORT)
    ctrl.step(0.0, run.q[0])
    with pytest.raises(ImplausibleSample, match="shape"):
        ctrl.step(run.t[1], bad)
    assert np.array_equal(ctrl.step(run.t[1], run.q[1]), run.tau[1])


def test_integer_angles_are_converted_not_reinterpreted():
    """An int64 array has the itemsize of a float64: passed as is, its bits would be read
    as tiny floats (1 -> 5e-324 rad), which are plausible angles."""
    angles = np.array([1, 0, 0], dtype=np.int64)  # within the A465's joint limits
    a, b = RealtimeController(SHORT), RealtimeController(SHORT)
    assert np.array_equal(a.step(0.0, angles), b.step(0.0, angles.astype(float)))
    assert np.array_equal(a.qd_hat, b.qd_hat)


def test_a_controller_cannot_be_copied_or_pickled():
    """A copy's record would point at the original's arrays."""
    ctrl = RealtimeController(SHORT)
    with pytest.raises(TypeError, match="cannot be copied"):
        copy.deepcopy(ctrl)
    with pytest.raises(TypeError, match="cannot be copied"):
        pickle.dumps(ctrl)


@pytest.mark.parametrize("name", ["paper-fig2-3", "planar-5link-line"])
def test_warm_up_runs_the_controllers_own_compiled_code(name):
    ctrl = RealtimeController(scenarios.load(name))
    assert ctrl._scratch_record().type_ref == ctrl._record.type_ref
    ctrl.warm_up(calls=3)
    assert ctrl._step_entry is realtime._entries(ctrl._record.type_ref)[0]


@njit(cache=True)
def _bump(address, state):
    """Add the record's scalar to its first array, in place; return the nested array's sum."""
    vector, counts, scalar, nested = load(address, state)
    for i in range(vector.shape[0]):
        vector[i] += scalar
    counts[0] += 1
    return nested[0].sum()


def test_a_record_gives_kernels_its_arrays_in_place_and_keeps_them_alive():
    record = Record((np.arange(3.0), np.zeros(2, np.int64), 2.5, (np.ones((2, 2)),)))
    gc.collect()  # the record alone holds the arrays
    assert _bump(record.address, record.type_ref.instance_type) == 4.0
    assert _bump(record.address, record.type_ref.instance_type) == 4.0
    vector, counts, _, _ = record.value
    assert np.array_equal(vector, [5.0, 6.0, 7.0]) and counts[0] == 2


def test_a_record_refuses_what_a_borrowed_copy_cannot_hold():
    items = List()
    items.append(1.0)
    with pytest.raises(TypingError, match="more than arrays and numbers"):
        Record((np.zeros(2), items))
