"""Compositing, exposure, tone mapping and sRGB encoding of the final image (numba kernels).

Per pixel: c = alpha * shaded + (1 - alpha) * background (linear, alpha = coverage x opacity,
0 where no surface), then c *= 2**exposure. ``linear`` output stops there (clamped to the
float32 range). ``srgb8`` output then tone maps, clamps to [0, 1] and sRGB-encodes:

* ``none``: clamp only.
* ``reinhard``: x / (1 + x) per channel.
* ``aces-fitted``: Stephen Hill's fit of the ACES RRT + ODT (sRGB primaries in, out):
  v = M_in c; v = (v (v + 0.0245786) - 0.000090537) / (v (0.983729 v + 0.4329510) + 0.238081);
  out = M_out v. For v > 1e4 the ratio is evaluated in its divided-through form (no overflow).

sRGB: 12.92 x for x <= 0.0031308, else 1.055 x^(1/2.4) - 0.055; 8-bit = floor(255 x + 0.5)
(evaluated exactly from the 255 code thresholds: a start-table lookup, then a step or two up).
Alpha is written linearly.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from texgraph.images.imagecodec import SRGB8_THRESHOLDS
from texgraph.kernels.lowlevel import readonly
from texgraph.kernels.parallel import run
from texgraph.kernels.shade import F32_MAX

TONEMAPS = {"none": 0, "reinhard": 1, "aces-fitted": 2}


@njit(cache=True, nogil=True)
def _rrt_odt(v):
    if v > 1e4:
        return (v + 0.0245786 - 0.000090537 / v) / (0.983729 * v + 0.4329510 + 0.238081 / v)
    return (v * (v + 0.0245786) - 0.000090537) / (v * (0.983729 * v + 0.4329510) + 0.238081)


def _srgb_thresholds() -> np.ndarray:
    """imagecodec's 255 thresholds (where the 8-bit sRGB code steps from k - 1 to k), then a
    start table: code(x) = #(thresholds <= x) equals floor(255 encode(x) + 0.5) exactly,
    found from the code at floor(x * LUT) / LUT by stepping up (at most a step or two)."""
    start = np.searchsorted(SRGB8_THRESHOLDS, np.arange(_LUT + 1) / _LUT, side="right")
    return np.concatenate([SRGB8_THRESHOLDS, start.astype(np.float64)])


_LUT = 4096
SRGB_THRESHOLDS = _srgb_thresholds()


@njit(cache=True, nogil=True)
def _srgb8(x, thr):
    if not x > 0.0:
        return np.uint8(0)
    if x >= 1.0:
        return np.uint8(255)
    c = int(thr[255 + int(x * 4096.0)])
    while c < 255 and thr[c] <= x:
        c += 1
    return np.uint8(c)


@njit(cache=True, nogil=True)
def finish_linear_kernel(lo, hi, pix2pt, rgb, alpha, bg, bg_img, use_bg_img, scale, out):
    # (array-taking helpers, even forceinline, cost ~7x here, so the composite is inline)
    for i in range(lo, hi):
        j = i if use_bg_img else 0
        r, g, b = float(bg_img[j, 0]), float(bg_img[j, 1]), float(bg_img[j, 2])
        if not use_bg_img:
            r, g, b = bg[0], bg[1], bg[2]
        a = 0.0
        k = pix2pt[i]
        if k >= 0:
            a = min(max(float(alpha[k]), 0.0), 1.0)
            r = a * rgb[k, 0] + (1.0 - a) * r
            g = a * rgb[k, 1] + (1.0 - a) * g
            b = a * rgb[k, 2] + (1.0 - a) * b
        out[i, 0] = min(r * scale, F32_MAX)
        out[i, 1] = min(g * scale, F32_MAX)
        out[i, 2] = min(b * scale, F32_MAX)
        out[i, 3] = a


@njit(cache=True, nogil=True)
def finish_srgb8_kernel(lo, hi, pix2pt, rgb, alpha, bg, bg_img, use_bg_img, scale, op, thr,
                        bg_code, use_bg_code, out):
    for i in range(lo, hi):
        if use_bg_code and pix2pt[i] < 0:  # constant background, encoded once by the caller
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = bg_code[0], bg_code[1], bg_code[2], 0
            continue
        j = i if use_bg_img else 0
        r, g, b = float(bg_img[j, 0]), float(bg_img[j, 1]), float(bg_img[j, 2])
        if not use_bg_img:
            r, g, b = bg[0], bg[1], bg[2]
        a = 0.0
        k = pix2pt[i]
        if k >= 0:
            a = min(max(float(alpha[k]), 0.0), 1.0)
            r = a * rgb[k, 0] + (1.0 - a) * r
            g = a * rgb[k, 1] + (1.0 - a) * g
            b = a * rgb[k, 2] + (1.0 - a) * b
        r, g, b = r * scale, g * scale, b * scale
        if op == 1:
            r, g, b = r / (1.0 + r), g / (1.0 + g), b / (1.0 + b)
        elif op == 2:
            a0 = _rrt_odt(0.59719 * r + 0.35458 * g + 0.04823 * b)
            a1 = _rrt_odt(0.07600 * r + 0.90834 * g + 0.01566 * b)
            a2 = _rrt_odt(0.02840 * r + 0.13383 * g + 0.83777 * b)
            r = 1.60475 * a0 - 0.53108 * a1 - 0.07367 * a2
            g = -0.10208 * a0 + 1.10813 * a1 - 0.00605 * a2
            b = -0.00327 * a0 - 0.07276 * a1 + 1.07602 * a2
        out[i, 0] = _srgb8(r, thr)
        out[i, 1] = _srgb8(g, thr)
        out[i, 2] = _srgb8(b, thr)
        out[i, 3] = np.uint8(math.floor(255.0 * a + 0.5))


def finish(pix2pt, rgb, alpha, background, bg_img, exposure: float, tonemap: str,
           output: str, width: int, height: int) -> np.ndarray:
    """The (H, W, 4) image: float32 for ``linear``, uint8 for ``srgb8`` (see module doc)."""
    m = width * height
    bg = np.asarray(background if background is not None else (0.0, 0.0, 0.0), np.float64)
    use_img = bg_img is not None
    img = bg_img if use_img else np.zeros((1, 3), np.float32)
    scale = float(2.0 ** exposure)
    # inputs as read-only views: callers' writable and read-only arrays share one compile
    pix2pt, rgb, alpha, bg, img = (readonly(np.asarray(a)) for a in (pix2pt, rgb, alpha, bg, img))
    if output == "linear":
        out = np.empty((m, 4), np.float32)
        run(finish_linear_kernel, m, pix2pt, rgb, alpha, bg, img, use_img, scale, out)
    else:
        op = TONEMAPS[tonemap]
        code = np.zeros((1, 4), np.uint8)
        if not use_img:  # the background pixel through the same kernel, once
            none = readonly(np.full(1, -1, np.int32))
            finish_srgb8_kernel(0, 1, none, rgb, alpha, bg, img, False, scale, op,
                                SRGB_THRESHOLDS, code[0], False, code)
        out = np.empty((m, 4), np.uint8)
        run(finish_srgb8_kernel, m, pix2pt, rgb, alpha, bg, img, use_img, scale, op,
            SRGB_THRESHOLDS, code[0], not use_img, out)
    return out.reshape(height, width, 4)
