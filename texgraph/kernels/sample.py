"""Filtered lookups into a ``MipPyramid``: nearest, bilinear, trilinear, anisotropic.

Conventions (MaterialX / OpenGL):

* uv (0, 0) is the LOWER-left corner of the image, (1, 1) the upper-right; row 0 of the file
  is the top (v = 1). Texel centres sit at u = (i + 0.5) / W, v = 1 - (j + 0.5) / H.
* Wrap modes act on each coordinate: ``repeat`` (period 1), ``clamp`` (clamp to the edge),
  ``mirror`` (period 2, reflected), ``clip`` (outside [0, 1] gives the ``border`` value,
  (0, 0, 0, 0) unless the caller passes another; inside it clamps to the edge). Coordinates
  are wrapped in float64 before they become texel coordinates, so uv = 1e6 + f samples like f.
  Non-finite uv gives ``border``.
* Footprint: ``duv_dx``, ``duv_dy`` are the uv steps to the next sample along the two
  sample axes. In level-0 texels they are a = (dx_u W, dx_v H), b = (dy_u W, dy_v H).
  ``trilinear`` picks lod = log2(max(|a|, |b|)) (as pbrt / OpenImageIO / OpenGL), clamps it
  to [0, levels - 1] and blends bilinear lookups of the two nearest levels.
  ``anisotropic`` (EXT_texture_filter_anisotropic style) takes N = min(ceil(|major| /
  |minor|), max_aniso) trilinear probes spread evenly over the major axis (offsets
  ((k + 0.5)/N - 0.5) * major), averaged with equal weights, at lod = log2(max(|minor|,
  |major| / max_aniso)) as pbrt does: the extension's log2(|major| / N) under-filters the
  minor axis by up to 2x when the ratio is just above an integer, which aliases.
  ``nearest`` and ``bilinear`` read level 0 only and ignore the footprint.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from texgraph.kernels.parallel import run

FILTERS = {"nearest": 0, "bilinear": 1, "trilinear": 2, "anisotropic": 3}
WRAPS = {"repeat": 0, "clamp": 1, "mirror": 2, "clip": 3}


@njit(cache=True, nogil=True)
def _fold(u, mode):
    """Wrap one coordinate into [0, 1]; the flag is False when ``clip`` puts it outside."""
    if mode == 0:
        return u - np.floor(u), True
    if mode == 1:
        return min(max(u, 0.0), 1.0), True
    if mode == 2:
        t = u - 2.0 * np.floor(0.5 * u)
        return (2.0 - t if t > 1.0 else t), True
    return u, (u >= 0.0 and u <= 1.0)


@njit(cache=True, nogil=True)
def _texel(i, n, mode):
    if mode == 0:
        return i % n
    return min(max(i, 0), n - 1)


@njit(cache=True, nogil=True)
def _nearest(data, off, w, h, u, v, mu, mv):
    ix = _texel(int(np.floor(u * w)), w, mu)
    iy = _texel(int(np.floor((1.0 - v) * h)), h, mv)
    b = off + (iy * w + ix) * 4
    return data[b], data[b + 1], data[b + 2], data[b + 3]


@njit(cache=True, nogil=True)
def _bilinear(data, off, w, h, u, v, mu, mv):
    x = u * w - 0.5
    y = (1.0 - v) * h - 0.5
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = x - x0
    fy = y - y0
    ix0 = _texel(int(x0), w, mu)
    ix1 = _texel(int(x0) + 1, w, mu)
    iy0 = _texel(int(y0), h, mv)
    iy1 = _texel(int(y0) + 1, h, mv)
    b00 = off + (iy0 * w + ix0) * 4
    b01 = off + (iy0 * w + ix1) * 4
    b10 = off + (iy1 * w + ix0) * 4
    b11 = off + (iy1 * w + ix1) * 4
    w00 = (1.0 - fx) * (1.0 - fy)
    w01 = fx * (1.0 - fy)
    w10 = (1.0 - fx) * fy
    w11 = fx * fy
    r = w00 * data[b00] + w01 * data[b01] + w10 * data[b10] + w11 * data[b11]
    g = (w00 * data[b00 + 1] + w01 * data[b01 + 1] + w10 * data[b10 + 1]
         + w11 * data[b11 + 1])
    bb = (w00 * data[b00 + 2] + w01 * data[b01 + 2] + w10 * data[b10 + 2]
          + w11 * data[b11 + 2])
    a = (w00 * data[b00 + 3] + w01 * data[b01 + 3] + w10 * data[b10 + 3]
         + w11 * data[b11 + 3])
    return r, g, bb, a


@njit(cache=True, nogil=True)
def _level(data, offsets, widths, heights, k, u, v, mu, mv):
    return _bilinear(data, offsets[k], widths[k], heights[k], u, v, mu, mv)


@njit(cache=True, nogil=True)
def _trilinear(data, offsets, widths, heights, lod, u, v, mu, mv):
    top = widths.shape[0] - 1
    if lod <= 0.0:
        return _level(data, offsets, widths, heights, np.int64(0), u, v, mu, mv)
    if lod >= top:
        return _level(data, offsets, widths, heights, top, u, v, mu, mv)
    k = int(np.floor(lod))
    t = lod - k
    r0, g0, b0, a0 = _level(data, offsets, widths, heights, k, u, v, mu, mv)
    r1, g1, b1, a1 = _level(data, offsets, widths, heights, k + 1, u, v, mu, mv)
    s = 1.0 - t
    return s * r0 + t * r1, s * g0 + t * g1, s * b0 + t * b1, s * a0 + t * a1


@njit(cache=True, nogil=True)
def _finite_or_zero(x):
    return x if np.isfinite(x) else 0.0


@njit(cache=True, nogil=True)
def sample_kernel(lo, hi, data, offsets, widths, heights, uv, dx, dy, filt, mu, mv, max_aniso,
                  border, out):
    """Filtered lookups for samples [lo, hi): ``uv``, ``dx``, ``dy`` (N, 2) float64 (uv and
    footprints), codes from FILTERS / WRAPS, ``border`` (4,), ``out`` (N, 4)."""
    w0 = widths[0]
    h0 = heights[0]
    for i in range(lo, hi):
        u = uv[i, 0]
        v = uv[i, 1]
        ax = _finite_or_zero(dx[i, 0])
        ay = _finite_or_zero(dx[i, 1])
        bx = _finite_or_zero(dy[i, 0])
        by = _finite_or_zero(dy[i, 1])
        la = np.sqrt((ax * w0) ** 2 + (ay * h0) ** 2)
        lb = np.sqrt((bx * w0) ** 2 + (by * h0) ** 2)
        nprobe = 1
        lod = 0.0
        mx = 0.0
        my = 0.0
        if filt == 2:
            rho = max(la, lb)
            lod = np.log2(rho) if rho > 0.0 else 0.0
        elif filt == 3:
            major = max(la, lb)
            minor = min(la, lb)
            if major > 0.0:
                if minor * max_aniso > major:
                    nprobe = int(np.ceil(major / minor))
                else:
                    nprobe = max_aniso
                nprobe = max(1, min(nprobe, max_aniso))
                lod = np.log2(max(minor, major / max_aniso))
                if la >= lb:
                    mx, my = ax, ay
                else:
                    mx, my = bx, by
        r = 0.0
        g = 0.0
        b = 0.0
        a = 0.0
        for k in range(nprobe):
            f = (k + 0.5) / nprobe - 0.5
            pu, inu = _fold(u + f * mx, mu)
            pv, inv = _fold(v + f * my, mv)
            if not (np.isfinite(u) and np.isfinite(v) and inu and inv):
                pr, pg, pb, pa = border[0], border[1], border[2], border[3]
            elif filt == 0:
                pr, pg, pb, pa = _nearest(data, 0, w0, h0, pu, pv, mu, mv)
            elif filt == 1:
                pr, pg, pb, pa = _level(data, offsets, widths, heights, np.int64(0), pu, pv,
                                        mu, mv)  # int64 0: no literal-0 specialisation
            else:
                pr, pg, pb, pa = _trilinear(data, offsets, widths, heights, lod, pu, pv, mu, mv)
            r += pr
            g += pg
            b += pb
            a += pa
        inv_n = 1.0 / nprobe
        out[i, 0] = r * inv_n
        out[i, 1] = g * inv_n
        out[i, 2] = b * inv_n
        out[i, 3] = a * inv_n


def _wrap_codes(wrap) -> tuple[int, int]:
    pair = (wrap, wrap) if isinstance(wrap, str) else tuple(wrap)
    try:
        return WRAPS[pair[0]], WRAPS[pair[1]]
    except (KeyError, IndexError):
        raise ValueError(f"wrap must be one of {sorted(WRAPS)} (or a (u, v) pair), "
                         f"got {wrap!r}") from None


def sample(image, uv, duv_dx=None, duv_dy=None, filter: str = "trilinear",
           wrap="repeat", *, max_aniso: int = 16, border=(0.0, 0.0, 0.0, 0.0)) -> np.ndarray:
    """Filtered RGBA (N, 4) float32 of ``image`` (a ``MipPyramid`` or anything with a
    ``.mips`` pyramid, e.g. ``LoadedImage``) at ``uv`` (N, 2). Footprints default to zero;
    ``wrap`` is one mode or a (u mode, v mode) pair. See the module doc for conventions."""
    pyr = getattr(image, "mips", image)
    if filter not in FILTERS:
        raise ValueError(f"filter must be one of {list(FILTERS)}, got {filter!r}")
    mu, mv = _wrap_codes(wrap)
    uv = np.ascontiguousarray(uv, np.float64).reshape(-1, 2)
    n = uv.shape[0]
    zeros = np.zeros((n, 2))
    dx = zeros if duv_dx is None else np.ascontiguousarray(duv_dx, np.float64).reshape(n, 2)
    dy = zeros if duv_dy is None else np.ascontiguousarray(duv_dy, np.float64).reshape(n, 2)
    if int(max_aniso) < 1:
        raise ValueError(f"max_aniso must be at least 1, got {max_aniso}")
    bord = np.nan_to_num(np.asarray(border, np.float64).reshape(4))
    out = np.empty((n, 4), np.float32)
    run(sample_kernel, n, pyr.data, pyr.offsets, pyr.widths, pyr.heights, uv, dx, dy,
        FILTERS[filter], mu, mv, int(max_aniso), bord, out)
    return out
