"""The one exception type users see for their mistakes, and the one for diverging runs;
plus the per-joint check that several config builders share."""

import math
import reprlib

import numpy as np

MAX_VALUE_CHARS = 80  # a value quoted in a message: at most this many characters
MAX_FIELD_CHARS = 100
MAX_ALLOWED_CHARS = 400

_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict = 3, 6, 6, 6
_REPR.maxset = _REPR.maxfrozenset = _REPR.maxdeque = _REPR.maxarray = 6
_REPR.maxstring, _REPR.maxlong, _REPR.maxother = MAX_VALUE_CHARS, 40, 40


def printable(text: str, limit: int | None = None) -> str:
    """`text` with every non-printable character (terminal escapes, NUL, bidi controls,
    newlines) written as a Python escape, cut to `limit` characters with an ellipsis in
    the middle (so a path keeps its start and its end)."""
    text = str(text)
    if limit is not None and len(text) > limit:
        head = (limit - 1) * 2 // 3
        text = text[:head] + "…" + text[len(text) - (limit - 1 - head):]
    if not text.isprintable():
        text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    return text


def summarise(value, limit: int = MAX_VALUE_CHARS) -> str:
    """A bounded, printable repr of a value for a message: at most `limit` characters
    (with an ellipsis) however large or deeply nested the value (YAML alias bombs, 5 MB
    names), non-printable characters escaped."""
    if isinstance(value, str):
        text, keep = repr(value[:4 * limit]) if len(value) > 4 * limit else repr(value), limit - 3
        while len(text) > limit or (len(value) > 4 * limit and "…" not in text):
            head = keep * 2 // 3  # keep the start and the end (a path's file name)
            text, keep = repr(value[:head] + "…" + value[len(value) - (keep - head - 1):]), keep - 4
    else:
        try:
            text = _REPR.repr(value)
        except Exception:  # a value whose repr fails (an int of > 4300 digits): its type
            text = f"<{type(value).__name__}>"
    if len(text) > limit:
        text = text[:limit - 1] + "…"
    return printable(text)


class SensorlessError(Exception):
    """Base class of the errors this package raises on purpose."""


class ConfigError(SensorlessError, ValueError):
    """A user mistake: bad scenario, argument, pose or path (exit status 2 on the command line).

    The message is one line naming the field (dotted path), the value given and what is
    allowed; the CLI prints it without a traceback. Every part is bounded and printable
    (see ``summarise``): a message is never longer than a few hundred characters and never
    carries a raw control character.

    Parameters
    ----------
    field : str
        The dotted setting, e.g. ``"controller.eta"``; kept as ``field``.
    value : object
        The value given; kept as ``value``.
    allowed : str
        What is allowed (or why it is refused); kept as ``allowed``.
    """

    def __init__(self, field: str, value, allowed: str):
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{printable(field, MAX_FIELD_CHARS)}: got {summarise(value)}; "
                         f"{printable(allowed, MAX_ALLOWED_CHARS)}")


class IncompatibleError(ConfigError):
    """A valid setting that cannot be combined with another valid one (e.g. an adaptive
    observer model with a controller that does not adapt). `compare` reports such a
    combination as "not run" instead of refusing the whole command."""


class TimingError(ConfigError):
    """A call at the wrong time in the per-step API (`RealtimeController.step` / `miss`):
    not the next control instant (repeated, backwards, skipped, off the grid), past the
    end, or a miss before the first sample. A ConfigError (field ``"t"``) for programs
    that caught that before it had its own type; nothing changed, so the caller may
    call again with the right instant."""


class DivergenceError(SensorlessError, ArithmeticError):
    """A computed quantity left its bounds (non-finite, or beyond a configured limit).

    The message is one line naming the quantity, its value and the bound. Raised by the
    per-step controller (``realtime``) instead of returning a torque a real drive must not
    receive.

    Parameters
    ----------
    quantity : str
        What diverged, e.g. ``"tau"``; kept as ``quantity``.
    value : object
        Its value; kept as ``value``.
    bound : str
        The bound it broke; kept as ``bound``.
    """

    def __init__(self, quantity: str, value, bound: str):
        self.quantity = quantity
        self.value = value
        self.bound = bound
        super().__init__(f"{quantity}: computed {value!r}; {bound}")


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


def scalar_or_per_joint(field: str, values, n: int, unit: str) -> np.ndarray:
    """`values` (one number for every joint, or n numbers) as n finite numbers >= 0 (a float
    array), or a ConfigError naming `field`."""
    if np.ndim(values) == 0:
        try:
            x = float(values)
        except (TypeError, ValueError):
            x = math.nan
        if not (math.isfinite(x) and x >= 0.0) or isinstance(values, (bool, np.bool_)):
            raise ConfigError(field, values, f"allowed: a finite number >= 0 ({unit}) or "
                                             f"{n} of them, one per joint")
        return np.full(n, x)
    try:
        array = np.asarray(values, float)
    except (TypeError, ValueError):
        array = None
    if array is None or array.shape != (n,) or not np.all(np.isfinite(array) & (array >= 0)):
        raise ConfigError(field, list(values), f"allowed: {n} finite numbers >= 0 ({unit}), "
                                               "one per joint, or one for every joint")
    return array
