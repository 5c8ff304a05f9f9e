"""sensorless: position/force control of robot arms without force and velocity sensors.

    import sensorless
    result = sensorless.simulate(sensorless.scenarios.load("paper-fig4"))

The curated public API; everything else lives in the submodules named in README.
"""

from . import _numba_cache

NUMBA_CACHE = _numba_cache.configure()  # before any kernel module is imported

from . import scenarios
from .batch import simulate_batch
from .config import Scenario
from .errors import ConfigError, DivergenceError, SensorlessError, TimingError
from .plant import ConstrainedPlant
from .realtime import BudgetOverrun, ImplausibleSample, RealtimeController
from .results import Result
from .robots import CRSA465, get_robot
from .simulate import simulate
from .surfaces import InclinedLine

__all__ = ["BudgetOverrun", "ConfigError", "DivergenceError", "ImplausibleSample",
           "SensorlessError", "TimingError", "ConstrainedPlant", "CRSA465", "get_robot",
           "InclinedLine", "RealtimeController", "Result", "Scenario", "scenarios", "simulate",
           "simulate_batch"]
