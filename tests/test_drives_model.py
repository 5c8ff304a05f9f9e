"""What real drives have, in the model (robots.urdf "drives", robots.mjcf): per joint
armature (H + diag(a)), viscous damping and Coulomb friction f tanh(qd / v_s), each one
regressor column per joint where declared; their sources ([robot] settings, the URDF's
<dynamics>, an MJCF's joints and actuators); torque limits from the file.

Oracles: Pinocchio's crba with `model.armature` and its Coriolis matrix and gravity for the
regressor identity; MuJoCo's compiler for the MJCF (its mass matrix, bias forces, joint
armature / damping / frictionloss and actuator ranges) against Pinocchio's reading."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

pin = pytest.importorskip("pinocchio")

from sensorless import ConfigError, scenarios  # noqa: E402
from sensorless.robots import interface as rb  # noqa: E402
from sensorless.robots.urdf import UrdfRobotConfig, erd_robots_dir  # noqa: E402

PANDA = dict(urdf="example-robot-data/panda", tool_frame="panda_hand_tcp",
             joints=[f"panda_joint{i}" for i in range(1, 8)],
             locked={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0})
ARMATURE = (0.1, 0.05, 0.2, 0.02, 0.1, 0.03, 0.15)
COULOMB = (0.5, 0.4, 0.3, 0.3, 0.2, 0.1, 0.1)
# float64 recursions of O(n) products of O(1) terms agree to ~1e-15; 1e-10 relative as in
# tests/test_urdf_robot.py (other association orders of the same algorithms)
REL = 1e-10


@pytest.fixture(scope="module")
def declared():
    return UrdfRobotConfig(**PANDA, armature=ARMATURE, damping=1.0, coulomb=COULOMB,
                           coulomb_speed=0.05).build()


def _close(ours, theirs, what):
    scale = max(1.0, np.abs(theirs).max())
    assert np.abs(ours - theirs).max() <= REL * scale, what


def _states(arm, seed, count=30):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = rng.uniform(np.maximum(arm.q_min, -np.pi), np.minimum(arm.q_max, np.pi))
        yield q, rng.normal(0, 1.5, arm.n), rng.normal(0, 1.5, arm.n), rng.normal(0, 3.0, arm.n)


def _pin_model(arm, p):
    """Pinocchio's model of the arm with the parameters p: the links' dynamic parameters
    and the armature of p's columns (so that crba includes it)."""
    model = arm.pin_model.copy()
    n = arm.n
    for j in range(1, n + 1):
        model.inertias[j] = pin.Inertia.FromDynamicParameters(p[10 * (j - 1):10 * j])
    _, armature, _ = arm.drive_values(p)
    model.armature = armature.copy()
    return model


def test_columns_exist_only_where_declared(declared):
    shipped = UrdfRobotConfig(**PANDA).build()
    assert shipped.n_params == 11 * 7  # the Panda's file declares no armature nor Coulomb
    assert declared.n_params == 13 * 7
    assert declared.drive_slices() == {"armature": slice(77, 84), "coulomb": slice(84, 91)}
    viscous, armature, coulomb = declared.drive_values()
    assert viscous.tolist() == [1.0] * 7
    assert armature.tolist() == list(ARMATURE) and coulomb.tolist() == list(COULOMB)
    zero = UrdfRobotConfig(**PANDA, armature=0.0).build()  # declared 0: a column to learn
    assert zero.n_params == 12 * 7 and not np.any(zero.p_nominal[77:])
    assert np.array_equal(zero.H(np.zeros(7)), shipped.H(np.zeros(7)))


def test_inertia_with_armature_is_pinocchios_crba(declared):
    rng = np.random.default_rng(3)
    for q, _, _, _ in _states(declared, seed=1):
        p = declared.p_nominal * rng.uniform(0.5, 1.5, declared.n_params)
        model = _pin_model(declared, p)
        H = pin.crba(model, model.createData(), q)
        H = np.triu(H) + np.triu(H, 1).T
        _close(declared.H(q, p), H, "H with armature")


def test_regressor_identity_with_the_drive_columns(declared):
    """Y(q, qd, v, a) p = H a + C(q, qd) v + D qd + g + f tanh(qd / v_s) for random states
    and random p, with H (armature included), C and g from Pinocchio."""
    rng = np.random.default_rng(9)
    arm = declared
    n = arm.n
    for q, qd, v, a in _states(arm, seed=2):
        p = arm.p_nominal * rng.uniform(0.5, 1.5, arm.n_params)
        model = _pin_model(arm, p)
        data = model.createData()
        H = pin.crba(model, data, q)
        H = np.triu(H) + np.triu(H, 1).T
        C = pin.computeCoriolisMatrix(model, data, q, qd)
        g = pin.computeGeneralizedGravity(model, data, q)
        viscous, _, coulomb = arm.drive_values(p)
        expected = H @ a + C @ v + viscous * qd + g + coulomb * np.tanh(qd / 0.05)
        Y = arm.Y(q, qd, v, a)
        _close(Y @ p, expected, "Y p")
        assert np.array_equal(Y[:, 77:84], np.diag(a))  # the armature's columns
        # libm's tanh (the kernels') and numpy's differ by an ulp
        assert np.abs(Y[:, 84:91] - np.diag(np.tanh(qd / 0.05))).max() <= 2.3e-16
        # N = C qd + D qd + g + Coulomb: the model's nonlinear forces agree
        _close(arm.N(q, qd, p), C @ qd + viscous * qd + g + coulomb * np.tanh(qd / 0.05), "N")


@njit(cache=True)
def _products(robot, q, qd, v, a, p, s, Y, tau, grad):
    rb.regressor_products(robot, rb.at(robot, q), q, qd, v, a, p, s, Y, tau, grad)


def test_regressor_products_with_the_drive_columns(declared):
    rng = np.random.default_rng(4)
    arm = declared
    n, n_p = arm.n, arm.n_params
    for q, qd, v, a in list(_states(arm, seed=6))[:10]:
        p = arm.p_nominal * rng.uniform(0.5, 1.5, n_p)
        s = rng.normal(0.0, 1.0, n)
        tau, grad = np.zeros(n), np.empty(n_p)
        _products(arm.bundle(), q, qd, v, a, p, s, np.empty((n, n_p)), tau, grad)
        Y = arm.Y(q, qd, v, a)
        # the same sums in another association (tests/test_urdf_robot.py)
        assert np.abs(tau - Y @ p).max() <= 1e-12 * np.abs(Y @ p).max()
        assert np.abs(grad - Y.T @ s).max() <= 1e-12 * np.abs(Y.T @ s).max()


def test_urdf_dynamics_friction_declares_coulomb(tmp_path):
    """<dynamics friction> in the URDF makes Coulomb columns with the file's values;
    [robot] coulomb overrides them; a list of the wrong length is refused by field."""
    text = open(f"{erd_robots_dir()}/panda_description/urdf/panda.urdf").read()
    assert text.count('friction="0.0"') == 7
    path = tmp_path / "panda_friction.urdf"
    path.write_text(text.replace('friction="0.0"', 'friction="0.25"'))
    arm = UrdfRobotConfig(**dict(PANDA, urdf=str(path))).build()
    assert arm.n_params == 12 * 7 and arm.drive_values()[2].tolist() == [0.25] * 7
    arm = UrdfRobotConfig(**dict(PANDA, urdf=str(path)), coulomb=0.1).build()
    assert arm.drive_values()[2].tolist() == [0.1] * 7
    with pytest.raises(ConfigError) as info:
        UrdfRobotConfig(**PANDA, armature=[0.1, 0.2]).build()
    assert info.value.field == "robot.armature"
    with pytest.raises(ConfigError) as info:
        UrdfRobotConfig(**PANDA, damping=1.0, friction=[0.1] * 7)
    assert info.value.field == "robot.friction"
    with pytest.raises(ConfigError) as info:
        UrdfRobotConfig(**PANDA, coulomb=-1.0)
    assert info.value.field == "robot.coulomb"


def test_torque_limits_default_to_the_urdf_effort():
    from sensorless.actuation import ActuationConfig
    arm = UrdfRobotConfig(**PANDA).build()
    assert arm.torque_limits().tolist() == [87.0] * 4 + [12.0] * 3
    assert ActuationConfig().limits(7, arm.torque_limits()).tolist() == [87.0] * 4 + [12.0] * 3
    assert np.all(np.isinf(ActuationConfig(torque_limit="none").limits(7, arm.torque_limits())))
    assert np.all(np.isinf(ActuationConfig().limits(3, None)))  # the A465: none
    with pytest.raises(ConfigError) as info:
        ActuationConfig(torque_limit="urdf")
    assert info.value.field == "actuation.torque_limit"


def test_declared_coulomb_is_stick_slip_in_the_plant(declared):
    """The plant has the model's Coulomb friction as its own joint friction (the stiff
    tanh of plant.joint_friction_speed), not the controller's smooth one."""
    from sensorless.simulate import plant_parameters
    schedule = np.stack([declared.p_nominal, declared.p_nominal])
    drives = dict(joint_coulomb=np.full(7, 0.5), joint_friction_speed=0.01,
                  armature=np.zeros(7), drive_damping=np.zeros(7))
    p_plant, out = plant_parameters(declared, schedule, drives)
    assert not np.any(p_plant[:, 84:91]) and np.array_equal(p_plant[:, :84], schedule[:, :84])
    assert np.array_equal(out["joint_coulomb"], 0.5 + np.array(COULOMB))


# --- MJCF ---------------------------------------------------------------------------------

ARM_XML = """<mujoco model="arm3">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="link1" pos="0 0 0.1">
      <joint name="j1" type="hinge" axis="0 0 1" armature="0.1" damping="0.5"
             frictionloss="0.2" range="-2 2"/>
      <inertial pos="0.01 0 0.1" mass="2" fullinertia="0.02 0.021 0.01 0.001 0 0.002"/>
      <body name="link2" pos="0 0 0.2" euler="0.1 0 0.3">
        <joint name="j2" type="hinge" axis="0 1 0" armature="0.05" damping="0.3"/>
        <inertial pos="0.15 0 0.01" mass="1.5" diaginertia="0.005 0.015 0.015"/>
        <body name="link3" pos="0.3 0 0">
          <joint name="j3" type="hinge" axis="0 1 0" armature="0.02" frictionloss="0.1"/>
          <inertial pos="0.1 0.01 0" mass="0.8" diaginertia="0.002 0.006 0.006"/>
          <site name="tip" pos="0.2 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="j1" forcerange="-40 40" forcelimited="true"/>
    <motor joint="j2" ctrlrange="-30 30" ctrllimited="true"/>
    <motor joint="j3" gear="2" ctrlrange="-5 5" ctrllimited="true"/>
  </actuator>
</mujoco>
"""


@pytest.fixture(scope="module")
def mjcf_arm(tmp_path_factory):
    from sensorless.robots.mjcf import MjcfRobotConfig
    path = tmp_path_factory.mktemp("mjcf") / "arm3.xml"
    path.write_text(ARM_XML)
    return str(path), MjcfRobotConfig(mjcf=str(path), tool_frame="tip").build()


def test_mjcf_arm_pinocchio_and_mujoco_read_the_same_file(mjcf_arm):
    """Pinocchio's reading of the MJCF (our arm's H, N and drives) against MuJoCo's
    compiler of the same file: mass matrix (armature included), bias forces plus damping,
    joint armature / damping / frictionloss, and the actuators' torque limits."""
    mujoco = pytest.importorskip("mujoco")
    path, arm = mjcf_arm
    model = mujoco.MjModel.from_xml_path(path)
    data = mujoco.MjData(model)
    viscous, armature, coulomb = arm.drive_values()
    assert np.array_equal(armature, model.dof_armature)
    assert np.array_equal(viscous, model.dof_damping)
    assert np.array_equal(coulomb, model.dof_frictionloss)
    assert arm.torque_limits().tolist() == [40.0, 30.0, 10.0]  # forcerange; ctrl x gear
    assert arm.q_min[0] == -2.0 and arm.q_max[0] == 2.0 and math.isinf(arm.q_max[1])
    H_mj = np.zeros((3, 3))
    for q, qd, _, _ in _states(arm, seed=8):
        data.qpos[:], data.qvel[:] = q, qd
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, H_mj)
        # MuJoCo diagonalises the full inertia and recomposes it: ~1e-15 apart
        _close(arm.H(q), H_mj, "H")
        smooth = arm.N(q, qd) - coulomb * np.tanh(qd / arm.drives.speed)
        _close(smooth, data.qfrc_bias + viscous * qd, "C qd + g + D qd")


def test_mjcf_is_a_robot_kind_of_scenarios(mjcf_arm, tmp_path):
    path, arm = mjcf_arm
    from sensorless.configio import robot_from_value
    config = robot_from_value({"kind": "mjcf", "mjcf": path, "tool_frame": "tip",
                               "armature": 0.3})
    built = config.build()
    assert built.drive_values()[1].tolist() == [0.3] * 3  # [robot] overrides the file
    with pytest.raises(ConfigError) as info:
        robot_from_value({"kind": "mjcf", "mjcf": str(tmp_path / "missing.xml"),
                          "tool_frame": "tip"}).build()
    assert info.value.field == "robot.mjcf"
    with pytest.raises(ConfigError) as info:
        robot_from_value({"kind": "mjcf", "mjcf": path, "tool_frame": "nowhere"}).build()
    assert info.value.field == "robot.tool_frame"


def test_the_panda_written_as_mjcf_reads_back_as_the_panda_with_its_drives(declared, tmp_path):
    """The Panda with armature, damping and Coulomb friction written as MJCF (the MuJoCo
    plant's writer) and read back as kind "mjcf": the same H, N and drives."""
    pytest.importorskip("mujoco")
    from sensorless.mujoco_plant import spatial_mjcf
    from sensorless.robots.mjcf import MjcfRobotConfig
    path = tmp_path / "panda.xml"
    path.write_text(spatial_mjcf(declared))
    arm = MjcfRobotConfig(mjcf=str(path), tool_frame="tool", coulomb_speed=0.05).build()
    assert arm.n == 7 and arm.n_params == 13 * 7
    for k in range(3):
        assert np.allclose(arm.drive_values()[k], declared.drive_values()[k], rtol=1e-15, atol=0)
    for q, qd, _, _ in list(_states(declared, seed=12))[:10]:
        _close(arm.H(q), declared.H(q), "H")
        _close(arm.N(q, qd), declared.N(q, qd), "N")
        _close(arm.tool_pose(q)[:3], declared.tool_pose(q)[:3], "tool point")


# --- planar arms ----------------------------------------------------------------------------

def _planar(**drives):
    from sensorless.robots import get_robot
    import dataclasses
    config = scenarios.load("planar-5link-line").robot
    return get_robot(dataclasses.replace(config, **drives))


def test_planar_arm_declares_armature_and_coulomb_columns():
    """A planar arm with [robot] armature / coulomb: n more columns each; H + diag(a);
    Y p = H a + C v + D qd + g + f tanh(qd / v_s) with the arm's own (independently tested)
    H, C, g; the O(n) products equal the explicit ones; none declared: the same p."""
    plain = _planar()
    arm = _planar(armature=[0.1, 0.2, 0.05, 0.02, 0.01], coulomb=0.3)
    n = arm.n
    assert plain.n_params == 5 * n and arm.n_params == 7 * n
    assert np.array_equal(arm.p_nominal[:5 * n], plain.p_nominal)
    rng = np.random.default_rng(21)
    for q, qd, v, a in _states(arm, seed=22, count=20):
        p = arm.p_nominal * rng.uniform(0.5, 1.5, arm.n_params)
        viscous, armature, coulomb = arm.drive_values(p)
        p_links = p[:5 * n]
        H = plain.H(q, p_links) + np.diag(armature)
        _close(arm.H(q, p), H, "H + diag(a)")
        expected = (H @ a + plain.C(q, qd, p_links) @ v + viscous * qd + plain.g(q, p_links)
                    + coulomb * np.tanh(qd / 0.05))
        Y = arm.Y(q, qd, v, a)
        _close(Y @ p, expected, "Y p")
        _close(arm.N(q, qd, p), plain.N(q, qd, p_links) + coulomb * np.tanh(qd / 0.05), "N")
        s = rng.normal(0.0, 1.0, n)
        tau, grad = np.zeros(n), np.empty(arm.n_params)
        _products(arm.bundle(), q, qd, v, a, p, s, np.empty((n, arm.n_params)), tau, grad)
        assert np.abs(tau - Y @ p).max() <= 1e-12 * np.abs(Y @ p).max()
        assert np.abs(grad - Y.T @ s).max() <= 1e-12 * np.abs(Y.T @ s).max()
    with pytest.raises(ConfigError) as info:
        _planar(armature=[0.1, 0.2])
    assert info.value.field == "robot.armature"
