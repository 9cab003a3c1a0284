"""Evaluation context: where, when and how finely a graph is sampled.

Conventions
-----------
* ``uv`` (N, 2) float64: texture coordinates. A bake of W x H puts pixel (row i, col j) at
  u = (j + 0.5) / W, v = 1 - (i + 0.5) / H (v points up, row 0 is the top).
* ``p`` (N, 3) float64: object-space position. A bake uses p = (u, v, 0). float64 so that
  solid textures keep their fraction at large coordinates (kernels split lattice/fraction
  in float64 and continue in float32).
* ``time`` seconds, one value for the whole evaluation.
* Footprint: ``duv_dx`` / ``duv_dy`` (N, 2) float32 are the uv changes from one sample to the
  next along the two sample axes (screen x and y in a render, columns and rows in a bake).
  ``dp_width`` (N,) float32 is the sample spacing in object space (the larger axis).
  A bake holds them (and the tangents) as broadcast views of one value: ``footprint_uniform``.
* ``dpdu`` / ``dpdv`` (N, 3) float32: the surface tangents (derivative of p with respect to uv),
  used to shift a context along the surface for differentials (bump, height_to_normal).
* ``grid``: (H, W) when the samples form a row-major image grid, else None.
* ``key``: a string naming this set of samples; equal keys promise equal sample arrays. It is
  part of every cache key, so it must change whenever the samples change.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

DIFFERENTIAL_FRACTION = 0.125  # default finite-difference step, in footprints


@dataclass(frozen=True, eq=False)
class EvalContext:
    """N samples to evaluate a graph on (the module doc gives the conventions): ``uv``
    (N, 2) float64 texture coordinates (v up), ``p`` (N, 3) float64 object-space positions,
    the footprint ``duv_dx`` / ``duv_dy`` (N, 2) float32 (uv change per sample step along
    the two sample axes) and ``dp_width`` (N,) float32 (sample spacing in object units), the
    tangents ``dpdu`` / ``dpdv`` (N, 3) float32, ``time`` in seconds, ``grid`` (H, W) when
    the samples are a row-major image, and ``key``, a name for the samples (equal keys
    promise equal arrays; empty: a hash of the arrays is computed). Frozen; ValueError for
    arrays of the wrong shape or a non-finite time. Build one with ``grid_context`` (a
    bake's pixels) or ``points_context`` (any points)."""

    uv: np.ndarray
    p: np.ndarray
    duv_dx: np.ndarray
    duv_dy: np.ndarray
    dp_width: np.ndarray
    dpdu: np.ndarray
    dpdv: np.ndarray
    time: float = 0.0
    grid: tuple[int, int] | None = None
    key: str = field(default="")
    # The lineage of these samples for the caches' version bounds (texgraph.core.cache): the
    # samples of one geometry and size under any camera share it, so an orbit's frames
    # supersede each other; empty: the key. Part of no cache key.
    family: str = field(default="", compare=False)
    # A differential stack knows its parts: rows [0, head.n) are ``head``, the rest ``tail``,
    # so the engine can reuse what it already has on the head and evaluate only the tail.
    head: EvalContext | None = field(default=None, repr=False)
    tail: EvalContext | None = field(default=None, repr=False)
    # A stack's tail knows its stack: its rows are rows [head.n, n) of it.
    parent: EvalContext | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = self.uv.shape[0]
        for name, shape in (("uv", (n, 2)), ("p", (n, 3)), ("duv_dx", (n, 2)),
                            ("duv_dy", (n, 2)), ("dp_width", (n,)), ("dpdu", (n, 3)),
                            ("dpdv", (n, 3))):
            arr = getattr(self, name)
            if arr.shape != shape:
                raise ValueError(f"EvalContext.{name} has shape {arr.shape}, expected {shape}")
        if not np.isfinite(self.time):
            raise ValueError("EvalContext.time must be finite")
        if self.grid is not None and self.grid[0] * self.grid[1] != n:
            raise ValueError(f"EvalContext.grid {self.grid} does not match {n} samples")
        if not self.key:
            object.__setattr__(self, "key", _hash_arrays(self))

    @property
    def n(self) -> int:
        """The number of samples, N."""
        return int(self.uv.shape[0])

    @property
    def footprint_uniform(self) -> bool:
        """True when the footprint fields (duv_dx, duv_dy, dp_width, dpdu, dpdv) are broadcast
        views of one sample's values (stride 0, as in a bake grid): consumers may then read
        row 0 for all samples instead of expanding N rows."""
        return self.n > 0 and all(a.strides[0] == 0 for a in (
            self.duv_dx, self.duv_dy, self.dp_width, self.dpdu, self.dpdv))

    @property
    def duv_width(self) -> np.ndarray:
        """Isotropic uv footprint (N,) float32: the longer of the two sample steps."""
        a = np.hypot(self.duv_dx[:, 0], self.duv_dx[:, 1])
        b = np.hypot(self.duv_dy[:, 0], self.duv_dy[:, 1])
        out: np.ndarray = np.maximum(a, b).astype(np.float32)
        return out

    def with_time(self, time: float) -> EvalContext:
        """The same samples (the same arrays and key) at ``time`` seconds."""
        parts = [c.with_time(time) if c is not None else None for c in (self.head, self.tail)]
        out = EvalContext(self.uv, self.p, self.duv_dx, self.duv_dy, self.dp_width,
                          self.dpdu, self.dpdv, float(time), self.grid, self.key, self.family,
                          *parts)
        # same samples: share the built differential stacks (their time is fixed on use)
        out.__dict__["_stacks"] = self.__dict__.setdefault("_stacks", {})
        if out.tail is not None:
            object.__setattr__(out.tail, "parent", out)
        return out

    def shifted(self, du: ArrayLike, dv: ArrayLike, tag: str) -> EvalContext:
        """The same samples moved by (du, dv) in uv (scalars or (N,) arrays) and along the
        tangents in p. ``tag`` names the shift in the new key (same tag => same shift)."""
        du = np.broadcast_to(np.asarray(du, np.float64), (self.n,))
        dv = np.broadcast_to(np.asarray(dv, np.float64), (self.n,))
        uv = self.uv + np.stack([du, dv], axis=1)
        p = (self.p + self.dpdu.astype(np.float64) * du[:, None]
             + self.dpdv.astype(np.float64) * dv[:, None])
        return EvalContext(uv, p, self.duv_dx, self.duv_dy, self.dp_width, self.dpdu,
                           self.dpdv, self.time, self.grid, f"{self.key}+{tag}",
                           self._derived(tag))

    def differential_step(self, step: float) -> np.ndarray:
        """Per-sample uv step (N,) float64 for finite differences: ``step`` when > 0, else
        ``DIFFERENTIAL_FRACTION`` of the sample footprint (at least 1e-6): a forward
        difference over a whole pixel evaluates the slope half a pixel off; an eighth of the
        footprint measured 4.5x closer to a supersampled reference at the same cost
        (docs/accuracy.md, bump step)."""
        if step > 0:
            return np.full(self.n, float(step))
        return np.maximum(self.duv_width.astype(np.float64) * DIFFERENTIAL_FRACTION, 1e-6)

    def differential_stack(self, step: float) -> EvalContext:
        """This context stacked with copies shifted by +step in u and +step in v (3N samples):
        rows [0, N) centre, [N, 2N) u-shifted, [2N, 3N) v-shifted. Its ``head`` is this
        context and its ``tail`` the two shifted copies (2N samples). Built once per step
        for this context and the copies ``with_time`` makes of it (a node reading a
        differential input asks for it on every evaluation)."""
        memo: dict[float, EvalContext] = self.__dict__.setdefault("_stacks", {})
        key = float(step)
        if key not in memo:
            memo[key] = self._build_stack(key)
        built = memo[key]
        return built if built.time == self.time else built.with_time(self.time)

    def _build_stack(self, step: float) -> EvalContext:
        """One allocation per field for all 3N rows, the shifted rows computed in place as
        ``shifted`` computes them (the same operations, so the same bits); the tail is a view
        of rows [N, 3N). Why: a camera move builds a new stack every frame, and separate
        tail and shifted copies were 2-3x the stack's fresh memory (page faults)."""
        s = self.differential_step(step)
        tag = f"d({step!r})"
        n = self.n
        full = {}
        for f in _FIELDS:
            a = getattr(self, f)
            out = full[f] = np.empty((3 * n,) + a.shape[1:], a.dtype)
            out[:n] = a
            if f not in ("uv", "p"):
                out[n:2 * n] = a
                out[2 * n:] = a
        zero = np.zeros(n)
        dpdu, dpdv = self.dpdu.astype(np.float64), self.dpdv.astype(np.float64)
        for k, (du, dv) in ((1, (s, zero)), (2, (zero, s))):
            rows = slice(k * n, (k + 1) * n)
            np.add(self.uv, np.stack([du, dv], axis=1), out=full["uv"][rows])
            full["p"][rows] = self.p + dpdu * du[:, None] + dpdv * dv[:, None]
        tail = _of_fields({f: full[f][n:] for f in _FIELDS}, self.time, f"{self.key}+{tag}tail",
                          self._derived(tag + "tail"))
        stack = _of_fields(full, self.time, f"{self.key}+{tag}stack",
                           self._derived(tag + "stack"))
        object.__setattr__(stack, "head", self)
        object.__setattr__(stack, "tail", tail)
        object.__setattr__(tail, "parent", stack)
        return stack

    @property
    def lineage(self) -> str:
        """``family`` if set, else ``key``."""
        return self.family or self.key

    def _derived(self, tag: str) -> str:
        return f"{self.family}+{tag}" if self.family else ""


_FIELDS = ("uv", "p", "duv_dx", "duv_dy", "dp_width", "dpdu", "dpdv")


def _of_fields(a: Mapping[str, np.ndarray], time: float, key: str, family: str
               ) -> EvalContext:
    """A context (no grid) of the arrays named by ``_FIELDS``."""
    return EvalContext(a["uv"], a["p"], a["duv_dx"], a["duv_dy"], a["dp_width"], a["dpdu"],
                       a["dpdv"], time=time, grid=None, key=key, family=family)


def _hash_arrays(ctx: EvalContext) -> str:
    h = hashlib.blake2b(digest_size=16)
    for name in ("uv", "p", "duv_dx", "duv_dy", "dp_width", "dpdu", "dpdv"):
        h.update(np.ascontiguousarray(getattr(ctx, name)).tobytes())
    return "arrays:" + h.hexdigest()


Region = tuple[int, int, int, int]
"""``(x0, y0, w, h)``: a rectangle of an image in pixels, x0 from the left, y0 from the top."""


def check_region(width: int, height: int, region: Sequence[int]) -> Region:
    """``region`` = (x0, y0, w, h) in pixels of the W x H image (row 0 at the top), as ints;
    ValueError unless it is a non-empty rectangle inside the image."""
    try:
        x0, y0, w, h = (int(c) for c in region)
        if any(int(c) != c or isinstance(c, bool) for c in region):
            raise TypeError
    except (TypeError, ValueError):
        raise ValueError(f"region must be four integers (x0, y0, width, height), got "
                         f"{region!r}") from None
    if w < 1 or h < 1 or x0 < 0 or y0 < 0 or x0 + w > width or y0 + h > height:
        raise ValueError(f"region {(x0, y0, w, h)} is not a non-empty rectangle inside the "
                         f"{width}x{height} image")
    return x0, y0, w, h


def grid_context(width: int, height: int, time: float = 0.0,
                 region: Region | None = None) -> EvalContext:
    """The bake context of a W x H image (pixels), at ``time`` seconds: one sample per pixel
    centre, row-major from the top row, u = (col + 0.5) / W, v = 1 - (row + 0.5) / H,
    p = (u, v, 0); the footprint is one pixel. ``region`` = (x0, y0, w, h) in pixels (x0
    from the left, y0 from the top): only those pixels (row-major, w x h), with exactly the
    coordinates and footprints they have in the whole grid. ValueError for an empty size or
    a region outside the image.

    The constant fields (footprints, tangents) are read-only broadcast views, and the last few
    grids are memoised (``with_time`` shares their arrays), so repeated bakes of one size do
    not rebuild tens of megabytes of coordinates."""
    if width < 1 or height < 1:
        raise ValueError(f"bake size must be at least 1x1, got {width}x{height}")
    width, height = int(width), int(height)
    full = (0, 0, width, height)
    region = full if region is None else check_region(width, height, region)
    return _grid(width, height, region).with_time(float(time))


@functools.lru_cache(maxsize=3)
def _grid(width: int, height: int, region: Region) -> EvalContext:
    x0, y0, w, h = region
    n = w * h
    u = (np.arange(x0, x0 + w, dtype=np.float64) + 0.5) / width
    v = 1.0 - (np.arange(y0, y0 + h, dtype=np.float64) + 0.5) / height
    uv_img = np.empty((h, w, 2))
    uv_img[..., 0] = u[None, :]
    uv_img[..., 1] = v[:, None]
    p_img = np.zeros((h, w, 3))
    p_img[..., :2] = uv_img
    uv, p = uv_img.reshape(n, 2), p_img.reshape(n, 3)

    def const(values: float | list[float], shape: tuple[int, ...]) -> np.ndarray:
        return np.broadcast_to(np.asarray(values, np.float32), shape)

    ctx = EvalContext(uv, p, const([1.0 / width, 0.0], (n, 2)),
                      const([0.0, -1.0 / height], (n, 2)),
                      const(max(1.0 / width, 1.0 / height), (n,)),
                      const([1.0, 0.0, 0.0], (n, 3)), const([0.0, 1.0, 0.0], (n, 3)),
                      0.0, (h, w), key=f"grid:{width}x{height}" + _region_tag(width, height,
                                                                            region))
    uv.setflags(write=False)
    p.setflags(write=False)
    return ctx


def _region_tag(width: int, height: int, region: Region) -> str:
    return "" if region == (0, 0, width, height) else "@{},{},{},{}".format(*region)


def _mix64(z: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser (Steele et al. 2014) on uint64 arrays (wrapping arithmetic)."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    out: np.ndarray = z ^ (z >> np.uint64(31))
    return out


def jitter(pixel: np.ndarray, count: int, seed: int, axis: int) -> np.ndarray:
    """(len(pixel), count) uniform numbers in [0, 1) for sub-samples 0..count-1 of the given
    global pixel indices: a hash of (seed, axis, pixel, sub-sample), so any region of an image
    gets exactly the jitter the whole image has there."""
    idx = (pixel.astype(np.uint64)[:, None] * np.uint64(count)
           + np.arange(count, dtype=np.uint64)[None, :])
    key = np.uint64(((int(seed) * 2 + axis) * 0x9E3779B97F4A7C15) & 0xFFFFFFFFFFFFFFFF)
    with np.errstate(over="ignore"):
        bits = _mix64(idx * np.uint64(0x9E3779B97F4A7C15) + key)
    out: np.ndarray = (bits >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))
    return out


def supersampled_grid_context(width: int, height: int, n: int, time: float = 0.0,
                              seed: int = 0, region: Region | None = None) -> EvalContext:
    """n x n stratified-jittered samples per pixel of a W x H bake, pixel-major: samples
    [k * n * n, (k + 1) * n * n) belong to pixel k (row-major). The footprint is the
    sub-sample spacing (pixel / n). Jitter is a hash of (seed, pixel, sub-sample), so it is
    deterministic, and ``region`` (as for :func:`grid_context`) gets the whole image's
    samples of those pixels."""
    if n < 1:
        raise ValueError(f"supersample count must be >= 1, got {n}")
    if n == 1:
        return grid_context(width, height, time, region)
    full = (0, 0, width, height)
    region = full if region is None else check_region(width, height, region)
    x0, y0, w, h = region
    sub = (np.arange(n) + 0.0)
    sy, sx = np.meshgrid(sub, sub, indexing="ij")
    col = np.tile(np.arange(x0, x0 + w), h)[:, None]
    row = np.repeat(np.arange(y0, y0 + h), w)[:, None]
    pixel = (row * width + col).ravel()
    jx = (sx.ravel()[None, :] + jitter(pixel, n * n, seed, 0)) / n
    jy = (sy.ravel()[None, :] + jitter(pixel, n * n, seed, 1)) / n
    u = ((col + jx) / width).ravel()
    v = (1.0 - (row + jy) / height).ravel()
    total = u.size
    uv = np.stack([u, v], axis=1)
    p = np.zeros((total, 3))
    p[:, :2] = uv
    duv_dx = np.tile(np.array([1.0 / (width * n), 0.0], np.float32), (total, 1))
    duv_dy = np.tile(np.array([0.0, -1.0 / (height * n)], np.float32), (total, 1))
    dp = np.full(total, max(1.0 / width, 1.0 / height) / n, np.float32)
    dpdu = np.tile(np.array([1.0, 0.0, 0.0], np.float32), (total, 1))
    dpdv = np.tile(np.array([0.0, 1.0, 0.0], np.float32), (total, 1))
    return EvalContext(uv, p, duv_dx, duv_dy, dp, dpdu, dpdv, float(time), None,
                       key=f"grid:{width}x{height}:ss{n}:seed{seed}"
                       + _region_tag(width, height, region))


def points_context(uv: ArrayLike, p: ArrayLike, *, duv_dx: ArrayLike | None = None,
                   duv_dy: ArrayLike | None = None, dp_width: ArrayLike | None = None,
                   dpdu: ArrayLike | None = None, dpdv: ArrayLike | None = None,
                   time: float = 0.0, key: str = "") -> EvalContext:
    """A context for arbitrary sample points: ``uv`` (N, 2) texture coordinates and ``p``
    (N, 3) object-space positions (any array-like, reshaped; stored as float64). The
    footprints ``duv_dx`` / ``duv_dy`` ((N, 2) uv per sample step) and ``dp_width`` ((N,)
    object units) default to zero (point sampling: no band limiting), the tangents
    ``dpdu`` / ``dpdv`` ((N, 3)) to +x and +y; all stored as float32. ``time`` in seconds;
    ``key`` names the samples for the cache (empty: a hash of the arrays)."""
    uv = np.ascontiguousarray(uv, np.float64).reshape(-1, 2)
    p = np.ascontiguousarray(p, np.float64).reshape(-1, 3)
    n = uv.shape[0]

    def vec(a: ArrayLike | None, k: int, default: float | list[float]) -> np.ndarray:
        if a is None:
            return np.tile(np.asarray(default, np.float32), (n, 1)) if k else np.full(
                n, default, np.float32)
        return np.ascontiguousarray(a, np.float32).reshape((n, k) if k else (n,))

    return EvalContext(uv, p, vec(duv_dx, 2, [0.0, 0.0]), vec(duv_dy, 2, [0.0, 0.0]),
                       vec(dp_width, 0, 0.0), vec(dpdu, 3, [1.0, 0.0, 0.0]),
                       vec(dpdv, 3, [0.0, 1.0, 0.0]), float(time), None, key)
