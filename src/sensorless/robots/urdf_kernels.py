"""Compiled kinematics and dynamics of a serial chain of revolute and prismatic joints.

The kernels of the `urdf` robot kind (`robots.urdf` parses the URDF with Pinocchio and
fills `constants`; Pinocchio is never called here). All are @njit(cache=True,
error_model="numpy", fastmath=_FAST), write into their last argument, allocate nothing on
the heap (their n-vectors live in a fixed block on the stack, as in `robots.planar`) and
take n from `constants`.

Convention (SPATIAL_INTERFACE.md): every spatial quantity is in WORLD axes, and spatial
vectors are taken at the WORLD ORIGIN O (Featherstone's "absolute" coordinates): a motion
(w, v) is the angular velocity w and the velocity v of the body point passing through O;
a force (n, f) is the moment about O and the force. In these coordinates the composite
inertia of a subtree is the plain sum of its links' inertias and no frame-to-frame
transform is needed in the recursions:

    joint j motion subspace   S_j = (z_j, o_j x z_j)  revolute,   (0, z_j)  prismatic
    link velocity             V_j = V_(j-1) + S_j qd_j
    dS_j/dt                   = V_j x S_j                      (motion cross product)
    link inertia (world, at O) I_j (w, v) = (Ibar w + h x v,  m v - h x w)
    Newton-Euler               F_j = I_j A_j + V_j x* (I_j V_j)  (x* the force cross product)

with z_j the joint axis and o_j the joint frame origin in world axes. Pinocchio's joint
convention: oMi = oM(parent) * jointPlacement * exp(S q); the rotation of a revolute joint
about its local axis a is Rodrigues' formula.

Per link the 10 inertial parameters are Pinocchio's dynamic parameters in the link's
joint frame: (m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz), the rotational
inertia about the JOINT FRAME ORIGIN (I_com + m (|c|^2 1 - c c^T)); p = (pi_1, ..., pi_n,
d_1, ..., d_n), the d_i viscous friction of joint i (D = diag(d)), then, where the robot
declares them (the drive flags after the joints in `constants`, see `drive_layout`), the
armatures a_1..a_n (H + diag(a)) and the Coulomb frictions f_1..f_n (the torque
f_j tanh(qd_j / v_s), v_s the constants' smoothing speed), one regressor column each.

`kin` is a row of the bundle's per-thread slots (see `robots.urdf`): the joint angles it
was computed for, then the world pose of every joint frame, its motion subspace and the
tool frame. `_ensure` recomputes it when q differs, so a kernel is right whatever kin it is
given; sharing one kin across the kernels at one q saves the forward pass, and the world
link inertias and H(q) it keeps for the last parameters (the observer asks for H twice at
one sample, eq. (25) and eq. (16)) save their recomputation.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic, overload

N_MAX = 12  # joints a chain may have (the stack blocks are sized for it)
# Multiply-adds contracted to FMA instructions: about 4 % of a panda-table-circle run
# (benchmarks/README.md). It changes round-off only: the kernels still agree with
# Pinocchio to 1e-10 relative (tests/test_urdf_robot.py), and the three URDF scenarios'
# runs stay within 7.8e-13 rad in q and 1.5e-7 N in the contact force of the uncontracted
# kernels' (measured 2026-12-23). Results depend on the host having FMA.
_FAST = {"contract"}

# --- constants layout ------------------------------------------------------------------
C_N = 0          # number of joints n
C_TOOL_JOINT = 1  # index (0-based) of the joint the tool frame is attached to
C_GRAVITY = 2    # gravity vector (3,), m/s^2, world (Pinocchio's model.gravity.linear)
C_TOOL_R = 5     # tool frame rotation in its joint's frame (3x3 row-major)
C_TOOL_T = 14    # tool POINT in its joint's frame (frame origin + R_frame tool_offset), m
C_JOINTS = 17    # per joint, stride C_STRIDE:
C_STRIDE = 17    # [0:9] placement rotation, [9:12] placement translation, [12:15] axis,
J_ROT, J_POS, J_AXIS, J_TYPE, J_PLACE = 0, 9, 12, 15, 16  # [15] type, [16] placement kind
REVOLUTE, PRISMATIC = 0.0, 1.0  # about / along any unit axis
REVOLUTE_X, REVOLUTE_Y, REVOLUTE_Z = 2.0, 3.0, 4.0  # about +-x, +-y, +-z (cheaper rotation)
# placement rotations whose entries off one axis are exactly 0 and 1 on it (a rotation
# about that coordinate axis, as URDF origins' rpy of one angle give): the product with
# the parent's rotation skips the terms that are exactly 0, and so gives the same numbers
PLACE_GENERAL, PLACE_IDENTITY, PLACE_X, PLACE_Y, PLACE_Z = 0.0, 1.0, 2.0, 3.0, 4.0

# --- kin layout ------------------------------------------------------------------------
K_Q = 0                  # the q it was computed for (NaN: none yet)
K_TOOL_R = N_MAX         # tool frame rotation, world (3x3 row-major)
K_TOOL_P = N_MAX + 9     # tool point, world, m
K_JOINTS = N_MAX + 12    # per joint, stride K_STRIDE: R (9), o (3), S = (s_a, s_l) (6)
K_STRIDE = 18
K_R, K_O, K_SA, K_SL = 0, 9, 12, 15
K_P = K_JOINTS + K_STRIDE * N_MAX  # the inertial parameters (10 n) the next block is for
K_IW = K_P + 10 * N_MAX            # the links' world inertias at O (10 n, see _world_inertias)
K_IW_VALID = K_IW + 10 * N_MAX     # 1.0 when K_IW holds them for this q and K_P
K_H = K_IW_VALID + 1               # H(q) for this q and K_P (n x n row-major, see inertia)
K_H_VALID = K_H + N_MAX * N_MAX    # 1.0 when K_H holds it (implies K_IW_VALID)
# a whole number of 64-byte lines with one spare: the slots of two threads (rows of one
# array, robots.urdf.new_slots) never share a cache line, which both would write
SLOT = (K_H_VALID + 1 + 8 + 7) // 8 * 8


# after the joints: the drive effects the model declares beyond the viscous friction
D_ARMATURE, D_COULOMB, D_SPEED = 0, 1, 2  # flags (1.0 = declared) and v_s (rad/s)
D_SIZE = 3


def drives_offset(n: int) -> int:
    """Offset of the drive block (D_*) in the constants of an n-joint chain."""
    return C_JOINTS + C_STRIDE * n


def constants_size(n: int) -> int:
    return C_JOINTS + C_STRIDE * n + D_SIZE


# --- stack scratch (as robots.planar) ----------------------------------------------------
_V, _A, _F = 0, 6 * N_MAX, 12 * N_MAX  # motion / force blocks, 6 per link
_I = 18 * N_MAX           # world link inertias, 10 per link
_W = 28 * N_MAX           # a second motion block
_Y = 34 * N_MAX           # 60: one link's 6x10 regressor; 60 more: a temporary
_IN = 34 * N_MAX + 120    # copies of strided inputs: q, qd, v, a (N_MAX each), p (11 N_MAX)
_IN_Q, _IN_QD, _IN_V, _IN_A, _IN_P = (_IN + k * N_MAX for k in range(5))
_SCRATCH = _IN + 17 * N_MAX  # p: up to 13 per joint (inertial, viscous, armature, Coulomb)

if numba.config.DISABLE_JIT:  # plain Python for debugging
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
        return _stack_block()


# --- raw pointers ----------------------------------------------------------------------
# The kernels read their arrays through raw pointers: numba's array indexing checks for
# negative indices and reloads the array fields, which cost the kernels 3-7x their
# arithmetic (benchmarks/urdf_kernels.py). A contiguous input is read in place, a strided
# one is copied into the stack block first (`_vec`); outputs are written through their
# strides (`_strides`; a constant column stride of 1 for a C-contiguous matrix).

@intrinsic
def _data(typingctx, arr):
    """The data pointer of an array (for the kernels' own contiguous arrays)."""
    if not isinstance(arr, types.Array):
        return None

    def codegen(context, builder, sig, args):
        return context.make_array(sig.args[0])(context, builder, args[0]).data
    return types.CPointer(arr.dtype)(arr), codegen


@intrinsic
def _at_offset(typingctx, ptr, k):
    """ptr + k (elements)."""
    if not isinstance(ptr, types.CPointer):
        return None

    def codegen(context, builder, sig, args):
        return builder.gep(args[0], [args[1]])
    return ptr(ptr, k), codegen


@intrinsic
def _strides(typingctx, arr):
    """(row, column) strides of a 2-D float64 array in elements."""
    if not isinstance(arr, types.Array) or arr.ndim != 2:
        return None
    contiguous = arr.layout == "C"

    def codegen(context, builder, sig, args):
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        item = context.get_constant(types.intp, 8)
        st = cgutils.unpack_tuple(builder, ary.strides, 2)
        r = builder.sdiv(st[0], item)
        c = context.get_constant(types.intp, 1) if contiguous else builder.sdiv(st[1], item)
        return context.make_tuple(builder, sig.return_type, (r, c))
    return types.UniTuple(types.intp, 2)(arr), codegen


def _vec(arr, w, off):
    """Pointer to the 1-D array's elements: in place if contiguous, else a copy at w + off."""


@overload(_vec, jit_options={"cache": True, "error_model": "numpy"})
def _vec_impl(arr, w, off):
    if arr.layout in ("C", "F"):
        return lambda arr, w, off: _data(arr)

    def copy(arr, w, off):
        ptr = _at_offset(w, off)
        for i in range(arr.shape[0]):
            ptr[i] = arr[i]
        return ptr
    return copy


# --- cos and sin of a joint angle ---------------------------------------------------------
# The forward pass's sin/cos pairs were about 45 % of its time (libm's sincos: 105 of 240 ns
# for the Panda's 7 joints, benchmarks/README.md), and it runs 5 times per control step.
# Angle addition on a table of libm's own values, all joints' before the chain of frames
# (so that their latencies overlap), takes about half that (fk 240 -> 180 ns): x = k / 32 + d with
# |d| <= 1/64 (d exact: Sterbenz), cos x = C_k + (C_k (cos d - 1) - S_k sin d), sin x =
# S_k + (S_k (cos d - 1) + C_k sin d), with C_k, S_k = math.cos, math.sin of k / 32 and
# the Taylor series of sin d and cos d - 1 to d^7 and d^8 (truncation below 1e-19). Each
# result is within 2^-52 (one ulp of 1) of math.cos / math.sin in absolute terms
# (tests/test_urdf_robot.py; measured 1.1e-16), which is what a rotation's entries need, so
# the kernels change by round-off only. |x| > 4 pi (rare: a continuous joint wound twice) and
# NaN take math.cos / math.sin.
_TRIG_K = 402  # grid points k = -402 .. 402: |x| <= 402 / 32 = 12.56 > 4 pi
_TRIG = np.empty(2 * (2 * _TRIG_K + 1))
_TRIG[0::2] = np.cos(np.arange(-_TRIG_K, _TRIG_K + 1) / 32.0)
_TRIG[1::2] = np.sin(np.arange(-_TRIG_K, _TRIG_K + 1) / 32.0)


@njit(cache=True, error_model="numpy", fastmath=_FAST, inline="always")
def cos_sin(x):
    """(cos x, sin x) by angle addition on a table (see above), within 2^-52 of libm's."""
    t = x * 32.0
    if not abs(t) < _TRIG_K:  # also NaN
        return math.cos(x), math.sin(x)
    k = math.floor(t + 0.5)
    d = x - k * 0.03125  # exact
    d2 = d * d
    sd = d * (1.0 - d2 * (1.0 / 6.0) * (1.0 - d2 * (1.0 / 20.0) * (1.0 - d2 * (1.0 / 42.0))))
    cm = -0.5 * d2 * (1.0 - d2 * (1.0 / 12.0) * (1.0 - d2 * (1.0 / 30.0)
                                                  * (1.0 - d2 * (1.0 / 56.0))))
    i = 2 * (int(k) + _TRIG_K)
    ck, sk = _TRIG[i], _TRIG[i + 1]
    return ck + (ck * cm - sk * sd), sk + (sk * cm + ck * sd)


# --- small vector algebra on tuples --------------------------------------------------------

@njit(cache=True, error_model="numpy", fastmath=_FAST, inline="always")
def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(cache=True, error_model="numpy", fastmath=_FAST, inline="always")
def _motion_cross(w0, w1, w2, v0, v1, v2, a0, a1, a2, l0, l1, l2):
    """(w, v) x (a, l) = (w x a, w x l + v x a): derivative of a motion fixed in a body
    moving with (w, v)."""
    c0, c1, c2 = _cross(w0, w1, w2, a0, a1, a2)
    d0, d1, d2 = _cross(w0, w1, w2, l0, l1, l2)
    e0, e1, e2 = _cross(v0, v1, v2, a0, a1, a2)
    return c0, c1, c2, d0 + e0, d1 + e1, d2 + e2


@njit(cache=True, error_model="numpy", fastmath=_FAST, inline="always")
def _force_cross(w0, w1, w2, v0, v1, v2, n0, n1, n2, f0, f1, f2):
    """(w, v) x* (n, f) = (w x n + v x f, w x f)."""
    c0, c1, c2 = _cross(w0, w1, w2, n0, n1, n2)
    d0, d1, d2 = _cross(v0, v1, v2, f0, f1, f2)
    e0, e1, e2 = _cross(w0, w1, w2, f0, f1, f2)
    return c0 + d0, c1 + d1, c2 + d2, e0, e1, e2


@njit(cache=True, error_model="numpy", fastmath=_FAST, inline="always")
def _apply_inertia(I, o, w0, w1, w2, v0, v1, v2):
    """I (w, v) = (Ibar w + h x v, m v - h x w) for the 10 numbers at I[o:o+10]:
    m, h (3), Ibar (xx, xy, yy, xz, yz, zz)."""
    m = I[o]
    h0, h1, h2 = I[o + 1], I[o + 2], I[o + 3]
    ixx, ixy, iyy, ixz, iyz, izz = I[o + 4], I[o + 5], I[o + 6], I[o + 7], I[o + 8], I[o + 9]
    c0, c1, c2 = _cross(h0, h1, h2, v0, v1, v2)
    d0, d1, d2 = _cross(h0, h1, h2, w0, w1, w2)
    return (ixx * w0 + ixy * w1 + ixz * w2 + c0,
            ixy * w0 + iyy * w1 + iyz * w2 + c1,
            ixz * w0 + iyz * w1 + izz * w2 + c2,
            m * v0 - d0, m * v1 - d1, m * v2 - d2)


# --- forward kinematics ---------------------------------------------------------------------

@njit(cache=True, error_model="numpy", fastmath=_FAST)
def forward_kinematics(c, q, kin):
    """World pose of every joint frame, their motion subspaces and the tool frame, into
    kin (arrays; the kernels call `_fk` on pointers)."""
    w = _scratch()
    _fk(_data(c), _vec(q, w, _IN_Q), _data(kin))


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _fk(c, q, kin):
    """forward_kinematics on pointers."""
    n = int(c[C_N])
    w = _scratch()
    for j in range(n):  # independent of the chain below: their latencies overlap
        w[2 * j], w[2 * j + 1] = cos_sin(q[j])
    for j in range(n):
        cj = C_JOINTS + C_STRIDE * j
        kj = K_JOINTS + K_STRIDE * j
        if j == 0:
            p00, p01, p02, p10, p11, p12, p20, p21, p22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
            po0, po1, po2 = 0.0, 0.0, 0.0
        else:
            kp = kj - K_STRIDE
            p00, p01, p02 = kin[kp], kin[kp + 1], kin[kp + 2]
            p10, p11, p12 = kin[kp + 3], kin[kp + 4], kin[kp + 5]
            p20, p21, p22 = kin[kp + 6], kin[kp + 7], kin[kp + 8]
            po0, po1, po2 = kin[kp + K_O], kin[kp + K_O + 1], kin[kp + K_O + 2]
        # Rt = P Rp, ot = o_p + P tp
        r = cj + J_ROT
        place = c[cj + J_PLACE]
        if place == PLACE_X:  # Rp = [[1, 0, 0], [0, r11, r12], [0, r21, r22]]
            a00, a10, a20 = p00, p10, p20
            a01 = p01 * c[r + 4] + p02 * c[r + 7]
            a11 = p11 * c[r + 4] + p12 * c[r + 7]
            a21 = p21 * c[r + 4] + p22 * c[r + 7]
            a02 = p01 * c[r + 5] + p02 * c[r + 8]
            a12 = p11 * c[r + 5] + p12 * c[r + 8]
            a22 = p21 * c[r + 5] + p22 * c[r + 8]
        elif place == PLACE_Y:  # [[r00, 0, r02], [0, 1, 0], [r20, 0, r22]]
            a01, a11, a21 = p01, p11, p21
            a00 = p00 * c[r] + p02 * c[r + 6]
            a10 = p10 * c[r] + p12 * c[r + 6]
            a20 = p20 * c[r] + p22 * c[r + 6]
            a02 = p00 * c[r + 2] + p02 * c[r + 8]
            a12 = p10 * c[r + 2] + p12 * c[r + 8]
            a22 = p20 * c[r + 2] + p22 * c[r + 8]
        elif place == PLACE_Z:  # [[r00, r01, 0], [r10, r11, 0], [0, 0, 1]]
            a02, a12, a22 = p02, p12, p22
            a00 = p00 * c[r] + p01 * c[r + 3]
            a10 = p10 * c[r] + p11 * c[r + 3]
            a20 = p20 * c[r] + p21 * c[r + 3]
            a01 = p00 * c[r + 1] + p01 * c[r + 4]
            a11 = p10 * c[r + 1] + p11 * c[r + 4]
            a21 = p20 * c[r + 1] + p21 * c[r + 4]
        elif place == PLACE_IDENTITY:
            a00, a01, a02, a10, a11, a12, a20, a21, a22 = p00, p01, p02, p10, p11, p12, p20, p21, p22
        else:
            a00 = p00 * c[r] + p01 * c[r + 3] + p02 * c[r + 6]
            a01 = p00 * c[r + 1] + p01 * c[r + 4] + p02 * c[r + 7]
            a02 = p00 * c[r + 2] + p01 * c[r + 5] + p02 * c[r + 8]
            a10 = p10 * c[r] + p11 * c[r + 3] + p12 * c[r + 6]
            a11 = p10 * c[r + 1] + p11 * c[r + 4] + p12 * c[r + 7]
            a12 = p10 * c[r + 2] + p11 * c[r + 5] + p12 * c[r + 8]
            a20 = p20 * c[r] + p21 * c[r + 3] + p22 * c[r + 6]
            a21 = p20 * c[r + 1] + p21 * c[r + 4] + p22 * c[r + 7]
            a22 = p20 * c[r + 2] + p21 * c[r + 5] + p22 * c[r + 8]
        t0, t1, t2 = c[cj + J_POS], c[cj + J_POS + 1], c[cj + J_POS + 2]
        o0 = po0 + p00 * t0 + p01 * t1 + p02 * t2
        o1 = po1 + p10 * t0 + p11 * t1 + p12 * t2
        o2 = po2 + p20 * t0 + p21 * t1 + p22 * t2
        ax, ay, az = c[cj + J_AXIS], c[cj + J_AXIS + 1], c[cj + J_AXIS + 2]
        typ = c[cj + J_TYPE]
        if typ == REVOLUTE_Z:  # the axis is exactly +-e_z: its other products are 0
            z0, z1, z2 = a02 * az, a12 * az, a22 * az
        elif typ == REVOLUTE_X:
            z0, z1, z2 = a00 * ax, a10 * ax, a20 * ax
        elif typ == REVOLUTE_Y:
            z0, z1, z2 = a01 * ay, a11 * ay, a21 * ay
        else:
            z0 = a00 * ax + a01 * ay + a02 * az
            z1 = a10 * ax + a11 * ay + a12 * az
            z2 = a20 * ax + a21 * ay + a22 * az
        qj = q[j]
        if typ != PRISMATIC:
            cq, sq = w[2 * j], w[2 * j + 1]
            if typ == REVOLUTE:
                # R = Rt Rot(a, q) = cos Rt + sin [z]x Rt + (1 - cos) z a^T, column by column
                u = 1.0 - cq
                x0, x1, x2 = _cross(z0, z1, z2, a00, a10, a20)
                b00, b10, b20 = (cq * a00 + sq * x0 + u * z0 * ax, cq * a10 + sq * x1 + u * z1 * ax,
                                 cq * a20 + sq * x2 + u * z2 * ax)
                x0, x1, x2 = _cross(z0, z1, z2, a01, a11, a21)
                b01, b11, b21 = (cq * a01 + sq * x0 + u * z0 * ay, cq * a11 + sq * x1 + u * z1 * ay,
                                 cq * a21 + sq * x2 + u * z2 * ay)
                x0, x1, x2 = _cross(z0, z1, z2, a02, a12, a22)
                b02, b12, b22 = (cq * a02 + sq * x0 + u * z0 * az, cq * a12 + sq * x1 + u * z1 * az,
                                 cq * a22 + sq * x2 + u * z2 * az)
            elif typ == REVOLUTE_X:  # about +-x: columns 1 and 2 turn
                sq *= ax
                b00, b10, b20 = a00, a10, a20
                b01, b11, b21 = cq * a01 + sq * a02, cq * a11 + sq * a12, cq * a21 + sq * a22
                b02, b12, b22 = cq * a02 - sq * a01, cq * a12 - sq * a11, cq * a22 - sq * a21
            elif typ == REVOLUTE_Y:
                sq *= ay
                b01, b11, b21 = a01, a11, a21
                b00, b10, b20 = cq * a00 - sq * a02, cq * a10 - sq * a12, cq * a20 - sq * a22
                b02, b12, b22 = cq * a02 + sq * a00, cq * a12 + sq * a10, cq * a22 + sq * a20
            else:  # REVOLUTE_Z
                sq *= az
                b02, b12, b22 = a02, a12, a22
                b00, b10, b20 = cq * a00 + sq * a01, cq * a10 + sq * a11, cq * a20 + sq * a21
                b01, b11, b21 = cq * a01 - sq * a00, cq * a11 - sq * a10, cq * a21 - sq * a20
            l0, l1, l2 = _cross(o0, o1, o2, z0, z1, z2)
            kin[kj + K_SA], kin[kj + K_SA + 1], kin[kj + K_SA + 2] = z0, z1, z2
            kin[kj + K_SL], kin[kj + K_SL + 1], kin[kj + K_SL + 2] = l0, l1, l2
        else:
            b00, b01, b02, b10, b11, b12, b20, b21, b22 = a00, a01, a02, a10, a11, a12, a20, a21, a22
            o0 += z0 * qj
            o1 += z1 * qj
            o2 += z2 * qj
            kin[kj + K_SA], kin[kj + K_SA + 1], kin[kj + K_SA + 2] = 0.0, 0.0, 0.0
            kin[kj + K_SL], kin[kj + K_SL + 1], kin[kj + K_SL + 2] = z0, z1, z2
        kin[kj], kin[kj + 1], kin[kj + 2] = b00, b01, b02
        kin[kj + 3], kin[kj + 4], kin[kj + 5] = b10, b11, b12
        kin[kj + 6], kin[kj + 7], kin[kj + 8] = b20, b21, b22
        kin[kj + K_O], kin[kj + K_O + 1], kin[kj + K_O + 2] = o0, o1, o2
    kin[K_IW_VALID] = 0.0
    # the tool frame: R_t = R_k Rf, p_t = o_k + R_k tf
    kj = K_JOINTS + K_STRIDE * int(c[C_TOOL_JOINT])
    for a in range(3):
        for b in range(3):
            kin[K_TOOL_R + 3 * a + b] = (kin[kj + 3 * a] * c[C_TOOL_R + b]
                                         + kin[kj + 3 * a + 1] * c[C_TOOL_R + 3 + b]
                                         + kin[kj + 3 * a + 2] * c[C_TOOL_R + 6 + b])
        kin[K_TOOL_P + a] = kin[kj + K_O + a] + (kin[kj + 3 * a] * c[C_TOOL_T]
                                                 + kin[kj + 3 * a + 1] * c[C_TOOL_T + 1]
                                                 + kin[kj + 3 * a + 2] * c[C_TOOL_T + 2])
    for j in range(n):
        kin[K_Q + j] = q[j]


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def forward_kinematics_if_new(c_, kin_, q_):
    """forward_kinematics unless kin holds it for q already (arrays)."""
    w = _scratch()
    _ensure(_data(c_), _data(kin_), _vec(q_, w, _IN_Q))


@njit(cache=True, error_model="numpy", fastmath=_FAST, inline="always")
def _ensure(c, kin, q):
    """kin computed for this q (recomputed if it holds another configuration)."""
    n = int(c[C_N])
    for j in range(n):
        if kin[K_Q + j] != q[j]:
            _fk(c, q, kin)
            return


# --- world link inertias ------------------------------------------------------------------

@njit(cache=True, error_model="numpy", fastmath=_FAST, inline="always")
def _world_inertias(c, kin, p, n, w):
    """Each link's inertia at O in world axes (m, h, Ibar) into w[_I + 10 j], from its
    dynamic parameters in its joint frame: h' = R h_l, Ibar_o = R Ibar_l R^T, then the
    shift from o to O: Ibar_O = Ibar_o + m (|o|^2 1 - o o^T) - (h' o^T + o h'^T)
    + 2 (o . h') 1, h_O = h' + m o."""
    for j in range(n):
        kj = K_JOINTS + K_STRIDE * j
        pj = 10 * j
        m = p[pj]
        hl0, hl1, hl2 = p[pj + 1], p[pj + 2], p[pj + 3]
        lxx, lxy, lyy, lxz, lyz, lzz = p[pj + 4], p[pj + 5], p[pj + 6], p[pj + 7], p[pj + 8], p[pj + 9]
        r00, r01, r02 = kin[kj], kin[kj + 1], kin[kj + 2]
        r10, r11, r12 = kin[kj + 3], kin[kj + 4], kin[kj + 5]
        r20, r21, r22 = kin[kj + 6], kin[kj + 7], kin[kj + 8]
        o0, o1, o2 = kin[kj + K_O], kin[kj + K_O + 1], kin[kj + K_O + 2]
        h0 = r00 * hl0 + r01 * hl1 + r02 * hl2
        h1 = r10 * hl0 + r11 * hl1 + r12 * hl2
        h2 = r20 * hl0 + r21 * hl1 + r22 * hl2
        # T = R Ibar_l
        t00 = r00 * lxx + r01 * lxy + r02 * lxz
        t01 = r00 * lxy + r01 * lyy + r02 * lyz
        t02 = r00 * lxz + r01 * lyz + r02 * lzz
        t10 = r10 * lxx + r11 * lxy + r12 * lxz
        t11 = r10 * lxy + r11 * lyy + r12 * lyz
        t12 = r10 * lxz + r11 * lyz + r12 * lzz
        t20 = r20 * lxx + r21 * lxy + r22 * lxz
        t21 = r20 * lxy + r21 * lyy + r22 * lyz
        t22 = r20 * lxz + r21 * lyz + r22 * lzz
        oo = o0 * o0 + o1 * o1 + o2 * o2
        oh = o0 * h0 + o1 * h1 + o2 * h2
        d = m * oo + 2.0 * oh
        i = _I + 10 * j
        w[i] = m
        w[i + 1] = h0 + m * o0
        w[i + 2] = h1 + m * o1
        w[i + 3] = h2 + m * o2
        w[i + 4] = t00 * r00 + t01 * r01 + t02 * r02 + d - m * o0 * o0 - 2.0 * h0 * o0
        w[i + 5] = t00 * r10 + t01 * r11 + t02 * r12 - m * o0 * o1 - h0 * o1 - o0 * h1
        w[i + 6] = t10 * r10 + t11 * r11 + t12 * r12 + d - m * o1 * o1 - 2.0 * h1 * o1
        w[i + 7] = t00 * r20 + t01 * r21 + t02 * r22 - m * o0 * o2 - h0 * o2 - o0 * h2
        w[i + 8] = t10 * r20 + t11 * r21 + t12 * r22 - m * o1 * o2 - h1 * o2 - o1 * h2
        w[i + 9] = t20 * r20 + t21 * r21 + t22 * r22 + d - m * o2 * o2 - 2.0 * h2 * o2


@njit(cache=True, error_model="numpy", fastmath=_FAST, inline="always")
def _link_inertias(c, kin, p, n, w, remember=True):
    """_world_inertias, reused from kin when it holds them for these parameters (H and N
    at one q and p, as the observer asks for them); True if reused. remember=False: what
    is computed is not stored in kin (a caller whose configuration no later kernel asks
    for: the plant's RK4 stages), which keeps what kin holds."""
    m = 10 * n
    ok = kin[K_IW_VALID] == 1.0
    if ok:
        for e in range(m):
            if kin[K_P + e] != p[e]:
                ok = False
                break
    if ok:
        for e in range(m):
            w[_I + e] = kin[K_IW + e]
    else:
        _world_inertias(c, kin, p, n, w)
        if not remember:
            return ok
        for e in range(m):
            kin[K_P + e] = p[e]
            kin[K_IW + e] = w[_I + e]
        kin[K_IW_VALID] = 1.0
        kin[K_H_VALID] = 0.0  # H was for other parameters
    return ok


@njit(cache=True, error_model="numpy", fastmath=_FAST, inline="always")
def _velocities(kin, qd, n, w, off):
    """V_j = V_(j-1) + S_j qd_j into w[off + 6 j : off + 6 j + 6]."""
    v0 = v1 = v2 = v3 = v4 = v5 = 0.0
    for j in range(n):
        kj = K_JOINTS + K_STRIDE * j + K_SA
        s = qd[j]
        v0 += kin[kj] * s
        v1 += kin[kj + 1] * s
        v2 += kin[kj + 2] * s
        v3 += kin[kj + 3] * s
        v4 += kin[kj + 4] * s
        v5 += kin[kj + 5] * s
        o = off + 6 * j
        w[o], w[o + 1], w[o + 2], w[o + 3], w[o + 4], w[o + 5] = v0, v1, v2, v3, v4, v5


# --- the kernels --------------------------------------------------------------------------

@njit(cache=True, error_model="numpy", fastmath=_FAST)
def tool_pose(c_, kin_, q_, x):
    """x (12,): the tool point p (world, m), then the tool frame's rotation R (row-major,
    tool frame -> world)."""
    w = _scratch()
    c, kin, q = _data(c_), _data(kin_), _vec(q_, w, _IN_Q)
    _ensure(c, kin, q)
    for a in range(3):
        x[a] = kin[K_TOOL_P + a]
    for a in range(9):
        x[3 + a] = kin[K_TOOL_R + a]


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def jacobian(c_, kin_, q_, J):
    """J (6, n): (v, w) of the tool point = J qd, world axes (Pinocchio's frame Jacobian
    LOCAL_WORLD_ALIGNED at the tool point); columns after the tool's joint are zero."""
    w = _scratch()
    c, kin, q = _data(c_), _data(kin_), _vec(q_, w, _IN_Q)
    Jr, Jc = _strides(J)
    _ensure(c, kin, q)
    _jacobian_into(c, kin, int(c[C_N]), _data(J), Jr, Jc)


@njit(cache=True, error_model="numpy", fastmath=_FAST, inline="always")
def _jacobian_into(c, kin, n, Jp, Jr, Jc):
    """The tool Jacobian (see jacobian) into Jp with strides (Jr, Jc)."""
    k = int(c[C_TOOL_JOINT])
    px, py, pz = kin[K_TOOL_P], kin[K_TOOL_P + 1], kin[K_TOOL_P + 2]
    for j in range(n):
        if j > k:
            for r in range(6):
                Jp[r * Jr + j * Jc] = 0.0
            continue
        kj = K_JOINTS + K_STRIDE * j
        a0, a1, a2 = kin[kj + K_SA], kin[kj + K_SA + 1], kin[kj + K_SA + 2]
        e0, e1, e2 = _cross(a0, a1, a2, px, py, pz)
        Jp[0 * Jr + j * Jc] = kin[kj + K_SL] + e0
        Jp[1 * Jr + j * Jc] = kin[kj + K_SL + 1] + e1
        Jp[2 * Jr + j * Jc] = kin[kj + K_SL + 2] + e2
        Jp[3 * Jr + j * Jc] = a0
        Jp[4 * Jr + j * Jc] = a1
        Jp[5 * Jr + j * Jc] = a2


@njit(cache=True, error_model="numpy", fastmath=_FAST, inline="always")
def _jacobian_dot_columns(c, kin, qd, n, w, Jdp, Jdr, Jdc, want_matrix, have_velocities=False):
    """dJ/dt column by column (into Jd if want_matrix); returns Jdot qd (6 floats):
    dS_j/dt = V_j x S_j; column j of J at the point p is (s_l + s_a x p, s_a), so its
    derivative is (ds_l + ds_a x p + s_a x pdot, ds_a), pdot = v_k + w_k x p.
    have_velocities: w[_V] already holds the link velocities along qd."""
    k = int(c[C_TOOL_JOINT])
    if not have_velocities:
        _velocities(kin, qd, n, w, _V)
    px, py, pz = kin[K_TOOL_P], kin[K_TOOL_P + 1], kin[K_TOOL_P + 2]
    vk = _V + 6 * k
    e0, e1, e2 = _cross(w[vk], w[vk + 1], w[vk + 2], px, py, pz)
    pd0, pd1, pd2 = w[vk + 3] + e0, w[vk + 4] + e1, w[vk + 5] + e2
    a0 = a1 = a2 = a3 = a4 = a5 = 0.0
    for j in range(n):
        if j > k:
            if want_matrix:
                for r in range(6):
                    Jdp[r * Jdr + j * Jdc] = 0.0
            continue
        kj = K_JOINTS + K_STRIDE * j
        vj = _V + 6 * j
        sa0, sa1, sa2 = kin[kj + K_SA], kin[kj + K_SA + 1], kin[kj + K_SA + 2]
        d0, d1, d2, d3, d4, d5 = _motion_cross(
            w[vj], w[vj + 1], w[vj + 2], w[vj + 3], w[vj + 4], w[vj + 5],
            sa0, sa1, sa2, kin[kj + K_SL], kin[kj + K_SL + 1], kin[kj + K_SL + 2])
        f0, f1, f2 = _cross(d0, d1, d2, px, py, pz)
        g0, g1, g2 = _cross(sa0, sa1, sa2, pd0, pd1, pd2)
        c0, c1, c2 = d3 + f0 + g0, d4 + f1 + g1, d5 + f2 + g2
        s = qd[j]
        a0 += c0 * s
        a1 += c1 * s
        a2 += c2 * s
        a3 += d0 * s
        a4 += d1 * s
        a5 += d2 * s
        if want_matrix:
            Jdp[0 * Jdr + j * Jdc], Jdp[1 * Jdr + j * Jdc], Jdp[2 * Jdr + j * Jdc] = c0, c1, c2
            Jdp[3 * Jdr + j * Jdc], Jdp[4 * Jdr + j * Jdc], Jdp[5 * Jdr + j * Jdc] = d0, d1, d2
    return a0, a1, a2, a3, a4, a5


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def jacobian_dot(c_, kin_, q_, qd_, Jd):
    """dJ/dt (6, n) along qd."""
    w = _scratch()
    c, kin, q, qd = _data(c_), _data(kin_), _vec(q_, w, _IN_Q), _vec(qd_, w, _IN_QD)
    Jdp = _data(Jd)
    Jdr, Jdc = _strides(Jd)
    _ensure(c, kin, q)
    _jacobian_dot_columns(c, kin, qd, int(c[C_N]), w, Jdp, Jdr, Jdc, True)


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def jacobian_dot_qd(c_, kin_, q_, qd_, a):
    """Jdot qd (6,): the tool point's classical acceleration (and the angular one) at
    qdd = 0."""
    w = _scratch()
    c, kin, q, qd = _data(c_), _data(kin_), _vec(q_, w, _IN_Q), _vec(qd_, w, _IN_QD)
    _ensure(c, kin, q)
    a[0], a[1], a[2], a[3], a[4], a[5] = _jacobian_dot_columns(c, kin, qd, int(c[C_N]), w,
                                                               w, 0, 0, False)


@njit(cache=True, error_model="numpy", inline="always")
def drive_layout(c, n):
    """(offset of the armatures in p or -1, offset of the Coulomb frictions or -1, v_s):
    after the 11 n inertial and viscous parameters, armature first, as declared."""
    d = C_JOINTS + C_STRIDE * n
    o = 11 * n
    arm = -1
    if c[d + D_ARMATURE] != 0.0:
        arm = o
        o += n
    coulomb = -1
    if c[d + D_COULOMB] != 0.0:
        coulomb = o
    return arm, coulomb, c[d + D_SPEED]


@njit(cache=True, error_model="numpy", inline="always")
def _add_armature(c, n, p, Hp, Hr, Hc):
    """H += diag(a) where the chain declares armatures (after the CRBA: the H that kin
    keeps is the links' alone, whatever the armatures)."""
    arm, _, _ = drive_layout(c, n)
    if arm >= 0:
        for j in range(n):
            Hp[j * Hr + j * Hc] += p[arm + j]


@njit(cache=True, error_model="numpy", inline="always")
def _add_drive_forces(c, n, p, qd, N):
    """N += D qd, and f tanh(qd / v_s) where the chain declares Coulomb friction."""
    for j in range(n):
        N[j] += p[10 * n + j] * qd[j]
    _, coulomb, speed = drive_layout(c, n)
    if coulomb >= 0:
        for j in range(n):
            N[j] += p[coulomb + j] * math.tanh(qd[j] / speed)


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def inertia(c_, kin_, q_, p_, H):
    """H(q) (n, n) by the composite-rigid-body algorithm: H_ij = S_i . (I^c_j S_j) for
    i <= j, I^c_j = sum_(k >= j) I_k (world coordinates at O)."""
    w = _scratch()
    c, kin, q, p = _data(c_), _data(kin_), _vec(q_, w, _IN_Q), _vec(p_, w, _IN_P)
    Hp = _data(H)
    Hr, Hc = _strides(H)
    _ensure(c, kin, q)
    n = int(c[C_N])
    _crba(kin, n, w, _link_inertias(c, kin, p, n, w), Hp, Hr, Hc)
    _add_armature(c, n, p, Hp, Hr, Hc)


@njit(cache=True, error_model="numpy", fastmath=_FAST, inline="always")
def _crba(kin, n, w, reused, Hp, Hr, Hc, remember=True):
    """H into Hp (strides Hr, Hc) from the link inertias in w[_I] (made composite there),
    or copied from kin when it holds H for them (`reused`: _link_inertias found them);
    remember: also store it in kin (for the parameters _link_inertias stored)."""
    if reused and kin[K_H_VALID] == 1.0:
        for i in range(n):
            for j in range(n):
                Hp[i * Hr + j * Hc] = kin[K_H + i * n + j]
        return
    for j in range(n - 2, -1, -1):  # composite inertias, in place
        for e in range(10):
            w[_I + 10 * j + e] += w[_I + 10 * (j + 1) + e]
    for j in range(n):
        kj = K_JOINTS + K_STRIDE * j + K_SA
        f0, f1, f2, f3, f4, f5 = _apply_inertia(w, _I + 10 * j, kin[kj], kin[kj + 1], kin[kj + 2],
                                                kin[kj + 3], kin[kj + 4], kin[kj + 5])
        for i in range(j + 1):
            ki = K_JOINTS + K_STRIDE * i + K_SA
            h = (kin[ki] * f0 + kin[ki + 1] * f1 + kin[ki + 2] * f2
                 + kin[ki + 3] * f3 + kin[ki + 4] * f4 + kin[ki + 5] * f5)
            Hp[i * Hr + j * Hc] = h
            Hp[j * Hr + i * Hc] = h
            if remember:
                kin[K_H + i * n + j] = h
                kin[K_H + j * n + i] = h
    if remember:
        kin[K_H_VALID] = 1.0


@njit(cache=True, error_model="numpy", fastmath=_FAST, inline="always")
def _backward(kin, w, n, tau, add):
    """Newton-Euler's backward pass: tau_j = S_j . sum_(k >= j) F_k (or tau_j += it, `add`)
    for the link wrenches F_k at O, world axes, in w[_F + 6 k]."""
    f0 = f1 = f2 = f3 = f4 = f5 = 0.0
    for j in range(n - 1, -1, -1):
        f = _F + 6 * j
        f0 += w[f]
        f1 += w[f + 1]
        f2 += w[f + 2]
        f3 += w[f + 3]
        f4 += w[f + 4]
        f5 += w[f + 5]
        kj = K_JOINTS + K_STRIDE * j + K_SA
        t = (kin[kj] * f0 + kin[kj + 1] * f1 + kin[kj + 2] * f2
             + kin[kj + 3] * f3 + kin[kj + 4] * f4 + kin[kj + 5] * f5)
        if add:
            tau[j] += t
        else:
            tau[j] = t


@njit(cache=True, error_model="numpy", fastmath=_FAST, inline="always")
def _rnea(c, kin, qd, p, n, w, tau, with_velocity, have_inertias=False):
    """tau = C(q, qd) qd + g(q) (with_velocity) or g(q), by Newton-Euler at qdd = 0;
    the link velocities along qd are left in w[_V]. have_inertias: w[_I] holds the link
    inertias already."""
    g0, g1, g2 = c[C_GRAVITY], c[C_GRAVITY + 1], c[C_GRAVITY + 2]
    if not have_inertias:
        _link_inertias(c, kin, p, n, w)
    a0 = a1 = a2 = 0.0
    a3, a4, a5 = -g0, -g1, -g2  # the base accelerates upwards: gravity
    if with_velocity:
        _velocities(kin, qd, n, w, _V)
    for j in range(n):
        i = _I + 10 * j
        f = _F + 6 * j
        if with_velocity:
            kj = K_JOINTS + K_STRIDE * j + K_SA
            vj = _V + 6 * j
            v0, v1, v2, v3, v4, v5 = w[vj], w[vj + 1], w[vj + 2], w[vj + 3], w[vj + 4], w[vj + 5]
            d0, d1, d2, d3, d4, d5 = _motion_cross(v0, v1, v2, v3, v4, v5, kin[kj], kin[kj + 1],
                                                   kin[kj + 2], kin[kj + 3], kin[kj + 4],
                                                   kin[kj + 5])
            s = qd[j]
            a0 += d0 * s
            a1 += d1 * s
            a2 += d2 * s
            a3 += d3 * s
            a4 += d4 * s
            a5 += d5 * s
            m0, m1, m2, m3, m4, m5 = _apply_inertia(w, i, v0, v1, v2, v3, v4, v5)
            x0, x1, x2, x3, x4, x5 = _force_cross(v0, v1, v2, v3, v4, v5, m0, m1, m2, m3, m4, m5)
        else:
            x0 = x1 = x2 = x3 = x4 = x5 = 0.0
        e0, e1, e2, e3, e4, e5 = _apply_inertia(w, i, a0, a1, a2, a3, a4, a5)
        w[f], w[f + 1], w[f + 2] = e0 + x0, e1 + x1, e2 + x2
        w[f + 3], w[f + 4], w[f + 5] = e3 + x3, e4 + x4, e5 + x5
    _backward(kin, w, n, tau, False)


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def nonlinear_forces(c_, kin_, q_, qd_, p_, N):
    """N = C(q, qd) qd + D qd + g(q) (n,), eq. (11), by Newton-Euler at qdd = 0."""
    w = _scratch()
    c, kin, q, qd = _data(c_), _data(kin_), _vec(q_, w, _IN_Q), _vec(qd_, w, _IN_QD)
    p = _vec(p_, w, _IN_P)
    _ensure(c, kin, q)
    n = int(c[C_N])
    _rnea(c, kin, qd, p, n, w, N, True)
    _add_drive_forces(c, n, p, qd, N)


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def contact_terms(c_, kin_, q_, qd_, p_, x, H, N, J, jdqd):
    """tool_pose into x, inertia into H, nonlinear_forces into N, jacobian into J and
    jacobian_dot_qd into jdqd at (q, qd), in one pass (robots.interface.contact_terms):
    the link inertias once, the link velocities once for Newton-Euler and Jdot qd. The same
    numbers as the five kernels."""
    w = _scratch()
    c, kin, q, qd = _data(c_), _data(kin_), _vec(q_, w, _IN_Q), _vec(qd_, w, _IN_QD)
    p = _vec(p_, w, _IN_P)
    _ensure(c, kin, q)
    n = int(c[C_N])
    for a in range(3):
        x[a] = kin[K_TOOL_P + a]
    for a in range(9):
        x[3 + a] = kin[K_TOOL_R + a]
    Jr, Jc = _strides(J)
    _jacobian_into(c, kin, n, _data(J), Jr, Jc)
    # the plant's RK4 stages: stages 2-4 are at configurations nothing else visits, stage 1
    # reads what the observer left at the sample; so nothing is stored (140 + 98 floats)
    reused = _link_inertias(c, kin, p, n, w, False)
    Np = _data(N)
    _rnea(c, kin, qd, p, n, w, Np, True, True)  # before _crba makes w[_I] composite
    _add_drive_forces(c, n, p, qd, Np)
    jdqd[0], jdqd[1], jdqd[2], jdqd[3], jdqd[4], jdqd[5] = _jacobian_dot_columns(
        c, kin, qd, n, w, w, 0, 0, False, True)
    Hr, Hc = _strides(H)
    _crba(kin, n, w, reused, _data(H), Hr, Hc, False)
    _add_armature(c, n, p, _data(H), Hr, Hc)


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def gravity(c_, kin_, q_, p_, g):
    """g(q) (n,)."""
    w = _scratch()
    c, kin, q, p = _data(c_), _data(kin_), _vec(q_, w, _IN_Q), _vec(p_, w, _IN_P)
    _ensure(c, kin, q)
    n = int(c[C_N])
    _rnea(c, kin, q, p, n, w, g, False)


# --- Coriolis matrix and the Slotine-Li regressor --------------------------------------------
# C(q, qd) v is symmetric bilinear in (qd, v) for the Christoffel C (Gamma_ijk = Gamma_ikj),
# and Newton-Euler at qdd = 0 without gravity gives its diagonal C(q, w) w. The symmetric
# bilinear form with that diagonal is unique (polarisation), and Newton-Euler's is:
#     A_k = A_(k-1) + S_k a_k + 1/2 (V_k x S_k v_k + W_k x S_k qd_k)     (A_(-1) = -gravity)
#     F_k = I_k A_k + 1/2 (V_k x* I_k W_k + W_k x* I_k V_k)
#     tau_i = S_i . sum_(k >= i) F_k  =  H a + C(q, qd) v + g
# with V the link velocities along qd and W those along v; for v = qd it is the usual
# Newton-Euler. The regressor takes F_k in the link's joint frame, linear in its 10
# parameters; C's column j is the case v = e_j: W_k = S_j (k >= j), and
# A_k = V_j x S_j + 1/2 S_j x V_k.

@njit(cache=True, error_model="numpy", fastmath=_FAST, inline="always")
def _yi_column(col, a0, a1, a2, l0, l1, l2):
    """Column `col` of the 6 x 10 matrix Y_I(x) with Y_I(x) pi = I x for the motion
    x = (a, l) in the link frame (pi in Pinocchio's order): (moment, force)."""
    if col == 0:
        return 0.0, 0.0, 0.0, l0, l1, l2
    if col == 1:
        return 0.0, -l2, l1, 0.0, a2, -a1
    if col == 2:
        return l2, 0.0, -l0, -a2, 0.0, a0
    if col == 3:
        return -l1, l0, 0.0, a1, -a0, 0.0
    if col == 4:
        return a0, 0.0, 0.0, 0.0, 0.0, 0.0
    if col == 5:
        return a1, a0, 0.0, 0.0, 0.0, 0.0
    if col == 6:
        return 0.0, a1, 0.0, 0.0, 0.0, 0.0
    if col == 7:
        return a2, 0.0, a0, 0.0, 0.0, 0.0
    if col == 8:
        return 0.0, a2, a1, 0.0, 0.0, 0.0
    return 0.0, 0.0, a2, 0.0, 0.0, 0.0


@njit(cache=True, error_model="numpy", fastmath=_FAST, inline="always")
def _to_link(kin, kk, w0, w1, w2, v0, v1, v2):
    """A motion at O in world axes, in joint frame k (at o_k, local axes)."""
    o0, o1, o2 = kin[kk + K_O], kin[kk + K_O + 1], kin[kk + K_O + 2]
    e0, e1, e2 = _cross(w0, w1, w2, o0, o1, o2)
    u0, u1, u2 = v0 + e0, v1 + e1, v2 + e2
    return (kin[kk] * w0 + kin[kk + 3] * w1 + kin[kk + 6] * w2,
            kin[kk + 1] * w0 + kin[kk + 4] * w1 + kin[kk + 7] * w2,
            kin[kk + 2] * w0 + kin[kk + 5] * w1 + kin[kk + 8] * w2,
            kin[kk] * u0 + kin[kk + 3] * u1 + kin[kk + 6] * u2,
            kin[kk + 1] * u0 + kin[kk + 4] * u1 + kin[kk + 7] * u2,
            kin[kk + 2] * u0 + kin[kk + 5] * u1 + kin[kk + 8] * u2)


@njit(cache=True, error_model="numpy", fastmath=_FAST, inline="always")
def _link_terms(kin, kk, k, w, qd, v, a, A0, A1, A2, A3, A4, A5):
    """What link k's 6 x 10 regressor block needs (see regressor), with A (the polarised
    acceleration of link k-1 at O, world) advanced to link k: returns A_k and, in the link
    frame, l, alpha, P (00, 11, 22, 01, 02, 12) and w . w_W."""
    s0, s1, s2 = kin[kk + K_SA], kin[kk + K_SA + 1], kin[kk + K_SA + 2]
    s3, s4, s5 = kin[kk + K_SL], kin[kk + K_SL + 1], kin[kk + K_SL + 2]
    o = _V + 6 * k
    V0, V1, V2, V3, V4, V5 = w[o], w[o + 1], w[o + 2], w[o + 3], w[o + 4], w[o + 5]
    o = _W + 6 * k
    W0, W1, W2, W3, W4, W5 = w[o], w[o + 1], w[o + 2], w[o + 3], w[o + 4], w[o + 5]
    d0, d1, d2, d3, d4, d5 = _motion_cross(V0, V1, V2, V3, V4, V5, s0, s1, s2, s3, s4, s5)
    e0, e1, e2, e3, e4, e5 = _motion_cross(W0, W1, W2, W3, W4, W5, s0, s1, s2, s3, s4, s5)
    hv, hq, ak = 0.5 * v[k], 0.5 * qd[k], a[k]
    A0 += s0 * ak + d0 * hv + e0 * hq
    A1 += s1 * ak + d1 * hv + e1 * hq
    A2 += s2 * ak + d2 * hv + e2 * hq
    A3 += s3 * ak + d3 * hv + e3 * hq
    A4 += s4 * ak + d4 * hv + e4 * hq
    A5 += s5 * ak + d5 * hv + e5 * hq
    al0, al1, al2, x3, x4, x5 = _to_link(kin, kk, A0, A1, A2, A3, A4, A5)
    w0, w1, w2, v3, v4, v5 = _to_link(kin, kk, V0, V1, V2, V3, V4, V5)
    u0, u1, u2, u3, u4, u5 = _to_link(kin, kk, W0, W1, W2, W3, W4, W5)
    # The link's 6 x 10 block in closed form (w, v: V; u: W; alpha, x: A, link frame):
    # m:    (0, l),  l = x + 1/2 (w x v_W + w_W x v)
    # h:    moment -[l]x, force [alpha]x - (w . w_W) 1 + P,  P = sym(w w_W^T)
    # Ibar: moment B_e(alpha) + 1/2 (w x B_e(w_W) + w_W x B_e(w)), force 0
    # (B_e(x): the column of Ibar x for the entry e), projected on a joint axis by _block_row.
    c0, c1, c2 = _cross(w0, w1, w2, u3, u4, u5)
    e0, e1, e2 = _cross(u0, u1, u2, v3, v4, v5)
    l0, l1, l2 = x3 + 0.5 * (c0 + e0), x4 + 0.5 * (c1 + e1), x5 + 0.5 * (c2 + e2)
    P00, P11, P22 = w0 * u0, w1 * u1, w2 * u2
    P01 = 0.5 * (w0 * u1 + u0 * w1)
    P02 = 0.5 * (w0 * u2 + u0 * w2)
    P12 = 0.5 * (w1 * u2 + u1 * w2)
    ww = P00 + P11 + P22
    return (A0, A1, A2, A3, A4, A5, l0, l1, l2, al0, al1, al2, P00, P11, P22, P01, P02, P12,
            ww)


@njit(cache=True, error_model="numpy", fastmath=_FAST, inline="always")
def _block_row(ta0, ta1, ta2, tl0, tl1, tl2, l0, l1, l2, al0, al1, al2, P00, P11, P22, P01,
               P02, P12, ww):
    """The 10 entries t . B_col of a link's regressor block (_link_terms) for the motion
    t = (t_a, t_l) in the link frame (a joint axis, or a sum of them)."""
    # h: l x t_a + t_l x alpha - (w . w_W) t_l + P t_l
    f0, f1, f2 = _cross(l0, l1, l2, ta0, ta1, ta2)
    g0, g1, g2 = _cross(tl0, tl1, tl2, al0, al1, al2)
    # Ibar (xx, xy, yy, xz, yz, zz): t_a . moment column
    return (tl0 * l0 + tl1 * l1 + tl2 * l2,
            f0 + g0 - ww * tl0 + P00 * tl0 + P01 * tl1 + P02 * tl2,
            f1 + g1 - ww * tl1 + P01 * tl0 + P11 * tl1 + P12 * tl2,
            f2 + g2 - ww * tl2 + P02 * tl0 + P12 * tl1 + P22 * tl2,
            ta0 * al0 + ta1 * P02 - ta2 * P01,
            ta0 * (al1 - P02) + ta1 * (al0 + P12) + ta2 * (P00 - P11),
            -ta0 * P12 + ta1 * al1 + ta2 * P01,
            ta0 * (al2 + P01) + ta1 * (P22 - P00) + ta2 * (al0 - P12),
            ta0 * (P11 - P22) + ta1 * (al2 - P01) + ta2 * (al1 + P02),
            ta0 * P12 - ta1 * P02 + ta2 * al2)


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def regressor(c_, kin_, q_, qd_, v_, a_, Y):
    """Slotine-Li regressor Y(q, qd, v, a) (n, n_params), eq. (30):
    Y p = H(q) a + C(q, qd) v + D qd + g(q) (+ diag(a_arm) a + f tanh(qd / v_s) where
    declared), columns in the order of p (robots.urdf)."""
    w = _scratch()
    c, kin, q, qd = _data(c_), _data(kin_), _vec(q_, w, _IN_Q), _vec(qd_, w, _IN_QD)
    v, a = _vec(v_, w, _IN_V), _vec(a_, w, _IN_A)
    Yp = _data(Y)
    Yr, Yc = _strides(Y)
    _ensure(c, kin, q)
    n = int(c[C_N])
    _velocities(kin, qd, n, w, _V)
    _velocities(kin, v, n, w, _W)
    A0, A1, A2 = 0.0, 0.0, 0.0
    A3, A4, A5 = -c[C_GRAVITY], -c[C_GRAVITY + 1], -c[C_GRAVITY + 2]
    for k in range(n):
        kk = K_JOINTS + K_STRIDE * k
        (A0, A1, A2, A3, A4, A5, l0, l1, l2, al0, al1, al2, P00, P11, P22, P01, P02, P12,
         ww) = _link_terms(kin, kk, k, w, qd, v, a, A0, A1, A2, A3, A4, A5)
        for i in range(k + 1):
            ki = K_JOINTS + K_STRIDE * i
            ta0, ta1, ta2, tl0, tl1, tl2 = _to_link(kin, kk, kin[ki + K_SA], kin[ki + K_SA + 1],
                                                    kin[ki + K_SA + 2], kin[ki + K_SL],
                                                    kin[ki + K_SL + 1], kin[ki + K_SL + 2])
            y0, y1, y2, y3, y4, y5, y6, y7, y8, y9 = _block_row(
                ta0, ta1, ta2, tl0, tl1, tl2, l0, l1, l2, al0, al1, al2, P00, P11, P22, P01,
                P02, P12, ww)
            o = i * Yr + 10 * k * Yc
            Yp[o], Yp[o + Yc], Yp[o + 2 * Yc], Yp[o + 3 * Yc], Yp[o + 4 * Yc] = y0, y1, y2, y3, y4
            Yp[o + 5 * Yc], Yp[o + 6 * Yc], Yp[o + 7 * Yc] = y5, y6, y7
            Yp[o + 8 * Yc], Yp[o + 9 * Yc] = y8, y9
        for i in range(k + 1, n):
            for col in range(10):
                Yp[i * Yr + (10 * k + col) * Yc] = 0.0
    for i in range(n):  # viscous friction on the (estimated) velocity, D qd as in eq. (30)
        for j in range(n):
            Yp[i * Yr + (10 * n + j) * Yc] = qd[i] if i == j else 0.0
    arm, coulomb, speed = drive_layout(c, n)
    if arm >= 0:  # the armature's torque a_j qdd_r,j: a diagonal block of a
        for i in range(n):
            for j in range(n):
                Yp[i * Yr + (arm + j) * Yc] = a[i] if i == j else 0.0
    if coulomb >= 0:  # Coulomb friction on the (estimated) velocity: tanh(qd_j / v_s)
        for i in range(n):
            t = math.tanh(qd[i] / speed)
            for j in range(n):
                Yp[i * Yr + (coulomb + j) * Yc] = t if i == j else 0.0


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def regressor_products(c_, kin_, q_, qd_, v_, a_, p_, s_, tau, grad):
    """tau += Y(q, qd, v, a) p (n,) and grad = Y^T s (n_params,), without forming Y: what eqs.
    (31) and (32) need of it (robots.interface.regressor_products). Per link k, with its
    block B_k (_link_terms, link frame): grad's block is B_k^T u_k for the motion
    u_k = sum_(i <= k) s_i S_i (Y's rows i <= k are the joint axes S_i . B_k), and Y p's
    share is the link's wrench B_k pi_k, taken to the world at O and summed from the tip
    as in Newton-Euler: tau_i += S_i . sum_(k >= i) X_k* B_k pi_k. The same sums as the
    explicit products to round-off (other association), in about half their time."""
    w = _scratch()
    c, kin, q, qd = _data(c_), _data(kin_), _vec(q_, w, _IN_Q), _vec(qd_, w, _IN_QD)
    v, a = _vec(v_, w, _IN_V), _vec(a_, w, _IN_A)
    p, s = _vec(p_, w, _IN_P), _vec(s_, w, _Y)
    taup, gp = _data(tau), _data(grad)
    _ensure(c, kin, q)
    n = int(c[C_N])
    _velocities(kin, qd, n, w, _V)
    _velocities(kin, v, n, w, _W)
    A0, A1, A2 = 0.0, 0.0, 0.0
    A3, A4, A5 = -c[C_GRAVITY], -c[C_GRAVITY + 1], -c[C_GRAVITY + 2]
    U0 = U1 = U2 = U3 = U4 = U5 = 0.0
    for k in range(n):
        kk = K_JOINTS + K_STRIDE * k
        (A0, A1, A2, A3, A4, A5, l0, l1, l2, al0, al1, al2, P00, P11, P22, P01, P02, P12,
         ww) = _link_terms(kin, kk, k, w, qd, v, a, A0, A1, A2, A3, A4, A5)
        sk = s[k]
        U0 += kin[kk + K_SA] * sk
        U1 += kin[kk + K_SA + 1] * sk
        U2 += kin[kk + K_SA + 2] * sk
        U3 += kin[kk + K_SL] * sk
        U4 += kin[kk + K_SL + 1] * sk
        U5 += kin[kk + K_SL + 2] * sk
        ta0, ta1, ta2, tl0, tl1, tl2 = _to_link(kin, kk, U0, U1, U2, U3, U4, U5)
        pk = 10 * k
        (gp[pk], gp[pk + 1], gp[pk + 2], gp[pk + 3], gp[pk + 4], gp[pk + 5], gp[pk + 6],
         gp[pk + 7], gp[pk + 8], gp[pk + 9]) = _block_row(
            ta0, ta1, ta2, tl0, tl1, tl2, l0, l1, l2, al0, al1, al2, P00, P11, P22, P01, P02,
            P12, ww)
        # the link's wrench B_k pi_k (moment about o_k, force; link frame), by the columns
        m = p[pk]
        h0, h1, h2 = p[pk + 1], p[pk + 2], p[pk + 3]
        ixx, ixy, iyy, ixz, iyz, izz = (p[pk + 4], p[pk + 5], p[pk + 6], p[pk + 7], p[pk + 8],
                                        p[pk + 9])
        n0, n1, n2 = _cross(h0, h1, h2, l0, l1, l2)
        n0 += (ixx * al0 + ixy * (al1 - P02) - iyy * P12 + ixz * (al2 + P01)
               + iyz * (P11 - P22) + izz * P12)
        n1 += (ixx * P02 + ixy * (al0 + P12) + iyy * al1 + ixz * (P22 - P00)
               + iyz * (al2 - P01) - izz * P02)
        n2 += (-ixx * P01 + ixy * (P00 - P11) + iyy * P01 + ixz * (al0 - P12)
               + iyz * (al1 + P02) + izz * al2)
        g0, g1, g2 = _cross(al0, al1, al2, h0, h1, h2)
        f0 = m * l0 + g0 - ww * h0 + P00 * h0 + P01 * h1 + P02 * h2
        f1 = m * l1 + g1 - ww * h1 + P01 * h0 + P11 * h1 + P12 * h2
        f2 = m * l2 + g2 - ww * h2 + P02 * h0 + P12 * h1 + P22 * h2
        # to world axes at O: f_w = R f, n_O = R n + o x f_w
        F0 = kin[kk] * f0 + kin[kk + 1] * f1 + kin[kk + 2] * f2
        F1 = kin[kk + 3] * f0 + kin[kk + 4] * f1 + kin[kk + 5] * f2
        F2 = kin[kk + 6] * f0 + kin[kk + 7] * f1 + kin[kk + 8] * f2
        x0, x1, x2 = _cross(kin[kk + K_O], kin[kk + K_O + 1], kin[kk + K_O + 2], F0, F1, F2)
        o = _F + 6 * k
        w[o] = kin[kk] * n0 + kin[kk + 1] * n1 + kin[kk + 2] * n2 + x0
        w[o + 1] = kin[kk + 3] * n0 + kin[kk + 4] * n1 + kin[kk + 5] * n2 + x1
        w[o + 2] = kin[kk + 6] * n0 + kin[kk + 7] * n1 + kin[kk + 8] * n2 + x2
        w[o + 3], w[o + 4], w[o + 5] = F0, F1, F2
    _backward(kin, w, n, taup, True)
    for j in range(n):  # viscous friction, D qd: Y's diagonal block qd_j
        taup[j] += p[10 * n + j] * qd[j]
        gp[10 * n + j] = qd[j] * s[j]
    arm, coulomb, speed = drive_layout(c, n)
    if arm >= 0:
        for j in range(n):
            taup[j] += p[arm + j] * a[j]
            gp[arm + j] = a[j] * s[j]
    if coulomb >= 0:
        for j in range(n):
            t = math.tanh(qd[j] / speed)
            taup[j] += p[coulomb + j] * t
            gp[coulomb + j] = t * s[j]


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def coriolis(c_, kin_, q_, qd_, p_, C):
    """C(q, qd) (n, n) in Christoffel form (Hdot - 2 C skew): column j is the bilinear
    Newton-Euler above with v = e_j."""
    w = _scratch()
    c, kin, q, qd = _data(c_), _data(kin_), _vec(q_, w, _IN_Q), _vec(qd_, w, _IN_QD)
    p = _vec(p_, w, _IN_P)
    Cp = _data(C)
    Cr, Cc = _strides(C)
    _ensure(c, kin, q)
    n = int(c[C_N])
    _link_inertias(c, kin, p, n, w)
    _velocities(kin, qd, n, w, _V)
    for k in range(n):  # momenta I_k V_k
        o = _V + 6 * k
        m0, m1, m2, m3, m4, m5 = _apply_inertia(w, _I + 10 * k, w[o], w[o + 1], w[o + 2],
                                                w[o + 3], w[o + 4], w[o + 5])
        o = _A + 6 * k
        w[o], w[o + 1], w[o + 2], w[o + 3], w[o + 4], w[o + 5] = m0, m1, m2, m3, m4, m5
    for j in range(n):
        kj = K_JOINTS + K_STRIDE * j + K_SA
        s0, s1, s2, s3, s4, s5 = kin[kj], kin[kj + 1], kin[kj + 2], kin[kj + 3], kin[kj + 4], \
            kin[kj + 5]
        o = _V + 6 * j
        b0, b1, b2, b3, b4, b5 = _motion_cross(w[o], w[o + 1], w[o + 2], w[o + 3], w[o + 4],
                                               w[o + 5], s0, s1, s2, s3, s4, s5)
        F0 = F1 = F2 = F3 = F4 = F5 = 0.0
        for k in range(n - 1, j - 1, -1):
            o = _V + 6 * k
            V0, V1, V2, V3, V4, V5 = w[o], w[o + 1], w[o + 2], w[o + 3], w[o + 4], w[o + 5]
            e0, e1, e2, e3, e4, e5 = _motion_cross(s0, s1, s2, s3, s4, s5, V0, V1, V2, V3, V4, V5)
            ik = _I + 10 * k
            x0, x1, x2, x3, x4, x5 = _apply_inertia(w, ik, b0 + 0.5 * e0, b1 + 0.5 * e1,
                                                    b2 + 0.5 * e2, b3 + 0.5 * e3,
                                                    b4 + 0.5 * e4, b5 + 0.5 * e5)
            m0, m1, m2, m3, m4, m5 = _apply_inertia(w, ik, s0, s1, s2, s3, s4, s5)
            y0, y1, y2, y3, y4, y5 = _force_cross(V0, V1, V2, V3, V4, V5, m0, m1, m2, m3, m4, m5)
            o = _A + 6 * k
            z0, z1, z2, z3, z4, z5 = _force_cross(s0, s1, s2, s3, s4, s5, w[o], w[o + 1],
                                                  w[o + 2], w[o + 3], w[o + 4], w[o + 5])
            F0 += x0 + 0.5 * (y0 + z0)
            F1 += x1 + 0.5 * (y1 + z1)
            F2 += x2 + 0.5 * (y2 + z2)
            F3 += x3 + 0.5 * (y3 + z3)
            F4 += x4 + 0.5 * (y4 + z4)
            F5 += x5 + 0.5 * (y5 + z5)
            kk = K_JOINTS + K_STRIDE * k + K_SA
            Cp[k * Cr + j * Cc] = (kin[kk] * F0 + kin[kk + 1] * F1 + kin[kk + 2] * F2
                       + kin[kk + 3] * F3 + kin[kk + 4] * F4 + kin[kk + 5] * F5)
        for i in range(j):
            ki = K_JOINTS + K_STRIDE * i + K_SA
            Cp[i * Cr + j * Cc] = (kin[ki] * F0 + kin[ki + 1] * F1 + kin[ki + 2] * F2
                       + kin[ki + 3] * F3 + kin[ki + 4] * F4 + kin[ki + 5] * F5)
