"""Image decoding/encoding, colour transfer, sources and limits (texgraph.images.imageio)."""

from __future__ import annotations

import base64
import io
import os
import struct
import zlib

import numpy as np
import pytest
from PIL import Image

from texgraph.core import diagnostics
from texgraph.images import imageio
from texgraph.images.imageio import ImageError

RNG = np.random.default_rng(99)


# -- an independent minimal PNG writer (filter 0 only), for files Pillow cannot write ----------

def raw_png(codes: np.ndarray, ctype: int, interlace: bool = False, extra=b"") -> bytes:
    """PNG bytes of uint16 (H, W, C) codes with every row stored unfiltered."""
    h, w = codes.shape[:2]
    be = codes.astype(">u2")
    if interlace:
        passes = [(0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4), (0, 2, 2, 4),
                  (1, 0, 2, 2), (0, 1, 1, 2)]
        subs = [be[y0::dy, x0::dx] for x0, y0, dx, dy in passes]
    else:
        subs = [be]
    stream = b"".join(b"\x00" + row.tobytes() for sub in subs if sub.size for row in sub)

    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(
            ">I", zlib.crc32(kind + body))

    ihdr = struct.pack(">IIBBBBB", w, h, 16, ctype, 0, 0, int(interlace))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + extra
            + chunk(b"IDAT", zlib.compress(stream)) + chunk(b"IEND", b""))


def pil_bytes(im: Image.Image, fmt="PNG", **kw) -> bytes:
    buf = io.BytesIO()
    im.save(buf, fmt, **kw)
    return buf.getvalue()


def filter_types(png: bytes, stride: int) -> set[int]:
    """Filter bytes used by a non-interlaced PNG (first IDAT stream)."""
    idat, pos = b"", 8
    while pos < len(png):
        n, kind = struct.unpack(">I4s", png[pos:pos + 8])
        if kind == b"IDAT":
            idat += png[pos + 8:pos + 8 + n]
        pos += 12 + n
    raw = zlib.decompress(idat)
    return set(raw[::stride + 1])


# -- sRGB -------------------------------------------------------------------------------

def test_srgb_transfer_matches_iec_61966_2_1():
    c = np.array([0.0, 0.02, 0.04045, 0.5, 1.0])
    expect = [0.0, 0.02 / 12.92, 0.04045 / 12.92, ((0.5 + 0.055) / 1.055) ** 2.4, 1.0]
    np.testing.assert_allclose(imageio.srgb_to_linear(c), expect, rtol=1e-12)
    np.testing.assert_allclose(imageio.srgb_to_linear(0.5), 0.214041140, rtol=1e-8)
    lin = np.array([0.0, 0.001, 0.0031308, 0.214041140482232, 1.0])
    np.testing.assert_allclose(imageio.linear_to_srgb(lin),
                               [0.0, 0.01292, 0.0031308 * 12.92, 0.5, 1.0], rtol=1e-8)
    x = np.linspace(0, 1, 100001)
    # the standard's two pieces miss each other by ~3e-8 at the breakpoint (0.04045 / 12.92
    # is not exactly 0.0031308), so the round trip is exact only up to that gap
    np.testing.assert_allclose(imageio.linear_to_srgb(imageio.srgb_to_linear(x)), x,
                               atol=5e-8)
    odd = imageio.srgb_to_linear(np.array([np.nan, np.inf, -np.inf, -0.5]))
    assert np.isfinite(odd).all() and odd[0] == 0.0 and odd[1] == 1.0
    assert imageio.srgb_to_linear(np.float32(0.5)).dtype == np.float32


def test_srgb8_round_trip_is_exact_for_all_codes():
    codes = np.arange(256)
    lin = imageio.SRGB8_TO_LINEAR
    assert lin.dtype == np.float32
    np.testing.assert_array_equal(imageio.linear_to_srgb8(lin), codes)
    formula = np.rint(imageio.linear_to_srgb(imageio.srgb_to_linear(codes / 255.0)) * 255)
    np.testing.assert_array_equal(formula, codes)
    # through a file: linear -> 8-bit sRGB PNG -> codes (read by Pillow) -> linear
    png = imageio.encode_png(np.repeat(lin[None, :], 2, axis=0), bits=8, srgb=True)
    np.testing.assert_array_equal(np.asarray(Image.open(io.BytesIO(png)))[0], codes)
    img = imageio.load_image(imageio.encode_data_uri(png), "srgb")
    np.testing.assert_array_equal(img.pixels[0, :, 0], lin)


# -- decoding ---------------------------------------------------------------------------

@pytest.mark.parametrize("mode", ["L", "LA", "RGB", "RGBA"])
def test_8bit_png_matches_pillow(mode):
    nch = len(mode)
    arr = RNG.integers(0, 256, (9, 13, nch), dtype=np.uint8)
    im = Image.fromarray(arr[..., 0] if nch == 1 else arr, mode)
    got, info = imageio.decode_image(pil_bytes(im))
    assert info == {"format": "png", "width": 13, "height": 9, "channels": nch, "bits": 8}
    np.testing.assert_array_equal(np.rint(got * 255).astype(np.uint8), arr)


def test_palette_png_with_and_without_transparency():
    idx = RNG.integers(0, 4, (6, 5), dtype=np.uint8)
    pal = [10, 20, 30, 200, 100, 50, 0, 255, 0, 7, 8, 9]
    im = Image.fromarray(idx, "P")
    im.putpalette(pal)
    colours = np.array(pal, np.uint8).reshape(4, 3)
    got, info = imageio.decode_image(pil_bytes(im))
    assert info["channels"] == 3
    np.testing.assert_array_equal(np.rint(got * 255), colours[idx])
    got, info = imageio.decode_image(pil_bytes(im, transparency=bytes([255, 0, 128, 255])))
    assert info["channels"] == 4
    np.testing.assert_array_equal(np.rint(got[..., 3] * 255), np.array([255, 0, 128, 255])[idx])


@pytest.mark.parametrize("ctype,nch", [(0, 1), (4, 2), (2, 3), (6, 4)])
@pytest.mark.parametrize("interlace", [False, True])
def test_16bit_png_keeps_full_precision(ctype, nch, interlace):
    codes = RNG.integers(0, 65536, (11, 10, nch), dtype=np.uint16)
    codes[0, 0] = 0x1234
    codes[0, 1] = 0x1235  # differ only in the low byte
    got, info = imageio.decode_image(raw_png(codes, ctype, interlace))
    assert info["bits"] == 16 and info["channels"] == nch
    np.testing.assert_array_equal(np.rint(got.astype(np.float64) * 65535), codes)
    assert got[0, 0, 0] != got[0, 1, 0]


def test_16bit_decoder_handles_pillows_filtered_grey():
    codes = (np.add.outer(np.arange(40), np.arange(50)) * 600 + 7).astype(np.uint16)
    png = pil_bytes(Image.fromarray(codes))  # Pillow writes 16-bit grey with row filters
    assert len(filter_types(png, 2 * 50)) > 1
    got, _ = imageio.decode_image(png)
    np.testing.assert_array_equal(np.rint(got[..., 0] * 65535), codes)


@pytest.mark.parametrize("nch", [2, 3, 4])
def test_16bit_writer_is_readable_by_pillow(nch):
    smooth = np.linspace(0, 1, 37 * 23 * nch).reshape(37, 23, nch) ** 1.7
    noisy = RNG.random((37, 23, nch))
    for arr in (smooth, noisy):
        png = imageio.encode_png(arr, bits=16, srgb=False)
        codes = np.rint(arr * 65535).astype(np.uint16)
        # Pillow keeps the high byte of 16-bit colour PNGs: an independent decoder check
        high = np.asarray(Image.open(io.BytesIO(png)))
        if nch == 2:  # Pillow opens 16-bit grey+alpha as RGBA (grey, grey, grey, alpha)
            high = high[..., [0, 3]]
        np.testing.assert_array_equal(high, (codes >> 8).astype(np.uint8))
        got, _ = imageio.decode_image(png)
        np.testing.assert_array_equal(np.rint(got * 65535), codes)
    assert len(filter_types(imageio.encode_png(smooth, 16, False), 23 * nch * 2)) > 1


def test_jpeg_decodes_close_to_source():
    arr = np.zeros((16, 16, 3), np.uint8)
    arr[:, :, 0] = 200
    arr[:, :, 2] = np.arange(16)[None, :] * 10
    jpeg = pil_bytes(Image.fromarray(arr), "JPEG", quality=95)
    got, info = imageio.decode_image(jpeg)
    assert info["format"] == "jpeg" and info["channels"] == 3
    assert np.abs(got * 255 - arr).max() < 12
    grey = pil_bytes(Image.fromarray(arr[..., 0]), "JPEG")
    assert imageio.decode_image(grey)[1]["channels"] == 1


def test_corrupt_and_unknown_data_rejected():
    png = pil_bytes(Image.fromarray(RNG.integers(0, 255, (20, 20), dtype=np.uint8)))
    for bad in (png[: len(png) // 2], b"GIF89a....", b"", png[:40] + b"x" + png[41:]):
        with pytest.raises(ImageError):
            imageio.decode_image(bad)
    r16 = raw_png(RNG.integers(0, 65535, (8, 8, 3), dtype=np.uint16), 2)
    with pytest.raises(ImageError, match="truncated|CRC"):
        imageio.decode_image(r16[:-20])


def test_load_image_decodes_srgb_colour_but_never_alpha():
    arr = np.zeros((2, 3, 4), np.uint8)
    arr[..., :3] = [[[10, 128, 255]]]
    arr[..., 3] = 128
    uri = imageio.encode_data_uri(pil_bytes(Image.fromarray(arr, "RGBA")))
    img = imageio.load_image(uri, "srgb")
    np.testing.assert_array_equal(img.pixels[0, 0, :3], imageio.SRGB8_TO_LINEAR[[10, 128, 255]])
    assert img.pixels[0, 0, 3] == np.float32(128 / 255)
    lin = imageio.load_image(uri, "linear")
    np.testing.assert_allclose(lin.pixels[0, 0], np.array([10, 128, 255, 128]) / 255, rtol=1e-6)
    grey = imageio.load_image(imageio.encode_data_uri(pil_bytes(Image.fromarray(arr[..., 1]))))
    assert grey.channels == 1 and (grey.pixels[..., 3] == 1).all()
    np.testing.assert_array_equal(grey.pixels[0, 0, :3], imageio.SRGB8_TO_LINEAR[128])


# -- encoding / saving --------------------------------------------------------------------

def test_save_png_16bit_linear_round_trip(tmp_path):
    codes = np.array([[0x0100, 0x0101, 0xFFFE], [0x0000, 0x7FFF, 0x8000]], np.uint16)
    values = codes / 65535.0
    path = imageio.save_png(tmp_path / "data.png", values, bits=16, srgb=False)
    with imageio.using_image_root(tmp_path):
        img = imageio.load_image("data.png", "linear")
    assert img.bits == 16
    np.testing.assert_array_equal(np.rint(img.pixels[..., 0] * 65535.0), codes)
    assert Image.open(path).mode == "I;16"


def test_save_png_clamps_and_is_nan_safe(tmp_path):
    arr = np.array([[[np.nan, -1.0, 2.0], [np.inf, 0.5, -np.inf]]])
    imageio.save_png(tmp_path / "a.png", arr, bits=8, srgb=True)
    got = np.asarray(Image.open(tmp_path / "a.png"))
    np.testing.assert_array_equal(got, [[[0, 0, 255], [255, 188, 0]]])  # sRGB(0.5) = 187.5
    with pytest.raises(ImageError):
        imageio.save_png(tmp_path / "b.png", np.zeros((2, 2, 5)))


def test_save_png_is_atomic(tmp_path, monkeypatch):
    target = tmp_path / "out.png"
    imageio.save_png(target, np.zeros((4, 4, 3)))
    before = target.read_bytes()

    def boom(src, dst):
        raise OSError("disk on fire")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        imageio.save_png(target, np.ones((4, 4, 3)))
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.png"]


def test_data_uri_round_trip():
    arr = RNG.random((5, 6, 4))
    uri = imageio.encode_data_uri(arr, bits=16, srgb=False)
    assert uri.startswith("data:image/png;base64,")
    img = imageio.load_image(uri, "linear")
    np.testing.assert_array_equal(img.pixels, (np.rint(arr * 65535) / 65535).astype(np.float32))
    jpeg = pil_bytes(Image.new("RGB", (4, 4), (9, 9, 9)), "JPEG")
    juri = imageio.encode_data_uri(jpeg)
    assert juri.startswith("data:image/jpeg;base64,")
    assert imageio.resolve_source(juri) == (jpeg, "data")
    wrapped = juri[:40] + "\n" + juri[40:]  # whitespace inside base64 is tolerated
    assert imageio.resolve_source(wrapped)[0] == jpeg
    for bad in ("data:text/plain;base64,AAAA", "data:image/png,rawbytes",
                "data:image/png;base64,@@@@"):
        with pytest.raises(ImageError):
            imageio.resolve_source(bad)


# -- sources, limits, cache ------------------------------------------------------------------

def test_file_paths_need_a_root_and_stay_inside_it(tmp_path):
    root = tmp_path / "textures"
    (root / "sub").mkdir(parents=True)
    outside = tmp_path / "secret.png"
    imageio.save_png(outside, np.zeros((2, 2)))
    imageio.save_png(root / "sub" / "ok.png", np.full((2, 2), 0.5))
    (root / "inner_link.png").symlink_to(root / "sub" / "ok.png")
    (root / "escape.png").symlink_to(outside)
    (root / "dirlink").symlink_to(tmp_path)
    with pytest.raises(ImageError, match="file paths are not allowed here, embed the image"):
        imageio.load_image("sub/ok.png")
    with imageio.using_image_root(root):
        assert imageio.load_image("sub/ok.png").width == 2
        assert imageio.load_image("inner_link.png").width == 2
        assert imageio.resolve_source("sub/ok.png")[1] == "file"
        for bad in ("../secret.png", "sub/../../secret.png", str(outside), "/etc/passwd",
                    "escape.png", "dirlink/secret.png", "sub/ok.png\x00.txt", "~/x.png",
                    "C:/x.png", "C:\\x.png", "sub\\ok.png", "file:///etc/passwd",
                    "http://example.com/x.png", "missing.png", "sub"):
            with pytest.raises(ImageError) as err:
                imageio.load_image(bad)
            assert "image source" in str(err.value)
            assert repr(bad)[:20] in str(err.value) or bad.startswith("data:")
    with imageio.using_image_root(None):
        with pytest.raises(ImageError, match="not allowed"):
            imageio.resolve_source("sub/ok.png")


def bomb_png(w, h):
    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(
            ">I", zlib.crc32(kind + body))
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0"))
            + chunk(b"IEND", b""))


def test_decompression_bombs_and_size_limits_rejected():
    for data in (bomb_png(100_000, 100_000), bomb_png(5000, 4000)):
        with pytest.raises(ImageError, match="decompression-bomb"):
            imageio.decode_image(data)
    sof = b"\xff\xd8\xff\xc0\x00\x11\x08" + struct.pack(">HH", 60000, 60000) + b"\x03" + b"\0" * 9
    with pytest.raises(ImageError, match="decompression-bomb"):
        imageio.decode_image(sof)
    png = pil_bytes(Image.new("RGB", (64, 64)))
    with pytest.raises(ImageError, match="decompression-bomb"):
        imageio.decode_image(png, max_pixels=64 * 63)
    assert imageio.decode_image(png, max_pixels=64 * 64)[0].shape == (64, 64, 3)
    with pytest.raises(ImageError, match="exceeds the limit"):
        imageio.decode_image(png, max_bytes=len(png) - 1)
    with pytest.raises(ImageError, match="exceeds the limit"):
        imageio.load_image(imageio.encode_data_uri(png), max_bytes=len(png) // 2)
    assert Image.MAX_IMAGE_PIXELS is not None and Image.MAX_IMAGE_PIXELS >= imageio.MAX_PIXELS


def test_module_limits_apply_at_call_time(monkeypatch):
    png = pil_bytes(Image.new("L", (32, 32)))
    monkeypatch.setattr(imageio, "MAX_PIXELS", 100)
    with pytest.raises(ImageError, match="decompression-bomb"):
        imageio.decode_image(png)
    uri = imageio.encode_data_uri(png)
    with pytest.raises(ImageError):
        imageio.load_image(uri)


def test_jpeg_as_linear_data_warns():
    jpeg = imageio.encode_data_uri(pil_bytes(Image.new("RGB", (8, 8), (128, 128, 255)), "JPEG"))
    with diagnostics.collect() as warnings:
        imageio.load_image(jpeg, "srgb")
    assert warnings == []
    with diagnostics.collect() as warnings:
        imageio.load_image(jpeg, "linear")
        imageio.load_image(jpeg, "linear")  # cached: still warns (once per evaluation)
    assert len(warnings) == 1
    assert "JPEG" in warnings[0] and "lossy compression corrupts data maps" in warnings[0]


def test_cache_reuses_and_notices_file_changes(tmp_path):
    imageio.clear_cache()
    imageio.save_png(tmp_path / "t.png", np.full((4, 4), 0.25), bits=16, srgb=False)
    with imageio.using_image_root(tmp_path):
        a = imageio.load_image("t.png", "linear")
        b = imageio.load_image("t.png", "linear")
        assert a is b and imageio.cache_info()["hits"] == 1
        assert imageio.load_image("t.png", "srgb") is not a
        imageio.save_png(tmp_path / "t.png", np.full((4, 4), 0.75), bits=16, srgb=False)
        c = imageio.load_image("t.png", "linear")
    assert c is not a and abs(float(c.pixels[0, 0, 0]) - 0.75) < 1e-4
    uri = imageio.encode_data_uri(np.full((3, 3), 0.5))
    same = base64.b64decode(uri.split(",")[1])
    assert imageio.load_image(uri) is imageio.load_image(imageio.encode_data_uri(same))
    info = imageio.cache_info()
    assert info["images"] >= 3 and info["bytes"] <= info["limit_bytes"]


def test_cache_is_bounded(monkeypatch):
    imageio.clear_cache()
    monkeypatch.setattr(imageio, "CACHE_BYTES", 40_000)
    for k in range(6):
        imageio.load_image(imageio.encode_data_uri(np.full((40, 40), k / 10)))
    info = imageio.cache_info()
    assert info["bytes"] <= 40_000 and info["images"] < 6


@pytest.mark.parametrize("suffix", [".gif", ".png"])
def test_save_animation(tmp_path, suffix):
    frames = [np.full((6, 5, 4), k * 60, np.uint8) for k in range(4)]
    path = imageio.save_animation(tmp_path / f"a{suffix}", frames, fps=10)
    im = Image.open(path)
    assert im.n_frames == 4 and im.size == (5, 6)
    im.seek(2)
    assert np.asarray(im.convert("RGB"))[0, 0, 0] == 120
    with pytest.raises(ImageError):
        imageio.save_animation(tmp_path / "a.bmp", frames)


def test_16bit_srgb_decoding_uses_the_exact_transfer():
    codes = RNG.integers(0, 65536, (7, 9, 4), dtype=np.uint16)
    img = imageio.load_image(imageio.encode_data_uri(raw_png(codes, 6)), "srgb")
    want = ((codes[..., :3] / 65535.0 + 0.055) / 1.055) ** 2.4
    small = codes[..., :3] / 65535.0 <= 0.04045
    want[small] = codes[..., :3][small] / 65535.0 / 12.92
    np.testing.assert_allclose(img.pixels[..., :3], want, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(img.pixels[..., 3], codes[..., 3] / 65535.0, rtol=1e-6)
