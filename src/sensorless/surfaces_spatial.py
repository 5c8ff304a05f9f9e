"""Surfaces in 3-D for spatial robots (issue 12): `plane`, `sphere`, `cylinder`.

Each kind is a bundle and the three generic surface kernels of `sensorless.surfaces`, on
the tool POINT p = x[0:3] of a spatial robot's pose (SPATIAL_INTERFACE: x = p, then R):

    plane     phi = n . p + c                     (unit n towards the tool's side)
    sphere    phi = s (|p - c| - R)               (s = +1 tool outside, -1 inside)
    cylinder  phi = s (|d - u (u . d)| - R),      d = p - a, u the unit axis direction

phi > 0 on the tool's side, so lam > 0 means the tool presses on the surface (spec §2, §4),
and the normal n = grad phi is unit on all three. Its rate along the tool point's velocity
v = xd[0:3] is 0 for the plane, s (v - e (e . v)) / r for the sphere (e = (p - c) / r) and
s (v_perp - e (e . v_perp)) / r for the cylinder (v_perp = v - u (u . v), e the unit radial
direction): the curvature term of Jdot_phi qd (eq. 4 differentiated).

The paper's general-form quantities for m = 1 constraint: J_phi = n^T J_v(q) (1 x n, J_v the
linear rows of the tool point's Jacobian), P = J_phi^+ J_phi, Q = I - P (eq. 5); the
geometry objects below give them in Python (`J_phi`, `P`, `Q`), the compiled kernels are
`surfaces.constraint_jacobian` and `surfaces.projectors`.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass, field

import numpy as np

from . import validate
from .errors import ConfigError
from .kinds import implement, register
from .surfaces import SurfaceConfig, constraint_value, normal, normal_rate

PlaneSurface = namedtuple("PlaneSurface", "params")  # (n_x, n_y, n_z, c)
SphereSurface = namedtuple("SphereSurface", "params")  # (c_x, c_y, c_z, R, s)
CylinderSurface = namedtuple("CylinderSurface", "params")  # (a (3), u (3), R, s)

SIDES = {"outside": 1.0, "inside": -1.0}


# --- plane -------------------------------------------------------------------------------

@implement(constraint_value, PlaneSurface)
def _plane_value(surface, x):
    p = surface.params
    return p[0] * x[0] + p[1] * x[1] + p[2] * x[2] + p[3]


@implement(normal, PlaneSurface)
def _plane_normal(surface, x):
    p = surface.params
    return p[0], p[1], p[2]


@implement(normal_rate, PlaneSurface)
def _plane_normal_rate(surface, x, xd):
    return 0.0, 0.0, 0.0


# --- sphere ------------------------------------------------------------------------------

@implement(constraint_value, SphereSurface)
def _sphere_value(surface, x):
    p = surface.params
    d_x, d_y, d_z = x[0] - p[0], x[1] - p[1], x[2] - p[2]
    return p[4] * (math.sqrt(d_x * d_x + d_y * d_y + d_z * d_z) - p[3])


@implement(normal, SphereSurface)
def _sphere_normal(surface, x):
    p = surface.params
    d_x, d_y, d_z = x[0] - p[0], x[1] - p[1], x[2] - p[2]
    k = p[4] / math.sqrt(d_x * d_x + d_y * d_y + d_z * d_z)
    return k * d_x, k * d_y, k * d_z


@implement(normal_rate, SphereSurface)
def _sphere_normal_rate(surface, x, xd):
    p = surface.params
    d_x, d_y, d_z = x[0] - p[0], x[1] - p[1], x[2] - p[2]
    r2 = d_x * d_x + d_y * d_y + d_z * d_z
    r = math.sqrt(r2)
    radial = (d_x * xd[0] + d_y * xd[1] + d_z * xd[2]) / r2
    k = p[4] / r
    return (k * (xd[0] - d_x * radial), k * (xd[1] - d_y * radial),
            k * (xd[2] - d_z * radial))


# --- cylinder ----------------------------------------------------------------------------

@implement(constraint_value, CylinderSurface)
def _cylinder_value(surface, x):
    p = surface.params
    d_x, d_y, d_z = x[0] - p[0], x[1] - p[1], x[2] - p[2]
    along = d_x * p[3] + d_y * p[4] + d_z * p[5]
    e_x, e_y, e_z = d_x - along * p[3], d_y - along * p[4], d_z - along * p[5]
    return p[7] * (math.sqrt(e_x * e_x + e_y * e_y + e_z * e_z) - p[6])


@implement(normal, CylinderSurface)
def _cylinder_normal(surface, x):
    p = surface.params
    d_x, d_y, d_z = x[0] - p[0], x[1] - p[1], x[2] - p[2]
    along = d_x * p[3] + d_y * p[4] + d_z * p[5]
    e_x, e_y, e_z = d_x - along * p[3], d_y - along * p[4], d_z - along * p[5]
    k = p[7] / math.sqrt(e_x * e_x + e_y * e_y + e_z * e_z)
    return k * e_x, k * e_y, k * e_z


@implement(normal_rate, CylinderSurface)
def _cylinder_normal_rate(surface, x, xd):
    p = surface.params
    d_x, d_y, d_z = x[0] - p[0], x[1] - p[1], x[2] - p[2]
    along = d_x * p[3] + d_y * p[4] + d_z * p[5]
    e_x, e_y, e_z = d_x - along * p[3], d_y - along * p[4], d_z - along * p[5]
    v_along = xd[0] * p[3] + xd[1] * p[4] + xd[2] * p[5]
    w_x, w_y, w_z = xd[0] - v_along * p[3], xd[1] - v_along * p[4], xd[2] - v_along * p[5]
    r2 = e_x * e_x + e_y * e_y + e_z * e_z
    r = math.sqrt(r2)
    radial = (e_x * w_x + e_y * w_y + e_z * w_z) / r2
    k = p[7] / r
    return k * (w_x - e_x * radial), k * (w_y - e_y * radial), k * (w_z - e_z * radial)


# --- geometry objects (Python side: prepare, paths, tests) -------------------------------

def _unit(field, value):
    v = np.asarray(value, float)
    norm = float(np.linalg.norm(v)) if v.shape == (3,) and np.all(np.isfinite(v)) else 0.0
    if norm < 1e-12:
        raise ConfigError(field, list(value) if isinstance(value, (list, tuple)) else value,
                          "allowed: three finite numbers, not all zero (a direction)")
    return v / norm


class _SpatialSurface:
    """What the 3-D kinds share: phi, its gradient and the m = 1 general-form quantities."""

    spatial = True

    def bundle(self):  # pragma: no cover - interface
        raise NotImplementedError

    def phi(self, p) -> float:
        return float(_PY_VALUE[type(self)](self, np.asarray(p, float)))

    def gradient(self, p) -> np.ndarray:
        """n = d phi / dp at the point p (unit)."""
        return np.asarray(_PY_NORMAL[type(self)](self, np.asarray(p, float)))

    def gradient_rate(self, p, v) -> np.ndarray:
        """dn/dt along the point's velocity v."""
        return np.asarray(_PY_RATE[type(self)](self, np.asarray(p, float), np.asarray(v, float)))

    def J_phi(self, robot, q) -> np.ndarray:
        """J_phi(q) = n^T J_v(q), shape (n,) (m = 1: one row)."""
        p = robot.tool_pose(q)[0:3]
        return self.gradient(p) @ robot.jacobian(q)[0:3]

    def J_phi_dot_qd(self, robot, q, qd) -> float:
        """Jdot_phi qd = n^T (Jdot qd)_v + ndot^T (J qd)_v (the curvature term)."""
        p = robot.tool_pose(q)[0:3]
        v = robot.jacobian(q)[0:3] @ qd
        return float(self.gradient(p) @ robot.jacobian_dot_qd(q, qd)[0:3]
                     + self.gradient_rate(p, v) @ v)

    def P(self, robot, q) -> np.ndarray:
        """P = J_phi^+ J_phi (eq. 5), n x n."""
        J_phi = np.atleast_2d(self.J_phi(robot, q))
        return np.linalg.pinv(J_phi) @ J_phi

    def Q(self, robot, q) -> np.ndarray:
        """Q = I - P (eq. 5-6): the joint-space projector onto the surface's tangent."""
        return np.eye(len(q)) - self.P(robot, q)

    def project(self, p) -> np.ndarray:
        """The point of the surface nearest p (its foot along the normal)."""
        p = np.asarray(p, float)
        for _ in range(3):  # exact in one step for all three kinds; two more for rounding
            p = p - self.phi(p) * self.gradient(p)
        return p


@dataclass(frozen=True)
class Plane(_SpatialSurface):
    """The plane through `point` with unit normal `normal` (towards the tool's side)."""

    point: tuple = (0.0, 0.0, 0.0)
    normal: tuple = (0.0, 0.0, 1.0)

    def kernel_params(self):
        n = _unit("surface.normal", self.normal)
        return np.array([*n, -float(n @ np.asarray(self.point, float))])

    def bundle(self):
        return PlaneSurface(self.kernel_params())


@dataclass(frozen=True)
class Sphere(_SpatialSurface):
    """The sphere of `radius` around `centre`; the tool on its `side` (outside / inside)."""

    centre: tuple = (0.0, 0.0, 0.0)
    radius: float = 0.1
    side: str = "outside"

    def kernel_params(self):
        return np.array([*np.asarray(self.centre, float), self.radius, SIDES[self.side]])

    def bundle(self):
        return SphereSurface(self.kernel_params())


@dataclass(frozen=True)
class Cylinder(_SpatialSurface):
    """The cylinder of `radius` around the axis through `point` along `direction`."""

    point: tuple = (0.0, 0.0, 0.0)
    direction: tuple = (0.0, 0.0, 1.0)
    radius: float = 0.1
    side: str = "outside"

    def kernel_params(self):
        u = _unit("surface.direction", self.direction)
        return np.array([*np.asarray(self.point, float), *u, self.radius, SIDES[self.side]])

    def bundle(self):
        return CylinderSurface(self.kernel_params())


# the Python functions registered above, applied to the objects' bundles (no compilation)
_PY_VALUE = {Plane: lambda s, p: _plane_value(s.bundle(), p),
             Sphere: lambda s, p: _sphere_value(s.bundle(), p),
             Cylinder: lambda s, p: _cylinder_value(s.bundle(), p)}
_PY_NORMAL = {Plane: lambda s, p: _plane_normal(s.bundle(), p),
              Sphere: lambda s, p: _sphere_normal(s.bundle(), p),
              Cylinder: lambda s, p: _cylinder_normal(s.bundle(), p)}
_PY_RATE = {Plane: lambda s, p, v: _plane_normal_rate(s.bundle(), p, v),
            Sphere: lambda s, p, v: _sphere_normal_rate(s.bundle(), p, v),
            Cylinder: lambda s, p, v: _cylinder_normal_rate(s.bundle(), p, v)}


# --- scenario config ---------------------------------------------------------------------

def _point(config, name, bound=100.0, what="three numbers (x, y, z) from -100 to 100 m"):
    value = validate.numbers_list(config, name)
    if len(value) != 3 or max(abs(v) for v in value) > bound:
        raise ConfigError(f"surface.{name}", list(value), f"allowed: {what}")


def _direction(config, name):
    _point(config, name, 1e6, "three finite numbers, not all zero (a direction)")
    _unit(f"surface.{name}", getattr(config, name))


def _side(config):
    if config.side not in SIDES:
        raise ConfigError("surface.side", config.side, "allowed: 'outside', 'inside'")


@register("surface", "plane")
@dataclass(frozen=True)
class PlaneConfig(SurfaceConfig):
    """A plane in space: a `point` on it (m) and its `normal` towards the tool (unit after
    normalising)."""

    kind: str = "plane"
    point: tuple = (0.0, 0.0, 0.0)
    normal: tuple = (0.0, 0.0, 1.0)
    offset_error: float = field(default=0.0, metadata={
        "unit": "m", "range": "-0.1 to 0.1 (the plant's plane along the model's normal)"})
    tilt_error_deg: float = field(default=0.0, metadata={
        "unit": "deg", "range": "-10 to 10 (the plant's plane turned about tilt_axis through point)"})
    tilt_axis: tuple = field(default=(1.0, 0.0, 0.0), metadata={
        "unit": "—", "range": "three numbers, not along the normal (projected into the plane)"})

    def __post_init__(self):
        super().__post_init__()
        _point(self, "point")
        _direction(self, "normal")
        validate.number(self, "offset_error", minimum=-0.1, maximum=0.1,
                        allowed="allowed: from -0.1 to 0.1 m")
        validate.number(self, "tilt_error_deg", minimum=-10.0, maximum=10.0,
                        allowed="allowed: from -10 to 10 deg")
        self._tilt_axis()

    def _tilt_axis(self):
        """The unit tilt axis: tilt_axis projected into the plane (refused along the normal)."""
        _point(self, "tilt_axis", 1e6, "three finite numbers (a direction)")
        n = _unit("surface.normal", self.normal)
        a = np.asarray(self.tilt_axis, float)
        a = a - (a @ n) * n
        if not np.linalg.norm(a) > 1e-9 * max(1.0, float(np.linalg.norm(self.tilt_axis))):
            raise ConfigError("surface.tilt_axis", list(self.tilt_axis),
                              "allowed: a direction not along the plane's normal")
        return a / np.linalg.norm(a)

    def build(self) -> Plane:
        return Plane(tuple(map(float, self.point)), tuple(map(float, self.normal)))

    def real_surface(self):
        """The plant's plane if it differs from the model, else None: this one turned by
        `tilt_error_deg` about `tilt_axis` (projected into the plane; right-handed) through
        `point`, then moved `offset_error` along its normal (positive towards the tool's
        side). Only a controller that keeps its own surface model (phased-hybrid) runs
        with it."""
        if self.offset_error == 0.0 and self.tilt_error_deg == 0.0:
            return None
        n = _unit("surface.normal", self.normal)
        if self.tilt_error_deg != 0.0:  # Rodrigues: n turned about the unit axis a, a . n = 0
            a, angle = self._tilt_axis(), math.radians(self.tilt_error_deg)
            n = n * math.cos(angle) + np.cross(a, n) * math.sin(angle)
        point = np.asarray(self.point, float) + self.offset_error * n
        return Plane(tuple(map(float, point)), tuple(map(float, n)))


@register("surface", "sphere")
@dataclass(frozen=True)
class SphereConfig(SurfaceConfig):
    """A sphere: `centre` (m), `radius` (m), the tool `side` ('outside' or 'inside')."""

    kind: str = "sphere"
    centre: tuple = (0.5, 0.0, 0.0)
    radius: float = 0.2
    side: str = "outside"
    offset_error: float = field(default=0.0, metadata={
        "unit": "m", "range": "-0.1 to 0.1 (the plant's sphere's centre along offset_direction)"})
    offset_direction: tuple = field(default=(0.0, 0.0, 1.0), metadata={
        "unit": "—", "range": "three numbers, not all zero (a direction; normalised)"})

    def __post_init__(self):
        super().__post_init__()
        _point(self, "centre")
        validate.number(self, "radius", minimum=0.0, maximum=100.0, strict=True,
                        allowed="allowed: from 0 (exclusive) to 100 m")
        _side(self)
        validate.number(self, "offset_error", minimum=-0.1, maximum=0.1,
                        allowed="allowed: from -0.1 to 0.1 m")
        _direction(self, "offset_direction")

    def build(self) -> Sphere:
        return Sphere(tuple(map(float, self.centre)), float(self.radius), self.side)

    def real_surface(self):
        """The plant's sphere (this one with its centre moved `offset_error` along
        `offset_direction`) if it differs from the model, else None. Only a controller
        that keeps its own surface model (phased-hybrid) runs with it."""
        if self.offset_error == 0.0:
            return None
        centre = (np.asarray(self.centre, float)
                  + self.offset_error * _unit("surface.offset_direction", self.offset_direction))
        return Sphere(tuple(map(float, centre)), float(self.radius), self.side)


@register("surface", "cylinder")
@dataclass(frozen=True)
class CylinderConfig(SurfaceConfig):
    """A cylinder: a `point` on its axis (m), the axis `direction`, `radius` (m), `side`."""

    kind: str = "cylinder"
    point: tuple = (0.5, 0.0, 0.0)
    direction: tuple = (0.0, 0.0, 1.0)
    radius: float = 0.1
    side: str = "outside"

    def __post_init__(self):
        super().__post_init__()
        _point(self, "point")
        _direction(self, "direction")
        validate.number(self, "radius", minimum=0.0, maximum=100.0, strict=True,
                        allowed="allowed: from 0 (exclusive) to 100 m")
        _side(self)

    def build(self) -> Cylinder:
        return Cylinder(tuple(map(float, self.point)), tuple(map(float, self.direction)),
                        float(self.radius), self.side)
