"""The kernel's LLVM intrinsics, with pure-Python twins for ``NUMBA_DISABLE_JIT=1``.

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

    def atomic_load(counter, index):
        """counter[index] (sequential: no other thread)."""
        return counter[index]

    def spin_pause():
        """Nothing to wait for (sequential)."""

else:
    import platform

    from llvmlite import ir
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

    @intrinsic
    def atomic_load(typingctx, counter, index):
        """counter[index] (an int64 array), read atomically (acquire): a spin loop's read, which
        leaves the cache line shared, where a read-modify-write would take it from the writer."""
        sig = types.int64(counter, index)

        def codegen(context, builder, signature, args):
            arr, idx = args
            aryty = signature.args[0]
            ary = context.make_array(aryty)(context, builder, arr)
            ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [idx])
            return builder.load_atomic(ptr, "acquire", 8)

        return sig, codegen

    _X86 = platform.machine().lower() in ("x86_64", "amd64", "i386", "i686")

    @intrinsic
    def spin_pause(typingctx):
        """The CPU's spin-wait hint (x86 ``pause``): a spinning thread leaves its core's other
        hardware thread the execution units, and leaves the loop sooner when the value changes.
        Nothing on other machines."""
        sig = types.void()

        def codegen(context, builder, signature, args):
            if _X86:
                fnty = ir.FunctionType(ir.VoidType(), [])
                fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.x86.sse2.pause")
                builder.call(fn, [])
            return context.get_dummy_value()

        return sig, codegen
