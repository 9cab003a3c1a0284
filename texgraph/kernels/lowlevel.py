"""LLVM-level helpers for vectorisable numba kernels: stack arrays, row slices, unchecked
32-bit table lookups, 64-lane byte-table lookups and packed-field decoding.

Why: LLVM only vectorises a loop with table gathers when it can prove the stores do not
alias the table; arrays on the kernel's own stack (``stack_array``) give it that proof.
numba widens int32 arithmetic to int64, which halves the vector width of gathers and shifts;
``lut`` and ``gfield8`` keep them 32-bit. ``blut`` emits x86 intrinsics only when
numba's target has the feature (``_target_has``), so a kernel compiles on any CPU. An edit
here reaches the kernels that inline these helpers through the kernel cache's source digest
(compile_cache), not numba's per-file key.

Slices: a kernel's loop over [lo, hi) indexes slices of its arrays from 0 (``a[lo:hi]``, and
``rows`` for (N, k) arrays), never ``a[i]`` with i from lo or ``a[b0 + j]``: numba gives an
index that may be negative a wraparound select, which kept such loops scalar or made their
loads gathers (count_bad and copy_flat 12x and 11x slower, the noise kernels' point loads 15
% of a receding plane's tap kernel, footprint_box 5 ms a call at a 512^2 preview).
"""

from __future__ import annotations

from llvmlite import ir
from numba import carray, njit, types
from numba.core import cgutils
from numba.extending import intrinsic

# The options of a kernel's helper: LLVM inlines it into its callers (``forceinline``), and
# numba builds neither the CPython nor the cfunc wrapper, which only a call from Python needs
# (cold compilation of every kernel measured ~15 % shorter without them; bench/compile.py).
INLINE = {"forceinline": True, "no_cpython_wrapper": True, "no_cfunc_wrapper": True,
          "nogil": True}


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


@njit(inline="always")  # numba-level inlining: the alloca must live in the caller's frame
def stack_array(n, dtype):
    """A C array of ``n`` (a literal int) ``dtype`` elements on the caller's stack."""
    return carray(stack_ptr(n, dtype), n)


@njit(**INLINE)
def rows(a, lo, hi):
    """Rows [lo, hi) of a C-contiguous 2-D array as one flat slice, indexed from 0: row j's
    column c is element k j + c (k = a.shape[1]). With k written as a literal in the
    caller's index (``3 * j + c``) LLVM loads the rows as whole vectors and shuffles them."""
    k = a.shape[1]
    return a.reshape(-1)[k * lo:k * hi]


def readonly(a):
    """A read-only view of ``a``: kernels always see read-only inputs, so whether a caller's
    array happens to be writable does not compile (and cache) a second specialisation."""
    v = a.view()
    v.flags.writeable = False
    return v


def _target_has(feature: str) -> bool:
    """Whether numba's compile target has the x86 ``feature``: its ``CPU_FEATURES`` when set
    (``NUMBA_CPU_FEATURES`` or compile_cache.configure_vectors), else the host's."""
    from numba.core import config

    if config.CPU_FEATURES:
        return f"+{feature}" in config.CPU_FEATURES.split(",")
    if config.CPU_NAME and config.CPU_NAME != "host":
        return False
    import llvmlite.binding as ll

    return bool(ll.get_host_cpu_features().get(feature))


LANES = 64  # bytes per ``blut`` call: one 512-bit register


@intrinsic
def blut(typingctx, tab, t0, a, b, dst, k):
    """``dst[k + i] = tab[t0 + ((a[k + i] + b[k + i]) & 255)]`` for i < LANES: 64 lookups in a
    256-entry byte table at once. a, dst: uint8 arrays; b: a uint8 array or an integer (the
    same for every lane); tab: uint8. The caller guarantees k + LANES <= len(a), len(b),
    len(dst) and t0 + 259 <= len(tab).

    With AVX-512 VBMI (``vpermi2b``) the table is four 64-byte registers and a lookup is two
    permutes and a blend on the index's top bit: a byte gather at register speed, where
    ``vpgatherdd`` fetches 16 dwords one by one. Without VBMI, dword gathers (AVX-512F or
    AVX2) at the bytes' addresses, each lane keeping its low byte: they read 3 bytes past an
    entry, so the table needs 3 bytes after its last entry (t0 + 259 <= len(tab)). Without
    either, 64 byte loads."""
    u8 = types.uint8
    ok = (all(isinstance(x, types.Array) and x.dtype == u8 for x in (tab, a, dst))
          and isinstance(t0, types.Integer) and isinstance(k, types.Integer)
          and (isinstance(b, types.Integer) or (isinstance(b, types.Array) and b.dtype == u8)))
    if not ok:
        return None
    vbmi = _target_has("avx512vbmi")
    gather = 16 if _target_has("avx512f") else 8 if _target_has("avx2") else 0

    def codegen(context, builder, signature, args):
        i8, i32 = ir.IntType(8), ir.IntType(32)
        vec = ir.VectorType(i8, LANES)
        vptr = vec.as_pointer()
        tab_v, t0_v, a_v, b_v, dst_v, k_v = args
        arr = lambda ty, v: context.make_array(ty)(context, builder, v).data  # noqa: E731
        kk = builder.trunc(k_v, i32) if k.bitwidth > 32 else builder.zext(k_v, i32) \
            if k.bitwidth < 32 else k_v
        load = lambda p: builder.load(builder.bitcast(p, vptr), align=1)  # noqa: E731
        va = load(builder.gep(arr(a, a_v), [kk], inbounds=True))
        if isinstance(b, types.Array):
            vb = load(builder.gep(arr(b, b_v), [kk], inbounds=True))
        else:
            s = builder.trunc(b_v, i8) if b.bitwidth > 8 else b_v
            vb = builder.insert_element(ir.Constant(vec, None), s, ir.Constant(i32, 0))
            vb = builder.shuffle_vector(vb, ir.Constant(vec, None),
                                        ir.Constant(ir.VectorType(i32, LANES), [0] * LANES))
        idx = builder.add(va, vb)
        t0_32 = builder.trunc(t0_v, i32) if t0.bitwidth > 32 else t0_v
        base = builder.gep(arr(tab, tab_v), [t0_32], inbounds=True)
        out = builder.bitcast(builder.gep(arr(dst, dst_v), [kk], inbounds=True), vptr)
        if vbmi:
            fnty = ir.FunctionType(vec, [vec, vec, vec])
            perm = cgutils.get_or_insert_function(builder.module, fnty,
                                                  "llvm.x86.avx512.vpermi2var.qi.512")
            t = [load(builder.gep(base, [ir.Constant(i32, 64 * q)], inbounds=True))
                 for q in range(4)]
            lo = builder.call(perm, [t[0], idx, t[1]])
            hi = builder.call(perm, [t[2], idx, t[3]])
            top = builder.icmp_signed("<", idx, ir.Constant(vec, [0] * LANES))
            builder.store(builder.select(top, hi, lo), out, align=1)
        elif gather:
            builder.store(_gathered(builder, base, idx, gather), out, align=1)
        else:
            r = ir.Constant(vec, None)
            for i in range(LANES):
                j = builder.zext(builder.extract_element(idx, ir.Constant(i32, i)), i32)
                r = builder.insert_element(
                    r, builder.load(builder.gep(base, [j], inbounds=True)), ir.Constant(i32, i))
            builder.store(r, out, align=1)
        return context.get_dummy_value()

    return types.void(tab, t0, a, b, dst, k), codegen


def _gathered(builder, base, idx, width):
    """``base[idx]`` for the 64 byte lanes of idx by dword gathers of ``width`` (16: AVX-512F,
    8: AVX2) lanes, scale 1, every lane truncated to its low byte."""
    i8, i32 = ir.IntType(8), ir.IntType(32)
    v32, v8 = ir.VectorType(i32, width), ir.VectorType(i8, width)
    if width == 16:
        mask = ir.Constant(ir.VectorType(ir.IntType(1), width), [1] * width)
        fnty = ir.FunctionType(v32, [v32, base.type, v32, mask.type, i32])
        name, scale = "llvm.x86.avx512.mask.gather.dpi.512", ir.Constant(i32, 1)
    else:
        mask = ir.Constant(v32, [-1] * width)
        fnty = ir.FunctionType(v32, [v32, base.type, v32, v32, i8])
        name, scale = "llvm.x86.avx2.gather.d.d.256", ir.Constant(i8, 1)
    fn = cgutils.get_or_insert_function(builder.module, fnty, name)
    undef8 = ir.Constant(idx.type, None)
    parts = []
    for q in range(LANES // width):
        sub = builder.shuffle_vector(idx, undef8, ir.Constant(
            v32, [q * width + i for i in range(width)]))
        got = builder.call(fn, [ir.Constant(v32, [0] * width), base, builder.zext(sub, v32),
                                mask, scale])
        parts.append(builder.trunc(got, v8))
    while len(parts) > 1:  # concatenate pairwise back to 64 lanes
        n = 2 * parts[0].type.count
        parts = [builder.shuffle_vector(parts[i], parts[i + 1], ir.Constant(
            ir.VectorType(i32, n), list(range(n)))) for i in range(0, len(parts), 2)]
    return parts[0]


@intrinsic
def gfield8(typingctx, code, k, dtype):
    """Field ``k`` (a literal, 0..3) of a byte gradient code as ``dtype``: bits 7-2k and
    6-2k, a 2-bit two's-complement value in {-1, 0, 1}; int32 arithmetic."""
    if not isinstance(code, types.Integer) or not isinstance(k, types.IntegerLiteral):
        return None
    ty = dtype.instance_type

    def codegen(context, builder, signature, args):
        i32 = ir.IntType(32)
        v = args[0]
        bw = signature.args[0].bitwidth
        v = builder.trunc(v, i32) if bw > 32 else builder.zext(v, i32) if bw < 32 else v
        v = builder.shl(v, ir.Constant(i32, 24 + 2 * k.literal_value))
        return builder.sitofp(builder.ashr(v, ir.Constant(i32, 30)), context.get_value_type(ty))

    return ty(code, k, dtype), codegen


_CELL_PRIMES = (0x8DA6B343, 0xD8163841, 0xCB1AB31F)
_MIX = ((16, 0x7FEB352D), (15, 0x846CA68B), (16, None))  # lowbias32: shift, then multiply


def _lowbias32(builder, h):
    i32 = ir.IntType(32)
    for shift, mul in _MIX:
        h = builder.xor(h, builder.lshr(h, ir.Constant(i32, shift)))
        if mul is not None:
            h = builder.mul(h, ir.Constant(i32, mul))
    return h


@intrinsic
def cell_hash32(typingctx, x, y, z, key):
    """``cells.cell_hash`` in 32-bit arithmetic: mix32((x p0 + y p1 + z p2 + key) mod 2**32)
    of the low 32 bits of the integers x, y, z, key; the same value (as int64, in
    [0, 2**32)), but LLVM keeps 16 lanes per 512-bit register instead of 8 and avoids
    64-bit vector multiplies (numba would do this hash in int64)."""
    if not all(isinstance(a, types.Integer) for a in (x, y, z, key)):
        return None

    def codegen(context, builder, signature, args):
        i32, i64 = ir.IntType(32), ir.IntType(64)
        v = [builder.trunc(a, i32) if t.bitwidth > 32 else builder.sext(a, i32)
             if t.bitwidth < 32 else a for a, t in zip(args, signature.args, strict=True)]
        h = v[3]
        for c, p in zip(v[:3], _CELL_PRIMES, strict=True):
            h = builder.add(h, builder.mul(c, ir.Constant(i32, p)))
        return builder.zext(_lowbias32(builder, h), i64)

    return types.int64(x, y, z, key), codegen


@intrinsic
def mix32_32(typingctx, h):
    """``cells.mix32`` of the low 32 bits of the integer h, in 32-bit arithmetic (int64
    result in [0, 2**32))."""
    if not isinstance(h, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        i32 = ir.IntType(32)
        v = args[0]
        v = builder.trunc(v, i32) if signature.args[0].bitwidth > 32 else v
        return builder.zext(_lowbias32(builder, v), ir.IntType(64))

    return types.int64(h), codegen
