"""The planar n-link arm (`robots.planar`) as a kind of the compiled loop.

Its bundle holds the kernels' `constants` ([n, base x, base y, g0, lengths...]); the
generic robot kernels (`robots.interface`) call the planar kernels with them and with
kin = `planar.link_trig(q)`, the link trigonometry computed once per configuration. The plant,
eq. (25) and H^-1 (tau - N) use the n-joint defaults (arrays, Cholesky).
Scenario: a [robot] table with kind = "planar" (`planar.PlanarArmConfig`).
"""

from __future__ import annotations

from collections import namedtuple

from ..borrow import matrix
from ..kinds import implement, inline_into_callers, register
from ..surfaces import normal
from . import interface as rb
from . import planar
from .base import REGISTRY

_TD = 3  # task_dim and pose_size of a planar arm: (x, y, orientation)

# lengths: the link lengths as a tuple, whose length numba knows when it types the loop, so
# that n is a compile-time constant of the compiled loop (`rb.n_joints`, the kin's n): LLVM
# unrolls the joint loops of the kernels, the Cholesky factorisation and the solves; the
# loop is compiled (and cached) once per n.
PlanarBundle = namedtuple("PlanarBundle", "constants lengths")


def _bundle(self) -> PlanarBundle:
    """What the compiled kernels read (see `robots.interface`)."""
    return PlanarBundle(self.constants, tuple(float(x) for x in self.link_lengths))


def _line_references(self, surface, move, t, *, elbow="up"):
    """(x_des, q_des, qd_des, qdd_des) along the line (planar.line_references): the tool
    point and, for n >= 3, its orientation; redundancy resolved by the posture term."""
    return planar.line_references(self, surface, move, t, elbow=elbow)


planar.PlanarArm.bundle = _bundle
planar.PlanarArm.line_references = _line_references
register("robot", "planar")(planar.PlanarArmConfig)
planar.PlanarArmConfig.build = lambda self: planar.PlanarArm(self)
REGISTRY["planar"] = planar.PlanarArm


@implement(rb.n_joints, PlanarBundle)
def _n_joints(robot, q):
    return len(robot.lengths)  # a constant


@implement(rb.at, PlanarBundle)
def _at(robot, q):
    inline_into_callers()  # so that the kin's n reaches the kernels as a constant
    return planar.link_trig_n(q, len(robot.lengths))  # shared by every kernel at q (kin)


@implement(rb.inertia, PlanarBundle)
def _inertia(robot, kin, q, p, H):
    inline_into_callers()
    planar.inertia_at(robot.constants, kin, q, p, H)


@implement(rb.coriolis, PlanarBundle)
def _coriolis(robot, kin, q, qd, p, C):
    inline_into_callers()
    planar.coriolis_at(robot.constants, kin, q, qd, p, C)


@implement(rb.gravity, PlanarBundle)
def _gravity(robot, kin, q, p, g):
    inline_into_callers()
    planar.gravity_at(robot.constants, kin, q, p, g)


@implement(rb.nonlinear_forces, PlanarBundle)
def _nonlinear_forces(robot, kin, q, qd, p, N):
    inline_into_callers()
    planar.nonlinear_forces_at(robot.constants, kin, q, qd, p, N)


@implement(rb.inertia_and_forces, PlanarBundle)
def _inertia_and_forces(robot, kin, q, qd, p, H, N):
    inline_into_callers()
    planar.inertia_and_forces_at(robot.constants, kin, q, qd, p, H, N)


@implement(rb.regressor, PlanarBundle)
def _regressor(robot, kin, q, qd, v, a, Y):
    inline_into_callers()
    planar.regressor_at(robot.constants, kin, q, qd, v, a, Y)


@implement(rb.regressor_products, PlanarBundle)
def _regressor_products(robot, kin, q, qd, v, a, p, s, Y, tau, grad):
    inline_into_callers()
    planar.regressor_products_at(robot.constants, kin, q, qd, v, a, p, s, tau, grad)  # no Y


@implement(rb.force_from_disturbance, PlanarBundle,
           work=lambda c: _TD * c.n + c.n + _TD + _TD * _TD + _TD)
def _force_from_disturbance(robot, surface, kin, q, p, z, work):
    """Eq. (25) as the n-joint default computes it (robots.interface), with H z in O(n)
    (planar.inertia_times_at) in place of forming H and multiplying."""
    inline_into_callers()
    n = len(robot.lengths)
    J = matrix(work, _TD, n)
    o = _TD * n
    w = work[o:o + n]; o += n
    x = work[o:o + _TD]; o += _TD
    A = matrix(work[o:], _TD, _TD); o += _TD * _TD
    b = work[o:o + _TD]
    planar.jacobian_at(robot.constants, kin, q, J)
    planar.tool_pose_at(robot.constants, kin, q, x)
    planar.inertia_times_at(robot.constants, kin, q, p, z, w)
    n_x, n_y, n_z = normal(surface, x)
    return rb.task_space_force(J, rb.task_rows(n, _TD), n_x, n_y, n_z, w, A, b)


@implement(rb.tool_pose, PlanarBundle)
def _tool_pose(robot, kin, q, x):
    inline_into_callers()
    planar.tool_pose_at(robot.constants, kin, q, x)


@implement(rb.jacobian, PlanarBundle)
def _jacobian(robot, kin, q, J):
    inline_into_callers()
    planar.jacobian_at(robot.constants, kin, q, J)


@implement(rb.jacobian_dot, PlanarBundle)
def _jacobian_dot(robot, kin, q, qd, Jd):
    inline_into_callers()
    planar.jacobian_dot_at(robot.constants, kin, q, qd, Jd)


@implement(rb.contact_terms, PlanarBundle)
def _contact_terms(robot, kin, q, qd, p, x, H, N, J, jdqd):
    inline_into_callers()
    planar.contact_terms_at(robot.constants, kin, q, qd, p, x, H, N, J, jdqd)


@implement(rb.jacobian_dot_qd, PlanarBundle)
def _jacobian_dot_qd(robot, kin, q, qd, a):
    inline_into_callers()
    planar.jacobian_dot_qd_at(robot.constants, kin, q, qd, a)
