"""Field checks for the config dataclasses' `__post_init__`: the one place values are checked.

Every config class names its section (`SECTION`, e.g. "observer", "plant.contact"); each
helper reads a field, checks it, stores the normalised value (float, int, tuple of floats)
on the frozen instance and raises ConfigError naming the dotted field otherwise. The file
loader (`configio`) and the library (`Scenario(...)`, `dataclasses.replace`) both end here,
so a value gets the same check and the same message either way.

Numbers: int, float and numpy integer/floating scalars; bools are not numbers, NaN and
infinities are refused everywhere, complex values are not numbers.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from .errors import ConfigError


def path(obj, name: str) -> str:
    section = getattr(obj, "SECTION", "")
    return f"{section}.{name}" if section else name


def _set(obj, name, value):
    object.__setattr__(obj, name, value)


def _is_number(value) -> bool:
    return (isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)))


def as_float(field: str, value) -> float:
    """A finite float from an int, float or numpy real scalar; ConfigError otherwise."""
    if not _is_number(value):
        raise ConfigError(field, value, "expected a number")
    try:
        number = float(value)  # an int beyond float range raises OverflowError
    except OverflowError:
        raise ConfigError(field, value, "expected a finite number") from None
    if not math.isfinite(number):
        raise ConfigError(field, value, "expected a finite number")
    return number


def number(obj, name, *, minimum=None, maximum=None, strict=False, allowed=None):
    """Field `name` as a finite float within [minimum, maximum] (open at minimum if strict)."""
    field = path(obj, name)
    value = getattr(obj, name)
    x = as_float(field, value)
    low = minimum is not None and (x <= minimum if strict else x < minimum)
    high = maximum is not None and x > maximum
    if low or high:
        if allowed is None:
            bound = ("> " if strict else ">= ") + f"{minimum:g}" if minimum is not None else ""
            allowed = f"allowed: a finite number {bound}".rstrip()
            if maximum is not None:
                allowed += f" and <= {maximum:g}"
        raise ConfigError(field, value, allowed)
    _set(obj, name, x)
    return x


def positive(obj, *names, allowed=None):
    for name in names:
        number(obj, name, minimum=0.0, strict=True,
               allowed=allowed or "allowed: a positive number")


def nonnegative(obj, *names):
    for name in names:
        number(obj, name, minimum=0.0, allowed="allowed: a finite number >= 0")


def integer(obj, name, *, minimum=None, maximum=None, allowed=None):
    """Field `name` as an int (numpy integers accepted; bools and floats refused)."""
    field = path(obj, name)
    value = getattr(obj, name)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise ConfigError(field, value, "expected an integer")
    k = int(value)
    if (minimum is not None and k < minimum) or (maximum is not None and k > maximum):
        raise ConfigError(field, value, allowed or f"allowed: an integer from {minimum} to {maximum}")
    _set(obj, name, k)
    return k


def string(obj, name, *, choices=None):
    field = path(obj, name)
    value = getattr(obj, name)
    if not isinstance(value, str):
        raise ConfigError(field, value, "expected a string")
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:  # lone surrogates cannot be written back as TOML
        raise ConfigError(field, value, "expected a string of Unicode text") from None
    if choices is not None and value not in choices:
        raise ConfigError(field, value, f"allowed: {', '.join(repr(c) for c in choices)}")
    return value


def numbers_list(obj, name, *, optional=False, minimum=None, strict=False, allowed=None):
    """Field `name` as a non-empty tuple of finite floats (None kept if optional)."""
    field = path(obj, name)
    value = getattr(obj, name)
    if value is None and optional:
        return None
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or not value:
        raise ConfigError(field, value, "expected a non-empty list of numbers")
    items = []
    for item in value:
        if not _is_number(item):
            raise ConfigError(field, list(value), "expected a list of finite numbers")
        try:
            x = float(item)
        except OverflowError:
            x = math.inf
        if not math.isfinite(x):
            raise ConfigError(field, list(value), "expected a list of finite numbers")
        items.append(x)
    if minimum is not None and any((x <= minimum) if strict else (x < minimum) for x in items):
        raise ConfigError(field, list(value), allowed or
                          f"allowed: numbers {'>' if strict else '>='} {minimum:g}")
    _set(obj, name, tuple(items))
    return tuple(items)


def number_or_numbers(obj, name, *, minimum=None, allowed=None):
    """Field `name`: one finite number (stored as a float: the same for every joint) or a
    non-empty list of them (stored as a tuple: one per joint, its length checked where the
    robot is known), each >= minimum."""
    value = getattr(obj, name)
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return numbers_list(obj, name, minimum=minimum, allowed=allowed)
    return number(obj, name, minimum=minimum, allowed=allowed)


def poles_list(obj, name):
    """Field `name`: None or a non-empty list of real or complex numbers (no NaN)."""
    field = path(obj, name)
    value = getattr(obj, name)
    if value is None:
        return None
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or not value:
        raise ConfigError(field, value, "expected a non-empty list of numbers")
    items = []
    for item in value:
        if isinstance(item, (bool, np.bool_)) or not isinstance(item, numbers.Number):
            raise ConfigError(field, list(value), "expected a list of finite numbers")
        try:
            z = complex(item)
        except OverflowError:
            z = complex(math.inf)
        if not (math.isfinite(z.real) and math.isfinite(z.imag)):
            raise ConfigError(field, list(value), "expected a list of finite numbers")
        items.append(z if z.imag else z.real)
    _set(obj, name, tuple(items))
    return tuple(items)


def never_or_time(obj, name):
    """Field `name`: the string "never" or a finite time >= 0 in s."""
    field = path(obj, name)
    value = getattr(obj, name)
    if value == "never" and isinstance(value, str):
        return value
    if not _is_number(value) or not math.isfinite(float(value)) or float(value) < 0:
        raise ConfigError(field, value, 'allowed: "never" or a time >= 0 in s')
    _set(obj, name, float(value))
    return float(value)
