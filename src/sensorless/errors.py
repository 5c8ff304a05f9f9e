"""The one exception type users see for their mistakes, and the one for diverging runs;
plus the per-joint check that several config builders share."""

import numpy as np


class SensorlessError(Exception):
    """Base class of the errors this package raises on purpose."""


class ConfigError(SensorlessError, ValueError):
    """A user mistake: bad scenario, argument, pose or path.

    The message is one line naming the field (dotted path), the value given and what is
    allowed; the CLI prints it without a traceback and exits with status 2.
    """

    def __init__(self, field: str, value, allowed: str):
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field}: got {value!r}; {allowed}")


def nonnegative_per_joint(field: str, values, n: int, unit: str) -> np.ndarray:
    """`values` as n finite numbers >= 0 (a float array), or a ConfigError naming `field`.

    A list of zeros of any length (the defaults) means 0 for each of the n joints."""
    try:
        array = np.asarray(values, float)
    except (TypeError, ValueError):
        raise ConfigError(field, values, f"allowed: {n} finite numbers >= 0 ({unit})") from None
    if array.ndim == 1 and array.size and not np.any(array):
        return np.zeros(n)
    if array.shape != (n,) or not np.all(np.isfinite(array) & (array >= 0)):
        raise ConfigError(field, list(values), f"allowed: {n} finite numbers >= 0 ({unit})")
    return array
