"""Scratch arrays on a compiled kernel's stack.

``stack_doubles(count)`` makes an intrinsic that returns a pointer to ``count``
doubles on the stack of the kernel that calls it (``numba.carray(ptr, shape)``
gives the array). LLVM knows that such memory overlaps none of the arrays the
kernel was given, so a loop that writes accumulators there and reads the
inputs vectorises without run-time overlap checks (with the accumulators in a
heap array, LLVM versions the loop with one check per pair of pointers each
time it starts). The memory is the caller's frame: it must not be returned.

numba's on-disk cache does not follow an intrinsic into this module: after
editing it, ``make clean-kernels``.
"""

from __future__ import annotations

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


def stack_doubles(count: int):
    """An intrinsic ``scratch() -> float64*`` to ``count`` doubles on the caller's stack."""
    if count <= 0:
        raise ValueError(f"a stack scratch needs a positive size, got {count}")

    @intrinsic
    def scratch(typingctx):
        def codegen(context, builder, signature, args):
            return cgutils.alloca_once(builder, context.get_value_type(types.float64), size=count)

        return types.CPointer(types.float64)(), codegen

    return scratch
