"""Planar arms of n = 2..8 revolute links in a vertical plane: compiled dynamics for any n.

Interface for the loop (see /work/wt/_coord/ROBOT_INTERFACE.md)
-----------------------------------------------------------------
``arm = PlanarArm(PlanarArmConfig.from_table(scenario["robot"]))`` (or
``PlanarArm(PlanarArmConfig(...))``) gives ``arm.n``, ``arm.n_params = 5 n``,
``arm.p_nominal``, ``arm.q_min``, ``arm.q_max`` (rad), ``arm.constants`` and
``arm.kernels`` with the agreed signatures (all @njit(cache=True, error_model="numpy"),
no heap allocation, outputs written into the last argument):

    inertia(constants, q, p, H)             nonlinear_forces(constants, q, qd, p, N)
    coriolis(constants, q, qd, p, C)        regressor(constants, q, qd, v, a, Y)
    gravity(constants, q, p, g)             tool_pose(constants, q, x)
    jacobian(constants, q, J)               jacobian_dot_qd(constants, q, qd, a)
    jacobian_dot(constants, q, qd, Jdot)    (extra; "forward_kinematics" = tool_pose)

``constants`` layout (named offsets below): [0] n, [1] base x, [2] base y, [3] g0,
[4 : 4 + n] link lengths. Parameter vector p (n_params = 5 n), per link i = 0..n-1:

    p[4 i + 0] = m_i                 mass, kg
    p[4 i + 1] = m_i c_x,i           first moment along the link, kg m
    p[4 i + 2] = m_i c_y,i           first moment across the link (+90 deg), kg m
    p[4 i + 3] = I_zz,i about joint i (= I_com + m_i (c_x^2 + c_y^2)), kg m^2
    p[4 n + i] = viscous friction of joint i, N m s/rad  (D = diag(p[4n:5n]))

(not base parameters: m_0 has a zero regressor column; the identity Y p = H a + C v +
D qd + g holds for every p.) References for a path: ``path_references(arm, x_des, xd_des,
xdd_des, t, ...)`` -> (q_des, qd_des, qdd_des), or ``line_references(arm, surface, move, t)``
for the quintic move along a line (the drop-in for ``trajectories.build_references``'s IK;
it returns x_des too; lam_des stays the force profile's). Both raise one ConfigError
naming the sample, time, pose and joint when the path leaves the workspace, the joint
limits or passes near a singularity. Proposed scenarios: ``SCENARIOS`` below and
docs/planar-scenarios.md (the loader does not read a [robot] table yet).

Conventions (spec §2): gravity g0 along -y; q_1 from the +x axis, q_i relative to link
i-1; theta_i = q_1 + ... + q_i is the absolute angle of link i; tool orientation
phi = theta_n; the last link ends at the tool point.

The algorithm (derivation in docs/planar-scenarios.md): in absolute angles theta = S q
(S lower-triangular ones) the Lagrangian of a planar chain has
    M_aa = J_a,   M_ab = l_a (K_b cos(th_b - th_a) - W_b sin(th_b - th_a))   (a < b)
    U = g0 sum_a (K_a sin th_a + W_a cos th_a)
with the lumped parameters (linear in p) K_b = l_b m_(>b) + m_b c_x,b, W_b = m_b c_y,b,
J_b = I_zz,b + l_b^2 m_(>b), m_(>b) the mass beyond link b. Since M depends on angle
differences only, the Christoffel symbols of the first kind reduce to Gamma_kjj =
dM_kj/dth_j: C_th[a, b] = -P_ab w_b, C_th[b, a] = P_ab w_a with P_ab = l_a (K_b sin +
W_b cos). The joint-space model is H = S^T M S, C = S^T C_th S (a constant linear change of
coordinates keeps the Christoffel form), g = S^T g_th: suffix sums, O(n^2) per evaluation.
This is eq. (1) of the paper; the regressor is eq. (30)'s Slotine-Li form.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numba
import numpy as np
from numba import carray, njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from ..errors import ConfigError
from .base import RobotModel

N_MIN, N_MAX = 2, 8
G0 = 9.81  # m/s^2

# Named offsets of `constants`.
C_N, C_BASE_X, C_BASE_Y, C_G0, C_LENGTHS = 0, 1, 2, 3, 4
# Offsets in the per-link block of p.
P_MASS, P_MX, P_MY, P_IZZ, P_PER_LINK = 0, 1, 2, 3, 4

# --- stack scratch ---------------------------------------------------------------------
# The kernels need a few n-vectors (cos, sin of the absolute angles, velocities). They get
# them from a fixed-size block on the stack (an LLVM alloca in the caller's frame), so no
# heap allocation and nothing shared between threads (batch runs use prange).
_SCRATCH = 6 * N_MAX
_COS, _SIN, _W, _V, _A, _Z = (k * N_MAX for k in range(6))

if numba.config.DISABLE_JIT:  # plain Python for debugging: an ordinary array
    def _scratch():
        return np.empty(_SCRATCH)
else:
    @intrinsic
    def _stack_block(typingctx):
        """Pointer to _SCRATCH float64 on the stack of the function that calls this."""
        def codegen(context, builder, signature, args):
            ty = context.get_value_type(types.float64)
            return cgutils.alloca_once(builder, ty,
                                       size=context.get_constant(types.intp, _SCRATCH))
        return types.CPointer(types.float64)(), codegen

    @njit(inline="always")
    def _scratch():
        # inline="always" puts the alloca in the kernel's own frame (it must outlive this).
        return carray(_stack_block(), (_SCRATCH,))


@njit(cache=True, error_model="numpy", inline="always")
def _absolute_trig(q, n, w):
    """cos, sin of theta_i = q_1 + ... + q_i into w[_COS + i], w[_SIN + i]."""
    theta = 0.0
    for i in range(n):
        theta += q[i]
        w[_COS + i] = math.cos(theta)
        w[_SIN + i] = math.sin(theta)


@njit(cache=True, error_model="numpy", inline="always")
def _suffix_rows_cols(M, n):
    """M <- S^T M S in place (S lower-triangular ones): suffix sums along rows, then columns."""
    for a in range(n):
        for k in range(n - 2, -1, -1):
            M[a, k] += M[a, k + 1]
    for k in range(n):
        for j in range(n - 2, -1, -1):
            M[j, k] += M[j + 1, k]


@njit(cache=True, error_model="numpy")
def inertia(constants, q, p, H):
    """Inertia matrix H(q) (n, n) of eq. (1), kg m^2: S^T M(theta) S (module docstring)."""
    n = q.shape[0]
    w = _scratch()
    _absolute_trig(q, n, w)
    beyond = 0.0  # mass of the links after b
    for b in range(n - 1, -1, -1):
        lb = constants[C_LENGTHS + b]
        K = lb * beyond + p[P_PER_LINK * b + P_MX]
        W = p[P_PER_LINK * b + P_MY]
        H[b, b] = p[P_PER_LINK * b + P_IZZ] + lb * lb * beyond
        cb, sb = w[_COS + b], w[_SIN + b]
        for a in range(b):
            ca, sa = w[_COS + a], w[_SIN + a]
            c = cb * ca + sb * sa  # cos(th_b - th_a)
            s = sb * ca - cb * sa
            m_ab = constants[C_LENGTHS + a] * (K * c - W * s)
            H[a, b] = m_ab
            H[b, a] = m_ab
        beyond += p[P_PER_LINK * b + P_MASS]
    _suffix_rows_cols(H, n)
    for j in range(n):  # exactly symmetric
        for k in range(j + 1, n):
            H[k, j] = H[j, k]


@njit(cache=True, error_model="numpy")
def coriolis(constants, q, qd, p, C):
    """Coriolis/centrifugal matrix C(q, qd) (n, n) in Christoffel form (Hdot - 2C skew)."""
    n = q.shape[0]
    w = _scratch()
    _absolute_trig(q, n, w)
    omega = 0.0
    for i in range(n):
        omega += qd[i]
        w[_W + i] = omega
    beyond = 0.0
    for b in range(n - 1, -1, -1):
        K = constants[C_LENGTHS + b] * beyond + p[P_PER_LINK * b + P_MX]
        W = p[P_PER_LINK * b + P_MY]
        C[b, b] = 0.0
        cb, sb = w[_COS + b], w[_SIN + b]
        for a in range(b):
            ca, sa = w[_COS + a], w[_SIN + a]
            c = cb * ca + sb * sa
            s = sb * ca - cb * sa
            P_ab = constants[C_LENGTHS + a] * (K * s + W * c)
            C[a, b] = -P_ab * w[_W + b]
            C[b, a] = P_ab * w[_W + a]
        beyond += p[P_PER_LINK * b + P_MASS]
    _suffix_rows_cols(C, n)


@njit(cache=True, error_model="numpy")
def gravity(constants, q, p, g):
    """Gravity torque g(q) (n,) of eq. (1), N m: S^T dU/dtheta."""
    n = q.shape[0]
    g0 = constants[C_G0]
    theta = 0.0
    for i in range(n):
        theta += q[i]
        g[i] = theta
    beyond = 0.0
    acc = 0.0
    for b in range(n - 1, -1, -1):
        K = constants[C_LENGTHS + b] * beyond + p[P_PER_LINK * b + P_MX]
        W = p[P_PER_LINK * b + P_MY]
        acc += g0 * (K * math.cos(g[b]) - W * math.sin(g[b]))
        g[b] = acc
        beyond += p[P_PER_LINK * b + P_MASS]


@njit(cache=True, error_model="numpy")
def nonlinear_forces(constants, q, qd, p, N):
    """N(q, qd) = C(q, qd) qd + D qd + g(q) (n,), eq. (11), N m."""
    n = q.shape[0]
    g0 = constants[C_G0]
    w = _scratch()
    _absolute_trig(q, n, w)
    omega = 0.0
    for i in range(n):
        omega += qd[i]
        w[_W + i] = omega * omega
        N[i] = 0.0
    beyond = 0.0
    for b in range(n - 1, -1, -1):
        K = constants[C_LENGTHS + b] * beyond + p[P_PER_LINK * b + P_MX]
        W = p[P_PER_LINK * b + P_MY]
        cb, sb = w[_COS + b], w[_SIN + b]
        acc = g0 * (K * cb - W * sb)
        for a in range(b):
            ca, sa = w[_COS + a], w[_SIN + a]
            c = cb * ca + sb * sa
            s = sb * ca - cb * sa
            P_ab = constants[C_LENGTHS + a] * (K * s + W * c)
            acc += P_ab * w[_W + a]
            N[a] -= P_ab * w[_W + b]
        N[b] += acc
        beyond += p[P_PER_LINK * b + P_MASS]
    acc = 0.0
    for i in range(n - 1, -1, -1):
        acc += N[i]
        N[i] = acc + p[P_PER_LINK * n + i] * qd[i]


@njit(cache=True, error_model="numpy")
def regressor(constants, q, qd, v, a, Y):
    """Slotine-Li regressor Y(q, qd, v, a) (n, 5 n), eq. (30):
    Y p = H(q) a + C(q, qd) v + D qd + g(q), columns in the order of p (module docstring).
    """
    n = q.shape[0]
    g0 = constants[C_G0]
    w = _scratch()
    _absolute_trig(q, n, w)
    om = 0.0
    nu = 0.0
    al = 0.0
    for i in range(n):
        om += qd[i]
        nu += v[i]
        al += a[i]
        w[_A + i] = al
        w[_Z + i] = om * nu
    for r in range(n):
        for col in range(5 * n):
            Y[r, col] = 0.0
    for b in range(n):
        ck = P_PER_LINK * b + P_MX
        cw = P_PER_LINK * b + P_MY
        cb, sb = w[_COS + b], w[_SIN + b]
        alpha_b, z_b = w[_A + b], w[_Z + b]
        Y[b, P_PER_LINK * b + P_IZZ] = alpha_b
        kb = g0 * cb
        wb = -g0 * sb
        for r in range(b):
            ca, sa = w[_COS + r], w[_SIN + r]
            c = cb * ca + sb * sa
            s = sb * ca - cb * sa
            lr = constants[C_LENGTHS + r]
            kb += lr * (c * w[_A + r] + s * w[_Z + r])
            wb += lr * (c * w[_Z + r] - s * w[_A + r])
            Y[r, ck] = lr * (c * alpha_b - s * z_b)
            Y[r, cw] = -lr * (s * alpha_b + c * z_b)
        Y[b, ck] = kb
        Y[b, cw] = wb
    # m_i enters K_b and J_b of every link b < i: column m_i = sum_(b<i) l_b col K_b + l_b^2 col J_b
    for i in range(1, n):
        lb = constants[C_LENGTHS + i - 1]
        prev = P_PER_LINK * (i - 1)
        for r in range(n):
            Y[r, P_PER_LINK * i] = (Y[r, prev + P_MASS] + lb * Y[r, prev + P_MX]
                                    + lb * lb * Y[r, prev + P_IZZ])
    for r in range(n - 2, -1, -1):  # S^T: joint torque i is the sum over links >= i
        for col in range(P_PER_LINK * n):
            Y[r, col] += Y[r + 1, col]
    for i in range(n):  # viscous friction on the (estimated) velocity, D qd as in eq. (30)
        Y[i, P_PER_LINK * n + i] = qd[i]


@njit(cache=True, error_model="numpy")
def tool_pose(constants, q, x):
    """Tool pose (x, y, phi) (3,), m, m, rad; phi = q_1 + ... + q_n."""
    n = q.shape[0]
    theta = 0.0
    px = constants[C_BASE_X]
    py = constants[C_BASE_Y]
    for i in range(n):
        theta += q[i]
        li = constants[C_LENGTHS + i]
        px += li * math.cos(theta)
        py += li * math.sin(theta)
    x[0] = px
    x[1] = py
    x[2] = theta


@njit(cache=True, error_model="numpy")
def jacobian(constants, q, J):
    """Task Jacobian J(q) = d(x, y, phi)/dq (3, n)."""
    n = q.shape[0]
    theta = 0.0
    for i in range(n):
        theta += q[i]
        li = constants[C_LENGTHS + i]
        J[0, i] = -li * math.sin(theta)
        J[1, i] = li * math.cos(theta)
        J[2, i] = 1.0
    for k in range(n - 2, -1, -1):
        J[0, k] += J[0, k + 1]
        J[1, k] += J[1, k + 1]


@njit(cache=True, error_model="numpy")
def jacobian_dot(constants, q, qd, Jdot):
    """dJ/dt along qd (3, n); the phi row is zero."""
    n = q.shape[0]
    theta = 0.0
    omega = 0.0
    for i in range(n):
        theta += q[i]
        omega += qd[i]
        li = constants[C_LENGTHS + i]
        Jdot[0, i] = -li * math.cos(theta) * omega
        Jdot[1, i] = -li * math.sin(theta) * omega
        Jdot[2, i] = 0.0
    for k in range(n - 2, -1, -1):
        Jdot[0, k] += Jdot[0, k + 1]
        Jdot[1, k] += Jdot[1, k + 1]


@njit(cache=True, error_model="numpy")
def jacobian_dot_qd(constants, q, qd, out):
    """Velocity-product acceleration Jdot(q, qd) qd (3,) of the tool; out[2] = 0."""
    n = q.shape[0]
    theta = 0.0
    omega = 0.0
    ax = 0.0
    ay = 0.0
    for i in range(n):
        theta += q[i]
        omega += qd[i]
        li = constants[C_LENGTHS + i] * omega * omega
        ax -= li * math.cos(theta)
        ay -= li * math.sin(theta)
    out[0] = ax
    out[1] = ay
    out[2] = 0.0


# --- configuration -----------------------------------------------------------------------

def _number(field, value, *, positive=False, nonnegative=False):
    """value as a finite float (numpy numbers accepted, bools refused) or a ConfigError."""
    what = ("a finite number > 0" if positive else
            "a finite number >= 0" if nonnegative else "a finite number")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ConfigError(field, value, f"allowed: {what}")
    x = float(value)
    if not math.isfinite(x) or (positive and x <= 0) or (nonnegative and x < 0):
        raise ConfigError(field, value, f"allowed: {what}")
    return x


def _numbers(field, values, n, unit, **kind):
    """A list of n numbers (see _number) as a tuple of floats."""
    if isinstance(values, (str, bytes)) or not hasattr(values, "__len__") or len(values) != n:
        shown = values if isinstance(values, (str, bytes, numbers.Number)) else list(values) \
            if hasattr(values, "__iter__") else values
        raise ConfigError(field, shown, f"allowed: a list of {n} numbers ({unit}), one per link")
    return tuple(_number(f"{field}[{i}]", v, **kind) for i, v in enumerate(values))


@dataclass(frozen=True)
class PlanarArmConfig:
    """A planar arm of n = 2..8 revolute links in the vertical plane ([robot] kind "planar").

    base: position of joint 1 (x, y), m; lengths: joint i to joint i+1, the last to the
    tool point, m; masses, kg; com: centre of mass (along, across) in the link frame, m;
    inertias: about the centre of mass, kg m^2; friction: viscous, N m s/rad; joint limits
    in degrees; g0 in m/s^2. Lists are normalised to tuples of floats.
    """

    lengths: tuple
    masses: tuple
    com: tuple
    inertias: tuple
    friction: tuple
    q_min_deg: tuple
    q_max_deg: tuple
    base: tuple = (0.0, 0.0)
    g0: float = G0

    FIELDS = ("base", "lengths", "masses", "com", "inertias", "friction", "q_min_deg",
              "q_max_deg", "g0")

    def __post_init__(self):
        pre = "robot."
        lengths = self.lengths
        if isinstance(lengths, (str, bytes)) or not hasattr(lengths, "__len__") \
                or not N_MIN <= len(lengths) <= N_MAX:
            raise ConfigError(pre + "lengths", lengths if not hasattr(lengths, "__iter__")
                              or isinstance(lengths, str) else list(lengths),
                              f"allowed: a list of {N_MIN} to {N_MAX} link lengths > 0 (m)")
        n = len(lengths)
        set_ = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        set_("lengths", _numbers(pre + "lengths", lengths, n, "m", positive=True))
        set_("masses", _numbers(pre + "masses", self.masses, n, "kg", positive=True))
        set_("inertias", _numbers(pre + "inertias", self.inertias, n, "kg m^2", positive=True))
        set_("friction", _numbers(pre + "friction", self.friction, n, "N m s/rad",
                                  nonnegative=True))
        set_("q_min_deg", _numbers(pre + "q_min_deg", self.q_min_deg, n, "deg"))
        set_("q_max_deg", _numbers(pre + "q_max_deg", self.q_max_deg, n, "deg"))
        com = self.com
        if isinstance(com, (str, bytes)) or not hasattr(com, "__len__") or len(com) != n:
            raise ConfigError(pre + "com", com, f"allowed: {n} pairs [along, across] (m)")
        set_("com", tuple(_numbers(f"{pre}com[{i}]", c, 2, "m") for i, c in enumerate(com)))
        set_("base", _numbers(pre + "base", self.base, 2, "m"))
        set_("g0", _number(pre + "g0", self.g0, nonnegative=True))
        for i, (lo, hi) in enumerate(zip(self.q_min_deg, self.q_max_deg)):
            if not lo < hi:
                raise ConfigError(f"{pre}q_max_deg[{i}]", hi,
                                  f"allowed: a number > q_min_deg[{i}] = {lo}")

    @property
    def n(self) -> int:
        return len(self.lengths)

    @classmethod
    def from_table(cls, table: dict) -> "PlanarArmConfig":
        """From a scenario's [robot] table (kind = "planar"); unknown keys are refused."""
        table = dict(table)
        kind = table.pop("kind", "planar")
        if kind != "planar":
            raise ConfigError("robot.kind", kind, "allowed here: 'planar'")
        for key in table:
            if key not in cls.FIELDS:
                raise ConfigError(f"robot.{key}", table[key],
                                  f"not a setting of robot kind 'planar' (allowed: "
                                  f"{', '.join(cls.FIELDS)})")
        missing = [f for f in cls.FIELDS[1:8] if f not in table]
        if missing:
            raise ConfigError("robot", "kind = 'planar'", f"missing: {', '.join(missing)}")
        return cls(**table)

    def constants(self) -> np.ndarray:
        """The kernels' fixed data: [n, base x, base y, g0, lengths...]."""
        return np.array([self.n, *self.base, self.g0, *self.lengths], float)

    def parameters(self) -> np.ndarray:
        """p (5 n,) from the physical data: per link m, m c_x, m c_y, I_zz about the joint,
        then the viscous friction coefficients (module docstring)."""
        p = np.empty(5 * self.n)
        for i in range(self.n):
            m = self.masses[i]
            cx, cy = self.com[i]
            p[4 * i: 4 * i + 4] = (m, m * cx, m * cy, self.inertias[i] + m * (cx * cx + cy * cy))
        p[4 * self.n:] = self.friction
        return p


class PlanarArm(RobotModel):
    """Interactive wrapper of the planar kernels for one PlanarArmConfig."""

    name = "planar"

    def __init__(self, config: PlanarArmConfig):
        self.config = config
        self.n = config.n
        self.n_params = 5 * config.n
        self.p_nominal = config.parameters()
        self.q_min = np.radians(np.array(config.q_min_deg))
        self.q_max = np.radians(np.array(config.q_max_deg))
        self.constants = config.constants()
        self.link_lengths = config.lengths
        self.g0 = config.g0
        self.kernels = dict(KERNELS)

    def _call(self, kernel, shape, *args):
        out = np.zeros(shape)
        self.kernels[kernel](self.constants,
                             *[np.ascontiguousarray(a, dtype=float) for a in args], out)
        return out

    def friction(self, p):
        """D = diag(p[4n:5n]), N m s/rad."""
        return np.diag(np.asarray(p, float)[4 * self.n:])

    def _inverse_kinematics(self, x, y, phi, elbow):
        """(q, reachable) for poses (arrays broadcast), each solved on its own (see ik)."""
        x, y, phi = np.broadcast_arrays(*(np.asarray(v, float) for v in (x, y, phi)))
        targets = np.stack([x.ravel(), y.ravel(), phi.ravel()], axis=-1)
        q = np.empty((len(targets), self.n))
        ok = np.empty(len(targets), bool)
        for k, target in enumerate(targets):
            try:
                q[k] = path_references(self, target[None], np.zeros((1, 3)),
                                       np.zeros((1, 3)), np.zeros(1), elbow=elbow,
                                       check_limits=False)[0][0]
                ok[k] = True
            except ConfigError:
                q[k], ok[k] = np.nan, False
        return q.reshape(x.shape + (self.n,)), ok.reshape(x.shape)


KERNELS = {
    "inertia": inertia,
    "coriolis": coriolis,
    "gravity": gravity,
    "nonlinear_forces": nonlinear_forces,
    "regressor": regressor,
    "tool_pose": tool_pose,
    "forward_kinematics": tool_pose,
    "jacobian": jacobian,
    "jacobian_dot": jacobian_dot,
    "jacobian_dot_qd": jacobian_dot_qd,
}
