"""Batch runs (batch.simulate_batch): every member identical to running it alone, in any
thread count; a diverging member reported without spoiling the others; the streamed
metrics equal the ones computed from the full time series; shared references."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sensorless import ConfigError, scenarios, simulate
from sensorless.batch import simulate_batch
from sensorless.config import (
    ControllerConfig,
    ObserverConfig,
    ParameterChange,
    PlantConfig,
    Scenario,
)
from sensorless.metrics import SPEC_WINDOWS, from_streamed, window_table
from sensorless.results import ARRAYS
from sensorless.sensing import SensingConfig
from sensorless.simulate import prepare

BASE = Scenario(duration=1.2)
VARIANTS = [
    BASE,
    dataclasses.replace(BASE, name="change",
                        plant=PlantConfig(parameter_change=ParameterChange(time=0.6))),
    dataclasses.replace(BASE, name="order-3", observer=ObserverConfig(order=3)),
    dataclasses.replace(BASE, name="noise", sensing=SensingConfig(noise_std_deg=(0.01,) * 3,
                                                                  seed=7)),
    dataclasses.replace(BASE, name="adaptive-model", observer=ObserverConfig(model="adaptive")),
]
# K_d 250 times the spec's on joint 1 is far beyond what T = 1 ms can discretise: it
# diverges within a few tens of ms
DIVERGING = dataclasses.replace(BASE, name="diverging",
                                controller=ControllerConfig(K_d=(5000.0, 10.0, 2.0)))


def assert_same(a, b):
    for name in ARRAYS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert (a.complete, a.status, a.scenario) == (b.complete, b.status, b.scenario)


@pytest.fixture(scope="module")
def alone():
    return [simulate(sc, check=False) for sc in [*VARIANTS, DIVERGING]]  # DIVERGING: run anyway


@pytest.mark.parametrize("threads", [1, 2])
def test_keep_all_is_identical_to_running_each_alone(alone, threads):
    batch = simulate_batch([*VARIANTS, DIVERGING], keep="all", threads=threads)
    assert len(batch) == len(alone)
    for mine, theirs in zip(batch, alone):
        assert_same(mine, theirs)


def test_a_diverging_member_is_reported_and_spoils_nothing(alone):
    order = [VARIANTS[0], DIVERGING, VARIANTS[1]]
    batch = simulate_batch(order, keep="all")
    assert not alone[-1].complete  # the premise: this member diverges on its own
    assert not batch[1].complete and batch[1].status.startswith("diverged at t = ")
    assert_same(batch[0], alone[0])
    assert_same(batch[2], alone[1])
    rows = simulate_batch(order, keep="metrics")
    assert [row["complete"] for row in rows] == [True, False, True]
    assert rows[1]["status"].startswith("diverged at t = ")
    assert rows[1]["t_end"] == pytest.approx(alone[-1].t[-1])
    assert rows[0]["status"] == rows[2]["status"] == "complete"


def test_keep_metrics_equals_the_streamed_statistics_of_each_run(alone):
    rows = simulate_batch(VARIANTS, keep="metrics", threads=2)
    for row, result in zip(rows, alone):
        # the same loop accumulates the same numbers in the same order: exactly equal
        assert row["windows"] == from_streamed(result.streamed, end_time=float(result.t[-1]))
        assert row["scenario"] == result.scenario.name
        assert row["run"]["samples"] == len(result.t)
        assert row["run"]["max_abs_force_tracking_N"] == pytest.approx(
            float(np.max(np.abs(result.lam - result.lam_des))), rel=1e-15)


@pytest.mark.parametrize("name", ["paper-fig4", "paper-fig4-nominal-observer"])
def test_streamed_metrics_equal_window_metrics_to_round_off(name):
    result = simulate(scenarios.load(name))
    streamed = from_streamed(result.streamed, SPEC_WINDOWS, end_time=float(result.t[-1]))
    table = window_table(result)
    assert len(streamed) == len(table) == len(SPEC_WINDOWS)
    for mine, theirs in zip(streamed, table):
        assert set(theirs) <= set(mine)
        for key, value in theirs.items():
            if isinstance(value, float):
                # sums of up to 10^4 terms in another order: a few ulp relative
                assert mine[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key
            else:
                assert mine[key] == value, key


def test_members_on_one_path_share_their_references():
    shared = {}
    a = prepare(VARIANTS[0], shared=shared)
    b = prepare(VARIANTS[2], shared=shared)  # another observer, the same path
    c = prepare(dataclasses.replace(BASE, duration=1.0), shared=shared)  # another path
    assert a.references is b.references and a.t is b.t
    assert c.references is not a.references
    alone = prepare(VARIANTS[0])
    for field in ("q_des", "qd_des", "qdd_des", "lam_des", "x_des"):
        assert np.array_equal(getattr(a.references, field), getattr(alone.references, field))


def test_a_second_batch_on_the_same_path_reuses_its_references(monkeypatch):
    """Variants that differ only in their parameters (a model error) share the references
    of their path within a batch and with the next batch: the trajectory is built once."""
    import importlib

    sim = importlib.import_module("sensorless.simulate")  # the package's `simulate` is the function
    # Start from an empty process cache: an earlier test in this process (test_scratch runs
    # the same 0.05 s paper path) may hold these references already, and then no batch
    # would build them (0 calls instead of the 1 this test is about).
    monkeypatch.setattr(sim, "_PROCESS_CACHE", type(sim._PROCESS_CACHE)())
    calls = []
    build = sim.build_references
    monkeypatch.setattr(sim, "build_references", lambda *a, **k: calls.append(1) or build(*a, **k))
    path = dataclasses.replace(BASE, duration=0.05, name="reused-path")
    members = [dataclasses.replace(path, model_error=dataclasses.replace(
        path.model_error, relative=0.05, seed=seed)) for seed in (1, 2)]
    first = simulate_batch(members, keep="all")
    second = simulate_batch(members[::-1], keep="all")
    assert len(calls) == 1
    assert_same(first[0], second[1])
    assert_same(first[1], second[0])
    assert not np.array_equal(first[0].tau, first[1].tau)  # the variants do differ


def test_keep_all_results_do_not_share_memory():
    first, second = simulate_batch([BASE, BASE], keep="all")
    assert not np.shares_memory(first.q_des, second.q_des)
    assert not np.shares_memory(first.lam_des, second.lam_des)


def test_keep_metrics_memory_does_not_grow_with_run_length():
    short = simulate_batch([BASE], keep="metrics")
    long = simulate_batch([dataclasses.replace(BASE, duration=4.0)], keep="metrics")
    assert short.stats.nbytes == long.stats.nbytes
    for rows in (short, long):
        assert not [value for value in vars(rows).values()
                    if isinstance(value, np.ndarray) and value.size > 1000]


def test_metrics_column_gathers_one_figure_over_members(alone):
    rows = simulate_batch([VARIANTS[0], DIVERGING], keep="metrics")
    run = rows.column("max_abs_force_tracking_N")
    assert run[0] == rows[0]["run"]["max_abs_force_tracking_N"]
    first = rows.column("samples", window=0)
    assert first[0] == 500  # 0 <= t < 0.5 s at T = 1 ms
    late = rows.column("samples", window=1)
    assert late[0] == 701 and np.isnan(late[1])  # 0.5 <= t <= 1.2 s (the end included); the
    # diverging member stopped before 0.5 s
    assert [row["scenario"] for row in rows] == ["custom", "diverging"]


def test_empty_batch():
    assert len(simulate_batch([], keep="metrics")) == 0
    assert simulate_batch([], keep="all") == []


@pytest.mark.parametrize("kwargs, field", [
    ({"keep": "everything"}, "keep"),
    ({"threads": 0}, "threads"),
    ({"threads": 99}, "threads"),
    ({"threads": 1.5}, "threads"),
])
def test_bad_arguments(kwargs, field):
    with pytest.raises(ConfigError) as info:
        simulate_batch([BASE], **kwargs)
    assert info.value.field == field


def test_a_bad_member_is_named_before_anything_runs():
    bad = dataclasses.replace(BASE, observer=ObserverConfig(omega0=2500.0))  # too fast for T
    with pytest.raises(ConfigError) as info:
        simulate_batch([BASE, bad], keep="metrics")
    assert info.value.field == "observer.omega0"
