"""Robots from URDF (robots.urdf): the compiled kernels against Pinocchio, the oracle.

Three arms: the Franka Panda and the UR5 of example-robot-data, and a random 6-joint chain
(mixed and unaligned axes, a prismatic joint, a fixed joint, a joint locked away from 0,
inertias with rotated principal axes) written as a URDF here. Each comparison runs on
STATES random states; "relative" is against the largest entry of Pinocchio's result.
"""

from __future__ import annotations

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from sensorless.errors import ConfigError  # noqa: E402
from sensorless.robots.urdf import UrdfRobotConfig  # noqa: E402

STATES = 100
# float64 recursions of O(n) products of O(1) terms agree to ~1e-15; 1e-10 is the
# issue's bound and leaves room for the different association orders of the algorithms
REL = 1e-10

PANDA = dict(urdf="example-robot-data/panda", tool_frame="panda_hand_tcp",
             tool_offset=(0.0, 0.0, 0.0),
             joints=[f"panda_joint{i}" for i in range(1, 8)],
             locked={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0})
UR5 = dict(urdf="example-robot-data/ur5", tool_frame="tool0", tool_offset=(0.0, 0.0, 0.05))


def _rpy(rng):
    return " ".join(f"{v:.6f}" for v in rng.uniform(-np.pi, np.pi, 3))


def _xyz(rng, scale):
    return " ".join(f"{v:.6f}" for v in rng.uniform(-scale, scale, 3))


def _inertial(rng):
    A = rng.normal(size=(3, 3))
    I = A @ A.T * 0.05 + 0.01 * np.eye(3)  # positive definite, principal axes rotated
    return (f'<inertial><origin xyz="{_xyz(rng, 0.1)}" rpy="{_rpy(rng)}"/>'
            f'<mass value="{rng.uniform(0.5, 3.0):.6f}"/>'
            f'<inertia ixx="{I[0, 0]:.6f}" ixy="{I[0, 1]:.6f}" ixz="{I[0, 2]:.6f}" '
            f'iyy="{I[1, 1]:.6f}" iyz="{I[1, 2]:.6f}" izz="{I[2, 2]:.6f}"/></inertial>')


def random_chain_urdf(path, seed=7, rpy=None):
    """A serial chain: j1 z, j2 unaligned revolute, j3 x, j4 prismatic (unaligned),
    j5 y, 'lockme' revolute (locked at 0.4 rad), j6 unaligned; a fixed joint to the tool
    link. rpy: the joints' origin rotations (strings), else random."""
    rng = np.random.default_rng(seed)
    axes = [("j1", "revolute", "0 0 1"), ("j2", "revolute", "0.3 -0.5 0.8"),
            ("j3", "revolute", "1 0 0"), ("j4", "prismatic", "0.6 0.0 -0.8"),
            ("j5", "revolute", "0 1 0"), ("lockme", "revolute", "0 0 1"),
            ("j6", "revolute", "-0.2 0.9 0.4")]
    parts = ['<?xml version="1.0"?>', '<robot name="chain">', '<link name="base"/>']
    parent = "base"
    for i, (name, kind, axis) in enumerate(axes):
        child = f"link{i + 1}"
        parts.append(f'<link name="{child}">{_inertial(rng)}</link>')
        parts.append(f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
                     f'<child link="{child}"/><origin xyz="{_xyz(rng, 0.3)}" '
                     f'rpy="{_rpy(rng) if rpy is None else rpy[i]}"/>'
                     f'<axis xyz="{axis}"/><limit lower="-1.5" upper="1.5" effort="100" '
                     f'velocity="3"/><dynamics damping="0.{i + 1}"/></joint>')
        parent = child
    parts.append(f'<link name="tool">{_inertial(rng)}</link>')
    parts.append(f'<joint name="flange" type="fixed"><parent link="{parent}"/>'
                 f'<child link="tool"/><origin xyz="{_xyz(rng, 0.1)}" rpy="{_rpy(rng)}"/></joint>')
    parts.append("</robot>")
    path.write_text("\n".join(parts))
    return str(path)


@pytest.fixture(scope="module")
def chain_file(tmp_path_factory):
    return random_chain_urdf(tmp_path_factory.mktemp("urdf") / "chain.urdf")


def chain_config(path):
    return dict(urdf=path, tool_frame="tool", tool_offset=(0.02, -0.01, 0.03),
                joints=["j1", "j2", "j3", "j4", "j5", "j6"], locked={"lockme": 0.4})


@pytest.fixture(scope="module", params=["panda", "ur5", "chain"])
def arm(request, chain_file):
    table = {"panda": PANDA, "ur5": UR5}.get(request.param) or chain_config(chain_file)
    return UrdfRobotConfig(**table).build()


def _states(arm, seed=1):
    rng = np.random.default_rng(seed)
    for _ in range(STATES):
        q = rng.uniform(arm.q_min, arm.q_max)
        yield q, rng.normal(0.0, 1.5, arm.n), rng.normal(0.0, 1.5, arm.n), rng.normal(0.0, 3.0, arm.n)


def _close(ours, theirs, what):
    scale = max(np.abs(theirs).max(), 1e-300)
    err = np.abs(np.asarray(ours) - np.asarray(theirs)).max() / scale
    assert err <= REL, f"{what}: relative error {err:.3e}"


def _tool_model(arm):
    """The reduced model with a frame at the tool POINT (tool_offset in the tool frame),
    so that Pinocchio's frame quantities are those of our tool point."""
    model = arm.pin_model.copy()
    f = model.frames[arm.tool_frame_id]
    offset = pin.SE3(np.eye(3), np.asarray(arm.config.tool_offset))
    fid = model.addFrame(pin.Frame("tool_point", f.parentJoint, f.placement * offset,
                                   pin.FrameType.OP_FRAME))
    return model, fid


def test_kinematics_match_pinocchio(arm):
    """Tool pose, J (LOCAL_WORLD_ALIGNED), dJ/dt and Jdot qd (the classical acceleration at
    qdd = 0) equal Pinocchio's at the tool point."""
    model, fid = _tool_model(arm)
    data = model.createData()
    for q, qd, _, _ in _states(arm):
        qp = arm.pin_q(q)
        pin.forwardKinematics(model, data, qp, qd, np.zeros(model.nv))
        pin.updateFramePlacements(model, data)
        x = arm.tool_pose(q)
        _close(x[:3], data.oMf[fid].translation, "tool point")
        _close(x[3:].reshape(3, 3), data.oMf[fid].rotation, "tool rotation")
        pin.computeJointJacobians(model, data, qp)
        _close(arm.jacobian(q), pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED),
               "J")
        acc = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        _close(arm.jacobian_dot_qd(q, qd), np.concatenate([acc.linear, acc.angular]), "Jdot qd")
        pin.computeJointJacobiansTimeVariation(model, data, qp, qd)
        _close(arm.jacobian_dot(q, qd),
               pin.getFrameJacobianTimeVariation(model, data, fid, pin.LOCAL_WORLD_ALIGNED),
               "dJ/dt")


def test_placements_about_one_axis_match_pinocchio(tmp_path):
    """Joint origins turned about one coordinate axis (or not at all), which the forward
    pass multiplies without their exact zeros (urdf_kernels.PLACE_*): kinematics and
    dynamics still equal Pinocchio's, and every kind of placement is in the chain."""
    from sensorless.robots import urdf_kernels as uk

    rpy = ["0 0 0", "0.7 0 0", "0 -1.1 0", "0 0 2.3", "0 0 0", "0.3 0 0", "0.2 0.4 -0.5"]
    config = chain_config(random_chain_urdf(tmp_path / "axes.urdf", seed=8, rpy=rpy))
    arm = UrdfRobotConfig(**config).build()
    kinds = {arm.constants[uk.C_JOINTS + uk.C_STRIDE * j + uk.J_PLACE] for j in range(arm.n)}
    assert kinds == {uk.PLACE_IDENTITY, uk.PLACE_X, uk.PLACE_Y, uk.PLACE_Z, uk.PLACE_GENERAL}
    test_kinematics_match_pinocchio(arm)
    test_dynamics_match_pinocchio(arm)


def test_dynamics_match_pinocchio(arm):
    """H = crba, N - D qd = rnea(q, qd, 0), g = rnea(q, 0, 0) at p_nominal."""
    model = arm.pin_model
    data = model.createData()
    D = arm.friction(arm.p_nominal)
    zero = np.zeros(arm.n)
    for q, qd, _, _ in _states(arm, seed=2):
        qp = arm.pin_q(q)
        H = pin.crba(model, data, qp)
        H = np.triu(H) + np.triu(H, 1).T
        _close(arm.H(q), H, "H")
        _close(arm.N(q, qd) - D @ qd, pin.rnea(model, data, qp, qd, zero), "N")
        _close(arm.g(q), pin.rnea(model, data, qp, zero, zero), "g")


def test_locked_joint_matches_the_full_model(chain_file):
    """The chain with 'lockme' locked at 0.4 rad has the full model's H and N restricted to
    the actuated joints (the full model holds the locked joint still): an oracle that does
    not go through pin.buildReducedModel."""
    arm = UrdfRobotConfig(**chain_config(chain_file)).build()
    full = pin.buildModelFromUrdf(chain_file)
    data = full.createData()
    act = [full.getJointId(name) - 1 for name in arm.joint_names]
    lock = full.getJointId("lockme") - 1
    rng = np.random.default_rng(3)
    D = arm.friction(arm.p_nominal)
    for q, qd, _, _ in _states(arm, seed=4):
        qf = np.zeros(full.nq)
        qf[act] = q
        qf[lock] = 0.4
        vf = np.zeros(full.nv)
        vf[act] = qd
        H = pin.crba(full, data, qf)
        H = np.triu(H) + np.triu(H, 1).T
        _close(arm.H(q), H[np.ix_(act, act)], "H")
        tau = pin.rnea(full, data, qf, vf, np.zeros(full.nv))
        _close(arm.N(q, qd) - D @ qd, tau[act], "N")
    assert rng is not None


def test_nominal_parameters_come_from_the_urdf(chain_file):
    """p_nominal: each link's mass in p[10 i], the URDF's damping as friction; the chain's
    total mass is kept by the reduction (the locked and fixed links are in their parents)."""
    arm = UrdfRobotConfig(**chain_config(chain_file)).build()
    full = pin.buildModelFromUrdf(chain_file)
    n = arm.n
    masses = arm.p_nominal[0:10 * n:10]
    assert masses.sum() == pytest.approx(sum(I.mass for I in full.inertias), rel=1e-12)
    # damping 0.1 .. 0.7 by joint in file order; 'lockme' (0.6) is not actuated
    assert arm.p_nominal[10 * n:].tolist() == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5, 0.7])
    assert arm.n_params == 11 * n


@pytest.mark.parametrize("change, field, says", [
    ({"tool_frame": "nope"}, "robot.tool_frame", "panda_hand_tcp"),
    ({"joints": ["panda_joint1", "panda_jointX"]}, "robot.joints[1]", "panda_joint7"),
    ({"locked": {"panda_finger_joint1": 0.5, "panda_finger_joint2": 0.0}},
     "robot.locked.panda_finger_joint1", "limits"),
    ({"locked": {"elbow": 0.0}}, "robot.locked.elbow", "panda_finger_joint2"),
    ({"friction": [0.1, 0.2]}, "robot.friction", "7 numbers"),
    ({"friction": [0.1] * 6 + [-1.0]}, "robot.friction[6]", ">= 0"),
    ({"urdf": "example-robot-data/nobody"}, "robot.urdf", "example-robot-data/panda"),
    ({"urdf": "/no/such/file.urdf"}, "robot.urdf", "no such file"),
    ({"tool_offset": [0.0, 0.0]}, "robot.tool_offset", "3 numbers"),
    ({"joints": [f"panda_joint{i}" for i in (2, 1, 3, 4, 5, 6, 7)]}, "robot.joints",
     "chain order"),
])
def test_bad_settings_are_refused_by_field(change, field, says):
    table = {**PANDA, **change}
    with pytest.raises(ConfigError) as err:
        UrdfRobotConfig(**table).build()
    message = str(err.value)
    assert message.startswith(field + ":") and says in message and "\n" not in message


def _rnea_regressor(model, data, qp, qd, qdd):
    return np.asarray(pin.computeJointTorqueRegressor(model, data, qp, qd, qdd))


def test_regressor_matches_pinocchio(arm):
    """Y(q, qd, qd, a) is Pinocchio's joint torque regressor (plus D's columns diag(qd)),
    and the Slotine-Li Y(q, qd, v, a) is its polarisation, computed here from Pinocchio:
    1/4 [Y_pin(q, qd + v, 0) - Y_pin(q, qd - v, 0)] + Y_pin(q, 0, a); Y p_nominal is
    H a + C v + D qd + g by our other kernels."""
    model = arm.pin_model
    data = model.createData()
    n = arm.n
    zero = np.zeros(n)
    for q, qd, v, a in _states(arm, seed=5):
        qp = arm.pin_q(q)
        Y = arm.Y(q, qd, qd, a)
        _close(Y[:, :10 * n], _rnea_regressor(model, data, qp, qd, a), "Y(q, qd, qd, a)")
        assert np.array_equal(Y[:, 10 * n:], np.diag(qd))
        expected = (0.25 * (_rnea_regressor(model, data, qp, qd + v, zero)
                            - _rnea_regressor(model, data, qp, qd - v, zero))
                    + _rnea_regressor(model, data, qp, zero, a))
        Y = arm.Y(q, qd, v, a)
        _close(Y[:, :10 * n], expected, "Y(q, qd, v, a)")
        assert np.array_equal(Y[:, 10 * n:], np.diag(qd))
        p = arm.p_nominal
        _close(Y @ p, arm.H(q) @ a + arm.C(q, qd) @ v + arm.friction(p) @ qd + arm.g(q),
               "Y p")


def test_coriolis_is_christoffel_and_matches_pinocchio(arm):
    """C(q, qd) = Pinocchio's computeCoriolisMatrix; C qd + g = rnea(q, qd, 0); and C v is
    the polarisation 1/4 [rnea(q, qd + v, 0) - rnea(q, qd - v, 0)] (symmetric in qd, v:
    the Christoffel form)."""
    model = arm.pin_model
    data = model.createData()
    zero = np.zeros(arm.n)
    for q, qd, v, _ in _states(arm, seed=6):
        qp = arm.pin_q(q)
        C = arm.C(q, qd)
        _close(C, pin.computeCoriolisMatrix(model, data, qp, qd), "C")
        _close(C @ v, 0.25 * (pin.rnea(model, data, qp, qd + v, zero)
                              - pin.rnea(model, data, qp, qd - v, zero)), "C v")


def test_hdot_minus_2c_is_skew(arm):
    """N = Hdot - 2C is skew-symmetric (eq. 1's passivity property); Hdot by central
    differences of our H along qd (h = 1e-5 s: truncation ~h^2 |H'''| and rounding
    ~1e-16 |H| / h, both below 1e-8 of |Hdot|)."""
    h = 1e-5
    for q, qd, _, _ in list(_states(arm, seed=8))[:20]:
        Hdot = (arm.H(q + h * qd) - arm.H(q - h * qd)) / (2 * h)
        M = Hdot - 2 * arm.C(q, qd)
        scale = np.abs(Hdot).max() + np.abs(arm.C(q, qd)).max()
        assert np.abs(M + M.T).max() <= 1e-8 * scale
        # and C + C^T = Hdot (the same property, read the other way)
        C = arm.C(q, qd)
        assert np.abs(C + C.T - Hdot).max() <= 1e-8 * scale


def test_forward_dynamics_matches_aba(arm):
    """qdd = H^-1 (tau - N) (the generic free_acceleration on our H, N) = Pinocchio's aba
    with the friction torque moved to tau."""
    model = arm.pin_model
    data = model.createData()
    rng = np.random.default_rng(9)
    D = arm.friction(arm.p_nominal)
    for q, qd, _, _ in _states(arm, seed=10):
        tau = rng.normal(0.0, 10.0, arm.n)
        _close(arm.free_acceleration(q, qd, tau),
               pin.aba(model, data, arm.pin_q(q), qd, tau - D @ qd), "qdd")


def test_free_arm_conserves_energy(arm):
    """Without friction and torque, the arm's energy (Pinocchio's kinetic + potential, an
    independent computation) is conserved by RK4 on our dynamics: 0.5 s at h = 0.5 ms from
    a fast state; RK4's error ~h^4 keeps the drift below 1e-7 of the kinetic energy."""
    model = arm.pin_model
    data = model.createData()
    p = arm.p_nominal.copy()
    p[10 * arm.n:] = 0.0
    rng = np.random.default_rng(11)
    q = 0.5 * (arm.q_min + arm.q_max) + rng.uniform(-0.5, 0.5, arm.n)
    qd = rng.normal(0.0, 1.0, arm.n)
    zero = np.zeros(arm.n)

    def energy(q, qd):
        qp = arm.pin_q(q)
        return (pin.computeKineticEnergy(model, data, qp, qd)
                + pin.computePotentialEnergy(model, data, qp))

    E0 = energy(q, qd)
    K0 = pin.computeKineticEnergy(model, data, arm.pin_q(q), qd)
    h = 5e-4
    f = lambda q, qd: arm.free_acceleration(q, qd, zero, p)  # noqa: E731
    for _ in range(1000):
        k1q, k1v = qd, f(q, qd)
        k2q, k2v = qd + 0.5 * h * k1v, f(q + 0.5 * h * k1q, qd + 0.5 * h * k1v)
        k3q, k3v = qd + 0.5 * h * k2v, f(q + 0.5 * h * k2q, qd + 0.5 * h * k2v)
        k4q, k4v = qd + h * k3v, f(q + h * k3q, qd + h * k3v)
        q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        qd = qd + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    assert abs(energy(q, qd) - E0) <= 1e-7 * K0
    assert np.abs(qd).max() > 0.1  # it did move


def test_stale_kin_is_recomputed(arm):
    """A kin computed at one q and passed with another still gives that q's H and J."""
    rng = np.random.default_rng(12)
    q1 = rng.uniform(arm.q_min, arm.q_max)
    q2 = rng.uniform(arm.q_min, arm.q_max)
    H, J = _stale(arm.bundle(), q1, q2, arm.p_nominal, np.empty((arm.n, arm.n)),
                  np.empty((6, arm.n)))
    assert np.array_equal(H, arm.H(q2)) and np.array_equal(J, arm.jacobian(q2))


from numba import njit  # noqa: E402

from sensorless.robots import interface as rb  # noqa: E402


@njit(cache=True)
def _stale(robot, q1, q2, p, H, J):
    kin = rb.at(robot, q1)
    rb.inertia(robot, kin, q2, p, H)
    rb.jacobian(robot, kin, q1, J)  # kin now holds q2: recomputed for q1
    rb.jacobian(robot, kin, q2, J)
    return H, J


def test_inertia_cache_follows_the_parameters(arm):
    """H at one q for p and then for 2 p (the world inertias kin keeps are keyed on p):
    H is linear in the inertial parameters, so the second is exactly twice the first."""
    q = 0.5 * (arm.q_min + arm.q_max) + 0.1
    H1, H2 = _twice(arm.bundle(), q, arm.p_nominal, 2.0 * arm.p_nominal,
                    np.empty((arm.n, arm.n)), np.empty((arm.n, arm.n)))
    assert np.allclose(H2, 2.0 * H1, rtol=1e-14, atol=0.0) and np.abs(H1).max() > 0


def test_contact_terms_and_the_inertia_cache_give_the_kernels_numbers(arm):
    """The fused contact_terms (one pass for the plant's stage) gives exactly the five
    kernels' numbers, whatever kin held before: H kept in kin for (q, p) is reused only for
    that p (here after N for other parameters p2 replaced kin's inertias, and at a second
    q), so every H is the fresh one bit for bit (and that one matches Pinocchio above)."""
    rng = np.random.default_rng(14)
    n = arm.n
    q1, q2 = rng.uniform(arm.q_min, arm.q_max), rng.uniform(arm.q_min, arm.q_max)
    qd = rng.normal(0.0, 1.5, n)
    p1, p2 = arm.p_nominal, arm.p_nominal * rng.uniform(0.8, 1.2, arm.n_params)
    H = np.empty((5, n, n))
    x, N, J, jd = np.empty(12), np.empty(n), np.empty((6, n)), np.empty(6)
    _cache_sequence(arm.bundle(), q1, q2, qd, p1, p2, H, x, N, J, jd)
    for k, (q, p) in enumerate([(q1, p1), (q1, p1), (q1, p1), (q1, p2), (q2, p1)]):
        assert np.array_equal(H[k], arm.H(q, p)), k
    assert np.array_equal(N, arm.N(q2, qd, p1)) and np.array_equal(x, arm.tool_pose(q2))
    assert np.array_equal(J, arm.jacobian(q2)) and np.array_equal(jd, arm.jacobian_dot_qd(q2, qd))
    assert np.abs(jd).max() > 0 and not np.array_equal(H[0], H[3])


@njit(cache=True)
def _cache_sequence(robot, q1, q2, qd, p1, p2, H, x, N, J, jd):
    kin = rb.at(robot, q1)
    rb.inertia(robot, kin, q1, p1, H[0])  # computed, kept in kin
    rb.inertia(robot, kin, q1, p1, H[1])  # kin's
    rb.nonlinear_forces(robot, kin, q1, qd, p2, N)  # kin's inertias now for p2
    rb.inertia(robot, kin, q1, p1, H[2])  # so recomputed for p1
    rb.contact_terms(robot, kin, q1, qd, p2, x, H[3], N, J, jd)
    rb.contact_terms(robot, rb.at(robot, q2), q2, qd, p1, x, H[4], N, J, jd)


def test_contact_terms_leave_the_inertia_cache_as_it_was(arm):
    """contact_terms (the plant's RK4 stages) reads kin's inertias and H but stores none of
    its own: after it ran at (q, p2), kin still serves (q, p1) - the observer's model at the
    sample - and a later request for p2 is computed afresh. Every H bit for bit the fresh
    one: a cache that kept p2's inertias under p1's key (or the reverse) would differ, since
    p2 scales each parameter by its own factor."""
    rng = np.random.default_rng(15)
    n = arm.n
    q = rng.uniform(arm.q_min, arm.q_max)
    qd = rng.normal(0.0, 1.5, n)
    p1, p2 = arm.p_nominal, arm.p_nominal * rng.uniform(0.8, 1.2, arm.n_params)
    H = np.empty((5, n, n))
    x, N, J, jd = np.empty(12), np.empty(n), np.empty((6, n)), np.empty(6)
    _remember_sequence(arm.bundle(), q, qd, p1, p2, H, x, N, J, jd)
    for k, p in enumerate([p1, p2, p1, p1, p2]):
        assert np.array_equal(H[k], arm.H(q, p)), k
    assert np.array_equal(N, arm.N(q, qd, p2))
    assert not np.array_equal(H[0], H[1])


@njit(cache=True)
def _remember_sequence(robot, q, qd, p1, p2, H, x, N, J, jd):
    kin = rb.at(robot, q)
    rb.inertia(robot, kin, q, p1, H[0])  # computed, kept in kin for p1
    rb.contact_terms(robot, kin, q, qd, p2, x, H[1], N, J, jd)  # for p2, not kept
    rb.inertia(robot, kin, q, p1, H[2])  # kin's, still for p1
    rb.contact_terms(robot, kin, q, qd, p1, x, H[3], N, J, jd)  # kin's
    rb.inertia(robot, kin, q, p2, H[4])  # computed afresh for p2
    rb.nonlinear_forces(robot, kin, q, qd, p2, N)


def test_regressor_products_equal_the_explicit_products(arm):
    """regressor_products (the adaptive law's Y p and Y^T s without forming Y) against the
    products of the explicit regressor (which matches Pinocchio above), on random states,
    parameters and s: to 1e-12 of their scale (the same sums in another association; the
    recursions' round-off is ~1e-15 relative)."""
    rng = np.random.default_rng(15)
    n, n_p = arm.n, arm.n_params
    for q, qd, v, a in list(_states(arm, seed=16))[:20]:
        p = np.append(arm.p_nominal * rng.uniform(0.5, 1.5, n_p), 7.0)  # the controller's dF after
        s = rng.normal(0.0, 1.0, n)
        tau0 = rng.normal(0.0, 1.0, n)
        tau, grad = tau0.copy(), np.empty(n_p)
        _products(arm.bundle(), q, qd, v, a, p, s, np.empty((n, n_p)), tau, grad)
        Y = arm.Y(q, qd, v, a)
        for ours, theirs in ((tau - tau0, Y @ p[:n_p]), (grad, Y.T @ s)):
            assert np.abs(ours - theirs).max() <= 1e-12 * np.abs(theirs).max()


@njit(cache=True)
def _products(robot, q, qd, v, a, p, s, Y, tau, grad):
    rb.regressor_products(robot, rb.at(robot, q), q, qd, v, a, p, s, Y, tau, grad)


def test_strided_arrays_give_the_same_results(arm):
    """Kernels on strided inputs (copied to the stack) and strided outputs (written through
    their strides) agree exactly with the contiguous calls."""
    from sensorless.robots import urdf_kernels as uk

    rng = np.random.default_rng(13)
    n = arm.n
    q = rng.uniform(arm.q_min, arm.q_max)
    qd, v, a = (rng.normal(size=n) for _ in range(3))
    wide = np.zeros((3, 2 * n))
    wide[1, ::2] = q
    kin = np.full(uk.SLOT, np.nan)
    big = np.zeros((2 * n, 4 * arm.n_params))
    uk.inertia(arm.constants, kin, wide[1, ::2], arm.p_nominal, big[::2, : 2 * n:2])
    assert np.array_equal(big[::2, : 2 * n:2][:n, :n], arm.H(q))
    Y = big[1:1 + n, ::2][:, :arm.n_params]
    qd2 = np.repeat(qd, 2)[::2]
    uk.regressor(arm.constants, kin, q, qd2, v, a, Y)
    assert np.array_equal(Y, arm.Y(q, qd, v, a))
    J = np.zeros((6, 3 * n))[:, ::3]
    uk.jacobian(arm.constants, kin, wide[1, ::2], J)
    assert np.array_equal(J, arm.jacobian(q))


@njit(cache=True)
def _twice(robot, q, p1, p2, H1, H2):
    kin = rb.at(robot, q)
    rb.inertia(robot, kin, q, p1, H1)
    rb.inertia(robot, kin, q, p2, H2)
    return H1, H2


def test_missing_pinocchio_is_one_line(monkeypatch):
    """Without the `urdf` extra, building the robot says what to install, in one line."""
    import sys

    monkeypatch.setitem(sys.modules, "pinocchio", None)  # `import pinocchio` raises
    with pytest.raises(ConfigError) as err:
        UrdfRobotConfig(**PANDA).build()
    message = str(err.value)
    assert message.startswith("robot.kind:") and "sensorless[urdf]" in message
    assert "\n" not in message


def test_cli_refuses_a_bad_urdf_table_in_one_line(capsys, tmp_path):
    """`sensorless run` on a scenario whose [robot] table names an unknown tool frame:
    exit 2, one line naming the field and listing the frames, nothing written."""
    from sensorless.cli import main

    path = tmp_path / "panda.toml"
    path.write_text('name = "panda-bad"\n\n[robot]\nkind = "urdf"\n'
                    'urdf = "example-robot-data/panda"\ntool_frame = "hand"\n'
                    'locked = { panda_finger_joint1 = 0.0, panda_finger_joint2 = 0.0 }\n')
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 2, captured.err
    assert captured.err.count("\n") == 1 and "Traceback" not in captured.err
    assert captured.err.startswith("sensorless: error: robot.tool_frame: got 'hand'")
    assert "panda_hand_tcp" in captured.err
    assert not out.exists() or not any(out.iterdir())


def test_urdf_by_name_alone_is_refused():
    """`robot = "urdf"` without a table cannot be built: one ConfigError saying to give a
    [robot] table."""
    from sensorless.robots import get_robot

    with pytest.raises(ConfigError) as err:
        get_robot("urdf")
    assert str(err.value).startswith("robot:") and "[robot] table" in str(err.value)


from sensorless.robots.urdf_kernels import cos_sin  # noqa: E402


@njit(cache=True)
def _cos_sin_of(x, c, s):
    for i in range(x.shape[0]):
        c[i], s[i] = cos_sin(x[i])


def test_table_cos_sin_agrees_with_libm():
    """The forward pass's cos and sin (urdf_kernels.cos_sin: angle addition on a table of
    libm's values at k / 32 and Taylor series of the remainder) against numpy's: random
    angles over the table's range (|x| <= 12.56), the grid points and the midpoints between
    them (the largest remainder, 1/64), tiny angles, and angles beyond the table (libm).
    Bound 2^-52 absolute: each table value is within half an ulp of the true cos / sin, the
    Taylor truncation is below 1e-19 and the two-term sum adds at most another half ulp of
    a value <= 1; a rotation's entries need absolute, not relative, accuracy."""
    rng = np.random.default_rng(31)
    grid = np.arange(-402, 403) / 32.0
    x = np.concatenate([rng.uniform(-12.6, 12.6, 100_000), grid, grid[:-1] + 1 / 64,
                        np.nextafter(grid[:-1] + 1 / 64, -np.inf), rng.uniform(-1e-3, 1e-3, 100),
                        [1e-300, 0.0, -0.0, np.pi, -np.pi, 2 * np.pi, 13.0, -40.0, 1e6]])
    c, s = np.empty_like(x), np.empty_like(x)
    _cos_sin_of(x, c, s)
    assert np.max(np.abs(c - np.cos(x))) <= 2.0 ** -52
    assert np.max(np.abs(s - np.sin(x))) <= 2.0 ** -52
    c1, s1 = np.empty(1), np.empty(1)
    _cos_sin_of(np.array([np.nan]), c1, s1)
    assert np.isnan(c1[0]) and np.isnan(s1[0])
