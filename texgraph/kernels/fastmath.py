"""Branch-free float64 sin, cos, log2, exp2 and sinc that LLVM can vectorise.

Why: numba lowers ``np.sin`` / ``np.exp`` / ``np.log2`` to scalar libm calls (no SVML here),
which keeps a loop that calls them from vectorising: in marble's filter they cost more than
the noise octaves band limiting saves. These are straight-line polynomials with selects
instead of branches, inlined into the caller's loop. ``error_model="numpy"``: numba's default
(Python) model guards every float division with a ZeroDivisionError branch, which alone
keeps a loop scalar; callers that divide should use it too.

Accuracy (tests/test_fastmath.py against NumPy): ``sin`` and ``cos`` within 1e-15 absolute
for |x| <= SIN_LIMIT (Cody-Waite reduction by pi in three parts, k * part exact for |k| <
2**28; callers route larger arguments to libm); ``log2`` within 1e-12 absolute for finite
x > 0 (exact at powers of two). The ``_coarse`` variants are for filter weights: ``sin_coarse``
within 4e-6 absolute, ``exp2_coarse`` within 2e-7 relative for x in [-1000, 1000] (clamped
there, so 2**-1000 stands in for 0 and nothing overflows; exact at integers); ``sinc2``
(built on ``sin_coarse``) within 5e-6 per factor. About 5 ns per value in a vectorised loop
on this machine against 36 ns for numba's ``np.sin``.
"""

from __future__ import annotations

import math

from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from texgraph.kernels.lowlevel import INLINE

SIN_LIMIT = 2.0**28  # |x| up to which ``sin`` reduces exactly
_C1 = 3.1415927410125732  # pi = _C1 + _C2 + _C3, _C1 and _C2 24-bit (float32) parts
_C2 = -8.742277657347586e-08
_C3 = -3.4302489988857658e-15
_INV_PI = 1.0 / math.pi
# 1/3!, ..., 1/17! with alternating signs, highest first (Horner order after 1/19!)
_SIN_TAYLOR = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(8, 0, -1))
# 1/20!, -1/18!, ..., -1/2! (Horner order)
_COS_TAYLOR = tuple((-1.0) ** k / math.factorial(2 * k) for k in range(10, 0, -1))
_LN2 = math.log(2.0)


@intrinsic
def _f64_to_bits(typingctx, x):
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return types.int64(x), codegen


@intrinsic
def _bits_to_f64(typingctx, b):
    if b != types.int64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(b), codegen


@intrinsic
def _lshr52(typingctx, b):
    """b >> 52 as a logical shift: numba's int64 shift is arithmetic, which AVX2 cannot
    vectorise (vpsraq is AVX-512 only) and which keeps a loop around ``log2`` scalar."""
    if b != types.int64:
        return None

    def codegen(context, builder, signature, args):
        return builder.lshr(args[0], ir.Constant(ir.IntType(64), 52))

    return types.int64(b), codegen


@njit(**INLINE, error_model="numpy")
def _reduce(x):
    """(r, sign): x = k pi + r with |r| <= pi / 2 and sign = (-1)**k, so
    sin(x) = sign sin(r)."""
    k = math.floor(x * _INV_PI + 0.5)
    r = ((x - k * _C1) - k * _C2) - k * _C3
    odd = (_f64_to_bits(k + 6755399441055744.0) & 1) == 1  # k is an integer below 2**51
    return r, (-1.0 if odd else 1.0)


@njit(**INLINE, error_model="numpy")
def sin(x):
    """sin(x) for |x| <= SIN_LIMIT (larger |x|: finite but inaccurate). Taylor to r**19 on
    |r| <= pi / 2 (truncation 2.6e-16)."""
    r, sign = _reduce(x)
    r2 = r * r
    p = -1.0 / 121645100408832000.0
    for c in _SIN_TAYLOR:
        p = c + r2 * p
    return sign * (r + r * r2 * p)


@njit(**INLINE, error_model="numpy")
def cos(x):
    """cos(x) for |x| <= SIN_LIMIT (larger |x|: finite but inaccurate): (-1)**k cos(r) with
    ``_reduce``'s r, Taylor to r**20 on |r| <= pi / 2 (truncation 2e-17)."""
    r, sign = _reduce(x)
    r2 = r * r
    p = _COS_TAYLOR[0]
    for c in _COS_TAYLOR[1:]:
        p = c + r2 * p
    return sign * (1.0 + r2 * p)


@njit(**INLINE, error_model="numpy")
def sin_coarse(x):
    """sin(x) within 4e-6 for |x| <= SIN_LIMIT: Taylor to r**11, for filter weights."""
    r, sign = _reduce(x)
    r2 = r * r
    p = r2 * (1.0 / 120.0 + r2 * (-1.0 / 5040.0 + r2 * (1.0 / 362880.0 + r2 * (
        -1.0 / 39916800.0))))
    return sign * (r + r * r2 * (-1.0 / 6.0 + p))


@njit(**INLINE, error_model="numpy")
def _log2_split(x):
    """(e, t): x = 2**e m with m in [0.707, 1.414) and t = (m - 1) / (m + 1), |t| <= 0.1716,
    so log2(x) = e + 2 atanh(t) / ln 2. x finite > 0 (subnormals read as 2**-1022)."""
    b = _f64_to_bits(max(x, 2.2250738585072014e-308))
    # the exponent field as a float without an int64 -> float conversion (not vectorisable
    # on AVX2): 2**52 + field, read back as a double
    e = _bits_to_f64(_lshr52(b) | 0x4330000000000000) - (4503599627370496.0 + 1023.0)
    m = _bits_to_f64((b & 0x000FFFFFFFFFFFFF) | 0x3FF0000000000000)  # mantissa in [1, 2)
    big = m > 1.4142135623730951
    m = m * 0.5 if big else m
    return (e + 1.0 if big else e), (m - 1.0) / (m + 1.0)


@njit(**INLINE, error_model="numpy")
def log2(x):
    """log2(x) for finite x > 0, atanh series to t**13."""
    e, t = _log2_split(x)
    t2 = t * t
    s = t * (2.0 + t2 * (2.0 / 3.0 + t2 * (2.0 / 5.0 + t2 * (2.0 / 7.0 + t2 * (
        2.0 / 9.0 + t2 * (2.0 / 11.0 + t2 * (2.0 / 13.0)))))))
    return e + s * (1.0 / _LN2)


@njit(**INLINE, error_model="numpy")
def _exp2_split(x):
    """(k, f, 2**k): x = k + f / ln 2 with k an integer and |f| <= ln(2) / 2; x clamped to
    [-1000, 1000] (NaN reads as -1000) so 2**k stays a normal number."""
    x = min(max(x, -1000.0), 1000.0) if x == x else -1000.0
    k = math.floor(x + 0.5)
    scale = _bits_to_f64((_f64_to_bits(k + 6755399441055744.0) - 0x4338000000000000
                          + 1023) << 52)
    return (x - k) * _LN2, scale


@njit(**INLINE, error_model="numpy")
def exp2_coarse(x):
    """2**x within 2e-7 relative (Taylor to f**6), for filter weights."""
    f, scale = _exp2_split(x)
    return scale * (1.0 + f * (1.0 + f * (1.0 / 2.0 + f * (1.0 / 6.0 + f * (1.0 / 24.0 + f * (
        1.0 / 120.0 + f * (1.0 / 720.0)))))))


@njit(**INLINE, error_model="numpy")
def _sinc_parts(x):
    """(numerator, denominator) of sin(x) / x for x >= 0: (1 - x^2 / 6, 1) near 0,
    (0, 1) beyond SIN_LIMIT or for NaN."""
    small = x < 1e-4
    ok = x <= SIN_LIMIT  # False for NaN too
    xs = min(max(x, 1e-4), SIN_LIMIT) if ok else 1e-4
    num = 1.0 - x * x * (1.0 / 6.0) if small else (sin_coarse(xs) if ok else 0.0)
    return num, (1.0 if small else xs)


@njit(**INLINE, error_model="numpy")
def sinc2(a, b):
    """sin(a) / a * sin(b) / b for a, b >= 0 with one division (divisions dominate a
    vectorised loop); each factor is 1 near 0 and 0 beyond SIN_LIMIT or for NaN, so
    sinc2(x, 0) is sinc(x) exactly."""
    na, da = _sinc_parts(a)
    nb, db = _sinc_parts(b)
    return (na * nb) / (da * db)
