"""What the plant's drives have and the model does not (`plant.unmodelled`): armature a
(H + diag(a)), viscous damping d (-d qd) and Coulomb friction, on our plant for every robot
kind and in MuJoCo (the MJCF joints' armature, damping, frictionloss).

The expectations are independent of the plant's code: the inertia the plant integrates is
read back from its accelerations (linear in tau) and compared with Pinocchio's crba with
`model.armature` (URDF arms) or the robot's own H plus diag(a); the energy an arm loses in
free motion is compared with the integral of qd^T D qd, with the potential energy from
Pinocchio or from the A465's link geometry (conftest); MuJoCo's accelerations with its own
joint armature and damping are compared with ours on random states."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sensorless import ConfigError, ConstrainedPlant, InclinedLine, scenarios
from sensorless.config import UnmodelledConfig
from sensorless.robots import get_robot

ARMATURE = np.array([0.1, 0.05, 0.2, 0.02, 0.1, 0.03, 0.15])
DAMPING = np.array([1.0, 0.5, 2.0, 0.3, 1.0, 0.2, 0.8])
PANDA = dict(urdf="example-robot-data/panda", tool_frame="panda_hand_tcp",
             joints=[f"panda_joint{i}" for i in range(1, 8)],
             locked={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0})


def _far_surface(robot):
    """A surface the arm never reaches, so the compliant contact exerts nothing (lam = 0):
    the plant is then the free arm."""
    if getattr(robot, "spatial", False):
        from sensorless.surfaces_spatial import Plane
        return Plane((0.0, 0.0, -50.0), (0.0, 0.0, 1.0))
    return InclinedLine(68.0, 50.0)  # phi = cos(w) y - sin(w) (x - 50) > 0 within reach


def _robots():
    from sensorless.robots.urdf import UrdfRobotConfig
    out = {"crs-a465": get_robot("crs-a465"),
           "planar-5link": get_robot(scenarios.load("planar-5link-line").robot)}
    try:
        out["panda"] = UrdfRobotConfig(**PANDA).build()
    except ConfigError:  # no Pinocchio
        pass
    return out


ROBOTS = _robots()


def _plant(robot, armature, damping, coulomb=None):
    n = robot.n
    options = (("contact", "compliant"), ("armature", tuple(armature[:n])),
               ("drive_damping", tuple(damping[:n])))
    if coulomb is not None:
        options += (("joint_coulomb", tuple(coulomb[:n])),)
    return ConstrainedPlant(robot, _far_surface(robot), options=options)


def _state(robot, rng):
    lo = np.maximum(robot.q_min, -np.pi)
    hi = np.minimum(robot.q_max, np.pi)
    return rng.uniform(lo, hi), rng.normal(0.0, 1.0, robot.n)


def _plant_inertia(plant, q, qd):
    """The inertia the plant integrates, from its accelerations: qdd is affine in tau with
    slope (H + diag(a))^-1, read column by column with unit torques (exact up to
    round-off: the plant's equation is linear in tau)."""
    n = plant.robot.n
    tau = np.zeros(n)
    qdd0, lam = plant.dynamics(q, qd, tau)
    assert lam == 0.0
    M = np.empty((n, n))
    for k in range(n):
        e = np.zeros(n)
        e[k] = 1.0
        M[:, k] = plant.dynamics(q, qd, e)[0] - qdd0
    return np.linalg.inv(M), qdd0


@pytest.mark.parametrize("name", list(ROBOTS))
def test_armature_adds_exactly_diag_a_to_h_and_damping_d_qd(name):
    """The plant's inertia is H(q) + diag(a); its zero-torque acceleration is
    -(H + diag(a))^-1 (N + d qd), for every robot kind."""
    robot = ROBOTS[name]
    n = robot.n
    a, d = ARMATURE[:n], DAMPING[:n]
    plant = _plant(robot, a, d)
    rng = np.random.default_rng(24)
    for _ in range(10):
        q, qd = _state(robot, rng)
        H_plant, qdd0 = _plant_inertia(plant, q, qd)
        H_expected = robot.H(q) + np.diag(a)
        # inverting the plant's slope twice (Cholesky solve, then inv): ~cond(H) 1e-16,
        # cond(H + diag(a)) < 1e4 here; 1e-9 relative leaves that a 1e3 margin
        assert np.max(np.abs(H_plant - H_expected)) < 1e-9 * np.max(np.abs(H_expected))
        qdd_expected = np.linalg.solve(H_expected, -(robot.N(q, qd) + d * qd))
        assert np.max(np.abs(qdd0 - qdd_expected)) < 1e-9 * max(1.0, np.max(np.abs(qdd_expected)))


def test_armature_is_pinocchios_model_armature():
    """On the Panda: the plant's inertia equals Pinocchio's crba with model.armature = a,
    and its acceleration Pinocchio's aba with the damping torque -(D + d) qd applied."""
    pin = pytest.importorskip("pinocchio")
    if "panda" not in ROBOTS:
        pytest.skip("no Pinocchio")
    robot = ROBOTS["panda"]
    model = robot.pin_model.copy()
    model.armature = ARMATURE.copy()
    data = model.createData()
    plant = _plant(robot, ARMATURE, DAMPING)
    D = np.diag(robot.friction(robot.p_nominal))
    rng = np.random.default_rng(7)
    for _ in range(10):
        q, qd = _state(robot, rng)
        H_plant, qdd0 = _plant_inertia(plant, q, qd)
        H_pin = pin.crba(model, data, q)
        H_pin = np.triu(H_pin) + np.triu(H_pin, 1).T
        assert np.max(np.abs(H_plant - H_pin)) < 1e-9 * np.max(np.abs(H_pin))  # as above
        qdd_pin = pin.aba(model, data, q, qd, -(D + DAMPING) * qd)
        assert np.max(np.abs(qdd0 - qdd_pin)) < 1e-9 * max(1.0, np.max(np.abs(qdd_pin)))


def _potential(name, robot):
    if name == "crs-a465":
        from conftest import potential_energy
        return potential_energy
    if name == "panda":
        pin = pytest.importorskip("pinocchio")
        model = robot.pin_model
        data = model.createData()
        return lambda q: pin.computePotentialEnergy(model, data, q)
    return None


@pytest.mark.parametrize("name", ["crs-a465", "panda"])
def test_energy_balance_with_damping(name):
    """tau = 0, no contact, released with a random velocity: E = 1/2 qd^T (H + diag(a)) qd
    + U falls by the dissipated work, the integral of qd^T (D + diag(d)) qd (the model's
    viscous friction D plus the unmodelled damping d)."""
    if name not in ROBOTS:
        pytest.skip("no Pinocchio")
    robot = ROBOTS[name]
    U = _potential(name, robot)
    n = robot.n
    a, d = ARMATURE[:n], DAMPING[:n]
    plant = _plant(robot, a, d)
    D = np.diag(robot.friction(robot.p_nominal)) + d
    rng = np.random.default_rng(5)
    q, qd = _state(robot, rng)
    qd = 2.0 * qd

    def energy(q, qd):
        return 0.5 * qd @ (robot.H(q) + np.diag(a)) @ qd + U(q)

    h = 2e-4
    E0 = energy(q, qd)
    dissipated, power = 0.0, qd @ (D * qd)
    for _ in range(2500):  # 0.5 s
        q, qd, _ = plant.step(q, qd, np.zeros(n), h)
        power_next = qd @ (D * qd)
        dissipated += 0.5 * h * (power + power_next)  # trapezoid: O(h^2) of the integral
        power = power_next
    lost = E0 - energy(q, qd)
    assert dissipated > 1.0  # the test has teeth: joules are dissipated
    # trapezoid error ~h^2/12 |P''| T, RK4's ~h^4: measured ~1e-7 of the dissipated work;
    # 1e-5 leaves a 100x margin and still catches a damping off by 0.1 %
    assert abs(lost - dissipated) < 1e-5 * dissipated, (lost, dissipated)


def _mujoco_model(name, robot, drives):
    mujoco = pytest.importorskip("mujoco")
    from sensorless import mujoco_plant
    if getattr(robot, "spatial", False):
        xml = mujoco_plant.spatial_mjcf(robot, drives=drives)
    else:
        xml = mujoco_plant.mjcf(mujoco_plant.link_data(robot), drives=drives)
    model = mujoco.MjModel.from_xml_string(xml)
    return mujoco, model, mujoco.MjData(model)


@pytest.mark.parametrize("name", list(ROBOTS))
def test_our_plant_and_mujoco_accelerate_alike_with_armature_and_damping(name):
    """MuJoCo's qacc with the MJCF joints' armature and damping (the model's viscous
    friction plus the unmodelled d) equals our plant's qdd on random states and torques."""
    robot = ROBOTS[name]
    n = robot.n
    a, d = ARMATURE[:n], DAMPING[:n]
    mujoco, model, data = _mujoco_model(name, robot, (a, d, np.zeros(n)))
    assert np.array_equal(model.dof_armature, a)
    plant = _plant(robot, a, d)
    rng = np.random.default_rng(11)
    for _ in range(20):
        q, qd = _state(robot, rng)
        tau = robot.g(q) + rng.normal(0.0, 5.0, n)
        data.qpos[:], data.qvel[:], data.qfrc_applied[:] = q, qd, tau
        mujoco.mj_forward(model, data)
        qdd, _ = plant.dynamics(q, qd, tau)
        # two float64 recursions (ours against MuJoCo's CRB and RNE, 1e-12 on H and the
        # bias, tests/test_mujoco_*.py) through one solve: 1e-9 relative
        assert np.max(np.abs(qdd - data.qacc)) < 1e-9 * max(1.0, np.max(np.abs(qdd)))


def test_mujoco_coulomb_is_frictionloss_and_holds_like_ours():
    """The unmodelled Coulomb friction is MuJoCo's frictionloss; under a torque below it
    an arm at rest stays (nearly) at rest in MuJoCo, as on our plant, while without it it
    moves: both plants hold the same torque."""
    robot = ROBOTS["crs-a465"]
    f_c = np.array([30.0, 30.0, 30.0])
    mujoco, model, data = _mujoco_model("crs-a465", robot, (np.zeros(3), np.zeros(3), f_c))
    assert np.array_equal(model.dof_frictionloss, f_c)
    q = np.radians([30.0, 40.0, -60.0])
    tau = robot.g(q) + np.array([10.0, -10.0, 5.0])  # below f_c on every joint
    data.qpos[:] = q
    data.qfrc_applied[:] = tau
    for _ in range(400):  # 0.1 s
        mujoco.mj_step(model, data)
    # the friction's tanh over 0.01 rad/s is a damping of slope f_c / 0.01 on H_33 = 0.023
    # kg m^2: RK4 is stable below h = 2.78 H_33 0.01 / f_c = 2e-5 s (simulate checks this)
    ours = _plant(robot, np.zeros(3), np.zeros(3), f_c)
    qo, qdo = q.copy(), np.zeros(3)
    for _ in range(10000):
        qo, qdo, _ = ours.step(qo, qdo, tau, 1e-5)
    free = _plant(robot, np.zeros(3), np.zeros(3))
    qf, qdf = q.copy(), np.zeros(3)
    for _ in range(100):
        qf, qdf, _ = free.step(qf, qdf, tau, 1e-3)
    moved = np.max(np.abs(qf - q))
    assert moved > 0.1  # without friction the torque moves the arm (0.75 rad in 0.1 s)
    # our tanh creeps at w_s atanh(tau / f_c), 3.5e-3 rad/s here: measured 4.6e-4 of the
    # free motion; MuJoCo's friction constraint is soft (its default solref) and yields
    # more: measured 3.4e-2. Bounds 2e-3 and 0.1: both hold where the free arm moves.
    assert np.max(np.abs(qo - q)) < 2e-3 * moved
    assert np.max(np.abs(data.qpos - q)) < 0.1 * moved


def test_unmodelled_settings_scalar_or_per_joint_and_refusals():
    sc = scenarios.load("paper-fig2-3", ["plant.unmodelled.armature=0.1",
                                         "plant.unmodelled.damping=[1.0, 2.0, 3.0]"])
    arm, damp, coul = sc.plant.unmodelled.per_joint(3)
    assert arm.tolist() == [0.1] * 3 and damp.tolist() == [1.0, 2.0, 3.0] and not coul.any()
    with pytest.raises(ConfigError) as info:
        scenarios.load("paper-fig2-3", ["plant.unmodelled.armature=-0.1"])
    assert info.value.field == "plant.unmodelled.armature"
    with pytest.raises(ConfigError) as info:
        UnmodelledConfig(coulomb=(1.0, 2.0)).per_joint(3)
    assert info.value.field == "plant.unmodelled.coulomb"
    from sensorless import simulate
    with pytest.raises(ConfigError) as info:
        simulate(scenarios.load("paper-fig2-3", ["plant.unmodelled.damping=[1.0, 2.0]",
                                                 "duration=0.01"]))
    assert info.value.field == "plant.unmodelled.damping"


def test_a_run_sees_the_unmodelled_drives_and_zero_changes_nothing():
    """The closed loop runs on the plant with the drives: the paper's scenario with zero
    unmodelled settings is bit for bit the scenario without them; with armature and damping
    the same controller gives another (still completing) run."""
    from sensorless import simulate
    base = simulate(scenarios.load("paper-fig2-3", ["duration=0.5"]))
    zero = simulate(scenarios.load("paper-fig2-3", ["duration=0.5", "plant.unmodelled.armature=0",
                                                    "plant.unmodelled.damping=[0, 0, 0]"]))
    assert np.array_equal(base.q, zero.q) and np.array_equal(base.lam, zero.lam)
    drives = simulate(scenarios.load("paper-fig2-3", ["duration=0.5",
                                                      "plant.unmodelled.armature=0.05",
                                                      "plant.unmodelled.damping=2"]))
    assert drives.complete
    assert np.max(np.abs(drives.q - base.q)) > 1e-6  # the plant differs: so does the run
