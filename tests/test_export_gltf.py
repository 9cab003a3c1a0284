"""glTF 2.0 export (texgraph.export.gltf, meshes): every example as a .glb on the sphere and a
.gltf + .bin + PNGs on the plane passes Khronos' glTF validator (tests/node/validate.mjs, no
error and no warning), and what the .glb holds, read back with pygltflib and PIL, is what the
graph bakes: base colour texels are the baked diffuse in 8-bit sRGB, the ORM's G is
(2 / (n + 2)) ** 0.25, KHR_materials_specular's colour x strength is ks, the normal texture is
(N + 1) / 2, the alpha mode follows the opacity, and the meshes carry the preview's uv and
tangent frame in glTF's conventions.

The validator is the npm package pinned in tests/node (``make test`` installs it with
``npm ci``); a missing node or package fails these tests, it never skips them.
"""

from __future__ import annotations

import functools
import io
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pygltflib
import pytest
from PIL import Image

import texgraph
from texgraph.export.gltf import gltf_bytes, gltf_extras, write_gltf
from texgraph.export.meshes import mesh
from texgraph.export.pbr import pbr_maps, roughness_from_shininess
from texgraph.images.imagecodec import linear_to_srgb8, srgb_to_linear

ROOT = Path(__file__).resolve().parent.parent
NODE_DIR = ROOT / "tests" / "node"
EXAMPLES = sorted((ROOT / "examples").glob("*.json"))
SIZE = 64


def node_tools() -> str:
    """The node executable, once tests/node's packages are installed (else the test fails)."""
    node = shutil.which("node")
    assert node, "node is missing: run make test (it installs Debian's nodejs and npm)"
    for package in ("gltf-validator", "three"):
        assert (NODE_DIR / "node_modules" / package / "package.json").exists(), (
            f"tests/node/node_modules/{package} is missing: run make test (npm ci in tests/node)")
    return node


def validate(path: Path) -> dict:
    """The validator's report on ``path``; asserts it has no error and no warning."""
    proc = subprocess.run([node_tools(), str(NODE_DIR / "validate.mjs"), str(path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, f"validate.mjs failed on {path.name}: {proc.stderr}"
    report = json.loads(proc.stdout)
    issues = report["issues"]
    bad = [f"{m['severity']} {m['code']} {m.get('pointer', '')}: {m['message']}"
           for m in issues["messages"] if m["severity"] <= 1]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, (
        f"{path.name}: {issues['numErrors']} errors, {issues['numWarnings']} warnings\n"
        + "\n".join(bad))
    return report


@functools.cache
def example_maps(path: Path):
    return pbr_maps(str(path), SIZE)


def read_glb(data: bytes):
    doc = pygltflib.GLTF2.load_from_bytes(data)
    return doc, doc.binary_blob()


def view_bytes(doc, blob: bytes, index: int) -> bytes:
    view = doc.bufferViews[index]
    return blob[view.byteOffset:view.byteOffset + view.byteLength]


def texture_codes(doc, blob: bytes, texture: int) -> np.ndarray:
    """(H, W, C) uint8 texels of a texture embedded in a .glb."""
    image = doc.images[doc.textures[texture].source]
    assert image.mimeType == "image/png" and image.uri is None
    with Image.open(io.BytesIO(view_bytes(doc, blob, image.bufferView))) as im:
        return np.asarray(im)


def accessor_array(doc, blob: bytes, index: int) -> np.ndarray:
    acc = doc.accessors[index]
    dtype = {pygltflib.FLOAT: np.float32, pygltflib.UNSIGNED_SHORT: np.uint16,
             pygltflib.UNSIGNED_INT: np.uint32}[acc.componentType]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[acc.type]
    a = np.frombuffer(view_bytes(doc, blob, acc.bufferView), dtype)
    return a.reshape(acc.count, width) if width > 1 else a


def constant_graph(shininess=32.0, color=(0.8, 0.1, 0.1), **outputs) -> dict:
    return {"texgraph": 1, "name": "constant",
            "nodes": {"c": {"type": "constant",
                            "params": {"value": float(shininess), "color": list(color)}}},
            "outputs": {"diffuse": "c.color", "shininess": "c.value", **outputs}}


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.stem)
def test_examples_export_valid_gltf(example, tmp_path):
    maps = example_maps(example)
    glb = write_gltf(maps, tmp_path / f"{example.stem}.glb")
    assert glb == [tmp_path / f"{example.stem}.glb"]
    report = validate(glb[0])
    assert report["info"]["generator"] == f"texgraph {texgraph.__version__}"
    files = write_gltf(maps, tmp_path / "plane" / f"{example.stem}.gltf", geometry="plane")
    assert all(f.exists() for f in files) and files[0].suffix == ".gltf"
    report = validate(files[0])
    external = [r for r in report["info"]["resources"] if r["storage"] == "external"]
    assert len(external) == len(files) - 1  # the .bin and every PNG were read and checked
    doc = pygltflib.GLTF2.load(str(files[0]))
    assert doc.materials[0].doubleSided is True
    assert all(Path(files[0].parent, im.uri).exists() for im in doc.images)


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.stem)
def test_glb_round_trip_matches_the_bake(example):
    maps = example_maps(example)
    doc, blob = read_glb(gltf_bytes(maps))
    mat = doc.materials[0]
    pbr = mat.pbrMetallicRoughness
    assert pbr.baseColorFactor == [1.0, 1.0, 1.0, 1.0]
    assert pbr.metallicFactor == 1.0 and pbr.roughnessFactor == 1.0
    assert mat.alphaMode == maps.alpha_mode == "OPAQUE" and mat.doubleSided is False
    assert mat.extras == gltf_extras(maps) and mat.extras["texgraph"]["graph"] == example.stem

    diffuse = texgraph.bake(str(example), SIZE, SIZE, channels=["diffuse"])["diffuse"]
    base = texture_codes(doc, blob, pbr.baseColorTexture.index)
    assert base.shape == (SIZE, SIZE, 3)
    err = np.abs(base.astype(int) - linear_to_srgb8(np.clip(diffuse, 0.0, 1.0)).astype(int))
    assert err.max() <= 1, f"base colour differs by {err.max()} codes"

    orm = texture_codes(doc, blob, pbr.metallicRoughnessTexture.index).astype(np.float64) / 255
    assert np.all(orm[..., 0] == 1.0) and np.all(orm[..., 2] == 0.0)
    assert np.abs(orm[..., 1] - maps.roughness).max() <= 1.0 / 255

    spec = mat.extensions["KHR_materials_specular"]
    assert spec["specularFactor"] == 1.0 and spec["specularColorFactor"] == [1.0, 1.0, 1.0]
    colour = texture_codes(doc, blob, spec["specularColorTexture"]["index"])
    strength = texture_codes(doc, blob, spec["specularTexture"]["index"])[..., 3] / 255.0
    assert np.abs(strength - maps.specular_color.max(axis=-1)).max() <= 0.5 / 255
    # F0 = 0.04 specularColor * specular: specularColor * specular is ks (8-bit rounding)
    ks = srgb_to_linear(colour[..., :3] / 255.0) * strength[..., None]
    assert np.abs(ks - maps.specular_color).max() <= 2.5 / 255
    assert "KHR_materials_specular" in doc.extensionsUsed and not doc.extensionsRequired

    prim = doc.meshes[0].primitives[0]
    if maps.normal is not None:
        nrm = texture_codes(doc, blob, mat.normalTexture.index).astype(np.float64) / 255
        assert np.abs(nrm * 2 - 1 - maps.normal).max() <= 1.5 / 255
        assert prim.attributes.TANGENT is not None
    else:
        assert mat.normalTexture is None and prim.attributes.TANGENT is None
    if np.any(maps.emission > 0):
        assert mat.emissiveTexture is not None and mat.emissiveFactor == [1.0, 1.0, 1.0]
    else:
        assert mat.emissiveTexture is None

    sphere = mesh("sphere")
    assert np.array_equal(accessor_array(doc, blob, prim.attributes.POSITION), sphere.positions)
    assert np.array_equal(accessor_array(doc, blob, prim.attributes.TEXCOORD_0),
                          sphere.texcoords)
    assert np.array_equal(accessor_array(doc, blob, prim.indices), sphere.indices)
    sampler = doc.samplers[0]
    wrap = pygltflib.REPEAT if maps.tileable else pygltflib.CLAMP_TO_EDGE
    assert (sampler.wrapS, sampler.wrapT) == (wrap, wrap)
    assert (sampler.minFilter, sampler.magFilter) == (pygltflib.LINEAR_MIPMAP_LINEAR,
                                                      pygltflib.LINEAR)


@pytest.mark.parametrize("n", [10.0, 32.0, 200.0])
def test_orm_green_is_the_roughness_of_the_shininess(n):
    maps = pbr_maps(constant_graph(n), SIZE)
    doc, blob = read_glb(gltf_bytes(maps))
    g = texture_codes(doc, blob, doc.materials[0].pbrMetallicRoughness
                      .metallicRoughnessTexture.index)[..., 1] / 255.0
    expected = (2.0 / (n + 2.0)) ** 0.25
    assert expected == pytest.approx(float(roughness_from_shininess(n)))
    assert np.abs(g - expected).max() <= 1.0 / 255
    assert doc.materials[0].extras["texgraph"]["phong"]["n"] == n


@pytest.mark.parametrize("opacity, mode", [(None, "OPAQUE"), (0.5, "BLEND"), ("mask", "MASK")])
def test_alpha_mode_follows_the_opacity(opacity, mode, tmp_path):
    nodes = {}
    if opacity == "mask":
        nodes = {"k": {"type": "checker", "params": {"antialias": "off"}}}
        extra = {"opacity": "k"}
    else:
        extra = {} if opacity is None else {"opacity": opacity}
    graph = constant_graph(**extra)
    graph["nodes"].update(nodes)
    maps = pbr_maps(graph, SIZE)
    path = tmp_path / "alpha.glb"
    write_gltf(maps, path)
    validate(path)
    doc, blob = read_glb(path.read_bytes())
    mat = doc.materials[0]
    assert mat.alphaMode == mode
    assert mat.alphaCutoff == (0.5 if mode == "MASK" else None)
    base = texture_codes(doc, blob, mat.pbrMetallicRoughness.baseColorTexture.index)
    assert base.shape[2] == (3 if mode == "OPAQUE" else 4)
    if mode != "OPAQUE":
        assert np.abs(base[..., 3] / 255.0 - maps.opacity).max() <= 0.5 / 255


def test_bright_emission_uses_emissive_strength(tmp_path):
    graph = constant_graph(emission=[3.0, 1.5, 0.0])
    maps = pbr_maps(graph, 16)
    path = tmp_path / "glow.glb"
    write_gltf(maps, path)
    validate(path)
    doc, blob = read_glb(path.read_bytes())
    mat = doc.materials[0]
    assert mat.extensions["KHR_materials_emissive_strength"]["emissiveStrength"] == 3.0
    assert "KHR_materials_emissive_strength" in doc.extensionsUsed
    codes = texture_codes(doc, blob, mat.emissiveTexture.index)
    assert np.array_equal(codes[0, 0], linear_to_srgb8([1.0, 0.5, 0.0]))


@pytest.mark.parametrize("geometry", ["cube", "torus"])
def test_other_shapes_are_valid_with_a_normal_map(geometry, tmp_path):
    maps = example_maps(ROOT / "examples" / "stone.json")
    assert maps.normal is not None
    path = tmp_path / f"stone_{geometry}.glb"
    write_gltf(maps, path, geometry=geometry)
    validate(path)
    files = write_gltf(maps, tmp_path / f"stone_{geometry}.gltf", geometry=geometry,
                       normal=False)
    validate(files[0])
    assert not any("normal" in f.name for f in files)


@pytest.mark.parametrize("kind", ["sphere", "plane", "cube", "torus"])
def test_meshes_carry_the_preview_uv_and_frame(kind):
    """Each vertex's (u, 1 - t), normal, tangent and bitangent are the preview renderer's
    at that point (the sphere poles' u is arbitrary): the NumPy statement of the geometry
    pass's frames, which tests/test_geometry_kernel.py holds the pass to."""
    from test_geometry_kernel import shape_frame

    from texgraph.renderer import scene

    m = mesh(kind)
    shape = {"sphere": scene.Sphere, "plane": scene.Plane, "cube": scene.Cube,
             "torus": scene.Torus}[kind]()
    p = m.positions.astype(np.float64)
    face = np.repeat(np.arange(6), len(p) // 6) if kind == "cube" else np.zeros(len(p), int)
    _, uv, n, t, b, _, _ = shape_frame(shape, p, face, np.zeros((1, 3)))
    keep = np.abs(m.normals[:, 1]) < 1.0 - 1e-6 if kind == "sphere" else slice(None)
    du = np.abs(uv - m.uv)[keep]
    du[:, 0] = np.minimum(du[:, 0], 1.0 - du[:, 0])  # u = 0 and u = 1 are the same seam
    assert du.max() < 1e-6
    bit = np.cross(m.normals, m.tangents[:, :3]) * m.tangents[:, 3:]
    for ours, theirs in ((m.normals, n), (m.tangents[:, :3], t), (bit, b)):
        assert np.abs(ours[keep] - theirs[keep]).max() < 1e-6


def test_mesh_frames_follow_gltf_rules():
    for kind in ("sphere", "plane", "cube", "torus"):
        m = mesh(kind)
        n, t, w = m.normals, m.tangents[:, :3], m.tangents[:, 3]
        assert np.allclose(np.linalg.norm(n, axis=1), 1, atol=1e-6)
        assert np.allclose(np.linalg.norm(t, axis=1), 1, atol=1e-6)
        assert np.all(np.abs(w) == 1.0)
        assert np.abs(np.einsum("ij,ij->i", n, t)).max() < 1e-6
        idx = m.indices.reshape(-1, 3)
        tri = m.positions[idx].astype(np.float64)
        e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        face = np.cross(e1, e2)
        assert np.all(np.einsum("ij,ij->i", face, n[idx].mean(axis=1)) > 0), kind  # CCW
        # per triangle dp/ds and dp/dt: T along +s, cross(N, T) w along -t (= +v)
        st = m.texcoords[idx].astype(np.float64)
        d1, d2 = st[:, 1] - st[:, 0], st[:, 2] - st[:, 0]
        det = (d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1])[:, None]
        dp_ds = (e1 * d2[:, 1:] - e2 * d1[:, 1:]) / det
        dp_dt = (e2 * d1[:, :1] - e1 * d2[:, :1]) / det
        bit = (np.cross(n, t) * w[:, None])[idx].mean(axis=1)
        assert np.all(np.einsum("ij,ij->i", dp_ds, t[idx].mean(axis=1)) > 0), kind
        assert np.all(np.einsum("ij,ij->i", dp_dt, bit) < 0), kind


def test_suffix_picks_the_container(tmp_path):
    maps = pbr_maps(constant_graph(), 8)
    with pytest.raises(ValueError, match="suffix"):
        write_gltf(maps, tmp_path / "x.obj")
    (path,) = write_gltf(maps, tmp_path / "x.bin.data", binary=True)
    assert path.read_bytes()[:4] == b"glTF"
    with pytest.raises(ValueError, match="OpenGL"):
        gltf_bytes(maps, normal="directx")
