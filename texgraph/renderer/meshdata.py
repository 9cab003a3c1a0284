"""The triangle mesh the renderer previews on: plain arrays, independent of the file format.

Conventions: object space, right-handed, y up (glTF's; OBJ and PLY files are taken as they
are). Per-vertex attributes are already split at uv / normal seams (a vertex has one uv, one
normal, one tangent), so every attribute is indexed by ``faces``. uv follows texgraph's
convention, v up (glTF's texcoord t = 1 - v is converted on load). ``tangents`` are
(x, y, z, w): T = xyz along +u, bitangent B = w * (N x T) along +v (glTF's / MikkTSpace's
rule). ``digest`` identifies the content (geometry-pass and cache keys use it, never the
arrays).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class MeshError(ValueError):
    """A mesh that cannot be previewed; the message names the file and what is wrong."""


@dataclass(frozen=True, eq=False)
class MeshData:
    name: str                      # the source as given (file name, "data:" URI shortened)
    digest: str                    # content hash (sha256 hex of the file bytes + options)
    positions: np.ndarray          # (V, 3) float64, finite
    faces: np.ndarray              # (F, 3) int32, every index < V, no degenerate triangle
    uv: np.ndarray | None          # (V, 2) float64, v up; None: the file has none
    normals: np.ndarray | None     # (V, 3) float64 unit; None: the file has none (flat shading)
    tangents: np.ndarray | None    # (V, 4) float64, w = +-1; file tangents or generated
    tangent_source: str = "none"   # "file", "mikktspace" (generated from uv) or "none"
    scale: float = 1.0             # the normalize factor applied (1: the file's own units)
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # subtracted before scaling

    @property
    def n_vertices(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_triangles(self) -> int:
        return int(self.faces.shape[0])

    @property
    def nbytes(self) -> int:
        arrays = (self.positions, self.faces, self.uv, self.normals, self.tangents)
        return int(sum(a.nbytes for a in arrays if a is not None))
