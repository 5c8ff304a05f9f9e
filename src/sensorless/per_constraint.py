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
    max_abs(v)          max_r |v_r|
    finite(v)           every v_r finite
    force_errors(lam, lam_des, lam_hat)   the loop's per-sample force statistics

For a float the last three are the float code the loop always had (no loop over r), so
the m = 1 loop compiles to what it was.
"""

from __future__ import annotations

import math

from numba import njit, types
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


def max_abs(v):
    """max_r |v_r|."""
    return abs(v) if isinstance(v, float) else max(abs(x) for x in v)


def finite(v):
    """Whether every entry is finite."""
    return math.isfinite(v) if isinstance(v, float) else all(math.isfinite(x) for x in v)


def force_errors(lam, lam_des, lam_hat):
    """(max_r |lam_r - lam_des_r|, sum_r of its squares, max_r |lam_hat_r - lam_r|, sum_r of
    its squares, sum_r (lam_hat_r - lam_r), min_r lam_r) of one sample."""
    lam, lam_des, lam_hat = (([v] if isinstance(v, float) else list(v))
                             for v in (lam, lam_des, lam_hat))
    track = [abs(a - b) for a, b in zip(lam, lam_des)]
    est = [h - a for h, a in zip(lam_hat, lam)]
    return (max(track), sum(e * e for e in track), max(abs(e) for e in est),
            sum(e * e for e in est), sum(est), min(lam))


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


@overload(max_abs, **_OPTIONS)
def _max_abs(v):
    if _scalar(v):
        return lambda v: abs(v)
    if isinstance(v, types.UniTuple):
        return lambda v: _tuple_max_abs(v)
    return None


@njit(cache=True, error_model="numpy")
def _tuple_max_abs(v):  # not inlined: numba's inliner loses a loop-carried local
    out = 0.0
    for r in range(len(v)):
        out = max(out, abs(v[r]))
    return out


@overload(finite, **_OPTIONS)
def _finite(v):
    if _scalar(v):
        return lambda v: math.isfinite(v)
    if isinstance(v, types.UniTuple):
        def impl(v):
            for r in range(len(v)):
                if not math.isfinite(v[r]):
                    return False
            return True
        return impl
    return None


@overload(force_errors, **_OPTIONS)
def _force_errors(lam, lam_des, lam_hat):
    if _scalar(lam):
        def impl(lam, lam_des, lam_hat):
            e = abs(lam - lam_des)
            f = lam_hat - lam
            return e, e * e, abs(f), f * f, f, lam
        return impl
    if isinstance(lam, types.UniTuple):
        def impl(lam, lam_des, lam_hat):
            track_max = 0.0
            track_ssq = 0.0
            est_max = 0.0
            est_ssq = 0.0
            est_sum = 0.0
            lam_min = math.inf
            for r in range(len(lam)):
                e = abs(lam[r] - lam_des[r])
                f = lam_hat[r] - lam[r]
                track_max = max(track_max, e)
                track_ssq += e * e
                est_max = max(est_max, abs(f))
                est_ssq += f * f
                est_sum += f
                lam_min = min(lam_min, lam[r])
            return track_max, track_ssq, est_max, est_ssq, est_sum, lam_min
        return impl
    return None
