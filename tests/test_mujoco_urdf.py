"""URDF arms in MuJoCo (issue 16, "MuJoCo as a plant for every robot the loop supports"):
the MJCF that `mujoco_plant.spatial_mjcf` writes from a URDF arm's reduced Pinocchio
model has the robot's own dynamics - MuJoCo's mass matrix equals the compiled H(q), its
bias forces C(q, qd) qd + g(q), its joint damping D qd - on random states; the 3-D
surfaces as MuJoCo geometry press back with our constrained dynamics' lam along our
normal; the closed loop in MuJoCo follows our rigid plant; what MuJoCo cannot model
exactly is refused in one line."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("pinocchio")
mujoco = pytest.importorskip("mujoco")

from sensorless import ConfigError, ConstrainedPlant, scenarios, simulate  # noqa: E402
from sensorless.config import MujocoConfig  # noqa: E402
from sensorless.mujoco_plant import MujocoPlant, check, spatial_mjcf  # noqa: E402
from sensorless.robots.urdf import UrdfRobotConfig  # noqa: E402
from sensorless.surfaces_spatial import (Cylinder, CylinderConfig, Plane, Sphere,  # noqa: E402
                                         SphereConfig)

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


# --- the surfaces as MuJoCo geometry at a static pressed pose -----------------------------

# the Panda's hand pointing down over the table, the tool point 0.6 m out, 0.21 m up
Q_PRESSED = np.array([0.0, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785])
LAM = 20.0  # N, the pressing force of panda-table-circle
RADIUS = 0.2  # m, of the curved surfaces through the tool point


def _surfaces(p):
    """Each MuJoCo geometry of a 3-D surface, through the tool point p (normal not all
    along a coordinate axis for the plane and the cylinder's axis)."""
    up = np.array([0.0, 0.0, 1.0])
    return {"plane": Plane(tuple(p), (0.0, 0.3, 1.0)),
            "sphere-outside": Sphere(tuple(p - RADIUS * up), RADIUS, "outside"),
            "sphere-inside": Sphere(tuple(p + RADIUS * up), RADIUS, "inside"),
            "cylinder-outside": Cylinder(tuple(p - RADIUS * up), (1.0, 0.5, 0.0), RADIUS, "outside")}


@pytest.fixture(scope="module")
def panda():
    return UrdfRobotConfig(**PANDA).build()


def _pressed(robot, surface, tau, friction=0.0):
    """MuJoCo's plant after holding tau for 50 ms from Q_PRESSED at rest (its `press`)."""
    plant = MujocoPlant(spatial_mjcf(robot, surface, MujocoConfig(), friction), 4, Q_PRESSED)
    plant.press(tau)
    plant.data.qfrc_applied[:] = tau
    mujoco.mj_forward(plant.model, plant.data)
    return plant


@pytest.mark.parametrize("kind", ["plane", "sphere-outside", "sphere-inside", "cylinder-outside"])
def test_mujoco_presses_back_with_the_constrained_dynamics_lam(panda, kind):
    """Holding tau = N(q, 0) - J_phi^T lam* on the surface: MuJoCo's contact settles a few
    micrometres deep, its force (logged as lam) equals lam* and our rigid plant's lam at
    MuJoCo's state, and its generalised force is J_phi^T lam, i.e. along our normal."""
    p = panda.tool_pose(Q_PRESSED)[:3]
    surface = _surfaces(p)[kind]
    assert abs(surface.phi(p)) < 1e-12
    tau = panda.N(Q_PRESSED, np.zeros(7)) - surface.J_phi(panda, Q_PRESSED) * LAM
    plant = _pressed(panda, surface, tau)
    lam, touching = plant.contact_force()
    q, qd = plant.q.copy(), plant.qd.copy()
    assert touching
    # the soft contact's static depth at 20 N (seen 2.1-2.4 um): micrometres, in contact
    assert -1e-5 < surface.phi(panda.tool_pose(q)[:3]) < 0.0
    # statics: 20 N up to the arm's residual acceleration over 50 ms (seen 0.0001-0.0004 N)
    assert lam == pytest.approx(LAM, abs=0.01)
    # our rigid constraint at MuJoCo's (q, qd, tau), Baumgarte off: the same force (seen
    # 1e-6 N; both solve the same one-row problem, MuJoCo's regularised by 1 - d)
    lam_rigid = ConstrainedPlant(panda, surface, baumgarte=1e-9).dynamics(q, qd, tau)[1]
    assert lam == pytest.approx(lam_rigid, abs=1e-3)
    # MuJoCo's constraint torque is J_phi(q)^T lam: its contact normal is our grad phi
    # (seen 1e-13 N m; rounding of O(10) N m terms)
    assert np.max(np.abs(plant.data.qfrc_constraint - surface.J_phi(panda, q) * lam)) < 1e-9


def test_surface_friction_holds_a_tangential_push(panda):
    """plant.contact.friction_coefficient = 0.5 on the table: a 6 N tangential push (below
    the 10 N friction cone at 20 N) barely moves the tool, while without friction the
    same push slides it by millimetres in 50 ms; the normal force stays lam*."""
    p = panda.tool_pose(Q_PRESSED)[:3]
    table = Plane(tuple(p), (0.0, 0.0, 1.0))
    push = 6.0 * panda.jacobian(Q_PRESSED)[0]  # J_v^T (6 N along x)
    tau = panda.N(Q_PRESSED, np.zeros(7)) - table.J_phi(panda, Q_PRESSED) * LAM + push
    slide = {mu: panda.tool_pose(_pressed(panda, table, tau, mu).q)[0] - p[0] for mu in (0.0, 0.5)}
    assert slide[0.0] > 1e-3  # free: 1/2 (6 N / m_eff) t^2, millimetres
    # held: the soft friction's creep only (seen 1.2e-5 m against 2.6e-3 m free)
    assert abs(slide[0.5]) < 1e-2 * slide[0.0]
    # MuJoCo's friction is soft like its normal force: it carries about d = 0.93 of the
    # push at once (seen 5.55 of 6 N), the rest accelerates the arm slowly along the
    # surface (the creep above), which moves the normal force by 2 % (seen 19.64 N)
    lam, touching = _pressed(panda, table, tau, 0.5).contact_force()
    assert touching and lam == pytest.approx(LAM, rel=0.05)


# --- the closed loop in MuJoCo against our rigid plant ------------------------------------

# 2 s of each (half of the task's motion, its acceleration phase included; the full 10 s
# were measured at the same level, README "MuJoCo as the plant"), to keep the suite short
RUN = ["duration=2"]


@pytest.fixture(scope="module", params=["panda-table-circle", "ur5-sphere-arc"])
def both(request):
    builtin = simulate(scenarios.load(request.param, RUN))
    in_mujoco = simulate(scenarios.load(request.param, [*RUN, "plant.engine=mujoco"]))
    return builtin, in_mujoco


@pytest.mark.slow
def test_stiff_frictionless_mujoco_run_follows_our_rigid_plant(both):
    builtin, in_mujoco = both
    assert in_mujoco.complete and len(in_mujoco.t) == len(builtin.t)
    # the 1e-4 rad; seen 8.9e-6 (Panda) and 1.8e-6 rad (UR5) over the full 10 s:
    # the tool rides the soft contact 2 um deep, micro-radians at these reaches
    assert np.max(np.abs(in_mujoco.q - builtin.q)) < 1e-4
    # the contact is settled at lam_d(0) before t = 0, micrometres deep
    assert 0 < -in_mujoco.phi[0] < 1e-5
    # at t = 0 the controller's first torque replaces the static pressing torque, and the
    # soft contact passes a fraction d(0) = solimp[0] = 0.9 of that change at once (its
    # regulariser R = (1 - d) / d A), the rest over its 2 ms time constant: the step's
    # missing share, (1 - d) (lam_rigid(0) - lam_des(0)), is the difference at t = 0
    # (seen 0.089 N of a 0.81 N step, Panda; 0.018 of 0.24 N, UR5), up to the first
    # torques' own difference: the MuJoCo run starts 2 um deep, so its controller sees
    # micro-radians of position error the rigid run does not (seen 0.008 / 0.007 N)
    step = builtin.lam[0] - builtin.lam_des[0]
    assert in_mujoco.lam[0] - builtin.lam[0] == pytest.approx(-0.1 * step, abs=0.015)
    # after that transient (5 ms, 2.5 time constants) the 0.05 N holds (seen
    # 0.031 N at 2 ms, 0.011 N from 10 ms on, Panda; 0.018 N over the run, UR5)
    settled = in_mujoco.t >= 0.005
    assert np.max(np.abs(in_mujoco.lam - builtin.lam)[settled]) < 0.05


@pytest.mark.slow
def test_table_friction_in_mujoco_chatters_and_the_indicator_sees_it():
    """panda-table-circle with mu = 0.1 on the table, MuJoCo only (our plant's surface
    friction is planar: refused on a 3-D surface): as on the A465, the tool leaves the
    table for much of the circle and the true force swings far beyond lam_d while lam_hat
    stays near it; the contact-loss indicator (measured angles only, its threshold from
    the planar frictionless run) flags the loss windows. 1.5 s: the circle's first third."""
    from sensorless import contact_loss
    from sensorless.errors import IncompatibleError
    from sensorless.mujoco_plant import simulate_mujoco
    from sensorless.simulate import prepare

    friction = ["duration=1.5", "plant.contact.friction_coefficient=0.1"]
    with pytest.raises(IncompatibleError) as info:
        prepare(scenarios.load("panda-table-circle", friction))
    assert info.value.field == "plant.contact.friction_coefficient"
    prep = prepare(scenarios.load("panda-table-circle", [*friction, "plant.engine=mujoco"]))
    result, touching = simulate_mujoco(prep)
    assert result.complete
    moving = result.t >= 0.5  # after the observer's start-up transient
    # seen over 0.5-1.5 s: off the table 64 % of the time, lam up to 79 N, lam_hat 18.6-20.8 N
    assert np.mean(~touching[moving]) > 0.2
    assert np.max(result.lam[moving]) > 2.0 * 20.0
    assert np.max(np.abs(result.lam_hat[moving] - 20.0)) < 5.0
    flags = contact_loss.indicator(prep.robot, prep.surface, result.q, 1e-3)
    # seen over the full 10 s: detection 1.0, false alarms 0.05 (0.02 in steady contact)
    assert contact_loss.score(flags[moving], touching[moving])["detection_rate"] > 0.9


def test_readme_urdf_mujoco_command_runs(tmp_path):
    """README's "MuJoCo as the plant" command for a URDF arm (shortened to 0.3 s)."""
    out = tmp_path / "panda"
    done = subprocess.run([sys.executable, "-m", "sensorless", "run", "panda-table-circle",
                           "--set", "plant.engine=mujoco", "--set", "duration=0.3",
                           "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert (out / "timeseries.csv").exists() and (out / "metrics.json").exists()


# --- what MuJoCo cannot model exactly: one line each --------------------------------------

@pytest.mark.parametrize("surface, friction, field", [
    (CylinderConfig(side="inside"), 0.0, "surface.side"),
    (SphereConfig(side="inside"), 0.1, "plant.contact.friction_coefficient"),
    (SphereConfig(radius=0.004), 0.0, "plant.mujoco.tool_radius"),  # the tool's is 5 mm
])
def test_what_mujoco_cannot_model_exactly_is_refused(panda, surface, friction, field):
    scenario = scenarios.load("panda-table-circle", ["plant.engine=mujoco",
                                                     f"plant.contact.friction_coefficient={friction}"])
    with pytest.raises(ConfigError) as info:
        check(dataclasses.replace(scenario, surface=surface), panda)
    assert info.value.field == field
