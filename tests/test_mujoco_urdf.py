"""URDF arms in MuJoCo (issue 16, "MuJoCo as a plant for every robot the loop supports"):
the MJCF that `mujoco_plant.spatial_mjcf` writes from a URDF arm's reduced Pinocchio
model has the robot's own dynamics - MuJoCo's mass matrix equals the compiled H(q), its
bias forces C(q, qd) qd + g(q), its joint damping D qd - on random states; and a run with
such an arm in MuJoCo is refused (no 3-D surface geometry yet), not silently replaced."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")
mujoco = pytest.importorskip("mujoco")

from sensorless import ConfigError  # noqa: E402
from sensorless.config import Scenario  # noqa: E402
from sensorless.mujoco_plant import check, spatial_mjcf  # noqa: E402
from sensorless.robots.urdf import UrdfRobotConfig  # noqa: E402

PANDA = dict(urdf="example-robot-data/panda", tool_frame="panda_hand_tcp",
             joints=[f"panda_joint{i}" for i in range(1, 8)],
             locked={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0},
             friction=[0.5, 0.4, 0.3, 0.3, 0.2, 0.1, 0.1])  # nonzero, so that D is checked
UR5 = dict(urdf="example-robot-data/ur5", tool_frame="tool0")
STATES = 50
# both sides are float64 recursions over 6-7 links of O(1) terms (CRBA / RNEA against
# MuJoCo's composite-rigid-body and RNE, inertias diagonalised by MuJoCo): ~1e-14 apart
TOL = 1e-12


@pytest.fixture(scope="module", params=[PANDA, UR5], ids=["panda", "ur5"])
def arm(request):
    robot = UrdfRobotConfig(**request.param).build()
    model = mujoco.MjModel.from_xml_string(spatial_mjcf(robot))
    return robot, model, mujoco.MjData(model)


def test_mujoco_has_the_robots_mass_matrix_bias_and_damping(arm):
    robot, model, data = arm
    assert model.nv == robot.n
    D = robot.friction(robot.p_nominal)
    rng = np.random.default_rng(16)
    H_mj = np.zeros((robot.n, robot.n))
    for _ in range(STATES):
        q = rng.uniform(np.maximum(robot.q_min, -np.pi), np.minimum(robot.q_max, np.pi))
        qd = rng.normal(scale=2.0, size=robot.n)
        data.qpos[:], data.qvel[:] = q, qd
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, H_mj)
        assert np.max(np.abs(H_mj - robot.H(q))) < TOL
        # qfrc_bias = C qd + g; our N adds the viscous D qd, which MuJoCo puts in damping
        assert np.max(np.abs(data.qfrc_bias - (robot.N(q, qd) - D @ qd))) < TOL
        assert np.max(np.abs(data.qfrc_passive + D @ qd)) < TOL


def test_a_run_of_a_urdf_arm_in_mujoco_is_refused(arm):
    robot, _, _ = arm
    with pytest.raises(ConfigError, match="spatial"):
        check(Scenario(), robot)
