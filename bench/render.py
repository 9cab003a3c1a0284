"""Preview-renderer benchmark: 512 x 512 sphere previews (median of RUNS runs per case).

Part 1 (always): the render pipeline with a fake ``evaluate`` that returns precomputed channel
arrays (what an engine cache hit costs at most), per stage, plus the same shading + compositing
+ sRGB encoding written in plain numpy (the peer, same inputs, same run) and the ratio; and a
camera orbit step (a new geometry pass per frame) on each analytic shape, constant material.
Part 2: every example graph (or the given ones) warm, after a one-parameter graph edit, and
after a light-only scene edit.
Part 3 (meshes): primary visibility of uv-sphere meshes (100k, 1M triangles) at 512 x 512
rays, the numba BVH against Embree (embreex, when installed): build and cast times; a 100k
mesh against the analytic sphere (warm marble, light-only edit, camera edit with a constant
material); a 1M mesh written as .glb, then loaded (stage by stage), its BVH built and the
first preview; the same mesh written as .obj, loaded and its BVH built.

    python bench/render.py [--meshes] [graph.json ...]   (default: examples/*.json;
        --meshes: part 3 only; TEXGRAPH_THREADS bounds the kernel threads)
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from texgraph import load, render  # noqa: E402
from texgraph.core.channels import CHANNELS  # noqa: E402
from texgraph.renderer import load_scene, render_scene  # noqa: E402
from texgraph.renderer.geometry import CACHE  # noqa: E402
from texgraph.renderer.lights import pack_lights  # noqa: E402

RUNS = 7
SIZE = 512
STAGES = ("geometry", "evaluate", "shade", "post", "total")


class CachedEval:
    """Channel arrays computed once per (context key, channel), then returned as-is."""

    def __init__(self, **values):
        self.values = values
        self.memo = {}

    def __call__(self, ctx, channels):
        out = {}
        for c in channels:
            k = (ctx.key, c)
            if k not in self.memo:
                d = self.values.get(c, CHANNELS[c].default)
                if isinstance(d, str):  # a default naming another channel: its given value
                    d = self.values.get(d, CHANNELS[d].default)
                if callable(d):
                    a = d(ctx)
                else:
                    a = np.asarray(d, np.float32)
                    a = np.broadcast_to(a, (ctx.n,) + a.shape)
                self.memo[k] = np.ascontiguousarray(a, np.float32)
            out[c] = self.memo[k]
        return out, {"nodes_evaluated": 0, "nodes_cached": 1}


def _median_stats(fn, runs=RUNS):
    fn()  # warm-up (numba cache load, first geometry)
    rows = [fn() for _ in range(runs)]
    return {s: statistics.median(r[s] for r in rows) for s in STAGES}


def _row(name, t, extra=""):
    cells = " ".join(f"{t[s] * 1e3:8.2f}" for s in STAGES)
    fps = 1.0 / t["total"] if t["total"] > 0 else float("inf")
    print(f"{name:<34} {cells} {fps:8.1f} {extra}")


def _header(title):
    print(f"\n{title}")
    print(f"{'case':<34} " + " ".join(f"{s + ' ms':>8}" for s in STAGES) + f" {'fps':>8}")


def numpy_peer(gp, ch, scene, bg):
    """Blinn-Phong + composite + sRGB8 of the same visible points in plain float32 numpy."""
    n_ = gp.normal
    v = gp.view
    amb, rows = pack_lights(scene.lights)
    rgb = ch["emission"] + amb.astype(np.float32) * ch["ambient"]
    for r in rows:
        lv = np.broadcast_to(r[1:4].astype(np.float32), n_.shape)
        ndl = np.einsum("ij,ij->i", n_, lv)
        h = lv + v
        h /= np.linalg.norm(h, axis=1, keepdims=True)
        ndh = np.maximum(np.einsum("ij,ij->i", n_, h), 0.0)
        spec = np.where(ndl > 0, ndh ** ch["shininess"], 0.0)[:, None]
        rgb = rgb + r[7:10].astype(np.float32) * ch["diffuse"] * np.maximum(ndl, 0)[:, None]
        rgb = rgb + r[10:13].astype(np.float32) * ch["specular"] * spec
    a = ch["opacity"][:, None]
    img = np.broadcast_to(np.asarray(bg, np.float32), (gp.width * gp.height, 3)).copy()
    sel = gp.pix2pt >= 0
    img[sel] = a * rgb + (1 - a) * img[sel]
    x = np.clip(img, 0.0, 1.0)
    y = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    out = np.empty((gp.width * gp.height, 4), np.uint8)
    out[:, :3] = np.floor(255 * y + 0.5)
    out[:, 3] = np.where(sel, 255, 0)
    return out


def part1():
    scene = load_scene({"lights": [{"type": "ambient", "intensity": 0.05},
                                   {"type": "directional", "direction": [1, -1, -1]}]})
    ev = CachedEval(specular=(0.5, 0.5, 0.5),
                    diffuse=lambda c: np.stack([c.uv[:, 0], c.uv[:, 1], 0.5 + 0 * c.uv[:, 0]],
                                               1).astype(np.float32),
                    height=lambda c: (0.02 * np.sin(40 * c.p[:, 0])).astype(np.float32))
    k = [0]

    def light_edit(gc=frozenset(), cold=False):
        def run():
            k[0] += 1
            if cold:
                CACHE.clear()
            s = scene.model_copy(update={"lights": [
                scene.lights[0], scene.lights[1].model_copy(
                    update={"intensity": (1.0 + 1e-3 * k[0],) * 3})]})
            _, st = render_scene(s, SIZE, SIZE, ev, graph_channels=gc, output="srgb8")
            return st["times"]
        return run

    _header(f"render pipeline, fake evaluate, {SIZE}x{SIZE} sphere, srgb8")
    _row("cold geometry (camera edit)", _median_stats(light_edit(cold=True)))
    for shape, t_shape in _camera_edits(scene).items():
        _row(f"camera edit, constant: {shape}", t_shape)
    t = _median_stats(light_edit())
    _row("light-only edit", t)
    _row("light-only edit + bump (3N height)", _median_stats(light_edit(frozenset({"height"}))))
    gp, _ = CACHE.get(scene.geometry, scene.camera, SIZE, SIZE)
    ch = {c: ev(gp.ctx, (c,))[0][c] for c in ("emission", "ambient", "diffuse", "specular",
                                             "shininess", "opacity")}
    peer = []
    for _ in range(RUNS):
        t0 = time.perf_counter()
        numpy_peer(gp, ch, scene, scene.background_rgb())
        peer.append(time.perf_counter() - t0)
    ours = t["shade"] + t["post"]
    p = statistics.median(peer)
    print(f"\nshade + post, {gp.n} visible points: ours {ours * 1e3:.2f} ms, numpy peer "
          f"{p * 1e3:.2f} ms, ratio peer/ours {p / ours:.1f}x")


def _camera_edits(scene) -> dict:
    """A camera orbit step per frame on each analytic shape with a constant material, a
    graph of literal channels evaluated by a real Engine (the pass and the context are new
    every frame, nothing else changes): stage medians of RUNS frames per shape, the shapes
    interleaved frame by frame (after one warm-up round)."""
    from texgraph.core.engine import Engine

    shapes = ("sphere", "plane", "cube", "torus", "sphere_grid")
    graph = load({"texgraph": 1, "nodes": {}, "outputs": {
        "diffuse": [0.6, 0.5, 0.4], "specular": [0.5, 0.5, 0.5]}})
    engine = Engine()

    def ev(ctx, channels):
        out, st = engine.evaluate(graph, ctx, channels)
        return out, st.to_dict()

    rows = {s: [] for s in shapes}
    for k in range(RUNS + 1):
        for shape in shapes:
            s = scene.model_copy(update={"geometry": load_scene({"geometry": shape}).geometry})
            a = 0.01 * (k + 1)  # radians about y, a new camera (and pass) every frame
            cam = _orbit(s, a)
            CACHE.clear()  # as a long orbit in steady state: the oldest pass's memory reused
            _, st = render_scene(s.model_copy(update={"camera": cam}), SIZE, SIZE, ev,
                                 output="srgb8")
            if k:
                rows[shape].append(st["times"])
    return {s: {x: statistics.median(r[x] for r in rs) for x in STAGES}
            for s, rs in rows.items()}


def _orbit(scene, angle: float):
    """The scene's default framing turned by ``angle`` radians about the world y axis."""
    from texgraph.renderer.camera import setup_camera

    pos = setup_camera(scene.camera, scene.geometry, SIZE, SIZE).position
    c, s = np.cos(angle), np.sin(angle)
    turned = (c * pos[0] + s * pos[2], pos[1], -s * pos[0] + c * pos[2])
    return scene.camera.model_copy(update={"position": tuple(float(v) for v in turned)})


def _edit_param(data: dict, k: int) -> dict:
    """A copy of the graph JSON with one float param of the first eligible node nudged."""
    import copy

    from texgraph.core.spec import REGISTRY

    data = copy.deepcopy(data)
    for node in data["nodes"].values():
        spec = REGISTRY.get(node.get("type"))
        if spec is None:
            continue
        for p in spec.params:
            if p.kind == "float":
                base = node.setdefault("params", {}).get(p.name, p.default)
                val = float(base) + 1e-4 * k
                if p.max is not None and val > p.max:
                    val = float(base) - 1e-4 * k
                node["params"][p.name] = val
                return data
    return data


def _bench_example(path: Path) -> None:
    data = json.loads(path.read_text())
    graph = load(path)
    scene = load_scene(None)
    k = [0]

    def warm():
        _, st = render(graph, scene, SIZE, SIZE, output="srgb8", return_stats=True)
        return st.times

    def graph_edit():
        k[0] += 1  # a new value every run, so the edited node really re-evaluates
        _, st = render(load(_edit_param(data, k[0])), scene, SIZE, SIZE, output="srgb8",
                       return_stats=True)
        return st.times

    def light_edit():
        k[0] += 1
        lights = [li.model_copy(update={"intensity": (1.0 + 1e-3 * k[0],) * 3})
                  if li.type == "directional" else li for li in scene.lights]
        _, st = render(graph, scene.model_copy(update={"lights": lights}), SIZE, SIZE,
                       output="srgb8", return_stats=True)
        return st.times

    for name, fn in (("warm", warm), ("one-param graph edit", graph_edit),
                     ("light-only edit", light_edit)):
        try:
            _row(f"{path.stem}: {name}", _median_stats(fn))
        except Exception as e:  # keep benchmarking the other graphs
            print(f"{path.stem}: {name}: failed: {type(e).__name__}: {e}")


def part2(paths: list[str]):
    examples = [Path(p) for p in paths] or sorted((ROOT / "examples").glob("*.json"))
    _header(f"example graphs, {SIZE}x{SIZE} sphere preview, srgb8 (engine: texgraph.render)")
    for path in examples:
        _bench_example(path)


def sphere_mesh(nu: int, nv: int):
    """MeshData of the unit sphere on the lat-long grid, nu x nu / 2 cells (nv is ignored:
    the glTF exporter's sphere, texgraph/export/meshes.py, with the sphere's uv, normals and
    analytic tangents); about 2 nu (nu / 2 - 1) triangles."""
    import hashlib

    from texgraph.export.meshes import mesh
    from texgraph.renderer.meshdata import MeshData

    m = mesh("sphere", detail=nu)
    f64 = np.float64
    digest = hashlib.sha256(f"bench-sphere-{nu}".encode()).hexdigest()
    return MeshData(f"sphere {nu}", digest, m.positions.astype(f64), m.indices.reshape(-1, 3)
                    .astype(np.int32), m.uv.astype(f64), m.normals.astype(f64),
                    m.tangents.astype(f64))


def _paired_stats(fa, fb, runs=2 * RUNS + 1):
    """Median stage times of fa and fb run alternately (load from other processes hits both
    alike)."""
    fa(), fb()
    rows = [(fa(), fb()) for _ in range(runs)]
    return tuple({s: statistics.median(r[k][s] for r in rows) for s in STAGES} for k in (0, 1))


def _best(fn, runs=RUNS):
    fn()
    return statistics.median(_timed(fn) for _ in range(runs))


def _timed(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _visibility(md, rays, show=True):
    """Build + cast times of the numba BVH and of Embree (both warmed up on a tiny mesh)."""
    from texgraph.kernels.bvh import build_bvh

    if show:
        _visibility(sphere_mesh(8, 4), (rays[0], rays[1][:64]), show=False)
    ro, rd = rays
    m = rd.shape[0]
    t0 = time.perf_counter()
    bvh = build_bvh(md.positions, md.faces)
    build = time.perf_counter() - t0
    out = np.empty(m), np.empty(m, np.int32), np.empty(m), np.empty(m)
    cast = _best(lambda: bvh.cast(ro, rd, *out))
    if show:
        print(f"{md.n_triangles:>9} {'numba BVH':<14} {build * 1e3:10.1f} {cast * 1e3:10.1f}")
        _raster_row(md)
    try:
        from embreex import mesh_construction, rtcore_scene
    except ImportError:
        if show:
            print(f"{'':>9} {'embreex':<14} not installed")
        return
    o32 = np.ascontiguousarray(np.broadcast_to(ro, rd.shape), np.float32)
    d32 = np.ascontiguousarray(rd / np.linalg.norm(rd, axis=1, keepdims=True), np.float32)
    t0 = time.perf_counter()
    scene = rtcore_scene.EmbreeScene()
    mesh_construction.TriangleMesh(scene=scene, vertices=md.positions.astype(np.float32),
                                   indices=md.faces)
    scene.run(o32[:1], d32[:1])  # commits the scene: Embree builds its BVH here
    build = time.perf_counter() - t0
    cast = _best(lambda: scene.run(o32, d32))
    from concurrent.futures import ThreadPoolExecutor

    from texgraph.kernels.parallel import threads

    n = threads()
    cuts = np.linspace(0, m, n + 1).astype(int)
    parts = [slice(a, b) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
    with ThreadPoolExecutor(n) as pool:  # embreex releases the GIL while it casts
        split = _best(lambda: list(pool.map(lambda sl: scene.run(o32[sl], d32[sl]), parts)))
    if show:
        print(f"{'':>9} {'Embree (ids)':<14} {build * 1e3:10.1f} {cast * 1e3:10.1f} "
              f"{split * 1e3:10.1f} ({n} threads)")


def _raster_row(md):
    """The rasteriser the pass uses for pixel-centre rays (no build), same camera."""
    from texgraph.renderer import meshpass
    from texgraph.renderer.camera import rotation_matrix, setup_camera
    from texgraph.renderer.geometry import object_frame
    from texgraph.renderer.meshpass import with_mesh
    from texgraph.renderer.scene import Mesh

    g = with_mesh(Mesh(source="bench"), md)
    cs = setup_camera(load_scene(None).camera, g, SIZE, SIZE)
    frame = object_frame(cs, rotation_matrix(g.rotation).T)
    meshpass.raster(md, cs.ortho, frame, 8, 8)
    cast = _best(lambda: meshpass.raster(md, cs.ortho, frame, SIZE, SIZE))
    print(f"{'':>9} {'numba raster':<14} {'-':>10} {cast * 1e3:10.1f}")


def part3():
    from texgraph.renderer import meshpass
    from texgraph.renderer.camera import setup_camera
    from texgraph.renderer.scene import Mesh

    scene = load_scene(None)
    rays = setup_camera(scene.camera, scene.geometry, SIZE, SIZE).rays(SIZE, SIZE)
    meshes = {n: sphere_mesh(*grid) for n, grid in (("100k", (316, 159)), ("1M", (1000, 500)))}
    print(f"\nmesh primary visibility, {SIZE}x{SIZE} rays (median of {RUNS} casts)")
    print(f"{'triangles':>9} {'method':<14} {'build ms':>10} {'cast ms':>10} (split)")
    for md in meshes.values():
        _visibility(md, rays)

    marble = load(ROOT / "examples" / "marble.json")
    const = load({"texgraph": 1, "nodes": {}, "outputs": {"diffuse": [0.7, 0.5, 0.3]}})
    k = [0]

    def cases(geometry):
        base = scene.model_copy(update={"geometry": geometry})

        def warm():
            return render(marble, base, SIZE, SIZE, output="srgb8", return_stats=True)[1].times

        def light_edit():
            k[0] += 1
            lights = [li.model_copy(update={"intensity": (1.0 + 1e-3 * k[0],) * 3})
                      if li.type == "directional" else li for li in base.lights]
            s = base.model_copy(update={"lights": lights})
            return render(marble, s, SIZE, SIZE, output="srgb8", return_stats=True)[1].times

        def camera_edit():
            k[0] += 1
            cam = base.camera.model_copy(update={"position": (0.0, 1e-4 * k[0], 4.9)})
            s = base.model_copy(update={"camera": cam})
            return render(const, s, SIZE, SIZE, output="srgb8", return_stats=True)[1].times

        return {"warm": warm, "light-only edit": light_edit, "camera edit": camera_edit}

    sphere_cases = cases(scene.geometry)
    mesh_cases = cases(meshpass.with_mesh(Mesh(source="bench:100k"), meshes["100k"]))
    _header(f"mesh (100k triangles) vs analytic sphere, {SIZE}x{SIZE}, srgb8 (runs "
            "interleaved)")
    for name in sphere_cases:
        a, b = _paired_stats(sphere_cases[name], mesh_cases[name])
        _row(f"sphere: {name}", a)
        _row(f"mesh 100k: {name}", b, f"x{b['total'] / a['total']:.2f}")

    _mesh_files(meshes["1M"], scene, marble)


class _StageTimes:
    """Seconds spent in some functions of a module while active (wrapped, then restored):
    the loader's own stages, timed inside a real load."""

    def __init__(self, module, names):
        self.module, self.names, self.times = module, names, {}

    def __enter__(self):
        self.saved = {n: getattr(self.module, n) for n in self.names}
        for n, fn in self.saved.items():
            def timed(*a, _fn=fn, _n=n, **k):
                t0 = time.perf_counter()
                try:
                    return _fn(*a, **k)
                finally:
                    self.times[_n] = self.times.get(_n, 0.0) + time.perf_counter() - t0
            setattr(self.module, n, timed)
        return self.times

    def __exit__(self, *exc):
        for n, fn in self.saved.items():
            setattr(self.module, n, fn)


def _load_once(folder, name):
    """One cold load + BVH build of ``folder/name``: stage seconds."""
    from texgraph.renderer import mesh as mesh_io
    from texgraph.renderer import meshpass

    mesh_io.clear_cache()
    meshpass._ACCEL.clear()
    geometry = load_scene({"geometry": {"type": "mesh", "source": name}},
                          base_dir=folder).geometry
    stages = ("_resolve", "_parse_gltf", "_parse_obj", "generate_tangents")
    with _StageTimes(mesh_io, stages) as inner:
        t0 = time.perf_counter()
        loaded = meshpass.mesh_data(geometry)
        t1 = time.perf_counter()
    meshpass.accel(loaded)
    t2 = time.perf_counter()
    load, tangents = t1 - t0, inner.get("generate_tangents", 0.0)
    parse = inner.get("_parse_gltf", 0.0) + inner.get("_parse_obj", 0.0)
    return loaded, geometry, {
        "read+hash": inner["_resolve"], "parse": parse, "tangents": tangents,
        "checks": load - inner["_resolve"] - parse - tangents,
        "load": load, "bvh": t2 - t1, "load+bvh": t2 - t0}


def _mesh_files(md, scene, marble):
    """The 1M mesh written as .glb (median of 3 cold loads) and as .obj (one load): stage
    times of the loader (read + sha256, trimesh's parse, MikkTSpace tangents, the other
    checks and copies), the BVH build, and the .glb's first preview."""
    import tempfile

    import trimesh

    keys = ("read+hash", "parse", "tangents", "checks", "load", "bvh", "load+bvh")
    with tempfile.TemporaryDirectory() as folder:
        tm = trimesh.Trimesh(md.positions, md.faces, vertex_normals=md.normals, process=False,
                             visual=trimesh.visual.TextureVisuals(uv=md.uv))
        tm.export(str(Path(folder) / "sphere.glb"))
        runs = [_load_once(folder, "sphere.glb") for _ in range(3)]
        loaded, geometry = runs[-1][0], runs[-1][1]
        t = {k: statistics.median(r[2][k] for r in runs) for k in keys}
        t0 = time.perf_counter()
        _, st = render(marble, scene.model_copy(update={"geometry": geometry}), SIZE, SIZE,
                       output="srgb8", return_stats=True)
        first = time.perf_counter() - t0
        print(f"\n1M-triangle .glb ({loaded.n_triangles} triangles, tangents: "
              f"{loaded.tangent_source}), median of 3 cold loads: " + ", ".join(
                  f"{k} {t[k] * 1e3:.0f} ms" for k in keys))
        print(f"  first preview {first * 1e3:.0f} ms (geometry {st.times['geometry'] * 1e3:.0f} "
              "ms)")
        (Path(folder) / "sphere.obj").write_text(trimesh.exchange.obj.export_obj(
            tm, include_normals=True, include_texture=True, write_texture=False))
        loaded, _, t = _load_once(folder, "sphere.obj")
        print(f"1M-triangle .obj ({loaded.n_triangles} triangles, one load): " + ", ".join(
            f"{k} {t[k] * 1e3:.0f} ms" for k in keys))


if __name__ == "__main__":
    import os

    from texgraph.kernels.parallel import threads

    print(f"threads: {threads()} (TEXGRAPH_THREADS={os.environ.get('TEXGRAPH_THREADS')}), "
          f"median of {RUNS} runs")
    args = [a for a in sys.argv[1:] if a != "--meshes"]
    if "--meshes" not in sys.argv[1:]:
        part1()
        part2(args)
    part3()
