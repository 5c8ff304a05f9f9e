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

from numba import config as numba_config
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


def _matrix_python(flat, rows, cols):
    return flat[:rows * cols].reshape((rows, cols))


def _flat_python(array):
    return array.reshape(array.size)


def _view(context, builder, src_ty, src, out_ty, shape):
    """A borrowed C-contiguous view of the array `src` with `shape` (LLVM ints)."""
    source = context.make_array(src_ty)(context, builder, value=src)
    view = context.make_array(out_ty)(context, builder)
    itemsize = context.get_constant(types.intp, context.get_abi_sizeof(
        context.get_data_type(out_ty.dtype)))
    strides, stride = [], itemsize
    for extent in reversed(shape):
        strides.insert(0, stride)
        stride = builder.mul(stride, extent)
    context.populate_array(view, data=source.data, shape=shape, strides=strides,
                           itemsize=itemsize, meminfo=None)
    return view._getvalue()


@intrinsic
def _matrix(typingctx, flat, rows, cols):
    if not (isinstance(flat, types.Array) and flat.ndim == 1 and flat.layout == "C"
            and isinstance(rows, types.Integer) and isinstance(cols, types.Integer)):
        return None
    out = types.Array(flat.dtype, 2, "C")

    def codegen(context, builder, signature, args):
        shape = [context.cast(builder, args[i], signature.args[i], types.intp) for i in (1, 2)]
        return _view(context, builder, flat, args[0], out, shape)

    return out(flat, rows, cols), codegen


@intrinsic
def _flat(typingctx, array):
    if not (isinstance(array, types.Array) and array.layout == "C"):
        return None
    out = types.Array(array.dtype, 1, "C")

    def codegen(context, builder, signature, args):
        source = context.make_array(array)(context, builder, value=args[0])
        return _view(context, builder, array, args[0], out, [source.nitems])

    return out(array), codegen


# Intrinsics rather than overloads: an overload returning an array view would be a
# function returning an array it was not given, which numba refuses without NRT.
matrix = _matrix_python if numba_config.DISABLE_JIT else _matrix
matrix.__doc__ = """matrix(flat, rows, cols): the first rows * cols items of the contiguous
1-D array `flat` as a borrowed C-contiguous (rows, cols) view (rule of use above).

Compiled, this is pointer arithmetic; numba's own `reshape` calls an external C helper
(numba_attempt_nocopy_reshape) per view, which is also an optimisation barrier: the
floats a kernel holds in registers are spilled around it. In the adaptive hybrid law
(three views per step) that was 50 ns of its 200 (issue 11, benchmarks/README.md).
Sizes are not checked (the kernels' scratch declarations are, at prepare)."""
flat = _flat_python if numba_config.DISABLE_JIT else _flat
flat.__doc__ = """flat(array): the C-contiguous `array` (any dimensions) as a borrowed 1-D
view of all its items, without numba's reshape (see `matrix`)."""
