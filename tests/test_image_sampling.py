"""Texture sampling and MIP pyramids, against float64 numpy oracles and hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from texgraph.core.context import points_context
from texgraph.kernels.mipmap import MipPyramid, build_pyramid, level_sizes
from texgraph.kernels.sample import sample

RNG = np.random.default_rng(1234)


def rgba(h, w, seed=0):
    return np.random.default_rng(seed).random((h, w, 4)).astype(np.float32)


# -- independent oracles ------------------------------------------------------------------

def wrap_index(i, n, mode):
    """Integer texel index under a wrap mode (clip/clamp/mirror clamp after folding)."""
    return np.mod(i, n) if mode == "repeat" else np.clip(i, 0, n - 1)


def fold(u, mode):
    if mode == "repeat":
        return u - np.floor(u)
    if mode == "clamp":
        return np.clip(u, 0.0, 1.0)
    if mode == "mirror":
        t = np.mod(u, 2.0)
        return np.where(t > 1.0, 2.0 - t, t)
    return u


def bilinear_oracle(img, uv, mode="repeat"):
    """Float64 bilinear lookup of (H, W, C) img; texel centres at (i + 0.5) / size, v up."""
    h, w = img.shape[:2]
    u, v = fold(uv[:, 0], mode), fold(uv[:, 1], mode)
    x = u * w - 0.5
    y = (1.0 - v) * h - 0.5
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    im = img.astype(np.float64)

    def t(yy, xx):
        return im[wrap_index(yy, h, mode), wrap_index(xx, w, mode)]

    out = ((1 - fy) * ((1 - fx) * t(y0, x0) + fx * t(y0, x0 + 1))
           + fy * ((1 - fx) * t(y0 + 1, x0) + fx * t(y0 + 1, x0 + 1)))
    if mode == "clip":
        inside = (uv[:, 0] >= 0) & (uv[:, 0] <= 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= 1)
        out[~inside] = 0.0
    return out


def area_downsample(a, m):
    """Exact area average of piecewise-constant rows a (n, ...) onto m equal cells."""
    n = a.shape[0]
    edges = np.arange(m + 1) * (n / m)
    cum = np.concatenate([np.zeros((1,) + a.shape[1:]), np.cumsum(a, axis=0, dtype=np.float64)])

    def integral(x):  # integral of a from 0 to x
        i = np.minimum(np.floor(x).astype(int), n - 1)
        return cum[i] + (x - i).reshape((-1,) + (1,) * (a.ndim - 1)) * a[i]

    return (integral(edges[1:]) - integral(edges[:-1])) / (n / m)


# -- point lookups ----------------------------------------------------------------------

def test_nearest_is_texel_exact_with_lower_left_origin():
    img = rgba(3, 4)
    pyr = build_pyramid(img)
    rows, cols = np.meshgrid(np.arange(3), np.arange(4), indexing="ij")
    # anywhere inside texel (row r, col c): u in (c/W, (c+1)/W), v in (1-(r+1)/H, 1-r/H)
    jitter = RNG.uniform(0.05, 0.95, (2, 12))
    u = (cols.ravel() + jitter[0]) / 4
    v = 1.0 - (rows.ravel() + jitter[1]) / 3
    got = sample(pyr, np.stack([u, v], 1), filter="nearest")
    np.testing.assert_array_equal(got, img[rows.ravel(), cols.ravel()])
    corner = sample(pyr, np.array([[0.01, 0.01]]), filter="nearest")
    np.testing.assert_array_equal(corner[0], img[2, 0])  # (0, 0) is the last file row


def test_bilinear_hand_computed():
    img = np.zeros((2, 2, 4), np.float32)
    img[..., 0] = [[0.0, 1.0], [2.0, 3.0]]  # row 0 (top) = 0, 1; row 1 (bottom) = 2, 3
    pyr = build_pyramid(img)
    uv = np.array([[0.5, 0.5], [0.25, 0.75], [0.75, 0.25], [0.5, 0.75], [0.375, 0.5]])
    got = sample(pyr, uv, filter="bilinear", wrap="clamp")[:, 0]
    # (0.375, 0.5): x = 0.25 -> 0.25 between cols; y = 0.5 -> halfway between rows
    np.testing.assert_allclose(got, [1.5, 0.0, 3.0, 0.5, 0.5 * (0.25 + 2.25)], atol=1e-6)


@pytest.mark.parametrize("mode", ["repeat", "clamp", "mirror", "clip"])
def test_bilinear_matches_oracle_in_every_wrap_mode(mode):
    img = rgba(5, 7, seed=3)
    uv = RNG.uniform(-2.3, 3.1, (20000, 2))  # > one chunk: exercises the thread split
    edges = np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 1.0], [1.0, 0.5], [-1e-12, 0.5],
                      [1 + 1e-12, 0.5], [2.0, 2.0], [-1.0, -1.0]])
    uv = np.concatenate([uv, edges])
    got = sample(build_pyramid(img), uv, filter="bilinear", wrap=mode)
    np.testing.assert_allclose(got, bilinear_oracle(img, uv, mode), atol=2e-6)


def test_wrap_modes_at_and_beyond_borders():
    img = rgba(4, 4, seed=5)
    pyr = build_pyramid(img)

    def at(u, mode):
        return sample(pyr, np.array([[u, 0.4]]), filter="nearest", wrap=mode)[0]

    np.testing.assert_array_equal(at(1.3, "repeat"), at(0.3, "repeat"))
    np.testing.assert_array_equal(at(-0.7, "repeat"), at(0.3, "repeat"))
    np.testing.assert_array_equal(at(1.3, "mirror"), at(0.7, "mirror"))
    np.testing.assert_array_equal(at(-0.3, "mirror"), at(0.3, "mirror"))
    np.testing.assert_array_equal(at(2.3, "mirror"), at(0.3, "mirror"))
    np.testing.assert_array_equal(at(-5.0, "clamp"), img[2, 0])
    np.testing.assert_array_equal(at(7.0, "clamp"), img[2, 3])
    np.testing.assert_array_equal(at(1.0, "clip"), img[2, 3])  # the edge itself is inside
    np.testing.assert_array_equal(at(1.0001, "clip"), np.zeros(4))
    np.testing.assert_array_equal(at(-0.0001, "clip"), np.zeros(4))
    b = sample(pyr, np.array([[0.5, 1.5]]), filter="trilinear", wrap="clip",
               border=(0.1, 0.2, 0.3, 0.4))
    np.testing.assert_allclose(b[0], [0.1, 0.2, 0.3, 0.4], atol=1e-7)
    per_axis = sample(pyr, np.array([[1.3, -0.2]]), filter="nearest", wrap=("repeat", "clamp"))
    np.testing.assert_array_equal(per_axis[0], img[3, 1])


@pytest.mark.parametrize("filt", ["nearest", "bilinear", "trilinear", "anisotropic"])
def test_nonfinite_uv_and_footprint_are_safe(filt):
    pyr = build_pyramid(rgba(8, 8))
    uv = np.array([[np.nan, 0.5], [0.5, np.inf], [-np.inf, 0.2], [0.3, 0.3]])
    dx = np.array([[np.nan, 0], [0.1, 0], [0, 0], [np.inf, np.nan]])
    got = sample(pyr, uv, dx, dx, filter=filt, border=(0.5, 0.5, 0.5, 1.0))
    assert np.isfinite(got).all()
    np.testing.assert_array_equal(got[:3], np.tile([0.5, 0.5, 0.5, 1.0], (3, 1)))


def test_large_repeat_coordinates_keep_precision():
    img = rgba(64, 64, seed=7)
    pyr = build_pyramid(img)
    uv = RNG.random((500, 2))
    far = uv + np.array([1e6, -1e6])
    for filt in ("bilinear", "trilinear", "anisotropic"):
        a = sample(pyr, uv, filter=filt)
        b = sample(pyr, far, filter=filt)
        np.testing.assert_allclose(a, b, atol=1e-4)


# -- MIP selection ------------------------------------------------------------------------

def level_marked_pyramid(w, h):
    levels = [np.full((lh, lw, 4), float(k), np.float32)
              for k, (lw, lh) in enumerate(level_sizes(w, h))]
    return MipPyramid.from_levels(levels)


def test_trilinear_level_follows_footprint():
    pyr = level_marked_pyramid(64, 64)  # 7 levels, level k has value k
    texel = 1.0 / 64
    n = 9
    uv = np.full((n, 2), 0.5)
    texels = np.array([0.0, 0.5, 1.0, 2.0, 4.0, 2 ** 2.5, 32.0, 64.0, 4096.0])
    dx = np.stack([texels * texel, np.zeros(n)], 1)
    got = sample(pyr, uv, dx, np.zeros((n, 2)), filter="trilinear")[:, 0]
    expect = np.clip(np.log2(np.maximum(texels, 1e-30)), 0, 6)
    np.testing.assert_allclose(got, expect, atol=1e-5)
    # the longer of the two axes decides, in texels of each axis
    got = sample(pyr, uv[:1], [[0.0, 2 * texel]], [[8 * texel, 0.0]], filter="trilinear")
    np.testing.assert_allclose(got[0, 0], 3.0, atol=1e-5)


def test_nonsquare_footprint_is_measured_per_axis():
    pyr = level_marked_pyramid(256, 16)
    got = sample(pyr, [[0.5, 0.5]], [[0.0, 4 / 16]], [[0.0, 0.0]], filter="trilinear")
    np.testing.assert_allclose(got[0, 0], 2.0, atol=1e-5)  # 4 texels along v


def test_anisotropic_level_and_probe_count():
    pyr = level_marked_pyramid(256, 256)
    t = 1.0 / 256
    uv = np.full((4, 2), 0.5)
    dx = np.array([[8 * t, 0], [64 * t, 0], [8 * t, 8 * t], [0, 5.6 * t]])
    dy = np.array([[0, t], [0, t], [-t, t], [4.2 * t, 0]])
    got = sample(pyr, uv, dx, dy, filter="anisotropic", max_aniso=16)[:, 0]
    # 8:1 -> 8 probes at lod 0; 64:1 capped at 16 probes, lod log2(64/16) = 2;
    # |major| = 8*sqrt2, |minor| = sqrt2 -> lod log2(sqrt2) = 0.5; 5.6 x 4.2: 2 probes at
    # the minor axis' lod log2(4.2), not log2(5.6 / 2) (which would under-filter)
    np.testing.assert_allclose(got, [0.0, 2.0, 0.5, np.log2(4.2)], atol=1e-5)
    tri = sample(pyr, uv, dx, dy, filter="trilinear")[:, 0]
    np.testing.assert_allclose(tri, [3.0, 6.0, 3.5, np.log2(5.6)], atol=1e-5)


def test_anisotropic_probes_average_along_major_axis():
    img = np.zeros((1, 64, 4), np.float32)
    img[0, :, 0] = np.arange(64) % 2  # stripes along u
    pyr = build_pyramid(img)
    uv = np.array([[0.5, 0.5]])
    got = sample(pyr, uv, [[8 / 64, 0]], [[0, 1 / 64]], filter="anisotropic")[0, 0]
    # footprint 8 x 1 texels: 8 level-0 probes spread over the 8 texels along u
    offs = ((np.arange(8) + 0.5) / 8 - 0.5) * (8 / 64)
    ref = bilinear_oracle(img, np.stack([0.5 + offs, np.full(8, 0.5)], 1))[:, 0].mean()
    np.testing.assert_allclose(got, ref, atol=1e-6)


# -- pyramids ---------------------------------------------------------------------------

@pytest.mark.parametrize("shape", [(1, 1), (1, 9), (7, 1), (5, 3), (6, 10), (17, 31), (32, 32)])
def test_pyramid_levels_are_exact_area_averages(shape):
    img = rgba(*shape, seed=11)
    pyr = build_pyramid(img)
    assert (pyr.width, pyr.height) == (shape[1], shape[0])
    assert (int(pyr.widths[-1]), int(pyr.heights[-1])) == (1, 1)
    prev = img.astype(np.float64)
    for k in range(1, pyr.levels):
        h, w = int(pyr.heights[k]), int(pyr.widths[k])
        ref = area_downsample(np.moveaxis(area_downsample(prev, h), 1, 0), w)
        ref = np.moveaxis(ref, 0, 1)
        np.testing.assert_allclose(pyr.level(k), ref, atol=3e-6)
        np.testing.assert_allclose(pyr.level(k).mean(axis=(0, 1)), img.mean(axis=(0, 1)),
                                   atol=3e-6)
        prev = ref


def total_texels(w, h):
    return sum(a * b for a, b in level_sizes(w, h))


def test_pyramid_storage_bound():
    for n in list(range(1, 70)) + [255, 256, 257, 1000, 1023, 2048]:
        assert total_texels(n, n) <= 4 / 3 * n * n
    for w in range(1, 80):
        for h in range(1, 80):
            m = min(w, h)
            assert total_texels(w, h) <= (4 / 3 + 2 / (3 * m * m)) * w * h + 1e-9
    pyr = build_pyramid(rgba(100, 100))
    assert pyr.data.size <= 4 / 3 * 100 * 100 * 4
    assert pyr.data.dtype == np.float32 and pyr.offsets[-1] == pyr.data.size


@pytest.mark.parametrize("filt", ["nearest", "bilinear", "trilinear", "anisotropic"])
@pytest.mark.parametrize("mode", ["repeat", "clamp", "mirror"])
def test_one_by_one_and_strip_images(filt, mode):
    one = rgba(1, 1, seed=2)
    uv = RNG.uniform(-3, 3, (50, 2))
    dx = RNG.uniform(-0.5, 0.5, (50, 2))
    got = sample(build_pyramid(one), uv, dx, dx[:, ::-1], filter=filt, wrap=mode)
    np.testing.assert_allclose(got, np.broadcast_to(one[0, 0], got.shape), atol=1e-6)
    strip = rgba(1, 16, seed=4)  # 1 row: v must not matter
    pyr = build_pyramid(strip)
    a = sample(pyr, np.stack([uv[:, 0], np.full(50, 0.1)], 1), filter=filt, wrap=mode)
    b = sample(pyr, np.stack([uv[:, 0], np.full(50, 0.9)], 1), filter=filt, wrap=mode)
    np.testing.assert_allclose(a, b, atol=1e-6)


# -- minification quality ---------------------------------------------------------------

def receding_plane(width, height, sub=1, seed=0):
    """uv and analytic footprints of a ground plane seen by a pinhole camera 1 unit above it
    (horizon 4 rows above the top edge); ``sub`` > 1 returns sub x sub jittered subpixel uvs
    per pixel (pixel-major) for a supersampled reference."""
    f, yh, tiles = 0.8 * width, -4.0, 0.5
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float64)
    if sub > 1:
        j = np.random.default_rng(seed).random((height, width, sub, sub, 2))
        grid = (np.arange(sub)[:, None] + j[..., 0]) / sub, (np.arange(sub)[None, :]
                                                              + j[..., 1]) / sub
        ys = ys[:, :, None, None] + grid[0]
        xs = xs[:, :, None, None] + grid[1]
    else:
        ys, xs = ys + 0.5, xs + 0.5
    sy = (ys - yh) / f
    sx = (xs - width / 2) / f
    uv = np.stack([sx / sy * tiles, 1.0 / sy * tiles], -1).reshape(-1, 2)
    if sub > 1:
        return uv
    dudx = tiles / (f * sy)
    dudy = -tiles * sx / (f * sy ** 2)
    dvdy = -tiles / (f * sy ** 2)
    duv_dx = np.stack([dudx, np.zeros_like(dudx)], -1).reshape(-1, 2)
    duv_dy = np.stack([dudy, dvdy], -1).reshape(-1, 2)
    return uv, duv_dx, duv_dy


def checker(n, check):
    ij = np.add.outer(np.arange(n) // check, np.arange(n) // check) % 2
    img = np.zeros((n, n, 4), np.float32)
    img[..., :3] = ij[..., None]
    img[..., 3] = 1.0
    return img


def test_minification_trilinear_and_anisotropic_beat_bilinear():
    w, h, sub = 96, 64, 16
    img = checker(128, 2)
    pyr = build_pyramid(img)
    uv, dx, dy = receding_plane(w, h)
    ctx = points_context(uv, np.zeros((uv.shape[0], 3)), duv_dx=dx, duv_dy=dy)
    ref = bilinear_oracle(img[..., :1], receding_plane(w, h, sub)).reshape(-1, sub * sub)
    ref = ref.mean(axis=1)
    rmse = {}
    for filt in ("bilinear", "trilinear", "anisotropic"):
        got = sample(pyr, ctx.uv, ctx.duv_dx, ctx.duv_dy, filter=filt)[:, 0]
        rmse[filt] = float(np.sqrt(np.mean((got - ref) ** 2)))
    print(f"\nreceding checker {w}x{h}, {sub * sub} spp reference: RMSE " +
          ", ".join(f"{k} {v:.4f}" for k, v in rmse.items()) +
          f"; bilinear/trilinear = {rmse['bilinear'] / rmse['trilinear']:.2f}x, "
          f"trilinear/anisotropic = {rmse['trilinear'] / rmse['anisotropic']:.2f}x")
    assert rmse["trilinear"] * 3.0 <= rmse["bilinear"]
    assert rmse["anisotropic"] < rmse["trilinear"]
