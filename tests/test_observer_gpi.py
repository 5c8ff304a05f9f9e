"""GPI observer (spec §7, eqs. 15-17, 21, 25): design, rejections, the discrete kernel's
linearisation, and open-loop reconstruction of velocity and contact force.

Expectations are computed here from the spec's formulas (binomial gains, prod(s - p_i),
the true dynamics of a trajectory chosen analytically), not from the module under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sensorless import ConfigError, force_recovery
from sensorless.config import ObserverConfig, Scenario
from sensorless.observers.gpi import (
    GPIDesign,
    companion_matrix,
    discrete_spectral_radius,
    gains_from_poles,
    GPIObserver,
    work_size,
)
from sensorless.kernels import observer_advance, observer_estimate
from sensorless.robots.crs_a465 import CRSA465
from sensorless.simulate import prepare

EQ25 = force_recovery.build("eq25", 3)  # the paper's recovery (scratch only)

N_JOINTS = 3
T = 1.0e-3  # control period of the paper, s
DISTINCT_POLES = {
    1: [-30.0, -45.0, -60.0],
    2: [-30.0, -40.0, -50.0, -60.0],
    3: [-20.0, -35.0, -50.0, -65.0, -80.0],
    4: [-20.0, -32.0, -44.0, -56.0, -68.0, -80.0],
}


def charpoly_ratio(A, poles, s_values):
    """det(s I - A) / prod(s - p_i) at the points s (1 where the spectra agree).

    Evaluating the characteristic polynomial is well conditioned even for the repeated
    default poles, where eigenvalues of a defective matrix are only good to eps^(1/m)."""
    m = len(poles)
    return np.array([np.linalg.det(s * np.eye(m) - A) / np.prod(s - np.asarray(poles)) for s in s_values])


# --- design ------------------------------------------------------------------------------


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_companion_matrix_has_the_default_poles(k):
    omega0 = 50.0
    m = k + 2
    design = GPIDesign.from_config(N_JOINTS, order=k, omega0=omega0)
    # independent: (s + w)^m = sum_i comb(m, i) w^(m - i) s^i, so lam_i = comb(m, i) w^(m - i)
    expected = [math.comb(m, i) * omega0 ** (m - i) for i in range(m)]
    for row in design.gains:
        # exact integers up to w^6 ~ 1.6e10; np.poly rounds in the last few bits only
        np.testing.assert_allclose(row, expected, rtol=1e-12)
    A = companion_matrix(design.gains[0])
    s_values = omega0 * np.array([0.3j, 1.0 + 1.0j, -0.5 + 2.0j, 3.0])
    # determinants of an m x m matrix with entries up to w^m: rounding ~1e-12 relative
    np.testing.assert_allclose(charpoly_ratio(A, [-omega0] * m, s_values), 1.0, rtol=1e-9)
    # a defective m-fold eigenvalue is computed to ~ (eps)^(1/m) relative: 2e-3 for m = 6
    np.testing.assert_allclose(np.linalg.eigvals(A), -omega0, atol=0.02 * omega0)


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_companion_matrix_has_explicit_distinct_poles(k):
    poles = DISTINCT_POLES[k]
    design = GPIDesign.from_config(N_JOINTS, order=k, poles=poles)
    eig = np.sort(np.linalg.eigvals(companion_matrix(design.gains[0])).real)
    # simple, well separated eigenvalues: measured agreement ~5e-13 relative
    np.testing.assert_allclose(eig, np.sort(poles), rtol=1e-10)


def test_conjugate_pair_poles():
    poles = [-40.0 + 20.0j, -40.0 - 20.0j, -50.0, -60.0]
    gains = gains_from_poles(poles)
    # independent expansion: (s^2 + 80 s + 2000)(s + 50)(s + 60)
    expected = np.polymul([1, 80, 2000], [1, 110, 3000])[::-1][:-1]  # lam_0 .. lam_3
    np.testing.assert_allclose(gains, expected, rtol=1e-12)  # exact integers, rounding only
    eig = np.linalg.eigvals(companion_matrix(gains))
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(np.array(poles)), rtol=1e-8)


def test_default_gains_of_order_two():
    w = 50.0
    design = GPIDesign.from_config(N_JOINTS, order=2, omega0=w)
    lam0, lam1, lam2, lam3 = design.gains[0]
    # spec §7 closed forms; np.poly of four equal roots is exact up to last-bit rounding
    assert lam3 == pytest.approx(4 * w, rel=1e-14)
    assert lam2 == pytest.approx(6 * w**2, rel=1e-14)
    assert lam1 == pytest.approx(4 * w**3, rel=1e-14)
    assert lam0 == pytest.approx(w**4, rel=1e-14)
    assert design.gains.shape == (N_JOINTS, 4)


def test_parameter_and_state_layouts():
    design = GPIDesign.from_config(N_JOINTS, order=3, poles=DISTINCT_POLES[3])
    params = design.params()
    assert params[0] == 3.0
    for j in range(N_JOINTS):
        for i in range(5):
            assert params[1 + j * 5 + i] == design.gains[j, i]
    q0 = np.array([0.8, -1.8, 0.7])
    state = design.initial_state(q0)
    assert state.shape == (5 * N_JOINTS,)
    np.testing.assert_array_equal(state[:3], q0)
    np.testing.assert_array_equal(state[3:], 0.0)  # x2_hat(0) = 0, z_hat(0) = 0 (spec §5)


@pytest.mark.parametrize("config", [
    ObserverConfig(order=3, poles=tuple(DISTINCT_POLES[3])),  # hashable: the cached design
    ObserverConfig(order=3, poles=list(DISTINCT_POLES[3])),  # a list: designed afresh
])
def test_build_gives_the_design_and_independent_arrays(robot, config):
    """build() caches the design for batch members; each call must still get the design's
    own numbers in arrays of its own (the loop writes the state; params must not alias)."""
    from sensorless.observers.gpi import build

    q0 = np.array([0.8, -1.8, 0.7])
    design = GPIDesign.from_config(N_JOINTS, order=3, poles=DISTINCT_POLES[3], control_period=T)
    first = build(config, robot, T, q0)
    first_params, first_state = first.params, first.state
    np.testing.assert_array_equal(first_params, design.params())
    np.testing.assert_array_equal(first_state, design.initial_state(q0))
    first_params[:] = np.nan
    first_state[:] = np.nan
    second = build(config, robot, T, q0)
    second_params, second_state = second.params, second.state
    np.testing.assert_array_equal(second_params, design.params())
    np.testing.assert_array_equal(second_state, design.initial_state(q0))


def test_a_bad_design_is_refused_on_every_build(robot):
    """A refused design is not cached as if it were valid."""
    from sensorless.observers.gpi import build

    config = ObserverConfig(order=2, omega0=2500.0)  # |1 + T p| >= 1 at T = 1 ms
    for _ in range(2):
        with pytest.raises(ConfigError, match="observer.omega0"):
            build(config, robot, T, np.zeros(3))


def test_explicit_gains_are_used_as_given():
    gains = [240000.0, 50000.0, 3500.0, 100.0]  # (s + 10)(s + 20)(s + 30)(s + 40)
    design = GPIDesign.from_config(N_JOINTS, order=2, gains=gains, control_period=T)
    np.testing.assert_array_equal(design.gains, np.tile(gains, (N_JOINTS, 1)))


# --- rejections --------------------------------------------------------------------------


def test_rejects_non_hurwitz_explicit_gains():
    w = 50.0
    bad = [w**4, 4 * w**3, -6 * w**2, 4 * w]  # a negative coefficient: not Hurwitz
    with pytest.raises(ConfigError, match="observer.gains") as info:
        GPIDesign.from_config(N_JOINTS, order=2, gains=bad)
    assert info.value.field == "observer.gains"


def test_rejects_unstable_explicit_poles():
    with pytest.raises(ConfigError, match="observer.poles"):
        GPIDesign.from_config(N_JOINTS, order=2, poles=[10.0, -50.0, -50.0, -50.0])


def test_rejects_wrong_number_of_gains():
    with pytest.raises(ConfigError, match="observer.gains"):
        GPIDesign.from_config(N_JOINTS, order=2, gains=[1.0, 2.0, 3.0])


@pytest.mark.parametrize("order", [0, 5])
def test_rejects_order_out_of_range(order):
    with pytest.raises(ConfigError, match="observer.order") as info:
        GPIDesign.from_config(N_JOINTS, order=order)
    assert info.value.field == "observer.order"


def test_rejects_poles_too_fast_for_forward_euler():
    # forward Euler maps -w to 1 - w T; w = 3000, T = 1 ms gives |1 - 3| = 2 > 1
    # a 4-fold (defective) eigenvalue is computed to ~eps^(1/4) ~ 1e-4 relative
    assert discrete_spectral_radius(gains_from_poles([-3000.0] * 4), T) == pytest.approx(2.0, rel=1e-3)
    with pytest.raises(ConfigError, match="observer.omega0.*control period"):
        GPIDesign.from_config(N_JOINTS, order=2, omega0=3000.0, control_period=T)
    with pytest.raises(ConfigError, match="observer.poles"):
        GPIDesign.from_config(N_JOINTS, order=2, poles=[-3000.0] * 4, control_period=T)
    # and at the scenario level, before any run
    with pytest.raises(ConfigError, match="observer.omega0.*control period"):
        prepare(Scenario(observer=ObserverConfig(omega0=3000.0)))
    # the same design is fine without a period to check against, and at a 0.1 ms period
    GPIDesign.from_config(N_JOINTS, order=2, omega0=3000.0)
    GPIDesign.from_config(N_JOINTS, order=2, omega0=3000.0, control_period=1e-4)


def test_too_fast_omega0_names_omega0():
    """The error names the field the user set, with the value given (not derived poles)."""
    with pytest.raises(ConfigError) as info:
        GPIDesign.from_config(N_JOINTS, order=2, omega0=3000.0, control_period=T)
    assert info.value.field == "observer.omega0"
    assert info.value.value == 3000.0


# --- the discrete kernel -----------------------------------------------------------------


def advance_jacobian(params, state0, y, tau, p_model, h=1e-2):
    """d state_next / d state of gpi_advance by central differences.

    gpi_advance is affine in x1_hat and the z_hat, and quadratic in x2_hat when the
    model has no friction (C(q, qd) qd is a quadratic form), so central differences are
    exact up to rounding for any step h."""
    m = len(state0)
    jac = np.zeros((m, m))
    for i in range(m):
        e = np.zeros(m)
        e[i] = h
        plus, minus = state0 + e, state0 - e
        for state in (plus, minus):
            observer_advance(GPIObserver(params, state, np.zeros(work_size(3)), EQ25),
                             CRSA465().bundle(), y.copy(), tau.copy(), p_model, T)
        jac[:, i] = (plus - minus) / (2.0 * h)
    return jac


@pytest.fixture(scope="module")
def frictionless(robot):
    p = robot.p_nominal.copy()
    p[12:15] = 0.0  # D = 0: dN/dx2_hat = dC(q, x2_hat) x2_hat / dx2_hat = 0 at x2_hat = 0
    return p


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_discrete_kernel_linearisation_has_poles_one_plus_T_p(k, robot, frictionless, rng):
    poles = np.array(DISTINCT_POLES[k])
    m = k + 2
    design = GPIDesign.from_config(N_JOINTS, order=k, poles=list(poles), control_period=T)
    q = np.radians([50.0, -100.0, 30.0])
    tau = robot.N(q, np.zeros(3), frictionless)  # H^-1 (tau - N(q, 0)) = 0
    state0 = np.zeros(m * N_JOINTS)
    state0[:3] = q + rng.normal(scale=1e-3, size=3)
    state0[6:] = rng.normal(scale=1.0, size=(m - 2) * N_JOINTS)  # x2_hat = 0, any z_hat
    jac = advance_jacobian(design.params(), state0, q, tau, frictionless)
    # joints decouple at x2_hat = 0 without friction: no entry links different joints
    joint_of = np.tile(np.arange(N_JOINTS), m)
    assert np.all(jac[joint_of[:, None] != joint_of[None, :]] == 0.0)
    expected = np.sort(np.repeat(1.0 + T * poles, N_JOINTS))
    eig = np.linalg.eigvals(jac)
    # entries span 1 .. T lam_0 ~ 1e7 and each pole is triple (one per joint); measured
    # agreement <= 4e-10, against a pole spacing of T * 10 = 1e-2
    np.testing.assert_allclose(np.sort(eig.real), expected, atol=1e-8)
    np.testing.assert_allclose(eig.imag, 0.0, atol=1e-8)


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_discrete_kernel_linearisation_with_default_poles(k, robot, frictionless):
    omega0 = 50.0
    m = k + 2
    design = GPIDesign.from_config(N_JOINTS, order=k, omega0=omega0, control_period=T)
    q = np.radians([45.83, -106.73, 38.89])
    state0 = np.zeros(m * N_JOINTS)
    state0[:3] = q
    jac = advance_jacobian(design.params(), state0, q, robot.N(q, np.zeros(3), frictionless),
                           frictionless)
    mu = 1.0 - T * omega0  # forward Euler image of -omega0
    z_values = mu + T * omega0 * np.array([0.5j, 1.0 + 1.0j, -2.0, 3.0 - 0.5j])
    for j in range(N_JOINTS):
        block = jac[np.ix_(range(j, m * N_JOINTS, N_JOINTS), range(j, m * N_JOINTS, N_JOINTS))]
        # well-conditioned characteristic-polynomial check of the m-fold discrete pole;
        # rounding in the FD Jacobian (entries up to 1.6e7) leaves <= 4e-9 relative
        np.testing.assert_allclose(charpoly_ratio(block, [mu] * m, z_values), 1.0, rtol=1e-7)


def test_kernel_uses_model_friction_on_the_estimated_velocity(robot):
    """With friction, x2_hat' contains -H^-1 D x2_hat (eq. 16 uses N(q, x2_hat)), which
    moves the error dynamics away from the designed poles (slowest mode ~ -14 1/s for the
    nominal A465 at omega0 = 50 instead of -50)."""
    k, m = 2, 4
    design = GPIDesign.from_config(N_JOINTS, order=k, omega0=50.0, control_period=T)
    p = robot.p_nominal * np.linspace(0.9, 1.1, 15)  # not the nominal vector: p_model is used
    q = np.radians([50.0, -100.0, 30.0])
    state0 = np.zeros(m * N_JOINTS)
    state0[:3] = q
    jac = advance_jacobian(design.params(), state0, q, robot.g(q, p), p)
    H = robot.H(q, p)
    expected = np.eye(3) - T * np.linalg.solve(H, np.diag(p[12:15]))
    # Coriolis has zero derivative at x2_hat = 0 and the map is quadratic: FD is exact
    np.testing.assert_allclose(jac[3:6, 3:6], expected, rtol=1e-9, atol=1e-12)


def test_estimate_returns_x2_hat_and_eq25_force(robot, surface, rng):
    design = GPIDesign.from_config(N_JOINTS, order=2, omega0=50.0)
    p = robot.p_nominal * rng.uniform(0.8, 1.2, size=15)
    q = np.radians([60.0, -95.0, 20.0])
    lam = 37.5
    state = np.zeros(4 * N_JOINTS)
    state[:3] = q
    state[3:6] = rng.normal(size=3)
    # z1 = H^-1 J_phi^T lam is what an external force lam on the surface produces
    state[6:9] = np.linalg.solve(robot.H(q, p), surface.J_phi(robot, q) * lam)
    state[9:] = rng.normal(size=3)
    qd_hat, z_hat = np.zeros(3), np.zeros(3)
    before = state.copy()
    lam_hat = observer_estimate(GPIObserver(design.params(), state, np.zeros(work_size(3)), EQ25),
                                robot.bundle(), surface.bundle(), q.copy(), p, qd_hat, z_hat)
    np.testing.assert_array_equal(qd_hat, state[3:6])
    np.testing.assert_array_equal(z_hat, state[6:9])
    assert lam_hat == pytest.approx(lam, rel=1e-10)  # 3x3 solves, rounding only
    np.testing.assert_array_equal(state, before)  # estimating does not advance the state


# --- open-loop reconstruction ------------------------------------------------------------

Q_CENTRE = np.radians([50.0, -100.0, 30.0])
AMPLITUDE = np.array([0.10, 0.15, 0.20])  # rad
FREQUENCY = np.array([1.5, 2.0, 2.5])  # rad/s
PHASE = np.array([0.3, 1.1, 2.0])
SETTLE = 1.0  # s; see the note in `reconstruct`
DURATION = 1.5  # s


def joint_trajectory(t):
    """A smooth joint motion with analytic derivatives (q, qd, qdd), inside the limits."""
    arg = FREQUENCY * t + PHASE
    return (Q_CENTRE + AMPLITUDE * np.sin(arg), AMPLITUDE * FREQUENCY * np.cos(arg),
            -AMPLITUDE * FREQUENCY**2 * np.sin(arg))


def reconstruct(robot, surface, k, *, lam_ext=None, z1=None, control_period=T):
    """Drive the observer kernels with samples of `joint_trajectory` and the torque that
    makes it a solution of H qdd + N = tau + J_phi^T lam_ext (or = tau + H z1).

    Returns (t, qd_hat - qd, lam_hat - lam_ext, z1_hat - z1) over t >= SETTLE.
    The window starts late because eq. (16) feeds back N(q, x2_hat): its friction term
    -H^-1 D x2_hat slows the error's slowest mode to about -14 1/s (see
    test_kernel_uses_model_friction_on_the_estimated_velocity), so 1 s is ~14 time constants.
    """
    p = robot.p_nominal
    design = GPIDesign.from_config(N_JOINTS, order=k, omega0=50.0, control_period=control_period)
    params = design.params()
    state = design.initial_state(joint_trajectory(0.0)[0])
    observer = GPIObserver(params, state, np.zeros(work_size(3)), EQ25)
    rb, kernel_surface = robot.bundle(), surface.bundle()
    qd_hat, z_hat = np.zeros(3), np.zeros(3)
    n_steps = int(round(DURATION / control_period)) + 1
    out_t, err_qd, err_lam, err_z1 = [], [], [], []
    for i in range(n_steps):
        t = i * control_period
        q, qd, qdd = joint_trajectory(t)
        H = robot.H(q, p)
        if lam_ext is not None:
            force = lam_ext(t)
            tau = H @ qdd + robot.N(q, qd, p) - surface.J_phi(robot, q) * force
            z1_true = np.linalg.solve(H, surface.J_phi(robot, q) * force)
        else:
            force = 0.0
            z1_true = z1(t)
            tau = H @ qdd + robot.N(q, qd, p) - H @ z1_true
        y = q.copy()
        lam_hat = observer_estimate(observer, rb, kernel_surface, y, p, qd_hat, z_hat)
        if t >= SETTLE - 1e-12:
            out_t.append(t)
            err_qd.append(qd_hat - qd)
            err_lam.append(lam_hat - force)
            err_z1.append(z_hat - z1_true)
        observer_advance(observer, rb, y, tau, p, control_period)
        np.testing.assert_array_equal(y, q)  # the kernels never write their inputs
    return np.array(out_t), np.array(err_qd), np.array(err_lam), np.array(err_z1)


def test_trajectory_stays_well_conditioned(robot):
    t = np.linspace(0.0, DURATION, 200)
    q = np.array([joint_trajectory(ti)[0] for ti in t])
    assert np.all(robot.within_limits(q))
    assert min(abs(np.linalg.det(robot.jacobian(qi))) for qi in q) > 0.05  # m^2, far from singular


@pytest.mark.parametrize("k, z1", [
    (1, lambda t: np.array([5.0, -3.0, 8.0])),
    (2, lambda t: np.array([5.0, -3.0, 8.0]) * (1.0 + 3.0 * t)),
])
def test_representable_disturbance_error_is_discretisation_only(robot, surface, k, z1):
    """A z1 polynomial of degree < k is exactly representable: the continuous observer's
    error -> 0, so what is left is forward Euler's O(T) error (10x smaller at T / 10)."""
    _, qd_coarse, _, z_coarse = reconstruct(robot, surface, k, z1=z1, control_period=1e-3)
    _, qd_fine, _, z_fine = reconstruct(robot, surface, k, z1=z1, control_period=1e-4)
    # measured at T = 1 ms: |qd err| ~7e-4 rad/s, |z1 err| ~0.02 rad/s^2 (z1 ~ 10 rad/s^2)
    assert np.max(abs(qd_coarse)) < 2e-3
    assert np.max(abs(z_coarse)) < 0.06
    # first order in T: measured ratio ~10; > 5 leaves room for the residual transient
    assert np.max(abs(qd_coarse)) / np.max(abs(qd_fine)) > 5.0
    assert np.max(abs(z_coarse)) / np.max(abs(z_fine)) > 5.0


# Measured errors over t in [1, 1.5] s at T = 1 ms for lam_ext = 20 N (z1 = H^-1 J_phi^T lam
# varies along the motion, so it is *not* exactly representable; the error is set by the
# order k, not by T: k = 1: 0.037 N / 0.031 rad/s; k = 2: 5.8e-3 N / 1.9e-3 rad/s;
# k = 3, 4: 1.6e-3 N / 6e-4 rad/s). Bounds are ~2-3x the measured values.
CONSTANT_FORCE_BOUNDS = {1: (0.1, 0.06), 2: (0.02, 5e-3), 3: (5e-3, 2e-3), 4: (5e-3, 2e-3)}


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_reconstructs_velocity_and_constant_contact_force(robot, surface, k):
    _, err_qd, err_lam, _ = reconstruct(robot, surface, k, lam_ext=lambda t: 20.0)
    lam_bound, qd_bound = CONSTANT_FORCE_BOUNDS[k]
    assert np.max(abs(err_lam)) < lam_bound  # N, against a 20 N force
    assert np.max(abs(err_qd)) < qd_bound  # rad/s, against joint speeds up to 0.5 rad/s


RAMP_RATE = 30.0  # N/s


@pytest.mark.parametrize("k", [2, 3, 4])
def test_reconstructs_a_force_ramp_from_order_two(robot, surface, k):
    _, err_qd, err_lam, _ = reconstruct(robot, surface, k,
                                        lam_ext=lambda t: 20.0 + RAMP_RATE * t)
    # measured 0.018 N (k = 2), 2e-3 N (k = 3, 4): the residual comes from z1's variation
    # along the motion (higher derivatives), not from the ramp
    assert np.max(abs(err_lam)) < 0.05
    assert np.max(abs(err_qd)) < 0.015  # rad/s; measured 6.8e-3 (k = 2), 6e-4 (k = 3, 4)


def test_order_one_lags_a_force_ramp(robot, surface):
    """k = 1 models z1 as a constant, so a ramp leaves a steady lag: for the continuous
    observer z1_err -> (lam_1 / lam_0) dz1/dt, i.e. lam_hat - lam -> -3 lam_dot / omega0."""
    _, _, err_lam, _ = reconstruct(robot, surface, 1, lam_ext=lambda t: 20.0 + RAMP_RATE * t)
    predicted = -3.0 * RAMP_RATE / 50.0  # -1.8 N
    assert np.mean(err_lam) < -1.0  # a clear bias: the test of k >= 2 above can fail
    # measured -1.94 N; the simple theory ignores the -H^-1 D x2_hat feedback (~10 %)
    assert np.mean(err_lam) == pytest.approx(predicted, rel=0.2)
