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
from dataclasses import dataclass, field

import numpy as np

DIFFERENTIAL_FRACTION = 0.125  # default finite-difference step, in footprints


@dataclass(frozen=True, eq=False)
class EvalContext:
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
        return np.maximum(a, b).astype(np.float32)

    def with_time(self, time: float) -> EvalContext:
        return EvalContext(self.uv, self.p, self.duv_dx, self.duv_dy, self.dp_width,
                           self.dpdu, self.dpdv, float(time), self.grid, self.key)

    def shifted(self, du, dv, tag: str) -> EvalContext:
        """The same samples moved by (du, dv) in uv (scalars or (N,) arrays) and along the
        tangents in p. ``tag`` names the shift in the new key (same tag => same shift)."""
        du = np.broadcast_to(np.asarray(du, np.float64), (self.n,))
        dv = np.broadcast_to(np.asarray(dv, np.float64), (self.n,))
        uv = self.uv + np.stack([du, dv], axis=1)
        p = (self.p + self.dpdu.astype(np.float64) * du[:, None]
             + self.dpdv.astype(np.float64) * dv[:, None])
        return EvalContext(uv, p, self.duv_dx, self.duv_dy, self.dp_width, self.dpdu,
                           self.dpdv, self.time, self.grid, f"{self.key}+{tag}")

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
        rows [0, N) centre, [N, 2N) u-shifted, [2N, 3N) v-shifted."""
        s = self.differential_step(step)
        tag = f"d({step!r})"
        return EvalContext.stack([self, self.shifted(s, 0.0, tag + "u"),
                                  self.shifted(0.0, s, tag + "v")],
                                 key=f"{self.key}+{tag}stack")

    @staticmethod
    def stack(parts: list[EvalContext], key: str | None = None) -> EvalContext:
        """Concatenate contexts with equal time into one (grid dropped)."""
        t = parts[0].time
        cat = [np.concatenate([getattr(c, f) for c in parts]) for f in
               ("uv", "p", "duv_dx", "duv_dy", "dp_width", "dpdu", "dpdv")]
        k = key if key is not None else "stack(" + ",".join(c.key for c in parts) + ")"
        return EvalContext(*cat, time=t, grid=None, key=k)


def _hash_arrays(ctx: EvalContext) -> str:
    h = hashlib.blake2b(digest_size=16)
    for name in ("uv", "p", "duv_dx", "duv_dy", "dp_width", "dpdu", "dpdv"):
        h.update(np.ascontiguousarray(getattr(ctx, name)).tobytes())
    return "arrays:" + h.hexdigest()


def grid_context(width: int, height: int, time: float = 0.0) -> EvalContext:
    """The bake context of a W x H image: p = (u, v, 0), one sample per pixel centre.

    The constant fields (footprints, tangents) are read-only broadcast views, and the last few
    grids are memoised (``with_time`` shares their arrays), so repeated bakes of one size do
    not rebuild tens of megabytes of coordinates."""
    if width < 1 or height < 1:
        raise ValueError(f"bake size must be at least 1x1, got {width}x{height}")
    return _grid(int(width), int(height)).with_time(float(time))


@functools.lru_cache(maxsize=3)
def _grid(width: int, height: int) -> EvalContext:
    n = width * height
    u = (np.arange(width, dtype=np.float64) + 0.5) / width
    v = 1.0 - (np.arange(height, dtype=np.float64) + 0.5) / height
    uv = np.empty((height, width, 2))
    uv[..., 0] = u[None, :]
    uv[..., 1] = v[:, None]
    p = np.zeros((height, width, 3))
    p[..., :2] = uv
    uv, p = uv.reshape(n, 2), p.reshape(n, 3)

    def const(values, shape):
        return np.broadcast_to(np.asarray(values, np.float32), shape)

    ctx = EvalContext(uv, p, const([1.0 / width, 0.0], (n, 2)),
                      const([0.0, -1.0 / height], (n, 2)),
                      const(max(1.0 / width, 1.0 / height), (n,)),
                      const([1.0, 0.0, 0.0], (n, 3)), const([0.0, 1.0, 0.0], (n, 3)),
                      0.0, (height, width), key=f"grid:{width}x{height}")
    uv.setflags(write=False)
    p.setflags(write=False)
    return ctx


def supersampled_grid_context(width: int, height: int, n: int, time: float = 0.0,
                              seed: int = 0) -> EvalContext:
    """n x n stratified-jittered samples per pixel of a W x H bake, pixel-major: samples
    [k * n * n, (k + 1) * n * n) belong to pixel k (row-major). The footprint is the
    sub-sample spacing (pixel / n). Jitter is deterministic for a given seed."""
    if n < 1:
        raise ValueError(f"supersample count must be >= 1, got {n}")
    if n == 1:
        return grid_context(width, height, time)
    rng = np.random.default_rng(seed)
    sub = (np.arange(n) + 0.0)
    sy, sx = np.meshgrid(sub, sub, indexing="ij")
    m = width * height
    jx = (sx.ravel()[None, :] + rng.random((m, n * n))) / n
    jy = (sy.ravel()[None, :] + rng.random((m, n * n))) / n
    col = np.tile(np.arange(width), height)[:, None]
    row = np.repeat(np.arange(height), width)[:, None]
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
                       key=f"grid:{width}x{height}:ss{n}:seed{seed}")


def points_context(uv: np.ndarray, p: np.ndarray, *, duv_dx=None, duv_dy=None, dp_width=None,
                   dpdu=None, dpdv=None, time: float = 0.0, key: str = "") -> EvalContext:
    """A context for arbitrary sample points; footprints default to zero (point sampling)."""
    uv = np.ascontiguousarray(uv, np.float64).reshape(-1, 2)
    p = np.ascontiguousarray(p, np.float64).reshape(-1, 3)
    n = uv.shape[0]

    def vec(a, k, default):
        if a is None:
            return np.tile(np.asarray(default, np.float32), (n, 1)) if k else np.full(
                n, default, np.float32)
        return np.ascontiguousarray(a, np.float32).reshape((n, k) if k else (n,))

    return EvalContext(uv, p, vec(duv_dx, 2, [0.0, 0.0]), vec(duv_dy, 2, [0.0, 0.0]),
                       vec(dp_width, 0, 0.0), vec(dpdu, 3, [1.0, 0.0, 0.0]),
                       vec(dpdv, 3, [0.0, 1.0, 0.0]), float(time), None, key)
