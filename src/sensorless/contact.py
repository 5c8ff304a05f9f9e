"""The compliant unilateral contact of a tool point on a 3-D surface: its force law.

One contact per constraint row (a plane, sphere or cylinder has one, a groove one per
plane). With the gap phi (> 0 off the surface, the constraint value of eq. 2), the
penetration delta = -phi and the tool point's velocity v (world):

    lam  = max(0, k delta + b deltadot)   if delta > 0,   else 0          (normal, N)
    v_t  = v - n (n . v)                                  (tangential velocity)
    f_t  = -(mu lam tanh(|v_t| / v_s) / |v_t| + b_t) v_t  if lam > 0,   else 0

k, b: the normal stiffness (N/m) and damping (N s/m); mu, b_t: the Coulomb coefficient and
the viscous friction (N s/m); v_s: the sliding speed over which the Coulomb force is
smoothed (m/s). |f_t| <= mu lam + b_t |v_t| always, its Coulomb part <= mu lam; below v_s
the smoothed Coulomb force is a stiff viscous one of slope mu lam / v_s (stick as creep).
The force on the tool is lam n + f_t, whose generalised force is J_phi^T lam + J_v^T f_t.

The force is continuous in the state except where the tool reaches the surface moving
into it (delta = 0, deltadot > 0: lam jumps from 0 to b deltadot); lift-off by the damper
(k delta + b deltadot reaching 0 with delta > 0) is a kink. The plant's step (`plant`)
integrates in a fixed mode between these switches, locates them and restarts there.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, error_model="numpy", inline="always")
def normal_force(phi, phi_dot, k, b, mode=0.0):
    """lam = max(0, k delta + b deltadot) with delta = -phi > 0, else 0, N. mode (the
    plant step's, `plantlayout.MODE_*`): 0 this law, 1 the spring-damper unclipped, -1 no
    force."""
    if mode != 0.0:
        return -k * phi - b * phi_dot if mode > 0.0 else 0.0
    if not phi < 0.0:
        return 0.0
    lam = -k * phi - b * phi_dot
    return lam if lam > 0.0 else 0.0


@njit(cache=True, error_model="numpy", inline="always")
def friction_force(lam, n_x, n_y, n_z, v_x, v_y, v_z, mu, b_t, v_s, mode=0.0):
    """f_t (3 floats, N) on the tool: Coulomb (smoothed) and viscous against v_t; 0 off the
    surface (lam = 0, or mode -1; mode 1: in contact whatever lam)."""
    if mode < 0.0 or (mode == 0.0 and not lam > 0.0):
        return 0.0, 0.0, 0.0
    v_n = n_x * v_x + n_y * v_y + n_z * v_z
    t_x, t_y, t_z = v_x - v_n * n_x, v_y - v_n * n_y, v_z - v_n * n_z
    c = b_t
    if mu > 0.0:
        s = math.sqrt(t_x * t_x + t_y * t_y + t_z * t_z)
        # tanh(s / v_s) / s, and its limit 1 / v_s at s = 0 (a still tool)
        c += mu * lam * (math.tanh(s / v_s) / s if s > 1e-3 * v_s else 1.0 / v_s)
    return -c * t_x, -c * t_y, -c * t_z


@njit(cache=True, error_model="numpy")
def contact_force(phi, phi_dot, n, v, k, b, mu, b_t, v_s):
    """(lam, f_x, f_y, f_z): the normal force and the friction force on the tool (N) at
    the gap phi (m), its rate phi_dot (m/s), the unit normal n (3,) and the tool point's
    velocity v (3,, m/s) - the law the plant integrates, for tests and analysis."""
    lam = normal_force(phi, phi_dot, k, b)
    f_x, f_y, f_z = friction_force(lam, n[0], n[1], n[2], v[0], v[1], v[2], mu, b_t, v_s)
    return lam, f_x, f_y, f_z
