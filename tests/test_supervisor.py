"""The safety supervisor: no effect while it does not trip (bit for bit), and against the
faults of the shipped study `supervisor-faults` it trips within 5 ms of the fault becoming
observable, bounds the true force, never commands a non-finite torque and brings the arm
to rest."""

import dataclasses

import numpy as np
import pytest

from sensorless import scenarios
from sensorless.configio import apply_overrides
from sensorless.errors import ConfigError
from sensorless.simulate import simulate
from sensorless.supervisor import ISO_15066_HAND_TRANSIENT, SupervisorConfig
from sensorless.sweep.study import load_study

FAULT_TIME = 3.0  # s: when the study's faults happen
TRIP_WITHIN = 5e-3  # s: the target (issue's): trip within 5 ms of the fault being observable
FORCE_MARGIN = 1.2  # the target: the true force stays below the limit + 20 %
REST_SPEED = 0.01  # rad/s, within REST_TIME of the trip (the target)
REST_TIME = 1.0


def _members():
    study = load_study("supervisor-faults", validate=False)
    return dict(zip(("vanish", "push", "glitch", "freeze", "model-error", "saturation",
                     "drives"), study.scenarios))


def test_supervisor_off_or_quiet_is_bit_identical():
    """paper-fig2-3 with the supervisor on (it does not trip there) equals the run without
    it bit for bit: the supervisor only reads until it trips."""
    base = scenarios.load("paper-fig2-3")
    on = simulate(dataclasses.replace(base, supervisor=SupervisorConfig(enabled=True)))
    off = simulate(base)
    assert on.fault is None and on.supervised and not off.supervised
    for name in ("q", "qd", "tau", "lam", "lam_hat", "qd_hat", "p_hat"):
        assert np.array_equal(getattr(on, name), getattr(off, name)), name
    assert on.csv_columns()[-1] == "fault" and off.csv_columns()[-1] != "fault"


@pytest.mark.parametrize("fault, observable, reason", [
    # the surface vanishes at 3 s: the tool's measured normal acceleration jumps at once
    # (the pressing force is gone), so it is observable from the next samples on
    ("vanish", FAULT_TIME, "contact loss"),
    # the 50 N push changes the tool's acceleration from its first period
    ("push", FAULT_TIME, None),
    # the glitched sample is the fault itself
    ("glitch", FAULT_TIME, "innovation"),
    # the encoders repeat the 3 s sample: the first one that should have changed is 1 ms
    # later; with no feedback left the brakes hold the arm (`brakes`)
    ("freeze", FAULT_TIME + 1e-3, "frozen encoder"),
])
def test_fault_trips_bounds_force_and_rests(fault, observable, reason):
    # the stability check linearises the loop with its faults: frozen encoders leave the
    # observer without its measurement, a mode it rightly finds growing
    r = simulate(_members()[fault], check=fault != "freeze")
    assert r.complete, r.status
    assert r.fault is not None, "no trip"
    if reason is not None:
        assert r.fault.reason == reason
    assert observable - 1e-9 <= r.fault.time <= observable + TRIP_WITHIN
    assert np.max(r.lam) <= FORCE_MARGIN * ISO_15066_HAND_TRANSIENT
    assert np.all(np.isfinite(r.tau)) and np.all(np.isfinite(r.tau_applied))
    after = r.t >= r.fault.time + REST_TIME
    assert after.any() and np.max(np.abs(r.qd[after])) <= REST_SPEED


def test_no_trip_under_unmodelled_drives_or_model_error():
    """The drives' armature and damping and a 30 % model error leave the loop stable here:
    nothing to trip on (these faults are not observable as a danger)."""
    members = _members()
    for name in ("drives", "model-error"):
        r = simulate(members[name])
        assert r.complete and r.fault is None, (name, r.fault)


def test_result_saves_the_fault(tmp_path):
    from sensorless.results import Result

    r = simulate(_members()["glitch"])
    r.save(tmp_path / "run")
    back = Result.load(tmp_path / "run")
    assert back.fault == r.fault
    table = np.loadtxt(tmp_path / "run" / "timeseries.csv", delimiter=",", skiprows=1)
    code = table[:, -1]
    assert np.all(code[r.t < r.fault.time] == 0) and np.all(code[r.t >= r.fault.time] > 0)


def test_bad_settings_are_refused():
    with pytest.raises(ConfigError, match="supervisor.force_limit"):
        SupervisorConfig(force_limit=-1.0)
    with pytest.raises(ConfigError, match="supervisor.enabled"):
        SupervisorConfig(enabled="yes")
    # a limit below the task's own force: refused, not a trip at t = 0
    sc = scenarios.load("paper-fig2-3", ["supervisor.enabled=true", "supervisor.force_limit=1.0"])
    with pytest.raises(ConfigError, match="supervisor.force_limit"):
        simulate(sc)


@pytest.mark.parametrize("fault", ["vanish", "glitch", "freeze"])
def test_fault_on_mujoco(fault):
    pytest.importorskip("mujoco")
    sc = apply_overrides(_members()[fault], ['plant.engine="mujoco"', 'plant.contact.model="rigid"'])
    r = simulate(sc)
    assert r.fault is not None, r.status
    assert FAULT_TIME - 1e-9 <= r.fault.time <= FAULT_TIME + TRIP_WITHIN
    assert np.max(r.lam) <= FORCE_MARGIN * ISO_15066_HAND_TRANSIENT
    assert np.all(np.isfinite(r.tau_applied))
    after = r.t >= r.fault.time + REST_TIME
    assert after.any() and np.max(np.abs(r.qd[after])) <= REST_SPEED


def test_realtime_controller_reports_the_fault():
    """The per-step API trips like simulate: fed the glitch member's samples, its fault is
    simulate's (the same kernel), and a refused sample trips it too."""
    from sensorless.realtime import ImplausibleSample, RealtimeController

    sc = _members()["glitch"]
    r = simulate(sc)
    ctrl = RealtimeController(sc)
    assert ctrl.supervised and ctrl.fault is None
    y = r.q.copy()
    k_fault = int(round(FAULT_TIME / sc.control_period))
    y[k_fault, 1] += sc.faults.glitch_offset  # what the encoder gave in simulate
    ctrl.start(y[0])
    for k in range(k_fault + 1):
        try:
            ctrl.step(k * sc.control_period, y[k])
        except ImplausibleSample:
            ctrl.miss(k * sc.control_period)
    assert ctrl.fault is not None and ctrl.fault.reason in ("innovation", "implausible sample")
    assert abs(ctrl.fault.time - r.fault.time) < 1e-9


def test_brake_action_stops_the_arm_on_both_plants():
    """The safe action `brake` (stop category 0: torque 0, brakes engaged) on the vanishing
    surface: the commanded torque is 0 from the trip on and the arm stops (the brakes hold
    gravity: their default torque is the supervisor's torque limits, 3 x the task's)."""
    plants = [[]]
    try:
        import mujoco  # noqa: F401
        plants.append(['plant.engine="mujoco"', 'plant.contact.model="rigid"'])
    except ImportError:
        pass
    for extra in plants:
        sc = apply_overrides(_members()["vanish"], ['supervisor.action.kind="brake"', *extra])
        r = simulate(sc)
        assert r.fault is not None and r.fault.reason == "contact loss", (extra, r.fault)
        tripped = r.t >= r.fault.time
        assert np.all(r.tau[tripped] == 0.0)
        after = r.t >= r.fault.time + REST_TIME
        assert np.max(np.abs(r.qd[after])) <= REST_SPEED, extra
        assert np.max(r.lam) <= FORCE_MARGIN * ISO_15066_HAND_TRANSIENT


def test_brake_step_is_coulomb_and_holds():
    """The builtin plant's brake impulse: a joint the brake can stop within the step sticks
    (keeps its angle, speed 0); a faster one loses exactly B h / H_jj per step, so a free
    joint sliding at v stops after v H_jj / B s, the Coulomb deceleration."""
    from sensorless.brakes import BRAKE_SLOT, Brakes
    from sensorless.brakes import _brake_step as brake_step  # the kernel, run as Python
    from sensorless.supervisor import Supervisor

    state = np.zeros(BRAKE_SLOT + 1)
    state[BRAKE_SLOT] = 1.0  # commanded at k = 0
    sup = Supervisor(np.zeros(1), state, np.zeros(1), None)
    brakes = Brakes(np.array([2.0]), np.array([0.5]), np.array([0.0]))
    h = 1e-3
    q, q_next, qd_next = np.array([0.3]), np.array([0.3001]), np.array([0.9 * 2.0 * h / 0.5])
    brake_step(brakes, sup, 0, h, q, q_next, qd_next)
    assert qd_next[0] == 0.0 and q_next[0] == q[0]
    v, steps = 1.0, 0
    while v > 0.0:
        q_next, qd_next = np.array([0.0]), np.array([v])
        brake_step(brakes, sup, 1, h, q, q_next, qd_next)
        v, steps = qd_next[0], steps + 1
    assert abs(steps * h - 1.0 * 0.5 / 2.0) <= h  # v H / B = 0.25 s, to one step
    state[BRAKE_SLOT] = 0.0  # not commanded: nothing
    q_next, qd_next = np.array([0.0]), np.array([1.0])
    brake_step(brakes, sup, 5, h, q, q_next, qd_next)
    assert qd_next[0] == 1.0


def test_mujoco_push_into_the_surface_is_taken_by_the_surface():
    """A 50 N push into MuJoCo's stiff contact for 0.1 s: the surface takes it (the true
    force rises by the push, 36 -> 87 N), while the observer's lam_hat, which estimates the
    net normal force on the arm (contact minus push), stays at lam_d; the only trace in the
    samples is a normal-acceleration blip of 0.23 m/s^2, below the contact-loss limit
    (0.5 m/s^2). Nothing to trip on, and nothing dangerous: the force stays under the limit,
    the arm on its path, and the force returns to lam_d after the push."""
    pytest.importorskip("mujoco")
    sc = apply_overrides(_members()["push"], ['plant.engine="mujoco"',
                                              'plant.contact.model="rigid"'])
    r = simulate(sc)
    from sensorless.simulate import prepare

    refs = prepare(sc).references
    assert r.complete and r.fault is None
    during = (r.t >= FAULT_TIME) & (r.t < FAULT_TIME + sc.faults.push_duration)
    assert np.max(r.lam[during]) - np.max(refs.lam_des[during]) > 0.8 * sc.faults.push_force
    assert np.max(r.lam) <= ISO_15066_HAND_TRANSIENT
    assert np.max(np.abs(r.lam_hat[during] - refs.lam_des[during])) < 1.0  # N: unobserved
    assert np.max(np.abs(r.q - refs.q_des)[r.t >= FAULT_TIME]) < 1e-3  # rad: on its path
    settled = r.t >= FAULT_TIME + sc.faults.push_duration + 0.05
    assert np.max(np.abs(r.lam[settled] - refs.lam_des[settled])) < 5.0  # N: back to lam_d


def test_mujoco_push_along_the_surface_trips_on_torque():
    """A 50 N push along the surface on MuJoCo: the tracking error is the first trace
    (2e-5 rad before, 1e-3 rad at 5 ms), but no more than a +-10 % model error's own
    (3.4e-3 rad), so the default limits see it once the torque passes its limit, at 18 ms
    (the issue's 5 ms is missed here; on our softer compliant contact the normal
    acceleration trips at 4 ms). The force stays under the limit and the arm stops."""
    pytest.importorskip("mujoco")
    sc = apply_overrides(_members()["push"], ['plant.engine="mujoco"',
                                              'plant.contact.model="rigid"',
                                              "faults.push_direction=[-0.3746, -0.9272]"])
    r = simulate(sc)
    assert r.fault is not None and r.fault.reason == "torque"
    assert FAULT_TIME <= r.fault.time <= FAULT_TIME + 0.020  # measured 18 ms
    assert np.max(r.lam) <= FORCE_MARGIN * ISO_15066_HAND_TRANSIENT
    assert np.all(np.isfinite(r.tau_applied))
    after = r.t >= r.fault.time + REST_TIME
    assert np.max(np.abs(r.qd[after])) <= REST_SPEED


def test_groove_is_supervised_per_constraint():
    """The groove (m = 2): supervised, panda-groove runs bit for bit as without the
    supervisor (no false trip on either constraint), and an encoder glitch (joint 2, 0.05
    rad at 1 s) trips it at once (innovation), after which the arm comes to rest with both
    forces bounded and every torque finite."""
    base = scenarios.load("panda-groove")
    on = simulate(dataclasses.replace(base, supervisor=SupervisorConfig(enabled=True)))
    off = simulate(base)
    assert on.fault is None and on.supervised
    for name in ("q", "tau", "lam", "lam_hat"):
        assert np.array_equal(getattr(on, name), getattr(off, name)), name
    glitch = scenarios.load("panda-groove", ["supervisor.enabled=true", "faults.glitch_time=1.0",
                                             "faults.glitch_joint=2"])
    r = simulate(glitch, check=False)  # the check would linearise the glitch too
    assert r.fault is not None and r.fault.reason == "innovation"
    assert 1.0 - 1e-9 <= r.fault.time <= 1.0 + TRIP_WITHIN
    assert np.max(r.lam) <= FORCE_MARGIN * ISO_15066_HAND_TRANSIENT
    assert np.all(np.isfinite(r.tau_applied))
    after = r.t >= r.fault.time + REST_TIME
    assert after.any() and np.max(np.abs(r.qd[after])) <= REST_SPEED


def test_live_controller_commands_the_brakes_of_a_stepped_plant():
    """A RealtimeController (supervised by default) against our plant stepped from Python,
    the encoders frozen at 3 s: it trips for the frozen encoder, returns 0 torque and
    commands the brakes (`ctrl.brakes`); the adapter engages them and the arm comes to rest
    with the force bounded."""
    from sensorless.realtime import RealtimeController
    from sensorless.stepped_plant import ScenarioPlant

    sc = dataclasses.replace(_members()["freeze"], supervisor=SupervisorConfig(),
                             faults=dataclasses.replace(_members()["freeze"].faults,
                                                        freeze_time="never"))
    ctrl, plant = RealtimeController(sc), ScenarioPlant(sc)
    assert ctrl.supervised and not ctrl.brakes
    T, held, engaged = ctrl.control_period, None, False
    speeds, forces = [], []
    for k in range(int(round((FAULT_TIME + 1.5) / T))):
        y = plant.q
        if k * T >= FAULT_TIME - 1e-9:
            held = y if held is None else held  # the encoders repeat this sample
            y = held
        tau = ctrl.step(k * T, y)
        if ctrl.brakes and not engaged:
            assert np.all(tau == 0.0)
            plant.engage_brakes()
            engaged = True
        forces.append(plant.period(tau))
        speeds.append(np.max(np.abs(plant.qd)))
    assert ctrl.fault is not None and ctrl.fault.reason == "frozen encoder"
    assert ctrl.fault.time <= FAULT_TIME + 1e-3 + TRIP_WITHIN
    t = np.arange(len(speeds)) * T
    assert np.max(np.array(speeds)[t >= ctrl.fault.time + REST_TIME]) <= REST_SPEED
    assert np.max(forces) <= FORCE_MARGIN * ISO_15066_HAND_TRANSIENT


@pytest.mark.parametrize("engine", ["builtin", "mujoco"])
def test_vanishing_table_under_the_panda(engine):
    """The Panda (7 joints, 3-D) on panda-table-circle, the table gone at 1 s (our compliant
    table, or MuJoCo's): observable at once (the pressing force is gone: the measured normal
    acceleration jumps), it trips within 5 ms, never commands a non-finite torque, bounds
    the force and brings the arm to rest within 1 s."""
    if engine == "mujoco":
        pytest.importorskip("mujoco")
    plant = ['plant.contact.model="compliant"'] if engine == "builtin" else \
        ['plant.engine="mujoco"']
    sc = scenarios.load("panda-table-circle", ["duration=3.0", "supervisor.enabled=true",
                                               "faults.surface_vanishes=1.0", *plant])
    r = simulate(sc, check=False)  # the check would linearise the lost contact too
    assert r.complete, r.status
    assert r.fault is not None and 1.0 - 1e-9 <= r.fault.time <= 1.0 + TRIP_WITHIN, r.fault
    assert np.all(np.isfinite(r.tau_applied)) and np.all(np.isfinite(r.tau))
    assert np.max(r.lam) <= FORCE_MARGIN * ISO_15066_HAND_TRANSIENT
    after = r.t >= r.fault.time + REST_TIME
    assert after.any() and np.max(np.abs(r.qd[after])) <= REST_SPEED


def test_brake_torque_setting():
    """plant.brakes.torque: "auto", one number for every joint or one per joint; a negative
    one or a list of the wrong length is refused in one line naming the field."""
    from types import SimpleNamespace
    from sensorless.brakes import BrakesConfig, brake_torques
    prep = SimpleNamespace(robot=SimpleNamespace(n=3))
    assert brake_torques(BrakesConfig(torque=40.0), prep).tolist() == [40.0, 40.0, 40.0]
    assert brake_torques(BrakesConfig(torque=[10, 20, 30]), prep).tolist() == [10.0, 20.0, 30.0]
    with pytest.raises(ConfigError, match=r"plant\.brakes\.torque.*a number >= 0"):
        BrakesConfig(torque=-1.0)
    with pytest.raises(ConfigError, match=r"plant\.brakes\.torque.*expected 3 numbers"):
        brake_torques(BrakesConfig(torque=[10, 20]), prep)
    with pytest.raises(ConfigError, match=r"plant\.brakes\.torque"):
        BrakesConfig(torque="on")
