"""Array helpers of graph evaluation: socket conversions, literals over n samples, and the
finite-value guard every node result passes (no NaN or Inf leaves the engine)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from texgraph.core.channels import LUMA
from texgraph.kernels.lowlevel import readonly
from texgraph.kernels.parallel import run
from texgraph.kernels.pointwise import COUNT_CHUNK, copy_flat, count_bad

FLOAT_LIMIT = np.float32(1e30)


def convert(value: np.ndarray, src: str, dst: str) -> np.ndarray:
    """Socket conversion: float -> color/vector broadcast; color -> float luminance (Rec. 709
    weights 0.2126, 0.7152, 0.0722 on linear RGB)."""
    if src == dst:
        return value
    if src == "float" and dst in ("color", "vector"):
        dtype = np.float32 if dst == "color" else np.float64
        return np.repeat(value.astype(dtype)[:, None], 3, axis=1)
    if src == "color" and dst == "float":
        return np.asarray(value @ LUMA, np.float32)
    raise TypeError(f"no conversion from {src} to {dst}")


def literal_array(value: float | Sequence[float], socket: str, n: int) -> np.ndarray:
    """A literal broadcast over n samples (a single number fills all three components)."""
    if socket == "float":
        return np.full(n, value, np.float32)
    dtype = np.float32 if socket == "color" else np.float64
    return np.tile(np.broadcast_to(np.asarray(value, dtype), (3,)), (n, 1))


def sanitize(arr: np.ndarray) -> tuple[np.ndarray, int]:
    """Replace NaN by 0 and clamp to +-1e30; returns (array, number of values changed)."""
    if arr.dtype.kind != "f":
        return arr, 0
    flat = arr.reshape(-1) if arr.flags.c_contiguous else None
    if flat is not None and arr.dtype in (np.float32, np.float64):
        counts = np.zeros(max(1, -(-flat.shape[0] // COUNT_CHUNK)), np.int64)
        run(count_bad, counts.shape[0], readonly(flat), arr.dtype.type(FLOAT_LIMIT), counts,
            min_chunk=1)
        count = int(counts.sum())
    else:
        count = int((~np.isfinite(arr) | (np.abs(arr) > FLOAT_LIMIT)).sum())
    if count:
        arr = np.nan_to_num(arr, nan=0.0, posinf=float(FLOAT_LIMIT), neginf=-float(FLOAT_LIMIT))
        np.clip(arr, -FLOAT_LIMIT, FLOAT_LIMIT, out=arr)
    return arr, count


def private_copy(a: np.ndarray) -> np.ndarray:
    """A writable C-contiguous float32 copy of ``a``, made by threads (parallel.run)."""
    src = np.ascontiguousarray(a, np.float32)
    out = np.empty(src.shape, np.float32)
    run(copy_flat, src.size, readonly(src.reshape(-1)), out.reshape(-1))
    return out
