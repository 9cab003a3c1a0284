"""The bundled preview meshes, written as OBJ into examples/meshes/ (nothing downloaded):

* rounded_cube.obj: a cube with rounded edges (each face a 16 x 16 grid pushed towards the
  sphere by ``ROUND``), uv-unwrapped face by face into a 3 x 2 atlas (u right, v up) with a
  2 % margin, so every face shows the whole pattern once and the seams are real uv seams;
* shader_ball.obj: a sphere with a groove band and a flattened foot, lat-long uv (u = 0.5
  facing +z, v up, as the analytic sphere), the kind of object material previews use.

Both have per-vertex normals and uv (OBJ ``vn`` / ``vt``), and fit in the unit sphere.

    python tools/make_meshes.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent.parent / "examples" / "meshes"
ROUND = 0.35
FACES = [  # (normal, u axis, v axis), u x v = normal, as the analytic cube
    ((1, 0, 0), (0, 0, -1), (0, 1, 0)), ((-1, 0, 0), (0, 0, 1), (0, 1, 0)),
    ((0, 1, 0), (1, 0, 0), (0, 0, -1)), ((0, -1, 0), (1, 0, 0), (0, 0, 1)),
    ((0, 0, 1), (1, 0, 0), (0, 1, 0)), ((0, 0, -1), (-1, 0, 0), (0, 1, 0))]


def write_obj(path: Path, p: np.ndarray, n: np.ndarray, uv: np.ndarray, tris: np.ndarray,
              comment: str) -> None:
    lines = [f"# {comment}", "# written by tools/make_meshes.py"]
    lines += [f"v {x:.5f} {y:.5f} {z:.5f}" for x, y, z in p]
    lines += [f"vt {u:.5f} {v:.5f}" for u, v in uv]
    lines += [f"vn {x:.4f} {y:.4f} {z:.4f}" for x, y, z in n]
    lines += ["f " + " ".join(f"{i + 1}/{i + 1}/{i + 1}" for i in t) for t in tris]
    path.write_text("\n".join(lines) + "\n")


def grid_tris(rows: int, cols: int, base: int) -> np.ndarray:
    """Two CCW triangles per cell of a (rows + 1) x (cols + 1) vertex grid, row-major."""
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    a = base + r * (cols + 1) + c
    b, d = a + 1, a + cols + 1
    return np.concatenate([np.stack([a, b, d + 1], -1).reshape(-1, 3),
                           np.stack([a, d + 1, d], -1).reshape(-1, 3)])


def rounded_cube(k: int = 16):
    ps, ns, uvs, tris = [], [], [], []
    s = np.linspace(-1.0, 1.0, k + 1)
    gu, gv = np.meshgrid(s, s, indexing="xy")  # rows: v, columns: u
    for f, (nrm, ua, va) in enumerate(FACES):
        nrm, ua, va = (np.array(x, float) for x in (nrm, ua, va))
        q = nrm + gu[..., None] * ua + gv[..., None] * va
        sph = q / np.linalg.norm(q, axis=-1, keepdims=True)
        box = q / np.abs(q).max(axis=-1, keepdims=True)
        p = (1 - ROUND) * box + ROUND * sph
        p /= np.linalg.norm(p, axis=-1).max()
        # normals from the surface's own grid differences
        du = np.gradient(p, axis=1)
        dv = np.gradient(p, axis=0)
        n = np.cross(du, dv)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        col, row = f % 3, f // 3
        m = 0.02
        u = (col + m + (gu + 1) / 2 * (1 - 2 * m)) / 3
        v = (row + m + (gv + 1) / 2 * (1 - 2 * m)) / 2
        base = sum(len(x) for x in ps)
        ps.append(p.reshape(-1, 3))
        ns.append(n.reshape(-1, 3))
        uvs.append(np.stack([u, v], -1).reshape(-1, 2))
        tris.append(grid_tris(k, k, base))
    return np.concatenate(ps), np.concatenate(ns), np.concatenate(uvs), np.concatenate(tris)


def shader_ball(cols: int = 96, rows: int = 48):
    u = np.linspace(0.0, 1.0, cols + 1)
    v = np.linspace(0.0, 1.0, rows + 1)
    gu, gv = np.meshgrid(u, v, indexing="xy")
    phi = (gu - 0.5) * 2 * np.pi
    theta = (1.0 - gv) * np.pi  # 0 at the +y pole
    r = 1.0 - 0.06 * np.exp(-((theta - 1.9) / 0.07) ** 2)  # a groove below the equator
    y = np.cos(theta)
    r = np.where(y < -0.8, r * (1.0 - 0.5 * (-0.8 - y)), r)  # a flattened foot
    p = np.stack([r * np.sin(theta) * np.sin(phi), r * np.cos(theta),
                  r * np.sin(theta) * np.cos(phi)], -1)
    p[..., 1] = np.maximum(p[..., 1], -0.9)
    du = np.gradient(p, axis=1)
    dv = np.gradient(p, axis=0)
    n = np.cross(du, dv)
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    n = np.where(length > 1e-12, n / np.maximum(length, 1e-12), p / np.linalg.norm(p, axis=-1,
                                                                                   keepdims=True))
    p /= np.linalg.norm(p, axis=-1).max()
    uv = np.stack([gu, gv], -1)
    tris = grid_tris(rows, cols, 0)
    pts = p.reshape(-1, 3)
    area = np.linalg.norm(np.cross(pts[tris[:, 1]] - pts[tris[:, 0]],
                                   pts[tris[:, 2]] - pts[tris[:, 0]]), axis=1)
    return pts, n.reshape(-1, 3), uv.reshape(-1, 2), tris[area > 1e-12]


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    write_obj(OUT / "rounded_cube.obj", *rounded_cube(),
              "texgraph rounded cube: a 3 x 2 uv atlas, one face per cell")
    write_obj(OUT / "shader_ball.obj", *shader_ball(),
              "texgraph shader ball: a grooved sphere on a flat foot, lat-long uv")
    for p in sorted(OUT.glob("*.obj")):
        print(f"wrote {p.relative_to(OUT.parent.parent)} ({p.stat().st_size // 1024} KB)")


if __name__ == "__main__":
    main()
