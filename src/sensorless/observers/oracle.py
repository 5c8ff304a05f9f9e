"""The oracle: ideal sensors, the one observer that reads the plant's truth.

It stands for a perfect velocity and force sensor, as a reference for the others: at t_k
it reports the plant's true joint velocity, the true contact force under the torque
applied until t_k (what a force sensor would read), and the lumped disturbance
z1 = H^-1 J_phi^T lam (eq. 10) an ideal GPI observer's z1_hat would be, H the plant's own
inertia: with the drive armature a the model lacks (`plant.unmodelled.armature`) that is
H(q) + diag(a), as in the plant's equation of motion. The loop hands it the truth through
`observers.read_truth`, a no-op for every other observer.

State layout: state[0:n] = qd, state[n:2n] = z1, state[2n:2n + m] = lam (m constraints),
written by read_truth.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from dataclasses import dataclass

from .. import plantlayout
from ..borrow import matrix
from ..kinds import implement, register, work_of
from ..linalg import cholesky_in_place, cholesky_solve
from ..per_constraint import component, count
from ..surfaces import gather
from ..robots import interface as rb
from . import ObserverConfig, advance, estimate, read_truth

LABEL = "oracle (ideal sensors)"  # the plant's true velocity and force

OracleObserver = namedtuple("OracleObserver", "state work")


def work_size(n: int, task_dim: int = 3, pose_size: int = 3) -> int:
    from ..plant import work_size as plant_work_size
    return n + plant_work_size(n, task_dim, pose_size)


@register("observer", "oracle")
@dataclass(frozen=True)
class OracleConfig(ObserverConfig):
    """Ideal sensors: the plant's true velocity and force (no settings)."""

    LABEL = LABEL
    READS_TRUTH = True
    CONSTRAINTS = 2

    kind: str = "oracle"

    def design_label(self) -> str:
        return LABEL

    def build(self, robot, control_period, q0, constraints=1) -> "OracleObserver":
        return build(self, robot, control_period, q0, constraints)


def build(config, robot, control_period, q0, constraints=1) -> OracleObserver:
    return OracleObserver(np.zeros(2 * robot.n + constraints), np.zeros(work_size(robot.n, *rb.task_sizes(robot))))


@implement(read_truth, OracleObserver,
           work=lambda c: c.n + max(work_of(rb.contact_acceleration, c, c.robot, c.surface),
                                    work_of(rb.lumped_disturbance, c, c.robot, c.surface),
                                    c.n * c.n + c.n))
def _read_truth(observer, robot, surface, q, qd, tau_applied, p, plant_params):
    n = q.shape[0]
    state = observer.state
    for j in range(n):
        state[j] = qd[j]
    kin = rb.at(robot, q)
    qdd = observer.work[0:n]
    lam = rb.contact_acceleration(robot, surface, kin, q, qd, tau_applied, p, plant_params,
                                  observer.work[n:], qdd)
    rb.lumped_disturbance(robot, surface, kin, q, p, lam, observer.work[n:], state[n:2 * n])
    _with_armature(robot, kin, q, p, plant_params, observer.work[n:], state[n:2 * n])
    for r in range(count(lam)):
        state[2 * n + r] = component(lam, r)


@njit(cache=True, error_model="numpy")
def _with_armature(robot, kin, q, p, plant_params, work, z):
    """z = H^-1 b (the model's links' H) into (H + diag(a))^-1 b, a the plant's unmodelled
    armature: b = H z, then the solve with the armature on H's diagonal. Nothing is done
    without armature (the same numbers as before, bit for bit)."""
    n = z.shape[0]
    oa = plantlayout.armature(n)
    some = False
    for j in range(n):
        if plant_params[oa + j] != 0.0:
            some = True
    if not some:
        return
    H = matrix(work, n, n)
    b = work[n * n:n * n + n]
    rb.inertia(robot, kin, q, p, H)
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += H[i, j] * z[j]
        b[i] = acc
    for j in range(n):
        H[j, j] += plant_params[oa + j]
    cholesky_in_place(H)
    cholesky_solve(H, b, z)


@implement(estimate, OracleObserver)
def _estimate(observer, robot, surface, kin, y, p_model, qd_hat, z_hat):
    n = y.shape[0]
    for j in range(n):
        qd_hat[j] = observer.state[j]
        z_hat[j] = observer.state[n + j]
    return gather(surface, observer.state, 2 * n)


@implement(advance, OracleObserver)
def _advance(observer, robot, kin, y, tau, p_model, control_period):
    return None
