"""Constraint geometry: phi, J_phi, its derivative, and the projectors P, Q (eqs. 2-6, 45).

A surface kind is a bundle (a namedtuple class, see `kinds`) and implementations of the
generic kernels below; the loop, the plant, the observers and the controllers see a surface
only through them:

    constraint_value(surface, x) -> phi          phi at the tool pose x
    normal(surface, x) -> (n_x, n_y, n_z)        d phi / d(tool point) at x
    normal_rate(surface, x, xd) -> (dn_x, dn_y, dn_z)  its time derivative along xd[0:3]

and, for the kernels written for m constraints (the plant, the controllers), two with
defaults on the three above (m = 1):

    n_constraints(surface) -> m                  a compile-time constant (1 by default)
    constraint_rows(surface, x, J, Jd, qd, J_phi, J_phi_dot)   the m rows of J_phi and
                                                 of Jdot_phi along qd, flat (row r at r n)
    gather(surface, a, o)                        a per-constraint value from a[o:o + m]

A kind with m > 1 (`surfaces_groove`) gives phi and lam as tuples of m floats instead of
floats (`per_constraint`) and implements the plant's and the recovery's kernels for itself.

x is what the robot's `tool_pose` writes: (x, y, orientation) for a planar arm, the tool
point p (3,) then R (3x3, row-major) for a spatial one (SPATIAL_INTERFACE). The normal is
the gradient of phi with respect to the tool POINT, so J_phi = sum_k n_k J[k, :] over the
first three task rows (eq. 4, 24): for a planar arm J[2] is the orientation row and a planar
surface has n_z = 0. A surface kind declares `spatial` (True for 3-D kinds): `prepare`
refuses a spatial surface on a planar robot and vice versa.

The one kind so far, "inclined-line", is the paper's straight surface phi(x) = n_x x +
n_y y + c with a constant unit normal J_phi_x = (n_x, n_y, 0) pointing to the robot's side,
so phi > 0 on the robot's side and lambda > 0 means the tool presses on the surface (spec
§2, §4); its bundle `LineSurface` holds `params = (n_x, n_y, c)`.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .errors import ConfigError

from . import validate
from .kinds import KindConfig, generic, generic_on, implement, register

LineSurface = namedtuple("LineSurface", "params")  # params = (n_x, n_y, c)


@generic
def constraint_value(surface, x):
    """phi(x) of eq. (45) at the task point x = (x, y, phi_tool), m."""


@generic
def normal(surface, x):
    """(n_x, n_y, n_z) = d phi / d(tool point) at the tool pose x."""


@generic
def normal_rate(surface, x, xd):
    """d/dt (n_x, n_y, n_z) along the tool point's velocity xd[0:3]."""


@generic_on(0, inline="always")
def n_constraints(surface):
    """m, the number of constraints (rows of J_phi): a compile-time constant, 1 by default."""


@implement(n_constraints)
def _one_constraint(surface):
    return 1


@generic_on(0, inline="always")
def gather(surface, a, o):
    """A per-constraint value (`per_constraint`) read from a[o:o + m]: a[o] for m = 1."""


@implement(gather)
def _gather_one(surface, a, o):
    return a[o]


def constraint_count(bundle) -> int:
    """m of a surface bundle in Python (its class's CONSTRAINTS, 1 by default)."""
    return int(getattr(type(bundle), "CONSTRAINTS", 1))


@generic
def constraint_rows(surface, x, J, Jd, qd, J_phi, J_phi_dot):
    """The m rows of J_phi = J_phi_x J (eq. 24) and of its time derivative along the joint
    velocity qd, Jdot_phi = J_phi_x Jd + ndot^T J (Jd = Jdot along qd; ndot the normal's
    rate along the tool point's velocity J qd: the curvature term), at the tool pose x, row
    r in J_phi[r n:(r + 1) n] (flat, m n floats)."""


@implement(constraint_rows)
def _normal_row(surface, x, J, Jd, qd, J_phi, J_phi_dot):
    n_x, n_y, n_z = normal(surface, x)
    n = J.shape[1]
    for j in range(n):
        J_phi[j] = n_x * J[0, j] + n_y * J[1, j] + n_z * J[2, j]
        J_phi_dot[j] = n_x * Jd[0, j] + n_y * Jd[1, j] + n_z * Jd[2, j]
    v_x = 0.0  # the tool point's velocity (planar arms: x, y, orientation rate)
    v_y = 0.0
    v_z = 0.0
    for j in range(n):
        v_x += J[0, j] * qd[j]
        v_y += J[1, j] * qd[j]
        v_z += J[2, j] * qd[j]
    dn_x, dn_y, dn_z = normal_rate(surface, x, (v_x, v_y, v_z))
    if dn_x != 0.0 or dn_y != 0.0 or dn_z != 0.0:  # a curved surface (a flat one: constant 0)
        for j in range(n):
            J_phi_dot[j] += dn_x * J[0, j] + dn_y * J[1, j] + dn_z * J[2, j]


@implement(constraint_value, LineSurface)
def _line_value(surface, x):
    p = surface.params
    return p[0] * x[0] + p[1] * x[1] + p[2]


@implement(normal, LineSurface)
def _line_normal(surface, x):
    return surface.params[0], surface.params[1], 0.0


@implement(normal_rate, LineSurface)
def _line_normal_rate(surface, x, xd):
    return 0.0, 0.0, 0.0


@njit(cache=True)
def constraint_jacobian(surface, x, J, out):
    """J_phi = J_phi_x J(q) (1 x n, eq. 4 and 24) at the tool pose x, into `out` (n,)."""
    n_x, n_y, n_z = normal(surface, x)
    for j in range(J.shape[1]):
        out[j] = n_x * J[0, j] + n_y * J[1, j] + n_z * J[2, j]


@njit(cache=True)
def projectors(J_phi, P, Q):
    """P = J_phi^+ J_phi and Q = I - P (eq. 5) for a single constraint (m = 1)."""
    n = J_phi.shape[0]
    norm2 = 0.0
    for j in range(n):
        norm2 += J_phi[j] * J_phi[j]
    for i in range(n):
        for j in range(n):
            P[i, j] = J_phi[i] * J_phi[j] / norm2
            Q[i, j] = (1.0 if i == j else 0.0) - P[i, j]


@njit(cache=True)
def projector_dot(J_phi, J_phi_dot, P_dot):
    """dP/dt for P = J_phi^T J_phi / (J_phi J_phi^T); dQ/dt = -dP/dt."""
    n = J_phi.shape[0]
    norm2 = 0.0
    cross = 0.0
    for j in range(n):
        norm2 += J_phi[j] * J_phi[j]
        cross += J_phi[j] * J_phi_dot[j]
    for i in range(n):
        for j in range(n):
            P_dot[i, j] = ((J_phi_dot[i] * J_phi[j] + J_phi[i] * J_phi_dot[j]) / norm2
                           - 2.0 * cross * J_phi[i] * J_phi[j] / (norm2 * norm2))


@dataclass(frozen=True)
class SurfaceConfig(KindConfig):
    """The surface: `kind` picks the registered kind's config class; its `build()` gives
    the geometry object (with `bundle()` for the kernels)."""

    SECTION = "surface"
    DEFAULT_KIND = "inclined-line"

    kind: str = "inclined-line"

    def __post_init__(self):
        validate.string(self, "kind")

    def build(self):  # pragma: no cover - interface
        raise NotImplementedError


@register("surface", "inclined-line")
@dataclass(frozen=True)
class InclinedLineConfig(SurfaceConfig):
    """The paper's inclined line, eq. (45): inclination in degrees, offset sigma in m.

    offset_error (m) and tilt_error_deg (degrees): where the real surface (the plant's)
    lies with respect to this one, the model: tilted by tilt_error_deg about the model's
    point at arc length error_pivot (m), then moved offset_error along the model's normal
    (positive: towards the robot). Both 0: the plant's surface is the model's. Only a
    controller that keeps its own surface model (phased-hybrid) runs with them.
    """

    kind: str = "inclined-line"
    angle_deg: float = 68.0
    offset: float = 0.35
    offset_error: float = field(default=0.0, metadata={
        "unit": "m", "range": "-0.1 to 0.1 (the plant's surface along the model's normal)"})
    tilt_error_deg: float = field(default=0.0, metadata={
        "unit": "degrees", "range": "-10 to 10 (the plant's surface tilted from the model)"})
    error_pivot: float = field(default=0.0, metadata={
        "unit": "m", "range": "-100 to 100 (arc length of the tilt's pivot)"})

    def __post_init__(self):
        super().__post_init__()
        validate.number(self, "angle_deg", minimum=0.0, maximum=180.0, strict=True,
                        allowed="allowed: 0 < angle < 180 degrees")
        if self.angle_deg == 180.0:
            raise ConfigError("surface.angle_deg", self.angle_deg,
                              "allowed: 0 < angle < 180 degrees")
        validate.number(self, "offset", minimum=-100.0, maximum=100.0,
                        allowed="allowed: from -100 to 100 m")
        validate.number(self, "offset_error", minimum=-0.1, maximum=0.1,
                        allowed="allowed: from -0.1 to 0.1 m")
        validate.number(self, "tilt_error_deg", minimum=-10.0, maximum=10.0,
                        allowed="allowed: from -10 to 10 degrees")
        validate.number(self, "error_pivot", minimum=-100.0, maximum=100.0,
                        allowed="allowed: from -100 to 100 m")

    def build(self) -> "InclinedLine":
        return InclinedLine(self.angle_deg, self.offset)

    def real_surface(self):
        """The plant's surface (an InclinedLine) if it differs from the model, else None."""
        if self.offset_error == 0.0 and self.tilt_error_deg == 0.0:
            return None
        model = self.build()
        px, py = model.point(self.error_pivot)
        normal = model.J_phi_x
        px, py = px + self.offset_error * normal[0], py + self.offset_error * normal[1]
        angle = self.angle_deg + self.tilt_error_deg
        if not 0.0 < angle < 180.0:
            raise ConfigError("surface.tilt_error_deg", self.tilt_error_deg,
                              f"the real surface's inclination {angle:g} deg leaves (0, 180)")
        # the line through (px, py) at the real inclination meets y = 0 at its sigma
        return InclinedLine(angle, float(px - py / math.tan(math.radians(angle))))


@dataclass(frozen=True)
class InclinedLine:
    """The paper's inclined surface, eq. (45): phi = cos(w) y - sin(w) (x - sigma).

    phi > 0 on the robot's side; the unit normal J_phi_x = (-sin w, cos w, 0) in task
    coordinates (x, y, phi_tool) points to the robot's side, so lam > 0 presses (see the
    conventions page).

    Parameters
    ----------
    angle_deg : float, optional
        Inclination w of the surface from the horizontal, degrees (default 68, the paper's).
    offset : float, optional
        sigma, where the surface meets the base plate (y = 0), m (default 0.35).
    """

    angle_deg: float = 68.0
    offset: float = 0.35
    spatial = False  # a line in the plane of a planar arm

    @property
    def angle(self) -> float:
        return math.radians(self.angle_deg)

    @property
    def J_phi_x(self) -> np.ndarray:
        """Unit normal in task coordinates (x, y, phi_tool), pointing to the robot's side."""
        return np.array([-math.sin(self.angle), math.cos(self.angle), 0.0])

    @property
    def tangent(self) -> np.ndarray:
        """Unit direction of increasing arc length s along the surface."""
        return np.array([math.cos(self.angle), math.sin(self.angle)])

    def kernel_params(self) -> np.ndarray:
        """(n_x, n_y, c) for the kernels: phi = n_x x + n_y y + c."""
        w = self.angle
        return np.array([-math.sin(w), math.cos(w), math.sin(w) * self.offset])

    def bundle(self) -> LineSurface:
        """What the compiled kernels read (see the module docstring)."""
        return LineSurface(self.kernel_params())

    def phi(self, x, y):
        """The constraint value phi of eq. (45) at a tool point.

        Parameters
        ----------
        x, y : float or array_like
            The tool point, m.

        Returns
        -------
        float or ndarray
            phi, m: the distance from the surface, positive on the robot's side.
        """
        w = self.angle
        return math.cos(w) * np.asarray(y) - math.sin(w) * (np.asarray(x) - self.offset)

    def point(self, s):
        """The point of the surface at arc length s from where it meets the base plate.

        Parameters
        ----------
        s : float or array_like
            Arc length along the surface, m.

        Returns
        -------
        tuple
            (sigma + s cos w, s sin w), m.
        """
        s = np.asarray(s, float)
        return self.offset + s * math.cos(self.angle), s * math.sin(self.angle)

    def J_phi(self, robot, q) -> np.ndarray:
        """The constraint gradient J_phi(q) = J_phi_x J(q) of eq. (4).

        Parameters
        ----------
        robot : RobotModel
            A planar arm (its `jacobian`).
        q : array_like, shape (n,)
            Joint angles, rad.

        Returns
        -------
        ndarray, shape (n,)
            J_phi, m/rad.
        """
        return self.J_phi_x @ robot.jacobian(q)

    def J_phi_dot_qd(self, robot, q, qd) -> float:
        """The constraint's velocity-product term Jdot_phi qd = J_phi_x Jdot(q, qd) qd.

        Parameters
        ----------
        robot : RobotModel
            A planar arm (its `jacobian_dot_qd`).
        q : array_like, shape (n,)
            Joint angles, rad.
        qd : array_like, shape (n,)
            Joint velocities, rad/s.

        Returns
        -------
        float
            Jdot_phi qd, m/s^2.
        """
        return float(self.J_phi_x @ robot.jacobian_dot_qd(q, qd))

    def P(self, robot, q) -> np.ndarray:
        """The projector onto the constraint normal in joint space, P = J_phi^+ J_phi (eq. 5).

        Parameters
        ----------
        robot : RobotModel
            A planar arm.
        q : array_like, shape (n,)
            Joint angles, rad.

        Returns
        -------
        ndarray, shape (n, n)
            P, rank 1.
        """
        J_phi = self.J_phi(robot, q)
        return np.outer(J_phi, J_phi) / (J_phi @ J_phi)

    def Q(self, robot, q) -> np.ndarray:
        """The projector onto the tangent space of the surface, Q = I - P (eqs. 5-6).

        Parameters
        ----------
        robot : RobotModel
            A planar arm.
        q : array_like, shape (n,)
            Joint angles, rad.

        Returns
        -------
        ndarray, shape (n, n)
            Q, rank n - 1.
        """
        return np.eye(len(q)) - self.P(robot, q)
