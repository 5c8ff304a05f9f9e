"""Arrays reached from one address: compiled calls from Python that unbox almost nothing.

A call of a numba function from Python types every argument (numba's dispatcher) and
unboxes it: measured on the 2-core VM, about 60 ns per array, and 0.85 us for a typed
list holding a tuple of bundles, plus the reference counts of every array taken out of it
(benchmarks/README.md, row (e)). For the per-step API, whose whole compiled step costs
about 0.5 us, that was three quarters of the call. So the per-step API keeps its arrays
(state buffer, references, the kinds' bundles) in a `Record`: the native value of the
tuple of arrays, stored once as *borrowed* views (no reference count, see `borrow`) in a
buffer the record owns, and its kernels `load` that value from the buffer's address. The
kernel is then called through its compiled entry point (`entry_point`) with scalars, the
one sample array and `None` for the record's type: no typing, no unboxing of the state.

Safety rests on two rules, both kept by `Record`: the arrays outlive the record (it holds
them), and they are never replaced, only written in place. The entry point does not check
its arguments' types as the dispatcher would: the caller passes exactly the types it was
compiled for (a float64 1-d array must be checked by the caller to be one, since numba's
unboxing trusts the number of dimensions).
"""

from __future__ import annotations

import numpy as np
from numba import njit, typeof, types
from numba.core import errors
from numba.extending import intrinsic

from .borrow import _borrow


def _storable(ty) -> bool:
    """Arrays, numbers and (nested) tuples of them: values whose borrowed copy owns nothing."""
    if isinstance(ty, types.Array):
        return True
    if isinstance(ty, types.BaseTuple):
        return all(_storable(item) for item in ty.types)
    return isinstance(ty, (types.Number, types.Boolean))


@intrinsic
def _native_size(typingctx, typeref):
    ty = typeref.instance_type

    def codegen(context, builder, signature, args):
        return context.get_constant(types.intp, context.get_abi_sizeof(context.get_value_type(ty)))

    return types.intp(typeref), codegen


@intrinsic
def _store(typingctx, value, address):
    if not _storable(value):
        raise errors.TypingError(f"native.store: {value} holds more than arrays and numbers")

    def codegen(context, builder, signature, args):
        ty = signature.args[0]
        pointer = builder.inttoptr(args[1], context.get_value_type(ty).as_pointer())
        builder.store(_borrow(context, builder, ty, args[0]), pointer)
        return context.get_dummy_value()

    return types.none(value, address), codegen


@intrinsic
def load(typingctx, address, typeref):
    """Inside a kernel: the value a `Record` of type typeref.instance_type stored at
    address, with borrowed arrays (valid while the record lives)."""
    ty = typeref.instance_type

    def codegen(context, builder, signature, args):
        return builder.load(builder.inttoptr(args[0], context.get_value_type(ty).as_pointer()))

    return ty(address, typeref), codegen


@njit(cache=True)
def _size_of(typeref):
    return _native_size(typeref)


@njit(cache=True)
def _store_at(value, address):
    _store(value, address)


class Record:
    """`value` (a tuple of arrays, numbers and tuples) stored natively at `address`.

    The record holds `value`, so its arrays live as long as it; write them in place only.
    `type_ref` is the numba type to compile the kernels that `load` it for.
    """

    def __init__(self, value):
        self.value = value
        self.type_ref = types.TypeRef(typeof(value))
        size = int(_size_of(self.type_ref))
        self._memory = np.zeros(-(-size // 8), dtype=np.uint64)  # 8-byte aligned
        self.address = int(self._memory.ctypes.data)
        _store_at(value, self.address)

    def __reduce_ex__(self, protocol):
        raise TypeError("a native.Record holds addresses: it cannot be copied or pickled")


def entry_point(dispatcher, argtypes):
    """The compiled entry point of `dispatcher` for exactly `argtypes` (compiled, or loaded
    from numba's cache, if needed): a callable that unboxes its arguments as those types
    without checking them."""
    argtypes = tuple(argtypes)
    dispatcher.compile(argtypes)
    return dispatcher.overloads[argtypes].entry_point


__all__ = ["Record", "entry_point", "load"]
