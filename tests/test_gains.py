"""Gains designed from the model and the period (sensorless.gains): the rule's physics on a
URDF arm, scalars wherever lists are allowed, the paper's arm keeping spec §8's gains."""

import dataclasses

import numpy as np
import pytest

from sensorless import gains, scenarios
from sensorless.controllers import ControllerConfig
from sensorless.errors import ConfigError
from sensorless.simulate import prepare

pytest.importorskip("pinocchio")


def _without_gains(scenario):
    return dataclasses.replace(
        scenario, observer=dataclasses.replace(scenario.observer, omega0=None),
        controller=dataclasses.replace(scenario.controller, K_d=None, L=None, Gamma_inv=None))


@pytest.fixture(scope="module")
def panda():
    """panda-table-circle as shipped (designed gains: its file gives none) and prepared."""
    return prepare(scenarios.load("panda-table-circle"))


def test_designed_damping_has_one_rate_in_every_direction_of_H(panda):
    """K_d = kappa H(q_0): the s-dynamics H s' = -K_d s decay at kappa = 0.05 / T in every
    direction (the generalised eigenvalues of (K_d, H)); the per-joint rule K_d = 25 H_jj
    the Panda shipped with gave 1.6 / T in the nearly coaxial joints 1/3 self-motion."""
    sc, robot = panda.scenario, panda.robot
    T = sc.control_period
    H0 = robot.H(panda.references.q_des[0], panda.p_believed)
    K_d = np.asarray(sc.controller.K_d)
    rates = np.linalg.eigvals(np.linalg.solve(H0, K_d)).real
    np.testing.assert_allclose(rates * T, gains.DAMPING_RATE, rtol=1e-9)  # round-off of H's solve
    old = np.linalg.eigvals(np.linalg.solve(H0, np.diag(25.0 * np.diag(H0)))).real
    assert np.max(old) * T > 1.5  # the old rule's fastest direction: near the Euler bound 2
    assert sc.observer.omega0 == pytest.approx(gains.OBSERVER_RATE / T)
    np.testing.assert_allclose(sc.controller.L, gains.POSITION_RATE / T)


def test_designed_adaptation_rate_is_a_share_of_the_damping_rate(panda):
    """Gamma^-1_c = gamma / |Y_c|^2 with gamma such that the largest rate of the adaptation's
    integral action, sqrt(eig(H^-1 Y Gamma^-1 Y^T)) over the path, is ADAPTATION_SHARE x
    kappa; parameters whose column the motion does not excite are not adapted."""
    sc, robot = panda.scenario, panda.robot
    G = np.asarray(sc.controller.Gamma_inv)
    sizes, Ys = gains.column_sizes(robot, panda.references, gains.motion_time(sc))
    M = np.einsum("kic,c,kjc->ij", Ys, G, Ys) / len(Ys)
    H0 = robot.H(panda.references.q_des[0], panda.p_believed)
    rate = np.sqrt(np.max(np.linalg.eigvals(np.linalg.solve(H0, M)).real))
    kappa = gains.DAMPING_RATE / sc.control_period
    assert rate == pytest.approx(gains.ADAPTATION_SHARE * kappa, rel=1e-9)
    assert np.all(G[sizes <= gains.UNEXCITED * sizes.max()] == 0.0)
    excited = sizes > gains.UNEXCITED * sizes.max()
    # equal torque share per parameter: Gamma^-1 |Y_c|^2 is one number for every adapted one
    np.testing.assert_allclose(G[excited] * sizes[excited], (G * sizes)[excited][0], rtol=1e-12)


def test_scalars_stand_for_every_joint_and_parameter(panda):
    sc = dataclasses.replace(panda.scenario, controller=dataclasses.replace(
        panda.scenario.controller, K_d=3.0, L=15.0, Gamma_inv=0.05))
    resolved = prepare(sc).scenario.controller
    assert resolved.K_d == (3.0,) * 7 and resolved.L == (15.0,) * 7
    assert resolved.Gamma_inv == (0.05,) * 77


@pytest.mark.parametrize("value, message", [
    ([[1.0, 2.0], [2.0, 1.0]], "symmetric positive-definite"),  # indefinite
    ([[1.0, 0.5], [0.0, 1.0]], "symmetric positive-definite"),  # not symmetric
    ([[1.0, 0.0]], "square matrix"),
])
def test_a_bad_matrix_is_refused_in_one_line(value, message):
    with pytest.raises(ConfigError, match=message) as err:  # at construction or at build
        ControllerConfig(K_d=value).validate(2, 1)
    assert "\n" not in str(err.value) and str(err.value).startswith("controller.K_d")


def test_scalar_gains_are_accepted_where_lists_were():
    assert ControllerConfig(Gamma_inv=0.5).Gamma_inv == 0.5
    with pytest.raises(ConfigError, match="controller.Gamma_inv"):
        ControllerConfig(Gamma_inv=-1.0)


def test_the_paper_arm_keeps_the_papers_gains():
    """Omitted on the A465 (the paper's scenarios give none): spec §8's K_d, L, Gamma^-1
    and omega0 = 50 rad/s, so that the paper's runs are unchanged."""
    prep = prepare(dataclasses.replace(scenarios.load("paper-fig2-3"), duration=0.1))
    c, o = prep.scenario.controller, prep.scenario.observer
    assert c.K_d == (20.0, 10.0, 2.0) and c.L == (20.0, 20.0, 20.0)
    assert c.Gamma_inv == (0.5,) * 8 + (5.0,) * 4 + (1.0,) * 3 and o.omega0 == 50.0


def test_the_observer_is_slower_where_the_encoders_are_noisy(panda):
    """omega0 T = 0.1 with exact joint angles, 0.05 where [sensing] adds noise or
    quantisation (a faster observer passes more of it into lam_hat); a delay alone adds
    neither. Both rates keep the forward-Euler observer inside the unit circle."""
    from sensorless.observers.gpi import discrete_spectral_radius, gains_from_poles
    from sensorless.sensing import SensingConfig
    robot, T = panda.robot, panda.scenario.control_period
    assert gains.default_omega0(robot, T) * T == pytest.approx(gains.OBSERVER_RATE)
    for noisy in (SensingConfig(noise_std_deg=(0.01,) * 7), SensingConfig(counts_per_rev=(4096,) * 7)):
        assert gains.default_omega0(robot, T, noisy) * T == pytest.approx(gains.NOISY_OBSERVER_RATE)
    assert gains.default_omega0(robot, T, SensingConfig(delay_periods=2)) * T == pytest.approx(
        gains.OBSERVER_RATE)
    noisy = dataclasses.replace(_without_gains(panda.scenario),
                                sensing=SensingConfig(noise_std_deg=(0.01,) * 7))
    assert prepare(noisy).scenario.observer.omega0 * T == pytest.approx(gains.NOISY_OBSERVER_RATE)
    for rate in (gains.OBSERVER_RATE, gains.NOISY_OBSERVER_RATE):
        # order 2: four poles at -rate / T; stable below 1 (measured 0.900 and 0.950)
        assert discrete_spectral_radius(gains_from_poles([-rate / T] * 4), T) < 1.0
