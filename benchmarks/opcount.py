"""Count the floating-point work of one control step of `paper-fig2-3` (run by run.py).

Runs the closed loop as plain Python (NUMBA_DISABLE_JIT=1, set before numba is imported)
on arrays whose elements count every arithmetic operation done on them, with the math
functions the kernels call replaced by counting ones, and prints the counts per control
step as JSON. This is the same code the compiled loop runs, so the counts are those of
its arithmetic (the compiler may fold a few constants; it adds nothing).
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections import Counter

os.environ["NUMBA_DISABLE_JIT"] = "1"

import numpy as np  # noqa: E402

COUNTS = Counter()


def _count(kind, value):
    COUNTS[kind] += 1
    return Counted(value)


class Counted(float):
    """A float that counts the arithmetic done with it."""

    def __add__(self, other): return _count("add", float(self) + float(other))
    def __radd__(self, other): return _count("add", float(other) + float(self))
    def __sub__(self, other): return _count("add", float(self) - float(other))
    def __rsub__(self, other): return _count("add", float(other) - float(self))
    def __mul__(self, other): return _count("mul", float(self) * float(other))
    def __rmul__(self, other): return _count("mul", float(other) * float(self))
    def __truediv__(self, other): return _count("div", float(self) / float(other))
    def __rtruediv__(self, other): return _count("div", float(other) / float(self))
    def __neg__(self): return _count("sign", -float(self))
    def __abs__(self): return _count("sign", abs(float(self)))

    def __pow__(self, exponent):
        assert exponent == 2, "only squares occur in the kernels"
        return _count("mul", float(self) * float(self))

    def _compare(op):
        def compare(self, other):
            COUNTS["compare"] += 1
            return op(float(self), float(other))
        return compare

    __lt__ = _compare(float.__lt__)
    __le__ = _compare(float.__le__)
    __gt__ = _compare(float.__gt__)
    __ge__ = _compare(float.__ge__)
    __eq__ = _compare(float.__eq__)
    __ne__ = _compare(float.__ne__)
    __hash__ = float.__hash__


def _counting(name, kind):
    original = getattr(math, name)

    def counted(*args):
        COUNTS[kind] += 1
        result = original(*[float(a) for a in args])
        return Counted(result) if isinstance(result, float) else result

    setattr(math, name, counted)


for name, kind in (("sin", "sin"), ("cos", "cos"), ("tanh", "tanh"), ("exp", "exp"),
                   ("log", "log"), ("sqrt", "sqrt"), ("hypot", "hypot"), ("floor", "compare"),
                   ("isfinite", "compare")):
    _counting(name, kind)


def counted_arrays(value):
    """Every float array in `value` (nested tuples) as an object array of Counted."""
    if isinstance(value, tuple) and hasattr(type(value), "_fields"):  # a named group
        return type(value)(*(counted_arrays(v) for v in value))
    if isinstance(value, tuple):
        return tuple(counted_arrays(v) for v in value)
    if isinstance(value, np.ndarray) and value.dtype == np.float64:
        out = np.empty(value.shape, dtype=object)
        out.flat[:] = [Counted(v) for v in value.flat]
        return out
    if isinstance(value, float):
        return Counted(value)
    return value


class _CountingNumpy:
    """numpy for the loop module, with empty/zeros giving counted object arrays."""

    def __getattr__(self, name):
        return getattr(np, name)

    @staticmethod
    def empty(shape, dtype=float):
        return counted_arrays(np.zeros(shape, dtype)) if dtype is float else np.empty(shape, dtype)

    zeros = empty


def main(steps=40):
    from sensorless import loop, scenarios
    from sensorless.simulate import loop_arguments, prepare

    loop.np = _CountingNumpy()
    prep = prepare(scenarios.load("paper-fig2-3"))
    args = loop_arguments(prep, keep=True)
    references = type(args.references)(*(a[:steps] for a in args.references))
    logs = args.logs
    logs = type(logs)(logs[0], *[a[:steps] for a in logs[1:]])
    args = counted_arrays(args._replace(references=references, logs=logs))
    COUNTS.clear()
    n_done, status, _ = loop.closed_loop(args)
    assert n_done == steps and status == loop.OK
    per_step = {kind: count / steps for kind, count in sorted(COUNTS.items())}
    json.dump({"steps": steps, "per_step": per_step}, sys.stdout)


if __name__ == "__main__":
    main()
