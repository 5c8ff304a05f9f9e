"""The compliant unilateral contact on 3-D surfaces (`contact`, the generic plant): the
force law against the state, lift-off, the energy balance of a bounce with friction, the
event location against plain RK4, Coulomb stick and slip, and the groove's two contacts.
All on the Panda (the plant's n-joint kernels on a URDF arm)."""

import math

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")
pytestmark = pytest.mark.slow  # each compiles the plant kernels for its surface (~1-3 min)

from sensorless import plant as pl  # noqa: E402
from sensorless.contact import contact_force  # noqa: E402
from sensorless.robots.interface import task_sizes  # noqa: E402
from sensorless.robots.urdf import UrdfRobotConfig  # noqa: E402
from sensorless.surfaces_groove import Groove  # noqa: E402
from sensorless.surfaces_spatial import Cylinder, Plane, Sphere  # noqa: E402

PANDA = dict(urdf="example-robot-data/panda", tool_frame="panda_hand_tcp",
             joints=[f"panda_joint{i}" for i in range(1, 8)],
             locked={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0})
Q_READY = np.radians([0.0, -45.0, 0.0, -135.0, 0.0, 90.0, 45.0])  # tool down at (0.31, 0, 0.49)
K, B = 1e5, 50.0  # N/m, N s/m: a lightly damped contact (damping ratio ~0.05), so it bounces


@pytest.fixture(scope="module")
def panda():
    return UrdfRobotConfig(**PANDA).build()


class Run:
    """The plant stepped with a constant torque, every state kept."""

    def __init__(self, robot, surface, q0, qd0, tau, h, steps, events=True, **contact):
        self.robot, self.surface = robot, surface
        self.options = {**dict(contact="compliant", stiffness=K, damping=B), **contact}
        params = pl.plant_params(robot.n, **self.options)
        work = np.zeros(pl.work_size(robot.n, *task_sizes(robot)))
        bundle, sb = robot.bundle(), surface.bundle()
        p = robot.p_nominal.view()
        p.flags.writeable = False  # as the loop passes it: its cached plant kernels load
        step = pl.rk4_step if events else pl.rk4_only_step
        q, qd = np.array(q0, float), np.array(qd0, float)
        qn, qdn = np.zeros(robot.n), np.zeros(robot.n)
        self.q, self.qd, self.lam = [q.copy()], [qd.copy()], []
        for _ in range(steps):
            tau_k = tau(q, qd) if callable(tau) else tau
            self.lam.append(step(bundle, sb, q, qd, tau_k, p, params, h, work, qn, qdn))
            q[:], qd[:] = qn, qdn
            self.q.append(q.copy())
            self.qd.append(qd.copy())
        self.q, self.qd = np.array(self.q), np.array(self.qd)
        self.h, self.tau, self.params = h, None if callable(tau) else np.asarray(tau, float), params

    def tool(self, k):
        """(p, v) of the tool point at sample k."""
        J_v = self.robot.jacobian(self.q[k])[0:3]
        return self.robot.tool_pose(self.q[k])[0:3], J_v @ self.qd[k]


def _start(robot, gap, v_tool, surface_normal=(0.0, 0.0, 1.0)):
    """A plane `gap` below the ready pose's tool point and the joint velocity that moves
    the tool point with v_tool (least squares)."""
    p0 = robot.tool_pose(Q_READY)[0:3]
    n = np.asarray(surface_normal, float)
    plane = Plane(tuple(p0 - gap * n), tuple(n))
    qd0 = np.linalg.lstsq(robot.jacobian(Q_READY)[0:3], np.asarray(v_tool, float),
                          rcond=None)[0]
    return plane, qd0


def test_force_law_and_lift_off(panda):
    """A tool thrown down onto a table bounces: at every sample lam equals
    max(0, k delta + b deltadot) from the state's own penetration and its rate (to
    round-off), is exactly 0 off the surface and while the damper would pull (lift-off),
    and the tool leaves the surface again (phi > 0 after the bounce)."""
    plane, qd0 = _start(panda, 1e-3, (0.0, 0.0, -0.1))
    run = Run(panda, plane, Q_READY, qd0, panda.g(Q_READY), 1e-4, 400)
    gaps, pulls, touching = 0, 0, 0
    for k, lam in enumerate(run.lam):
        p, v = run.tool(k)
        phi, phi_dot = plane.phi(p), plane.gradient(p) @ v
        law = -K * phi - B * phi_dot
        if phi >= 0.0:
            assert lam == 0.0  # exactly: off the surface nothing touches
            gaps += 1
        elif law <= 0.0:
            assert lam == 0.0  # exactly: the surface never pulls
            pulls += 1
        else:
            assert lam == pytest.approx(law, rel=1e-9, abs=1e-9)  # round-off of J qd
            touching += 1
    assert touching > 50 and gaps > 100 and pulls > 0  # touched, bounced, lifted off by the damper
    assert plane.phi(run.tool(len(run.lam))[0]) > 0.0  # it left the table


def _energy(run, k, model, data, D):
    """Kinetic + gravity potential - the constant torque's potential + the spring's."""
    robot, q, qd = run.robot, run.q[k], run.qd[k]
    pin.computePotentialEnergy(model, data, robot.pin_q(q))
    p, _ = run.tool(k)
    delta = max(-run.surface.phi(p), 0.0)
    return (0.5 * qd @ robot.H(q) @ qd + data.potential_energy - run.tau @ q
            + 0.5 * K * delta * delta)


def _dissipation_rate(run, k, D, inside=None, phi_dot=None):
    """(lam - k delta) deltadot - f_t . v_t + qd^T D qd at sample k (W): what the damper,
    the friction and the joints' viscous friction take. inside / phi_dot: evaluate at the
    surface (delta = 0+, on the side given) with that normal rate (an event's instant)."""
    p, v = run.tool(k)
    n = run.surface.gradient(p)
    phi = run.surface.phi(p) if inside is None else (-1e-300 if inside else 1.0)
    phi_dot = n @ v if phi_dot is None else phi_dot
    mu, b_t, v_s = (run.params[pl.FRICTION_COEFFICIENT], run.params[pl.VISCOUS],
                    run.params[pl.FRICTION_VELOCITY])
    lam, f_x, f_y, f_z = contact_force(phi, phi_dot, n, v, K, B, mu, b_t, v_s)
    delta = max(-phi, 0.0)
    return (lam - K * delta) * -phi_dot - np.array([f_x, f_y, f_z]) @ v \
        + run.qd[k] @ D @ run.qd[k]


def test_bounce_energy_balance(panda):
    """A bounce with friction (mu = 0.3, b_t = 5 N s/m, the tool sliding at 5 cm/s): the
    change of the energy (kinetic + potential + the spring's, minus the constant torque's
    work) equals minus the damper's, the friction's and the joints' dissipation, the
    integral of their power over the run (trapezoids on the 1e-5 s samples, split at the
    touch and lift-off instants). 1e-4 of the dissipated energy: the trapezoids' error on
    the power's curvature over 1e-5 s (measured 1.1e-6)."""
    plane, qd0 = _start(panda, 1e-3, (0.05, 0.0, -0.1))
    run = Run(panda, plane, Q_READY, qd0, panda.g(Q_READY), 1e-5, 4000,
              friction_coefficient=0.3, viscous_friction=5.0)
    model, data = panda.pin_model, panda.pin_model.createData()
    D = np.diag(panda.drive_values()[0])
    steps = len(run.lam)
    phis = np.array([plane.phi(run.tool(k)[0]) for k in range(steps + 1)])
    rates = [_dissipation_rate(run, k, D) for k in range(steps + 1)]
    dissipated = 0.0
    for k in range(steps):
        if (phis[k] > 0) == (phis[k + 1] > 0):
            dissipated += 0.5 * run.h * (rates[k] + rates[k + 1])
            continue
        s = phis[k] / (phis[k] - phis[k + 1])  # the crossing, linearly interpolated
        p0, v0 = run.tool(k)
        p1, v1 = run.tool(k + 1)
        rate = (1 - s) * (plane.gradient(p0) @ v0) + s * (plane.gradient(p1) @ v1)
        before = _dissipation_rate(run, k, D, inside=phis[k] < 0, phi_dot=rate)
        after = _dissipation_rate(run, k + 1, D, inside=phis[k + 1] < 0, phi_dot=rate)
        dissipated += 0.5 * run.h * (s * (rates[k] + before) + (1 - s) * (after + rates[k + 1]))
    change = _energy(run, steps, model, data, D) - _energy(run, 0, model, data, D)
    assert dissipated > 1e-3  # J: the bounce dissipates (damper and friction)
    assert np.any(phis < 0) and phis[-1] > 0  # touched and left
    assert change == pytest.approx(-dissipated, rel=1e-4)


def test_event_location_against_plain_rk4(panda):
    """Across touch and lift-off the located step (fixed modes between switches, the
    switches found) keeps RK4's order where plain RK4 drops to first: at the loop's plant
    step (1e-4 s) the tool point after a bounce (b = 500 N s/m: a 50 N jump at touch) is
    within 1e-11 m of a 1e-6 s reference (measured 2.3e-13 m), plain RK4 beyond 1e-8 m
    (measured 9.0e-8 m)."""
    global B
    plane, qd0 = _start(panda, 1.05e-3, (0.0, 0.0, -0.1))  # touch inside a coarse step
    tau = panda.g(Q_READY)
    saved, B = B, 500.0
    try:
        ref = Run(panda, plane, Q_READY, qd0, tau, 1e-6, 30000)
        located = Run(panda, plane, Q_READY, qd0, tau, 1e-4, 300)
        plain = Run(panda, plane, Q_READY, qd0, tau, 1e-4, 300, events=False)
    finally:
        B = saved
    end = ref.tool(30000)[0]
    assert np.linalg.norm(located.tool(300)[0] - end) < 1e-11
    assert np.linalg.norm(plain.tool(300)[0] - end) > 1e-8


def _rotation_error(R, R0):
    """The rotation vector of R R0^T (small angles: the skew part)."""
    E = R @ R0.T
    return 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])


def _pusher(panda, push):
    """The torque that presses the tool down with 20 N and pushes it along x with `push`
    N, holds its orientation and its y (stiff PD) and damps the null space: only x is
    left to the friction (truth-fed: a plant test, not a controller)."""
    x0 = panda.tool_pose(Q_READY)
    R0 = x0[3:12].reshape(3, 3)

    def tau(q, qd):
        J = panda.jacobian(q)
        x = panda.tool_pose(q)
        v = J @ qd
        force = np.array([push, -2000.0 * (x[1] - x0[1]) - 100.0 * v[1], -20.0])
        moment = -50.0 * _rotation_error(x[3:12].reshape(3, 3), R0) - 5.0 * v[3:6]
        null = np.eye(7) - J.T @ np.linalg.pinv(J).T
        return panda.g(q) + J.T @ np.concatenate([force, moment]) - null @ (2.0 * qd)
    return tau


def test_coulomb_stick_and_slip(panda):
    """Pressed with 20 N (mu = 0.5: mu lam = 10 N, v_s = 1 mm/s): pushed along the
    table with 5 N the tool sticks (after 0.1 s it creeps at the smoothed law's speed
    v_s atanh(5 / 10) = 0.55 v_s, within 10 %: the lateral hold's share), pushed with 15 N
    it slides (faster than 10 v_s after 0.1 s); at every sample |f_t| <= mu lam, and
    within 1 % of mu lam while sliding faster than 3 v_s (tanh(3) = 0.995)."""
    p0 = panda.tool_pose(Q_READY)[0:3]
    plane = Plane(tuple(p0 + np.array([0.0, 0.0, 2e-4])), (0.0, 0.0, 1.0))  # pressed 0.2 mm
    b = 2000.0  # N s/m: the normal mode near critically damped, so that lam settles
    for push, sticks in ((5.0, True), (15.0, False)):
        run = Run(panda, plane, Q_READY, np.zeros(7), _pusher(panda, push), 1e-4, 2000,
                  friction_coefficient=0.5, friction_velocity=1e-3, damping=b)
        speeds = []
        for k, lam in enumerate(run.lam):
            p, v = run.tool(k)
            _, f_x, f_y, f_z = contact_force(plane.phi(p), v[2], plane.gradient(p), v, K, b,
                                             0.5, 0.0, 1e-3)
            f_t = math.hypot(f_x, f_y)
            assert f_z == 0.0 and f_t <= 0.5 * lam * (1 + 1e-12)
            speed = math.hypot(v[0], v[1])
            speeds.append(speed)
            if speed > 3e-3:
                assert f_t == pytest.approx(0.5 * lam, rel=0.01)
        late = np.array(speeds[1000:])
        if sticks:
            assert late == pytest.approx(1e-3 * math.atanh(0.5), rel=0.1)
        else:
            assert late.min() > 1e-2


@pytest.mark.parametrize("kind", ["sphere", "cylinder", "groove"])
def test_other_surfaces_press_at_rest(panda, kind):
    """Pressed along each constraint's normal with 20 N and left to settle for 0.3 s (the
    damper takes the transient), every contact's force is 20 N within 1 % and k delta: the
    sphere (tool outside), the cylinder and each plane of a 90-degree groove on its own."""
    p0 = panda.tool_pose(Q_READY)[0:3]
    depth = 2e-4
    if kind == "sphere":
        surface = Sphere(tuple(p0 - np.array([0.0, 0.0, 0.1 - depth])), 0.1)
    elif kind == "cylinder":
        surface = Cylinder(tuple(p0 - np.array([0.0, 0.0, 0.1 - depth])), (1.0, 0.0, 0.0), 0.1)
    else:
        surface = _groove(p0, np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]), depth)
    normals = (surface.normals if kind == "groove" else np.atleast_2d(surface.gradient(p0)))
    J_v = panda.jacobian(Q_READY)[0:3]
    tau = panda.g(Q_READY) - J_v.T @ (20.0 * normals.sum(axis=0))
    options = dict(contact="compliant", stiffness=K, damping=2000.0)
    plant = pl.ConstrainedPlant(panda, surface, options=tuple(options.items()))
    q, qd = Q_READY.copy(), np.zeros(7)
    for _ in range(3000):
        q, qd, lam = plant.step(q, qd, tau, 1e-4)
    _, lam = plant.dynamics(q, qd, tau)
    p = panda.tool_pose(q)[0:3]
    delta = -np.atleast_1d(surface.phi(p))
    assert np.allclose(np.atleast_1d(lam), 20.0, rtol=0.01)
    # k delta within 0.5 %: the damper's share of the arm's slow residual motion (the
    # constant torque holds only the pressed directions)
    assert np.allclose(np.atleast_1d(lam), K * delta, rtol=5e-3)


def _groove(p0, normals, depth):
    """A groove whose two (orthogonal) planes each lie `depth` into the tool at p0."""
    return Groove(tuple(p0 - depth * normals.sum(axis=0)), tuple(normals[0]), tuple(normals[1]))


def _run(*overrides):
    from sensorless import scenarios
    from sensorless.simulate import simulate

    return simulate(scenarios.load("panda-table-circle", list(overrides)))


def test_scenario_on_a_compliant_table_tracks_the_force():
    """panda-table-circle (3 s, the circle's first 3 s) on the compliant table (1e5 N/m,
    500 N s/m) while the controller still assumes a rigid one: it completes, the force
    stays within 0.5 N of 20 N after 0.5 s (measured 0.078 N over the full 10 s; the rigid
    plant's 0.070 N) and the tool never leaves the table."""
    rigid = _run("duration=3.0")
    soft = _run("duration=3.0", "plant.contact.model=compliant")
    for result in (rigid, soft):
        late = result.t >= 0.5
        assert result.complete
        assert np.max(np.abs(result.lam[late] - result.lam_des[late])) < 0.5
    assert np.all(soft.phi < 0) and np.all(soft.lam > 0)


def test_start_off_the_surface():
    """plant.contact.start_gap = 3 mm: the run starts at rest 3 mm above the table (phi(0)
    = 3 mm, lam = 0 exactly while the gap is open), the paper's controller (no approach
    phase: it presses for 20 N from the first sample) reaches the table within 0.1 s and
    the force settles within 0.5 N of 20 N after 0.5 s."""
    result = _run("duration=1.0", "plant.contact.model=compliant", "plant.contact.start_gap=0.003")
    assert result.complete
    assert result.phi[0] == pytest.approx(0.003, abs=1e-9)
    assert np.all(result.lam[result.phi > 0] == 0.0)
    touch = result.t[np.argmax(result.phi < 0)]
    assert 0 < touch < 0.1
    late = result.t >= 0.5
    assert np.max(np.abs(result.lam[late] - 20.0)) < 0.5


@pytest.mark.parametrize("overrides, field", [
    (["plant.contact.start_gap=0.003"], "plant.contact.start_gap"),  # rigid: bilateral
    (["plant.contact.model=compliant", "plant.engine=mujoco", "plant.mujoco.solref=[0.01,1]"],
     "plant.mujoco.solref"),  # set from k and b, never silently replaced
    (["plant.contact.model=compliant", "plant.contact.start_gap=2"], "plant.contact.start_gap"),
])
def test_what_the_compliant_contact_refuses(overrides, field):
    from sensorless import scenarios
    from sensorless.errors import ConfigError
    from sensorless.simulate import simulate

    with pytest.raises(ConfigError) as info:
        simulate(scenarios.load("panda-table-circle", ["duration=0.01", *overrides]))
    assert info.value.field == field and "\n" not in str(info.value)
