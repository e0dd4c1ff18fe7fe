"""Atomic loads and stores on an int64 array, for two threads meeting inside numba code.

The two-core merge (:func:`framework.kernels._beam_update.finish_increments`) has each core
announce that it is done and wait for the other without returning to Python: there, every
hand-over of the GIL between the two threads cost a thread wake-up (30-50 us on the
benchmark machine), three or four of them per batch. A plain array load in a waiting loop
may be hoisted out of it by the compiler, so the flags are read with an acquire load and
written with a release store (LLVM atomics; on x86 plain moves that the compiler keeps).
"""

from __future__ import annotations

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


def _item_pointer(context, builder, arrty, arr, idx):
    ary = context.make_array(arrty)(context, builder, arr)
    return cgutils.get_item_pointer(context, builder, arrty, ary, [idx], wraparound=False)


@intrinsic
def load_acquire(typingctx, arr, idx):
    """``arr[idx]`` read with acquire ordering (``arr``: C-contiguous int64, 1-D)."""
    if not (isinstance(arr, types.Array) and arr.dtype == types.int64 and arr.ndim == 1):
        return None

    def codegen(context, builder, sig, args):
        ptr = _item_pointer(context, builder, sig.args[0], args[0], args[1])
        return builder.load_atomic(ptr, "acquire", 8)

    return types.int64(arr, idx), codegen


@intrinsic
def store_release(typingctx, arr, idx, value):
    """``arr[idx] = value`` written with release ordering (``arr`` as :func:`load_acquire`)."""
    if not (isinstance(arr, types.Array) and arr.dtype == types.int64 and arr.ndim == 1):
        return None

    def codegen(context, builder, sig, args):
        ptr = _item_pointer(context, builder, sig.args[0], args[0], args[1])
        val = context.cast(builder, args[2], sig.args[2], types.int64)
        builder.store_atomic(val, ptr, "release", 8)
        return context.get_dummy_value()

    return types.none(arr, idx, value), codegen
