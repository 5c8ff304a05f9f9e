"""Named offsets of the plant's parameter array (written by `plant.plant_params`).

[CONTACT] contact model (RIGID / COMPLIANT), [BAUMGARTE] rate a (1/s), [STIFFNESS] k_e
(N/m), [DAMPING] b_e (N s/m), [FRICTION_COEFFICIENT] mu, [VISCOUS] b_t (N s/m),
[FRICTION_VELOCITY] v_s (m/s), [JOINT_COULOMB : JOINT_COULOMB + n] f_c (N m), and
[JOINT_COULOMB + n] w_s (rad/s), the joint friction's smoothing speed, then the drive
effects the model does not have (`config.UnmodelledConfig`): [armature(n) : + n] the
armature a (kg m^2, added to H's diagonal) and [drive_damping(n) : + n] the viscous
damping d (N m s/rad, the torque -d qd). Last, [contact_modes(n) : + 2] the compliant
contact's mode per constraint, written by the plant step only while it integrates across
a switch (`plant.event_step`): MODE_BY_STATE (0, the force law of the state, outside
the step), MODE_ON (the spring-damper unclipped) or MODE_OFF (no force).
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
MODE_BY_STATE, MODE_ON, MODE_OFF = 0.0, 1.0, -1.0
MAX_CONTACTS = 2  # constraints with a mode slot (a groove has 2)


@njit(cache=True)
def friction_speed(n):
    """Offset of w_s for an n-joint arm."""
    return JOINT_COULOMB + n


@njit(cache=True)
def armature(n):
    """Offset of the plant's unmodelled armature (n floats) for an n-joint arm."""
    return JOINT_COULOMB + n + 1


@njit(cache=True)
def drive_damping(n):
    """Offset of the plant's unmodelled viscous damping (n floats) for an n-joint arm."""
    return JOINT_COULOMB + 2 * n + 1


@njit(cache=True, error_model="numpy", inline="always")
def add_unmodelled_drives(params, n, qd, H, a):
    """The unmodelled drives into the plant's equation H qdd = a: H += diag(armature),
    a -= damping qd. A zero entry changes nothing (no addition), so that a plant without
    them gives the same numbers bit for bit."""
    oa = armature(n)
    od = drive_damping(n)
    for j in range(n):
        arm = params[oa + j]
        if arm != 0.0:
            H[j, j] += arm
        d = params[od + j]
        if d != 0.0:
            a[j] -= d * qd[j]


@njit(cache=True)
def contact_modes(n):
    """Offset of the compliant contact's modes (MAX_CONTACTS floats) for an n-joint arm."""
    return JOINT_COULOMB + 3 * n + 1


def size(n: int) -> int:
    """Floats of an n-joint plant's parameter array."""
    return JOINT_COULOMB + 3 * n + 1 + MAX_CONTACTS
