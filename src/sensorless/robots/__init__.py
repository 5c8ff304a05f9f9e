"""Robot models and their registry; the compiled kernels' view is `robots.interface`."""

from .base import REGISTRY, RobotModel, get_robot, register
from .crs_a465 import CRSA465
from . import crs_a465_plant  # noqa: F401  (registers the A465's closed-form plant)
from . import planar_loop  # noqa: F401  (the planar n-link arm as a loop kind)
from . import urdf  # noqa: F401  (robots from URDF; Pinocchio is imported only to build one)
from . import mjcf  # noqa: F401  (robots from MJCF, on the URDF kind's kernels)
from .planar import PlanarArm, PlanarArmConfig

__all__ = ["REGISTRY", "RobotModel", "get_robot", "register", "CRSA465", "PlanarArm",
           "PlanarArmConfig"]
