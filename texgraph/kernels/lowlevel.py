"""LLVM-level helpers for vectorisable numba kernels: stack arrays, unchecked 32-bit table
lookups and packed-field decoding.

Why: LLVM only vectorises a loop with table gathers when it can prove the stores do not
alias the table; arrays on the kernel's own stack (``stack_array``) give it that proof.
numba widens int32 arithmetic to int64, which halves the vector width of gathers and shifts;
``lut`` and ``gfield`` keep them 32-bit. An edit here reaches the kernels that inline these
helpers through the kernel cache's source digest (compile_cache), not numba's per-file key.
"""

from __future__ import annotations

from llvmlite import ir
from numba import carray, njit, types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def stack_ptr(typingctx, n, dtype):
    """A pointer to ``n`` (a literal int) elements of ``dtype`` on the caller's stack."""
    if not isinstance(n, types.IntegerLiteral) or not isinstance(dtype, types.NumberClass):
        return None
    ty = dtype.instance_type

    def codegen(context, builder, signature, args):
        return cgutils.alloca_once(builder, context.get_data_type(ty), size=n.literal_value)

    return types.CPointer(ty)(n, dtype), codegen


@intrinsic
def lut(typingctx, arr, idx):
    """``arr.data[idx]`` with a 32-bit index and no checks (the caller guarantees range)."""
    if not isinstance(arr, types.Array) or not isinstance(idx, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        data = context.make_array(signature.args[0])(context, builder, args[0]).data
        i = args[1]
        if signature.args[1].bitwidth > 32:
            i = builder.trunc(i, ir.IntType(32))
        return builder.load(builder.gep(data, [i], inbounds=True))

    return arr.dtype(arr, idx), codegen


@intrinsic
def gfield(typingctx, code, k, dtype):
    """Field ``k`` (a literal) of a packed gradient code as ``dtype``, in int32 arithmetic
    (numba would widen the shifts to int64 and halve the vector width)."""
    if not isinstance(code, types.Integer) or not isinstance(k, types.IntegerLiteral):
        return None
    ty = dtype.instance_type

    def codegen(context, builder, signature, args):
        i32 = ir.IntType(32)
        v = args[0]
        if signature.args[0].bitwidth != 32:
            v = builder.trunc(v, i32)
        if k.literal_value:
            v = builder.shl(v, ir.Constant(i32, 2 * k.literal_value))
        return builder.sitofp(builder.ashr(v, ir.Constant(i32, 30)), context.get_value_type(ty))

    return ty(code, k, dtype), codegen


@njit(inline="always")  # numba-level inlining: the alloca must live in the caller's frame
def stack_array(n, dtype):
    """A C array of ``n`` (a literal int) ``dtype`` elements on the caller's stack."""
    return carray(stack_ptr(n, dtype), n)


def readonly(a):
    """A read-only view of ``a``: kernels always see read-only inputs, so whether a caller's
    array happens to be writable does not compile (and cache) a second specialisation."""
    v = a.view()
    v.flags.writeable = False
    return v
