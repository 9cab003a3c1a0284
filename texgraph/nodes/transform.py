"""The shared coordinate transform of procedural nodes and the ``transform`` node.

p' = R (p * scale * scale_xyz) + offset, where R = Rz @ Ry @ Rx from ``rotation`` (degrees,
applied about x first, then y, then z). float64 throughout, so large coordinates keep their
fraction.
"""

from __future__ import annotations

import numpy as np

from texgraph.core.spec import ParamSpec

# scale_xyz, rotation and offset are ``advanced``: folded away by editors unless set
TRANSFORM_PARAMS = (
    ParamSpec(name="scale", kind="float", default=1.0,
              doc="uniform scale (frequency) applied to p", min=-1e6, max=1e6, soft_max=20.0,
              unit="1/unit"),
    ParamSpec(name="scale_xyz", kind="vector", default=(1.0, 1.0, 1.0), doc="per-axis scale",
              min=-1e6, max=1e6, advanced=True),
    ParamSpec(name="rotation", kind="vector", default=(0.0, 0.0, 0.0),
              doc="Euler rotation (x, then y, then z)", min=-360000.0, max=360000.0,
              unit="degrees", advanced=True),
    ParamSpec(name="offset", kind="vector", default=(0.0, 0.0, 0.0),
              doc="translation added after scale and rotation", min=-1e9, max=1e9,
              unit="unit", advanced=True),
)


def rotation_matrix(degrees) -> np.ndarray:
    ax, ay, az = np.radians(np.asarray(degrees, np.float64))
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def transform_matrix(params) -> np.ndarray:
    s = params["scale"] * np.asarray(params["scale_xyz"], np.float64)
    return rotation_matrix(params["rotation"]) * s[None, :]


def apply_transform(p: np.ndarray, params) -> np.ndarray:
    """(N, 3) float64 -> (N, 3) float64. The identity returns ``p`` unchanged (no copy)."""
    m = transform_matrix(params)
    off = np.asarray(params["offset"], np.float64)
    if np.array_equal(m, np.eye(3)) and not off.any():
        return p
    return p @ m.T + off


def footprint_scale(params) -> float:
    """How much the transform stretches lengths at most (the footprint multiplier)."""
    return float(np.max(np.abs(params["scale"] * np.asarray(params["scale_xyz"]))))
