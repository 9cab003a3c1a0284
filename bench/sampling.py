"""Image-sampling speed against error: texgraph filters vs scipy and a pure-NumPy bilinear.

Scene: a 2048^2 fine checker (2-texel checks) with value noise, mapped on a ground plane
that recedes to the horizon (uv and analytic footprints per pixel; strong minification at the
top rows, magnification at the bottom). Error: RMSE against a 256-sample-per-pixel reference
(16x16 jittered subpixels, bilinear at level 0, averaged). Speed: million RGBA lookups per
second on the same uv, median of the runs. Run: ``PYTHONPATH=. python bench/sampling.py``.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from _bench import threads
from scipy import ndimage

from texgraph.kernels import parallel
from texgraph.kernels.mipmap import build_pyramid
from texgraph.kernels.sample import sample

RUNS = 7
TEX = 2048
SCREEN = (1024, 640)  # speed run
ERR_SCREEN = (384, 240)  # error run (256 spp reference)


def texture(n: int) -> np.ndarray:
    rng = np.random.default_rng(5)
    ij = (np.add.outer(np.arange(n) // 2, np.arange(n) // 2) % 2).astype(np.float32)
    img = np.empty((n, n, 4), np.float32)
    img[..., 0] = ij
    img[..., 1] = 0.5 * ij + 0.5 * rng.random((n, n), np.float32)
    img[..., 2] = 1.0 - ij
    img[..., 3] = 1.0
    return img


def receding_plane(width, height, sub=1, seed=0):
    """Per-pixel uv (and footprints when sub == 1) of a plane seen from 1 unit above it."""
    f, yh, tiles = 0.8 * width, -4.0, 0.5
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float64)
    if sub > 1:
        j = np.random.default_rng(seed).random((height, width, sub, sub, 2))
        ys = ys[:, :, None, None] + (np.arange(sub)[:, None] + j[..., 0]) / sub
        xs = xs[:, :, None, None] + (np.arange(sub)[None, :] + j[..., 1]) / sub
    else:
        ys, xs = ys + 0.5, xs + 0.5
    sy = (ys - yh) / f
    sx = (xs - width / 2) / f
    uv = np.stack([sx / sy * tiles, 1.0 / sy * tiles], -1).reshape(-1, 2)
    if sub > 1:
        return uv
    dudx = tiles / (f * sy)
    dx = np.stack([dudx, np.zeros_like(dudx)], -1).reshape(-1, 2)
    dy = np.stack([-tiles * sx / (f * sy ** 2), -tiles / (f * sy ** 2)], -1).reshape(-1, 2)
    return uv, dx, dy


def numpy_bilinear(img, uv):
    """Pure-NumPy bilinear with repeat wrap (same texel convention as texgraph)."""
    h, w = img.shape[:2]
    u = uv[:, 0] - np.floor(uv[:, 0])
    v = uv[:, 1] - np.floor(uv[:, 1])
    x = u * w - 0.5
    y = (1.0 - v) * h - 0.5
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = (x - x0)[:, None].astype(np.float32)
    fy = (y - y0)[:, None].astype(np.float32)
    x0 = x0.astype(np.int64) % w
    y0 = y0.astype(np.int64) % h
    x1 = (x0 + 1) % w
    y1 = (y0 + 1) % h
    top = img[y0, x0] * (1 - fx) + img[y0, x1] * fx
    bot = img[y1, x0] * (1 - fx) + img[y1, x1] * fx
    return top * (1 - fy) + bot * fy


def scipy_bilinear(img, uv):
    """scipy.ndimage.map_coordinates, order 1, grid-wrap (repeat), one call per channel."""
    h, w = img.shape[:2]
    coords = np.stack([(1.0 - uv[:, 1]) * h - 0.5, uv[:, 0] * w - 0.5])
    return np.stack([ndimage.map_coordinates(img[..., c], coords, order=1, mode="grid-wrap")
                     for c in range(img.shape[2])], axis=1)


def timed(fn, runs=RUNS):
    fn()  # warm-up (numba compile, caches)
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def with_threads(n, fn):
    def call():
        with threads(n):
            return fn()
    return call


def main() -> None:
    img = texture(TEX)
    t0 = time.perf_counter()
    pyr = build_pyramid(img)
    build_s = time.perf_counter() - t0
    cores = parallel.threads()
    uv, dx, dy = receding_plane(*SCREEN)
    euv, edx, edy = receding_plane(*ERR_SCREEN)
    sub = 16
    ref_uv = receding_plane(*ERR_SCREEN, sub=sub)
    ref = sample(pyr, ref_uv, filter="bilinear")[:, :3].reshape(-1, sub * sub, 3).mean(axis=1)

    def rmse(rgb):
        return float(np.sqrt(np.mean((rgb[:, :3] - ref) ** 2)))

    rows = []
    for filt in ("nearest", "bilinear", "trilinear", "anisotropic"):
        for n_thr in sorted({1, cores}):
            s = timed(with_threads(n_thr, lambda f=filt: sample(pyr, uv, dx, dy, f)))
            err = rmse(sample(pyr, euv, edx, edy, filt))
            rows.append((f"texgraph {filt} ({n_thr} thr)", s, err))
    rows.append(("scipy map_coordinates order 1", timed(lambda: scipy_bilinear(img, uv)),
                 rmse(scipy_bilinear(img, euv))))
    rows.append(("pure NumPy bilinear", timed(lambda: numpy_bilinear(img, uv)),
                 rmse(numpy_bilinear(img, euv))))
    n = uv.shape[0]
    base_speed = n / rows[-2][1]  # scipy
    base_err = rows[-2][2]
    print(f"texture {TEX}x{TEX} RGBA float32, pyramid build {build_s * 1000:.0f} ms "
          f"({pyr.levels} levels, {pyr.data.size / (TEX * TEX * 4):.4f}x level 0)")
    print(f"speed: {n} lookups ({SCREEN[0]}x{SCREEN[1]}), median of {RUNS}; error: "
          f"{ERR_SCREEN[0]}x{ERR_SCREEN[1]} vs {sub * sub} spp reference; {cores} cores")
    print(f"{'method':36s} {'Msamples/s':>11s} {'x scipy':>8s} {'RMSE':>8s} {'err/scipy':>10s}")
    for name, s, err in rows:
        speed = n / s
        print(f"{name:36s} {speed / 1e6:11.1f} {speed / base_speed:8.2f} {err:8.4f} "
              f"{err / base_err:10.2f}")


if __name__ == "__main__":
    main()
