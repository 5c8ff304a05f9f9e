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
    plant_terms(constants, q, qd, p, x, H, N, J, a)   (extra, optional fast path: tool
        pose, H, N, J and Jdot qd with one trigonometry pass, for the plant's RK4 stages)
    regressor_products(constants, q, qd, v, a, p, s, tau, grad)   (extra: tau += Y p and
        grad = Y^T s in O(n) without forming Y, the adaptive law's eqs. 31 and 32)
    inertia_times_at(constants, t, q, p, z, out)   (extra: H z in O(n), for eq. 25)

The kernels take n from q.shape[0] (constants[0] records it; the `_at` forms from the
kin, `LinkTrig.n`, a constant in the compiled loop); each keeps its n-vectors
in a fixed stack block (no heap, thread-safe under prange) and works when passed to
another jitted function as an argument. ``crs_a465_config()`` is the A465 as a planar
arm (same H, C, g as robots/crs_a465.py to 1e-12; its p differs: 15 vs 5 n entries).

``constants`` layout (named offsets below): [0] n, [1] base x, [2] base y, [3] g0,
[4 : 4 + n] link lengths, then the drives the model declares ([4 + n] armature, [5 + n]
Coulomb friction: 1.0 if declared; [6 + n] v_s, rad/s). Parameter vector p (n_params =
5 n, plus n per declared drive effect), per link i = 0..n-1:

    p[4 i + 0] = m_i                 mass, kg
    p[4 i + 1] = m_i c_x,i           first moment along the link, kg m
    p[4 i + 2] = m_i c_y,i           first moment across the link (+90 deg), kg m
    p[4 i + 3] = I_zz,i about joint i (= I_com + m_i (c_x^2 + c_y^2)), kg m^2
    p[4 n + i] = viscous friction of joint i, N m s/rad  (D = diag(p[4n:5n]))
    then, where declared: the armatures a_i (H + diag(a), kg m^2) and the Coulomb
    frictions f_i (the torque f_i tanh(qd_i / v_s), N m), one regressor column each
    (robots.urdf "drives" for the rule and the smoothing)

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
from collections import namedtuple
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from ..errors import ConfigError
from ..kinds import inline_into_callers
from .base import RobotModel

N_MIN, N_MAX = 2, 8
G0 = 9.81  # m/s^2

# Named offsets of `constants`.
C_N, C_BASE_X, C_BASE_Y, C_G0, C_LENGTHS = 0, 1, 2, 3, 4
# Offsets in the per-link block of p.
P_MASS, P_MX, P_MY, P_IZZ, P_PER_LINK = 0, 1, 2, 3, 4
# After the lengths: the declared drives (flags 1.0 = declared) and v_s.
D_ARMATURE, D_COULOMB, D_SPEED = 0, 1, 2


@njit(cache=True, error_model="numpy", inline="always")
def drive_layout(constants, n):
    """(offset of the armatures in p or -1, of the Coulomb frictions or -1, v_s)."""
    d = C_LENGTHS + n
    o = 5 * n
    arm = -1
    if constants[d + D_ARMATURE] != 0.0:
        arm = o
        o += n
    coulomb = -1
    if constants[d + D_COULOMB] != 0.0:
        coulomb = o
    return arm, coulomb, constants[d + D_SPEED]


@njit(cache=True, error_model="numpy", inline="always")
def _add_armature(constants, n, p, H):
    arm, _, _ = drive_layout(constants, n)
    if arm >= 0:
        for j in range(n):
            H[j, j] += p[arm + j]


@njit(cache=True, error_model="numpy", inline="always")
def _add_coulomb(constants, n, p, qd, N):
    _, coulomb, speed = drive_layout(constants, n)
    if coulomb >= 0:
        for j in range(n):
            N[j] += p[coulomb + j] * math.tanh(qd[j] / speed)

# --- stack scratch ---------------------------------------------------------------------
# The kernels need a few n-vectors (cos, sin of the absolute angles, velocities). They get
# them from a fixed-size block on the stack (an LLVM alloca in the caller's frame), so no
# heap allocation and nothing shared between threads (batch runs use prange). It is used as
# a raw pointer (indexed like an array, no bounds): wrapping it with numba.carray costs
# ~40 ns per kernel call, more than the arithmetic of a 2-link arm.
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
        return _stack_block()


@njit(cache=True, error_model="numpy", inline="always")
def _rotate(c, s, angle):
    """(cos, sin) of theta + angle from (cos, sin) of theta: the trigonometry of the link
    angles from that of the (smaller, so cheaper for libm) relative joint angles."""
    ca, sa = math.cos(angle), math.sin(angle)
    return c * ca - s * sa, s * ca + c * sa


# cos, sin of the absolute link angles theta_1 .. theta_N_MAX, padded with (1, 0) beyond n:
# what every kernel at one configuration shares (`link_trig`, robots.interface.at), as
# values (tuples), so that it is thread-safe and costs no memory to pass.
# n: the number of links, which every `_at` kernel takes from here. The loop's planar bundle
# gives it as a compile-time constant (`planar_loop`: the length of a tuple), so that LLVM
# sees constant trip counts in every joint loop and unrolls them (issue 11, benchmarks/README.md);
# `link_trig(q)` gives q.shape[0].
LinkTrig = namedtuple("LinkTrig", "c s n")


@njit(cache=True, error_model="numpy", inline="always")
def _next_trig(c, s, q, i, n):
    return _rotate(c, s, q[i]) if i < n else (1.0, 0.0)


@njit(cache=True, error_model="numpy")
def link_trig(q):
    """The LinkTrig of q: theta_i's cos and sin by rotating theta_(i-1)'s by q_i (so each
    libm call sees a small relative angle), computed once per configuration."""
    return link_trig_n(q, q.shape[0])


@njit(cache=True, error_model="numpy", inline="always")
def link_trig_n(q, n):
    """`link_trig` of the first n joints of q (n: a constant where the caller has one)."""
    c0, s0 = _next_trig(1.0, 0.0, q, 0, n)
    c1, s1 = _next_trig(c0, s0, q, 1, n)
    c2, s2 = _next_trig(c1, s1, q, 2, n)
    c3, s3 = _next_trig(c2, s2, q, 3, n)
    c4, s4 = _next_trig(c3, s3, q, 4, n)
    c5, s5 = _next_trig(c4, s4, q, 5, n)
    c6, s6 = _next_trig(c5, s5, q, 6, n)
    c7, s7 = _next_trig(c6, s6, q, 7, n)
    return LinkTrig((c0, c1, c2, c3, c4, c5, c6, c7), (s0, s1, s2, s3, s4, s5, s6, s7), n)


@njit(cache=True, error_model="numpy", inline="always")
def _fill_trig(t, w):
    """The LinkTrig t into w[_COS + i], w[_SIN + i] (all N_MAX: a constant trip count)."""
    for i in range(N_MAX):
        w[_COS + i] = t.c[i]
        w[_SIN + i] = t.s[i]


@njit(cache=True, error_model="numpy", inline="always")
def _suffix_rows_cols(M, n):
    """M <- S^T M S in place (S lower-triangular ones): suffix sums along rows, then columns."""
    for a in range(n):
        for k in range(n - 2, -1, -1):
            M[a, k] += M[a, k + 1]
    for k in range(n):
        for j in range(n - 2, -1, -1):
            M[j, k] += M[j + 1, k]


@njit(cache=True, error_model="numpy", inline="always")
def _inertia_from_trig(constants, n, w, p, H):
    """H from the link trigonometry in w (see inertia)."""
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
def inertia(constants, q, p, H):
    """Inertia matrix H(q) (n, n) of eq. (1), kg m^2: S^T M(theta) S (module docstring)."""
    inline_into_callers()
    inertia_at(constants, link_trig(q), q, p, H)


@njit(cache=True, error_model="numpy")
def inertia_at(constants, t, q, p, H):
    """`inertia` given t = link_trig(q) (the kin of robots.interface.at)."""
    inline_into_callers()
    n = t.n
    w = _scratch()
    _fill_trig(t, w)
    _inertia_from_trig(constants, n, w, p, H)
    _add_armature(constants, n, p, H)


@njit(cache=True, error_model="numpy")
def coriolis(constants, q, qd, p, C):
    """Coriolis/centrifugal matrix C(q, qd) (n, n) in Christoffel form (Hdot - 2C skew)."""
    inline_into_callers()
    coriolis_at(constants, link_trig(q), q, qd, p, C)


@njit(cache=True, error_model="numpy")
def coriolis_at(constants, t, q, qd, p, C):
    """`coriolis` given t = link_trig(q) (the kin of robots.interface.at)."""
    inline_into_callers()
    n = t.n
    w = _scratch()
    _fill_trig(t, w)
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
    inline_into_callers()
    gravity_at(constants, link_trig(q), q, p, g)


@njit(cache=True, error_model="numpy")
def gravity_at(constants, t, q, p, g):
    """`gravity` given t = link_trig(q) (the kin of robots.interface.at)."""
    inline_into_callers()
    n = t.n
    g0 = constants[C_G0]
    w = _scratch()
    _fill_trig(t, w)
    beyond = 0.0
    acc = 0.0
    for b in range(n - 1, -1, -1):
        K = constants[C_LENGTHS + b] * beyond + p[P_PER_LINK * b + P_MX]
        W = p[P_PER_LINK * b + P_MY]
        acc += g0 * (K * w[_COS + b] - W * w[_SIN + b])
        g[b] = acc
        beyond += p[P_PER_LINK * b + P_MASS]


@njit(cache=True, error_model="numpy", inline="always")
def _nonlinear_forces_from_trig(constants, n, w, qd, p, N):
    """N from the link trigonometry in w; leaves the squared link rates in w[_W:]."""
    g0 = constants[C_G0]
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
    _add_coulomb(constants, n, p, qd, N)


@njit(cache=True, error_model="numpy")
def nonlinear_forces(constants, q, qd, p, N):
    """N(q, qd) = C(q, qd) qd + D qd + g(q) (n,), eq. (11), N m."""
    inline_into_callers()
    nonlinear_forces_at(constants, link_trig(q), q, qd, p, N)


@njit(cache=True, error_model="numpy")
def nonlinear_forces_at(constants, t, q, qd, p, N):
    """`nonlinear_forces` given t = link_trig(q) (the kin of robots.interface.at)."""
    inline_into_callers()
    n = t.n
    w = _scratch()
    _fill_trig(t, w)
    _nonlinear_forces_from_trig(constants, n, w, qd, p, N)


@njit(cache=True, error_model="numpy")
def regressor(constants, q, qd, v, a, Y):
    """Slotine-Li regressor Y(q, qd, v, a) (n, 5 n), eq. (30):
    Y p = H(q) a + C(q, qd) v + D qd + g(q), columns in the order of p (module docstring).
    """
    inline_into_callers()
    regressor_at(constants, link_trig(q), q, qd, v, a, Y)


@njit(cache=True, error_model="numpy")
def regressor_at(constants, t, q, qd, v, a, Y):
    """`regressor` given t = link_trig(q) (the kin of robots.interface.at)."""
    inline_into_callers()
    n = t.n
    g0 = constants[C_G0]
    w = _scratch()
    _fill_trig(t, w)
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
    arm, coulomb, speed = drive_layout(constants, n)
    if arm >= 0:  # the armature's torque a_j a_j: a diagonal block of a
        for r in range(n):
            for j in range(n):
                Y[r, arm + j] = a[r] if r == j else 0.0
    if coulomb >= 0:  # on the (estimated) velocity, as the viscous friction
        for r in range(n):
            tr = math.tanh(qd[r] / speed)
            for j in range(n):
                Y[r, coulomb + j] = tr if r == j else 0.0


@njit(cache=True, error_model="numpy")
def regressor_products(constants, q, qd, v, a, p, s, tau, grad):
    """tau += Y(q, qd, v, a) p (n,) and grad = Y^T s (5 n,) without forming Y: the two
    products the adaptive law takes of the regressor (eqs. 31, 32), O(n) (see the _at form)."""
    inline_into_callers()
    regressor_products_at(constants, link_trig(q), q, qd, v, a, p, s, tau, grad)


@njit(cache=True, error_model="numpy")
def regressor_products_at(constants, t, q, qd, v, a, p, s, tau, grad):
    """`regressor_products` given t = link_trig(q) (the kin of robots.interface.at).

    In link coordinates (module docstring; alpha = S a, z_b = omega_b nu_b with omega = S qd,
    nu = S v) the regressor's row b has, for link b's own lumped parameters, the columns
    k_b = g0 c_b + c_b X_b + s_b Y_b (K_b) and w_b = -g0 s_b + c_b Y_b - s_b X_b (W_b), with
    (X_b, Y_b) = sum_(r<b) l_r (c_r alpha_r - s_r z_r, s_r alpha_r + c_r z_r) the world-frame
    sums of `regressor`'s pair terms (cos and sin of th_b - th_r expanded), and alpha_b (J_b);
    a row r < b has l_r (c_rb alpha_b - s_rb z_b) (K_b) and -l_r (s_rb alpha_b + c_rb z_b) (W_b).
    So, O(n) instead of forming the n x 5 n matrix:
      Y p:   tau_th[b] = J_b alpha_b + K_b k_b + W_b w_b + l_b (c_b Fx_(>b) + s_b Fy_(>b)),
             F_c = R(th_c) (K_c alpha_c - W_c z_c, K_c z_c + W_c alpha_c) summed beyond b;
             tau = S^T tau_th + D qd;
      Y^T s: with sigma = S s (prefix sums: s^T S^T = sigma^T) and (U_b, V_b) =
             sum_(r<b) sigma_r l_r (c_r, s_r): dK_b = sigma_b k_b + alpha_b (c_b U_b + s_b V_b)
             - z_b (s_b U_b - c_b V_b), dW_b = sigma_b w_b - alpha_b (s_b U_b - c_b V_b)
             - z_b (c_b U_b + s_b V_b), dJ_b = sigma_b alpha_b; the columns of p by the chain
             rule through K_b = l_b m_(>b) + m_b c_x,b, W_b = m_b c_y,b, J_b = I_zz,b +
             l_b^2 m_(>b) (so m_i's is the sum over b < i of l_b dK_b + l_b^2 dJ_b), and
             D_i's s_i qd_i.
    The same sums as `regressor` then the two products, in another association: they agree
    to round-off (tests/test_robot_planar.py).
    """
    inline_into_callers()
    n = t.n
    g0 = constants[C_G0]
    w = _scratch()
    _fill_trig(t, w)
    om = 0.0
    nu = 0.0
    al = 0.0
    sig = 0.0
    X = 0.0  # sum_(r<b) l_r (c_r alpha_r - s_r z_r)
    Yw = 0.0  # sum_(r<b) l_r (s_r alpha_r + c_r z_r)
    U = 0.0  # sum_(r<b) sigma_r l_r c_r
    V = 0.0  # sum_(r<b) sigma_r l_r s_r
    d_mass = 0.0  # the gradient's column m_b: sum_(r<b) l_r dK_r + l_r^2 dJ_r
    for b in range(n):
        om += qd[b]
        nu += v[b]
        al += a[b]
        sig += s[b]
        z = om * nu
        cb, sb = w[_COS + b], w[_SIN + b]
        kb = g0 * cb + cb * X + sb * Yw
        wb = -g0 * sb + cb * Yw - sb * X
        cu = cb * U + sb * V  # sum_(r<b) sigma_r l_r cos(th_b - th_r)
        su = sb * U - cb * V  # sum_(r<b) sigma_r l_r sin(th_b - th_r)
        d_k = sig * kb + al * cu - z * su
        d_w = sig * wb - al * su - z * cu
        d_j = sig * al
        o = P_PER_LINK * b
        grad[o + P_MASS] = d_mass
        grad[o + P_MX] = d_k
        grad[o + P_MY] = d_w
        grad[o + P_IZZ] = d_j
        grad[P_PER_LINK * n + b] = s[b] * qd[b]
        lb = constants[C_LENGTHS + b]
        d_mass += lb * d_k + lb * lb * d_j
        X += lb * (cb * al - sb * z)
        Yw += lb * (sb * al + cb * z)
        U += sig * lb * cb
        V += sig * lb * sb
        w[_W + b] = kb
        w[_V + b] = wb
        w[_A + b] = al
        w[_Z + b] = z
    beyond = 0.0  # mass of the links after b
    fx = 0.0  # sum_(c>b) of F_c
    fy = 0.0
    acc = 0.0  # S^T: joint torque b is the sum of tau_th over links >= b
    for b in range(n - 1, -1, -1):
        o = P_PER_LINK * b
        lb = constants[C_LENGTHS + b]
        K = lb * beyond + p[o + P_MX]
        W = p[o + P_MY]
        Jb = p[o + P_IZZ] + lb * lb * beyond
        cb, sb = w[_COS + b], w[_SIN + b]
        al, z = w[_A + b], w[_Z + b]
        acc += Jb * al + K * w[_W + b] + W * w[_V + b] + lb * (cb * fx + sb * fy)
        tau[b] += acc + p[P_PER_LINK * n + b] * qd[b]
        f_along = K * al - W * z
        f_across = K * z + W * al
        fx += cb * f_along - sb * f_across
        fy += sb * f_along + cb * f_across
        beyond += p[o + P_MASS]
    arm, coulomb, speed = drive_layout(constants, n)
    if arm >= 0:
        for j in range(n):
            tau[j] += p[arm + j] * a[j]
            grad[arm + j] = a[j] * s[j]
    if coulomb >= 0:
        for j in range(n):
            tj = math.tanh(qd[j] / speed)
            tau[j] += p[coulomb + j] * tj
            grad[coulomb + j] = tj * s[j]


@njit(cache=True, error_model="numpy")
def inertia_times_at(constants, t, q, p, z, out):
    """H(q) z into out (n,), O(n) without forming H: the inertial part of
    `regressor_products_at`'s Y p (zero velocities, no gravity, no friction), the same
    prefix and suffix sums (see there). What eq. (25) takes of H (GPI's lam_hat)."""
    inline_into_callers()
    n = t.n
    w = _scratch()
    _fill_trig(t, w)
    al = 0.0
    X = 0.0  # sum_(r<b) l_r c_r alpha_r
    Yw = 0.0  # sum_(r<b) l_r s_r alpha_r
    for b in range(n):
        al += z[b]
        cb, sb = w[_COS + b], w[_SIN + b]
        w[_W + b] = cb * X + sb * Yw  # k_b
        w[_V + b] = cb * Yw - sb * X  # w_b
        w[_A + b] = al
        lb = constants[C_LENGTHS + b]
        X += lb * cb * al
        Yw += lb * sb * al
    beyond = 0.0
    fx = 0.0
    fy = 0.0
    acc = 0.0
    for b in range(n - 1, -1, -1):
        o = P_PER_LINK * b
        lb = constants[C_LENGTHS + b]
        K = lb * beyond + p[o + P_MX]
        W = p[o + P_MY]
        Jb = p[o + P_IZZ] + lb * lb * beyond
        cb, sb = w[_COS + b], w[_SIN + b]
        al = w[_A + b]
        acc += Jb * al + K * w[_W + b] + W * w[_V + b] + lb * (cb * fx + sb * fy)
        out[b] = acc
        f_along = K * al
        f_across = W * al
        fx += cb * f_along - sb * f_across
        fy += sb * f_along + cb * f_across
        beyond += p[o + P_MASS]
    arm, _, _ = drive_layout(constants, n)
    if arm >= 0:
        for j in range(n):
            out[j] += p[arm + j] * z[j]


@njit(cache=True, error_model="numpy")
def tool_pose(constants, q, x):
    """Tool pose (x, y, phi) (3,), m, m, rad; phi = q_1 + ... + q_n."""
    inline_into_callers()
    tool_pose_at(constants, link_trig(q), q, x)


@njit(cache=True, error_model="numpy")
def tool_pose_at(constants, t, q, x):
    """`tool_pose` given t = link_trig(q) (the kin of robots.interface.at)."""
    inline_into_callers()
    n = t.n
    theta = 0.0
    px = constants[C_BASE_X]
    py = constants[C_BASE_Y]
    w = _scratch()
    _fill_trig(t, w)
    for i in range(n):
        theta += q[i]
        c, s = w[_COS + i], w[_SIN + i]
        li = constants[C_LENGTHS + i]
        px += li * c
        py += li * s
    x[0] = px
    x[1] = py
    x[2] = theta


@njit(cache=True, error_model="numpy")
def jacobian(constants, q, J):
    """Task Jacobian J(q) = d(x, y, phi)/dq (3, n)."""
    inline_into_callers()
    jacobian_at(constants, link_trig(q), q, J)


@njit(cache=True, error_model="numpy")
def jacobian_at(constants, t, q, J):
    """`jacobian` given t = link_trig(q) (the kin of robots.interface.at)."""
    inline_into_callers()
    n = t.n
    w = _scratch()
    _fill_trig(t, w)
    for i in range(n):
        c, s = w[_COS + i], w[_SIN + i]
        li = constants[C_LENGTHS + i]
        J[0, i] = -li * s
        J[1, i] = li * c
        J[2, i] = 1.0
    for k in range(n - 2, -1, -1):
        J[0, k] += J[0, k + 1]
        J[1, k] += J[1, k + 1]


@njit(cache=True, error_model="numpy")
def jacobian_dot(constants, q, qd, Jdot):
    """dJ/dt along qd (3, n); the phi row is zero."""
    inline_into_callers()
    jacobian_dot_at(constants, link_trig(q), q, qd, Jdot)


@njit(cache=True, error_model="numpy")
def jacobian_dot_at(constants, t, q, qd, Jdot):
    """`jacobian_dot` given t = link_trig(q) (the kin of robots.interface.at)."""
    inline_into_callers()
    n = t.n
    w = _scratch()
    _fill_trig(t, w)
    omega = 0.0
    for i in range(n):
        c, s = w[_COS + i], w[_SIN + i]
        omega += qd[i]
        li = constants[C_LENGTHS + i]
        Jdot[0, i] = -li * c * omega
        Jdot[1, i] = -li * s * omega
        Jdot[2, i] = 0.0
    for k in range(n - 2, -1, -1):
        Jdot[0, k] += Jdot[0, k + 1]
        Jdot[1, k] += Jdot[1, k + 1]


@njit(cache=True, error_model="numpy")
def jacobian_dot_qd(constants, q, qd, out):
    """Velocity-product acceleration Jdot(q, qd) qd (3,) of the tool; out[2] = 0."""
    inline_into_callers()
    jacobian_dot_qd_at(constants, link_trig(q), q, qd, out)


@njit(cache=True, error_model="numpy")
def jacobian_dot_qd_at(constants, t, q, qd, out):
    """`jacobian_dot_qd` given t = link_trig(q) (the kin of robots.interface.at)."""
    inline_into_callers()
    n = t.n
    w = _scratch()
    _fill_trig(t, w)
    omega = 0.0
    ax = 0.0
    ay = 0.0
    for i in range(n):
        c, s = w[_COS + i], w[_SIN + i]
        omega += qd[i]
        li = constants[C_LENGTHS + i] * omega * omega
        ax -= li * c
        ay -= li * s
    out[0] = ax
    out[1] = ay
    out[2] = 0.0



@njit(cache=True, error_model="numpy", inline="always")
def _inertia_and_forces_from_trig(constants, n, w, qd, p, H, N):
    """`_inertia_from_trig` and `_nonlinear_forces_from_trig` in one pass over the link
    pairs, each value by the same operations in the same order (the same numbers bit for
    bit): the pair's cos and sin of th_b - th_a are computed once for M_ab and P_ab.
    Leaves the squared link rates in w[_W:]."""
    g0 = constants[C_G0]
    omega = 0.0
    for i in range(n):
        omega += qd[i]
        w[_W + i] = omega * omega
        N[i] = 0.0
    # one pass over the link pairs for M_ab (inertia) and P_ab (Christoffel), as in
    # `inertia` and `nonlinear_forces`
    beyond = 0.0
    for b in range(n - 1, -1, -1):
        lb = constants[C_LENGTHS + b]
        K = lb * beyond + p[P_PER_LINK * b + P_MX]
        W = p[P_PER_LINK * b + P_MY]
        H[b, b] = p[P_PER_LINK * b + P_IZZ] + lb * lb * beyond
        cb, sb = w[_COS + b], w[_SIN + b]
        acc = g0 * (K * cb - W * sb)
        for a_ in range(b):
            ca, sa = w[_COS + a_], w[_SIN + a_]
            c = cb * ca + sb * sa
            s = sb * ca - cb * sa
            la = constants[C_LENGTHS + a_]
            m_ab = la * (K * c - W * s)
            H[a_, b] = m_ab
            H[b, a_] = m_ab
            P_ab = la * (K * s + W * c)
            acc += P_ab * w[_W + a_]
            N[a_] -= P_ab * w[_W + b]
        N[b] += acc
        beyond += p[P_PER_LINK * b + P_MASS]
    _suffix_rows_cols(H, n)
    for j in range(n):
        for k in range(j + 1, n):
            H[k, j] = H[j, k]
    _add_armature(constants, n, p, H)
    acc = 0.0
    for i in range(n - 1, -1, -1):
        acc += N[i]
        N[i] = acc + p[P_PER_LINK * n + i] * qd[i]
    _add_coulomb(constants, n, p, qd, N)


@njit(cache=True, error_model="numpy")
def inertia_and_forces_at(constants, t, q, qd, p, H, N):
    """`inertia_at` and `nonlinear_forces_at` at once (the same numbers, one pass over the
    link pairs): what H^-1 (tau - N) needs (the GPI observer's eq. 16)."""
    inline_into_callers()
    n = t.n
    w = _scratch()
    _fill_trig(t, w)
    _inertia_and_forces_from_trig(constants, n, w, qd, p, H, N)


@njit(cache=True, error_model="numpy")
def contact_terms(constants, q, qd, p, x, H, N, J, a):
    """Tool pose x (3,), H (n, n), N (n,), J (3, n) and Jdot qd a (3,), each computed
    exactly as its single kernel computes it (the same operations in the same order, so
    the same numbers bit for bit), with the link trigonometry evaluated once instead of
    five times: what the plant's constrained dynamics needs at every RK4 stage.
    """
    inline_into_callers()
    contact_terms_at(constants, link_trig(q), q, qd, p, x, H, N, J, a)


@njit(cache=True, error_model="numpy")
def contact_terms_at(constants, t, q, qd, p, x, H, N, J, a):
    """`contact_terms` given t = link_trig(q) (the kin of robots.interface.at)."""
    inline_into_callers()
    n = t.n
    w = _scratch()
    _fill_trig(t, w)
    _inertia_and_forces_from_trig(constants, n, w, qd, p, H, N)
    theta = 0.0
    px = constants[C_BASE_X]
    py = constants[C_BASE_Y]
    omega = 0.0
    ax = 0.0
    ay = 0.0
    for i in range(n):
        theta += q[i]
        c, s = w[_COS + i], w[_SIN + i]
        li = constants[C_LENGTHS + i]
        px += li * c  # tool_pose
        py += li * s
        J[0, i] = -li * s  # jacobian
        J[1, i] = li * c
        J[2, i] = 1.0
        omega += qd[i]  # jacobian_dot_qd
        lw = li * omega * omega
        ax -= lw * c
        ay -= lw * s
    for k in range(n - 2, -1, -1):
        J[0, k] += J[0, k + 1]
        J[1, k] += J[1, k + 1]
    x[0] = px
    x[1] = py
    x[2] = theta
    a[0] = ax
    a[1] = ay
    a[2] = 0.0


@njit(cache=True, error_model="numpy")
def plant_terms(constants, q, qd, p, x, H, N, J, a):
    """Tool pose x (3,), H (n, n), N (n,), J (3, n) and Jdot qd a (3,) at once: what one
    constrained-dynamics evaluation (spec §6) needs, with the link trigonometry computed
    once instead of four times (an optional fast path; same numbers as the single kernels).
    """
    inline_into_callers()
    plant_terms_at(constants, link_trig(q), q, qd, p, x, H, N, J, a)


@njit(cache=True, error_model="numpy")
def plant_terms_at(constants, t, q, qd, p, x, H, N, J, a):
    """`plant_terms` given t = link_trig(q): `contact_terms_at` (its former own fused
    loop is now contact_terms')."""
    inline_into_callers()
    contact_terms_at(constants, t, q, qd, p, x, H, N, J, a)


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


def _shown(values):
    """values as the user wrote them, for a message (arrays and tuples as lists)."""
    return list(values) if isinstance(values, (tuple, np.ndarray)) else values


def _numbers(field, values, n, unit, **kind):
    """A list of n numbers (see _number) as a tuple of floats."""
    if isinstance(values, (str, bytes)) or not hasattr(values, "__len__") or len(values) != n:
        raise ConfigError(field, _shown(values),
                          f"allowed: a list of {n} numbers ({unit}), one per link")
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
    # the drives the model declares beyond the viscous friction (robots.urdf "drives"):
    # None = not declared (no column); one number for every joint or one per joint
    armature: float | tuple | None = None
    coulomb: float | tuple | None = None
    coulomb_speed: float = 0.05

    FIELDS = ("base", "lengths", "masses", "com", "inertias", "friction", "q_min_deg",
              "q_max_deg", "g0", "armature", "coulomb", "coulomb_speed")

    def __post_init__(self):
        pre = "robot."
        lengths = self.lengths
        if isinstance(lengths, (str, bytes)) or not hasattr(lengths, "__len__") \
                or not N_MIN <= len(lengths) <= N_MAX:
            raise ConfigError(pre + "lengths", _shown(lengths),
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
            raise ConfigError(pre + "com", _shown(com), f"allowed: {n} pairs [along, across] (m)")
        set_("com", tuple(_numbers(f"{pre}com[{i}]", c, 2, "m") for i, c in enumerate(com)))
        set_("base", _numbers(pre + "base", self.base, 2, "m"))
        set_("g0", _number(pre + "g0", self.g0, nonnegative=True))
        for i, (lo, hi) in enumerate(zip(self.q_min_deg, self.q_max_deg)):
            if not lo < hi:
                raise ConfigError(f"{pre}q_max_deg[{i}]", hi,
                                  f"allowed: a number > q_min_deg[{i}] = {lo}")
        for name, unit in (("armature", "kg m^2"), ("coulomb", "N m")):
            value = getattr(self, name)
            if value is None:
                continue
            if isinstance(value, (list, tuple, np.ndarray)):
                set_(name, _numbers(pre + name, value, n, unit, nonnegative=True))
            else:
                set_(name, (_number(pre + name, value, nonnegative=True),) * n)
        set_("coulomb_speed", _number(pre + "coulomb_speed", self.coulomb_speed, positive=True))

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
        """The kernels' fixed data: [n, base x, base y, g0, lengths..., drives]."""
        return np.array([self.n, *self.base, self.g0, *self.lengths,
                         float(self.armature is not None), float(self.coulomb is not None),
                         self.coulomb_speed], float)

    def parameters(self) -> np.ndarray:
        """p (5 n,) from the physical data: per link m, m c_x, m c_y, I_zz about the joint,
        then the viscous friction coefficients (module docstring)."""
        p = np.empty(5 * self.n)
        for i in range(self.n):
            m = self.masses[i]
            cx, cy = self.com[i]
            p[4 * i: 4 * i + 4] = (m, m * cx, m * cy, self.inertias[i] + m * (cx * cx + cy * cy))
        p[4 * self.n:] = self.friction
        return np.concatenate([p] + [np.asarray(x, float) for x in (self.armature, self.coulomb)
                                     if x is not None])


class PlanarArm(RobotModel):
    """Interactive wrapper of the planar kernels for one PlanarArmConfig."""

    name = "planar"

    def __init__(self, config: PlanarArmConfig):
        self.config = config
        self.n = config.n
        self.p_nominal = config.parameters()
        self.n_params = len(self.p_nominal)
        self.q_min = np.radians(np.array(config.q_min_deg))
        self.q_max = np.radians(np.array(config.q_max_deg))
        self.constants = config.constants()
        self.link_lengths = config.lengths
        self.base = tuple(config.base)  # joint 1's position, m (drawings start there)
        self.g0 = config.g0
        self.kernels = dict(KERNELS)

    def _call(self, kernel, shape, *args):
        out = np.zeros(shape)
        self.kernels[kernel](self.constants,
                             *[np.ascontiguousarray(a, dtype=float) for a in args], out)
        return out

    def friction(self, p):
        """D = diag(p[4n:5n]), N m s/rad."""
        return np.diag(np.asarray(p, float)[4 * self.n:5 * self.n])

    def drive_values(self, p=None):
        """(viscous, armature, Coulomb) per joint in p (zeros where not declared)."""
        p = self.p_nominal if p is None else np.asarray(p, float)
        n = self.n
        out = [p[4 * n:5 * n].copy(), np.zeros(n), np.zeros(n)]
        o = 5 * n
        for k, declared in ((1, self.config.armature), (2, self.config.coulomb)):
            if declared is not None:
                out[k] = p[o:o + n].copy()
                o += n
        return tuple(out)

    def drive_slices(self):
        """{"armature": slice, "coulomb": slice} of the declared drive columns of p."""
        out, o = {}, 5 * self.n
        for name in ("armature", "coulomb"):
            if getattr(self.config, name) is not None:
                out[name] = slice(o, o + self.n)
                o += self.n
        return out

    def link_data(self):
        """The arm's physical link data for a MuJoCo model (`mujoco_plant.LinkData`)."""
        from ..mujoco_plant import LinkData

        c = self.config
        return LinkData(base=tuple(c.base), lengths=tuple(c.lengths), masses=tuple(c.masses),
                        com=tuple(tuple(x) for x in c.com), inertias=tuple(c.inertias),
                        viscous=tuple(c.friction), g0=c.g0)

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
    "plant_terms": plant_terms,
    "contact_terms": contact_terms,
}


# --- inverse kinematics along a path -------------------------------------------------------
# Closed form when the task has as many coordinates as the arm has joints (n = 2: the tool
# point (x, y), orientation free; n = 3: (x, y, phi)). For a redundant arm (n > m task
# coordinates) q_des(t) is the posture-optimal solution
#     min 1/2 (q - q_c)^T W (q - q_c)   subject to   f(q) = x_des(t)
# (q_c the joint-range centres, W = diag(1 / range^2)): found at the first sample by damped
# least squares with the posture gradient projected on the null space of J, then tracked
# by Newton's method on the KKT conditions r1 = W (q - q_c) - J^T mu = 0, r2 = f(q) - x = 0,
# warm-started by a Taylor step along the path. qd_des and qdd_des are the exact first and
# second time derivatives of that solution: the KKT matrix K = [[A, -J^T], [J, 0]],
# A = W - sum_i mu_i d2 f_i / dq2, solves K (qd, mud) = (0, xd) and
# K (qdd, mudd) = (-Adot qd + Jdot^T mud, xdd - Jdot qd). For a planar chain
# d2x/dq_j dq_k = -X_max(j,k) and d2y/dq_j dq_k = -Y_max(j,k) with X_r = sum_(i>=r) l_i cos th_i,
# Y_r = sum_(i>=r) l_i sin th_i, i.e. the Jacobian's own entries.

IK_OK, IK_UNREACHABLE, IK_NOT_CONVERGED, IK_SINGULAR = 0, 1, 2, 3
_IK_TOL = 1e-12  # Newton's stopping residual, m / rad: far below the 1e-9 m promised
_IK_NEWTON_MAX = 30
_IK_COLD_MAX = 5000


@njit(cache=True, error_model="numpy")
def _lu_factor(K, s, piv):
    """LU with partial pivoting of K[:s, :s] in place; returns |det| (0 if singular)."""
    det = 1.0
    for c in range(s):
        best = c
        for r in range(c + 1, s):
            if abs(K[r, c]) > abs(K[best, c]):
                best = r
        piv[c] = best
        if best != c:
            for j in range(s):
                K[c, j], K[best, j] = K[best, j], K[c, j]
        d = K[c, c]
        det *= abs(d)
        if d == 0.0:
            return 0.0
        for r in range(c + 1, s):
            f = K[r, c] / d
            K[r, c] = f
            for j in range(c + 1, s):
                K[r, j] -= f * K[c, j]
    return det


@njit(cache=True, error_model="numpy")
def _lu_solve(K, s, piv, b):
    """Solve with the factors of _lu_factor; b[:s] overwritten with the solution."""
    for c in range(s):  # P b: the row swaps in the order they were made
        p = piv[c]
        if p != c:
            b[c], b[p] = b[p], b[c]
    for c in range(s):
        for r in range(c + 1, s):
            b[r] -= K[r, c] * b[c]
    for c in range(s - 1, -1, -1):
        acc = b[c]
        for j in range(c + 1, s):
            acc -= K[c, j] * b[j]
        b[c] = acc / K[c, c]


@njit(cache=True, error_model="numpy")
def _wrap_near(angle, centre):
    """The angle + 2 pi k nearest to centre."""
    return centre + (angle - centre) - 2.0 * math.pi * math.floor((angle - centre + math.pi)
                                                                   / (2.0 * math.pi))


@njit(cache=True, error_model="numpy")
def _closed_form(constants, n, target, elbow_sign, q_centre, q):
    """Two-link (n = 2, tool point) or three-link (n = 3, pose) IK; False if out of reach."""
    l0 = constants[C_LENGTHS]
    l1 = constants[C_LENGTHS + 1]
    wx = target[0] - constants[C_BASE_X]
    wy = target[1] - constants[C_BASE_Y]
    if n == 3:
        l2 = constants[C_LENGTHS + 2]
        wx -= l2 * math.cos(target[2])
        wy -= l2 * math.sin(target[2])
    cos_q2 = (wx * wx + wy * wy - l0 * l0 - l1 * l1) / (2.0 * l0 * l1)
    if not abs(cos_q2) <= 1.0:
        return False
    q2 = elbow_sign * math.acos(cos_q2)
    q1 = math.atan2(wy, wx) - math.atan2(l1 * math.sin(q2), l0 + l1 * math.cos(q2))
    q[0] = _wrap_near(q1, q_centre[0])
    q[1] = _wrap_near(q2, q_centre[1])
    if n == 3:
        q[2] = _wrap_near(target[2] - q1 - q2, q_centre[2])
    return True


@njit(cache=True, error_model="numpy")
def _kkt_matrix(n, m, J, mu, weight, K):
    """K = [[A, -J^T], [J, 0]] with A = W + mu_x X_max(j,k) + mu_y Y_max(j,k); m = 0 ... """
    for j in range(n):
        for k in range(n):
            r = max(j, k)
            K[j, k] = mu[0] * J[1, r] - mu[1] * J[0, r]
        K[j, j] += weight[j]
        for i in range(m):
            K[j, n + i] = -J[i, j]
            K[n + i, j] = J[i, j]
    for i in range(m):
        for c in range(m):
            K[n + i, n + c] = 0.0


@njit(cache=True, error_model="numpy")
def _pose_jacobian(constants, q, n, x, J, cs):
    """tool_pose and jacobian with one trigonometry pass; cos, sin of theta kept in cs (2, n)."""
    theta = 0.0
    px = constants[C_BASE_X]
    py = constants[C_BASE_Y]
    c, s = 1.0, 0.0
    for i in range(n):
        theta += q[i]
        c, s = _rotate(c, s, q[i])
        cs[0, i] = c
        cs[1, i] = s
        li = constants[C_LENGTHS + i]
        px += li * c
        py += li * s
        J[0, i] = -li * s
        J[1, i] = li * c
        J[2, i] = 1.0
    for k in range(n - 2, -1, -1):
        J[0, k] += J[0, k + 1]
        J[1, k] += J[1, k + 1]
    x[0] = px
    x[1] = py
    x[2] = theta


@njit(cache=True, error_model="numpy")
def _jacobian_dot_from(constants, n, cs, qd, Jdot):
    """jacobian_dot from the trigonometry cs of _pose_jacobian."""
    omega = 0.0
    for i in range(n):
        omega += qd[i]
        li = constants[C_LENGTHS + i] * omega
        Jdot[0, i] = -li * cs[0, i]
        Jdot[1, i] = -li * cs[1, i]
        Jdot[2, i] = 0.0
    for k in range(n - 2, -1, -1):
        Jdot[0, k] += Jdot[0, k + 1]
        Jdot[1, k] += Jdot[1, k + 1]


@njit(cache=True, error_model="numpy")
def _residual(constants, n, m, q, mu, target, q_centre, weight, x, J, cs, r):
    """r = (W (q - q_c) - J^T mu, f(q) - x); returns its largest magnitude. x, J, cs written."""
    _pose_jacobian(constants, q, n, x, J, cs)
    worst = 0.0
    for j in range(n):
        acc = weight[j] * (q[j] - q_centre[j])
        for i in range(m):
            acc -= J[i, j] * mu[i]
        r[j] = acc
        worst = max(worst, abs(acc))
    for i in range(m):
        r[n + i] = x[i] - target[i]
        worst = max(worst, abs(r[n + i]))
    return worst


@njit(cache=True, error_model="numpy")
def _cold_start(constants, n, m, target, q_centre, weight, q):
    """Damped least squares with the joint-centring gradient in the null space of J,
    from q; True when it converged (then polished by Newton on the KKT conditions)."""
    x = np.empty(3)
    J = np.empty((3, n))
    G = np.empty((3, 3))
    piv = np.empty(3, np.int64)
    e = np.empty(3)
    y = np.empty(3)
    grad = np.empty(n)
    damping2 = 1e-4  # (0.01 m)^2: keeps the step bounded near singular poses
    beta = 0.5 / weight.max()  # posture step, stable for the largest weight
    for _ in range(_IK_COLD_MAX):
        tool_pose(constants, q, x)
        jacobian(constants, q, J)
        err = 0.0
        for i in range(m):
            e[i] = target[i] - x[i]
            err = max(err, abs(e[i]))
        for i in range(m):
            for c in range(m):
                acc = 0.0
                for j in range(n):
                    acc += J[i, j] * J[c, j]
                G[i, c] = acc
        # null-space projection of the posture gradient (undamped pseudo-inverse)
        for j in range(n):
            grad[j] = weight[j] * (q[j] - q_centre[j])
        for i in range(m):
            acc = 0.0
            for j in range(n):
                acc += J[i, j] * grad[j]
            y[i] = acc
        if _lu_factor(G, m, piv) > 1e-9:
            _lu_solve(G, m, piv, y)
            for j in range(n):
                proj = grad[j]
                for i in range(m):
                    proj -= J[i, j] * y[i]
                grad[j] = proj
        else:  # (near) singular J: no posture step until damped least squares leaves it
            for j in range(n):
                grad[j] = 0.0
        moved = 0.0
        for i in range(m):  # G + damping: rebuild (G was factorised in place)
            for c in range(m):
                acc = damping2 if i == c else 0.0
                for j in range(n):
                    acc += J[i, j] * J[c, j]
                G[i, c] = acc
            y[i] = e[i]
        _lu_factor(G, m, piv)
        _lu_solve(G, m, piv, y)
        for j in range(n):
            step = -beta * grad[j]
            for i in range(m):
                step += J[i, j] * y[i]
            step = min(0.2, max(-0.2, step))
            q[j] += step
            moved = max(moved, abs(step))
        if err < 1e-9 and moved < 1e-9:
            return True
    return False


@njit(cache=True, error_model="numpy")
def solve_path(constants, m, x_des, xd_des, xdd_des, t, elbow_sign, q_start, q_centre,
               weight, q_des, qd_des, qdd_des, manip):
    """IK along a sampled path (module comment above): q_des, qd_des, qdd_des (K, n) and the
    manipulability (|det J| for n = m, sqrt(det J J^T) otherwise) into manip (K,).
    Returns (status, sample, Newton steps taken).

    x_des, xd_des, xdd_des (K, 3): pose and its time derivatives (m = 2 uses x, y only);
    q_start: the redundant solver's initial guess. status is IK_OK, or
    IK_UNREACHABLE / IK_NOT_CONVERGED / IK_SINGULAR at the first sample that fails.
    """
    n = q_des.shape[1]
    s = n + m if n > m else m
    K = np.empty((s, s))
    piv = np.empty(s, np.int64)
    b = np.empty(s)
    r = np.empty(s)
    x = np.empty(3)
    J = np.empty((3, n))
    Jd = np.empty((3, n))
    cs = np.empty((2, n))
    G = np.empty(9)
    q = q_start.copy()
    mu = np.zeros(3)
    mud = np.zeros(3)
    mudd = np.zeros(3)
    redundant = n > m
    newton_steps = 0
    for k in range(x_des.shape[0]):
        target = x_des[k]
        if not redundant:
            if not _closed_form(constants, n, target, elbow_sign, q_centre, q):
                return IK_UNREACHABLE, k, newton_steps
            _pose_jacobian(constants, q, n, x, J, cs)
            for i in range(m):
                for j in range(n):
                    K[i, j] = J[i, j]
        else:
            if k == 0:  # from q_start, then (a straight arm is singular) bent both ways
                found = False
                for attempt in range(3):
                    for j in range(n):
                        bend = 0.0 if attempt == 0 else (0.3 if (j + attempt) % 2 else -0.3)
                        q[j] = q_start[j] + (bend if j > 0 else 0.0)
                    if _cold_start(constants, n, m, target, q_centre, weight, q):
                        found = True
                        break
                if not found:
                    return IK_NOT_CONVERGED, k, newton_steps
                jacobian(constants, q, J)  # multipliers: least squares of J^T mu = W (q - q_c)
                for i in range(m):
                    acc = 0.0
                    for j in range(n):
                        acc += J[i, j] * weight[j] * (q[j] - q_centre[j])
                    b[i] = acc
                    for c in range(m):
                        acc = 0.0
                        for j in range(n):
                            acc += J[i, j] * J[c, j]
                        K[i, c] = acc
                _lu_factor(K, m, piv)
                _lu_solve(K, m, piv, b)
                for i in range(m):
                    mu[i] = b[i]
            else:  # Taylor step from the previous sample
                h = t[k] - t[k - 1]
                for j in range(n):
                    q[j] = q_des[k - 1, j] + h * (qd_des[k - 1, j] + 0.5 * h * qdd_des[k - 1, j])
                for i in range(m):
                    mu[i] += h * (mud[i] + 0.5 * h * mudd[i])
            converged = False
            for it in range(_IK_NEWTON_MAX):
                if _residual(constants, n, m, q, mu, target, q_centre, weight, x, J, cs, r) \
                        <= _IK_TOL:
                    converged = True
                    break
                # first step after the Taylor prediction: a chord step with the previous
                # sample's factorised KKT matrix (still in K, one sample step away); then
                # full Newton. The residual check above decides, not the step.
                if it > 0 or k == 0:
                    _kkt_matrix(n, m, J, mu, weight, K)
                    if _lu_factor(K, s, piv) == 0.0:
                        break
                for i in range(s):
                    b[i] = -r[i]
                _lu_solve(K, s, piv, b)
                newton_steps += 1
                for j in range(n):
                    q[j] += b[j]
                for i in range(m):
                    mu[i] += b[n + i]
            if not converged:
                return IK_NOT_CONVERGED, k, newton_steps
            _kkt_matrix(n, m, J, mu, weight, K)
        # derivatives: K (qd, mud) = (0, xd); K (qdd, mudd) = (-Adot qd + Jdot^T mud, xdd - Jdot qd)
        det = _lu_factor(K, s, piv)
        if redundant:  # sqrt(det J J^T) for the manipulability
            for i in range(m):
                for c in range(m):
                    acc = 0.0
                    for j in range(n):
                        acc += J[i, j] * J[c, j]
                    G[i * m + c] = acc
            if m == 2:
                manip[k] = math.sqrt(max(0.0, G[0] * G[3] - G[1] * G[2]))
            else:
                manip[k] = math.sqrt(max(0.0, G[0] * (G[4] * G[8] - G[5] * G[7])
                                         - G[1] * (G[3] * G[8] - G[5] * G[6])
                                         + G[2] * (G[3] * G[7] - G[4] * G[6])))
        else:
            manip[k] = det
        if det == 0.0:
            return IK_SINGULAR, k, newton_steps
        off = n if redundant else 0
        for i in range(s):
            b[i] = 0.0
        for i in range(m):
            b[off + i] = xd_des[k, i]
        _lu_solve(K, s, piv, b)
        for j in range(n):
            qd_des[k, j] = b[j]
        for i in range(m):
            mud[i] = b[n + i] if redundant else 0.0
        _jacobian_dot_from(constants, n, cs, qd_des[k], Jd)
        for i in range(m):
            acc = xdd_des[k, i]
            for j in range(n):
                acc -= Jd[i, j] * qd_des[k, j]
            b[off + i] = acc
        if redundant:
            for j in range(n):
                acc = 0.0
                for c in range(n):
                    rr = max(j, c)
                    adot = (mud[0] * J[1, rr] - mud[1] * J[0, rr]
                            + mu[0] * Jd[1, rr] - mu[1] * Jd[0, rr])
                    acc -= adot * qd_des[k, c]
                for i in range(min(m, 2)):  # the phi row of Jdot is zero
                    acc += Jd[i, j] * mud[i]
                b[j] = acc
        _lu_solve(K, s, piv, b)
        for j in range(n):
            qdd_des[k, j] = b[j]
            q_des[k, j] = q[j]
        for i in range(m):
            mudd[i] = b[n + i] if redundant else 0.0
    return IK_OK, -1, newton_steps


def _pose_text(x, m):
    text = f"(x={x[0]:.4f} m, y={x[1]:.4f} m"
    return text + (f", phi={math.degrees(x[2]):.2f} deg)" if m == 3 else ")")


def path_references(arm: PlanarArm, x_des, xd_des, xdd_des, t, *, elbow="up", task_dims=None,
                    q_start_deg=None, min_manipulability=1e-3, check_limits=True):
    """(q_des, qd_des, qdd_des) (K, n) for the task path x_des(t) (K, 3) and its derivatives.

    task_dims: 2 = the tool point (x, y), orientation free; 3 = the pose (x, y, phi).
    Default: 2 for n = 2, else 3. n = task_dims uses the closed form with the elbow branch
    ("up": q_2 < 0); n > task_dims the posture-optimal redundancy resolution (comment above
    `solve_path`), started from q_start_deg (default: the joint-range centres); there the
    posture term, not `elbow`, picks the branch. Raises one
    ConfigError naming the sample, time, pose and joint where the path leaves the reach, the
    joint limits, or passes within min_manipulability (m^2) of a singular configuration.
    """
    n = arm.n
    m = (2 if n == 2 else 3) if task_dims is None else task_dims
    if isinstance(m, (bool, np.bool_)) or m not in (2, 3) or m > n:
        raise ConfigError("trajectory.task_dims", task_dims,
                          f"allowed: 2 (x, y) or 3 (x, y, phi), at most n = {n}")
    if elbow not in ("up", "down"):
        raise ConfigError("trajectory.elbow", elbow, "allowed: 'up' or 'down'")
    x_des, xd_des, xdd_des = (np.ascontiguousarray(a, dtype=float)
                              for a in (x_des, xd_des, xdd_des))
    t = np.ascontiguousarray(t, dtype=float)
    samples = len(t)
    q_centre = 0.5 * (arm.q_min + arm.q_max)
    weight = 1.0 / (arm.q_max - arm.q_min) ** 2
    q_start = q_centre.copy() if q_start_deg is None else np.radians(
        np.asarray(_numbers("trajectory.q_start_deg", q_start_deg, n, "deg"), float))
    q_des, qd_des, qdd_des = (np.empty((samples, n)) for _ in range(3))
    manip = np.empty(samples)
    status, k, _ = solve_path(arm.constants, m, x_des, xd_des, xdd_des, t,
                           -1.0 if elbow == "up" else 1.0, q_start, q_centre, weight,
                           q_des, qd_des, qdd_des, manip)

    def fail(k, why):
        raise ConfigError("trajectory", f"sample {k}, t={t[k]:.3f} s, pose "
                          f"{_pose_text(x_des[k], m)}", f"the path {why}")

    if status == IK_UNREACHABLE:
        fail(k, "leaves the arm's reach (the wrist point is too far from joint 1)")
    if status == IK_NOT_CONVERGED:
        fail(k, "leaves the arm's workspace (no inverse kinematics solution converged)")
    done = samples if status == IK_OK else k + 1
    low = manip[:done] < min_manipulability
    if status == IK_SINGULAR or np.any(low):
        k = int(np.argmax(low)) if np.any(low) else k
        fail(k, f"passes a singular configuration: manipulability {manip[k]:.2e} m^2 is below "
                f"{min_manipulability:g} at q={np.degrees(q_des[k]).round(2).tolist()} deg")
    if check_limits:
        outside = (q_des < arm.q_min) | (q_des > arm.q_max)
        if np.any(outside):
            k = int(np.argmax(outside.any(axis=1)))
            bad = [f"q{j + 1}={math.degrees(q_des[k, j]):.2f} deg not in "
                   f"[{math.degrees(arm.q_min[j]):.1f}, {math.degrees(arm.q_max[j]):.1f}]"
                   for j in np.flatnonzero(outside[k])]
            fail(k, f"leaves the joint limits: {'; '.join(bad)}")
    return q_des, qd_des, qdd_des


def line_path(surface, move, t, task_dims=3):
    """x_des, xd_des, xdd_des (K, 3) of the quintic move along a straight surface (spec §5):
    the tool point at arc length s(t) on the line, orientation phi_tool_deg (0 when
    task_dims = 2: the orientation is free and not part of the task)."""
    s, sd, sdd = move.arc_length(t)
    px, py = surface.point(s)
    tx, ty = surface.tangent
    phi = math.radians(move.phi_tool_deg) if task_dims == 3 else 0.0
    x_des = np.stack([px, py, np.full_like(s, phi)], axis=-1)
    xd_des = np.stack([sd * tx, sd * ty, np.zeros_like(s)], axis=-1)
    xdd_des = np.stack([sdd * tx, sdd * ty, np.zeros_like(s)], axis=-1)
    return x_des, xd_des, xdd_des


def line_references(arm: PlanarArm, surface, move, t, *, elbow="up", task_dims=None,
                    q_start_deg=None, min_manipulability=1e-3):
    """(x_des, q_des, qd_des, qdd_des) for the quintic move along the surface: the planar
    replacement of the A465's IK in trajectories.build_references. For task_dims = 2 the
    returned x_des[:, 2] is the orientation the solution takes (FK of q_des)."""
    m = (2 if arm.n == 2 else 3) if task_dims is None else task_dims
    x_des, xd_des, xdd_des = line_path(surface, move, t, m if m in (2, 3) else 3)
    q_des, qd_des, qdd_des = path_references(
        arm, x_des, xd_des, xdd_des, t, elbow=elbow, task_dims=task_dims,
        q_start_deg=q_start_deg, min_manipulability=min_manipulability)
    if m == 2:
        x_des = x_des.copy()
        x_des[:, 2] = np.cumsum(q_des, axis=1)[:, -1]
    return x_des, q_des, qd_des, qdd_des


# --- arms and proposed scenarios --------------------------------------------------------------

def crs_a465_config() -> PlanarArmConfig:
    """The CRS A465 (joints 2, 3, 5) as a planar arm from its physical link values (spec §3,
    §3.1): link 3 has its centre of mass (lc3, d3) = (0.05, 0.01) m in the link frame."""
    from . import crs_a465 as a465
    return PlanarArmConfig(
        base=(0.0, a465.D1), lengths=(a465.L1, a465.L2, a465.L3), masses=a465.MASSES,
        com=((a465.COM_AXIAL[0], 0.0), (a465.COM_AXIAL[1], 0.0),
             (a465.COM_AXIAL[2], a465.COM_LATERAL_3)),
        inertias=a465.INERTIAS, friction=a465.VISCOUS, g0=a465.G0,
        q_min_deg=tuple(np.degrees(a465.Q_MIN)), q_max_deg=tuple(np.degrees(a465.Q_MAX)))


def locked_last_joint(config: PlanarArmConfig) -> PlanarArmConfig:
    """The arm with its last joint locked at 0: the last two links become one rigid link
    (masses added, centre of mass combined, inertia by the parallel-axis theorem; the
    locked joint's friction drops out)."""
    n = config.n
    (l_a, l_b), (m_a, m_b) = config.lengths[n - 2:], config.masses[n - 2:]
    (ax, ay), (bx, by) = config.com[n - 2:]
    bx += l_a  # link b's centre of mass in link a's frame (joint angle 0)
    m = m_a + m_b
    cx, cy = (m_a * ax + m_b * bx) / m, (m_a * ay + m_b * by) / m
    inertia = (config.inertias[n - 2] + m_a * ((ax - cx) ** 2 + (ay - cy) ** 2)
               + config.inertias[n - 1] + m_b * ((bx - cx) ** 2 + (by - cy) ** 2))
    return PlanarArmConfig(
        base=config.base, lengths=config.lengths[:n - 2] + (l_a + l_b,),
        masses=config.masses[:n - 2] + (m,), com=config.com[:n - 2] + ((cx, cy),),
        inertias=config.inertias[:n - 2] + (inertia,), friction=config.friction[:n - 1],
        q_min_deg=config.q_min_deg[:n - 1], q_max_deg=config.q_max_deg[:n - 1], g0=config.g0)


# The proposed scenarios (the loader reads `robot = "<name>"` only, so they are data here and
# in docs/planar-scenarios.md until [robot] tables are wired). Surface: the paper's line,
# eq. (45), 68 deg, 0.35 m; move: spec §5's quintic, s = 0.25 -> 0.65 m in 5 s; force: eq. (47).
#
# planar-2link-line: the A465 with its wrist joint locked straight (locked_last_joint of
# crs_a465_config()): shoulder and elbow press the forearm's tip on the line; one motion
# and one force direction, orientation free (task (x, y)), elbow up.
#
# planar-5link-line: a redundant five-link arm of the A465's size and mass (reach
# 0.706 m vs 0.711 m, 10.2 kg vs 11.2 kg). Links of decreasing linear density (the A465's
# upper arm is 19.7 kg/m, its forearm 12.1 kg/m), centres of mass at 45 % of each link
# (the A465's 0.15/0.3048 = 49 %, 0.12/0.33 = 36 %), the tool link with the A465 wrist's
# lateral offset; inertia about the centre of mass = m l^2 / 12 (a uniform bar) + the
# reflected rotor inertia of a geared joint, (0.15, 0.10, 0.06, 0.03, 0.015) kg m^2, which
# brackets the A465's 0.20, 0.10, 0.02 (spec §3.1: I minus the bar's part); viscous friction
# decreasing from the A465's shoulder value 2.0 N m s/rad. Task (x, y, phi = -22 deg, spec
# §5) with two redundant joints resolved by the joint-centring posture term.
PLANAR_5LINK = {
    "kind": "planar",
    "base": [0.0, 0.3302],
    "lengths": [0.20, 0.18, 0.15, 0.10, 0.0762],
    "masses": [4.0, 2.8, 1.8, 1.0, 0.6],
    "com": [[0.09, 0.0], [0.081, 0.0], [0.0675, 0.0], [0.045, 0.0], [0.035, 0.005]],
    "inertias": [0.163, 0.108, 0.063, 0.031, 0.015],
    "friction": [2.0, 1.5, 1.0, 0.7, 0.4],
    "q_min_deg": [0.0, -120.0, -120.0, -120.0, -120.0],
    "q_max_deg": [180.0, 120.0, 120.0, 120.0, 120.0],
}


def _two_link_table():
    c = locked_last_joint(crs_a465_config())
    return {"kind": "planar", "base": list(c.base), "lengths": list(c.lengths),
            "masses": list(c.masses), "com": [list(x) for x in c.com],
            "inertias": list(c.inertias), "friction": list(c.friction),
            "q_min_deg": list(c.q_min_deg), "q_max_deg": list(c.q_max_deg)}


SCENARIOS = {
    "planar-2link-line": {
        "robot": _two_link_table(),
        "surface": {"kind": "inclined-line", "angle_deg": 68.0, "offset": 0.35},
        "trajectory": {"s_start": 0.25, "length": 0.4, "duration": 5.0, "elbow": "up",
                       "task_dims": 2},
        "force": {"kind": "paper-eq47"},
    },
    "planar-5link-line": {
        "robot": PLANAR_5LINK,
        "surface": {"kind": "inclined-line", "angle_deg": 68.0, "offset": 0.35},
        "trajectory": {"s_start": 0.25, "length": 0.4, "duration": 5.0, "phi_tool_deg": -22.0,
                       "task_dims": 3, "posture": "joint-range centres"},
        "force": {"kind": "paper-eq47"},
    },
}
