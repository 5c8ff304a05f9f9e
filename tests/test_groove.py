"""m = 2 constraints: the groove (two planes) on the Panda. Its rigid plant against
Pinocchio's constrained forwardDynamics with two constraint rows, its drift, eq. (25) for m
rows on a synthetic disturbance, the refusals at prepare, and the panda-groove scenario's
closed-loop error bounds, CSV and comparison."""

import csv
import math

import numpy as np
import pytest
from numba import njit

pin = pytest.importorskip("pinocchio")

from sensorless import compare, force_recovery, metrics, scenarios  # noqa: E402
from sensorless.errors import ConfigError  # noqa: E402
from sensorless.plant import ConstrainedPlant, work_size  # noqa: E402
from sensorless.robots import interface as rb  # noqa: E402
from sensorless.robots.urdf import UrdfRobotConfig  # noqa: E402
from sensorless.simulate import prepare, simulate  # noqa: E402
from sensorless.surfaces_groove import Groove  # noqa: E402

PANDA = dict(urdf="example-robot-data/panda", tool_frame="panda_hand_tcp",
             joints=[f"panda_joint{i}" for i in range(1, 8)],
             locked={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0})
Q_READY = np.radians([0.0, -45.0, 0.0, -135.0, 0.0, 90.0, 45.0])
S, C = math.sin(math.radians(35.0)), math.cos(math.radians(35.0))
V_GROOVE = ((0.0, S, C), (0.0, -S, C))  # flanks 35 deg from horizontal, normals 70 deg apart


@pytest.fixture(scope="module")
def panda():
    return UrdfRobotConfig(**PANDA).build()


def _through(panda, q, normals=V_GROOVE):
    return Groove(tuple(panda.tool_pose(q)[:3]), *normals)


def test_two_constraint_plant_matches_pinocchio(panda):
    """qdd and (lam_1, lam_2) of the rigid groove (Baumgarte off) equal Pinocchio's
    forwardDynamics with the 2 x n constraint Jacobian N J_v and drift N a_v (flat planes),
    over 100 random states and both a V-groove and a floor-and-wall groove."""
    model = panda.pin_model.copy()
    f = model.frames[panda.tool_frame_id]
    fid = model.addFrame(pin.Frame("tool_point", f.parentJoint, f.placement,
                                   pin.FrameType.OP_FRAME))
    data = model.createData()
    rng = np.random.default_rng(12)
    for k in range(100):
        normals = V_GROOVE if k % 2 else ((0.0, 0.0, 1.0), (0.0, -1.0, 0.0))
        q = Q_READY + rng.uniform(-0.3, 0.3, 7)
        qd = rng.normal(0.0, 0.5, 7)
        tau = panda.g(q) + rng.normal(0.0, 5.0, 7)
        groove = _through(panda, q, normals)
        qdd, lam = ConstrainedPlant(panda, groove, baumgarte=0.0).dynamics(q, qd, tau)

        pin.forwardKinematics(model, data, q, qd, np.zeros(7))
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        a = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear
        N = np.array(normals, float)
        qdd_pin = pin.forwardDynamics(model, data, q, qd, tau - panda.p_nominal[70:] * qd,
                                      N @ J, N @ a)
        lam_pin = np.array(data.lambda_c[:2])
        # the same KKT system by two factorisations: agreement to rounding (~1e-14); the
        # sign: Pinocchio's lambda_c is the force along +J_phi, as ours
        assert np.abs(qdd - qdd_pin).max() / max(1.0, np.abs(qdd_pin).max()) < 1e-10
        assert np.abs(np.array(lam) - lam_pin).max() / max(1.0, np.abs(lam_pin).max()) < 1e-10


def test_groove_drift_stays_below_a_nanometre(panda):
    """2 s at 1 kHz (RK4, Baumgarte 50 1/s) pressing 20 N and 12 N into the flanks while a
    tangential push slides the tool along the groove: both planes kept to <= 1e-9 m."""
    q = Q_READY.copy()
    groove = _through(panda, q)
    plant = ConstrainedPlant(panda, groove)
    N = groove.normals
    qd = np.zeros(7)
    worst = 0.0
    lam_min = np.inf
    for k in range(2000):
        J = panda.jacobian(q)[:3]
        push = 3.0 * math.sin(2 * math.pi * k * 1e-3) * groove.direction
        tau = panda.g(q) - (N @ J).T @ np.array([20.0, 12.0]) + J.T @ push - 2.0 * qd
        q, qd, lam = plant.step(q, qd, tau, 1e-3)
        worst = max(worst, np.abs(groove.phi(panda.tool_pose(q)[:3])).max())
        lam_min = min(lam_min, min(lam))
    assert worst <= 1e-9, worst
    assert lam_min > 5.0  # both flanks kept pressed: the drift was measured in contact


def test_eq25_for_two_constraints_recovers_a_known_force(panda):
    """A synthetic disturbance w = J_phi^T lam (z = H^-1 w) gives back lam exactly (to
    rounding) by eq. (25) for m rows, though the flanks' normals are not orthogonal (the
    (N N^T)^-1 of the recovery); and the ideal observer's disturbance H^-1 J_phi^T lam
    (lumped_disturbance, what the oracle reports) is the same z."""
    rng = np.random.default_rng(3)
    recovery = force_recovery.build("eq25", 7, 6, 12)
    p = panda.p_nominal
    for _ in range(50):
        q = Q_READY + rng.uniform(-0.3, 0.3, 7)
        groove = _through(panda, q)
        lam = rng.uniform(-30.0, 30.0, 2)
        w = groove.J_phi(panda, q).T @ lam
        z = np.linalg.solve(panda.H(q, p), w)
        got_a, got_t = force_recovery.recover(recovery, panda.bundle(), groove.bundle(), q, p, w, z)
        assert np.abs(np.array(got_a) - lam).max() < 1e-9 * max(1.0, np.abs(lam).max())
        assert np.abs(np.array(got_t) - lam).max() < 1e-9 * max(1.0, np.abs(lam).max())
        z_ideal = np.zeros(7)
        work = np.zeros(work_size(7, 6, 12))
        _lumped(panda.bundle(), groove.bundle(), q, p, (lam[0], lam[1]), work, z_ideal)
        assert np.abs(z_ideal - z).max() < 1e-9 * max(1.0, np.abs(z).max())


@njit
def _lumped(robot, surface, q, p, lam, work, z):
    rb.lumped_disturbance(robot, surface, rb.at(robot, q), q, p, lam, work, z)


@pytest.mark.parametrize("override, field", [
    (["observer.kind=momentum"], "observer.kind"),
    (["controller.kind=pd-pi"], "controller.kind"),
    (["observer.force_recovery=least-squares"], "observer.force_recovery"),
    (["observer.model=identified", "observer.identification.surface_friction=true"],
     "observer.identification.surface_friction"),
    (["plant.engine=mujoco"], "plant.engine"),
    (["force.scale=[1.0]"], "force.scale"),
])
def test_what_two_constraints_cannot_run_is_refused_in_one_line(override, field):
    with pytest.raises(ConfigError) as info:
        prepare(scenarios.load("panda-groove", override + ["duration=0.01"]))
    message = str(info.value)
    assert message.startswith(field) and "\n" not in message


def test_the_per_step_api_refuses_two_constraints():
    from sensorless.realtime import RealtimeController
    with pytest.raises(ConfigError, match="^surface.kind"):
        RealtimeController(scenarios.load("panda-groove", ["duration=0.01"]))


def test_a_scale_needs_one_number_per_constraint_on_one_constraint_too():
    with pytest.raises(ConfigError, match="force.scale"):
        prepare(scenarios.load("panda-table-circle", ["force.scale=[1.0, 2.0]", "duration=0.01"]))


# (start, end) s: the observer's start-up, the slide (4 s from t = 0) and its settling,
# the rest at rest in the groove
WINDOWS = ((0.0, 0.5), (0.5, 4.5), (4.5, 6.0))


@pytest.fixture(scope="module")
def groove_run():
    return simulate(scenarios.load("panda-groove"))


def _per_constraint(r, a, b):
    m = (r.t >= a) & (r.t < b) if b < r.t[-1] else r.t >= a
    return (np.max(np.abs(r.lam - r.lam_des)[m], axis=0),
            np.max(np.abs(r.lam_hat - r.lam)[m], axis=0))


def test_panda_groove_bounds(groove_run):
    """Measured with the designed gains (max over the window, per flank): slide 0.5-4.5 s
    force tracking 0.037 N (the larger flank), estimation 0.082 / 0.038 N, tool point
    0.016 mm, orientation 0.006 deg (with the earlier per-joint gains and Gamma_inv = 0.05:
    0.040 / 0.059, 0.051 / 0.019 N, 0.0033 mm, 0.007 deg); at rest (4.5-6 s) below 1e-3 N.
    Bounds about 1.6x the measured (rounding differs across platforms, not the physics)."""
    r = groove_run
    assert r.complete
    assert r.lam.shape == r.lam_hat.shape == r.lam_des.shape == r.phi.shape == (len(r.t), 2)
    assert np.all(r.lam_des == [15.0, 10.0])  # force.scale = [1.5, 1.0] on 10 N
    tracking, estimation = _per_constraint(r, 0.5, 4.5)
    assert np.all(tracking < [0.065, 0.095])
    assert np.all(estimation < [0.13, 0.061])
    slide = metrics.window_metrics(r, 0.5, 4.5)
    assert slide["max_tip_position_error_mm"] < 0.026
    assert slide["max_abs_orientation_error_deg"] < 0.012
    tracking, estimation = _per_constraint(r, 4.5, 6.0)
    assert np.all(tracking < 1e-3) and np.all(estimation < 1e-3)
    start = metrics.window_metrics(r, 0.0, 0.5)
    assert start["min_lam_N"] > 5.0  # neither flank lifts off while the observer starts
    assert np.max(np.abs(r.phi)) <= 1e-9  # both planes' drift (Baumgarte, RK4), m
    # it slid 10 cm along the groove's line (x), both planes kept
    assert np.ptp(r.x_des) == pytest.approx(0.1, abs=1e-9)
    assert r.x[0] == pytest.approx(0.4, abs=1e-9) and r.x[-1] == pytest.approx(0.5, abs=1e-5)
    assert np.max(np.abs(r.y)) < 1e-8 and np.max(np.abs(r.z - 0.2)) < 1e-8


def test_streamed_statistics_agree_with_the_logs(groove_run):
    """The loop's per-window statistics over m = 2 (max over the constraints, the RMS of
    the error vector's norm) equal those computed from the logs, to round-off."""
    r = groove_run
    streamed = metrics.from_streamed(r.streamed, end_time=float(r.t[-1]))
    logged = metrics.window_table(r)
    assert len(streamed) == len(logged) >= 3
    for s_row, l_row in zip(streamed, logged):
        for key in ("max_abs_force_tracking_N", "max_abs_force_estimation_N", "min_lam_N"):
            assert s_row[key] == l_row[key]
        for key in ("rms_force_tracking_N", "rms_force_estimation_N", "mean_force_estimation_N"):
            # sums in another order: equal to round-off
            assert s_row[key] == pytest.approx(l_row[key], rel=1e-9, abs=1e-12)
    assert max(row["max_abs_constraint_m"] for row in streamed) == np.max(np.abs(r.phi))


def test_groove_csv_has_two_constraint_columns(groove_run, tmp_path):
    r = groove_run
    r.save(tmp_path / "run")
    with open(tmp_path / "run" / "timeseries.csv") as fh:
        header = next(csv.reader(fh))
    col = {name: i for i, name in enumerate(header)}
    assert header[29:35] == ["lam1", "lam2", "lam_hat1", "lam_hat2", "lam_des1", "lam_des2"]
    assert header[col["rz_des"] + 1:col["rz_des"] + 3] == ["phi1", "phi2"]
    table = np.loadtxt(tmp_path / "run" / "timeseries.csv", delimiter=",", skiprows=1,
                       max_rows=3000)
    assert np.array_equal(table[:, col["lam2"]], r.lam[:3000, 1])
    assert np.array_equal(table[:, col["phi1"]], r.phi[:3000, 0])


def test_compare_runs_on_the_groove():
    """The ideal-sensor and no-adaptation rows run on panda-groove (2 s): every row
    completes in contact, the oracle's estimate is the truth to < 0.01 N, and GPI k = 2
    estimates both flanks' forces to < 0.2 N once started."""
    base = scenarios.load("panda-groove", ["duration=2.0"])
    rows = compare.run_comparison(base, compare.matrix(["gpi-k2", "oracle"],
                                                       ["adaptive-hybrid", "fixed-parameter"]))
    assert [r.status for r in rows] == ["complete"] * 4 and all(r.in_contact for r in rows)
    by = {(r.combination.estimator, r.combination.controller): r.metrics["after_startup"]
          for r in rows}
    assert by[("oracle", "adaptive-hybrid")]["max_abs_force_estimation_N"] < 0.01
    assert by[("gpi-k2", "adaptive-hybrid")]["max_abs_force_estimation_N"] < 0.2
    assert rows[0].force_tracking.shape == (2001, 2)

