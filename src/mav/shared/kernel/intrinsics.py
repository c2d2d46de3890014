"""The kernel's LLVM intrinsic, with a pure-Python twin for ``NUMBA_DISABLE_JIT=1``.

``atomic_fetch_add`` hands out episodes to the batch's workers. With the JIT disabled an
``@intrinsic`` cannot be called, so the twin (a plain read-add-write on a sequential ``prange``)
takes its place; a test holds the interpreted kernel's results equal to the compiled ones. (The
transcendental functions are ``fmath``'s, docs/model.md §12; its ``sqrt`` has its own twin.)
"""

from __future__ import annotations

from numba import config

if config.DISABLE_JIT:

    def atomic_fetch_add(counter, index, value):
        """Add ``value`` to counter[index]; return the old value (sequential: no other thread)."""
        old = counter[index]
        counter[index] += value
        return old

else:
    from numba.core import cgutils, types
    from numba.extending import intrinsic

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
