"""How two images of a channel are compared, and the pictures of a mismatch.

Values are compared as they are in the engine: linear light for colour channels and renders,
plain numbers for scalar and vector channels. The metrics (``Comparison``):

* ``max_abs``: the largest absolute difference of any component of any pixel;
* ``rmse``: the root of the mean squared difference over every component;
* ``delta_e``: for colour images only, the largest CIE 1976 colour difference ΔE*ab, after
  converting linear sRGB to CIELAB (D65 white, values clipped to [0, 1] first: the colour a
  display shows). ΔE 1 is about the smallest difference a viewer notices side by side;
* ``worst``: the (x, y) pixel (x from the left, y from the top) holding ``max_abs``.

A tolerance bounds any of them (``Tolerance``); NaN or Inf in an image is a mismatch of its
own (the engine never produces them, so a golden that holds them is broken).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

from texgraph.images.imagecodec import linear_to_srgb8

# linear sRGB -> CIE XYZ (D65), IEC 61966-2-1
_RGB_TO_XYZ = np.array([[0.4124564, 0.3575761, 0.1804375],
                        [0.2126729, 0.7151522, 0.0721750],
                        [0.0193339, 0.1191920, 0.9503041]])
_WHITE = _RGB_TO_XYZ.sum(axis=1)  # D65 white of the sRGB primaries (Y = 1)


@dataclasses.dataclass(frozen=True)
class Tolerance:
    """Bounds a comparison must keep; None leaves a metric unchecked."""

    max_abs: float | None = 2e-3
    rmse: float | None = 2e-4
    delta_e: float | None = None

    @classmethod
    def of(cls, value: Tolerance | float | Mapping[str, float] | None) -> Tolerance:
        """``Tolerance``, a number (``max_abs``; rmse then unchecked) or a mapping of the
        fields; None: the defaults."""
        if value is None:
            return cls()
        if isinstance(value, Tolerance):
            return value
        if isinstance(value, (int, float)):
            return cls(max_abs=float(value), rmse=None)
        unknown = set(value) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"unknown tolerance field(s) {sorted(unknown)}: use max_abs, rmse "
                             "and delta_e")
        return cls(**{k: float(v) for k, v in value.items()})


@dataclasses.dataclass(frozen=True)
class Comparison:
    """The outcome of comparing one image (``name``: a channel, or "render")."""

    name: str
    max_abs: float
    rmse: float
    delta_e: float | None
    worst: tuple[int, int]
    expected_value: tuple[float, ...]
    actual_value: tuple[float, ...]
    failures: tuple[str, ...]

    @property
    def ok(self) -> bool:
        return not self.failures

    def describe(self) -> str:
        x, y = self.worst
        de = f", max ΔE*ab {self.delta_e:.3g}" if self.delta_e is not None else ""
        head = (f"{self.name}: max abs {self.max_abs:.3g}, RMSE {self.rmse:.3g}{de}; worst "
                f"pixel (x={x}, y={y}): expected {_fmt(self.expected_value)}, got "
                f"{_fmt(self.actual_value)}")
        return head + "".join(f"\n    {f}" for f in self.failures)


def _fmt(values: tuple[float, ...]) -> str:
    return "(" + ", ".join(f"{v:.6g}" for v in values) + ")"


def linear_to_lab(rgb: np.ndarray) -> np.ndarray:
    """CIELAB (L*, a*, b*) of linear sRGB values (..., 3), clipped to [0, 1] first."""
    xyz = np.clip(np.asarray(rgb, np.float64), 0.0, 1.0) @ _RGB_TO_XYZ.T / _WHITE
    eps, kappa = 216 / 24389, 24389 / 27
    f = np.where(xyz > eps, np.cbrt(xyz), (kappa * xyz + 16) / 116)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]),
                     200 * (f[..., 1] - f[..., 2])], axis=-1)


def compare(name: str, expected: np.ndarray, actual: np.ndarray, tolerance: Tolerance,
            colour: bool) -> Comparison:
    """Compare two images of one channel (same shape; (H, W) or (H, W, C)). ``colour``: RGB
    in the first 3 components, for ΔE."""
    e = np.asarray(expected, np.float64)
    a = np.asarray(actual, np.float64)
    if e.shape != a.shape:
        return Comparison(name, math.inf, math.inf, None, (0, 0), (), (),
                          (f"shape {a.shape} differs from the golden's {e.shape}",))
    failures = []
    bad = ~np.isfinite(a)
    if bad.any():
        failures.append(f"{int(bad.sum())} non-finite values (NaN or Inf) in the result")
    if not np.isfinite(e).all():
        failures.append("the golden holds NaN or Inf: regenerate it")
    diff = np.abs(np.nan_to_num(a, nan=np.inf) - np.nan_to_num(e, nan=np.inf))
    diff = np.where(np.isnan(diff), np.inf, diff)  # inf - inf
    per_pixel = diff.reshape(diff.shape[0], diff.shape[1], -1).max(axis=-1) if diff.ndim > 2 \
        else diff
    y, x = np.unravel_index(int(np.argmax(per_pixel)), per_pixel.shape)
    max_abs = float(per_pixel[y, x]) if per_pixel.size else 0.0
    rmse = float(np.sqrt(np.mean(np.square(diff)))) if diff.size else 0.0
    delta_e = None
    if colour and e.ndim == 3 and e.shape[2] >= 3:
        de = np.linalg.norm(linear_to_lab(np.nan_to_num(a[..., :3]))
                            - linear_to_lab(np.nan_to_num(e[..., :3])), axis=-1)
        delta_e = float(de.max()) if de.size else 0.0
    for metric, value, bound in (("max abs", max_abs, tolerance.max_abs),
                                 ("RMSE", rmse, tolerance.rmse),
                                 ("max ΔE*ab", delta_e, tolerance.delta_e)):
        if bound is not None and value is not None and not value <= bound:
            failures.append(f"{metric} {value:.3g} exceeds the tolerance {bound:g}")
    def pick(arr: np.ndarray) -> tuple[float, ...]:
        return tuple(float(v) for v in np.atleast_1d(arr[y, x])) if arr.size else ()

    return Comparison(name, max_abs, rmse, delta_e, (int(x), int(y)), pick(e), pick(a),
                      tuple(failures))


def display(image: np.ndarray, kind: str) -> np.ndarray:
    """8-bit RGB pixels showing an image: ``kind`` "colour" (linear -> sRGB), "vector"
    (0.5 + 0.5 v) or "float" (grey, clipped to [0, 1])."""
    v = np.nan_to_num(np.asarray(image, np.float64), nan=0.0, posinf=1.0, neginf=0.0)
    if v.ndim == 3 and v.shape[2] == 4:
        v = v[..., :3]
    if kind == "vector":
        v = 0.5 + 0.5 * v
    v = np.clip(v, 0.0, 1.0)
    codes = linear_to_srgb8(v) if kind == "colour" else np.round(v * 255).astype(np.uint8)
    return np.repeat(codes[..., None], 3, axis=-1) if codes.ndim == 2 else codes


def diff_picture(expected: np.ndarray, actual: np.ndarray) -> np.ndarray:
    """8-bit grey pixels of |actual - expected| (the largest component per pixel), scaled so
    the largest difference is white; all black when they are equal."""
    d = np.abs(np.nan_to_num(np.asarray(actual, np.float64), nan=1e30)
               - np.nan_to_num(np.asarray(expected, np.float64), nan=1e30))
    if d.ndim == 3:
        d = d.max(axis=-1)
    top = float(d.max()) if d.size else 0.0
    g = d / top if top > 0 else d
    return np.repeat(np.round(np.clip(g, 0, 1) * 255).astype(np.uint8)[..., None], 3, axis=-1)
