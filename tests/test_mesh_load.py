"""Loading user meshes (texgraph.renderer.mesh): OBJ / glTF / PLY through trimesh, uv
orientation (v up), seams split, normalisation, data: URIs, every malformed mesh refused with a
MeshError naming it (and never cached), path confinement as for images, and the generated
tangents against the MikkTSpace reference (the npm package ``mikktspace`` pinned in
tests/node, run by tests/node/mikktspace.mjs; ``make test`` installs it; a missing node or
package fails the comparison, it never skips)."""

from __future__ import annotations

import base64
import contextvars
import json
import shutil
import struct
import subprocess
import threading
from pathlib import Path

import numpy as np
import pygltflib as gl
import pytest

from texgraph.core.fileio import using_image_root
from texgraph.renderer import mesh as meshio
from texgraph.renderer.mesh import MeshCache, MeshError, load_mesh, load_mesh_report

NODE_DIR = Path(__file__).resolve().parent / "node"

# a triangle, a quad and a pentagon (1 + 2 + 3 triangles); vertex 2 is used with two vt (seam)
POLY_OBJ = """\
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 2 0 0
v 2 1 0
v 3 0 0
v 3.3 1 0
v 2.5 1.6 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vt 0.25 0.75
vt 0 0
vt 0.769231 0
vt 1 0.625
vt 0.384615 1
vt 0 0.625
vn 0 0 1
f 1/1/1 2/2/1 3/3/1 4/4/1
f 2/5/1 5/2/1 6/3/1
f 5/6/1 7/7/1 8/8/1 9/9/1 6/10/1
"""


@pytest.fixture(autouse=True)
def fresh_cache():
    meshio.clear_cache()
    yield
    meshio.clear_cache()


@pytest.fixture
def root(tmp_path):
    folder = tmp_path / "assets"
    folder.mkdir()
    with using_image_root(folder):
        yield folder


def strip(text: str, keep: str) -> str:
    """POLY_OBJ's face corners reduced to 'v' (keep='v'), 'v/vt', 'v//vn' or all."""
    out = []
    for line in text.splitlines():
        if line.startswith("f "):
            corners = [c.split("/") for c in line.split()[1:]]
            forms = {"v": "{0}", "vt": "{0}/{1}", "vn": "{0}//{2}", "all": "{0}/{1}/{2}"}
            line = "f " + " ".join(forms[keep].format(*c) for c in corners)
        out.append(line)
    return "\n".join(out) + "\n"


def uv_sphere_obj(nu: int = 12, nv: int = 8) -> str:
    """A unit uv-sphere: one position per ring vertex (the u = 0 / 1 seam split only by vt),
    one vertex per pole with one vt per segment; vn = position."""
    v = [(0.0, 1.0, 0.0)]
    for j in range(1, nv):
        th = np.pi * j / nv
        v += [(np.sin(th) * np.cos(p), np.cos(th), -np.sin(th) * np.sin(p))
              for p in 2 * np.pi * np.arange(nu) / nu]
    v.append((0.0, -1.0, 0.0))
    lines = [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in v]
    lines += [f"vn {x:.9f} {y:.9f} {z:.9f}" for x, y, z in v]
    lines += [f"vt {i / nu:.9f} {1 - j / nv:.9f}" for j in range(nv + 1) for i in range(nu + 1)]

    def c(j, i):  # corner on ring j (0 north pole .. nv south pole), column i (0 .. nu)
        vi = 1 if j == 0 else len(v) if j == nv else 2 + (j - 1) * nu + i % nu
        return f"{vi}/{j * (nu + 1) + i + 1}/{vi}"

    for i in range(nu):
        lines.append(f"f {c(0, i)} {c(1, i)} {c(1, i + 1)}")
        lines += [f"f {c(j, i)} {c(j + 1, i)} {c(j + 1, i + 1)} {c(j, i + 1)}"
                  for j in range(1, nv - 1)]
        lines.append(f"f {c(nv - 1, i)} {c(nv, i)} {c(nv - 1, i + 1)}")
    return "\n".join(lines) + "\n"


def write_gltf(path: Path, meshes, binary: bool = True, external: str | None = None) -> Path:
    """meshes: [(name, [primitive: {attribute: array, "indices": array}])] -> a .glb, or a
    .gltf whose buffer is ``external`` (a file beside it) or embedded as a data: URI."""
    blob, views, accessors = bytearray(), [], []
    types = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}
    kinds = {"float32": gl.FLOAT, "uint16": gl.UNSIGNED_SHORT, "uint32": gl.UNSIGNED_INT}

    def add(a: np.ndarray, target: int) -> int:
        blob.extend(b"\0" * (-len(blob) % 4))
        views.append(gl.BufferView(buffer=0, byteOffset=len(blob), byteLength=a.nbytes,
                                   target=target))
        blob.extend(np.ascontiguousarray(a).tobytes())
        acc = gl.Accessor(bufferView=len(views) - 1, componentType=kinds[a.dtype.name],
                          count=len(a), type=types[1 if a.ndim == 1 else a.shape[1]],
                          normalized=True if a.ndim == 2 and a.dtype == np.uint16 else None)
        if a.ndim == 2 and a.shape[1] == 3:
            acc.min, acc.max = a.min(0).tolist(), a.max(0).tolist()
        accessors.append(acc)
        return len(accessors) - 1

    out = []
    for name, prims in meshes:
        ps = []
        for p in prims:
            attrs = gl.Attributes(**{  # uint16 attributes: normalized integers
                k: add(a if getattr(a, "dtype", None) == np.uint16 else np.asarray(a, np.float32),
                       gl.ARRAY_BUFFER) for k, a in p.items() if k != "indices"})
            idx = p.get("indices")
            if idx is not None:
                idx = np.asarray(idx).ravel()
                idx = add(idx.astype(np.uint16 if idx.max() < 65535 else np.uint32),
                          gl.ELEMENT_ARRAY_BUFFER)
            ps.append(gl.Primitive(attributes=attrs, indices=idx))
        out.append(gl.Mesh(name=name, primitives=ps))
    doc = gl.GLTF2(scene=0, scenes=[gl.Scene(nodes=list(range(len(out))))],
                   nodes=[gl.Node(mesh=i) for i in range(len(out))], meshes=out,
                   accessors=accessors, bufferViews=views,
                   buffers=[gl.Buffer(byteLength=len(blob))])
    if binary:
        doc.set_binary_blob(bytes(blob))
        doc.save_binary(str(path))
        return path
    uri = external or "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
    if external:
        (path.parent / external).write_bytes(bytes(blob))
    doc.buffers[0].uri = uri
    path.write_text(doc.to_json())
    return path


QUAD = {"POSITION": [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]],
        "NORMAL": [[0, 0, 1]] * 4,
        "TEXCOORD_0": [[0, 1], [1, 1], [1, 0], [0, 0.25]],  # glTF t down
        "TEXCOORD_1": [[0.5, 0.5]] * 4,
        "TANGENT": [[2, 0, 0, 1]] * 4,  # not unit in the file
        "indices": [0, 1, 2, 0, 2, 3]}
TRI = {"POSITION": [[0, 0, 1], [1, 0, 1], [0, 1, 1]], "NORMAL": [[0, 0, 1]] * 3,
       "TEXCOORD_0": [[0, 1], [1, 1], [0, 0]], "indices": [0, 1, 2]}


def corner_uv(m, position) -> set:
    """The uv values of every vertex at ``position``."""
    hit = np.all(np.isclose(m.positions, position), axis=1)
    return {tuple(np.round(uv, 6)) for uv in m.uv[hit]}


# -- formats ---------------------------------------------------------------------------------

@pytest.mark.parametrize("keep", ["v", "vt", "vn", "all"])
def test_obj_triangles_quads_polygons_with_or_without_vt_vn(root, keep):
    (root / "poly.obj").write_text(strip(POLY_OBJ, keep))
    m, warnings = load_mesh_report("poly.obj", normalize=False)
    assert warnings == [] and m.n_triangles == 1 * 2 + 1 + 3
    assert m.faces.dtype == np.int32 and m.positions.dtype == np.float64
    assert (m.uv is not None) == (keep in ("vt", "all"))
    assert (m.normals is not None) == (keep in ("vn", "all"))
    assert m.tangent_source == ("mikktspace" if m.uv is not None else "none")
    assert m.scale == 1.0 and m.offset == (0.0, 0.0, 0.0)
    # every triangle of the file is there, in its winding (normal +z)
    p = m.positions[m.faces]
    assert np.allclose(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])[:, 2] > 0, True)
    assert np.isclose(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])[:, 2].sum() / 2,
                      1 + 0.5 + 1.54)
    if m.uv is not None:  # OBJ vt is v up already: not flipped; the seam vertex is split
        assert corner_uv(m, (1, 0, 0)) == {(1.0, 0.0), (0.25, 0.75)}
        assert corner_uv(m, (0, 1, 0)) == {(0.0, 1.0)}
        assert m.n_vertices == 12  # the (v, vt) pairs: 2, 5 and 6 are used with two vt
    if m.tangents is not None:
        assert np.allclose(np.linalg.norm(m.tangents[:, :3], axis=1), 1)
        assert set(np.unique(m.tangents[:, 3])) <= {-1.0, 1.0}


def test_obj_normals_split_where_vn_differs(root):
    (root / "n.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvn 0 0 1\nvn 0 0.6 0.8\n"
                                "f 1//1 2//1 3//1\nf 2//2 4//2 3//2\n")
    m = load_mesh("n.obj", normalize=False)
    assert m.n_vertices == 6 and np.allclose(np.linalg.norm(m.normals, axis=1), 1)
    at = np.all(np.isclose(m.positions, (1, 0, 0)), axis=1)
    assert {tuple(n) for n in np.round(m.normals[at], 6)} == {(0, 0, 1), (0, 0.6, 0.8)}


def test_ply_ascii_and_binary(root):
    header = ("ply\nformat {fmt} 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
              "property float z\nproperty float nx\nproperty float ny\nproperty float nz\n"
              "property float s\nproperty float t\nelement face 2\n"
              "property list uchar int vertex_indices\nend_header\n")
    verts = np.array([[0, 0, 0, 0, 0, 1, 0, 0], [1, 0, 0, 0, 0, 1, 1, 0],
                      [1, 1, 0, 0, 0, 1, 1, 1], [0, 1, 0, 0, 0, 1, 0.25, 0.75]], np.float32)
    faces = [[0, 1, 2], [0, 2, 3]]
    body = "".join(" ".join(f"{x:g}" for x in v) + "\n" for v in verts)
    body += "".join("3 " + " ".join(map(str, f)) + "\n" for f in faces)
    (root / "a.ply").write_text(header.format(fmt="ascii") + body)
    binary = verts.tobytes() + b"".join(struct.pack("<B3i", 3, *f) for f in faces)
    (root / "b.ply").write_bytes(header.format(fmt="binary_little_endian").encode() + binary)
    for name in ("a.ply", "b.ply"):
        m = load_mesh(name, normalize=False)
        assert m.n_triangles == 2 and m.normals is not None
        assert corner_uv(m, (0, 1, 0)) == {(0.25, 0.75)}  # PLY s, t: v up as stored
        assert m.tangent_source == "mikktspace"


def test_ply_normals_follow_their_vertices_when_uv_splits_or_drops_them(root):
    """trimesh splits PLY uv seams (and drops unused vertices) without moving the normals:
    the loader re-pairs them. Vertex 0 is unused; the face texcoord lists split vertex 0."""
    head = ("ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
            "property float z\nproperty float nx\nproperty float ny\nproperty float nz\n{st}"
            "element face 2\nproperty list uchar int vertex_indices\n{tc}end_header\n")
    verts = [(9, 9, 9, 0, 0, 1), (0, 0, 0, 1, 0, 0), (1, 0, 0, 0, 1, 0), (1, 1, 0, 0, 0, 1),
             (0, 1, 0, 0.6, 0.8, 0)]
    st = [(0, 0), (0.9, 0.1), (0.1, 0.1), (0.5, 0.5), (1.3, 0.5)]  # one orientation
    normal_at = {v[:3]: v[3:] for v in verts[1:]}
    per_vertex = head.format(st="property float s\nproperty float t\n", tc="") + "".join(
        " ".join(map(str, v + t)) + "\n" for v, t in zip(verts, st, strict=True))
    per_corner = head.format(st="", tc="property list uchar float texcoord\n") + "".join(
        " ".join(map(str, v)) + "\n" for v in verts)
    (root / "v.ply").write_text(per_vertex + "3 3 2 1\n3 4 3 1\n")
    (root / "c.ply").write_text(per_corner + "3 3 2 1 6 0.5 0.5 0.1 0.1 0.9 0.1\n"
                                "3 4 3 1 6 1.3 0.5 0.6 0.6 0.9 0.1\n")
    for name, n in (("v.ply", 4), ("c.ply", 5)):
        m = load_mesh(name, normalize=False)
        assert m.n_vertices == n, name
        for pos, normal in zip(m.positions, m.normals, strict=True):
            assert np.allclose(normal, normal_at[tuple(pos)]), name
    assert corner_uv(load_mesh("c.ply", normalize=False), (1, 1, 0)) == {(0.5, 0.5), (0.6, 0.6)}


def test_glb_attributes_uv_flip_tangents_and_named_mesh(root):
    write_gltf(root / "m.glb", [("first", [QUAD]), ("second", [QUAD, TRI])])
    m, warnings = load_mesh_report("m.glb", normalize=False)  # the first mesh
    assert warnings == [] and m.n_triangles == 2 and m.n_vertices == 4
    assert corner_uv(m, (0, 1, 0)) == {(0.0, 0.75)}  # glTF t = 0.25 -> v = 0.75
    assert corner_uv(m, (1, 1, 0)) == {(1.0, 1.0)}
    assert m.tangent_source == "file" and np.allclose(m.tangents, [1, 0, 0, 1])
    assert np.allclose(m.normals, [0, 0, 1])
    second = load_mesh("m.glb", name="second", normalize=False)  # both primitives
    assert second.n_triangles == 3 and second.digest != m.digest
    assert second.tangent_source == "mikktspace"  # TRI has no TANGENT: generated for all
    assert corner_uv(second, (0, 0, 1)) == {(0.0, 0.0)}
    assert np.allclose(load_mesh("m.glb", uv_set=1, normalize=False).uv, [0.5, 0.5])
    assert load_mesh("m.glb", uv_set=2).uv is None
    with pytest.raises(MeshError, match=r"'m.glb'.*no glTF mesh named 'third'.*second"):
        load_mesh("m.glb", name="third")


def test_gltf_normalized_integer_texcoords_are_dequantised(root):
    quantised = dict(QUAD, TEXCOORD_0=np.array([[0, 65535], [65535, 65535], [65535, 0],
                                                [0, 16384]], np.uint16))
    write_gltf(root / "q.glb", [("q", [quantised])])
    m = load_mesh("q.glb", normalize=False)
    assert corner_uv(m, (0, 1, 0)) == {(0.0, round(1 - 16384 / 65535, 6))}
    assert corner_uv(m, (1, 0, 0)) == {(1.0, 0.0)}


def test_arrays_are_read_only_and_shared_through_the_cache(root):
    (root / "poly.obj").write_text(POLY_OBJ)
    m = load_mesh("poly.obj")
    assert load_mesh("poly.obj") is m
    for a in (m.positions, m.faces, m.uv, m.normals, m.tangents):
        with pytest.raises(ValueError, match="read-only"):
            a[0] = 0


def test_gltf_with_external_or_embedded_buffer(root):
    (root / "models").mkdir()
    write_gltf(root / "models" / "ext.gltf", [("q", [QUAD])], binary=False, external="ext.bin")
    write_gltf(root / "emb.gltf", [("q", [QUAD])], binary=False)
    a, b = load_mesh("models/ext.gltf"), load_mesh("emb.gltf")
    assert a.n_triangles == b.n_triangles == 2 and np.allclose(a.uv, b.uv)
    (root / "models" / "ext.bin").write_bytes(b"\0" * 4)  # the digest covers the buffer too
    with pytest.raises(MeshError, match="ext.gltf"):
        load_mesh("models/ext.gltf")


def test_data_uris(root):
    obj = base64.b64encode(strip(POLY_OBJ, "all").encode()).decode()
    m = load_mesh("data:model/obj;base64," + obj)
    assert m.n_triangles == 6 and m.name.startswith("data:model/obj")
    write_gltf(root / "m.glb", [("q", [QUAD])])
    glb = base64.b64encode((root / "m.glb").read_bytes()).decode()
    with using_image_root(None):  # data: URIs need no folder
        for mime in ("model/gltf-binary", "application/octet-stream"):  # named or sniffed
            assert load_mesh(f"data:{mime};base64,{glb}").tangent_source == "file"
        assert load_mesh("data:,v%200%200%200%0Av%201%200%200%0Av%200%201%200%0Af%201%202%203"
                         ).n_triangles == 1  # percent-encoded
        with pytest.raises(MeshError, match="file paths are not allowed here, embed the mesh"):
            load_mesh("m.glb")
        with pytest.raises(MeshError, match="'image/png' is not a mesh"):
            load_mesh("data:image/png;base64," + glb)


def test_normalize_fits_the_unit_sphere(root):
    (root / "poly.obj").write_text(POLY_OBJ)
    raw, m = load_mesh("poly.obj", normalize=False), load_mesh("poly.obj")
    assert np.isclose(np.linalg.norm(m.positions, axis=1).max(), 1.0)
    lo, hi = m.positions.min(0), m.positions.max(0)
    assert np.allclose((lo + hi) / 2, 0)
    assert np.allclose(m.offset, (1.65, 0.8, 0.0))
    assert np.allclose(m.positions / m.scale + m.offset, raw.positions)
    assert np.allclose(m.tangents, raw.tangents) and m.digest != raw.digest


# -- bad meshes ------------------------------------------------------------------------------

def _ply_claiming(n: int) -> bytes:
    return (b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
            b"property float y\nproperty float z\nelement face %d\n"
            b"property list uchar int vertex_indices\nend_header\n" % n
            + np.zeros(9, np.float32).tobytes() + struct.pack("<B3i", 3, 0, 1, 2))


def _gltf_claiming(root: Path) -> bytes:
    doc = json.loads(write_gltf(root / "tmp.gltf", [("q", [QUAD])], binary=False).read_text())
    doc["accessors"][doc["meshes"][0]["primitives"][0]["indices"]]["count"] = 3 * 10**9
    return json.dumps(doc).encode()


def _glb_bad_indices(root: Path) -> bytes:
    bad = dict(QUAD, indices=[0, 1, 2, 0, 2, 7])
    return write_gltf(root / "tmp-bad.glb", [("q", [bad])]).read_bytes()


TRI_OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\n"
BAD = {  # file name -> (content, what the message says)
    "empty.obj": (b"", "is empty"),
    "png.glb": (b"\x89PNG\r\n\x1a\n" + b"\0" * 40, "not a valid GLB"),
    "junk.gltf": (b"{not json", "not a valid GLTF"),
    "binary.obj": (b"v 0 0 0\0\xff\xfe", "not a text OBJ"),
    "junk.ply": (b"solid x\nfacet normal 0 0 1\n", "not a PLY"),
    "points.obj": (TRI_OBJ.encode(), "no triangles"),
    "nan.obj": ((TRI_OBJ.replace("v 0 1 0", "v nan 1 0") + "f 1 2 3\n").encode(), "NaN or inf"),
    "inf.ply": (None, "NaN or inf"),
    "range.obj": ((TRI_OBJ + "f 1 2 9\n").encode(), "out of range"),
    "vtrange.obj": ((TRI_OBJ + "vt 0 0\nf 1/1 2/5 3/1\n").encode(), "vt"),
    "range.glb": (_glb_bad_indices, "out of range"),
    "flat.obj": ((TRI_OBJ + "v 2 0 0\nf 1 2 4\n").encode(), "degenerate"),
    "huge.ply": (_ply_claiming(10**9), "declares 1000000000 face"),
    "huge.gltf": (_gltf_claiming, "declares 1000000000 triangles"),
    "big.obj": (None, "exceeds the limit of 1000 bytes"),
    "many.obj": (None, "exceed the limit of 2000000 triangles"),
    "mesh.stl": (b"solid x\n", "unsupported format '.stl'"),
    "uvnan.obj": ((TRI_OBJ + "vt 0 nan\nvt 1 0\nf 1/1 2/2 3/2\n").encode(), "texture coord"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_meshes_raise_naming_the_file_and_are_not_cached(root, name):
    content, what = BAD[name]
    if name == "inf.ply":
        content = (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y"
                   b"\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices"
                   b"\nend_header\n0 0 0\n1 inf 0\n0 1 0\n3 0 1 2\n")
    elif name == "big.obj":
        content = (TRI_OBJ + "f 1 2 3\n" + "# padding\n" * 200).encode()
    elif name == "many.obj":
        content = TRI_OBJ.encode() + b"f 1 2 3\n" * 2_000_001
    elif callable(content):
        content = content(root)
    (root / name).write_bytes(content)
    (root / "good.obj").write_text(POLY_OBJ)
    good = load_mesh("good.obj")
    with pytest.raises(MeshError) as err:
        load_mesh(name, max_bytes=1000 if name == "big.obj" else None)
    assert repr(name) in str(err.value) and what.lower() in str(err.value).lower(), err.value
    assert meshio.CACHE.keys() == [good.digest]  # the failure left nothing behind
    assert load_mesh("good.obj") is good


def test_degenerate_triangles_dropped_with_a_warning(root):
    (root / "d.obj").write_text(TRI_OBJ + "v 2 0 0\nv 0 0 0\nf 1 2 3\nf 1 2 4\nf 1 5 3\n")
    m, warnings = load_mesh_report("d.obj", normalize=False)
    assert m.n_triangles == 1 and m.n_vertices == 3  # unused vertices dropped too
    assert warnings == ["mesh 'd.obj': dropped 2 degenerate (zero-area) triangle(s)"]
    assert load_mesh_report("d.obj", normalize=False) == (m, warnings)  # cached with them


def test_zero_length_normals_are_recomputed_with_a_warning(root):
    (root / "z.obj").write_text(TRI_OBJ + "vn 0 0 0\nvn 0 0 3\nf 1//1 2//2 3//2\n")
    m, warnings = load_mesh_report("z.obj")
    assert np.allclose(m.normals, [0, 0, 1])
    assert warnings == ["mesh 'z.obj': replaced 1 zero-length or non-finite normal(s) by the "
                        "adjacent faces' normal"]


def test_paths_stay_inside_the_root_as_images_do(tmp_path, root):
    (tmp_path / "secret.obj").write_text(POLY_OBJ)
    (root / "escape.obj").symlink_to(tmp_path / "secret.obj")
    (root / "sub").mkdir()
    write_gltf(root / "sub" / "out.gltf", [("q", [QUAD])], binary=False, external="b.bin")
    shutil.move(root / "sub" / "b.bin", tmp_path / "b.bin")
    doc = json.loads((root / "sub" / "out.gltf").read_text())
    doc["buffers"][0]["uri"] = "../../b.bin"
    (root / "sub" / "out.gltf").write_text(json.dumps(doc))
    for bad, why in (("../secret.obj", "'..' may not leave"), ("sub/../../secret.obj", "'..'"),
                     (str(tmp_path / "secret.obj"), "absolute"), ("escape.obj", "outside"),
                     ("/etc/passwd", "absolute"), ("file:///etc/passwd.obj", "URLs"),
                     ("missing.obj", "not found"), ("sub/out.gltf", "'..' may not leave")):
        with pytest.raises(MeshError, match=why) as err:
            load_mesh(bad)
        assert str(err.value).startswith(f"mesh {bad!r}"[:20])
    assert meshio.CACHE.keys() == []


# -- cache -----------------------------------------------------------------------------------

def test_cache_is_keyed_by_content_and_options_lru_and_thread_safe(root):
    (root / "a.obj").write_text(POLY_OBJ)
    (root / "b.obj").write_text(POLY_OBJ)  # same bytes, other name: one entry
    a = load_mesh("a.obj")
    b = load_mesh("b.obj")
    assert b.digest == a.digest and b.positions is a.positions and b.name == "b.obj"
    assert meshio.CACHE.info()["meshes"] == 1
    assert load_mesh("a.obj", normalize=False).digest != a.digest
    (root / "a.obj").write_text(POLY_OBJ + "# edited\n")
    assert load_mesh("a.obj").digest != a.digest  # a rewritten file is re-read
    small = MeshCache(max_bytes=2 * a.nbytes + 1)
    kw = {"cache": small}
    for normalize in (True, False, True):
        load_mesh_report("b.obj", normalize=normalize, **kw)
    load_mesh_report("a.obj", **kw)  # evicts the least recently used (b, normalize=False)
    assert small.info()["meshes"] == 2 and small.info()["bytes"] <= small.max_bytes
    assert small.keys() == [a.digest, load_mesh("a.obj").digest]
    results = []
    meshio.clear_cache()
    threads = [threading.Thread(target=contextvars.copy_context().run, args=(
        lambda: results.append(load_mesh("b.obj").digest),)) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(set(results)) == 1 and meshio.CACHE.info()["meshes"] == 1


# -- MikkTSpace reference ---------------------------------------------------------------------

def mikktspace_reference(m) -> np.ndarray:
    """The reference tangents of ``m`` as a triangle soup, (F, 3, 4)."""
    node = shutil.which("node")
    assert node, "node is missing: run make test (it installs Debian's nodejs and npm)"
    assert (NODE_DIR / "node_modules" / "mikktspace" / "package.json").exists(), (
        "tests/node/node_modules/mikktspace is missing: run make test (npm ci in tests/node)")
    f = m.faces
    soup = {"position": m.positions[f].ravel().tolist(), "normal": m.normals[f].ravel().tolist(),
            "uv": m.uv[f].ravel().tolist()}
    proc = subprocess.run([node, str(NODE_DIR / "mikktspace.mjs")], input=json.dumps(soup),
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, f"mikktspace.mjs failed (run make test): {proc.stderr}"
    return np.array(json.loads(proc.stdout)["tangent"]).reshape(-1, 3, 4)


SKEW_OBJ = """\
v 0 0 0
v 2 0 0.3
v 2.2 1 0
v 0 1.2 0.1
vt 0.1 0.0
vt 0.9 0.2
vt 1.0 0.8
vt 0.3 1.0
vn 0.1 -0.2 1
vn -0.1 0 1
vn 0 0.3 1
vn 0.2 0.1 1
f 1/1/1 2/2/2 3/3/3 4/4/4
"""
MIRROR_OBJ = """\
v 0 0 0
v 1 0 0
v 2 0 0
v 0 1 0
v 1 1 0
v 2 1 0
vt 0 0
vt 1 0
vt 0 1
vt 1 1
vn 0 0 1
f 1/1/1 2/2/1 5/4/1 4/3/1
f 2/2/1 3/1/1 6/3/1 5/4/1
"""


def test_generated_tangents_match_the_mikktspace_reference(root):
    """Per triangle corner, every corner: xyz within 1e-5 (float32 rounding: the reference runs
    in float32; measured <= 1.1e-7), w identical. Meshes: a uv-sphere (seam, poles), a quad
    with skewed uv and normals, a mirrored-uv strip (both orientations share vertices: split),
    the polygon OBJ, and the sphere as an unindexed glTF triangle soup (welding)."""
    (root / "sphere.obj").write_text(uv_sphere_obj())
    (root / "skew.obj").write_text(SKEW_OBJ)
    (root / "mirror.obj").write_text(MIRROR_OBJ)
    (root / "poly.obj").write_text(POLY_OBJ)
    sphere = load_mesh("sphere.obj")
    f = sphere.faces.ravel()
    soup = {"POSITION": sphere.positions[f], "NORMAL": sphere.normals[f],
            "TEXCOORD_0": np.column_stack([sphere.uv[f, 0], 1 - sphere.uv[f, 1]])}
    write_gltf(root / "soup.glb", [("soup", [soup])])
    for name in ("sphere.obj", "skew.obj", "mirror.obj", "poly.obj", "soup.glb"):
        m = load_mesh(name)
        assert m.tangent_source == "mikktspace"
        ref, mine = mikktspace_reference(m), m.tangents[m.faces]
        assert np.abs(ref[..., :3] - mine[..., :3]).max() < 1e-5, name
        assert np.array_equal(ref[..., 3], mine[..., 3]), name
    mirror = load_mesh("mirror.obj")
    assert mirror.n_vertices == 8  # the two vertices on the mirror line split
    assert sorted(mirror.tangents[:, 3]) == [-1] * 4 + [1] * 4


def test_tangents_where_the_uv_gives_no_direction(root):
    """A triangle with zero uv area (vertex 5's vt on the edge 2-3 in uv) takes the
    orientation of the triangles around it instead of splitting its vertices; vertex 5, used
    by that triangle only, has no uv gradient and gets a unit tangent across its normal."""
    (root / "flat_uv.obj").write_text(
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0.5 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 1 0.5\nvn 0 0 1\n"
        "f 1/1/1 2/2/1 3/3/1 4/4/1\nf 2/2/1 5/5/1 3/3/1\n")
    m = load_mesh("flat_uv.obj", normalize=False)
    assert m.tangent_source == "mikktspace" and m.n_vertices == 5 and m.n_triangles == 3
    assert np.allclose(m.tangents, [1, 0, 0, 1])


def test_generated_tangents_split_over_threads_match_the_reference(root, monkeypatch):
    """A mesh large enough for the tangent kernel to run in chunks on the kernel thread pool
    (> 8192 triangles): the same tangents as on one thread, within 1e-5 of the reference."""
    (root / "big.obj").write_text(uv_sphere_obj(160, 34))
    m = load_mesh("big.obj")
    assert m.n_triangles > 8192 and m.tangent_source == "mikktspace"
    ref = mikktspace_reference(m)
    assert np.abs(ref[..., :3] - m.tangents[m.faces][..., :3]).max() < 1e-5
    assert np.array_equal(ref[..., 3], m.tangents[m.faces][..., 3])
    meshio.clear_cache()
    monkeypatch.setenv("TEXGRAPH_THREADS", "1")
    one = load_mesh("big.obj")
    assert one is not m and np.array_equal(one.tangents, m.tangents)
    assert np.array_equal(one.faces, m.faces)


def test_loader_kernels_see_one_array_type_whatever_the_file(root):
    """Float64 (PLY) / float32 (glTF) vertices, int32 / uint16 indices: the loader hands its
    kernels C-contiguous writeable float64 / int64 arrays, so no file compiles a kernel
    signature that the OBJ meshes of the warm-up did not."""
    from texgraph.kernels import tangents as kernels

    (root / "all.obj").write_text(POLY_OBJ)
    (root / "vt.obj").write_text(strip(POLY_OBJ, "vt"))
    for name in ("all.obj", "vt.obj"):  # with and without normals
        load_mesh(name)
    before = {k: len(getattr(kernels, k).signatures) for k in dir(kernels)
              if hasattr(getattr(kernels, k), "signatures")}
    header = ("ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty double x\n"
              "property double y\nproperty double z\nproperty float s\nproperty float t\n"
              "element face 2\nproperty list uchar int vertex_indices\nend_header\n")
    verts = [(0, 0, 0, 0, 0), (1, 0, 0, 1, 0), (1, 1, 0, 1, 1), (0, 1, 0, 0, 1)]
    (root / "d.ply").write_bytes(header.encode() + b"".join(struct.pack("<3d2f", *v)
                                                            for v in verts)
                                 + struct.pack("<B3iB3i", 3, 0, 1, 2, 3, 0, 2, 3))
    write_gltf(root / "q.glb", [("q", [TRI])])  # float32, uint16 indices
    assert load_mesh("d.ply").tangent_source == "mikktspace"
    assert load_mesh("q.glb").tangent_source == "mikktspace"
    after = {k: len(getattr(kernels, k).signatures) for k in before}
    assert after == before


def test_unused_vertices_and_uv_splits_keep_every_triangle_in_place():
    """Unused vertices (dropped by the loader) and two vertices split by MikkTSpace (the
    second triangle's uv are mirrored): the triangles still sit where the file puts them."""
    import io

    import trimesh

    from texgraph.renderer.mesh import MeshCache

    p = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [5, 5, 5], [6, 6, 6]], float)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    uv = np.array([[0, 0], [1, 0], [1, 1], [2, 0], [0, 0], [0, 0]], float)
    m = trimesh.Trimesh(p, f, process=False, vertex_normals=np.tile([0, 0, 1.0], (6, 1)),
                        visual=trimesh.visual.TextureVisuals(uv=uv))
    buf = io.BytesIO()
    m.export(buf, file_type="glb")
    src = "data:model/gltf-binary;base64," + base64.b64encode(buf.getvalue()).decode()
    md, _ = load_mesh_report(src, normalize=False, cache=MeshCache(0))
    assert md.tangent_source == "mikktspace" and md.n_vertices == 6
    assert np.array_equal(md.positions[md.faces], p[f])
