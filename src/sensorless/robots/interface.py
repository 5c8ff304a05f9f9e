"""The robot as the compiled code sees it: generic kernels dispatched on the robot's bundle.

A robot kind's bundle is a namedtuple class (see `kinds`) holding `constants` (its fixed
data: base, link lengths, ...; a size-1 dummy for a closed-form robot); its module
registers implementations of these kernels for it. Every kernel takes `kin = at(robot, q)`
(whatever the robot computes once per configuration: the A465 its sines and cosines; by
default q itself) and q, and writes into its last argument (no allocation):

    inertia(robot, kin, q, p, H)                 H(q) (n, n), symmetric positive definite
    coriolis(robot, kin, q, qd, p, C)            C(q, qd) (n, n), Christoffel form
    gravity(robot, kin, q, p, g)                 g(q) (n,)
    nonlinear_forces(robot, kin, q, qd, p, N)    N = C qd + D qd + g (eq. 11)
    inertia_and_forces(robot, kin, q, qd, p, H, N)   both at once (same numbers)
    regressor(robot, kin, q, qd, v, a, Y)        Y (n, n_params): Y p = H a + C v + D qd + g
    regressor_products(robot, kin, q, qd, v, a, p, s, Y, tau, grad)
                                                 tau += Y p, grad = Y^T s (Y: scratch)
    tool_pose(robot, kin, q, x)                  x (pose_size,): (x, y, orientation) for a
                                                 planar arm; p (3,) then R (3x3 row-major)
    jacobian(robot, kin, q, J)                   J (task_dim, n): planar d tool_pose / dq;
                                                 spatial (v, w) of the tool point (world)
    jacobian_dot(robot, kin, q, qd, Jd)          Jd (task_dim, n) = dJ/dt along qd
    jacobian_dot_qd(robot, kin, q, qd, a)        a (task_dim,) = Jdot qd

A robot declares its task sizes (SPATIAL_INTERFACE): compiled, `task_dim(robot, q)` (rows
of J: 3 planar / A465, 6 spatial) and `pose_size(robot, q)` (3 / 12), constants; in Python,
the attributes `task_dim`, `pose_size` and `spatial` of its model (`task_sizes(robot)`).
Consumers size their Jacobian scratch task_dim * n and their pose scratch pose_size.

and two composite kernels with n-joint defaults built from those, which a closed-form
robot may specialise (the A465 does, on floats):

    free_acceleration(robot, kin, q, qd, tau, p, work, out)   out = H^-1 (tau - N(q, qd))
    force_from_disturbance(robot, surface, kin, q, p, z, work) -> lam
        eq. (25) generalised: u = (J J^T)^-1 J H z over the task rows the arm controls
        (x, y and, for n >= 3, the orientation), lam = J_phi_x u; for a square J this is
        J_phi_x J^-T H z, the paper's formula.
`work` holds at least `work_size(n, task_dim, pose_size)` floats.

The plant (`sensorless.plant`) is two more kernels, dispatched on (robot, surface), with an
n-joint default there and the A465's closed-form specialisation in `crs_a465_plant`:

    contact_acceleration(robot, surface, kin, q, qd, tau, p, params, work, qdd) -> lam
    plant_step(robot, surface, kin, q, qd, tau, p, params, h, work, q_next, qd_next) -> lam
        one RK4 step of length h with tau held; lam at its start (kin = at(robot, q))
"""

from __future__ import annotations

from numba import njit

from ..borrow import borrowed, matrix
from ..kinds import generic, generic_on, implement, inline_into_callers, work_of
from ..linalg import cholesky_in_place, cholesky_solve
from ..surfaces import normal


def work_size(n: int, task_dim: int = 3, pose_size: int = 3) -> int:
    """Floats of scratch the default composite kernels need for an n-joint arm (at least
    what each declares to `kinds.implement`, checked at prepare by `loop.check_scratch`)."""
    return 2 * n * n + (task_dim + 3) * n + pose_size + task_dim * task_dim + task_dim + 24


def task_sizes(robot) -> tuple:
    """(task_dim, pose_size) a robot model declares (3, 3 unless it says otherwise)."""
    return int(getattr(robot, "task_dim", 3)), int(getattr(robot, "pose_size", 3))


@generic
def task_dim(robot, q):
    """Rows of the robot's Jacobian (SPATIAL_INTERFACE.md): 3 (x, y, orientation) by
    default, 6 (v, w of the tool point) for a spatial arm; a compile-time constant."""


@implement(task_dim)
def _task_dim_default(robot, q):
    return 3


@generic
def pose_size(robot, q):
    """Floats `tool_pose` writes, a constant: 3 (planar, A465) by default."""


@implement(pose_size)
def _pose_size_default(robot, q):
    return 3


@generic
def n_joints(robot, q):
    """The number of joints: q.shape[0] by default; a constant for a robot of fixed size,
    which lets the compiler unroll the kernels' joint loops."""


@implement(n_joints)
def _n_joints_default(robot, q):
    return q.shape[0]


@generic_on(0, nrt=True)  # may return (a borrowed view of) q
def at(robot, q):
    """What the robot's kernels share at configuration q (default: q itself)."""


@implement(at)
def _at_default(robot, q):
    return borrowed(q)  # no reference to count: kin lives only while q does


@generic
def inertia(robot, kin, q, p, H):
    """H(q) into H."""


@generic
def coriolis(robot, kin, q, qd, p, C):
    """C(q, qd) into C."""


@generic
def gravity(robot, kin, q, p, g):
    """g(q) into g."""


@generic
def nonlinear_forces(robot, kin, q, qd, p, N):
    """C(q, qd) qd + D qd + g(q) into N."""


@generic
def inertia_and_forces(robot, kin, q, qd, p, H, N):
    """inertia into H and nonlinear_forces into N; a robot may compute them in one pass
    (the planar arm), with the same numbers."""


@implement(inertia_and_forces)
def _inertia_and_forces_default(robot, kin, q, qd, p, H, N):
    inline_into_callers()
    inertia(robot, kin, q, p, H)
    nonlinear_forces(robot, kin, q, qd, p, N)


@generic
def regressor(robot, kin, q, qd, v, a, Y):
    """Y(q, qd, v, a) (n, n_params) into Y."""


@generic
def regressor_products(robot, kin, q, qd, v, a, p, s, Y, tau, grad):
    """tau += Y(q, qd, v, a) p[0:n_params] (n,) and grad = Y^T s (n_params,): the products
    the adaptive law takes of the regressor (eqs. 31, 32). Y (n, n_params) is scratch: the
    default fills it with `regressor`; a robot may compute the two without it."""


@implement(regressor_products)
def _regressor_products_default(robot, kin, q, qd, v, a, p, s, Y, tau, grad):
    regressor(robot, kin, q, qd, v, a, Y)
    n, n_p = Y.shape
    # one pass over Y's columns: each tau_i summed in the order of c as a row-by-row loop
    # would, but the n sums advance together instead of one long chain of additions each
    for c in range(n_p):
        p_c = p[c]
        acc = 0.0
        for i in range(n):
            y_ic = Y[i, c]
            tau[i] += y_ic * p_c
            acc += y_ic * s[i]
        grad[c] = acc


@generic
def tool_pose(robot, kin, q, x):
    """(x, y, orientation) into x."""


@generic
def jacobian(robot, kin, q, J):
    """J(q) (3, n) into J."""


@generic
def jacobian_dot(robot, kin, q, qd, Jd):
    """dJ/dt (3, n) into Jd."""


@generic
def jacobian_dot_qd(robot, kin, q, qd, a):
    """Jdot qd (3,) into a."""


@generic
def contact_terms(robot, kin, q, qd, p, x, H, N, J, jdqd):
    """What one evaluation of the plant's contact dynamics needs at (q, qd): tool_pose
    into x, inertia into H, nonlinear_forces into N, jacobian into J, jacobian_dot_qd
    into jdqd. The default calls the five kernels; a robot may compute them in one pass
    (the planar arm: its link trigonometry once), with the same numbers."""


@implement(contact_terms)
def _contact_terms_default(robot, kin, q, qd, p, x, H, N, J, jdqd):
    inertia(robot, kin, q, p, H)
    nonlinear_forces(robot, kin, q, qd, p, N)
    jacobian(robot, kin, q, J)
    tool_pose(robot, kin, q, x)
    jacobian_dot_qd(robot, kin, q, qd, jdqd)


@generic
def free_acceleration(robot, kin, q, qd, tau, p, work, out):
    """H^-1 (tau - N(q, qd)) into out."""


@generic_on(0, 1)
def force_from_disturbance(robot, surface, kin, q, p, z, work):
    """lam from the lumped disturbance z = H^-1 J_phi^T lam (eq. 25)."""


@implement(free_acceleration, work=lambda c: c.n * c.n + c.n)
def _free_acceleration_default(robot, kin, q, qd, tau, p, work, out):
    inline_into_callers()
    n = n_joints(robot, q)
    H = matrix(work, n, n)
    N = work[n * n:n * n + n]
    inertia_and_forces(robot, kin, q, qd, p, H, N)
    for i in range(n):
        N[i] = tau[i] - N[i]
    cholesky_in_place(H)
    cholesky_solve(H, N, out)


@njit(cache=True)
def task_rows(n, rows=3):
    """Task rows an n-joint arm with `rows` rows of J controls: a planar arm x, y, and the
    orientation if n >= 3; a spatial one all six if n >= 6 (else its first n)."""
    if rows == 3:
        return 3 if n >= 3 else 2
    return rows if n >= rows else n


@implement(force_from_disturbance, work=lambda c: (c.n * c.n + c.task_dim * c.n + c.n + c.pose_size
                                                  + c.task_dim * c.task_dim + c.task_dim))
def _force_from_disturbance_default(robot, surface, kin, q, p, z, work):
    inline_into_callers()
    n = n_joints(robot, q)
    td = task_dim(robot, q)
    m = task_rows(n, td)
    H = matrix(work, n, n)
    J = matrix(work[n * n:], td, n)
    o = n * n + td * n
    w = work[o:o + n]; o += n
    x = work[o:o + pose_size(robot, q)]; o += pose_size(robot, q)
    A = matrix(work[o:], td, td); o += td * td
    b = work[o:o + td]
    inertia(robot, kin, q, p, H)
    jacobian(robot, kin, q, J)
    tool_pose(robot, kin, q, x)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += H[i, j] * z[j]
        w[i] = acc
    n_x, n_y, n_z = normal(surface, x)
    return task_space_force(J, m, n_x, n_y, n_z, w, A, b)


@njit(cache=True, error_model="numpy", inline="always")
def task_space_wrench(J, m, w, A, b):
    """u = (J J^T)^-1 J w over the first m task rows of J: the tool wrench whose J^T is the
    joint torque w (eq. 25 before the projection on the normal). A (>= m x m) and b (>= m)
    are scratch; returns u, a view of b[0:m]."""
    n = J.shape[1]
    for r in range(m):  # (J J^T) u = J w over the controlled rows
        acc = 0.0
        for j in range(n):
            acc += J[r, j] * w[j]
        b[r] = acc
        for c in range(r + 1):  # the lower triangle: all cholesky_in_place reads
            acc = 0.0
            for j in range(n):
                acc += J[r, j] * J[c, j]
            A[r, c] = acc
    Am = A[0:m, 0:m]
    cholesky_in_place(Am)
    u = b[0:m]
    cholesky_solve(Am, u, u)
    return u


@njit(cache=True, error_model="numpy", inline="always")
def task_space_force(J, m, n_x, n_y, n_z, w, A, b):
    """lam for a joint torque w = J_phi^T lam (eq. 25 generalised): u of task_space_wrench,
    lam = (n_x, n_y, n_z) . u (n_z only where m > 2: a planar arm's third row is its
    orientation, whose normal component is 0)."""
    u = task_space_wrench(J, m, w, A, b)
    return n_x * u[0] + n_y * u[1] + n_z * u[2] if m > 2 else n_x * u[0] + n_y * u[1]


@generic_on(0, 1)
def contact_acceleration(robot, surface, kin, q, qd, tau, p, params, work, qdd):
    """Joint acceleration on the surface into qdd; returns the contact force lam."""


@generic_on(0, 1)
def plant_step(robot, surface, kin, q, qd, tau, p, params, h, work, q_next, qd_next):
    """One RK4 plant step with tau held; returns lam at the start."""


@generic_on(0, 1)
def lumped_disturbance(robot, surface, kin, q, p, lam, work, z):
    """z1 = H^-1(q) J_phi^T lam (eq. 10) into z: what an ideal observer's z1_hat would be."""
