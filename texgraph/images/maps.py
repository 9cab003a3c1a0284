"""Baked maps as image files: how each material channel (``encode_channel``) and each node
output (``encode_output``) is encoded in a PNG -- used by ``texgraph bake`` and the service's
bake answers, so both write the same files."""

from __future__ import annotations

import numpy as np

from texgraph.core.channels import CHANNELS

# Data channels are written linear; the colour channels are written as 8-bit sRGB.
LINEAR_CHANNELS = {name for name, ch in CHANNELS.items() if ch.socket != "color"}


def encode_channel(name: str, arr: np.ndarray, value_range: tuple[float, float] | None = None
                   ) -> tuple[np.ndarray, int, bool, dict]:
    """(pixels in [0, 1], bits, srgb, manifest entry) for one baked channel.

    Colour channels: 8-bit sRGB (emission above 1 is clipped: use --npy for HDR).
    normal: 8-bit (N + 1) / 2. height and shininess: 16-bit linear over the stated range
    (value = offset + pixel * scale): height's min .. max, shininess's 0 .. max, of ``arr``
    or, for a strip of a larger image, the whole image's ``value_range`` = (min, max).
    opacity, reflectivity: 8-bit linear.
    """
    if name == "normal":
        return (arr + 1.0) * 0.5, 8, False, {"encoding": "(N+1)/2", "bits": 8}
    if name in ("height", "shininess"):
        lo, hi = value_range if value_range is not None else (float(arr.min()),
                                                              float(arr.max()))
        lo = float(lo) if name == "height" else 0.0
        hi = float(hi)
        span = hi - lo if hi > lo else 1.0
        return ((arr - lo) / span, 16, False,
                {"encoding": "linear", "bits": 16, "offset": lo, "scale": span})
    if name in LINEAR_CHANNELS:
        return arr, 8, False, {"encoding": "linear", "bits": 8}
    return arr, 8, True, {"encoding": "srgb", "bits": 8}


def encode_output(socket: str, arr: np.ndarray) -> tuple[np.ndarray, int, bool, dict]:
    """As ``encode_channel``, for a node output of ``socket`` (a per-node bake): colour 8-bit
    sRGB (values above 1 clipped: use npy for HDR), float and vector 16-bit linear over their
    range (value = offset + pixel * scale, one range for the three vector components)."""
    if socket == "color":
        return arr, 8, True, {"encoding": "srgb", "bits": 8}
    lo, hi = float(arr.min()), float(arr.max())
    span = hi - lo if hi > lo else 1.0
    return ((arr - lo) / span, 16, False,
            {"encoding": "linear", "bits": 16, "offset": lo, "scale": span})
