"""Files of a tiled bake: the Zarr arrays the tiles are written into, and the PNG / EXR
files assembled from them by streaming rows (never the whole image in memory).

* ``zarr``: one array per channel, ``<channel>.zarr`` (Zarr v3, float32, (H, W) or
  (H, W, 3), one chunk per tile, zstd), written by the workers: the store of record. A
  chunk write is atomic (zarr's LocalStore writes a temporary file and renames it).
* ``png``: ``<channel>.png`` encoded as ``texgraph bake`` encodes that channel
  (texgraph.images.maps.encode_channel: colour 8-bit sRGB, normal 8-bit, height and
  shininess 16-bit over the whole image's range -- a second pass over the per-tile
  min/max the workers report), so its pixels equal a whole bake's PNG.
* ``png16``: ``<channel>.16.png``, 16 bits for every channel (colour sRGB-encoded, data
  linear, height/shininess over their range as above, normal (N + 1) / 2).
* ``exr``: ``<channel>.exr``, float32 linear scanlines (ZIP), through OpenEXR's bindings;
  scanline, not tiled, because those bindings write tiled files only from a whole in-memory
  image, which is what this writer avoids.

Assembly reads ``BAND`` rows (or a tile's height if smaller) at a time and converts them in
strips of ``STRIP`` rows: the client holds about W x 1024 x 12 bytes (an RGB float32 band,
192 MiB at W = 16384) plus zarr's decode buffers at a time.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from texgraph.core.channels import CHANNELS
from texgraph.images.imagecodec import png_codes
from texgraph.images.maps import encode_channel

FORMATS = ("zarr", "png", "png16", "exr")
STRIP = 64  # rows converted at once (float64 temporaries of a few W x 64 x 3)
BAND = 1024  # rows read from Zarr at once (W x 1024 x 12 bytes for RGB float32)
SUFFIX = {"png": ".png", "png16": ".16.png", "exr": ".exr"}


def create_arrays(folder: Path, job, tile: int, overwrite: bool) -> None:
    """The empty (NaN-filled) Zarr array of every channel; kept as they are when resuming."""
    import zarr

    for ch in job.channels:
        path = folder / f"{ch}.zarr"
        if path.exists() and not overwrite:
            continue
        shape = job.shape(ch)
        zarr.create_array(store=str(path), shape=shape, chunks=(tile, tile) + shape[2:],
                          dtype="float32", fill_value=float("nan"), overwrite=True,
                          attributes={"texgraph_channel": ch, "texgraph_job": job.describe()})


def read_tile(folder: Path, channel: str, tile) -> np.ndarray:
    import zarr

    z = zarr.open_array(str(folder / f"{channel}.zarr"), mode="r")
    return z[tile.y0:tile.y0 + tile.h, tile.x0:tile.x0 + tile.w]


def _bands(folder: Path, channel: str, tile: int):
    """The channel's rows top to bottom in strips of STRIP rows, read BAND rows at a time
    (a tile's height if smaller: a chunk row is then decoded once per band)."""
    import zarr

    z = zarr.open_array(str(folder / f"{channel}.zarr"), mode="r")
    rows = min(tile, BAND)
    buf = np.empty((rows,) + z.shape[1:], np.float32)  # reused: one band in memory
    for y in range(0, z.shape[0], rows):
        h = min(rows, z.shape[0] - y)
        for x in range(0, z.shape[1], tile):  # chunk by chunk: one decoded chunk at a time
            buf[:h, x:x + tile] = z[y:y + h, x:x + tile]
        for s in range(0, h, STRIP):
            yield buf[s:min(s + STRIP, h)]


def _png_form(channel: str, fmt: str, value_range):
    """(to_codes(strip) -> codes, bits, srgb, manifest entry) of a channel's PNG."""
    sample = np.zeros((1, 1, 3) if CHANNELS[channel].socket != "float" else (1, 1), np.float32)
    _, bits, srgb, entry = encode_channel(channel, sample, value_range)
    if fmt == "png16":
        bits = 16
        entry = {**entry, "bits": 16}

    def to_codes(strip):
        pixels = encode_channel(channel, strip, value_range)[0]
        return png_codes(pixels, bits, srgb)

    return to_codes, bits, srgb, entry


def write_png(folder: Path, channel: str, shape, tile: int, fmt: str, value_range) -> dict:
    from texgraph.images.pngstream import PNGStripWriter

    to_codes, bits, srgb, entry = _png_form(channel, fmt, value_range)
    path = folder / f"{channel}{SUFFIX[fmt]}"
    nch = shape[2] if len(shape) == 3 else 1
    with PNGStripWriter(path, shape[1], shape[0], nch, bits, srgb) as writer:
        for strip in _bands(folder, channel, tile):
            writer.write(to_codes(strip))
    return {**entry, "file": path.name}


def write_exr(folder: Path, channel: str, shape, tile: int) -> dict:
    import Imath
    import OpenEXR

    from texgraph.core.fileio import atomic_path

    names = "RGB" if len(shape) == 3 else "Y"
    header = OpenEXR.Header(shape[1], shape[0])
    header["channels"] = {c: Imath.Channel(Imath.PixelType(Imath.PixelType.FLOAT))
                          for c in names}
    header["compression"] = Imath.Compression(Imath.Compression.ZIP_COMPRESSION)
    path = folder / f"{channel}.exr"
    with atomic_path(path) as tmp:  # the bindings write to a file name
        out = OpenEXR.OutputFile(str(tmp), header)
        try:
            for strip in _bands(folder, channel, tile):
                planes = strip if strip.ndim == 3 else strip[..., None]
                out.writePixels({c: np.ascontiguousarray(planes[..., i]).tobytes()
                                 for i, c in enumerate(names)}, planes.shape[0])
        finally:
            out.close()
    return {"file": path.name, "encoding": "linear float32", "channels": names}


def check_formats(formats) -> tuple[str, ...]:
    """The formats, validated (zarr always included); ScaleError-worthy ValueError text."""
    out = ["zarr"]
    for f in formats:
        if f not in FORMATS:
            raise ValueError(f"unknown output format {f!r}; formats are {', '.join(FORMATS)}")
        if f not in out:
            out.append(f)
    if "exr" in out:
        try:
            import Imath  # noqa: F401
            import OpenEXR  # noqa: F401
        except ImportError:
            raise ValueError("the exr format needs the openexr package (pip install "
                             "'texgraph[export]')") from None
    return tuple(out)
