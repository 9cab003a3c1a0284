"""Noise as plain array functions: Perlin 2-D/3-D/4-D, fBm, turbulence, ridged, cells.

These run the same numba kernels as the procedural nodes (``texgraph.kernels.gradient_noise`` and
``texgraph.kernels.cells``), threaded through ``texgraph.kernels.parallel.run``.

>>> from texgraph import noise
>>> float(noise.perlin3(3.14, 42, 7))     # Ken Perlin's ImprovedNoise reference value
0.13691995878400012

Calling conventions
-------------------
* Coordinates are scalars or arrays that broadcast together (``perlin3(x, y, z)``), or one
  array of points whose last axis holds the coordinates (``fbm3(p)`` with p (..., 3),
  ``fbm4(p)`` with p (..., 4)). They are converted to float64. The result has the broadcast
  shape (a numpy scalar for all-scalar input).
* ``precision``: ``"single"`` computes everything after the lattice split in float32 and
  returns float32; ``"double"`` does it in float64 and returns float64 (this reproduces
  Perlin's reference to ~1e-15); ``"auto"`` (default) is double for all-scalar input and
  single for arrays.
* ``seed`` (int >= 0): 0 is Ken Perlin's permutation, others a PCG64-shuffled one.
  ``period`` (int >= 0): the lattice wraps every ``period`` cells on each axis, so the noise
  tiles with that period (0 = no tiling; fractal octave i wraps at round(period * lac**i),
  exact tiling for integer lacunarity).
* Fractal sums: octave i is noise(p * lacunarity**i + i * shift) * gain**i (shift:
  ``texgraph.kernels.gradient_noise.OCTAVE_SHIFT``, none in w), for i < ceil(octaves); the
  last one is weighted by the fractional part of ``octaves`` (0 <= octaves <= MAX_OCTAVES;
  0 gives 0).
  fbm sums the noise, turbulence |noise|, ridged the Musgrave ridges ((offset - |n|)**2, each
  octave weighted by clamp(feedback * previous, 0, 1)). No normalisation: with gain g and n
  octaves, fbm is bounded by about +-(1 - g**n) / (1 - g) (values mostly stay within half of
  that), turbulence by [0, that], ridged by [0, offset**2 * that].
* ``footprint`` (band limiting): the sample spacing d in noise units (scalar or per sample,
  broadcast; float32 inside). Octave i (lattice frequency f = lac**i, x = log2(f d)) is
  weighted by the RMS a box filter of side d leaves of a Perlin octave, measured
  (bench/filtering.py) and used in the closed form 1 / sqrt(1 + (f d / 0.837)**2): 0.99 at
  f d = 1/8, 0.64 at f d = 1, 0.39 at f d = 2; it is taken to 1 below f d = 1/8 and to 0 at
  f d = 4 by smoothsteps one unit of x wide (``texgraph.kernels.octave_fade``, ``fade_of``).
  For lacunarity 2 the weight runs over exactly these x; for other lacunarities the table
  spans the same five octaves. Octaves with f d >= 4 are not computed (the old rule,
  a smoothstep from f d = 1 to 2, stopped one octave earlier and kept octaves at full weight
  up to f d = 1: 1.1-1.4x closer than point sampling against the box-filtered reference,
  this rule 1.3-2.0x; docs/accuracy.md). A faded octave's remainder is replaced by its
  mean: 0 for fbm, E|n| for turbulence, E(offset - |n|)**2 times the feedback weight for
  ridged (the mean of a fully filtered ridged sum is ~7% above the true mean for the
  defaults; turbulence's is within 3%). Octaves at weight 0 for a whole block of samples
  are not computed at all. ``None`` or 0 = no limit.

Ranges: perlin3 is within about [-1, 1] (measured extremes +-0.998 over 2**24 points),
perlin2 = perlin3(x, y, 0) (the reference noise on the z = 0 plane) likewise, perlin4 within
about [-1.2, 1.2]. perlin4(x, y, z, 0) == perlin3(x, y, z) exactly (see the kernel module).

Large coordinates
-----------------
Per axis and octave the lattice cell is ``floor(x)`` in float64, wrapped to 0..255 (or modulo
the period) as an integer; the fraction ``x - floor(x)`` is exact in float64 and is rounded to
float32 only then, so single precision does not degrade with |x|: its error against the
double path is the float32 rounding of the fade/gradient/lerp arithmetic on values in [0, 1].
Measured max |single - double| over 20 000 random points per range (``python bench/noise.py
--precision``): perlin3, fbm3 (6 and 16 octaves) <= 1.0e-6 for |p| <= 1, 1e3 and 1e7 alike;
perlin4 <= 1.4e-6 with |t| <= 1e6. The budget (tested) is 2e-6 for perlin and 4e-6 for
fractal sums. The double path itself is float64 at x * lacunarity**i, i.e. its fraction
carries ~ulp(x * lac**i) (6e-5 at |x| = 1e7 in octave 15). NaN inputs become 0, |x| is
clamped to 1e280 and lattice indices beyond 2**62 (no fraction left) are clamped, so every
result is finite.
"""

from __future__ import annotations

from typing import Any, Literal, cast

import numpy as np
from numpy.typing import ArrayLike

from texgraph.kernels import cells as _cells
from texgraph.kernels import gradient_noise as _k
from texgraph.kernels.lowlevel import readonly as _ro
from texgraph.kernels.noise_tables import tables as _tables
from texgraph.kernels.octave_fade import FBM, RIDGED, TURBULENCE
from texgraph.kernels.parallel import run

MAX_OCTAVES = _k.MAX_OCTAVES
_IDENT: np.ndarray = _ro(np.hstack([np.eye(3), np.zeros((3, 1))]))
_NO_FW: np.ndarray = _ro(np.zeros(1, np.float32))

Precision = Literal["auto", "single", "double"]
"""``"single"``: float32 after the lattice split, ``"double"``: float64, ``"auto"``: double for
all-scalar coordinates, else single (module doc)."""
Noise = np.ndarray | np.floating[Any]
"""A noise result: an array of the coordinates' broadcast shape, or a numpy scalar (float32
or float64, per ``precision``) for all-scalar coordinates."""
_Float = type[np.float32] | type[np.float64]

__all__ = ["MAX_OCTAVES", "perlin2", "perlin3", "perlin4", "fbm3", "fbm4", "turbulence3",
           "turbulence4", "ridged3", "ridged4", "cells3", "Precision", "Noise"]


def _coords(args: tuple[ArrayLike | None, ...], dims: int, precision: str
            ) -> tuple[np.ndarray, np.ndarray | None, tuple[int, ...], _Float]:
    """(p (N, 3) float64, w (N,) float64 or None, shape, dtype) from the coordinate args."""
    if precision not in ("auto", "single", "double"):
        raise ValueError(f"precision must be 'auto', 'single' or 'double', got {precision!r}")
    if all(a is None for a in args[1:]):
        pts = np.asarray(args[0], np.float64)
        if pts.ndim == 0 or pts.shape[-1] != dims:
            raise ValueError(f"a single coordinate argument must be points of shape (..., {dims})")
        shape = pts.shape[:-1]
        double = precision == "double"
        if dims == 3:  # the kernels read (N, >= 3) rows directly: no copy for C-ordered input
            return np.ascontiguousarray(pts.reshape(-1, 3)), None, shape, \
                (np.float64 if double else np.float32)
        cols: list[np.ndarray] | tuple[np.ndarray, ...] = [pts[..., k] for k in range(dims)]
        scalar = False
    else:
        if any(a is None for a in args):
            raise ValueError(f"give all {dims} coordinates, or one (..., {dims}) array of points")
        arrs = [np.asarray(a, np.float64) for a in args]
        scalar = all(a.ndim == 0 for a in arrs)
        cols = np.broadcast_arrays(*arrs)
        shape = cols[0].shape
    n = int(np.prod(shape, dtype=np.int64))
    p = np.zeros((n, 3))
    for k in range(min(dims, 3)):
        p[:, k] = cols[k].reshape(-1)
    w = np.ascontiguousarray(cols[3].reshape(-1)) if dims == 4 else None
    double = precision == "double" or (precision == "auto" and scalar)
    return p, w, shape, (np.float64 if double else np.float32)


def _finish(out: np.ndarray, shape: tuple[int, ...]) -> Noise:
    out = out.reshape(shape)
    return cast("np.floating[Any]", out[()]) if out.ndim == 0 else out


def _int(value: float, name: str, lo: int = 0) -> int:
    v = int(value)
    if v != value or v < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {value!r}")
    return v


def _footprint(footprint: ArrayLike | None, shape: tuple[int, ...], n: int) -> np.ndarray:
    if footprint is None:
        return _NO_FW
    fw = np.asarray(footprint, np.float64)
    if fw.ndim == 0:
        fw = np.full(1, fw)
    else:
        fw = np.broadcast_to(fw, shape).reshape(n)
    fw = np.nan_to_num(fw, nan=0.0, posinf=1e30, neginf=0.0)
    return np.ascontiguousarray(np.clip(fw, 0.0, 1e30), np.float32)


def _fractal(args: tuple[ArrayLike | None, ...], dims: int, mode: int, octaves: float,
             lacunarity: float, gain: float, seed: int, period: int,
             footprint: ArrayLike | None, precision: str, offset: float = 1.0,
             feedback: float = 2.0) -> Noise:
    octaves = float(octaves)
    if not 0.0 <= octaves <= MAX_OCTAVES:
        raise ValueError(f"octaves must be in [0, {MAX_OCTAVES}], got {octaves}")
    lacunarity = float(lacunarity)
    if not 1.0 <= lacunarity <= 64.0:
        raise ValueError(f"lacunarity must be in [1, 64], got {lacunarity}")
    for name, v in (("gain", gain), ("offset", offset), ("feedback", feedback)):
        if not np.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v}")
    p, w, shape, dtype = _coords(args, dims, precision)
    n = p.shape[0]
    fw = _footprint(footprint, shape, n)
    out = np.empty(n, dtype)
    tab = _tables(_int(seed, "seed"))
    per = _int(period, "period")
    common = (_ro(fw), tab, octaves, lacunarity, float(gain), float(offset), float(feedback),
              mode, per, dtype, out)
    if dims == 4:
        run(_k.fractal4, n, _ro(p), _ro(w), _IDENT, *common)
    else:
        run(_k.fractal3, n, _ro(p), _IDENT, *common)
    return _finish(out, shape)


def perlin2(x: ArrayLike, y: ArrayLike | None = None, *, seed: int = 0, period: int = 0,
            precision: Precision = "auto") -> Noise:
    """Perlin noise on the plane: perlin3(x, y, 0). Points form: p (..., 2)."""
    if y is None:
        pts = np.asarray(x, np.float64)
        if pts.ndim == 0 or pts.shape[-1] != 2:
            raise ValueError("a single coordinate argument must be points of shape (..., 2)")
        x, y = pts[..., 0], pts[..., 1]
    return _fractal((x, y, 0.0), 3, FBM, 1.0, 2.0, 0.5, seed, period, None, precision)


def perlin3(x: ArrayLike, y: ArrayLike | None = None, z: ArrayLike | None = None, *,
            seed: int = 0, period: int = 0, precision: Precision = "auto") -> Noise:
    """Ken Perlin's improved noise (2002); seed 0 reproduces the reference exactly.
    Coordinates are in lattice units (one cell per unit); the result is within about
    [-1, 1] (module doc: calling conventions, ranges)."""
    return _fractal((x, y, z), 3, FBM, 1.0, 2.0, 0.5, seed, period, None, precision)


def perlin4(x: ArrayLike, y: ArrayLike | None = None, z: ArrayLike | None = None,
            w: ArrayLike | None = None, *, seed: int = 0, period: int = 0,
            precision: Precision = "auto") -> Noise:
    """4-D improved noise (w is usually time * speed); smooth (C2) in all four coordinates."""
    return _fractal((x, y, z, w), 4, FBM, 1.0, 2.0, 0.5, seed, period, None, precision)


def fbm3(x: ArrayLike, y: ArrayLike | None = None, z: ArrayLike | None = None, *,
         octaves: float = 6.0, lacunarity: float = 2.0, gain: float = 0.5, seed: int = 0,
         period: int = 0, footprint: ArrayLike | None = None, precision: Precision = "auto"
         ) -> Noise:
    """Fractional Brownian motion: sum of gain**i * noise(p * lacunarity**i + shift_i)."""
    return _fractal((x, y, z), 3, FBM, octaves, lacunarity, gain, seed, period, footprint,
                    precision)


def fbm4(x: ArrayLike, y: ArrayLike | None = None, z: ArrayLike | None = None,
         w: ArrayLike | None = None, *, octaves: float = 6.0, lacunarity: float = 2.0,
         gain: float = 0.5, seed: int = 0, period: int = 0, footprint: ArrayLike | None = None,
         precision: Precision = "auto") -> Noise:
    """fbm3 over 4-D noise; fbm4(x, y, z, 0) == fbm3(x, y, z)."""
    return _fractal((x, y, z, w), 4, FBM, octaves, lacunarity, gain, seed, period,
                    footprint, precision)


def turbulence3(x: ArrayLike, y: ArrayLike | None = None, z: ArrayLike | None = None, *,
                octaves: float = 6.0, lacunarity: float = 2.0, gain: float = 0.5,
                seed: int = 0, period: int = 0, footprint: ArrayLike | None = None,
                precision: Precision = "auto") -> Noise:
    """Perlin's turbulence: sum of gain**i * |noise(...)| (>= 0)."""
    return _fractal((x, y, z), 3, TURBULENCE, octaves, lacunarity, gain, seed, period,
                    footprint, precision)


def turbulence4(x: ArrayLike, y: ArrayLike | None = None, z: ArrayLike | None = None,
                w: ArrayLike | None = None, *, octaves: float = 6.0, lacunarity: float = 2.0,
                gain: float = 0.5, seed: int = 0, period: int = 0,
                footprint: ArrayLike | None = None, precision: Precision = "auto") -> Noise:
    """turbulence3 over 4-D noise."""
    return _fractal((x, y, z, w), 4, TURBULENCE, octaves, lacunarity, gain, seed, period,
                    footprint, precision)


def ridged3(x: ArrayLike, y: ArrayLike | None = None, z: ArrayLike | None = None, *,
            octaves: float = 6.0, lacunarity: float = 2.0, gain: float = 0.5,
            offset: float = 1.0, feedback: float = 2.0, seed: int = 0, period: int = 0,
            footprint: ArrayLike | None = None, precision: Precision = "auto") -> Noise:
    """Musgrave's ridged multifractal (>= 0): sharp crests where the noise crosses zero."""
    return _fractal((x, y, z), 3, RIDGED, octaves, lacunarity, gain, seed, period,
                    footprint, precision, offset, feedback)


def ridged4(x: ArrayLike, y: ArrayLike | None = None, z: ArrayLike | None = None,
            w: ArrayLike | None = None, *, octaves: float = 6.0, lacunarity: float = 2.0,
            gain: float = 0.5, offset: float = 1.0, feedback: float = 2.0, seed: int = 0,
            period: int = 0, footprint: ArrayLike | None = None, precision: Precision = "auto"
            ) -> Noise:
    """ridged3 over 4-D noise."""
    return _fractal((x, y, z, w), 4, RIDGED, octaves, lacunarity, gain, seed, period,
                    footprint, precision, offset, feedback)


def cells3(x: ArrayLike, y: ArrayLike | None = None, z: ArrayLike | None = None, *,
           jitter: float = 1.0, seed: int = 0, period: int = 0, precision: Precision = "auto"
           ) -> tuple[Noise, Noise, Noise]:
    """Worley noise: (f1, f2, id) -- distances to the nearest and second-nearest feature
    point (one per unit cell, ``jitter`` in [0, 1] how far it may stray from the cell centre)
    and the nearest cell's id in [0, 1). f2 - f1 gives cell borders."""
    jitter = float(jitter)
    if not 0.0 <= jitter <= 1.0:
        raise ValueError(f"jitter must be in [0, 1], got {jitter}")
    p, _, shape, dtype = _coords((x, y, z), 3, precision)
    n = p.shape[0]
    f1, f2, cid = np.empty(n, dtype), np.empty(n, dtype), np.empty(n, dtype)
    run(_cells.cells3, n, _ro(p), _IDENT, _int(seed, "seed"), jitter, _int(period, "period"),
        dtype, f1, f2, cid)
    return _finish(f1, shape), _finish(f2, shape), _finish(cid, shape)
