"""Ahead-of-use compilation of every texgraph kernel into numba's on-disk cache.

numba compiles an ``@njit(cache=True)`` kernel on its first call with a new type signature
and stores the machine code in its cache folder (``texgraph.kernels.cache_dir()``). Compiling
all of texgraph's kernels takes about half a minute on two cores; loading them from the cache
takes about a second. ``warm_up()`` makes those first calls on purpose, on tiny (8 x 8)
problems derived from the declarations, not from a list of names:

* every registered node type (built-in or plugin), once with its defaults, once per other
  choice of each enum param, once with each bool param flipped, and once animated through
  a param declared ``animates`` (e.g. ``speed``) where that makes it time-dependent; a
  required ``file`` param (no default: an image ``source``) gets a small embedded PNG,
  16-bit PNG and JPEG;
* every bundled example, baked and rendered;
* every geometry, light type, environment kind, shading model and tone map of the preview
  renderer, in linear and sRGB output, plain and supersampled, with bump and normal maps.

``texgraph warmup`` runs it (``make run`` and ``make test`` do, as set-up); ``jobs=2``
splits the work over two processes, each compiling its share into the shared cache (numba
writes cache files atomically, so concurrent writers are safe), with every compilation
claimed (``kernels.compile_claims``) so that no kernel is compiled by both. The kernels only a mesh
render uses are lazy (``LAZY_MODULES``): compiled on first use unless ``everything=True``
(``texgraph warmup --all``). ``bench/compile.py`` measures the per-kernel compile times.
"""

from __future__ import annotations

import base64
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from texgraph.warmup_pool import (  # noqa: F401  (Job, run_job, cached_kernels: public here)
    SIZE,
    Job,
    cached_kernels,
    on_disk,
    run_job,
    run_pool,
    run_share,
)

CHANNEL_FOR = {"float": "height", "color": "diffuse", "vector": "normal"}


@dataclass
class Report:
    """What a warm-up did: seconds, jobs run, kernels compiled (cache misses: numba counts
    one before compiling, so a compilation cut short by a claim counts too) and loaded
    (cache hits), kernels no job reached, the jobs that failed (label: error) and those put
    off while another process compiled a kernel they need (labels; each ran again), and
    those a ``stop`` left unrun."""

    seconds: float = 0.0
    jobs: int = 0
    compiled: set[str] = field(default_factory=set)
    loaded: set[str] = field(default_factory=set)
    unreached: set[str] = field(default_factory=set)
    failures: list[str] = field(default_factory=list)
    deferred: list[str] = field(default_factory=list)
    stopped: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {"seconds": round(self.seconds, 3), "jobs": self.jobs,
                "compiled": sorted(self.compiled), "loaded": sorted(self.loaded),
                "unreached": sorted(self.unreached), "failures": list(self.failures),
                "deferred": list(self.deferred), "stopped": list(self.stopped)}


def _images() -> list[str]:
    """Tiny embedded images in each decoder path: 8-bit RGBA PNG, 16-bit RGB PNG, JPEG."""
    import io

    import numpy as np
    from PIL import Image

    from texgraph.images.imagecodec import encode_data_uri

    ramp = np.linspace(0.0, 1.0, 4 * 4 * 4, dtype=np.float32).reshape(4, 4, 4)
    buf = io.BytesIO()
    Image.fromarray((ramp[..., :3] * 255).astype(np.uint8)).save(buf, format="JPEG")
    return [encode_data_uri(ramp, 8), encode_data_uri(ramp[..., :3], 16, srgb=False),
            encode_data_uri(buf.getvalue())]


def _param_variants(spec) -> Iterator[tuple[str, dict]]:
    """(label, params) covering each enum choice and flipped bool, defaults first."""
    yield "defaults", {}
    for p in spec.params:
        if p.kind == "enum":
            for choice in p.choices:
                if choice != p.default:
                    yield f"{p.name}={choice}", {p.name: choice}
        elif p.kind == "bool":
            yield f"{p.name}={not p.default}", {p.name: not p.default}


def _animating(spec, params: dict) -> dict | None:
    """A param declared ``animates`` set to 0.5, when that makes the node time-dependent
    with these params (its active_if holds), else None."""
    full = {p.name: p.default for p in spec.params} | params
    for p in spec.params:
        if p.animates and spec.time_dependent(full | {p.name: 0.5}):
            return {p.name: 0.5}
    return None


def node_jobs(images: list[str] | None = None) -> list[Job]:
    """Bakes covering every registered node type (see the module doc)."""
    from texgraph import nodes as _nodes  # noqa: F401  (registers the built-in node types)
    from texgraph.core.spec import REGISTRY

    images = _images() if images is None else images
    jobs = []
    for spec in REGISTRY.values():
        required = [p.name for p in spec.params if p.kind == "file" and not p.default]
        fills = [{name: uri for name in required} for uri in images] if required else [{}]
        out = spec.outputs[0]
        channel = CHANNEL_FOR[out.socket]
        for label, params in _param_variants(spec):
            for k, fill in enumerate(fills if label == "defaults" else fills[:1]):
                node = {"type": spec.type, "params": params | fill}
                graph = {"texgraph": 1, "nodes": {"n": node},
                         "outputs": {channel: f"n.{out.name}"}}
                tag = f"{spec.type} {label}" + (f" image {k}" if required else "")
                jobs.append(Job(tag, graph))
                anim = _animating(spec, params | fill)
                if anim is not None:
                    node = {"type": spec.type, "params": params | fill | anim}
                    jobs.append(Job(f"{tag} animated", {**graph, "nodes": {"n": node}},
                                    time=0.75))
    return jobs


def scene_jobs(images: list[str] | None = None) -> list[Job]:
    """Renders covering the preview renderer's geometry, lights, environments, models,
    tone maps, outputs, supersampling, bump (height) and normal channels."""
    images = _images() if images is None else images
    material = {"texgraph": 1, "nodes": {
        "f": {"type": "fbm", "params": {"octaves": 2.0}},
        "c": {"type": "constant", "params": {"value": 20.0, "color": [0.4, 0.4, 0.4]}}},
        "outputs": {"diffuse": "f", "specular": "c.color", "shininess": "c.value",
                    "height": "f", "reflectivity": "f", "emission": "f", "opacity": 0.9}}
    bumpless = {**material, "outputs": {"diffuse": "f", "normal": [0.1, 0.0, 1.0]}}
    jobs = []
    for geometry in ("sphere", "plane", "cube", "torus", "sphere_grid"):
        for output in ("srgb8", "linear"):
            jobs.append(Job(f"render {geometry} {output}", material, True,
                            {"geometry": geometry}, output=output))
    lights = [{"type": "ambient"}, {"type": "directional"},
              {"type": "point", "decay": "inverse-square"},
              {"type": "spot", "penumbra": 5.0, "decay": "inverse-linear"}]
    for model in ("phong", "blinn-phong"):
        for tonemap in ("none", "reinhard", "aces-fitted"):
            jobs.append(Job(f"render {model} {tonemap}", material, True,
                            {"model": model, "tonemap": tonemap, "lights": lights}))
    envs = [{"type": "sky"}, {"type": "latlong", "image": images[0]},
            {"type": "cubemap", "image": _cross_uri()}]
    for env in envs:
        jobs.append(Job(f"render environment {env['type']}", material, True,
                        {"environment": env}))
    jobs.append(Job("render supersampled", material, True, None, supersample=2))
    jobs.append(Job("render normal map", bumpless, True, {"bump_step": 0.01}))
    for label, source in (("", _QUAD_OBJ), (" without normals", _FLAT_QUAD_OBJ)):
        jobs.append(Job(f"render mesh{label}", material, True,
                        {"geometry": {"type": "mesh", "source": source}}))
    # pixel centres are rasterised; jittered sub-samples take the BVH (its build and cast)
    jobs.append(Job("render mesh supersampled", material, True,
                    {"geometry": {"type": "mesh", "source": _QUAD_OBJ}}, supersample=2))
    return jobs


def _obj_uri(text: bytes) -> str:
    return "data:model/obj;base64," + base64.b64encode(text).decode("ascii")


# A two-triangle quad with uv and normals: the mesh path's kernels (loader checks, MikkTSpace
# tangents, BVH build and traversal); without vn, the smooth normals the tangents then need
_QUAD = b"v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
_QUAD_OBJ = _obj_uri(_QUAD + b"vn 0 0 1\nf 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n")
_FLAT_QUAD_OBJ = _obj_uri(_QUAD + b"f 1/1 2/2 3/3\nf 1/1 3/3 4/4\n")


def _cross_uri() -> str:
    import numpy as np

    from texgraph.images.imagecodec import encode_data_uri

    return encode_data_uri(np.full((6, 8, 3), 0.5, np.float32))


def graph_jobs(graphs: dict[str, dict]) -> list[Job]:
    """Each graph (name -> data) baked and rendered (the default scene, sRGB)."""
    return [Job(f"example {name} {what}", data, what == "render")
            for name, data in graphs.items() for what in ("bake", "render")]


def example_jobs() -> list[Job]:
    """The bundled examples, each baked and rendered."""
    from texgraph.resources import example_graphs

    return graph_jobs(example_graphs())


# Kernels only a mesh render uses (loader checks, tangents, BVH, rasteriser, mesh surface):
# the default warm-up leaves them to their first use (``lazy``), ``everything=True`` (``texgraph
# warmup --all``) compiles them too. Why: they are about a fifth of the cold compile time
# (bench/compile.py), and neither the service's first preview nor a bake needs them.
LAZY_MODULES = ("kernels.bvh", "kernels.tangents", "kernels.meshsurface", "kernels.raster")


def lazy(job: Job) -> bool:
    """A job left to ``everything=True``: a render of a mesh geometry (the only jobs that
    reach the lazy kernels)."""
    return isinstance((job.scene or {}).get("geometry"), dict)


def lazy_kernels() -> set[str]:
    """The cached kernels declared lazy (``LAZY_MODULES``)."""
    return {n for n in cached_kernels() if n.rsplit(".", 1)[0] in LAZY_MODULES}


def all_jobs(everything: bool = False) -> list[Job]:
    """The warm-up's jobs: without ``everything``, those of the lazy kernels left out."""
    images = _images()
    jobs = example_jobs() + node_jobs(images) + scene_jobs(images)
    return jobs if everything else [j for j in jobs if not lazy(j)]


def _group(job: Job) -> str:
    if lazy(job):
        return "lazy"  # the mesh renders: kernels of their own (LAZY_MODULES)
    if job.label.startswith(("render ", "example ")):
        return job.label.split(" ")[0]
    return job.label.split(" ")[0] + " node"  # the node type


def schedule(jobs: list[Job]) -> list[Job]:
    """The order processes take jobs in (one at a time from a shared queue): first one job
    of each family of kernels that takes long to compile -- the first fbm bake (the fractal
    kernels nearly every job needs), the first render (the renderer's kernels) and the first
    lazy job (the mesh path's), so that they compile side by side instead of one waiting
    for the others at the end -- then one job of each group in turn (node type, renders,
    examples, lazy), so that jobs running at the same time rarely need the same kernel not
    yet in the cache (``warmup_pool.run_pool`` puts off a job whose kernel the other process is
    compiling)."""
    groups: dict[str, list[Job]] = {}
    for j in jobs:
        groups.setdefault(_group(j), []).append(j)
    front = [g[0] for key in ("fbm node", "render", "lazy") if (g := groups.get(key))]
    for j in front:
        groups[_group(j)].remove(j)
    rest, queues = [], [g for g in groups.values() if g]
    while queues:
        rest += [q.pop(0) for q in queues]
        queues = [q for q in queues if q]
    return front + rest


def cache_coverage() -> float:
    """The share of the cached kernels (lazy ones aside) with an entry in numba's cache
    folder: 0 on a fresh install, 1 after ``texgraph warmup``."""
    kernels = cached_kernels()
    names = set(kernels) - lazy_kernels()
    return sum(on_disk(kernels[n]) for n in names) / max(len(names), 1)


def warm_up(processes: int = 1, job_list: list[Job] | None = None,
            everything: bool = False, spawn: bool = False, stop=None) -> Report:
    """Run the warm-up jobs (``all_jobs(everything)``, or ``job_list``), over ``processes``
    taking jobs one at a time in ``schedule`` order when > 1 or ``spawn`` (spawned processes
    even for one: a helper compiling beside this process, whose own compilations should
    then be claimed too, ``kernels.compile_claims``). Without ``everything`` the lazy
    kernels no job reached are not reported as unreached. ``stop`` (a threading.Event) ends
    spawned processes early (``warmup_pool.run_pool``)."""
    t0 = time.perf_counter()
    work = all_jobs(everything) if job_list is None else job_list
    jobs = max(1, min(int(processes), len(work) or 1))
    shares = [run_share(work)] if jobs == 1 and not spawn else run_pool(schedule(work), jobs, stop)
    report = Report(jobs=len(work))
    reached: set[str] = set()
    for s in shares:
        report.compiled |= s["compiled"]
        report.loaded |= s["loaded"]
        reached |= s["reached"]
        report.failures += s["failures"]
        report.deferred += [j.label for j in s["deferred"]]
        report.stopped += [j.label for j in s["stopped"]]
    report.unreached = set(cached_kernels()) - reached
    if job_list is None and not everything:
        report.unreached -= lazy_kernels()
    report.seconds = time.perf_counter() - t0
    return report


def default_jobs() -> int:
    """Processes for ``texgraph warmup``: 2 where the process may use 2 or more cores, else
    1. Measured (bench/compile.py ``--modes warmup1,warmup2``, 2 cores, medians of 3 cold
    interleaved rounds): one process 33.0 s, two 23.7 s (31.7 s before compile claims:
    without them both processes compiled most kernels, the fractal ones among them)."""
    from texgraph.kernels.parallel import threads

    return 2 if threads() >= 2 else 1
