"""Every realism switch of issue 6 does what its docstring says, checked against physics
computed here, not by the code under test:

sensing (quantisation grid, noise statistics and seeding, delay), actuation (saturation
and its log, torque quantisation), the compliant unilateral contact (the spring-damper law,
convergence to the rigid constraint as the stiffness grows, lift-off detection), surface
friction (the GPI's lam_hat does not see it; its z1 does), joint Coulomb friction (the bias
it leaves in lam_hat) and model mismatch (the believed parameters).

Closed-loop checks replay the observer offline from the logged truth: the samples y_k are
rebuilt from the logged q with `sensing.measure`, the GPI kernels are run on them with the
logged commanded torque, and the result must reproduce the logged lam_hat bit for bit, so
the loop provably fed those samples to the observer.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sensorless import CRSA465, ConstrainedPlant, scenarios
from sensorless.actuation import ActuationConfig, actuate
from sensorless.cli import main
from sensorless.config import (
    ContactConfig,
    ForceConfig,
    ModelErrorConfig,
    ObserverConfig,
    PlantConfig,
    Scenario,
)
from sensorless.errors import ConfigError
from sensorless.loop import STAT_SATURATED
from sensorless.metrics import contact_intervals, lift_off_report
from sensorless.observers import REGISTRY as OBSERVERS
from sensorless.kernels import observer_advance, observer_estimate
from sensorless.sensing import SensingConfig, measure
from sensorless.simulate import (_observer_model_schedule, initial_configuration, loop_arguments,
                                 prepare, simulate)

N_JOINTS = 3
T = 1.0e-3


# --- helpers -------------------------------------------------------------------------------


def sample_all(config: SensingConfig, q_seq, q0=None):
    """y_k for every row of q_seq, as the loop would sample them (one measure per period)."""
    q_seq = np.asarray(q_seq, float)
    params, buffer = config.build(N_JOINTS, q_seq[0] if q0 is None else q0)
    y = np.empty_like(q_seq)
    for k, q in enumerate(q_seq):
        measure(params, buffer, k, np.ascontiguousarray(q), y[k])
    return y


def replay_observer(result, prep, y):
    """Run the run's GPI observer offline on samples y with the logged commanded torque.

    Same order as the loop: estimate at t_k from the state and y_k, then advance with tau_k.
    Returns (qd_hat, z_hat, lam_hat).
    """
    sc = result.scenario
    observer = OBSERVERS[sc.observer.kind].build(sc.observer, prep.robot, sc.control_period,
                                                 initial_configuration(prep))
    p_model = _observer_model_schedule(prep)[0]  # no parameter change in these runs
    robot, surface = prep.robot.bundle(), prep.surface.bundle()
    n = len(result.t)
    qd_hat, z_hat, lam_hat = np.zeros((n, N_JOINTS)), np.zeros((n, N_JOINTS)), np.zeros(n)
    for k in range(n):
        yk = np.ascontiguousarray(y[k])
        lam_hat[k] = observer_estimate(observer, robot, surface, yk, p_model, qd_hat[k],
                                       z_hat[k])
        observer_advance(observer, robot, yk, np.ascontiguousarray(result.tau[k]), p_model,
                         sc.control_period)
    return qd_hat, z_hat, lam_hat


def held(mask, samples):
    """mask[k] and it held for the `samples` previous samples too (skip transients)."""
    out = mask.copy()
    for lag in range(1, samples + 1):
        out[lag:] &= mask[:-lag]
        out[:lag] = False
    return out


@pytest.fixture(scope="module")
def paper_run():
    """paper-fig2-3 for 2 s: ideal everything, the reference for the switches below."""
    return simulate(dataclasses.replace(scenarios.load("paper-fig2-3"), duration=2.0))


# --- sensing -------------------------------------------------------------------------------


def test_ideal_sensing_is_exact(rng):
    q = rng.uniform(-3, 3, (50, N_JOINTS))
    assert np.array_equal(sample_all(SensingConfig(), q), q)


def test_quantised_angles_lie_on_the_grid(rng):
    counts = np.array([4096.0, 1000.0, 400000.0])
    step = 2 * np.pi / counts
    q = rng.uniform(-3, 3, (2000, N_JOINTS))
    y = sample_all(SensingConfig(counts_per_rev=tuple(counts)), q)
    ticks = y / step
    # on the grid to rounding of one multiplication (ticks up to ~2e5, eps 2e-16)
    assert np.max(np.abs(ticks - np.round(ticks))) < 1e-9
    # and the nearest grid point: the error is at most half a count
    assert np.all(np.abs(y - q) <= step / 2 * (1 + 1e-9))
    # every joint's samples really hit distinct grid points (not one constant)
    assert all(len(np.unique(np.round(ticks[:, j]))) > 500 for j in range(N_JOINTS))


def test_noise_has_the_requested_std_and_no_bias_or_correlation():
    sigma_deg = np.array([0.01, 0.05, 0.2])
    n = 40000
    q = np.tile([0.5, -1.0, 0.3], (n, 1))
    w = np.degrees(sample_all(SensingConfig(noise_std_deg=tuple(sigma_deg), seed=3), q) - q)
    # standard error of a std estimate is sigma / sqrt(2 n) = 0.35 %: allow 2 % (~6 s.e.)
    np.testing.assert_allclose(w.std(axis=0), sigma_deg, rtol=0.02)
    # the mean's standard error is sigma / sqrt(n) = 0.5 % of sigma: allow 3 %
    assert np.all(np.abs(w.mean(axis=0)) < 0.03 * sigma_deg)
    # Gaussian: 4.55 % of the samples beyond 2 sigma (binomial s.e. 0.1 %)
    beyond = np.mean(np.abs(w) > 2 * sigma_deg, axis=0)
    np.testing.assert_allclose(beyond, 0.0455, atol=0.005)
    # white and independent across joints: |correlation| ~ 1/sqrt(n) = 0.005; allow 0.03
    corr = np.corrcoef(w.T)
    assert np.max(np.abs(corr - np.eye(N_JOINTS))) < 0.03
    lag1 = [np.corrcoef(w[1:, j], w[:-1, j])[0, 1] for j in range(N_JOINTS)]
    assert np.max(np.abs(lag1)) < 0.03


def test_noise_is_reproducible_by_seed_and_differs_between_seeds():
    q = np.zeros((3000, N_JOINTS))
    config = SensingConfig(noise_std_deg=(0.1, 0.1, 0.1), seed=11)
    a = sample_all(config, q)
    assert np.array_equal(a, sample_all(config, q))
    b = sample_all(dataclasses.replace(config, seed=12), q)
    assert not np.any(a == b)
    assert abs(np.corrcoef(a.ravel(), b.ravel())[0, 1]) < 0.05
    # seeds beyond 2^53 (not exact in a float64) stay distinct
    c = sample_all(dataclasses.replace(config, seed=2**62), q)
    d = sample_all(dataclasses.replace(config, seed=2**62 + 1), q)
    assert not np.any(c == d)


def test_noise_depends_only_on_seed_and_instant():
    """Counter-based: sample k is the same whichever samples were drawn before it."""
    config = SensingConfig(noise_std_deg=(0.1, 0.1, 0.1), seed=5)
    q = np.zeros((100, N_JOINTS))
    full = sample_all(config, q)
    params, buffer = config.build(N_JOINTS, q[0])
    y = np.empty(N_JOINTS)
    measure(params, buffer, 77, q[77], y)  # a fresh generator, straight to instant 77
    assert np.array_equal(y, full[77])


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_delay_shifts_samples_by_exactly_n_periods(rng, delay):
    q = rng.uniform(-1, 1, (40, N_JOINTS))
    y = sample_all(SensingConfig(delay_periods=delay), q)
    assert np.array_equal(y[delay:], q[:len(q) - delay])
    assert np.array_equal(y[:delay], np.tile(q[0], (delay, 1)))  # before t_d: the first sample
    # noise belongs to the instant it was sampled: the delayed stream is the shifted one
    noisy = SensingConfig(noise_std_deg=(0.05, 0.05, 0.05), seed=2)
    y0 = sample_all(noisy, q)
    yd = sample_all(dataclasses.replace(noisy, delay_periods=delay), q)
    assert np.array_equal(yd[delay:], y0[:len(q) - delay])


def test_sensing_rejects_bad_values():
    for bad, field in (({"counts_per_rev": (0.5, 0, 0)}, "sensing.counts_per_rev"),
                       ({"noise_std_deg": (-1, 0, 0)}, "sensing.noise_std_deg"),
                       ({"delay_periods": True}, "sensing.delay_periods"),
                       ({"seed": 2**63}, "sensing.seed")):
        with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
            SensingConfig(**bad).build(N_JOINTS, np.zeros(N_JOINTS))


def test_closed_loop_feeds_the_observer_quantised_noisy_delayed_samples():
    """Rebuild y from the logged truth and replay the observer: bit-identical lam_hat."""
    sensing = SensingConfig(counts_per_rev=(20000.0, 20000.0, 20000.0),
                            noise_std_deg=(0.002, 0.002, 0.002), delay_periods=2, seed=9)
    sc = dataclasses.replace(scenarios.load("paper-fig2-3"), duration=1.0, sensing=sensing)
    result, prep = simulate(sc), prepare(sc)
    y = sample_all(sensing, result.q, q0=prep.references.q_des[0])
    step = 2 * np.pi / 20000.0
    assert np.max(np.abs(y / step - np.round(y / step))) < 1e-9  # the samples are on the grid
    qd_hat, _, lam_hat = replay_observer(result, prep, y)
    np.testing.assert_array_equal(lam_hat, result.lam_hat)
    np.testing.assert_array_equal(qd_hat, result.qd_hat)
    # ... and the replay can tell: with the ideal samples it disagrees clearly
    _, _, lam_ideal = replay_observer(result, prep, result.q)
    assert np.max(np.abs(lam_ideal - result.lam_hat)) > 0.1


# --- actuation -----------------------------------------------------------------------------


def test_actuate_saturates_counts_and_quantises():
    params = ActuationConfig(torque_limit=(10.0, 0.0, 1.0), torque_step=(0.0, 0.5, 0.3)).build(3)
    tau = np.empty(3)
    assert actuate(params, np.array([12.0, 7.26, -1.4]), tau) == 2
    # joint 1 clipped; joint 2 unlimited, on its 0.5 grid; joint 3 clipped to -1 and then on
    # its 0.3 grid without leaving the limit (-1.2 would exceed it): -0.9
    np.testing.assert_allclose(tau, [10.0, 7.5, -0.9], rtol=0, atol=1e-12)
    assert actuate(params, np.array([-3.0, 0.1, 0.2]), tau) == 0
    np.testing.assert_allclose(tau, [-3.0, 0.0, 0.3], rtol=0, atol=1e-12)


def test_torque_limits_saturate_and_are_logged(paper_run):
    """J3's drive limited to 70 % of the paper's peak J3 torque (J2 and J5 unlimited)."""
    peak = np.max(np.abs(paper_run.tau), axis=0)
    limit = np.array([np.inf, 0.7 * peak[1], np.inf])
    sc = dataclasses.replace(paper_run.scenario,
                             actuation=ActuationConfig(torque_limit=(0.0, limit[1], 0.0)))
    r = simulate(sc)
    assert r.complete
    assert np.all(np.abs(r.tau_applied) <= limit)
    np.testing.assert_array_equal(r.tau_applied, np.clip(r.tau, -limit, limit))
    over = np.abs(r.tau) > limit
    np.testing.assert_array_equal(r.saturated, over.sum(axis=1))
    assert r.saturated.sum() > 0
    # the loop's streamed count (whole run, last row) agrees with the log
    assert r.streamed[-1, STAT_SATURATED] == np.count_nonzero(r.saturated)


def test_torque_quantisation_grid(paper_run):
    step = np.array([0.01, 0.005, 0.001])
    sc = dataclasses.replace(paper_run.scenario, duration=1.0,
                             actuation=ActuationConfig(torque_step=tuple(step)))
    r = simulate(sc)
    ticks = r.tau_applied / step
    assert np.max(np.abs(ticks - np.round(ticks))) < 1e-9
    assert np.all(np.abs(r.tau_applied - r.tau) <= step / 2 * (1 + 1e-9))
    assert r.saturated.sum() == 0


# --- compliant contact ---------------------------------------------------------------------


def compliant(stiffness, ratio=0.35, mass=5.1, **kw):
    """ContactConfig with damping for a given damping ratio on an effective mass (kg)."""
    return ContactConfig(model="compliant", stiffness=stiffness,
                         damping=2 * ratio * math.sqrt(stiffness * mass), **kw)


def test_contact_force_is_the_spring_damper_force():
    sc = Scenario(duration=1.0, plant=PlantConfig(contact=compliant(1e5)))
    r, prep = simulate(sc), prepare(sc)
    phi_dot = np.array([prep.surface.J_phi(prep.robot, q) @ qd for q, qd in zip(r.q, r.qd)])
    expected = np.maximum(0.0, -1e5 * r.phi - sc.plant.contact.damping * phi_dot) * (r.phi < 0)
    np.testing.assert_allclose(r.lam, expected, rtol=1e-9, atol=1e-9)
    # it starts pressed in by the static deflection lam_des(0) / k (simulate's initial
    # configuration), so the force starts at lam_des(0), and stays in contact
    assert abs(r.lam[0] - r.lam_des[0]) < 1e-6  # IK to ~1e-16 m times k = 1e5 N/m
    assert r.lam.min() > 0
    late = r.t > 0.5
    np.testing.assert_allclose(-r.phi[late], r.lam[late] / 1e5, rtol=0.05)


def test_compliant_static_force_converges_to_the_rigid_one_as_1_over_k(robot, surface):
    """Hold a pose with the torque that gives lam* on the rigid surface; let the compliant
    surface settle under the same torque: its force error shrinks ~ 1/k (the geometry moves
    by the penetration lam*/k)."""
    q0 = prepare(Scenario()).references.q_des[0]
    lam_star = 40.0
    tau = robot.N(q0, np.zeros(3)) - surface.J_phi(robot, q0) * lam_star
    qdd, lam = ConstrainedPlant(robot, surface).dynamics(q0, np.zeros(3), tau)
    assert lam == pytest.approx(lam_star, rel=1e-12) and np.max(np.abs(qdd)) < 1e-9
    errors = []
    for k in (1e4, 1e5, 1e6):
        c = compliant(k, ratio=0.7)
        plant = ConstrainedPlant(robot, surface, options=(("contact", "compliant"), ("stiffness", k),
                                                          ("damping", c.damping)))
        q, qd = q0.copy(), np.zeros(3)
        for _ in range(3000):  # 0.3 s at 0.1 ms: > 10 settling times of the slowest (1e4)
            q, qd, _ = plant.step(q, qd, tau, 1e-4)
        _, lam_k = plant.dynamics(q, qd, tau)
        x, y, _ = robot.fk(q)
        assert -surface.phi(x, y) == pytest.approx(lam_star / k, rel=0.05)  # penetration
        errors.append(abs(lam_k - lam_star))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 7) & (ratios < 13)), errors  # ~10x per decade of stiffness
    assert errors[-1] < 0.01  # N, at 1e6 N/m


def test_closed_loop_compliant_force_approaches_the_rigid_result():
    rigid = simulate(Scenario(duration=3.0))
    after = rigid.t >= 0.5  # past the start-up (the compliant contact starts unloaded)
    error = {}
    for k, substeps in ((1e4, 1), (1e5, 1), (1e6, 3)):
        r = simulate(Scenario(duration=3.0, plant=PlantConfig(substeps=substeps, contact=compliant(k))))
        error[k] = np.max(np.abs(r.lam - rigid.lam)[after])
    # 1e4 N/m puts the contact mode (~45 rad/s) on the observer's poles (50 rad/s): the
    # force loop rings by many newtons; from 1e5 N/m on the force is the rigid one to
    # 0.05 N (0.1 % of lam_des), the residue of the different contact dynamics.
    assert error[1e4] > 1.0
    assert error[1e5] < 0.05 and error[1e6] < 0.05
    assert error[1e4] > 20 * error[1e5]


LIFT_OFF = ForceConfig(t_switch=2.0, final=0.5)  # eq. (47) until 2 s, then only 0.5 N


def test_lift_off_is_detected_lam_is_zero_and_the_tool_leaves():
    """Dropping lam_des from ~50 N to 0.5 N unloads the compliant contact so fast that the
    tool leaves the surface (and the controller's force integral winds up: it does not
    come back within the run)."""
    sc = Scenario(duration=3.0, force=LIFT_OFF, plant=PlantConfig(contact=ContactConfig(model="compliant")))
    r = simulate(sc)
    intervals = contact_intervals(r)
    assert intervals, "expected a lift-off"
    first = intervals[0]
    assert 2.0 < first["start"] < 2.1 and first["max_gap_mm"] > 1.0
    for i in intervals:
        inside = (r.t >= i["start"]) & (r.t < i["end"])
        assert np.all(r.lam[inside] == 0.0)
    lost = np.zeros(len(r.t), bool)
    for i in intervals:
        lost |= (r.t >= i["start"]) & (r.t < i["end"])
    lost[-1] |= intervals[-1]["end"] == r.t[-1] and r.lam[-1] <= 0
    np.testing.assert_array_equal(lost[1:], r.lam[1:] <= 0)  # every lost sample is in one
    assert np.all(r.lam[(r.t > 0.01) & (r.t < 2.0)] > 0)  # in contact before the drop
    report = lift_off_report(r)
    assert report.startswith("lift-off: contact lost") and f"{first['start']:.3f}" in report
    # the rigid bilateral surface under the same command pulls briefly but holds the tool
    rigid = simulate(dataclasses.replace(sc, plant=PlantConfig()))
    assert rigid.complete and contact_intervals(rigid)[0]["start"] == pytest.approx(2.002, abs=0.01)
    assert max(abs(i["max_gap_mm"]) for i in contact_intervals(rigid)) < 1e-6


def test_rigid_surface_reports_pulling_where_lam_des_is_negative():
    force = ForceConfig(base=5.0, rise=0.0, amplitude=15.0, final=5.0)  # below 0 for 2.2-3.8 s
    r = simulate(Scenario(duration=5.0, force=force))
    (interval,) = contact_intervals(r)
    negative = r.t[r.lam_des < 0]
    assert interval["start"] == pytest.approx(negative[0], abs=0.005)
    assert interval["end"] == pytest.approx(negative[-1], abs=0.005)
    assert abs(interval["max_gap_mm"]) < 1e-6  # bilateral: the tool stays on the line
    assert "rigid surface pulled" in lift_off_report(r)


def test_contact_intervals_edges(paper_run):
    """Intervals at the start (t = 0 is skipped), in the middle and running to the end."""
    lam = np.full(len(paper_run.t), 10.0)
    lam[0] = 0.0  # the compliant contact starts unloaded: not a lift-off
    lam[100:150] = 0.0
    lam[300] = -1.0
    lam[-20:] = 0.0
    phi = np.zeros(len(paper_run.t))
    phi[120] = 2e-3
    r = dataclasses.replace(paper_run, lam=lam, phi=phi)
    got = [(i["start"], i["end"], i["samples"]) for i in contact_intervals(r)]
    t = paper_run.t
    assert got == [(t[100], t[150], 50), (t[300], t[301], 1), (t[-20], t[-1], 20)]
    assert contact_intervals(r)[0]["max_gap_mm"] == pytest.approx(2.0)
    assert contact_intervals(paper_run) == [] and lift_off_report(paper_run) == ""


def test_sensorless_run_prints_the_lift_off(tmp_path, capsys):
    code = main(["run", "paper-fig2-3", "--out", str(tmp_path / "out"), "--set", "duration=2.5",
                 "--set", "plant.contact.model=compliant", "--set", "force.t_switch=2.0",
                 "--set", "force.final=0.5"])
    out = capsys.readouterr().out
    assert code == 0
    assert "lift-off: contact lost" in out


# --- friction ------------------------------------------------------------------------------


def test_surface_friction_force_on_the_tool(robot, surface, rng):
    """Plant level: the generalised force the surface exerts, mapped back to the tool by
    J^-T, is lam along the normal and -mu lam tanh(v_t / v_s) - b_t v_t along the tangent."""
    mu, b_t, v_s = 0.3, 20.0, 1e-3
    q0 = prepare(Scenario()).references.q_des[0]
    normal, tangent = surface.J_phi_x, np.append(surface.tangent, 0.0)
    for model in ("rigid", "compliant"):
        plant = ConstrainedPlant(robot, surface, options=(
            ("contact", model), ("friction_coefficient", mu), ("viscous_friction", b_t),
            ("friction_velocity", v_s)))
        for _ in range(5):
            J = robot.jacobian(q0)
            # a state on (rigid) / slightly into (compliant) the surface, sliding along it
            v_t = rng.uniform(-0.2, 0.2)
            qd = np.linalg.solve(J, tangent * v_t)
            q = q0 - (np.linalg.solve(J, normal * 1e-4) if model == "compliant" else 0.0)
            tau = (robot.N(q, qd) + rng.normal(0, 1, 3) * [1.0, 0.5, 0.05]
                   - surface.J_phi(robot, q) * 30.0)
            qdd, lam = plant.dynamics(q, qd, tau)
            assert lam > 0
            force = np.linalg.solve(robot.jacobian(q).T, robot.H(q) @ qdd + robot.N(q, qd) - tau)
            v = tangent @ robot.jacobian(q) @ qd
            assert force @ normal == pytest.approx(lam, rel=1e-9)
            assert force @ tangent == pytest.approx(-mu * lam * np.tanh(v / v_s) - b_t * v, rel=1e-9)
            assert force[2] == pytest.approx(0.0, abs=1e-9)  # a force at the tool point: no moment


@pytest.mark.parametrize("model", ["rigid", "compliant"])
def test_surface_friction_does_not_change_lam_hat(model):
    """Derivation. The plant feels tau_ext = J_phi^T lam + J_t^T f_t, with J_phi = n^T J and
    J_t = t^T J (n, t the unit normal and tangent in task space, padded with 0 for phi).
    The GPI's z1 converges to H^-1 tau_ext, so J^-T H z1 -> n lam + t f_t, and eq. (25)
    takes its normal component: lam_hat -> n.(n lam + t f_t) = lam, since n.t = 0. So
    friction changes lam_hat - lam by zero (an estimate of |F| would be off by
    (sqrt(1 + mu^2) - 1) lam ~ 2 N here), while the tangential part of the same z1 carries
    f_t and the joint torques change by about -J_t^T f_t."""
    mu, v_s = 0.3, 0.005
    runs = {}
    for m in (0.0, mu):
        sc = Scenario(duration=4.0, plant=PlantConfig(substeps=2, contact=ContactConfig(
            model=model, friction_coefficient=m, friction_velocity=v_s)))
        runs[m] = (simulate(sc), prepare(sc))
    (r0, _), (r1, prep) = runs[0.0], runs[mu]
    robot, surface = prep.robot, prep.surface
    tangent = np.append(surface.tangent, 0.0)
    J = np.array([robot.jacobian(q) for q in r1.q])
    v_t = np.einsum("i,kij,kj->k", tangent, J, r1.qd)
    f_t = -mu * r1.lam * np.tanh(v_t / v_s)
    sliding = held(np.abs(v_t) > 10 * v_s, 100) & (r1.t > 0.5)  # steadily sliding, 0.1 s on
    assert sliding.sum() > 2000 and np.mean(np.abs(f_t[sliding])) > 10.0  # newtons of friction
    bias0 = np.mean((r0.lam_hat - r0.lam)[sliding])
    bias1 = np.mean((r1.lam_hat - r1.lam)[sliding])
    assert abs(bias1 - bias0) < 0.02  # N: the prediction is 0
    assert np.max(np.abs(r1.lam_hat - r1.lam)[sliding]) < 0.2  # the GPI's own lag, as without
    # the tangential component of the same estimate carries the friction force
    _, z_hat, lam_hat = replay_observer(r1, prep, r1.q)
    np.testing.assert_array_equal(lam_hat, r1.lam_hat)
    H = np.array([robot.H(q) for q in r1.q])
    force_hat = np.linalg.solve(np.transpose(J, (0, 2, 1)),
                                np.einsum("kij,kj->ki", H, z_hat)[..., None])[..., 0]
    assert np.max(np.abs(force_hat[sliding] @ tangent - f_t[sliding])) < 0.2
    # and the controller pays for it: the torques change by about -J_t^T f_t
    predicted = -np.einsum("kij,i->kj", J, tangent) * f_t[:, None]
    change = r1.tau - r0.tau
    assert np.max(np.abs(change - predicted)[sliding]) < 0.15 * np.max(np.abs(predicted[sliding]))


def test_joint_coulomb_friction_biases_lam_hat_by_the_predicted_amount():
    """The observer does not model tau_f = f_c tanh(qd / w_s): its z1 absorbs -H^-1 tau_f,
    so lam_hat - lam -> -J_phi_x J^-T(q) tau_f(qd), pointwise."""
    f_c, w_s = np.array([2.0, 1.0, 0.3]), 0.01
    sc = Scenario(duration=5.0, plant=PlantConfig(substeps=4, joint_coulomb=tuple(f_c),
                                                  joint_friction_speed=w_s))
    r, prep = simulate(sc), prepare(sc)
    normal = prep.surface.J_phi_x
    predicted = np.array([-normal @ np.linalg.solve(prep.robot.jacobian(q).T, f_c * np.tanh(qd / w_s))
                          for q, qd in zip(r.q, r.qd)])
    # where no joint is near zero speed (tau_f steady) for the last 0.1 s (GPI settling)
    steady = held(np.all(np.abs(r.qd) > 5 * w_s, axis=1), 100) & (r.t > 0.5)
    assert steady.sum() > 2000
    assert np.max(np.abs(predicted[steady])) > 10.0  # a large effect: up to ~15 N here
    deviation = (r.lam_hat - r.lam - predicted)[steady]
    assert np.max(np.abs(deviation)) < 0.25  # N; the frictionless GPI error is ~0.12 N


# --- model mismatch ------------------------------------------------------------------------


def test_model_error_zero_is_the_nominal_model():
    prep = prepare(Scenario(duration=0.1, model_error=ModelErrorConfig(relative=0.0, seed=4)))
    np.testing.assert_array_equal(prep.p_believed, CRSA465().p_nominal)


def test_model_error_perturbs_within_bounds_seeded():
    nominal = CRSA465().p_nominal

    def believed(relative, seed):
        sc = Scenario(duration=0.1, observer=ObserverConfig(model="nominal"),
                      model_error=ModelErrorConfig(relative=relative, seed=seed))
        return prepare(sc), sc

    prep, sc = believed(0.05, 1)
    ratio = prep.p_believed / nominal - 1.0
    assert np.all(np.abs(ratio) <= 0.05) and np.max(np.abs(ratio)) > 0.03
    assert len(np.unique(np.round(ratio, 12))) == len(nominal)  # each entry its own draw
    np.testing.assert_array_equal(prep.p_believed, believed(0.05, 1)[0].p_believed)
    assert not np.any(prep.p_believed == believed(0.05, 2)[0].p_believed)
    # the plant keeps the truth; the observer's model and the controller's p_hat(0) are believed
    np.testing.assert_array_equal(prep.p_schedule[0], nominal)
    observer_model = loop_arguments(prep).observer_model.schedule
    np.testing.assert_array_equal(observer_model, np.stack([prep.p_believed] * 2))
    r = simulate(sc)
    np.testing.assert_array_equal(r.p_hat[0], prep.p_believed)


# --- the paper-realistic scenario ----------------------------------------------------------


def test_paper_realistic_runs_with_its_documented_values():
    sc = scenarios.load("paper-realistic")
    fig23 = simulate(scenarios.load("paper-fig2-3"))
    peak = np.max(np.abs(fig23.tau), axis=0)
    limit = np.array(sc.actuation.torque_limit)
    assert np.all(limit > peak) and np.all(limit < 10 * peak)  # above the paper's, not absurdly
    np.testing.assert_allclose(sc.actuation.torque_step, 2 * limit / 2**16, rtol=0.05)  # 16-bit
    assert sc.plant.contact.model == "compliant" and sc.model_error.relative == 0.05
    assert sc.observer.model == "nominal"
    r = simulate(sc)
    assert r.complete
    assert contact_intervals(r) == []  # it never loses contact
