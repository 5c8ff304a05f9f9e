"""Per-step API (realtime.RealtimeController): fed with the plant's samples of a `simulate`
run (ideal sensing, so the samples are exactly Result.q), it must reproduce that run's
commanded torque and estimates bit for bit, since both call the same compiled
`loop.control_step`; and it must refuse bad input with a one-line ConfigError."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sensorless import ConfigError, scenarios, simulate
from sensorless.config import ObserverConfig, ParameterChange, PlantConfig, Scenario
from sensorless.realtime import RealtimeController

SHORT = Scenario(duration=0.6, plant=PlantConfig(parameter_change=ParameterChange(time=0.3)))


def replay(scenario, result):
    """Feed Result.q row by row; collect what the per-step API returns and estimates."""
    ctrl = RealtimeController(scenario)
    out = {name: np.empty_like(getattr(result, name)) for name in ("tau", "qd_hat", "lam_hat", "p_hat")}
    for k, (t, q) in enumerate(zip(result.t, result.q)):
        out["tau"][k] = ctrl.step(t, q)
        out["qd_hat"][k] = ctrl.qd_hat
        out["lam_hat"][k] = ctrl.lam_hat
        out["p_hat"][k] = ctrl.p_hat
    return out


@pytest.mark.slow
def test_reproduces_simulate_bit_for_bit_on_paper_fig4():
    scenario = scenarios.load("paper-fig4")  # the parameter change makes the model switch
    result = simulate(scenario)
    out = replay(scenario, result)
    for name, values in out.items():
        assert np.array_equal(values, getattr(result, name)), name


@pytest.mark.parametrize("observer", [
    ObserverConfig(model="true"),
    ObserverConfig(model="nominal", order=3),
    ObserverConfig(model="adaptive", omega0=40.0),
])
def test_reproduces_simulate_for_observer_variants(observer):
    scenario = dataclasses.replace(SHORT, observer=observer)
    result = simulate(scenario)
    out = replay(scenario, result)
    for name, values in out.items():
        assert np.array_equal(values, getattr(result, name)), name


def test_returns_the_same_read_only_array_each_call():
    ctrl = RealtimeController(SHORT)
    q0 = simulate(SHORT).q[0]
    first = ctrl.step(0.0, q0)
    kept = first.copy()
    second = ctrl.step(SHORT.control_period, q0)
    assert second is first  # one buffer, no allocation per call
    assert not first.flags.writeable and not ctrl.qd_hat.flags.writeable
    assert not ctrl.p_hat.flags.writeable
    assert not np.array_equal(kept, second)  # it is overwritten by the next call
    with pytest.raises(ValueError):
        first[0] = 1.0


def test_accepts_lists_and_integer_time():
    result = simulate(SHORT)
    a, b = RealtimeController(SHORT), RealtimeController(SHORT)
    assert np.array_equal(a.step(0, list(result.q[0])), b.step(0.0, result.q[0]))


@pytest.fixture
def started():
    """A controller after its first call, and the first sample."""
    q0 = simulate(SHORT).q[0]
    ctrl = RealtimeController(SHORT)
    ctrl.step(0.0, q0)
    return ctrl, q0


def _one_line(info, field):
    message = str(info.value)
    assert "\n" not in message
    assert info.value.field == field
    assert message.startswith(f"{field}: ")


@pytest.mark.parametrize("bad", [np.zeros(2), np.zeros((3, 1)), np.zeros(4), "abc", [1.0, 2.0]])
def test_rejects_wrong_shape(started, bad):
    ctrl, _ = started
    with pytest.raises(ConfigError) as info:
        ctrl.step(0.001, bad)
    _one_line(info, "q_measured")


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_rejects_non_finite_angles_and_keeps_its_state(started, value):
    ctrl, q0 = started
    bad = q0.copy()
    bad[1] = value
    with pytest.raises(ConfigError) as info:
        ctrl.step(0.001, bad)
    _one_line(info, "q_measured")
    # the default live controller's supervisor trips on the refused sample (its safe
    # action runs from the next instant on)
    assert ctrl.fault is not None and ctrl.fault.reason == "implausible sample"
    # unsupervised, nothing moved: the same call with a good sample still works and
    # matches a fresh run
    from sensorless.supervisor import SupervisorConfig

    bare = dataclasses.replace(SHORT, supervisor=SupervisorConfig(enabled=False))
    ctrl = RealtimeController(bare)
    ctrl.step(0.0, q0)
    with pytest.raises(ConfigError):
        ctrl.step(0.001, bad)
    fresh = RealtimeController(bare)
    fresh.step(0.0, q0)
    assert ctrl.fault is None
    assert np.array_equal(ctrl.step(0.001, q0), fresh.step(0.001, q0))


@pytest.mark.parametrize("t, why", [
    (0.0, "backwards or repeated"),        # repeated
    (-0.001, "backwards or repeated"),
    (0.0015, "not on the control grid"),
    (0.003, "skipped"),                    # two instants ahead of the expected 0.001
    (float("nan"), "not on the control grid"),
    ("soon", "next control instant"),
])
def test_rejects_time_off_the_schedule(started, t, why):
    ctrl, q0 = started
    with pytest.raises(ConfigError) as info:
        ctrl.step(t, q0)
    _one_line(info, "t")
    assert why in str(info.value)


def test_rejects_time_past_the_end():
    q0 = simulate(SHORT).q[0]
    ctrl = RealtimeController(SHORT)
    n = ctrl.n_steps
    for k in range(n):
        ctrl.step(k * SHORT.control_period, q0)
    with pytest.raises(ConfigError) as info:
        ctrl.step(n * SHORT.control_period, q0)
    _one_line(info, "t")


def test_oracle_observer_is_refused():
    scenario = dataclasses.replace(SHORT, observer=ObserverConfig(kind="oracle"))
    with pytest.raises(ConfigError) as info:
        RealtimeController(scenario)
    _one_line(info, "observer.kind")
