"""The planar n-link arm (robots/planar.py): Pinocchio as the oracle for the dynamics,
kinematics and constrained forward dynamics; physics checks that need no oracle; the A465
as a planar arm; config validation; inverse kinematics along paths; the proposed scenarios.
"""

import math

import numpy as np
import pytest
from numba import njit

from sensorless.errors import ConfigError
from sensorless.robots import crs_a465 as a465
from sensorless.plant import ConstrainedPlant
from sensorless.robots import interface as rb
from sensorless.robots import planar
from sensorless.robots import planar_loop  # noqa: F401  (the planar bundle's kernels)
from sensorless.robots.planar import PlanarArm, PlanarArmConfig
from sensorless.surfaces import InclinedLine
from sensorless.trajectories import PaperForceProfile, QuinticMove, build_references

SIZES = (2, 3, 5, 8)
STATES = 100
# Relative agreement with Pinocchio: both sides are O(n^2) float64 sums of O(1) terms, so
# they agree to ~1e-15 relative; 1e-10 is the assignment's bound, with wide margin.
REL = 1e-10


def random_arm(n, seed):
    rng = np.random.default_rng(seed)
    return PlanarArm(PlanarArmConfig(
        base=rng.uniform(-0.2, 0.4, 2), lengths=rng.uniform(0.1, 0.4, n),
        masses=rng.uniform(0.5, 5.0, n), com=rng.uniform(-0.1, 0.2, (n, 2)),
        inertias=rng.uniform(0.01, 0.3, n), friction=rng.uniform(0.0, 2.0, n),
        q_min_deg=[-175.0] * n, q_max_deg=[175.0] * n))


def random_states(n, seed, count=STATES):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-math.pi, math.pi, n), rng.normal(0, 2, n), rng.normal(0, 2, n),
             rng.normal(0, 2, n)) for _ in range(count)]


def close(ours, ref, rel=REL):
    """Max-norm relative agreement (the reference's scale, at least 1e-3 of the unit)."""
    ours, ref = np.asarray(ours), np.asarray(ref)
    return np.max(np.abs(ours - ref)) <= rel * max(np.max(np.abs(ref)), 1e-3)


# --- Pinocchio as the oracle --------------------------------------------------------------

@pytest.fixture(scope="module")
def pin():
    return pytest.importorskip(
        "pinocchio", reason="Pinocchio (pip package 'pin', in the test extra) is the oracle")


def pinocchio_arm(pin, arm):
    """The same arm as a pin.Model: RZ joints, link frames along x, gravity -y, tool frame."""
    cfg = arm.config
    model = pin.Model()
    model.gravity.linear = np.array([0.0, -cfg.g0, 0.0])
    parent = 0
    placement = pin.SE3(np.eye(3), np.array([cfg.base[0], cfg.base[1], 0.0]))
    for i in range(arm.n):
        joint = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}")
        cx, cy = cfg.com[i]
        izz = cfg.inertias[i]
        model.appendBodyToJoint(
            joint, pin.Inertia(cfg.masses[i], np.array([cx, cy, 0.0]), np.diag([izz, izz, izz])),
            pin.SE3.Identity())
        parent = joint
        placement = pin.SE3(np.eye(3), np.array([cfg.lengths[i], 0.0, 0.0]))
    tool = model.addFrame(pin.Frame("tool", parent, placement, pin.FrameType.OP_FRAME))
    return model, model.createData(), tool


@pytest.mark.parametrize("n", SIZES)
def test_inertia_gravity_and_nonlinear_forces_match_pinocchio(pin, n):
    arm = random_arm(n, n)
    model, data, _ = pinocchio_arm(pin, arm)
    D = arm.D()
    for q, qd, _, a in random_states(n, 100 + n):
        H_pin = pin.crba(model, data, q)
        H_pin = np.triu(H_pin) + np.triu(H_pin, 1).T
        assert close(arm.H(q), H_pin)
        assert close(arm.g(q), pin.computeGeneralizedGravity(model, data, q))
        assert close(arm.N(q, qd), pin.rnea(model, data, q, qd, np.zeros(n)) + D @ qd)
        assert close(arm.H(q) @ a + arm.N(q, qd), pin.rnea(model, data, q, qd, a) + D @ qd)


def pin_coriolis_product(pin, model, data, q, qd, v):
    """C(q, qd) v in Christoffel form by polarisation of Pinocchio's c(w) = C(q, w) w: the
    Christoffel form is the one C for which C(q, qd) v is symmetric in (qd, v)."""
    zero = np.zeros(len(q))
    c = lambda w: pin.rnea(model, data, q, w, zero) - pin.rnea(model, data, q, zero, zero)  # noqa: E731
    return 0.25 * (c(qd + v) - c(qd - v))


@pytest.mark.parametrize("n", SIZES)
def test_coriolis_is_the_christoffel_form_of_pinocchios_dynamics(pin, n):
    arm = random_arm(n, 10 + n)
    model, data, _ = pinocchio_arm(pin, arm)
    for q, qd, v, _ in random_states(n, 200 + n):
        assert close(arm.C(q, qd) @ v, pin_coriolis_product(pin, model, data, q, qd, v))
        # For a chain of parallel axes Pinocchio's C is this Christoffel matrix too (checked
        # entry by entry; in general its C is only one of the matrices with Hdot - 2C skew).
        assert close(arm.C(q, qd), pin.computeCoriolisMatrix(model, data, q, qd))


@pytest.mark.parametrize("n", SIZES)
def test_regressor_identity_against_pinocchio(pin, n):
    """Y p = H a + C(q, qd) v + D qd + g with Pinocchio's H, g and polarised C; for v = qd,
    Y p = rnea + D qd; and Y's inertial columns are Pinocchio's joint-torque regressor's
    (m, m c_x, m c_y, I_zz about the joint) columns, in Slotine-Li form by polarisation."""
    arm = random_arm(n, 20 + n)
    model, data, _ = pinocchio_arm(pin, arm)
    p, D = arm.p_nominal, arm.D()
    zero = np.zeros(n)
    columns = np.array([[10 * i, 10 * i + 1, 10 * i + 2, 10 * i + 9] for i in range(n)]).ravel()

    def pin_Y(q, w, a):
        return pin.computeJointTorqueRegressor(model, data, q, w, a)[:, columns].copy()

    for q, qd, v, a in random_states(n, 300 + n):
        H_pin = pin.crba(model, data, q)
        H_pin = np.triu(H_pin) + np.triu(H_pin, 1).T
        expected = (H_pin @ a + pin_coriolis_product(pin, model, data, q, qd, v) + D @ qd
                    + pin.computeGeneralizedGravity(model, data, q))
        Y = arm.Y(q, qd, v, a)
        assert close(Y @ p, expected)
        assert close(arm.Y(q, qd, qd, a) @ p, pin.rnea(model, data, q, qd, a) + D @ qd)
        assert close(arm.Y(q, qd, qd, a)[:, :4 * n], pin_Y(q, qd, a))
        slotine_li = pin_Y(q, zero, a) + 0.25 * (pin_Y(q, qd + v, zero) - pin_Y(q, qd - v, zero))
        assert close(Y[:, :4 * n], slotine_li)
        assert np.array_equal(Y[:, 4 * n:], np.diag(qd))  # D qd on the joint velocity


@njit(cache=True)
def _regressor_products(robot, q, qd, v, a, p, s, Y, tau, grad):
    rb.regressor_products(robot, rb.at(robot, q), q, qd, v, a, p, s, Y, tau, grad)


@pytest.mark.parametrize("n", SIZES)
def test_regressor_products_are_the_explicit_regressors_products(pin, n):
    """The adaptive law's Y p (eq. 31) and Y^T s (eq. 32) as the loop computes them on the
    planar bundle (O(n), without forming Y) equal the products of the explicit regressor
    (which matches Pinocchio above) and, for v = qd, Pinocchio's rnea + D qd. The same sums
    in another association (world-frame prefix and suffix sums in place of the pair terms):
    measured <= 1.4e-15 of the products' scale; 1e-12 leaves a wide margin for round-off
    and still catches any wrong term (O(1e-2) or more of the scale)."""
    arm = random_arm(n, 40 + n)
    model, data, _ = pinocchio_arm(pin, arm)
    n_p = arm.n_params
    robot = arm.bundle()
    rng = np.random.default_rng(500 + n)
    for q, qd, v, a in random_states(n, 500 + n, 50):
        p = np.append(arm.p_nominal * rng.uniform(0.5, 1.5, n_p), 7.0)  # the law's dF after p
        s = rng.normal(0.0, 1.0, n)
        tau0 = rng.normal(0.0, 1.0, n)
        tau, grad = tau0.copy(), np.empty(n_p)
        _regressor_products(robot, q, qd, v, a, p, s, np.empty((n, n_p)), tau, grad)
        Y = arm.Y(q, qd, v, a)
        assert close(tau - tau0, Y @ p[:n_p], 1e-12)
        assert close(grad, Y.T @ s, 1e-12)
        tau = np.zeros(n)
        _regressor_products(robot, q, qd, qd, a, arm.p_nominal, s, np.empty((n, n_p)), tau, grad)
        assert close(tau, pin.rnea(model, data, q, qd, a) + arm.D() @ qd)


@pytest.mark.parametrize("n", SIZES)
def test_inertia_times_a_vector_is_pinocchios_inertia_times_it(pin, n):
    """H z in O(n) without forming H (eq. 25 on the planar bundle) against Pinocchio's crba
    times z: measured <= 2e-15 of the scale, bound 1e-12 (round-off of another association;
    a wrong term is O(1e-2) or more)."""
    arm = random_arm(n, 45 + n)
    model, data, _ = pinocchio_arm(pin, arm)
    for q, _, z, _ in random_states(n, 550 + n, 50):
        out = np.zeros(n)
        planar.inertia_times_at(arm.constants, planar.link_trig(q), q, arm.p_nominal, z, out)
        H_pin = pin.crba(model, data, q)
        assert close(out, (np.triu(H_pin) + np.triu(H_pin, 1).T) @ z, 1e-12)


@pytest.mark.parametrize("n", SIZES)
def test_tool_pose_jacobian_and_jdot_qd_match_pinocchio(pin, n):
    arm = random_arm(n, 30 + n)
    model, data, tool = pinocchio_arm(pin, arm)
    frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    rows = [0, 1, 5]  # x, y linear; z angular
    for q, qd, _, _ in random_states(n, 400 + n):
        pin.forwardKinematics(model, data, q, qd, np.zeros(n))
        pin.updateFramePlacements(model, data)
        pose = data.oMf[tool]
        x, y, phi = arm.fk(q)
        assert close([x, y], pose.translation[:2])
        angle = math.atan2(pose.rotation[1, 0], pose.rotation[0, 0])
        assert abs(math.remainder(phi - angle, 2 * math.pi)) <= 1e-12  # rad, rounding of sums
        J_pin = pin.computeFrameJacobian(model, data, q, tool, frame)[rows]
        assert close(arm.jacobian(q), J_pin)
        acc = pin.getFrameClassicalAcceleration(model, data, tool, frame)
        assert close(arm.jacobian_dot_qd(q, qd), [acc.linear[0], acc.linear[1], acc.angular[2]])
        assert close(arm.jacobian_dot(q, qd) @ qd, arm.jacobian_dot_qd(q, qd))


@pytest.mark.parametrize("n", SIZES)
def test_constrained_forward_dynamics_on_a_line_matches_pinocchio(pin, n):
    """One point constraint normal to a line, J_phi = n^T J_xy: Pinocchio's KKT solve
    (forwardDynamics) against the range-space (Schur complement) solve of spec §6 with our
    H, N, J, Jdot qd, and against our full KKT matrix solved directly."""
    arm = random_arm(n, 40 + n)
    model, data, tool = pinocchio_arm(pin, arm)
    normal = np.array([-math.sin(1.2), math.cos(1.2)])
    D = arm.D()
    rng = np.random.default_rng(500 + n)
    for q, qd, _, _ in random_states(n, 500 + n):
        tau = rng.normal(0, 10, n)
        J_phi = normal @ arm.jacobian(q)[:2]
        gamma = normal @ arm.jacobian_dot_qd(q, qd)[:2]
        H, N = arm.H(q), arm.N(q, qd)
        # range space: lam = -(J_phi H^-1 (tau - N) + gamma) / (J_phi H^-1 J_phi^T)
        Hinv_J = np.linalg.solve(H, J_phi)
        lam = -(J_phi @ np.linalg.solve(H, tau - N) + gamma) / (J_phi @ Hinv_J)
        qdd = np.linalg.solve(H, tau - N + J_phi * lam)
        kkt = np.block([[H, -J_phi[:, None]], [J_phi[None, :], np.zeros((1, 1))]])
        qdd_kkt, lam_kkt = np.split(np.linalg.solve(kkt, np.r_[tau - N, -gamma]), [n])
        # Pinocchio: its own frame Jacobian and classical acceleration for J_phi and gamma
        pin.forwardKinematics(model, data, q, qd, np.zeros(n))
        J_pin = normal @ pin.computeFrameJacobian(model, data, q, tool,
                                                  pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:2]
        acc = pin.getFrameClassicalAcceleration(model, data, tool,
                                                pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        gamma_pin = normal @ acc.linear[:2]
        qdd_pin = pin.forwardDynamics(model, data, q, qd, tau - D @ qd, J_pin[None, :],
                                      np.array([gamma_pin]))
        lam_pin = data.lambda_c[0]
        for ours, ours_lam in ((qdd, lam), (qdd_kkt, lam_kkt[0])):
            assert close(ours, qdd_pin)
            assert close([ours_lam], [lam_pin])
        assert abs(J_phi @ qdd + gamma) <= 1e-10 * (1 + np.abs(qdd).max())  # on the line


@njit(cache=True)
def _loop_kernels(robot, surface, q, qd, tau, p, z, work, H, N, x, J, jdqd, H2, N2, f):
    """What the compiled loop runs on the planar bundle, whose n is a compile-time
    constant (planar_loop): the plant's contact terms, the GPI observer's H^-1 (tau - N)
    and eq. (25); returns lam_hat of eq. (25)."""
    kin = rb.at(robot, q)
    rb.contact_terms(robot, kin, q, qd, p, x, H, N, J, jdqd)
    rb.inertia_and_forces(robot, kin, q, qd, p, H2, N2)
    rb.free_acceleration(robot, kin, q, qd, tau, p, work, f)
    return rb.force_from_disturbance(robot, surface, kin, q, p, z, work)


@pytest.mark.parametrize("n", SIZES)
def test_the_loops_constant_n_kernels_match_pinocchio_and_the_array_kernels(pin, n):
    """The kernels as the compiled loop runs them (n a constant of the bundle's type, loops
    unrolled, H and N in one pass) against Pinocchio (crba, rnea, aba, forwardDynamics with
    the line constraint) and, bit for bit, against the kernels that take n from q.shape
    (the same operations in the same order)."""
    arm = random_arm(n, 60 + n)
    model, data, tool = pinocchio_arm(pin, arm)
    surface = InclinedLine(angle_deg=68.0, offset=0.35)
    plant = ConstrainedPlant(arm, surface, baumgarte=0.0)  # no stabilisation: gamma = Jdot_phi qd
    robot, line, p = arm.bundle(), surface.bundle(), arm.p_nominal
    normal = surface.J_phi_x[:2]
    D = arm.D()
    work = np.zeros(rb.work_size(n))
    rng = np.random.default_rng(700 + n)
    for q, qd, z, _ in random_states(n, 700 + n, 30):
        tau = rng.normal(0, 10, n)
        H, N, H2, N2, f = (np.zeros((n, n)), np.zeros(n), np.zeros((n, n)), np.zeros(n),
                           np.zeros(n))
        x, J, jdqd = np.zeros(3), np.zeros((3, n)), np.zeros(3)
        lam_hat = _loop_kernels(robot, line, q, qd, tau, p, z, work, H, N, x, J, jdqd, H2,
                                N2, f)
        for ours, array_kernel in ((H, arm.H(q)), (H2, arm.H(q)), (N, arm.N(q, qd)),
                                   (N2, arm.N(q, qd)), (x, arm.fk(q)), (J, arm.jacobian(q)),
                                   (jdqd, arm.jacobian_dot_qd(q, qd))):
            assert np.array_equal(ours, array_kernel)
        assert close(H, pin.crba(model, data, q))
        assert close(N, pin.rnea(model, data, q, qd, np.zeros(n)) + D @ qd)
        assert close(f, pin.aba(model, data, q, qd, tau - D @ qd))
        # eq. (25): u = (J J^T)^-1 J H z over the controlled task rows, lam = n . u
        rows = 3 if n >= 3 else 2
        Jm = J[:rows]
        u = np.linalg.solve(Jm @ Jm.T, Jm @ (H @ z))
        assert close([lam_hat], [normal @ u[:2]])
        # the plant's constrained dynamics (Schur complement on one Cholesky factor)
        qdd, lam = plant.dynamics(q, qd, tau)
        pin.forwardKinematics(model, data, q, qd, np.zeros(n))
        J_pin = normal @ pin.computeFrameJacobian(model, data, q, tool,
                                                  pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:2]
        gamma = normal @ pin.getFrameClassicalAcceleration(
            model, data, tool, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).linear[:2]
        qdd_pin = pin.forwardDynamics(model, data, q, qd, tau - D @ qd, J_pin[None, :],
                                      np.array([gamma]))
        assert close(qdd, qdd_pin)
        assert close([lam], [data.lambda_c[0]])


# --- physics without an oracle ------------------------------------------------------------

@pytest.mark.parametrize("n", range(2, 9))
def test_inertia_is_symmetric_positive_definite(n):
    arm = random_arm(n, 50 + n)
    for q, _, _, _ in random_states(n, 600 + n, 30):
        H = arm.H(q)
        assert np.array_equal(H, H.T)
        assert np.linalg.eigvalsh(H).min() > 0


@pytest.mark.parametrize("n", SIZES)
def test_hdot_minus_2c_is_skew(n):
    arm = random_arm(n, 60 + n)
    h = 1e-6  # central differences: error ~h^2 |H'''| ~ 1e-12, rounding ~1e-16 / h = 1e-10
    for q, qd, _, _ in random_states(n, 700 + n, 30):
        Hdot = (arm.H(q + h * qd) - arm.H(q - h * qd)) / (2 * h)
        S = Hdot - 2 * arm.C(q, qd)
        assert np.max(np.abs(S + S.T)) <= 1e-7 * max(1.0, np.max(np.abs(Hdot)))
        assert np.max(np.abs(S)) > 1e-3  # not trivially zero: the test can fail


def potential_energy(arm, q):
    """U(q) = g0 sum m_i y_com,i from the link frames (independent of the kernels)."""
    cfg = arm.config
    U, origin, theta = 0.0, np.array(cfg.base, float), 0.0
    for i in range(arm.n):
        theta += q[i]
        R = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
        U += cfg.g0 * cfg.masses[i] * (origin + R @ np.array(cfg.com[i]))[1]
        origin = origin + R @ np.array([cfg.lengths[i], 0.0])
    return U


def kinetic_energy(arm, q, qd):
    """T = sum 1/2 m |v_com|^2 + 1/2 I_com omega^2, velocities from the link frames."""
    cfg = arm.config
    T, origin, theta, joints = 0.0, np.array(cfg.base, float), 0.0, []
    omega = np.cumsum(qd)
    for i in range(arm.n):
        joints.append(origin.copy())
        theta += q[i]
        R = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
        com = origin + R @ np.array(cfg.com[i])
        v = sum(qd[k] * np.array([-(com - joints[k])[1], (com - joints[k])[0]])
                for k in range(i + 1))
        T += 0.5 * cfg.masses[i] * v @ v + 0.5 * cfg.inertias[i] * omega[i] ** 2
        origin = origin + R @ np.array([cfg.lengths[i], 0.0])
    return T


@pytest.mark.parametrize("n", SIZES)
def test_gravity_is_the_gradient_of_the_potential_and_h_gives_the_kinetic_energy(n):
    arm = random_arm(n, 70 + n)
    h = 1e-6  # central differences of U ~ 10 J: truncation ~h^2, rounding ~1e-15 * 10 / h
    for q, qd, _, _ in random_states(n, 800 + n, 20):
        grad = [(potential_energy(arm, q + h * e) - potential_energy(arm, q - h * e)) / (2 * h)
                for e in np.eye(n)]
        assert np.max(np.abs(arm.g(q) - grad)) <= 1e-7 * max(1.0, np.max(np.abs(grad)))
        T = kinetic_energy(arm, q, qd)
        assert abs(0.5 * qd @ arm.H(q) @ qd - T) <= 1e-12 * max(1.0, T)


@pytest.mark.parametrize("n", SIZES)
def test_dynamics_are_linear_in_the_parameters(n):
    """Y p = H a + C v + D qd + g for a random p (not the nominal), every kernel given p."""
    arm = random_arm(n, 80 + n)
    rng = np.random.default_rng(900 + n)
    for q, qd, v, a in random_states(n, 900 + n, 20):
        p = rng.normal(size=arm.n_params)
        rhs = arm.H(q, p) @ a + arm.C(q, qd, p) @ v + arm.D(p) @ qd + arm.g(q, p)
        assert close(arm.Y(q, qd, v, a) @ p, rhs, 1e-12)
        assert close(arm.N(q, qd, p), arm.C(q, qd, p) @ qd + arm.D(p) @ qd + arm.g(q, p), 1e-12)


# --- the A465 as a planar arm ---------------------------------------------------------------

def test_the_a465_built_as_a_planar_arm_is_the_closed_form():
    arm, closed = PlanarArm(planar.crs_a465_config()), a465.CRSA465()
    for q, qd, v, a in random_states(3, 1000):
        for ours, ref in ((arm.H(q), closed.H(q)), (arm.C(q, qd), closed.C(q, qd)),
                          (arm.g(q), closed.g(q)), (arm.N(q, qd), closed.N(q, qd)),
                          (arm.Y(q, qd, v, a) @ arm.p_nominal,
                           closed.Y(q, qd, v, a) @ closed.p_nominal),
                          (arm.fk(q), closed.fk(q)), (arm.jacobian(q), closed.jacobian(q)),
                          (arm.jacobian_dot_qd(q, qd), closed.jacobian_dot_qd(q, qd))):
            # entries O(1-30): 1e-12 absolute is ~1e-13 relative, rounding is ~1e-15
            assert np.max(np.abs(np.asarray(ours) - ref)) <= 1e-12
    assert np.allclose(arm.q_min, closed.q_min) and np.allclose(arm.q_max, closed.q_max)


def test_the_a465_path_references_are_the_closed_form_ik():
    arm = PlanarArm(planar.crs_a465_config())
    t = np.arange(10001) * 1e-3
    surface, move = InclinedLine(), QuinticMove()
    x_des, q_des, qd_des, qdd_des = planar.line_references(arm, surface, move, t)
    ref = build_references(a465.CRSA465(), surface, move, PaperForceProfile(), t)
    assert np.max(np.abs(x_des - ref.x_des)) <= 1e-15  # the same path, the same arithmetic
    for ours, theirs in ((q_des, ref.q_des), (qd_des, ref.qd_des), (qdd_des, ref.qdd_des)):
        assert np.max(np.abs(ours - theirs)) <= 1e-12  # two closed forms; rounding ~1e-15


# --- configuration --------------------------------------------------------------------------

def good(**changes):
    table = {"base": [0.0, 0.3], "lengths": [0.3, 0.3], "masses": [2.0, 1.0],
             "com": [[0.1, 0.0], [0.1, 0.01]], "inertias": [0.05, 0.02], "friction": [1.0, 0.5],
             "q_min_deg": [0.0, -120.0], "q_max_deg": [180.0, 120.0]}
    table.update(changes)
    return table


@pytest.mark.parametrize("changes, field", [
    ({"lengths": [0.3]}, "robot.lengths"),
    ({"lengths": [0.1] * 9}, "robot.lengths"),
    ({"lengths": [0.3, -0.1]}, "robot.lengths[1]"),
    ({"lengths": [0.3, float("nan")]}, "robot.lengths[1]"),
    ({"masses": [2.0]}, "robot.masses"),
    ({"masses": [2.0, 0.0]}, "robot.masses[1]"),
    ({"masses": [True, 1.0]}, "robot.masses[0]"),
    ({"masses": ["2", 1.0]}, "robot.masses[0]"),
    ({"inertias": [0.05, 0.0]}, "robot.inertias[1]"),
    ({"friction": [1.0, -0.5]}, "robot.friction[1]"),
    ({"com": [[0.1, 0.0]]}, "robot.com"),
    ({"com": [[0.1, 0.0], [0.1]]}, "robot.com[1]"),
    ({"com": [[0.1, 0.0], [0.1, float("inf")]]}, "robot.com[1][1]"),
    ({"q_max_deg": [180.0, -120.0]}, "robot.q_max_deg[1]"),
    ({"q_min_deg": [0.0, -120.0, 0.0]}, "robot.q_min_deg"),
    ({"base": [0.0]}, "robot.base"),
    ({"g0": -9.81}, "robot.g0"),
    ({"mass": [1.0, 1.0]}, "robot.mass"),
    ({"kind": "crs-a465"}, "robot.kind"),
])
def test_bad_arm_data_is_refused_with_one_line_naming_the_field(changes, field):
    with pytest.raises(ConfigError) as error:
        PlanarArmConfig.from_table(good(**changes))
    assert error.value.field == field
    assert "\n" not in str(error.value) and "allowed" in str(error.value)


def test_numpy_numbers_are_accepted_and_normalised():
    cfg = PlanarArmConfig.from_table(good(masses=np.array([2, 1], dtype=np.int64),
                                          lengths=[np.float32(0.3), 0.3]))
    assert cfg.masses == (2.0, 1.0) and all(type(m) is float for m in cfg.masses)
    assert cfg == PlanarArmConfig.from_table(good(lengths=[float(np.float32(0.3)), 0.3]))


# --- inverse kinematics along paths -----------------------------------------------------------

def circle_path(t, centre, radius, phi):
    """A circular arc with smooth timing s = 0.4 sin(t): x, xd, xdd (K, 3) exactly."""
    s, sd, sdd = 0.4 * np.sin(t), 0.4 * np.cos(t), -0.4 * np.sin(t)
    c, si = np.cos(s), np.sin(s)
    x = np.stack([centre[0] + radius * c, centre[1] + radius * si, np.full_like(t, phi)], -1)
    xd = np.stack([-radius * si * sd, radius * c * sd, np.zeros_like(t)], -1)
    xdd = np.stack([-radius * (c * sd**2 + si * sdd), radius * (-si * sd**2 + c * sdd),
                    np.zeros_like(t)], -1)
    return x, xd, xdd


IK_CASES = [(2, 2), (3, 3), (3, 2), (5, 3), (5, 2), (8, 3)]


def ik_arm(n):
    return PlanarArm(PlanarArmConfig(
        base=(0.0, 0.3), lengths=[0.7 / n] * n, masses=[1.0] * n, com=[(0.05, 0.0)] * n,
        inertias=[0.01] * n, friction=[0.1] * n, q_min_deg=[-170.0] * n, q_max_deg=[170.0] * n))


@pytest.mark.parametrize("n, m", IK_CASES)
def test_ik_follows_the_path_with_consistent_rates(n, m):
    """FK(q_des) = x_des to 1e-9 m; J qd_des = xd_des; and qd_des, qdd_des are the time
    derivatives of q_des, qd_des: central differences converge to them as T^2."""
    arm = ik_arm(n)
    errors = []
    for T in (2e-3, 1e-3):
        t = np.arange(0.0, 2.0 + T / 2, T)
        x, xd, xdd = circle_path(t, (0.25, 0.35), 0.12, math.radians(-30.0))
        q, qd, qdd = planar.path_references(arm, x, xd, xdd, t, task_dims=m)
        pose = np.array([arm.fk(qk) for qk in q])
        assert np.max(np.abs(pose[:, :m] - x[:, :m])) <= 1e-9
        J = np.array([arm.jacobian(qk) for qk in q])[:, :m]
        assert np.max(np.abs(np.einsum("kij,kj->ki", J, qd) - xd[:, :m])) <= 1e-12
        errors.append((np.max(np.abs((q[2:] - q[:-2]) / (2 * T) - qd[1:-1])),
                       np.max(np.abs((qd[2:] - qd[:-2]) / (2 * T) - qdd[1:-1]))))
    for coarse, fine in zip(*errors):
        assert 3.5 < coarse / fine < 4.5  # halving T quarters the error: O(T^2)
    assert errors[1][0] < 1e-5 and errors[1][1] < 1e-4  # and small in absolute terms


@pytest.mark.parametrize("n, m", [(3, 2), (5, 3), (8, 3)])
def test_redundant_ik_is_posture_optimal(n, m):
    """The redundancy is resolved by joint centring: W (q - q_c) is orthogonal to the null
    space of J (first-order optimality), and moving along the self-motion raises the cost."""
    arm = ik_arm(n)
    t = np.linspace(0, 2, 201)
    x, xd, xdd = circle_path(t, (0.25, 0.35), 0.12, math.radians(-30.0))
    q, _, _ = planar.path_references(arm, x, xd, xdd, t, task_dims=m)
    q_c = 0.5 * (arm.q_min + arm.q_max)
    W = np.diag(1.0 / (arm.q_max - arm.q_min) ** 2)
    cost = lambda qq: 0.5 * (qq - q_c) @ W @ (qq - q_c)  # noqa: E731
    for k in range(0, len(t), 20):
        J = arm.jacobian(q[k])[:m]
        Z = np.linalg.svd(J)[2][m:].T  # null-space basis
        assert np.max(np.abs(Z.T @ W @ (q[k] - q_c))) <= 1e-10
        for direction in Z.T:  # a small self-motion, re-projected on the task by Newton steps
            moved = q[k] + 1e-2 * direction
            for _ in range(20):
                e = x[k, :m] - np.array(arm.fk(moved))[:m]
                moved += np.linalg.pinv(arm.jacobian(moved)[:m]) @ e
            assert cost(moved) > cost(q[k])


def test_ik_errors_name_the_sample_pose_and_joint():
    arm = ik_arm(2)
    t = np.linspace(0, 1, 11)
    far = np.stack([np.linspace(0.3, 1.2, 11), np.full(11, 0.3), np.zeros(11)], -1)
    with pytest.raises(ConfigError, match=r"sample 5, t=0.500 s.*reach"):
        planar.path_references(arm, far, 0 * far, 0 * far, t)
    limited = PlanarArm(PlanarArmConfig(
        base=(0.0, 0.3), lengths=[0.35, 0.35], masses=[1.0, 1.0], com=[(0.1, 0.0)] * 2,
        inertias=[0.01] * 2, friction=[0.1] * 2, q_min_deg=[-170.0, -60.0],
        q_max_deg=[170.0, 170.0]))
    near = np.stack([np.linspace(0.6, 0.2, 11), np.full(11, 0.3), np.zeros(11)], -1)
    with pytest.raises(ConfigError, match=r"joint limits: q2=-\d+\.\d+ deg not in \[-60.0"):
        planar.path_references(limited, near, 0 * near, 0 * near, t)
    stretched = np.stack([np.full(11, 0.7 - 1e-7), np.full(11, 0.3), np.zeros(11)], -1)
    with pytest.raises(ConfigError, match=r"sample 0.*singular configuration"):
        planar.path_references(arm, stretched, 0 * far, 0 * far, t)
    redundant = ik_arm(5)
    with pytest.raises(ConfigError, match=r"sample 5, t=0.500 s.*workspace"):
        planar.path_references(redundant, far, 0 * far, 0 * far, t)
    with pytest.raises(ConfigError, match="task_dims"):
        planar.path_references(arm, far, far, far, t, task_dims=3)


def test_interactive_ik_round_trips():
    for n in (2, 3, 5):
        arm = ik_arm(n)
        q = arm.ik(0.3, 0.5, math.radians(20.0))
        m = 2 if n == 2 else 3
        assert np.max(np.abs(np.array(arm.fk(q))[:m] - (0.3, 0.5, math.radians(20.0))[:m])) \
            <= 1e-9
        with pytest.raises(ConfigError, match="reach"):
            arm.ik(2.0, 0.5, 0.0)


# --- the proposed scenarios ---------------------------------------------------------------------

MARGIN_DEG = 5.0  # a path within 5 deg of a limit would leave no room for tracking errors


@pytest.mark.parametrize("name", sorted(planar.SCENARIOS))
def test_proposed_scenario_paths_stay_inside_the_limits_with_a_margin(name):
    scenario = planar.SCENARIOS[name]
    arm = PlanarArm(PlanarArmConfig.from_table(scenario["robot"]))
    traj = scenario["trajectory"]
    surface = InclinedLine(scenario["surface"]["angle_deg"], scenario["surface"]["offset"])
    move = QuinticMove(s_start=traj["s_start"], length=traj["length"],
                       duration=traj["duration"], phi_tool_deg=traj.get("phi_tool_deg", -22.0))
    t = np.arange(10001) * 1e-3
    x_des, q_des, _, _ = planar.line_references(arm, surface, move, t,
                                                task_dims=traj["task_dims"])
    margin = np.degrees(np.minimum(q_des - arm.q_min, arm.q_max - q_des))
    assert margin.min() >= MARGIN_DEG
    on_line = surface.phi(*np.array([arm.fk(q)[:2] for q in q_des[::100]]).T)
    assert np.max(np.abs(on_line)) <= 1e-9  # the tool point is on the surface
    assert np.all(np.linalg.eigvalsh(np.array([arm.H(q) for q in q_des[::500]])) > 0)


@pytest.mark.parametrize("n", SIZES)
def test_plant_terms_is_the_single_kernels_at_once(n):
    arm = random_arm(n, 90 + n)
    kernel = arm.kernels["plant_terms"]
    for q, qd, _, _ in random_states(n, 1100 + n, 10):
        x, H, N, J, a = np.zeros(3), np.zeros((n, n)), np.zeros(n), np.zeros((3, n)), np.zeros(3)
        kernel(arm.constants, q, qd, arm.p_nominal, x, H, N, J, a)
        for fused, single in ((x, arm.fk(q)), (H, arm.H(q)), (N, arm.N(q, qd)),
                              (J, arm.jacobian(q)), (a, arm.jacobian_dot_qd(q, qd))):
            assert np.array_equal(fused, np.asarray(single))  # the same operations, in order
