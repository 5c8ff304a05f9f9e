"""Named offsets of the plant's parameter array (written by `plant.plant_params`).

[CONTACT] contact model (RIGID / COMPLIANT), [BAUMGARTE] rate a (1/s), [STIFFNESS] k_e
(N/m), [DAMPING] b_e (N s/m), [FRICTION_COEFFICIENT] mu, [VISCOUS] b_t (N s/m),
[FRICTION_VELOCITY] v_s (m/s), [JOINT_COULOMB : JOINT_COULOMB + n] f_c (N m), and
[JOINT_COULOMB + n] w_s (rad/s), the joint friction's smoothing speed.
"""

from numba import njit

RIGID = 0
COMPLIANT = 1

CONTACT = 0
BAUMGARTE = 1
STIFFNESS = 2
DAMPING = 3
FRICTION_COEFFICIENT = 4
VISCOUS = 5
FRICTION_VELOCITY = 6
JOINT_COULOMB = 7


@njit(cache=True)
def friction_speed(n):
    """Offset of w_s for an n-joint arm."""
    return JOINT_COULOMB + n
