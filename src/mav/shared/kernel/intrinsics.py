"""The kernel's two LLVM intrinsics, each with a pure-Python twin for ``NUMBA_DISABLE_JIT=1``.

``sincos`` calls libm's sincos (one call for both, as gcc -O3 emits for C code); ``atomic_fetch_add``
hands out episodes to the batch's workers. With the JIT disabled an ``@intrinsic`` cannot be
called, so the twins (math.sin and math.cos, a plain read-add-write on a sequential ``prange``)
take their place; a test holds the interpreted kernel's results equal to the compiled ones.
"""

from __future__ import annotations

import math

from numba import config

if config.DISABLE_JIT:

    def sincos(x):
        """(sin x, cos x)."""
        return math.sin(x), math.cos(x)

    def atomic_fetch_add(counter, index, value):
        """Add ``value`` to counter[index]; return the old value (sequential: no other thread)."""
        old = counter[index]
        counter[index] += value
        return old

else:
    from llvmlite import ir
    from numba.core import cgutils, types
    from numba.extending import intrinsic

    @intrinsic
    def sincos(typingctx, x):
        """(sin x, cos x) in one call of libm's sincos, as gcc -O3 emits for C code."""
        sig = types.UniTuple(types.float64, 2)(types.float64)

        def codegen(context, builder, signature, args):
            dbl = ir.DoubleType()
            fnty = ir.FunctionType(ir.VoidType(), [dbl, dbl.as_pointer(), dbl.as_pointer()])
            fn = cgutils.get_or_insert_function(builder.module, fnty, "sincos")
            s = cgutils.alloca_once(builder, dbl)
            c = cgutils.alloca_once(builder, dbl)
            builder.call(fn, [args[0], s, c])
            return context.make_tuple(builder, signature.return_type, [builder.load(s), builder.load(c)])

        return sig, codegen

    @intrinsic
    def atomic_fetch_add(typingctx, counter, index, value):
        """Atomically add ``value`` to counter[index] (an int64 array); return the old value."""
        sig = types.int64(counter, index, value)

        def codegen(context, builder, signature, args):
            arr, idx, val = args
            aryty = signature.args[0]
            ary = context.make_array(aryty)(context, builder, arr)
            ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [idx])
            return builder.atomic_rmw("add", ptr, val, "seq_cst")

        return sig, codegen
