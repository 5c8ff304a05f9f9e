"""The per-step controller as a real loop meets it (issues 10 and 16): implausible samples
refused with the state unchanged, no NaN or over-limit torque ever returned, reset /
start / warm_up, declared missed samples, the per-call budget, public references, and the
worked example run as a user runs it."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sensorless import ConfigError, CRSA465, realtime, scenarios, simulate
from sensorless.actuation import ActuationConfig
from sensorless.config import PlantConfig, Scenario
from sensorless.errors import DivergenceError
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sensorless.supervisor import SupervisorConfig
from sensorless.realtime import Q_MARGIN, BudgetOverrun, ImplausibleSample, RealtimeController

ROOT = Path(__file__).resolve().parents[1]
# the per-step API's own semantics (refusals that change nothing, saturation, timing),
# without the live controller's default supervisor, which a refused sample or a saturated
# torque trips (tests/test_realtime.py, tests/test_supervisor.py)
SHORT = Scenario(duration=0.3, supervisor=SupervisorConfig(enabled=False))


@pytest.fixture(scope="module")
def run():
    return simulate(SHORT)


def state(ctrl):
    """Everything that carries from one call to the next: the state segments of the
    buffer (observer, controller, last sample, estimates, torques) and the time counters
    (not scratch, the backup or the index of the last offending joint)."""
    index = ctrl._index
    a, b = index[realtime._STATE_START], index[realtime._STATE_END]
    return ctrl._buffer[a:b].copy(), index[[realtime._LAST_K, realtime._LAST_SAMPLE_K,
                                            realtime._SATURATED]].copy()


def same_state(a, b):
    return np.array_equal(a[0], b[0], equal_nan=True) and np.array_equal(a[1], b[1])


def stepped(run, k_end):
    ctrl = RealtimeController(SHORT)
    for k in range(k_end):
        ctrl.step(run.t[k], run.q[k])
    return ctrl


@pytest.mark.parametrize("glitch, why", [
    ([1e200, 0.0, 0.0], "outside the joint limits"),   # the glitched sample
    ([1e300, 1e300, 1e300], "outside the joint limits"),
    ([100.0, 0.0, 0.0], "outside the joint limits"),
    ([np.nan, 0.0, 0.0], "finite"),
    ([0.0, -np.inf, 0.0], "finite"),
    ([0.0, 0.0, 0.06], "jumped"),   # 0.06 rad in 1 ms = 60 rad/s > plant.max_joint_speed 50
])
def test_implausible_sample_is_refused_and_changes_nothing(run, glitch, why):
    ctrl = stepped(run, 50)
    before = state(ctrl)
    with pytest.raises(ImplausibleSample) as info:
        ctrl.step(run.t[50], run.q[50] + np.array(glitch))
    assert why in str(info.value) and "\n" not in str(info.value)
    assert info.value.field == "q_measured"
    assert same_state(before, state(ctrl))
    # and the loop goes on exactly as if the glitch had never been: bit for bit
    for k in range(50, 60):
        assert np.array_equal(ctrl.step(run.t[k], run.q[k]), run.tau[k])


def test_jump_limit_scales_with_the_elapsed_periods(run):
    """After a missed instant two periods have elapsed: a move of 1.5 x the per-period
    limit is then plausible (max_joint_speed 50 rad/s x 2 ms = 0.1 rad)."""
    ctrl = stepped(run, 50)
    ctrl.miss(run.t[50])
    q = run.q[51] + np.array([0.0, 0.07, 0.0])  # 0.07 rad in 2 ms = 35 rad/s
    ctrl.step(run.t[51], q)
    assert np.all(np.isfinite(ctrl.tau_commanded))


def test_margin_is_the_documented_one():
    """Samples up to Q_MARGIN (0.1 rad) beyond the joint limits are plausible, not beyond."""
    ctrl = RealtimeController(SHORT)
    robot = CRSA465()
    ctrl.start(robot.q_max + Q_MARGIN - 1e-9)  # start checks the sample as step does
    ctrl.start(robot.q_min - Q_MARGIN + 1e-9)
    with pytest.raises(ImplausibleSample):
        ctrl.start(robot.q_max + Q_MARGIN + 1e-6)
    with pytest.raises(ImplausibleSample):
        ctrl.start(robot.q_min - np.array([0.0, 0.0, Q_MARGIN + 1e-6]) + [0.5, 0.5, 0.0])


def test_non_finite_estimate_raises_divergence_and_restores(run):
    """A numerical failure inside the step (here the observer's velocity state made
    infinite, as an overflow would) raises DivergenceError naming the quantity and
    leaves the state as before; nothing non-finite is returned."""
    ctrl = stepped(run, 20)
    ctrl._obs_state[3] = np.inf  # x2_hat of joint 1 (GPI state layout: x1, x2, z...)
    before = state(ctrl)
    with pytest.raises(DivergenceError) as info:
        ctrl.step(run.t[20], run.q[20])
    assert info.value.quantity in ("tau1", "qd_hat1") and "\n" not in str(info.value)
    assert same_state(before, state(ctrl))
    assert np.all(np.isfinite(ctrl._tau))


LIMITED = dataclasses.replace(SHORT, actuation=ActuationConfig(torque_limit=(15.0, 10.0, 0.5),
                                                               torque_step=(0.01, 0.01, 0.001)))
# The limits bind from the first step (joint 3's 0.5 N m), and the loop diverges at 0.435 s
# (non-finite at 3 s); the stability check refuses it, rightly. Its first 0.3 s, which
# complete, are what these tests compare, so they run unchecked.


def test_scenario_torque_limits_apply_to_the_returned_torque():
    """The returned torque is simulate's tau_applied (the drive model: limits and
    quantisation) bit for bit; tau_commanded is simulate's tau, which exceeds the limits."""
    result = simulate(LIMITED, check=False)
    ctrl = RealtimeController(LIMITED)
    limit = np.array(LIMITED.actuation.torque_limit)
    saturated = 0
    for k in range(len(result.t)):
        tau = ctrl.step(result.t[k], result.q[k])
        assert np.array_equal(tau, result.tau_applied[k])
        assert np.array_equal(ctrl.tau_commanded, result.tau[k])
        assert np.all(np.abs(tau) <= limit)
        saturated += ctrl.saturated > 0
    assert saturated == int(np.sum(result.saturated > 0)) > 0  # the limits did bind


def test_refuse_mode_raises_instead_of_clipping():
    result = simulate(LIMITED, check=False)
    ctrl = RealtimeController(LIMITED, saturation="refuse")
    over = np.flatnonzero(np.any(np.abs(result.tau) > np.array(LIMITED.actuation.torque_limit),
                                 axis=1))[0]
    for k in range(over):
        ctrl.step(result.t[k], result.q[k])
    before = state(ctrl)
    with pytest.raises(DivergenceError) as info:
        ctrl.step(result.t[over], result.q[over])
    assert "torque limit" in str(info.value) and info.value.quantity.startswith("tau")
    assert same_state(before, state(ctrl))
    # the message carries the refused torque, not the one restored after the rollback
    j = int(info.value.quantity[3:]) - 1
    assert info.value.value == result.tau[over, j]
    assert abs(info.value.value) > LIMITED.actuation.torque_limit[j]
    assert f"computed {float(result.tau[over, j])!r}" in str(info.value)


def test_paper_realistic_never_returns_more_than_its_limits():
    """The issue's case: paper-realistic returned 71.9 N m against a 50 N m limit."""
    scenario = scenarios.load("paper-realistic", ["duration=0.5"])
    result = simulate(scenario)
    ctrl = RealtimeController(scenario)
    limit = np.array(scenario.actuation.torque_limit)
    worst = 0.0
    for k in range(len(result.t)):
        tau = ctrl.step(result.t[k], result.q[k])
        worst = max(worst, float(np.max(np.abs(tau) / limit)))
    assert worst <= 1.0


def test_reset_and_warm_up_leave_a_fresh_controller(run):
    fresh = RealtimeController(SHORT)
    initial = state(fresh)
    fresh.warm_up()
    assert same_state(initial, state(fresh))  # warm_up touched nothing
    used = stepped(run, 100)
    used.miss(run.t[100])
    used.reset()
    assert same_state(initial, state(used))
    for k in range(30):
        assert np.array_equal(used.step(run.t[k], run.q[k]), run.tau[k])


def test_start_from_a_measurement_removes_the_initial_innovation(run):
    """Started from the measured angles (robot held 0.01 rad off the scenario's start
    pose), the GPI observer's first period has no innovation: its velocity estimate at
    t_1 is the model's prediction from rest, T H^-1(q) (tau_0 - N(q, 0)), eq. (15)-(16)
    with x2_hat = z_hat = 0. Started at the scenario's pose it also sees a 0.01 rad error."""
    q = run.q[0] + 0.01
    robot = CRSA465()
    started, default = RealtimeController(SHORT), RealtimeController(SHORT)
    started.start(q)
    tau0 = started.step(0.0, q).copy()
    default.step(0.0, q)
    started.step(0.001, q)
    default.step(0.001, q)
    predicted = 0.001 * np.linalg.solve(robot.H(q), tau0 - robot.N(q, np.zeros(3)))
    assert np.allclose(started.qd_hat, predicted, rtol=1e-9, atol=1e-15)  # rounding only
    assert np.max(np.abs(default.qd_hat - predicted)) > 0.1  # rad/s from the 0.01 rad error


def test_missed_instants_must_be_declared(run):
    ctrl = stepped(run, 10)
    with pytest.raises(ConfigError) as info:
        ctrl.step(run.t[11], run.q[11])
    assert "miss(t)" in str(info.value)
    held = ctrl.tau_commanded.copy()
    tau = ctrl.miss(run.t[10])
    assert np.array_equal(tau, run.tau[9])  # the drives hold the last torque
    assert np.array_equal(ctrl.tau_commanded, held) and ctrl.missed == 1
    ctrl.step(run.t[11], run.q[11])
    with pytest.raises(ConfigError):
        RealtimeController(SHORT).miss(0.0)  # nothing to hold before the first sample


def test_a_missed_sample_in_a_closed_loop_costs_little():
    """Our plant stepped by hand with the per-step controller, one sample in 50 missed:
    the force tracking stays within 0.5 N of the unmissed loop (lam ~ 12-30 N here)."""
    from sensorless.simulate import loop_arguments, prepare
    from sensorless.plant import rk4_step

    from sensorless.plant import work_size

    prep = prepare(SHORT)
    args = loop_arguments(prep, keep=False)
    plant = args.plant
    work = np.zeros(work_size(3))
    out = []
    for miss_every in (0, 50):
        ctrl = RealtimeController(SHORT)
        q, qd = plant.q.copy(), np.zeros(3)
        q_next, qd_next = np.zeros(3), np.zeros(3)
        lams = []
        for k in range(ctrl.n_steps):
            t = k * ctrl.control_period
            tau = ctrl.miss(t) if miss_every and k % miss_every == 7 else ctrl.step(t, q)
            lams.append(rk4_step(args.robot, args.surface, q, qd, tau.copy(),
                                 plant.p_schedule[0], plant.params, ctrl.control_period, work,
                                 q_next, qd_next))
            q, qd = q_next.copy(), qd_next.copy()
        out.append(np.array(lams))
    assert np.max(np.abs(out[0] - out[1])) < 0.5
    assert np.max(np.abs(out[0] - out[1])) > 0  # the misses did change something


def test_budget_counts_and_raises_overruns(run):
    ctrl = RealtimeController(SHORT, budget=1e-12)  # every call overruns
    for k in range(5):
        ctrl.step(run.t[k], run.q[k])
    assert ctrl.overruns == 5 and ctrl.worst_call_s > 0
    ctrl = RealtimeController(SHORT, budget=10.0)
    for k in range(5):
        ctrl.step(run.t[k], run.q[k])
    assert ctrl.overruns == 0
    ctrl = RealtimeController(SHORT, budget=1e-12, on_overrun="raise")
    with pytest.raises(BudgetOverrun) as info:
        ctrl.step(run.t[0], run.q[0])
    assert np.array_equal(info.value.tau, run.tau[0])  # the torque is computed and handed over
    with pytest.raises(ConfigError):
        RealtimeController(SHORT, budget=-1.0)


def test_public_references_match_the_physics(run):
    ctrl = RealtimeController(SHORT)
    robot = CRSA465()
    for k in (0, 17, 299):
        t = run.t[k]
        assert np.array_equal(ctrl.q_des(t), run.q_des[k])
        assert np.allclose(ctrl.x_des(t), robot.fk(ctrl.q_des(t)), atol=1e-12)  # FK of q_d
        lam = 12 + 50 * (1 - np.exp(-t / 2)) + 15 * np.sin(np.pi * t / 2)  # eq. (47), t < 6 s
        assert ctrl.lam_des(t) == pytest.approx(lam, abs=1e-9)
    assert np.array_equal(ctrl.start_pose, run.q[0])
    assert not ctrl.start_pose.flags.writeable
    with pytest.raises(ConfigError):
        ctrl.q_des(0.0005)  # not a control instant


def test_worked_example_runs_at_1khz():
    done = subprocess.run([sys.executable, str(ROOT / "examples" / "realtime_loop.py"),
                           "--duration", "1.5"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    line = done.stdout.strip()
    assert "missed 7 (refused 1)" in line  # 6 dropped (k = 250, ..., 1500) + the glitched read
    error = float(line.split("max |lam - lam_des| after 1 s ")[1].split(" N")[0])
    assert error < 1.0  # N; the method tracks lam_d on this user's wall within ~0.1 N


def test_an_observer_overflow_in_a_missed_period_is_a_divergence(run):
    """miss() propagates the observer with the held torque; when that overflows (here:
    each observer state entry in turn set to 1e308, of which those the propagation
    multiplies overflow) the call raises DivergenceError naming the entry and the value it
    computed, and the state is unchanged (the instant can be stepped); when it does not
    overflow, the state stays finite."""
    ctrl = stepped(run, 10)
    size = len(ctrl._obs_state)
    overflowed = []
    for i in range(size):
        ctrl.reset()
        for k in range(10):
            ctrl.step(run.t[k], run.q[k])
        ctrl._obs_state[i] = 1e308
        before = state(ctrl)
        try:
            ctrl.miss(run.t[10])
        except DivergenceError as info:
            assert info.quantity.startswith("observer state[")
            overflowed.append(int(info.quantity[len("observer state["):-1]))
            assert not np.isfinite(info.value)  # the overflowed value it computed
            assert same_state(before, state(ctrl)) and ctrl._obs_state[i] == 1e308
        else:
            assert np.all(np.isfinite(ctrl._obs_state))
    # the entries past the joints' count, where the message's lookup used to fail
    assert max(overflowed) >= ctrl._n, overflowed


@pytest.fixture(scope="module")
def fuzzed():
    return RealtimeController(SHORT)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(entry=st.integers(0, 63), magnitude=st.floats(1e150, 1.7e308),
       negative=st.booleans(), calls=st.lists(st.booleans(), min_size=1, max_size=6))
def test_fuzzed_step_and_miss_raise_only_documented_errors(fuzzed, run, entry, magnitude,
                                                          negative, calls):
    """Random step/miss sequences after a corrupted (huge) observer state entry: every
    call either returns a finite torque within nothing-changed semantics or raises one of
    the documented errors (DivergenceError, ConfigError), never IndexError or another
    exception, and a refused call leaves the state unchanged."""
    ctrl = fuzzed
    ctrl.reset()
    for k in range(3):
        ctrl.step(run.t[k], run.q[k])
    ctrl._obs_state[entry % len(ctrl._obs_state)] = -magnitude if negative else magnitude
    k = 3
    for is_miss in calls:
        before = state(ctrl)
        try:
            tau = ctrl.miss(run.t[k]) if is_miss else ctrl.step(run.t[k], run.q[k])
        except (DivergenceError, ConfigError):
            assert same_state(before, state(ctrl))
            continue
        assert np.all(np.isfinite(tau))
        k += 1
