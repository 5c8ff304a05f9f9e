"""Borrowed array views: numba arrays without reference counting, for the hot loop.

Numba counts references to every array it passes across a call that may raise, with
atomic instructions: about 13 ns per array and call, which for the dozens of arrays of a
control step (state, parameters, scratch, references, logs) costs more than the physics,
and makes threads that share reference arrays contend for the same cache line. A
*borrowed* view points at the same memory but carries no reference count (a null
meminfo, like a view of foreign memory), so passing it around is free.

Rule of use: borrow only what is kept alive for longer than the borrowed view is used,
i.e. a function's own arguments (the caller holds them for the duration of the call).
Never return a borrowed view or store it. With NUMBA_DISABLE_JIT=1, `borrowed` is the
identity.
"""

from __future__ import annotations

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic, overload


def borrowed(value):
    """`value` (an array, or a tuple of arrays, scalars and tuples) with its arrays borrowed."""
    return value


def _borrow(context, builder, ty, value):
    if isinstance(ty, types.Array):
        src = context.make_array(ty)(context, builder, value=value)
        view = context.make_array(ty)(context, builder)
        for name in ("nitems", "itemsize", "data", "shape", "strides"):
            setattr(view, name, getattr(src, name))
        view.meminfo = cgutils.get_null_value(view.meminfo.type)
        view.parent = cgutils.get_null_value(view.parent.type)
        return view._getvalue()
    if isinstance(ty, types.BaseTuple):
        items = [_borrow(context, builder, item_ty, builder.extract_value(value, i))
                 for i, item_ty in enumerate(ty.types)]
        return context.make_tuple(builder, ty, items)
    if context.enable_nrt:  # anything else is returned as a new reference
        context.nrt.incref(builder, ty, value)
    return value


@intrinsic
def _borrowed(typingctx, value):
    def codegen(context, builder, signature, args):
        return _borrow(context, builder, value, args[0])

    return value(value), codegen


@overload(borrowed, jit_options={"cache": True})
def _borrowed_overload(value):
    return lambda value: _borrowed(value)
