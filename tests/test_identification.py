"""Online identification of model error and joint friction (issue 13, docs/identification.md).

Targets of issue 13 are asserted where the estimator meets them; where it does not, the
achieved figure is asserted as a regression bound and the miss is stated (README,
docs/identification.md §1). Every scenario runs with the estimator's defaults.
"""

import dataclasses

import numpy as np
import pytest
from numba import njit

from sensorless import force_recovery, scenarios, simulate
from sensorless.errors import ConfigError
from sensorless.identification import IdentificationConfig, normal_force_bound
from sensorless.loop import closed_loop
from sensorless.observers import advance, disturbance_lag, estimate, injected_disturbance
from sensorless.observers import identified
from sensorless.robots import get_robot
from sensorless.robots import interface as rb
from sensorless.simulate import loop_arguments, prepare


def window(result, start, end):
    return (result.t >= start) & (result.t < end + 1e-9)


def mean_abs_estimation(result, start=4.5, end=10.0):
    m = window(result, start, end)
    return float(np.mean(np.abs(result.lam_hat[m] - result.lam[m])))


def max_abs_tracking(result, start, end):
    m = window(result, start, end)
    return float(np.max(np.abs(result.lam[m] - result.lam_des[m])))


def rms_tracking(result, start, end):
    m = window(result, start, end)
    return float(np.sqrt(np.mean((result.lam[m] - result.lam_des[m]) ** 2)))


def run_with_theta(scenario):
    """(Result-like logs, theta) of one run: the identified parameters are read from the
    observer's bundle after the compiled loop."""
    prep = prepare(scenario)
    args = loop_arguments(prep)
    n_done, status, _ = closed_loop(args)
    assert status == 0
    return args, identified.theta(args.observer)


@pytest.fixture(scope="module")
def fig4():
    return simulate(scenarios.load("paper-fig4-identified"))


def test_fig4_identified_force_estimate(fig4):
    # issue 13 target 0.5 N (nominal observer: 4.36 N); measured 0.288 N ((I-2a): 0.296)
    assert fig4.complete
    assert mean_abs_estimation(fig4) <= 0.5


def test_fig4_identified_tracking(fig4):
    """Issue 13's 1 N over 3.5-10 s after Fig. 4's abrupt change (nominal observer 4.78 N;
    measured 0.69 N with the friction gate ((I-2a) data: 0.71 N); without it 1.65 N,
    docs §6.1)."""
    assert max_abs_tracking(fig4, 3.5, 10.0) <= 1.0


def test_update_rate_does_not_change_the_fit(fig4):
    """Each update weighs the M T seconds of data it stands for (I-6), so that fitting every
    5 periods instead of the default 10 gives the same result (unweighted, 10 gave 0.97 N
    against 5's 0.74 N: the prior weighed twice as much against the data)."""
    five = simulate(scenarios.load("paper-fig4-identified",
                                   ["observer.identification.update_every=5"]))
    # 0.05 N: 7 % of the 0.74 N, the difference the sampling of the correction may make
    assert abs(max_abs_tracking(five, 3.5, 10.0) - max_abs_tracking(fig4, 3.5, 10.0)) < 0.05
    assert abs(mean_abs_estimation(five) - mean_abs_estimation(fig4)) < 0.05


def test_gravity_error_is_identified():
    """The plant's +5 / -5 / +5 % change of p9, p10, p11 (gravity, excited along the path)
    is learnt; p3 (multiplies the tool's angular acceleration, zero on this path: §3)
    stays at the prior."""
    sc = scenarios.load("paper-fig4-identified")
    args, theta = run_with_theta(sc)
    p = get_robot(sc.robot).p_nominal
    relative = theta[:len(p)] / p
    # 1 % (of p) on the two best-excited directions (information 5.9e2 and 3.4e2, §3)
    assert abs(relative[8] - 0.05) < 0.01 and abs(relative[9] + 0.05) < 0.01
    # p11 shares its direction with the wrist Coulomb level (§3): 1.5 %
    assert abs(relative[10] - 0.05) < 0.015
    # unexcited: the prior R0 keeps it at zero to within 0.1 % of p3
    assert abs(relative[2]) < 1e-3


def test_identification_off_is_the_observer():
    """With updates that never start, lam_hat is eq. (25) of the GPI's own z1_hat: the
    nominal-observer run to rounding (the A465's closed-form eq. 25 vs the n-joint one)."""
    base = scenarios.load("paper-fig4-nominal-observer", ["duration=3.0"])
    off = simulate(dataclasses.replace(base, observer=dataclasses.replace(
        base.observer, model="identified",
        identification=IdentificationConfig(start=100.0))))
    plain = simulate(base)
    # 1e-9 N: floating-point rounding of two evaluations of the same formula
    assert np.max(np.abs(off.lam_hat - plain.lam_hat)) < 1e-9
    assert np.array_equal(off.q, plain.q)  # the loop itself is untouched by the wrapper


def _identified_with_model_errors(name, seeds):
    """mean abs(lam_hat - lam) over 4.5-10 s of `name` with identification and a +-10 %
    random model error per seed (each run complete)."""
    errors = []
    for seed in seeds:
        r = simulate(scenarios.load(name, ["observer.model=identified",
                                           "model_error.relative=0.1",
                                           f"model_error.seed={seed}"]))
        assert r.complete
        errors.append(mean_abs_estimation(r))
    return errors


def test_identification_monte_carlo_random_model_errors():
    """+-10 % random model errors on top of Fig. 4's change (seeds 500-519, unused
    elsewhere): the 95th percentile of mean abs(lam_hat - lam) over 4.5-10 s is <= 1 N
    (issue 13; measured over seeds 0-99 and 100-199: see docs/identification.md §7)."""
    errors = _identified_with_model_errors("paper-fig4-nominal-observer", range(500, 520))
    assert np.percentile(errors, 95) <= 1.0


def _standstill():
    """docs/identification_standstill.py (the analysis of docs §6.2.3), as a module."""
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "docs" / "identification_standstill.py"
    spec = importlib.util.spec_from_file_location("identification_standstill", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_realistic_identified():
    """paper-realistic's targets (3 N max over 3.5-6 s, 1 N RMS over 0.5-10 s) are NOT met,
    and cannot be by any estimator on angles and torques: at rest, from 5.83 s, plants
    whose forces differ by a constant delta give the same measurements, and (I-13) puts a
    lower bound above each target on the worse of two of them (docs §6.2.3), asserted here
    from the run's logged truth. Asserted too: the achieved 6.01 N / 2.94 N (nominal
    observer: 16.4 / 7.05 N) as regression bounds, and with both frictions off the full
    targets (noise, quantisation, delay, compliance and the 5 % model error remain)."""
    sc = scenarios.load("paper-realistic-identified")
    r = simulate(sc)
    assert r.complete
    prep = prepare(sc)
    bound = _standstill().bounds(r.t, r.q, r.qd, lambda q: prep.surface.J_phi(prep.robot, q),
                                 np.array(sc.plant.joint_coulomb), sc.plant.joint_friction_speed)
    # measured 3.62 N and 2.29 N: the targets are out of reach, with 20 % margin at least
    assert bound["max 3.5-6, constant delta"] > 3.0
    assert bound["RMS 0.5-10, constant delta"] > 1.0
    # measured 6.01 N and 2.94 N ((I-2a) data: 6.30 / 2.89 N); + ~5-15 % for the noisy
    # closed loop's sensitivity to the fit's data
    assert max_abs_tracking(r, 3.5, 6.0) <= 6.9
    assert rms_tracking(r, 0.5, 10.0) <= 3.1
    # in motion the target is met: measured 2.44 N over 3.5-5 s ((I-2a) data: 2.59 N)
    assert max_abs_tracking(r, 3.5, 5.0) <= 3.0
    frictionless = simulate(scenarios.load("paper-realistic-identified", [
        "plant.joint_coulomb=[0.0, 0.0, 0.0]", "plant.contact.friction_coefficient=0.0"]))
    assert max_abs_tracking(frictionless, 3.5, 6.0) <= 3.0  # issue 13 target (measured 0.31 N)
    assert rms_tracking(frictionless, 0.5, 10.0) <= 1.0  # issue 13 target (measured 0.25 N)


def test_surface_friction_column():
    """(I-11): with the surface's Coulomb friction the only friction the model lacks (joint
    Coulomb off in the plant), a column J_t^T |lam_hat| tanh(v_t / v_ts) brings
    paper-realistic's 3.5-6 s tracking under issue 13's 3 N (measured 5.63 -> 2.79 N; mu is
    learnt only in part, 0.03 of 0.10, the Coulomb columns taking the rest; docs §6.2.1:
    with joint Coulomb friction in the plant too it fails, so the option is off)."""
    over = ["plant.joint_coulomb=[0.0, 0.0, 0.0]"]
    without = simulate(scenarios.load("paper-realistic-identified", over))
    with_column = simulate(scenarios.load(
        "paper-realistic-identified", over + ["observer.identification.surface_friction=true"]))
    assert max_abs_tracking(with_column, 3.5, 6.0) <= 3.0  # issue 13's target
    # the column's effect, not chance: 1.5x (measured 2.0x)
    assert max_abs_tracking(without, 3.5, 6.0) > 1.5 * max_abs_tracking(with_column, 3.5, 6.0)


def test_fig2_3_windows_with_identification():
    """paper-fig2-3 (exact model) with the estimator: issue 13 asks no window worse by
    more than 10 %. Met since the fit's data is free of the GPI's lag (docs §3.1, §6.3;
    with z1_hat it was 0.109 / 0.115 N in 2.5-3.5 / 3.5-6 s against 0.057 / 0.084)."""
    plain = simulate(scenarios.load("paper-fig2-3"))
    ident = simulate(scenarios.load("paper-fig2-3", ["observer.model=identified"]))
    for a, b in ((0.0, 0.5), (0.5, 2.5), (2.5, 3.5), (3.5, 6.0), (6.0, 10.0)):
        # issue 13's 10 % (measured 0.119 / 0.061 / 0.091 / 0.395 N against 0.118 / 0.057 /
        # 0.084 / 0.399 N from 0.5 s on; (I-2a) data 0.116 / 0.062 / 0.091 / 0.395)
        assert max_abs_tracking(ident, a, b) <= 1.1 * max_abs_tracking(plain, a, b)


def test_fig2_3_identified_under_sensor_noise():
    """paper-fig2-3 with paper-realistic's encoders (as `sensorless compare` builds the
    realistic column): the lag-corrected data (I-2b, the default) keeps the identified run
    near the plain observer, where the sampled innovation of (I-2a) passed the noise into
    the fit (docs §6.3)."""
    from sensorless import compare
    base = scenarios.load("paper-fig2-3")
    sensing = compare.sensing_for(base, "paper-realistic")

    def rms(data):
        sc = scenarios.load("paper-fig2-3", ["observer.model=identified",
                                             f"observer.identification.disturbance_data={data}"])
        return rms_tracking(simulate(dataclasses.replace(sc, sensing=sensing)), 0.5, 10.0)
    lag_corrected, applied = rms("lag-corrected"), rms("applied")
    # measured 0.104 N (noise seeds 1-5: 0.077-0.167 N; plain GPI 0.065 N)
    assert lag_corrected <= 0.2
    # (I-2a): 0.361 N (seeds 1-5: 0.48-0.88 N), 3.5x to 6.7x the lag-corrected
    assert applied > 2.0 * lag_corrected


def test_fig2_3_identified_with_random_model_errors():
    """The fix is not tuned to the exact model: with +-10 % random model errors on
    paper-fig2-3 (seeds 600-609, unused elsewhere) the identified estimate stays within
    the figures of docs §7 (seeds 0-99)."""
    errors = _identified_with_model_errors("paper-fig2-3", range(600, 610))
    # docs §7: max 0.09 N over seeds 0-99 (nominal observer: median 3.70 N); + ~30 % for
    # ten other draws
    assert max(errors) <= 0.12


@njit
def _replay_gpi(observer, robot, surface, p, ys, taus, T, qd_hat, z1, injected, lag):
    """The observer's own kernels on a logged run: qd_hat, z1_hat, the injected
    disturbance (I-2a) and the lag potential c of (I-2b) at every sample (numba resolves
    the generic kernels for the bundle, as in the loop)."""
    for k in range(ys.shape[0]):
        y = ys[k]
        kin = rb.at(robot, y)
        estimate(observer, robot, surface, kin, y, p, qd_hat[k], z1[k])
        injected_disturbance(observer, y, z1[k], T, injected[k])
        disturbance_lag(observer, z1[k], T, lag[k])
        advance(observer, robot, kin, y, taus[k], p, T)


def _replay(prep, run, ys, order=2):
    """(qd_hat, z1_hat, z_I, c) of a fresh GPI of `order` replayed on the run's torques and
    the samples ys."""
    sc = dataclasses.replace(prep.scenario, observer=dataclasses.replace(
        prep.scenario.observer, order=order))
    args = loop_arguments(prepare(sc))
    out = [np.zeros_like(run.q) for _ in range(4)]
    T = float(run.t[1] - run.t[0])
    _replay_gpi(args.observer, args.robot, args.surface, np.asarray(prep.p_believed, float),
                np.ascontiguousarray(ys), run.tau, T, *out)
    return args, out


def test_injected_disturbance_removes_the_observer_lag_from_q_w():
    """On paper-fig2-3's exact model the true disturbance z = H^-1 J_phi^T lam has no part
    in the unconstrained directions (Q H z = 0): what Q H z_hat shows there is the
    observer's lag, which the identification used to fit (docs §3.1, §6.3). Its z1_hat
    lags by (lam_2 / lam_0) z'' (eq. 21 with the gains of eq. 16-17); the injected
    disturbance of eq. (16), taken back half a period, removes that term."""
    sc = scenarios.load("paper-fig2-3")
    prep = prepare(sc)
    r = simulate(sc)
    robot, surface, p = prep.robot, prep.surface, np.asarray(prep.p_believed, float)
    T = float(r.t[1] - r.t[0])
    args, (qd_hat, z1, inj, _) = _replay(prep, r, r.q)  # a fresh GPI bundle on the same model
    # the replay is the run's observer (no sensor noise on paper-fig2-3: y = q): rounding
    assert np.max(np.abs(qd_hat - r.qd_hat)) < 1e-9
    QH = np.array([surface.Q(robot, q) @ robot.H(q, p) for q in r.q])
    z = np.array([np.linalg.solve(robot.H(q, p), surface.J_phi(robot, q) * lam)
                  for q, lam in zip(r.q, r.lam)])
    motion = (r.t >= 0.5) & (r.t < 6.0)
    leak_z1 = np.einsum("kij,kj->ki", QH, z1)[motion]
    leak_inj = np.einsum("kij,kj->ki", QH, inj)[motion]
    # the lag term: lam_2 / lam_0 from the observer's gains, z'' of the truth (finite
    # differences of a 1 kHz log)
    gains = args.observer.params[1:1 + 4]  # lam_0 .. lam_3 of joint 1
    zdd = np.gradient(np.gradient(z, T, axis=0), T, axis=0)
    predicted = -gains[2] / gains[0] * np.einsum("kij,kj->ki", QH, zdd)[motion]
    unexplained = np.sum((leak_z1 - predicted) ** 2) / np.sum(leak_z1 ** 2)
    assert unexplained < 0.1  # measured 0.05: the lag is (lam_2 / lam_0) z''
    # measured 7.4 -> 0.40 mN m RMS over 0.5-2.5 s; over 0.5-6 s a factor 5 at least
    assert np.sqrt(np.mean(leak_inj ** 2)) < 0.2 * np.sqrt(np.mean(leak_z1 ** 2))


def _identifier_data(QH, z1, inj, lag, T, M=10, a=5.0):
    """The data the fit takes at its updates (every M periods), as `observers.identified`
    forms them, filtered by F = a / (s + a) (forward Euler, step M T): (I-2a) F[Q H z_I]
    and (I-2b) F[Q H (z1_hat + (c - c_prev) / (M T))], c_prev = c at the last update (the
    first update only records c; each filter starts on its first value)."""
    step = M * T * a
    applied, corrected = [], []
    w_a = QH[0] @ inj[0]
    for k in range(0, len(z1), M):
        applied.append(w_a.copy())
        w_a += step * (QH[k] @ inj[k] - w_a)
    c_prev, w_b = lag[0], None
    for k in range(M, len(z1), M):
        u = QH[k] @ (z1[k] + (lag[k] - c_prev) / (M * T))
        c_prev = lag[k]
        w_b = u.copy() if w_b is None else w_b
        corrected.append(w_b.copy())
        w_b += step * (u - w_b)
    return np.array(applied), np.array(corrected[:1] + corrected)  # aligned with applied


@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_lag_corrected_data_removes_the_lag_without_the_innovation_noise(order, rng):
    """(I-2b), docs §3.1: c = (lam_k / lam_0) zk_hat - (T / 2) z1_hat of `disturbance_lag`
    changes over one period by exactly (I-2a)'s innovation terms (eq. 17: zk_hat' = lam_0 e),
    so z1_hat + dc/dt is (I-2a)'s data for every order k; the identifier differentiates c in
    its filter F, i.e. it sees the innovation averaged over the M periods between updates
    instead of its value at one sample. On paper-fig2-3's exact model (where Q H z = 0, so
    that all of the filtered Q w is lag or noise) the two data remove the same lag, and with
    paper-realistic's encoder noise and quantisation (2-sigma of a count's 1.6e-5 rad and
    of 0.001 deg) (I-2a) aliases the innovation's noise into the fit and (I-2b) does not."""
    sc = scenarios.load("paper-fig2-3")
    prep = prepare(sc)
    r = simulate(sc)
    robot, surface, p = prep.robot, prep.surface, np.asarray(prep.p_believed, float)
    T = float(r.t[1] - r.t[0])
    args, (_, z1, inj, lag) = _replay(prep, r, r.q, order)
    # the identity, per period: (c(t+T) - c(t)) / T = z_I - z1_hat; rounding of the
    # differences of c (O(1e-2) numbers) over T = 1 ms
    assert np.max(np.abs(np.diff(lag, axis=0) / T - (inj - z1)[:-1])) < 1e-8 * (1 + np.max(np.abs(z1)))
    QH = np.array([surface.Q(robot, q) @ robot.H(q, p) for q in r.q])
    quantum = 2 * np.pi / 400_000
    noisy = quantum * np.round((r.q + rng.normal(scale=np.deg2rad(0.001), size=r.q.shape))
                               / quantum)
    _, (_, z1_n, inj_n, lag_n) = _replay(prep, r, noisy, order)
    clean_a, clean_b = _identifier_data(QH, z1, inj, lag, T)
    _, raw = _identifier_data(QH, z1, z1, np.zeros_like(lag), T)  # z1_hat, uncorrected
    noisy_a, noisy_b = _identifier_data(QH, z1_n, inj_n, lag_n, T)
    t = r.t[::10]
    motion = (t >= 0.5) & (t < 6.0)

    def rms(x):
        return float(np.sqrt(np.mean(x[motion] ** 2)))
    # the lag: both data remove most of z1_hat's filtered leak (measured 5.2-11x over the
    # four orders; docs §3.1), by as much as each other (the ratio measured 0.99-1.02)
    assert rms(clean_a) < 0.3 * rms(raw) and rms(clean_b) < 0.3 * rms(raw)
    assert rms(clean_b) < 1.2 * rms(clean_a)
    # the noise: (I-2a)'s sampled innovation passes it, (I-2b)'s averaged one does not
    # (measured 7.1x (k = 4) to 10.2x (k = 1) less noise in the fit's data; docs §3.1)
    assert rms(noisy_b - clean_b) < rms(noisy_a - clean_a) / 4.0


def test_planar_arm_identified():
    """A two-link planar arm with a +-10 % model error: the identification removes the
    force bias the nominal observer has (measured 4.15 -> 0.04 N at seed 3)."""
    over = ["model_error.relative=0.1", "model_error.seed=3"]
    nominal = simulate(scenarios.load("planar-2link-line", over + ["observer.model=nominal"]))
    ident = simulate(scenarios.load("planar-2link-line", over + ["observer.model=identified"]))
    assert ident.complete
    # at least 3x smaller, and under the 0.5 N of the A465 target
    assert mean_abs_estimation(ident) <= min(0.5, mean_abs_estimation(nominal) / 3.0)


def test_momentum_observer_identified():
    """The momentum observer's residual is the disturbance torque too: identification
    runs on it and keeps the fig4 force estimate under the 0.5 N target."""
    r = simulate(scenarios.load("paper-fig4-identified", ["observer.kind=momentum"]))
    assert r.complete
    assert mean_abs_estimation(r) <= 0.5  # measured 0.16 N


def test_disturbance_data_changes_only_kinds_with_a_lag_model():
    """`disturbance_data` picks between the two lag-free data of the GPI observer (I-2a /
    I-2b); the momentum observer has no `disturbance_lag` of its own, so both give its
    z_hat and the same run, bit for bit (no priming update delays its fit: docs §3.1)."""
    for kind, same in (("momentum", True), ("gpi", False)):
        runs = [simulate(scenarios.load("paper-fig4-identified", [
            f"observer.kind={kind}", "duration=1.0",
            f"observer.identification.disturbance_data={data}"]))
            for data in ("applied", "lag-corrected")]
        assert np.array_equal(runs[0].lam_hat, runs[1].lam_hat) == same, kind


@pytest.mark.parametrize("kind", ["oracle", "high-gain"])
def test_identified_refused_for_other_kinds(kind):
    with pytest.raises(ConfigError, match="observer.model.*identified.*'gpi', 'momentum'"):
        scenarios.load("paper-fig4-identified", [f"observer.kind={kind}"])


def test_identification_settings_are_checked():
    with pytest.raises(ConfigError, match="observer.identification.horizon"):  # < M T
        prepare(scenarios.load("paper-fig4-identified", ["observer.identification.horizon=0.001"]))
    with pytest.raises(ConfigError, match="observer.identification.coulomb"):
        scenarios.load("paper-fig4-identified", ["observer.identification.coulomb=1"])
    with pytest.raises(ConfigError, match="observer.identification.disturbance_data.*'lag-corrected', 'applied'"):
        scenarios.load("paper-fig4-identified", ["observer.identification.disturbance_data=lagged"])


def test_standstill_bound_matches_the_jacobian():
    """(I-9) and (I-10) at the final pose of the paper's task for paper-realistic's
    f_c = (2, 1, 0.3) N m, against eq. (25) written with an explicit inverse."""
    sc = scenarios.load("paper-realistic")
    prep = prepare(sc)
    robot, surface = prep.robot, prep.surface
    q = prep.references.q_des[-1]
    J = robot.jacobian(q)
    fc = np.array([2.0, 1.0, 0.3])
    c = surface.J_phi_x @ np.linalg.inv(J).T  # lam_hat = J_phi_x J^-T w (eq. 25)
    J_phi = surface.J_phi(robot, q)
    # same formula, two evaluations: rounding only
    assert normal_force_bound(J, surface.J_phi_x[:2], fc) == pytest.approx(np.abs(c) @ fc, rel=1e-9)
    assert normal_force_bound(J, surface.J_phi_x[:2], fc, recovery="least-squares") == \
        pytest.approx(np.abs(J_phi) @ fc / (J_phi @ J_phi), rel=1e-9)
    # the figures docs/identification.md §4 quotes (15.85 N, 4.36 N), to their 0.01 N
    assert abs(np.abs(c) @ fc - 15.85) < 0.01
    assert abs(np.abs(J_phi) @ fc / (J_phi @ J_phi) - 4.36) < 0.01
    # a static torque along J_phi^T is invisible to Q (eq. 5): it cannot be identified away
    Q = surface.Q(robot, q)
    assert np.max(np.abs(Q @ J_phi)) < 1e-12


@pytest.mark.parametrize("scenario", ["paper-fig4-identified", "planar-2link-line"])
def test_correction_uses_the_runs_force_recovery(scenario, rng):
    """The correction of (I-7) is the bundle of observer.force_recovery applied to the
    torque Phi theta: for each recovery it equals force_recovery's kernels on the same
    (q, v, z = H^-1 v), and the row a of that recovery built here with numpy from H, J and
    the normal (a . J_phi^T = 1); the rows differ, so a correction through the wrong
    recovery (or the wrong H, z or model) fails here."""
    from test_force_recovery import _rows  # the numpy rows of the three recoveries
    for name in force_recovery.RECOVERIES:
        prep = prepare(scenarios.load(scenario, ["observer.model=identified",
                                                 f"observer.force_recovery={name}"]))
        args = loop_arguments(prep)
        robot, surface = prep.robot, prep.surface
        q = prep.references.q_des[len(prep.t) // 3]  # a pose on the surface, mid-path
        p = prep.p_believed
        J_phi, H, rows = _rows(robot, surface, q, p)
        reference = force_recovery.build(name, robot.n)
        for trial in range(3):
            v = rng.normal(size=robot.n) * 5.0  # N m, a correction of the paper's order
            d = identified.recover_torque(args.observer, args.robot, args.surface, q, p, v)
            lam_a, lam_w = force_recovery.recover(reference, args.robot, args.surface, q, p,
                                                  v, np.linalg.solve(H, v))
            # round-off of n x n solves on O(10) numbers
            assert d == pytest.approx(lam_w, abs=1e-9)
            assert d == pytest.approx(lam_a, abs=1e-9)
            assert d == pytest.approx(rows[name] @ v, abs=1e-9)
        others = [a for key, a in rows.items() if key != name]
        assert all(np.linalg.norm(rows[name] - a) > 1e-3 * np.linalg.norm(a) for a in others)


def test_identification_reads_no_truth():
    """The wrapper's kernels take only what every observer gets (the sample y, its model
    p_model, the commanded tau) and its own estimates: no plant state, force or
    parameters are among their arguments, and the bundle holds none."""
    import inspect
    est = inspect.signature(identified._identified_estimate).parameters
    adv = inspect.signature(identified._identified_advance).parameters
    assert list(est) == ["observer", "robot", "surface", "kin", "y", "p_model", "qd_hat", "z_hat"]
    assert list(adv) == ["observer", "robot", "kin", "y", "tau", "p_model", "control_period"]
    sc = scenarios.load("paper-fig4-identified", ["duration=0.01"])
    bundle = loop_arguments(prepare(sc)).observer
    # params: settings, the prior R0 and nothing else (no copy of the plant's schedule)
    n, n_p = 3, 15
    assert len(bundle.params) == identified.P_HEAD + n_p + n
