"""MuJoCo as the plant (issue 16 item 2): the generated MJCF is our model (H and the bias
forces to 1e-12), and with a stiff frictionless contact the closed loop run in MuJoCo
equals the one on our rigid plant; what MuJoCo cannot run is refused."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from sensorless import ConfigError, CRSA465, scenarios, simulate

mujoco = pytest.importorskip("mujoco")
from sensorless import mujoco_plant  # noqa: E402


def test_mjcf_mass_matrix_and_bias_forces_are_ours():
    robot = CRSA465()
    model, data = mujoco_plant.build_model(mujoco_plant.link_data(robot))
    rng = np.random.default_rng(3)
    H_mj = np.zeros((3, 3))
    for _ in range(200):
        q, qd = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-5.0, 5.0, 3)
        data.qpos[:], data.qvel[:] = q, qd
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, H_mj)
        # 1e-12: both are sums of O(1) terms in double precision (seen: 1e-15 and 1e-14)
        assert np.max(np.abs(H_mj - robot.H(q))) < 1e-12
        # qfrc_bias = C qd + g; our N adds the viscous D qd, which MuJoCo puts in damping
        assert np.max(np.abs(data.qfrc_bias - (robot.N(q, qd) - robot.D() @ qd))) < 1e-12
        assert np.allclose(model.dof_damping, np.diag(robot.D()), rtol=0, atol=0)


@pytest.fixture(scope="module")
def both():
    builtin = simulate(scenarios.load("paper-fig2-3"))
    in_mujoco = simulate(scenarios.load("paper-fig2-3", ["plant.engine=mujoco"]))
    return builtin, in_mujoco


@pytest.mark.slow
def test_stiff_frictionless_mujoco_run_equals_our_rigid_plant(both):
    builtin, in_mujoco = both
    assert in_mujoco.complete and len(in_mujoco.t) == len(builtin.t)
    assert np.max(np.abs(in_mujoco.q - builtin.q)) < 1e-4  # rad, the tolerance
    assert np.max(np.abs(in_mujoco.lam - builtin.lam)) < 0.05  # N, the tolerance
    # the contact is settled at lam_d(0) before t = 0 (press), a few micrometres deep
    # (lam at t = 0 is under the controller's first torque, 12.06 N on both plants)
    assert in_mujoco.lam[0] > 0.9 * in_mujoco.lam_des[0]
    assert 0 < -in_mujoco.phi[0] < 1e-5


@pytest.mark.parametrize("override, field", [
    ("plant.joint_coulomb=[1,0,0]", "plant.joint_coulomb"),
    ("plant.parameter_change.time=3", "plant.parameter_change.time"),
    ("plant.mujoco.integrator=leapfrog", "plant.mujoco.integrator"),
    ("plant.mujoco.solref=[0.002,-1]", "plant.mujoco.solref"),
])
def test_what_mujoco_does_not_model_is_refused(override, field):
    scenario = scenarios.load("paper-fig2-3", ["plant.engine=mujoco", "duration=0.01", override])
    with pytest.raises(ConfigError) as info:
        simulate(scenario)
    assert info.value.field == field


def test_compliant_contact_takes_no_solref_of_its_own():
    """A planar arm in MuJoCo takes the compliant contact (its solref/solimp set from the
    stiffness and damping, `compliant_soft`), so a solref given with it is refused, not
    silently replaced."""
    scenario = scenarios.load("paper-fig2-3", ["plant.engine=mujoco", "duration=0.01",
                                               "plant.contact.model=compliant",
                                               "plant.mujoco.solref=[0.004,1]"])
    with pytest.raises(ConfigError) as info:
        simulate(scenario)
    assert info.value.field == "plant.mujoco.solref"


def test_unknown_engine_and_batch_are_refused():
    from sensorless import simulate_batch

    with pytest.raises(ConfigError) as info:
        simulate(scenarios.load("paper-fig2-3", ["plant.engine=bullet"]))
    assert info.value.field == "plant.engine"
    with pytest.raises(ConfigError) as info:
        simulate_batch([scenarios.load("paper-fig2-3", ["plant.engine=mujoco"])])
    assert info.value.field == "plant.engine"


def test_missing_mujoco_is_one_line_and_exit_2(tmp_path):
    """With mujoco unimportable (a stub that raises ImportError first on sys.path)."""
    stub = tmp_path / "stub"
    stub.mkdir()
    (stub / "mujoco.py").write_text("raise ImportError('no mujoco here')\n")
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-c",
                           f"import sys; sys.path.insert(0, {str(stub)!r}); "
                           "from sensorless.cli import main; "
                           f"sys.exit(main(['run', 'paper-fig2-3', '--set', 'plant.engine=mujoco', "
                           f"'--set', 'duration=0.01', '--out', {str(out)!r}]))"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install 'sensorless[mujoco]'" in lines[0]
    assert "Traceback" not in done.stderr
    assert not (out / "timeseries.csv").exists()


@pytest.mark.slow
def test_friction_scenario_chatters_and_the_indicator_sees_it():
    """paper-mujoco-friction: the tool leaves the surface for much of the move and the
    true force swings far beyond lam_d while lam_hat stays smooth; the indicator (measured
    angles only) flags most windows with contact loss and few without (truth = MuJoCo's
    contact state, scoring only)."""
    from sensorless import InclinedLine, contact_loss
    from sensorless.simulate import prepare

    scenario = scenarios.load("paper-mujoco-friction")
    result, touching = mujoco_plant.simulate_mujoco(prepare(scenario))
    assert result.complete
    move = result.t < 6.0
    assert np.mean(~touching[move]) > 0.1  # lost contact more than 10 % of the move
    assert np.max(result.lam) > 2.0 * np.max(result.lam_des)  # impacts
    jumps = np.abs(np.diff(result.lam[move])), np.abs(np.diff(result.lam_hat[move]))
    assert np.median(jumps[1]) < 0.1 * np.median(jumps[0])  # lam_hat is the smooth one
    flags = contact_loss.indicator(CRSA465(), InclinedLine(), result.q, 1e-3)
    figures = contact_loss.score(flags, touching)
    # measured (README "MuJoCo as the plant"): detection 1.0, false alarms 0.21 - the
    # in-contact windows between losses, where the tool still bounces on the surface
    assert figures["detection_rate"] > 0.9
    assert figures["false_alarm_rate"] < 0.3
    assert figures["false_alarm_rate_steady_contact"] < 0.1  # measured 0.026


def test_indicator_is_quiet_on_the_frictionless_run(both):
    from sensorless import InclinedLine, contact_loss

    _, in_mujoco = both
    flags = contact_loss.indicator(CRSA465(), InclinedLine(), in_mujoco.q, 1e-3)
    assert np.mean(flags) < 0.01  # measured: none flagged


def test_readme_mujoco_commands_run(tmp_path):
    """README's "MuJoCo as the plant" commands (shortened to 0.5 s) write a complete run."""
    for scenario, extra in (("paper-fig2-3", ["--set", "plant.engine=mujoco"]),
                            ("paper-mujoco-friction", [])):
        out = tmp_path / scenario
        done = subprocess.run([sys.executable, "-m", "sensorless", "run", scenario, *extra,
                               "--set", "duration=0.5", "--out", str(out)],
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        assert (out / "timeseries.csv").exists()


def test_mjcf_generator_is_the_planar_arm_of_its_link_data():
    """A 2-link arm (not the A465): MuJoCo's H and gravity equal the textbook planar
    2R formulas written out here from the same link data - the generator takes any
    planar n-link arm."""
    links = mujoco_plant.LinkData(base=(0.1, 0.2), lengths=(0.5, 0.4), masses=(3.0, 2.0),
                                  com=((0.2, 0.0), (0.15, 0.0)), inertias=(0.05, 0.03),
                                  viscous=(0.1, 0.2), g0=9.81)
    model, data = mujoco_plant.build_model(links)
    (m1, m2), (l1, _), (I1, I2), g = links.masses, links.lengths, links.inertias, links.g0
    c1, c2 = links.com[0][0], links.com[1][0]
    H_mj = np.zeros((2, 2))
    for q in np.random.default_rng(5).uniform(-np.pi, np.pi, (20, 2)):
        data.qpos[:], data.qvel[:] = q, 0.0
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, H_mj)
        cos2 = np.cos(q[1])
        H = np.array([[I1 + m1 * c1**2 + I2 + m2 * (l1**2 + c2**2 + 2 * l1 * c2 * cos2),
                       I2 + m2 * (c2**2 + l1 * c2 * cos2)],
                      [I2 + m2 * (c2**2 + l1 * c2 * cos2), I2 + m2 * c2**2]])
        grav = np.array([(m1 * c1 + m2 * l1) * g * np.cos(q[0]) + m2 * c2 * g * np.cos(q.sum()),
                         m2 * c2 * g * np.cos(q.sum())])
        assert np.allclose(H_mj, H, rtol=0, atol=1e-12)  # rounding of O(1) sums
        assert np.allclose(data.qfrc_bias, grav, rtol=0, atol=1e-12)


def test_a_run_beyond_max_force_stops_partial_with_a_diagnostic():
    """plant.max_force = 20 N: lam_d of eq. (47) passes 20 N at about 0.3 s, so the MuJoCo
    run must stop there, keep what it computed and say why."""
    result = simulate(scenarios.load("paper-fig2-3", ["plant.engine=mujoco", "duration=1.0",
                                                      "plant.max_force=20"]))
    assert not result.complete
    assert "lam" in result.status and "max_force" in result.status
    assert 0.1 < result.t[-1] < 0.6 and abs(result.lam[-1]) > 20.0
    assert np.all(np.abs(result.lam[:-1]) <= 20.0)


def test_indicator_on_synthetic_motion():
    """Independent of any plant: a tool sliding along the line at constant speed gives
    zero normal acceleration (no flags); a 1 mm, 50 Hz bounce normal to it (one period per
    20 ms window) gives an RMS of (2 pi 50)^2 1e-3 / sqrt(2) = 70 m/s^2 (flagged)."""
    from sensorless import InclinedLine, contact_loss

    robot, surface = CRSA465(), InclinedLine()
    t = np.arange(0.0, 0.3, 1e-3)
    s = 0.3 + 0.1 * t
    x, y = surface.point(s)
    normal = surface.J_phi_x[:2]
    phi_tool = np.radians(-22.0)
    slide = np.array([robot.ik(a, b, phi_tool) for a, b in zip(x, y)])
    depth = 1e-3 * np.sin(2 * np.pi * 50 * t)
    bounce = np.array([robot.ik(a + d * normal[0], b + d * normal[1], phi_tool)
                       for a, b, d in zip(x, y, depth)])
    assert not np.any(contact_loss.indicator(robot, surface, slide, 1e-3))
    rms = contact_loss.trailing_rms(contact_loss.normal_acceleration(robot, surface, bounce, 1e-3))
    expected = (2 * np.pi * 50) ** 2 * 1e-3 / np.sqrt(2)
    # the second difference sees 2 (1 - cos wT) / T^2 = w^2 (1 - 0.8 %) at w T = 0.31
    assert rms[200] == pytest.approx(expected * (2 - 2 * np.cos(0.1 * np.pi)) / (0.1 * np.pi) ** 2,
                                     rel=1e-3)
    assert np.all(contact_loss.indicator(robot, surface, bounce, 1e-3)[5:])


@pytest.mark.parametrize("name", ["planar-2link-line", "planar-5link-line"])
def test_planar_arms_in_mujoco_are_our_model_and_our_rigid_plant(name):
    """A planar arm's MJCF (from its own link data) has our H and C qd + g, and a 2 s run
    with MuJoCo as the plant follows our rigid plant to the issue's tolerances."""
    from sensorless.simulate import prepare

    robot = prepare(scenarios.load(name, ["duration=0.01"])).robot
    model, data = mujoco_plant.build_model(mujoco_plant.link_data(robot))
    rng = np.random.default_rng(5)
    n = robot.n
    H_mj = np.zeros((n, n))
    for _ in range(100):
        q, qd = rng.uniform(-np.pi, np.pi, n), rng.uniform(-5.0, 5.0, n)
        data.qpos[:], data.qvel[:] = q, qd
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, H_mj)
        # 1e-12: sums of O(1) terms in double precision (seen: 9e-16 and 1.4e-14)
        assert np.max(np.abs(H_mj - robot.H(q))) < 1e-12
        assert np.max(np.abs(data.qfrc_bias - (robot.N(q, qd) - robot.D() @ qd))) < 1e-12
    builtin = simulate(scenarios.load(name, ["duration=2"]))
    in_mujoco = simulate(scenarios.load(name, ["duration=2", "plant.engine=mujoco"]))
    assert in_mujoco.complete
    # the tolerances (seen: 3.6e-6 / 1.2e-5 rad and 0.008 / 0.018 N)
    assert np.max(np.abs(in_mujoco.q - builtin.q)) < 1e-4
    assert np.max(np.abs(in_mujoco.lam - builtin.lam)) < 0.05
