"""Force recovery: the contact force lam_hat from an observer's lumped disturbance estimate.

An observer that reconstructs the joint-torque disturbance w = J_phi^T lam + d (d: whatever
is not contact - model error, unmodelled friction, the observer's own lag) has 1 equation
too few for lam and d (m = 1, n joints). Every linear recovery lam_hat = a^T w with
a^T J_phi^T = 1 is exact for d = 0; its bias is a^T d, so each recovery is an assumption
about where d lies (docs/comparison-method.md, section 2):

    "eq25"           lam_hat = J_phi_x J^-T H z           (the paper's eq. 25; for n != 3 the
                                                          task-row generalisation of
                                                          robots.interface.force_from_disturbance)
                     exact when d is a tool wrench with no normal component.
    "least-squares"  lam_hat = J_phi w / (J_phi J_phi^T)
                     exact when J_phi d = 0 (Euclidean metric on joint torques).
    "h-weighted"     lam_hat = J_phi H^-1 w / (J_phi H^-1 J_phi^T)
                     the dynamically consistent (H^-1-weighted) least squares: exact when d
                     causes no tool acceleration along the normal, i.e. the force a rigid
                     constraint would exert to cancel w's normal acceleration.

with z = H^-1 w the acceleration-level disturbance (the GPI's z1_hat of eq. 10) and H the
observer's model inertia H(q; p_model). None of them reads the plant's truth.

A recovery is chosen per run by `observer.force_recovery` and is a bundle type (a
namedtuple holding its scratch), so numba picks its kernel when it compiles the loop: the
loop and the observers never branch on the name. Observers call

    from_acceleration(recovery, robot, surface, kin, q, p, z) -> lam_hat   (given z)
    from_torque(recovery, robot, surface, kin, q, p, w, z) -> lam_hat      (given w and z = H^-1 w)

An observer kind outside the package honours the setting by subclassing
`observers.DisturbanceObserverConfig` and calling `config.recovery_bundle(robot)` in its
`build` (see docs/extending.md).
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from .borrow import matrix
from .kinds import generic, implement, work_of
from .linalg import cholesky_in_place, cholesky_solve
from .robots import interface as rb
from .surfaces import constraint_jacobian

Eq25Recovery = namedtuple("Eq25Recovery", "work")
LeastSquaresRecovery = namedtuple("LeastSquaresRecovery", "work")
HWeightedRecovery = namedtuple("HWeightedRecovery", "work")

# name -> bundle class; the order is the order of the docs and of `compare --recovery`.
RECOVERIES = {"eq25": Eq25Recovery, "least-squares": LeastSquaresRecovery,
              "h-weighted": HWeightedRecovery}
LABELS = {"eq25": "eq. 25 (J_φx J⁻ᵀ H ẑ)",
          "least-squares": "least squares (J_φ w / ‖J_φ‖²)",
          "h-weighted": "H⁻¹-weighted least squares (J_φ H⁻¹ w / J_φ H⁻¹ J_φᵀ)"}


def work_size(n: int, task_dim: int = 3, pose_size: int = 3) -> int:
    """Floats of scratch any recovery needs for an n-joint arm with a task_dim-row Jacobian
    and a pose of pose_size floats (robots.interface.task_sizes)."""
    return max(rb.work_size(n, task_dim, pose_size), (task_dim + 2) * n + pose_size + n * n)


def build(name: str, n: int, task_dim: int = 3, pose_size: int = 3):
    """The bundle of recovery `name` (a key of RECOVERIES; validated by the config)."""
    return RECOVERIES[name](np.zeros(work_size(n, task_dim, pose_size)))


@generic
def from_acceleration(recovery, robot, surface, kin, q, p, z):
    """lam_hat from the acceleration-level disturbance z = H^-1(q; p) w."""


@generic
def from_torque(recovery, robot, surface, kin, q, p, w, z):
    """lam_hat from the joint-torque disturbance w, with z = H^-1(q; p) w."""


# scratch declarations (kinds.implement): floats of the recovery bundle's `work` each uses
_ROW = lambda c: (c.task_dim + 1) * c.n + c.pose_size  # noqa: E731  J, J_phi, tool pose


@implement(from_acceleration, Eq25Recovery,
           work=lambda c: work_of(rb.force_from_disturbance, c, c.robot, c.surface))
def _eq25(recovery, robot, surface, kin, q, p, z):
    return rb.force_from_disturbance(robot, surface, kin, q, p, z, recovery.work)


@implement(from_torque)
def _from_torque_default(recovery, robot, surface, kin, q, p, w, z):
    return from_acceleration(recovery, robot, surface, kin, q, p, z)


@implement(from_torque, LeastSquaresRecovery, work=_ROW)
def _least_squares_torque(recovery, robot, surface, kin, q, p, w, z):
    n = q.shape[0]
    work = recovery.work
    td = rb.task_dim(robot, q)
    o = td * n
    J = matrix(work, td, n)
    J_phi = work[o:o + n]; o += n
    x = work[o:o + rb.pose_size(robot, q)]; o += rb.pose_size(robot, q)
    rb.jacobian(robot, kin, q, J)
    rb.tool_pose(robot, kin, q, x)
    constraint_jacobian(surface, x, J, J_phi)
    num = 0.0
    den = 0.0
    for j in range(n):
        num += J_phi[j] * w[j]
        den += J_phi[j] * J_phi[j]
    return num / den


@implement(from_acceleration, LeastSquaresRecovery, work=lambda c: _ROW(c) + c.n * c.n)
def _least_squares_acceleration(recovery, robot, surface, kin, q, p, z):
    n = q.shape[0]
    work = recovery.work
    td = rb.task_dim(robot, q)
    o = td * n
    J = matrix(work, td, n)
    J_phi = work[o:o + n]; o += n
    x = work[o:o + rb.pose_size(robot, q)]; o += rb.pose_size(robot, q)
    H = matrix(work[o:], n, n)
    rb.jacobian(robot, kin, q, J)
    rb.tool_pose(robot, kin, q, x)
    constraint_jacobian(surface, x, J, J_phi)
    rb.inertia(robot, kin, q, p, H)
    num = 0.0
    den = 0.0
    for i in range(n):
        w_i = 0.0
        for j in range(n):
            w_i += H[i, j] * z[j]
        num += J_phi[i] * w_i
        den += J_phi[i] * J_phi[i]
    return num / den


@implement(from_acceleration, HWeightedRecovery,
           work=lambda c: _ROW(c) + c.n * c.n + c.n)
def _h_weighted(recovery, robot, surface, kin, q, p, z):
    n = q.shape[0]
    work = recovery.work
    td = rb.task_dim(robot, q)
    o = td * n
    J = matrix(work, td, n)
    J_phi = work[o:o + n]; o += n
    x = work[o:o + rb.pose_size(robot, q)]; o += rb.pose_size(robot, q)
    H = matrix(work[o:], n, n); o += n * n
    v = work[o:o + n]
    rb.jacobian(robot, kin, q, J)
    rb.tool_pose(robot, kin, q, x)
    constraint_jacobian(surface, x, J, J_phi)
    rb.inertia(robot, kin, q, p, H)
    cholesky_in_place(H)
    cholesky_solve(H, J_phi, v)  # v = H^-1 J_phi^T
    num = 0.0
    den = 0.0
    for j in range(n):
        num += J_phi[j] * z[j]  # J_phi H^-1 w
        den += J_phi[j] * v[j]
    return num / den


@njit(cache=True)
def recover(recovery, robot, surface, q, p, w, z):
    """(from_acceleration(z), from_torque(w, z)) at q: a Python entry point for tests and
    tools that replay logged disturbances (w and z = H^-1 w both given)."""
    kin = rb.at(robot, q)
    return (from_acceleration(recovery, robot, surface, kin, q, p, z),
            from_torque(recovery, robot, surface, kin, q, p, w, z))
