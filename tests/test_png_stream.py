"""PNG writing: the filter kernel (texgraph.kernels.pngfilter.filter_rows) against a NumPy
statement of the same heuristic, and the strip writer (texgraph.images.pngstream) against
the one-shot encoder and Pillow's decoder."""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from texgraph.images import png16
from texgraph.images.imagecodec import decode_codes, encode_png, png_codes
from texgraph.images.pngstream import PNGStripWriter


def numpy_filter(rows: np.ndarray, bpp: int, prev: np.ndarray | None = None) -> np.ndarray:
    """PNG spec 12.8: per row the filter whose signed bytes have the least sum |.|."""
    full = rows if prev is None else np.concatenate([prev[None, :], rows])
    x = full.astype(np.int16)
    a = np.zeros_like(x)
    a[:, bpp:] = x[:, :-bpp]
    b = np.zeros_like(x)
    b[1:] = x[:-1]
    c = np.zeros_like(x)
    c[1:, bpp:] = x[:-1, :-bpp]
    p = a + b - c
    pa, pb, pc = np.abs(p - a), np.abs(p - b), np.abs(p - c)
    paeth = np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))
    cands = np.stack([x, x - a, x - b, x - ((a + b) >> 1), x - paeth]) & 255
    signed = np.where(cands > 127, 256 - cands, cands)
    best = np.argmin(signed.sum(axis=2), axis=0)
    chosen = np.take_along_axis(cands, best[None, :, None], axis=0)[0].astype(np.uint8)
    out = np.concatenate([best.astype(np.uint8)[:, None], chosen], axis=1)
    return out if prev is None else out[1:]


@pytest.mark.parametrize("bpp", [1, 2, 3, 4, 6, 8])
def test_filter_kernel_matches_the_numpy_statement(bpp):
    rng = np.random.default_rng(bpp)
    smooth = np.cumsum(rng.integers(0, 3, (70, 40 * bpp)), axis=1).astype(np.uint8)
    noisy = rng.integers(0, 256, (70, 40 * bpp), dtype=np.uint8)
    flat = np.full((5, 3 * bpp), 9, np.uint8)
    for rows in (smooth, noisy, flat, noisy[:1]):
        got = png16._filter_rows(rows, bpp)
        assert np.array_equal(got, numpy_filter(rows, bpp))
        assert set(np.unique(got[:, 0])) <= set(range(5))
        prev = rows[-1][::-1].copy()
        assert np.array_equal(png16._filter_rows(rows, bpp, prev), numpy_filter(rows, bpp, prev))
    tall = rng.integers(0, 256, (3000, 9 * bpp), dtype=np.uint8)  # split over threads
    assert np.array_equal(png16._filter_rows(tall, bpp), numpy_filter(tall, bpp))


@pytest.mark.parametrize("bits,srgb,nch", [(8, True, 3), (16, False, 3), (16, False, 1),
                                           (8, False, 4)])
def test_strips_give_the_one_shot_pixels(tmp_path, bits, srgb, nch):
    rng = np.random.default_rng(bits + nch)
    img = rng.random((211, 97, nch)).astype(np.float32)
    codes = png_codes(img, bits, srgb)
    path = tmp_path / "s.png"
    with PNGStripWriter(path, 97, 211, nch, bits, srgb) as w:
        y = 0
        for h in (1, 64, 13, 100, 33):
            w.write(codes[y:y + h])
            y += h
    data = path.read_bytes()
    assert np.array_equal(decode_codes(data, 1 << 30, 1 << 30)[0],
                          decode_codes(encode_png(img, bits, srgb), 1 << 30, 1 << 30)[0])
    if bits == 8:  # an independent decoder
        pil = np.asarray(Image.open(io.BytesIO(data)))
        assert np.array_equal(pil.reshape(codes.shape), codes)
    assert (b"sRGB" in data[:64]) == srgb


def test_incomplete_or_failed_strips_leave_no_file(tmp_path):
    path = tmp_path / "x.png"
    with pytest.raises(ValueError, match="5 of 10 rows"):
        with PNGStripWriter(path, 4, 10, 3, 8, True) as w:
            w.write(np.zeros((5, 4, 3), np.uint8))
    with pytest.raises(ValueError, match="expected uint8 rows"):
        with PNGStripWriter(path, 4, 10, 3, 8, True) as w:
            w.write(np.zeros((5, 4, 3), np.uint16))
    with pytest.raises(ValueError, match="exceed the height"):
        with PNGStripWriter(path, 4, 2, 3, 8, True) as w:
            w.write(np.zeros((3, 4, 3), np.uint8))
    assert list(tmp_path.iterdir()) == []
