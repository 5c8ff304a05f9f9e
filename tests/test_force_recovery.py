"""observer.force_recovery (issue 17): eq. 25, least squares and the H^-1-weighted form.

Each recovery is a^T w with a^T J_phi^T = 1; it is exact when the non-contact part d of the
disturbance w = J_phi^T lam + d lies where it assumes (docs/comparison-method.md §2). The
expectations are built here with numpy from the robot's H and J and the surface normal,
not from the kernels under test; the closed-loop check compares each run's bias with a^T d
for the true model error d = Y(q, qd, qd, qdd) (p_nominal - p_plant), computed from the
logged truth (analysis only).
"""

from __future__ import annotations

import numpy as np
import pytest

from sensorless import ConfigError, force_recovery, scenarios
from sensorless.config import ObserverConfig
from sensorless.robots import planar
from sensorless.simulate import simulate

LAM = 25.0  # N, a contact force of the paper's order


def _rows(robot, surface, q, p):
    """(J_phi, H, the three recoveries' rows a) at q, from the Python model."""
    J = robot.jacobian(q)
    n_xy = np.asarray(surface.J_phi_x, float)[:2]
    J_phi = n_xy @ J[:2]
    H = robot.H(q, p)
    m = 3 if robot.n >= 3 else 2
    Jm = J[:m]
    # eq. 25 generalised: lam = n_xy (J J^T)^-1 J w over the controlled task rows
    a_eq25 = Jm.T @ np.linalg.solve(Jm @ Jm.T, np.concatenate([n_xy, np.zeros(m - 2)]))
    a_ls = J_phi / (J_phi @ J_phi)
    h = np.linalg.solve(H, J_phi)
    a_h = h / (h @ J_phi)
    return J_phi, H, {"eq25": a_eq25, "least-squares": a_ls, "h-weighted": a_h}


def _arms():
    from sensorless import CRSA465, InclinedLine
    crs = (CRSA465(), InclinedLine(68.0, 0.35), np.radians([45.83, -106.73, 38.89]))
    arm = planar.PlanarArm(planar.PlanarArmConfig(
        base=(0.0, 0.3302), lengths=(0.3048, 0.4064), masses=(6.0, 5.2),
        com=((0.15, 0.0), (0.18, 0.0)), inertias=(0.25, 0.22), friction=(2.0, 1.5),
        q_min_deg=(0.0, -110.0), q_max_deg=(180.0, 110.0)))
    two = (arm, InclinedLine(68.0, 0.35), np.radians([40.0, -80.0]))
    return {"crs-a465": crs, "planar-2link": two}


@pytest.mark.parametrize("arm", ["crs-a465", "planar-2link"])
@pytest.mark.parametrize("name", list(force_recovery.RECOVERIES))
def test_each_recovery_is_exact_where_it_assumes_d_lies(arm, name, rng):
    robot, surface, q = _arms()[arm]
    p = robot.p_nominal
    J_phi, H, rows = _rows(robot, surface, q, p)
    rec = force_recovery.build(name, robot.n)
    rb, ks = robot.bundle(), surface.bundle()
    a = rows[name]
    for trial in range(3):
        d = rng.normal(size=robot.n) * 2.0  # N m
        d_null = d - a * (a @ d) / (a @ a)  # a^T d_null = 0: where this recovery assumes d lies
        for disturbance, expected in ((np.zeros(robot.n), LAM), (d_null, LAM),
                                      (d, LAM + a @ d)):  # elsewhere its bias is a^T d
            w = J_phi * LAM + disturbance
            z = np.linalg.solve(H, w)
            lam_a, lam_w = force_recovery.recover(rec, rb, ks, q, p, w, z)
            # round-off of 3x3 solves on O(10) numbers
            assert lam_a == pytest.approx(expected, abs=1e-9)
            assert lam_w == pytest.approx(expected, abs=1e-9)
    # its bundle holds the scratch its kernels declare (kinds.implement(..., work=))
    from sensorless.kinds import WorkContext, work_of
    from sensorless.robots.interface import task_sizes
    c = WorkContext(robot.n, robot.n_params, *task_sizes(robot), rb, ks)
    for kernel in (force_recovery.from_acceleration, force_recovery.from_torque):
        assert work_of(kernel, c, rec) <= rec.work.size
    if name != "eq25" or arm != "crs-a465":  # the A465's closed-form eq. 25 needs no scratch
        assert work_of(force_recovery.from_acceleration, c, rec) > 0
    # the three rows differ, so the choice matters whenever d is not zero
    others = [r for key, r in rows.items() if key != name]
    assert all(np.linalg.norm(a - b) > 1e-3 * np.linalg.norm(a) for b in others)


def test_a_bad_recovery_is_one_line_naming_the_field():
    with pytest.raises(ConfigError, match=r"^observer.force_recovery: got 'eq26'; allowed: "
                                          r"'eq25', 'least-squares', 'h-weighted'$"):
        scenarios.load("paper-fig2-3", ["observer.force_recovery=eq26"])
    # the oracle reconstructs no disturbance: the setting is not its own
    with pytest.raises(ConfigError, match="not of 'oracle'"):
        scenarios.load("paper-fig2-3", ["observer.kind=oracle", "observer.force_recovery=eq25"])


def test_each_kind_keeps_its_own_recovery_by_default():
    assert ObserverConfig(kind="gpi").force_recovery == "eq25"
    assert ObserverConfig(kind="high-gain").force_recovery == "eq25"
    assert ObserverConfig(kind="momentum").force_recovery == "least-squares"
    assert not hasattr(ObserverConfig(kind="oracle"), "force_recovery")
    # a compare row of another kind than the scenario's observer gets its kind's own
    from sensorless import compare
    row = compare.scenario_for(scenarios.load("paper-fig2-3"),
                               compare.Combination("momentum", compare.PAPER_CONTROLLER))
    assert row.observer.force_recovery == "least-squares"


def _true_bias(result, a_of):
    """Per sample a(q)^T d with d = Y(q, qd, qd, qdd)(p_nom - p_plant): what the recovery
    makes of the true model error (reads the logged truth; analysis only)."""
    sc = result.scenario
    from sensorless import CRSA465, InclinedLine
    robot = CRSA465()
    surface = InclinedLine(sc.surface.angle_deg, sc.surface.offset)
    p = np.asarray(robot.p_nominal, float)
    ch = sc.plant.parameter_change
    plant_p = p * np.where(np.arange(len(p)) % 2 == 0, ch.odd_factor, ch.even_factor)
    q, qd = np.asarray(result.q), np.asarray(result.qd)
    qdd = np.gradient(qd, sc.control_period, axis=0)
    out = np.zeros(len(q))
    for k in np.nonzero(np.asarray(result.t) >= 4.0)[0]:
        d = robot.Y(q[k], qd[k], qd[k], qdd[k]) @ (p - plant_p)
        out[k] = a_of(robot, surface, q[k], p) @ d
    return out


@pytest.mark.parametrize("kind", ["gpi", "momentum"])
def test_closed_loop_bias_under_model_error_is_the_recoverys_projection(kind):
    """paper-fig4-nominal-observer, t >= 4 s: the same model error gives about -0.47 N by
    least squares and -4.3 N by eq. 25, for the GPI and the momentum observer alike (the
    example of docs/comparison-method.md); each is a^T d of the true model error."""
    biases = {}
    for name in ("eq25", "least-squares"):
        result = simulate(scenarios.load("paper-fig4-nominal-observer",
                                         [f"observer.kind={kind}", f"observer.force_recovery={name}"]))
        assert result.complete
        settled = np.asarray(result.t) >= 4.0
        biases[name] = float(np.mean((result.lam_hat - result.lam)[settled]))
        expected = _true_bias(result, lambda r, s, q, p: _rows(r, s, q, p)[2][name])
        # the observer's own lag and velocity error add to a^T d: measured 0.01-0.03 N
        assert biases[name] == pytest.approx(float(np.mean(expected[settled])), abs=0.1)
    # the measured example (docs and README quote -0.47 / -4.34 N for momentum, -0.44 /
    # -4.32 N for GPI k = 2): stated to the 0.05 N the docs round to
    assert biases["least-squares"] == pytest.approx({"gpi": -0.44, "momentum": -0.47}[kind], abs=0.05)
    assert biases["eq25"] == pytest.approx({"gpi": -4.32, "momentum": -4.34}[kind], abs=0.05)
