"""Online identification (observer.model = "identified") on arms in 3-D, for m constraints,
and with the drive columns (I-14) of docs/identification.md §10.

The physics checked: the projection Q(q) removes the contact from the data at each pose,
so the part of a model error along J_phi^T at a pose is learnt only from the other poses
of the path; where the path turns the normal (the UR5's arc over a sphere) the estimator
predicts it, and its correction at rest equals the truth's.
"""

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from sensorless import scenarios, stability  # noqa: E402
from sensorless.errors import ConfigError  # noqa: E402
from sensorless.loop import closed_loop  # noqa: E402
from sensorless.observers import identified  # noqa: E402
from sensorless.simulate import loop_arguments, prepare, simulate  # noqa: E402

UR5_ERROR = ["duration=6.0", "model_error.relative=0.2", "model_error.seed=0"]
REST = (4.5, 6.0)  # s: the arc (4 s) has ended, the force is still eq. (47)'s varying form


def _window(r, start, end):
    return (r.t >= start) & (r.t <= end + 1e-9)


def mean_abs_estimation(r, start, end):
    m = _window(r, start, end)
    return float(np.mean(np.abs(np.asarray(r.lam_hat)[m] - np.asarray(r.lam)[m])))


@pytest.fixture(scope="module")
def ur5():
    """ur5-sphere-arc with a +-20 % model error, plain (nominal) and identified."""
    runs = {model: simulate(scenarios.load("ur5-sphere-arc", UR5_ERROR + [f"observer.model={model}"]))
            for model in ("nominal", "identified")}
    assert all(r.complete for r in runs.values())
    return runs


def test_identification_removes_the_model_error_bias_on_a_spatial_arm(ur5):
    """Measured at rest (4.5-6 s), mean abs(lam_hat - lam): 2.90 N plain, below 5 % of it
    identified; during the arc's second half (2.5-4.5 s) 2.59 -> 0.25 N."""
    plain = mean_abs_estimation(ur5["nominal"], *REST)
    ident = mean_abs_estimation(ur5["identified"], *REST)
    assert plain > 2.0  # the error the identification is for
    assert ident < 0.05 * plain  # measured 4.1 % (0.118 N; 0.9 % with hidden_weighting off)
    # during the arc's second half: measured 0.247 N (plain 2.59 N); 0.036 N before (I-15)
    # and the 100 rad/s observer: (I-15) applies the hidden part only as far as the data
    # have determined it, so mid-path it lags the fit; 0.3 N keeps a 8x gain on the plain
    assert mean_abs_estimation(ur5["identified"], 2.5, 4.5) < 0.3


def test_the_plain_bias_is_the_gravity_error_read_as_force(ur5):
    """Why the plain observer errs, and what the identification had to learn: at the rest
    pose the model error's torque is gravity's, dg = g(q; p) - g(q; p_m), and the plain
    lam_hat - lam is minus its recovery (eq. 25's row applied to dg). That component lies
    along J_phi^T at this pose, which Q removes from the data here: the identified run got
    it from the arc's other poses, where the sphere's normal pointed elsewhere."""
    sc = scenarios.load("ur5-sphere-arc", UR5_ERROR + ["observer.model=identified"])
    prep = prepare(sc)
    args = loop_arguments(prep)
    robot = prep.robot
    r = ur5["nominal"]
    k = int(np.searchsorted(r.t, 5.5))  # at rest, before eq. (47)'s step at 6 s
    q = r.q[k]
    dg = robot.g(q, prep.p_schedule[0]) - robot.g(q, prep.p_believed)
    bias = -identified.recover_torque(args.observer, args.robot, args.surface, q,
                                      prep.p_believed, dg)
    error = float(np.ravel(r.lam_hat)[k] - np.ravel(r.lam)[k])
    # measured 2.904 against 2.881 N (0.8 %): what is left are the inertia and Coriolis
    # errors of the small motion the varying force still causes, and the observer's lag
    assert error == pytest.approx(bias, rel=0.02)
    assert abs(bias) > 2.0


def test_identification_for_two_constraints_keeps_the_contact_out_of_the_fit():
    """The groove (m = 2) on an exact model: Q of (I-4m) annihilates both rows of J_phi,
    so the two contact forces (15 N, 10 N) must not leak into the fit. Were one row left
    in Q w, the fit would explain part of a 10 N force as model error. Measured, mean
    abs(lam_hat - lam) per flank over 2.5-3 s: plain 2.0 / 0.9 mN, identified 0.6 / 0.7 mN."""
    plain = simulate(scenarios.load("panda-groove", ["duration=3.0", "observer.model=nominal"]))
    ident = simulate(scenarios.load("panda-groove", ["duration=3.0", "observer.model=identified"]))
    assert ident.complete
    m = _window(ident, 2.5, 3.0)
    e_plain = np.mean(np.abs(plain.lam_hat[m] - plain.lam[m]), axis=0)
    e_ident = np.mean(np.abs(ident.lam_hat[m] - ident.lam[m]), axis=0)
    assert e_ident.shape == (2,)
    # 0.01 N: 0.1 % of the smaller force (a leaked row would be a fraction of 10 N); the
    # Panda's table circle on an exact model leaks 0.006 N
    assert np.all(e_ident < e_plain + 0.01)


def test_surface_friction_column_refused_on_a_spatial_arm():
    """(I-11)'s column is the planar tangent: refused in one line on a URDF arm."""
    with pytest.raises(ConfigError, match="^observer.identification.surface_friction") as info:
        prepare(scenarios.load("panda-table-circle", [
            "observer.model=identified", "observer.identification.surface_friction=true",
            "duration=0.01"]))
    assert "\n" not in str(info.value)


def test_drive_columns_follow_the_model():
    """"auto": the drive columns (I-14) on an arm whose model leaves the drives out (URDF,
    planar), not on the A465, whose parameters include them (its identification runs are
    the paper's, unchanged); theta has n more entries per column kind."""
    for name, n, n_p, drives in (("paper-fig4-identified", 3, 15, 0),
                                 ("planar-2link-line", 2, 10, 2)):
        sc = scenarios.load(name, ["observer.model=identified", "duration=0.01"])
        args = loop_arguments(prepare(sc))
        closed_loop(args)
        assert len(identified.theta(args.observer)) == n_p + n + drives * n


def test_a_loop_too_large_to_linearise_is_reported_not_checked(ur5):
    # online identification on an arm in 3-D holds an information matrix of ~1e4 numbers:
    # the check says so in one line (and how large) instead of an N x N eigenproblem of
    # hours; simulate() runs it with a warning. The fixture's run proves it runs.
    sc = scenarios.load("ur5-sphere-arc", UR5_ERROR + ["observer.model=identified"])
    report = stability.check(sc)
    assert not report.checked and report.stable
    size = int(report.not_checked.split("holds ")[1].split()[0])
    assert size > stability.MAX_STATES
    assert report.seconds < 5.0  # no linearisation was attempted (measured ~0.01 s)
    assert report.table().startswith("not checked: ")
    with pytest.warns(stability.StabilityNotChecked, match="not checked"):
        stability.require_stable(sc)  # the verdict above, kept for the scenario


# --- (I-15): the correction's hidden part, weighted by what the data explain -------------

def _weigh(R_data, h_theta, sigma_e2=0.25):
    """_weigh_hidden on a 3-joint, 2-parameter toy: Phi rows (3 x 2), J_phi = (1, 0, 0), the
    prior R0 = 1 per parameter, R = R0 + R_data; theta chosen so that u = Phi theta."""
    from sensorless.linalg import cholesky_in_place
    nth = 2
    params = np.zeros(identified.P_HEAD + nth)
    params[identified.P_SE2] = sigma_e2
    params[identified.P_HEAD:] = 1.0
    rows0 = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]])
    rowsH = np.zeros_like(rows0)
    J_phi = np.array([1.0, 0.0, 0.0])
    L = np.eye(nth) + R_data
    assert cholesky_in_place(L)
    u = rows0 @ h_theta
    out = u.copy()
    identified._weigh_hidden(params, rows0, rowsH, J_phi, L, np.zeros(nth), out, nth)
    return u, out


def test_a_hidden_part_the_data_do_not_inform_is_dropped():
    """No data (R = R0): the hidden part (u's component along J_phi) is the prior's alone and
    is removed; the visible part (Q u) is kept exactly."""
    u, out = _weigh(np.zeros((2, 2)), np.array([0.8, -0.3]))
    assert out[0] == 0.0 and np.array_equal(out[1:], u[1:])


def test_a_hidden_part_the_data_determine_is_kept():
    """Information 1e8 times the prior's on every parameter: the share explained is 1 - 1e-8
    and the hidden part (0.8 N m) is 1.6e4 posterior standard deviations: kept to 1e-7."""
    u, out = _weigh(1e8 * np.eye(2), np.array([0.8, -0.3]))
    assert out[0] == pytest.approx(u[0], rel=1e-7) and np.array_equal(out[1:], u[1:])


def test_a_hidden_part_within_its_posterior_spread_is_dropped():
    """Well informed (share 1 - 1e-4) but smaller than its own standard error
    (sigma_e^2 a^T R^-1 a = 0.25e-4 > h^2 = 1e-6): positive-part James-Stein drops it."""
    u, out = _weigh(1e4 * np.eye(2), np.array([1e-3, 0.0]))
    assert out[0] == 0.0


def test_hidden_weighting_follows_the_arm_and_the_constraints():
    """'auto': on for an arm in 3-D with one constraint, off for planar arms (the paper's
    identified runs unchanged) and for m = 2; true on m = 2 is refused in one line."""
    from sensorless.identification import IdentificationConfig
    urdf = type("Arm", (), {"spatial": True})()
    planar = type("Arm", (), {"spatial": False})()
    auto = IdentificationConfig()
    assert auto.weights_hidden(urdf) and not auto.weights_hidden(planar)
    assert not auto.weights_hidden(urdf, 2)
    assert not IdentificationConfig(hidden_weighting=False).weights_hidden(urdf)
    with pytest.raises(ConfigError, match="^observer.identification.hidden_weighting") as info:
        IdentificationConfig(hidden_weighting=True).weights_hidden(urdf, 2)
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="^observer.identification.hidden_weighting"):
        IdentificationConfig(hidden_weighting="sometimes")


@pytest.mark.slow
def test_identification_on_the_panda_with_unmodelled_drives_beats_the_plain_observer():
    """panda-table-circle as shipped, armature 0.1 kg m^2 and damping 1 N m s/rad per joint
    in the plant only, identification on. Targets: <= 0.3 N and tool <= 1 mm over
    0.5-4.5 s, in contact throughout. Without (I-15) the links' gravity parameters took up
    part of the drives' torque and their hidden part at the circle's poses biased lam_hat
    (0.40 N at rest; 0.56 N max); the plain observer gives 0.43 N."""
    from sensorless import metrics
    run = simulate(scenarios.load("panda-table-circle", [
        "duration=5.0", "plant.unmodelled.armature=0.1", "plant.unmodelled.damping=1",
        "observer.model=identified"]))
    assert run.complete and np.min(run.lam) > 0.0
    w = metrics.window_metrics(run, 0.5, 4.5)
    assert w["max_abs_force_tracking_N"] <= 0.3
    assert w["max_tip_position_error_mm"] <= 1.0
