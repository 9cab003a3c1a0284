"""Layer blending: the blend functions of W3C Compositing and Blending Level 1, plus add/subtract.

Conventions
-----------
* ``base`` is the backdrop Cb and ``layer`` the source Cs: (N, 3) float32 linear RGB.
  ``mask`` (N,) float32 coverage, ``opacity`` a scalar in [0, 1].
* Result per sample: ``base + t * (B(base, layer) - base)`` with
  ``t = opacity * clamp(mask, 0, 1)``. It is evaluated as ``(1 - t) * base + t * B`` so that
  t = 0 returns ``base`` bit-exactly and t = 1 returns B itself. Arithmetic is float64 inside
  the kernel; the result is rounded once to float32.
* B(Cb, Cs) follows the spec's "Blending" section: separable modes normal, multiply, screen,
  overlay, darken, lighten, color-dodge, color-burn, hard-light, soft-light, difference,
  exclusion; non-separable hue, saturation, color, luminosity built from Lum (weights
  0.3, 0.59, 0.11), ClipColor, SetLum, Sat and SetSat exactly as written there (ClipColor
  applies its "n < 0" step and then its "x > 1" step with l, n and x taken on entry).
  ``add`` is Cb + Cs and ``subtract`` is Cb - Cs (not in Level 1).

Values outside [0, 1]
---------------------
Colours are linear and may leave [0, 1] (emission-like values above 1, rounding to -1e-7).

* Unbounded modes -- normal, multiply, darken, lighten, difference, add, subtract -- use Cb and
  Cs as they are: their formulas are finite and keep their meaning for any real value
  (multiplying an emission of 5 by 0.5 gives 2.5). Results may leave [0, 1]; subtract may go
  negative.
* Bounded modes -- screen, overlay, color_dodge, color_burn, hard_light, soft_light, exclusion,
  hue, saturation, color, luminosity -- are defined by the spec on [0, 1] only (they use 1 - C
  as the inverse of a colour, divide by Cs or 1 - Cs, take sqrt(Cb)). B is evaluated on Cb and
  Cs clamped to [0, 1], and B itself is clamped to [0, 1] (exact arithmetic already lands
  there; the clamp removes rounding residue from ClipColor). The interpolation with t still
  uses the unclamped base, so a zero mask leaves any base value unchanged.
* ClipColor's divisions by (l - n) and (x - l) are guarded: a divisor that is not positive
  means a grey, whose channels are all its minimum (maximum), and the spec's step sends the
  minimum channel to 0 (the maximum to 1), so the grey becomes 0 (1).
* Inputs must be finite (the socket contract). Outputs are then finite: the float64 result is
  saturated to the float32 range before rounding, so even add/multiply of huge values can't
  overflow to Inf.

Entry points: ``blend`` (new array), ``blend_into`` (in place, for layer stacks) and
``blend_kernel`` (the raw ``(lo, hi, ...)`` kernel).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from texgraph.kernels.lowlevel import readonly
from texgraph.kernels.parallel import run
from texgraph.kernels.shade import F32_MAX

BLEND_MODES = ("normal", "multiply", "screen", "overlay", "darken", "lighten", "color_dodge",
               "color_burn", "hard_light", "soft_light", "difference", "exclusion", "hue",
               "saturation", "color", "luminosity", "add", "subtract")

# Mode ids are positions in BLEND_MODES (kept in this file: numba freezes them as constants).
(NORMAL, MULTIPLY, SCREEN, OVERLAY, DARKEN, LIGHTEN, COLOR_DODGE, COLOR_BURN, HARD_LIGHT,
 SOFT_LIGHT, DIFFERENCE, EXCLUSION, HUE, SATURATION, COLOR, LUMINOSITY, ADD,
 SUBTRACT) = range(18)

UNBOUNDED_MODES = ("normal", "multiply", "darken", "lighten", "difference", "add", "subtract")
_MODE_ID = {name: i for i, name in enumerate(BLEND_MODES)}
_BOUNDED = np.array([name not in UNBOUNDED_MODES for name in BLEND_MODES])  # by mode id


@njit(cache=True, nogil=True)
def _clamp01(x):
    return min(max(x, 0.0), 1.0)


@njit(cache=True, nogil=True)
def _is_bounded(mode):
    return _BOUNDED[mode]


@njit(cache=True, nogil=True)
def _hard_light(cb, cs):
    if cs <= 0.5:
        return cb * (2.0 * cs)  # multiply(Cb, 2 Cs)
    s = 2.0 * cs - 1.0
    return cb + s - cb * s  # screen(Cb, 2 Cs - 1)


@njit(cache=True, nogil=True)
def _soft_light(cb, cs):
    if cs <= 0.5:
        return cb - (1.0 - 2.0 * cs) * cb * (1.0 - cb)
    if cb <= 0.25:
        d = ((16.0 * cb - 12.0) * cb + 4.0) * cb
    else:
        d = np.sqrt(cb)
    return cb + (2.0 * cs - 1.0) * (d - cb)


@njit(cache=True, nogil=True)
def _separable(mode, cb, cs):
    if mode == MULTIPLY:
        return cb * cs
    if mode == SCREEN:
        return cb + cs - cb * cs
    if mode == OVERLAY:
        return _hard_light(cs, cb)
    if mode == DARKEN:
        return min(cb, cs)
    if mode == LIGHTEN:
        return max(cb, cs)
    if mode == COLOR_DODGE:
        if cb == 0.0:
            return 0.0
        if cs == 1.0:
            return 1.0
        return min(1.0, cb / (1.0 - cs))
    if mode == COLOR_BURN:
        if cb == 1.0:
            return 1.0
        if cs == 0.0:
            return 0.0
        return 1.0 - min(1.0, (1.0 - cb) / cs)
    if mode == HARD_LIGHT:
        return _hard_light(cb, cs)
    if mode == SOFT_LIGHT:
        return _soft_light(cb, cs)
    if mode == DIFFERENCE:
        return abs(cb - cs)
    if mode == EXCLUSION:
        return cb + cs - 2.0 * cb * cs
    if mode == ADD:
        return cb + cs
    if mode == SUBTRACT:
        return cb - cs
    return cs  # NORMAL


@njit(cache=True, nogil=True)
def _lum(r, g, b):
    return 0.3 * r + 0.59 * g + 0.11 * b


@njit(cache=True, nogil=True)
def _clip_color(r, g, b):
    l = _lum(r, g, b)
    n = min(r, min(g, b))
    x = max(r, max(g, b))
    if n < 0.0:
        d = l - n
        if d > 0.0:
            r = l + (r - l) * l / d
            g = l + (g - l) * l / d
            b = l + (b - l) * l / d
        else:
            r = g = b = 0.0
    if x > 1.0:
        d = x - l
        if d > 0.0:
            r = l + (r - l) * (1.0 - l) / d
            g = l + (g - l) * (1.0 - l) / d
            b = l + (b - l) * (1.0 - l) / d
        else:
            r = g = b = 1.0
    return r, g, b


@njit(cache=True, nogil=True)
def _set_lum(r, g, b, l):
    d = l - _lum(r, g, b)
    return _clip_color(r + d, g + d, b + d)


@njit(cache=True, nogil=True)
def _sat(r, g, b):
    return max(r, max(g, b)) - min(r, min(g, b))


@njit(cache=True, nogil=True)
def _set_sat_channel(c, mx, mn, s):
    if c == mx:
        return s
    if c == mn:
        return 0.0
    return (c - mn) * s / (mx - mn)


@njit(cache=True, nogil=True)
def _set_sat(r, g, b, s):
    mx = max(r, max(g, b))
    mn = min(r, min(g, b))
    if mx > mn:
        return (_set_sat_channel(r, mx, mn, s), _set_sat_channel(g, mx, mn, s),
                _set_sat_channel(b, mx, mn, s))
    return 0.0, 0.0, 0.0


@njit(cache=True, nogil=True)
def _non_separable(mode, br, bg, bb, sr, sg, sb):
    if mode == HUE:
        r, g, b = _set_sat(sr, sg, sb, _sat(br, bg, bb))
        return _set_lum(r, g, b, _lum(br, bg, bb))
    if mode == SATURATION:
        r, g, b = _set_sat(br, bg, bb, _sat(sr, sg, sb))
        return _set_lum(r, g, b, _lum(br, bg, bb))
    if mode == COLOR:
        return _set_lum(sr, sg, sb, _lum(br, bg, bb))
    return _set_lum(br, bg, bb, _lum(sr, sg, sb))  # LUMINOSITY


@njit(cache=True, nogil=True)
def _to_f32_range(x):
    return min(max(x, -F32_MAX), F32_MAX)


@njit(cache=True, nogil=True)
def blend_kernel(lo, hi, base, layer, mask, opacity, mode, out):
    """out[i] = (1 - t) base[i] + t B(base[i], layer[i]), t = opacity * clamp(mask[i], 0, 1).

    ``out`` may be ``base`` itself (each sample is read completely before it is written)."""
    bounded = _is_bounded(mode)
    non_separable = mode >= HUE and mode <= LUMINOSITY
    for i in range(lo, hi):
        b0 = np.float64(base[i, 0])
        b1 = np.float64(base[i, 1])
        b2 = np.float64(base[i, 2])
        s0 = np.float64(layer[i, 0])
        s1 = np.float64(layer[i, 1])
        s2 = np.float64(layer[i, 2])
        t = opacity * _clamp01(np.float64(mask[i]))
        cb0, cb1, cb2, cs0, cs1, cs2 = b0, b1, b2, s0, s1, s2
        if bounded:
            cb0, cb1, cb2 = _clamp01(b0), _clamp01(b1), _clamp01(b2)
            cs0, cs1, cs2 = _clamp01(s0), _clamp01(s1), _clamp01(s2)
        if non_separable:
            r0, r1, r2 = _non_separable(mode, cb0, cb1, cb2, cs0, cs1, cs2)
        else:
            r0 = _separable(mode, cb0, cs0)
            r1 = _separable(mode, cb1, cs1)
            r2 = _separable(mode, cb2, cs2)
        if bounded:
            r0, r1, r2 = _clamp01(r0), _clamp01(r1), _clamp01(r2)
        u = 1.0 - t
        out[i, 0] = _to_f32_range(u * b0 + t * r0)
        out[i, 1] = _to_f32_range(u * b1 + t * r1)
        out[i, 2] = _to_f32_range(u * b2 + t * r2)


def mode_id(mode: str) -> int:
    """The kernel id of a blend mode name; ValueError naming the valid modes otherwise."""
    try:
        return _MODE_ID[mode]
    except (KeyError, TypeError):
        raise ValueError(f"unknown blend mode {mode!r}; expected one of "
                         f"{', '.join(BLEND_MODES)}") from None


def _colors(a, name: str, n: int | None) -> np.ndarray:
    arr = np.asarray(a, np.float32)
    if arr.shape == (3,) and n is not None:
        arr = np.broadcast_to(arr, (n, 3))
    if arr.ndim != 2 or arr.shape[1] != 3 or (n is not None and arr.shape[0] != n):
        want = f"({n}, 3)" if n is not None else "(N, 3)"
        raise ValueError(f"blend: {name} has shape {arr.shape}, expected {want}")
    return np.ascontiguousarray(arr)


def _mask(mask, n: int) -> np.ndarray:
    arr = np.asarray(1.0 if mask is None else mask, np.float32)
    if arr.ndim == 0:
        arr = np.broadcast_to(arr, (n,))
    if arr.shape != (n,):
        raise ValueError(f"blend: mask has shape {arr.shape}, expected ({n},)")
    return np.ascontiguousarray(arr)


def _opacity(opacity) -> float:
    o = float(opacity)
    if not 0.0 <= o <= 1.0:  # also rejects NaN
        raise ValueError(f"blend: opacity must be in [0, 1], got {opacity!r}")
    return o


def blend(base, layer, mask, mode: str, opacity: float) -> np.ndarray:
    """Blend ``layer`` over ``base`` with ``mode``; returns a new (N, 3) float32 array.

    ``layer`` may be one RGB triple and ``mask`` a scalar or None (= 1); both broadcast."""
    base = _colors(base, "base", None)
    n = base.shape[0]
    out = np.empty((n, 3), np.float32)
    run(blend_kernel, n, readonly(base), readonly(_colors(layer, "layer", n)),
        readonly(_mask(mask, n)), _opacity(opacity), mode_id(mode), out)
    return out


def blend_into(acc: np.ndarray, layer, mask, mode: str, opacity: float) -> None:
    """``blend`` writing into ``acc`` (a writable C-contiguous (N, 3) float32 array) in place."""
    if (acc.dtype != np.float32 or acc.ndim != 2 or acc.shape[1] != 3
            or not acc.flags.c_contiguous or not acc.flags.writeable):
        raise ValueError("blend_into: acc must be a writable C-contiguous (N, 3) float32 array")
    n = acc.shape[0]
    run(blend_kernel, n, readonly(acc), readonly(_colors(layer, "layer", n)),
        readonly(_mask(mask, n)), _opacity(opacity), mode_id(mode), acc)
