"""Targets streamed into the per-step controller (`RealtimeController(references="online")`,
`reference_online`): streaming a shipped path reproduces its precomputed run, also on a
plant with drives the model lacks; a pose target is reached smoothly, a force step is
followed; memory does not grow with the run time; and the robot programmer's API (the
surface at the pose, TimingError, top-level exceptions)."""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest

import sensorless
from sensorless import ConfigError, RealtimeController, TimingError, scenarios
from sensorless.reference_online import quintic_sigma
from sensorless.reference_sources import UNBOUNDED
from sensorless.stepped_plant import ScenarioPlant

PAPER = scenarios.load("paper-fig2-3", ["duration=2.0"])
# what the model lacks: reflected rotor inertia and viscous drive damping on every joint
DRIVES = scenarios.load("paper-fig2-3", ["duration=2.0", "plant.unmodelled.armature=0.02",
                                         "plant.unmodelled.damping=0.5"])


def arc_length(surface, x):
    """The arc length s of the surface point (x, y) (`InclinedLine.point` inverted)."""
    return (x[0] - surface.offset) / math.cos(surface.angle)


def streamer(ctrl, path):
    """set_target(i): the precomputed path's pose and force of instant i as a target."""
    surface = ctrl._prep.surface

    def stream(i):
        x = path.x_des[i]
        if x.shape[0] == 12:
            ctrl.set_target(position=x[:3], orientation=x[3:].reshape(3, 3),
                            force=path.lam_des[i])
        else:
            ctrl.set_target(position=arc_length(surface, x), orientation=x[2],
                            force=path.lam_des[i])
    return stream


def run(scenario, ctrl, steps, before_step=None):
    """ctrl against the scenario's plant for `steps` periods: (q, true lam) per instant."""
    plant = ScenarioPlant(scenario)
    if scenario.plant.engine == "mujoco":
        ctrl.start(plant.q)
    T = ctrl.control_period
    q_log, lam_log = np.empty((steps, len(plant.q))), np.empty(steps)
    for k in range(steps):
        if before_step is not None:
            before_step(k)
        q = plant.q
        tau = ctrl.step(k * T, q)
        lam_log[k] = plant.period(tau)
        q_log[k] = q
    return q_log, lam_log


@pytest.mark.parametrize("scenario", [PAPER, DRIVES], ids=["our-plant", "unmodelled-drives"])
def test_streaming_the_shipped_path_reproduces_the_precomputed_run(scenario):
    """The path's pose of instant k + 1 set before step k (one period of look-ahead) gives
    the precomputed references but for qd_des, qdd_des, which are central differences of
    the IK instead of J^-1 xd (O(T^2): 1e-7 rad/s here): the closed loops agree to 1e-6
    rad and 1e-3 N (the target). The last instant is left out: there the precomputed path,
    cut mid-motion at 2 s, takes one-sided differences and the stream has no next pose."""
    pre = RealtimeController(scenario)
    path = pre._source
    K = len(path.q_des)
    q_pre, lam_pre = run(scenario, pre, K)
    on = RealtimeController(scenario, references="online")
    stream = streamer(on, path)
    q_on, lam_on = run(scenario, on, K, lambda k: stream(k + 1) if k + 1 < K else None)
    assert np.abs(q_on - q_pre)[:-1].max() <= 1e-6
    assert np.abs(lam_on - lam_pre)[:-1].max() <= 1e-3
    assert lam_pre.max() > 10.0  # in contact and pressing: the comparison means something


@pytest.mark.slow
def test_streaming_on_the_panda_in_mujoco_with_drives_the_model_lacks():
    """The same on a 7-joint arm in 3-D (the posture-optimal IK of `tasks_spatial` on line)
    with MuJoCo as the plant and drive armature and damping the model lacks: 1e-6 rad and
    1e-3 N (measured without the drives: 1.2e-9 rad, 1.5e-8 N). x_des is the 12-number
    pose, its rotation orthonormal."""
    pytest.importorskip("mujoco")
    scenario = scenarios.load("panda-table-circle", [
        "duration=1.0", "plant.engine=mujoco", "plant.unmodelled.armature=0.05",
        "plant.unmodelled.damping=0.2"])
    pre = RealtimeController(scenario)
    path = pre._source
    K = len(path.q_des)
    q_pre, lam_pre = run(scenario, pre, K)
    on = RealtimeController(scenario, references="online")
    stream = streamer(on, path)
    q_on, lam_on = run(scenario, on, K, lambda k: stream(k + 1) if k + 1 < K else None)
    assert np.abs(q_on - q_pre)[:-1].max() <= 1e-6
    assert np.abs(lam_on - lam_pre)[:-1].max() <= 1e-3
    assert lam_pre[100:].min() > 5.0  # pressing on the table throughout
    x = on.x_des((K - 1) * on.control_period)
    R = x[3:].reshape(3, 3)
    assert x.shape == (12,) and np.allclose(R @ R.T, np.eye(3), atol=1e-12)


@pytest.mark.slow
def test_the_closed_loop_runs_an_online_source_as_the_controller_does():
    """The reference-source hook in `loop.closed_loop`: the loop with an online source (a
    move set before the run) gives, bit for bit, the run of the per-step controller with
    the same target against the same plant: the same kernels in both."""
    from sensorless.loop import closed_loop
    from sensorless.simulate import loop_arguments

    ctrl = RealtimeController(PAPER, references="online", duration=PAPER.duration)
    s0 = arc_length(ctrl._prep.surface, ctrl._source.poses[0])
    ctrl.set_target(position=s0 + 0.03, duration=0.8, force=15.0, force_duration=0.5)
    source = type(ctrl._source)(*[a.copy() for a in ctrl._source])  # before any step
    K = ctrl.n_steps
    q_ctrl, _ = run(PAPER, ctrl, K)
    args = loop_arguments(ctrl._prep)._replace(references=source)
    n_done, status, _ = closed_loop(args)
    assert (n_done, status) == (K, 0)
    assert np.array_equal(args.logs.q, q_ctrl)


def test_a_pose_target_is_reached_smoothly_and_held():
    """5 cm along the surface in 1 s: the desired tool point follows the quintic (to the
    IK's 1e-9 m), ends exactly on the target at rest, and the real tool, driven by the
    controller on our plant, is within 1 mm of it 1 s later (the paper's steady tracking
    error is a fraction of a millimetre)."""
    ctrl = RealtimeController(PAPER, references="online")
    robot, surface = ctrl.robot, ctrl._prep.surface
    s0 = arc_length(surface, ctrl._source.poses[0])
    ctrl.set_target(position=s0 + 0.05, duration=1.0)
    T = ctrl.control_period
    desired, q_des = [], []

    def record(k):
        if k:
            desired.append(ctrl.x_des((k - 1) * T))
            q_des.append(ctrl.q_des((k - 1) * T))

    q_log, _ = run(PAPER, ctrl, 2001, record)
    desired, q_des = np.array(desired), np.array(q_des)
    s = np.array([arc_length(surface, x) for x in desired])
    u = np.clip(np.arange(len(s)) * T / 1.0, 0, 1)  # the move starts at instant 0 (rest)
    expected = s0 + 0.05 * np.array([quintic_sigma(v) for v in u])
    assert np.abs(s - expected).max() <= 1e-9
    # smooth: the joint references' second differences stay at the quintic's size
    # (5.77 x 0.05 m / 1 s^2 peak acceleration, ~0.3 rad/s^2 through J^-1 here)
    qdd = np.diff(q_des, 2, axis=0) / T ** 2
    assert np.abs(qdd).max() < 2.0
    x_end = robot.fk(q_log[-1])
    target = surface.point(s0 + 0.05)
    assert math.hypot(x_end[0] - target[0], x_end[1] - target[1]) <= 1e-3


@pytest.mark.parametrize("scenario", [PAPER, DRIVES], ids=["our-plant", "unmodelled-drives"])
def test_a_force_step_is_followed(scenario):
    """lam_d 10 -> 20 -> 5 N, each over 0.2 s: the true contact force is within 0.5 N of
    each level 0.5 s after its step (measured: 0.17 N at most, with or without the drives)
    and the estimate within 1 N of the truth (measured: 0.05 N)."""
    ctrl = RealtimeController(scenario, references="online")
    T = ctrl.control_period
    levels = {0: 10.0, 1000: 20.0, 2000: 5.0}

    def change(k):
        if k in levels:
            ctrl.set_target(force=levels[k], force_duration=0.2)

    steps = 3000
    plant_lam, lam_hat = np.empty(steps), np.empty(steps)
    plant = ScenarioPlant(scenario)
    for k in range(steps):
        change(k)
        tau = ctrl.step(k * T, plant.q)
        lam_hat[k] = ctrl.lam_hat
        plant_lam[k] = plant.period(tau)
    for start, level in levels.items():
        settled = slice(start + 500, start + 1000)
        assert np.abs(plant_lam[settled] - level).max() <= 0.5, level
        assert np.abs(lam_hat[settled] - plant_lam[settled]).max() <= 1.0, level


def test_memory_does_not_grow_with_the_run_time():
    """A 24 h controller holds what a 10 s one holds, and 100,000 periods allocate nothing
    that stays (tracemalloc sees numpy's allocations)."""
    day = RealtimeController(PAPER, references="online", duration=86400.0)
    endless = RealtimeController(PAPER, references="online")
    assert day.n_steps == 86_400_001 and endless.n_steps == UNBOUNDED
    nbytes = sum(a.nbytes for a in day._source)
    assert nbytes == sum(a.nbytes for a in endless._source) and nbytes < 10_000
    T = endless.control_period
    q = np.array(endless.start_pose)
    endless.warm_up()
    for k in range(1000):
        endless.step(k * T, q)
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for k in range(1000, 101_000):
        endless.step(k * T, q)
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    assert grown < 1000  # bytes: a few Python objects at most, none per step


def test_targets_are_checked():
    pre = RealtimeController(PAPER)
    with pytest.raises(ConfigError, match="references='online'"):
        pre.set_target(force=10.0)
    ctrl = RealtimeController(PAPER, references="online")
    for kwargs, field in [(dict(position=float("nan")), "position"),
                          (dict(position=(0.1, 0.2)), "position"),
                          (dict(force=10.0, force_duration=1.0, force_rate=5.0), "force_rate"),
                          (dict(position=0.3, duration=-1.0), "duration"),
                          (dict(position=0.3, speed=0.0), "speed"),
                          (dict(orientation=0.1, speed=0.1), "speed")]:
        with pytest.raises(ConfigError) as info:
            ctrl.set_target(**kwargs)
        assert info.value.field == field and "\n" not in str(info.value)


def test_an_unreachable_target_is_refused_with_the_state_unchanged():
    """A pose 2 m along the surface is beyond the arm's reach: the step that would need
    it raises one ConfigError line and changes nothing; a reachable target then goes on."""
    ctrl = RealtimeController(PAPER, references="online")
    q = np.array(ctrl.start_pose)
    T = ctrl.control_period
    first = ctrl.step(0.0, q).copy()
    ctrl.set_target(position=2.0)
    with pytest.raises(ConfigError, match="did not converge") as info:
        ctrl.step(T, q)
    assert info.value.field == "target"
    assert ctrl.t == 0.0
    assert np.array_equal(ctrl._tau, first)  # the torque of the last accepted step
    s0 = arc_length(ctrl._prep.surface, ctrl._source.poses[0])
    ctrl.set_target(position=s0)
    ctrl.step(T, q)
    assert ctrl.t == T


def test_timing_faults_raise_timing_error_a_config_error():
    ctrl = RealtimeController(PAPER)
    q = np.array(ctrl.start_pose)
    ctrl.step(0.0, q)
    with pytest.raises(TimingError) as info:
        ctrl.step(0.0, q)
    assert isinstance(info.value, ConfigError) and info.value.field == "t"
    for name in ("TimingError", "ImplausibleSample", "BudgetOverrun"):
        assert name in sensorless.__all__ and getattr(sensorless, name) is getattr(
            sensorless.realtime, name)


def test_surface_at_is_the_gradient_of_phi():
    """J_phi at a pose near the start is d phi / dq (central differences, 1e-6 rad: error
    ~1e-12 m/rad), normal the surface's unit normal, phi the distance (pressed in by
    lam_d(0) / k_e at the compliant start, or 0 on a rigid surface)."""
    ctrl = RealtimeController(PAPER)
    q = np.array(ctrl.start_pose) + np.array([0.01, -0.02, 0.03])
    terms = ctrl.surface_at(q)
    h = 1e-6
    numeric = [(ctrl.surface_at(q + h * e).phi - ctrl.surface_at(q - h * e).phi) / (2 * h)
               for e in np.eye(3)]
    assert np.allclose(terms.J_phi, numeric, atol=1e-8)
    assert np.allclose(terms.normal, ctrl._prep.surface.J_phi_x, atol=1e-15)
    x = ctrl.robot.fk(q)
    assert terms.phi == pytest.approx(float(ctrl._prep.surface.phi(x[0], x[1])), abs=1e-12)
