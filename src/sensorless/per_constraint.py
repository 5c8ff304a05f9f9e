"""Values per constraint in the compiled code: a float for m = 1, a tuple of m floats for m > 1.

The contact force lam, its estimate lam_hat and the constraint value phi have one entry per
constraint (the paper's lambda in R^m, eqs. 1-6). A surface kind with m = 1 (the inclined
line, plane, sphere, cylinder) gives them as floats, as the paper's loop always did, so its
compiled code is unchanged; a kind with m > 1 (`surfaces_groove`: m = 2) gives tuples,
which, like floats, are values (no allocation, no reference counting, nothing aliased).
The desired force lam_des[k] is a float (references (K,)) or a row (references (K, m)).
These helpers read all three forms alike; numba picks the form from the type when it
compiles, and inlines them (for a float, `count` is the constant 1):

    count(v)            m
    component(v, r)     v_r
    store(out, k, v)    out[k] = v (1-D out), out[k, r] = v_r (2-D out)
    zero_like(v)        0.0, or a tuple of m zeros
"""

from __future__ import annotations

from numba import types
from numba.extending import overload


def count(v):
    """The number of constraints m of a per-constraint value."""
    return 1 if isinstance(v, float) else len(v)


def component(v, r):
    """Entry r of a per-constraint value."""
    return v if isinstance(v, float) else v[r]


def store(out, k, v):
    """Write the per-constraint value v into row k of out."""
    if out.ndim == 1:
        out[k] = v
    else:
        for r in range(out.shape[1]):
            out[k, r] = v[r]


def zero_like(v):
    """0.0 or a tuple of zeros, of v's form."""
    return 0.0 if isinstance(v, float) else (0.0,) * len(v)


_OPTIONS = {"inline": "always", "jit_options": {"cache": True, "error_model": "numpy"}}


def _scalar(v):
    return isinstance(v, (types.Float, types.Integer))


@overload(count, **_OPTIONS)
def _count(v):
    if _scalar(v):
        return lambda v: 1
    if isinstance(v, types.UniTuple):
        m = v.count
        return lambda v: m
    if isinstance(v, types.Array):
        return lambda v: v.shape[0]
    return None


@overload(component, **_OPTIONS)
def _component(v, r):
    if _scalar(v):
        return lambda v, r: v
    if isinstance(v, (types.UniTuple, types.Array)):
        return lambda v, r: v[r]
    return None


@overload(store, **_OPTIONS)
def _store(out, k, v):
    if out.ndim == 1 and _scalar(v):
        def impl(out, k, v):
            out[k] = v
        return impl
    if out.ndim == 2 and isinstance(v, (types.UniTuple, types.Array)):
        def impl(out, k, v):
            for r in range(out.shape[1]):
                out[k, r] = v[r]
        return impl
    return None


@overload(zero_like, **_OPTIONS)
def _zero_like(v):
    if _scalar(v):
        return lambda v: 0.0
    if isinstance(v, types.UniTuple):
        return _ZEROS.get(v.count)
    return None


# zero tuples by m (written out: numba caches only functions defined in a file)
_ZEROS = {2: lambda v: (0.0, 0.0), 3: lambda v: (0.0, 0.0, 0.0),
          4: lambda v: (0.0, 0.0, 0.0, 0.0)}
