"""Disturbance-rejection ("GPI") controller: the fixed-parameter paper law plus the
cancellation of what the observer's lumped estimate z_hat says besides the contact force.

GPI / active-disturbance-rejection control (Sira-Ramírez, Luviano-Juárez, Ramírez-Neria &
Zurita-Bustamante, "Active Disturbance Rejection Control of Dynamic Systems: A Flatness
Based Approach", 2017, ch. 2; the combination of the paper's observer with a "GPI
controller" is the paper's own future work, §5). The GPI observer estimates

    z1 = qdd - H^-1(q) [tau - N(q, qd)] = H^-1 J_phi^T lam + (everything else not modelled)

and the contact part is the force being controlled, so it must not be cancelled (with a
rigid contact, cancelling it makes lam an undamped integrator of the force loop). With the
observer's own attribution lam_hat of eq. (25), the non-contact remainder is the torque

    tau_dist_hat = H(q; p_hat) z_hat - J_phi^T lam_hat

(friction, unmodelled loads, model error as the observer sees it), and the law is

    tau = [eq. (31) with p_hat = p_hat(0) fixed] - tau_dist_hat

The rejection only sees what the observer's model does not explain. With observer model
"nominal" (the controller's own model) it cancels the model error the observer sees, except
its component along the contact direction, which no observer can tell from a force (that
part stays in lam_hat as a bias). With "true" (the observer knows the plant's parameter
change) z_hat is the contact alone, and tau_dist_hat = (H(p_hat) H_plant^-1 - I) J_phi^T lam
after the change: the two models' disagreement, not a disturbance. Works with any observer
that reports z_hat in the units of z1 (rad/s^2).

State layout: as `adaptive_hybrid` (p_hat constant, dF).
Parameter layout: the adaptive hybrid parameters with Gamma_inv = 0.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

from dataclasses import dataclass

from ..borrow import matrix
from ..kinds import implement, register
from ..robots import interface as rb
from ..surfaces import constraint_jacobian
from . import adaptive_hybrid, control, fixed_parameter

GPIRejection = namedtuple("GPIRejection", "params state work own")


def own_work_size(n: int, task_dim: int = 3, pose_size: int = 3) -> int:
    """Floats of scratch before the paper kernel's (which is `work`)."""
    return n * n + task_dim * n + 2 * n + pose_size


@register("controller", "gpi-rejection")
@dataclass(frozen=True)
class GPIRejectionConfig(fixed_parameter.FixedParameterConfig):
    """The fixed-parameter paper law plus the cancellation of z_hat's non-contact part."""

    LABEL = "fixed-parameter paper law + cancellation of z_hat's non-contact part"

    kind: str = "gpi-rejection"

    def build(self, robot, p_hat0):
        return build(self, robot, p_hat0)


def build(config, robot, p_hat0) -> GPIRejection:
    """The fixed-parameter build (Gamma_inv = 0) and scratch for the cancellation."""
    paper = fixed_parameter.build(config, robot, p_hat0)
    return GPIRejection(paper.params, paper.state, paper.work,
                        np.zeros(own_work_size(robot.n, *rb.task_sizes(robot))))


@implement(control, GPIRejection,
           work={"work": lambda c: adaptive_hybrid.work_size(c.n, c.n_params, c.task_dim,
                                                             c.pose_size),
                 "own": lambda c: own_work_size(c.n, c.task_dim, c.pose_size)})
def gpi_rejection_control(controller, robot, surface, kin, y, qd_hat, lam_hat, z_hat, q_des,
                          qd_des, qdd_des, lam_des, control_period, tau):
    """The fixed-parameter paper torque minus H(q; p_hat) z_hat - J_phi^T lam_hat."""
    n = y.shape[0]
    params, state, own = controller.params, controller.state, controller.own
    n_p = state.shape[0] - 1
    p_hat = state[0:n_p]
    td = rb.task_dim(robot, y)
    o = 0
    H = matrix(own[o:], n, n); o += n * n
    J = matrix(own[o:], td, n); o += td * n
    J_phi = own[o:o + n]; o += n
    d = own[o:o + n]; o += n
    x = own[o:o + rb.pose_size(robot, y)]
    rb.inertia(robot, kin, y, p_hat, H)
    rb.jacobian(robot, kin, y, J)
    rb.tool_pose(robot, kin, y, x)
    constraint_jacobian(surface, x, J, J_phi)
    for i in range(n):
        acc = -J_phi[i] * lam_hat
        for j in range(n):
            acc += H[i, j] * z_hat[j]
        d[i] = acc
    adaptive_hybrid.adaptive_hybrid_control(params, state, controller.work, robot, surface,
                                            kin, y, qd_hat, lam_hat, q_des, qd_des, qdd_des,
                                            lam_des, control_period, tau)
    for i in range(n):
        tau[i] -= d[i]
