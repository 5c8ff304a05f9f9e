"""The robot model interface and the robot registry.

A robot module provides numba kernels with fixed signatures (writing into outputs, see
`RobotModel.kernels`) and a `RobotModel` subclass that wraps them for interactive use.
Registering the class with `@register(name)` makes it available to scenarios and the CLI.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError

REGISTRY: dict[str, type["RobotModel"]] = {}


def register(name: str):
    """Class decorator adding a robot model to the registry under `name`."""

    def add(cls):
        cls.name = name
        REGISTRY[name] = cls
        return cls

    return add


def get_robot(spec) -> "RobotModel":
    """The robot a scenario names: a registered name ("crs-a465"), or a robot config
    (e.g. `PlanarArmConfig`, a [robot] table with kind = "planar"), built."""
    if hasattr(spec, "build"):
        return spec.build()
    if not isinstance(spec, str) or spec not in REGISTRY or spec in ("planar", "urdf", "mjcf"):
        raise ConfigError("robot", spec, f"known robots: {', '.join(sorted(REGISTRY))} "
                                         "('planar', 'urdf' and 'mjcf' as a [robot] table with "
                                         "their settings)")
    return REGISTRY[spec]()


class RobotModel:
    """Interface of a rigid n-joint arm with dynamics linear in p (eq. 27).

    Subclasses set `n`, `n_params`, `p_nominal`, `q_min`, `q_max` and the `kernels` dict:
    inertia(q, p, H), coriolis(q, qd, p, C), gravity(q, p, g), nonlinear_forces(q, qd, p, N),
    regressor(q, qd, v, a, Y), forward_kinematics(q, x), jacobian(q, J),
    jacobian_dot(q, qd, Jdot), jacobian_dot_qd(q, qd, a).
    """

    name = "abstract"
    # task sizes (SPATIAL_INTERFACE): rows of the Jacobian, floats of the tool pose, and
    # whether the arm moves in space (a spatial robot sets 6, 12, True)
    task_dim = 3
    pose_size = 3
    spatial = False
    n: int
    n_params: int
    p_nominal: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    kernels: dict

    def _call(self, kernel, shape, *args):
        out = np.zeros(shape)
        self.kernels[kernel](*[np.ascontiguousarray(a, dtype=float) for a in args], out)
        return out

    def _p(self, p):
        return self.p_nominal if p is None else np.asarray(p, float)

    def H(self, q, p=None):
        """Inertia matrix H(q), kg m^2."""
        return self._call("inertia", (self.n, self.n), q, self._p(p))

    def C(self, q, qd, p=None):
        """Coriolis matrix C(q, qd) in Christoffel form."""
        return self._call("coriolis", (self.n, self.n), q, qd, self._p(p))

    def g(self, q, p=None):
        """Gravity torque g(q), N m."""
        return self._call("gravity", (self.n,), q, self._p(p))

    def D(self, p=None):
        """Viscous friction matrix."""
        return self.friction(self._p(p))

    def N(self, q, qd, p=None):
        """C(q, qd) qd + D qd + g(q), eq. (11)."""
        return self._call("nonlinear_forces", (self.n,), q, qd, self._p(p))

    def Y(self, q, qd, qd_r, qdd_r):
        """Regressor of eq. (30), n x n_params."""
        return self._call("regressor", (self.n, self.n_params), q, qd, qd_r, qdd_r)

    def fk(self, q):
        """Tool pose (x, y, phi)."""
        return tuple(self._call("forward_kinematics", (3,), q))

    def jacobian(self, q):
        return self._call("jacobian", (3, self.n), q)

    def jacobian_dot(self, q, qd):
        return self._call("jacobian_dot", (3, self.n), q, qd)

    def jacobian_dot_qd(self, q, qd):
        return self._call("jacobian_dot_qd", (3,), q, qd)

    def within_limits(self, q):
        q = np.asarray(q, float)
        return np.all((q >= self.q_min) & (q <= self.q_max), axis=-1)

    def ik(self, x, y, phi, elbow="up"):
        """Joint angles for the pose (x, y, phi) in m, m, rad.

        Raises ConfigError when the pose is out of reach or outside the joint limits.
        """
        if elbow not in ("up", "down"):
            raise ConfigError("elbow", elbow, "allowed: 'up' or 'down'")
        q, reachable = self._inverse_kinematics(x, y, phi, elbow)
        pose = f"(x={float(x):.4f} m, y={float(y):.4f} m, phi={np.degrees(float(phi)):.2f} deg)"
        if not bool(reachable):
            raise ConfigError("pose", pose, "the wrist point is out of the arm's reach")
        if not self.within_limits(q):
            bad = [
                f"q{i + 1}={np.degrees(q[i]):.2f} deg not in [{np.degrees(lo):.1f}, {np.degrees(hi):.1f}]"
                for i, (lo, hi) in enumerate(zip(self.q_min, self.q_max))
                if not lo <= q[i] <= hi
            ]
            raise ConfigError("pose", pose, f"outside the joint limits ({'; '.join(bad)})")
        return q

    def friction(self, p):  # pragma: no cover - interface
        raise NotImplementedError

    def _inverse_kinematics(self, x, y, phi, elbow):  # pragma: no cover - interface
        raise NotImplementedError
