"""``render_scene``: the preview pipeline geometry -> evaluate -> shade -> post.

Only the visible surface points are evaluated, and only the channels the shading needs:
* ``emission`` and ``opacity`` always; ``diffuse`` if a light has a diffuse intensity > 0;
  ``ambient`` if the ambient light is > 0; ``specular`` if a light has a specular intensity
  > 0; ``reflectivity`` only with an environment; ``normal`` / ``height`` only when the graph
  sets them (``graph_channels``) - height on the 3N differential stack, and not at all when
  ``bump_strength`` is 0; ``shininess`` only after ``specular`` came back non-zero somewhere.
* a channel that every sphere of a ``sphere_grid`` overrides is not requested.
Arrays returned by ``evaluate`` are treated as read-only (they may be the engine's cache).

Supersampling (``supersample=n``): n x n stratified-jittered rays per pixel (camera.py), all
visible sub-samples evaluated in one call with sub-pixel footprints (pixel / n), shaded and
composited over the background one by one, then averaged per pixel in linear space, before
exposure and the tone map. Alpha is the mean of (coverage x opacity) over the sub-samples.
"""

from __future__ import annotations

import math
import time as _time

import numpy as np

from texgraph.core import diagnostics
from texgraph.core.channels import CHANNELS
from texgraph.kernels.lowlevel import readonly as ro
from texgraph.kernels.parallel import run
from texgraph.kernels.shade import F32_MAX, perturb_kernel, shade_kernel
from texgraph.renderer.environment import load_environment
from texgraph.renderer.geometry import CACHE, GeometryPass
from texgraph.renderer.lights import pack_lights
from texgraph.renderer.scene import CellOverride, Scene, SphereGrid, load_scene
from texgraph.renderer.tonemap import finish

OUTPUTS = ("linear", "srgb8")
MAX_SIZE = 8192
MAX_SUPERSAMPLE = 16
MAX_SAMPLES = 1 << 24  # W H n^2 rays: a geometry pass holds ~170 bytes per visible ray


def _overrides(scene: Scene, graph_channels) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """channel -> (has (K,) bool, value table) for sphere_grid cells. An overridden diffuse
    also sets ambient when the graph leaves ambient to its default (ka = kd)."""
    g = scene.geometry
    if not isinstance(g, SphereGrid) or g.cells is None:
        return {}
    cells = [c for row in g.cells for c in row]
    out = {}
    for name in CellOverride.model_fields:
        vals = [getattr(c, name) for c in cells]
        if name == "ambient" and "ambient" not in graph_channels:
            vals = [v if v is not None else c.diffuse for v, c in zip(vals, cells, strict=True)]
        has = np.array([v is not None for v in vals])
        if not has.any():
            continue
        color = CHANNELS[name].socket != "float"
        fill = (0.0, 0.0, 0.0) if color else 0.0
        table = np.array([v if v is not None else fill for v in vals], np.float32)
        out[name] = (has, table)
    return out


class _Stats:
    def __init__(self):
        self.d = {"nodes_evaluated": 0, "nodes_cached": 0, "node_times": {}, "warnings": [],
                  "evaluate_calls": [], "evaluated": [], "cached": []}

    def warn(self, msg: str) -> None:
        if msg not in self.d["warnings"]:
            self.d["warnings"].append(msg)

    def add(self, ctx, channels, st) -> None:
        st = st or {}  # evaluate's stats as plain data (texgraph.core.stats.Stats.to_dict)
        self.d["nodes_evaluated"] += int(st.get("nodes_evaluated", 0))
        self.d["nodes_cached"] += int(st.get("nodes_cached", 0))
        for k, v in (st.get("node_times") or {}).items():
            self.d["node_times"][k] = self.d["node_times"].get(k, 0.0) + float(v)
        for w in st.get("warnings") or ():
            self.warn(str(w))
        for key in ("evaluated", "cached"):  # node ids, each once, in first-seen order
            self.d[key].extend(i for i in st.get(key) or () if i not in self.d[key])
        self.d["evaluate_calls"].append({"samples": ctx.n, "channels": list(channels)})


def _conform(out: dict, name: str, n: int, stats: _Stats) -> np.ndarray:
    ch = CHANNELS[name]
    shape = (n,) if ch.socket == "float" else (n, 3)
    a = out.get(name)
    if a is None:
        stats.warn(f"evaluate did not return channel {name!r}; using its default")
        default = ch.default
        if isinstance(default, str):
            return _conform(out, default, n, stats)
        return np.broadcast_to(np.asarray(default, np.float32), shape)
    a = np.asarray(a, np.float32)
    if a.shape != shape:
        raise ValueError(f"evaluate returned channel {name!r} with shape {a.shape}, "
                         f"expected {shape}")
    return a


def _evaluate(evaluate, ctx, names, stats: _Stats) -> dict[str, np.ndarray]:
    names = tuple(names)
    out, st = evaluate(ctx, names)
    stats.add(ctx, names, st)
    return {c: _conform(out, c, ctx.n, stats) for c in names}


def _apply_overrides(ch: dict, names, ov, prim: np.ndarray, n: int) -> None:
    """Put the sphere_grid cell values into ``ch``; a channel missing from ``ch`` is one
    every cell overrides (it was not evaluated)."""
    for name in names:
        if name not in ov:
            continue
        has, table = ov[name]
        base = ch.get(name)
        if base is None:
            ch[name] = table[prim]
            continue
        sel = has[prim]
        shape = (n,) if table.ndim == 1 else (n, 3)
        mask = sel if table.ndim == 1 else sel[:, None]
        ch[name] = np.where(mask, table[prim], np.broadcast_to(base, shape)).astype(np.float32)


def _c(a, shape=None):
    if a is None:
        return np.zeros(shape, np.float32)
    return np.ascontiguousarray(np.broadcast_to(a, shape) if shape else a, np.float32)


def render_scene(scene, width: int, height: int, evaluate, *, time: float = 0.0,
                 graph_channels: frozenset[str] = frozenset(),
                 output: str = "linear", supersample: int = 1) -> tuple[np.ndarray, dict]:
    """Render ``scene`` at width x height. ``evaluate(ctx, channels) -> (arrays, stats)``.

    Returns (image, stats): ``linear`` -> float32 (H, W, 4), RGB composited over the
    background with exposure applied and no tone map, A = coverage x opacity; ``srgb8`` ->
    uint8 (H, W, 4) after exposure, tone map and sRGB encoding. ``supersample=n`` (1..16,
    W H n^2 <= MAX_SAMPLES) averages n x n jittered sub-samples per pixel (module doc).
    ``stats`` has points_shaded (visible sub-samples), pixels, supersample, nodes_evaluated,
    nodes_cached, node_times, times (seconds per stage: geometry, evaluate, shade, post,
    total), geometry_cached, channels_requested, evaluate_calls, uv_source (GeometryPass)
    and warnings.
    """
    t0 = _time.perf_counter()
    scene = load_scene(scene)
    width, height = int(width), int(height)
    if not (1 <= width <= MAX_SIZE and 1 <= height <= MAX_SIZE):
        raise ValueError(f"render size must be within 1..{MAX_SIZE}, got {width}x{height}")
    if output not in OUTPUTS:
        raise ValueError(f"output must be one of {OUTPUTS}, got {output!r}")
    if not math.isfinite(time):
        raise ValueError("time must be finite")
    ss = _supersample(supersample, width, height)
    gc = frozenset(graph_channels)
    with diagnostics.collect() as load_warnings:  # a mesh's repairs, on every render
        gp, cached = CACHE.get(scene.geometry, scene.camera, width, height, ss)
    t1 = _time.perf_counter()
    stats = _Stats()
    for w in load_warnings:
        stats.warn(w)
    n = gp.n
    ch: dict[str, np.ndarray] = {}
    env = load_environment(scene.environment, scene.base_dir) if scene.environment else None
    use_nmap = use_bump = False
    if n:
        ch, use_nmap, use_bump = _channels(scene, gp, evaluate, time, gc, stats)
    t2 = _time.perf_counter()
    rgb = np.zeros((n, 3), np.float32)
    if n:
        rgb = _shade(scene, gp, ch, use_nmap, use_bump, env)
    t3 = _time.perf_counter()
    bg = scene.background_rgb()
    bg_img = None
    if bg is None:
        bg_img = _background(gp, scene.environment, env)
    alpha = _c(ch.get("opacity"), (n,)) if n else np.zeros(0, np.float32)
    if ss == 1:
        image = finish(gp.pix2pt, rgb, alpha, bg, bg_img, scene.exposure, scene.tonemap,
                       output, width, height)
    else:
        image = _resolve(gp, rgb, alpha, bg, bg_img, scene, output)
    t4 = _time.perf_counter()
    d = stats.d
    requested = sorted({c for call in d["evaluate_calls"] for c in call["channels"]})
    d.update(points_shaded=n, pixels=width * height, supersample=ss, geometry_cached=cached,
             channels_requested=requested, uv_source=gp.uv_source,
             times={"geometry": t1 - t0, "evaluate": t2 - t1, "shade": t3 - t2,
                    "post": t4 - t3, "total": t4 - t0})
    return image, d


def _supersample(value, width: int, height: int) -> int:
    if isinstance(value, bool) or int(value) != value:
        raise ValueError(f"supersample must be an integer, got {value!r}")
    n = int(value)
    if not 1 <= n <= MAX_SUPERSAMPLE:
        raise ValueError(f"supersample must be within 1..{MAX_SUPERSAMPLE}, got {n}")
    if width * height * n * n > MAX_SAMPLES:
        raise ValueError(f"{width}x{height} with supersample {n} needs "
                         f"{width * height * n * n} rays; the limit is {MAX_SAMPLES}")
    return n


def _resolve(gp: GeometryPass, rgb, alpha, bg, bg_img, scene: Scene, output: str):
    """Supersampled finish: composite every ray over its background (linear, no exposure),
    average the n^2 rays of each pixel in float64, then expose / tone map / encode the means
    as fully covered pixels and put back the mean alpha."""
    m = gp.width * gp.height
    k = gp.supersample ** 2
    sub = finish(gp.pix2pt, rgb, alpha, bg, bg_img, 0.0, "none", "linear", m * k, 1)
    mean = sub.reshape(m, k, 4).mean(axis=1, dtype=np.float64)
    rgb_px = np.ascontiguousarray(np.minimum(mean[:, :3], F32_MAX), np.float32)
    image = finish(np.arange(m, dtype=np.int32), rgb_px, np.ones(m, np.float32), None, None,
                   scene.exposure, scene.tonemap, output, gp.width, gp.height)
    a = np.clip(mean[:, 3], 0.0, 1.0).reshape(gp.height, gp.width)
    if output == "linear":
        image[..., 3] = a
    else:
        image[..., 3] = np.floor(255.0 * a + 0.5).astype(np.uint8)
    return image


def _channels(scene: Scene, gp: GeometryPass, evaluate, time, gc, stats):
    """Plan and evaluate the channels; returns (arrays, use_normal_map, use_bump)."""
    n = gp.n
    lights = [li for li in scene.lights if li.type != "ambient"]
    ia = max((max(li.intensity) for li in scene.lights if li.type == "ambient"), default=0.0)
    need_spec = any(max(li.i_specular) > 0 for li in lights)
    names = ["emission", "opacity"]
    if any(max(li.i_diffuse) > 0 for li in lights):
        names.append("diffuse")
    if ia > 0:
        names.append("ambient")
    if need_spec:
        names.append("specular")
    if scene.environment is not None:
        names.append("reflectivity")
    use_nmap = "normal" in gc
    if use_nmap:
        names.append("normal")
    ov = _overrides(scene, gc)
    full = {c for c, (has, _) in ov.items() if has.all()}
    ctx = gp.ctx.with_time(time)
    ch = _evaluate(evaluate, ctx, [c for c in names if c not in full], stats)
    _apply_overrides(ch, names, ov, gp.prim, n)
    use_bump = "height" in gc and scene.bump_strength != 0.0
    if use_bump:
        stack = gp.stack(scene.bump_step).with_time(time)
        ch["height"] = _evaluate(evaluate, stack, ["height"], stats)["height"]
    if need_spec and float(np.max(ch["specular"])) > 0.0:
        if "shininess" not in full:
            ch.update(_evaluate(evaluate, ctx, ["shininess"], stats))
        _apply_overrides(ch, ["shininess"], ov, gp.prim, n)
    return ch, use_nmap, use_bump


def _shade(scene: Scene, gp: GeometryPass, ch, use_nmap, use_bump, env) -> np.ndarray:
    n = gp.n
    normal = gp.normal
    if use_nmap or use_bump:
        normal = np.empty((n, 3), np.float32)
        nmap = _c(ch["normal"], (n, 3)) if use_nmap else np.zeros((1, 3), np.float32)
        if use_bump:
            h = np.ascontiguousarray(ch["height"], np.float32)
            step = gp.step(scene.bump_step)
        else:
            h, step = np.zeros(1, np.float32), np.zeros(1)
        # inputs always read-only: one compiled specialisation whoever made the arrays
        run(perturb_kernel, n, *map(ro, (gp.normal, gp.side, gp.tangent, gp.bitangent, nmap)),
            use_nmap, ro(h), ro(step), ro(gp.len_u), ro(gp.len_v), use_bump,
            float(scene.bump_strength), normal)
    ambient, lights = pack_lights(scene.lights)
    rgb = np.empty((n, 3), np.float32)
    n_used = np.empty((n, 3), np.float32)
    run(shade_kernel, n, *map(ro, (
        normal, gp.view, gp.position, _c(ch.get("diffuse"), (n, 3)),
        _c(ch.get("specular"), (n, 3)), _c(ch.get("shininess"), (n,)),
        _c(ch.get("ambient"), (n, 3)), _c(ch.get("emission"), (n, 3)), ambient, lights)),
        scene.model == "blinn-phong", rgb, n_used)
    refl = ch.get("reflectivity")
    if env is not None and refl is not None and float(np.max(refl)) > 0.0:
        sel = np.flatnonzero(refl > 0.0)
        nn, vv = n_used[sel].astype(np.float64), gp.view[sel].astype(np.float64)
        r = 2.0 * np.einsum("ij,ij->i", nn, vv)[:, None] * nn - vv
        add = refl[sel, None] * env.lookup(r)
        rgb[sel] = np.minimum(rgb[sel] + add, F32_MAX)
    return rgb


def _background(gp: GeometryPass, env_model, env) -> np.ndarray:
    """Environment seen along the camera rays, cached on the pass (one environment)."""
    # Tagged by the model's fields (rotation, intensity, ...) and by the array object itself:
    # the slot holds the array, so its id cannot be reused by a later, different array.
    array = getattr(env_model, "_array", None)
    tag = (id(array), env_model.model_dump_json())
    return gp.memo("bg", lambda: (array, env.lookup(gp.ray_dirs())), tag)[1]
