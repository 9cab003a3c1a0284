"""Materials that leave texgraph: glTF 2.0 (``glb`` / ``gltf``), MaterialX (``mtlx``) and
engine-ready texture sets (``textures``), all from the PBR maps of ``pbr.pbr_maps``
(docs/export.md).

``export(graph, fmt, out, ...)`` writes one format and returns a report (files, seconds,
alpha mode, whether the graph tiles, ...); ``export_bytes`` gives what the HTTP API answers:
the .glb itself, or a zip of the files of any other format.
"""

from __future__ import annotations

import dataclasses
import io
import tempfile
import time as _time
import zipfile
from pathlib import Path

import numpy as np

FORMATS = {
    "glb": "glTF 2.0 binary: mesh, material and textures in one .glb",
    "gltf": "glTF 2.0: .gltf JSON, .bin buffer and PNG textures side by side",
    "mtlx": "MaterialX 1.39: standard_surface and gltf_pbr over the baked textures",
    "textures": "an engine texture set: <name>_<channel>.png (+ .exr) and manifest.json",
}
GEOMETRIES = ("sphere", "plane", "cube", "torus")
FLAVOURS = ("baked", "procedural")
SUFFIX = {"glb": ".glb", "gltf": ".gltf", "mtlx": ".mtlx", "textures": ""}


class MissingDependency(ValueError):
    """An export format whose optional package is not installed (texgraph[export])."""


def _writer(module: str, name: str, package: str, what: str):
    """``module.name``, or a clear error when the optional package it needs is missing."""
    import importlib

    try:
        return getattr(importlib.import_module(f"{__name__}.{module}"), name)
    except ModuleNotFoundError as e:
        if e.name and e.name.split(".")[0] == package:
            raise MissingDependency(f"{what} export needs the {package} package: "
                             "pip install 'texgraph[export]'") from None
        raise


def tiles(graph, time: float = 0.0, n: int = 16, tol: float = 1e-4) -> bool:
    """Whether the graph's channels repeat with period 1 in u and in v (e.g. noise with
    ``period`` set, checkers with whole-number frequencies): evaluated on an n x n grid and on
    the same grid shifted by one texture in u and in v."""
    from texgraph import api
    from texgraph.core.context import grid_context

    g = api.load(graph) if not hasattr(graph, "outputs") else graph
    names = [c for c in g.outputs]
    if not names:
        return True
    ctx = grid_context(n, n, time)
    base, _ = api.evaluate(g, ctx, names)
    for axis in (0, 1):
        shift = np.zeros(3)
        shift[axis] = 1.0
        uv_shift = np.zeros(2)
        uv_shift[axis] = 1.0
        moved = dataclasses.replace(ctx, p=ctx.p + shift, uv=ctx.uv + uv_shift, key="")
        other, _ = api.evaluate(g, moved, names)
        for name in names:
            a, b = np.asarray(base[name], np.float64), np.asarray(other[name], np.float64)
            if a.shape != b.shape or not np.allclose(a, b, atol=tol, rtol=0.0):
                return False
    return True


def export(graph, fmt: str, out, *, size: int = 1024, time: float = 0.0,
           geometry: str = "sphere", normal: str = "opengl", flavour: str = "baked",
           supersample: int = 1, tileable: bool | None = None, progress=None) -> dict:
    """Write ``graph`` as ``fmt`` (one of FORMATS) to ``out`` (a file for glb / gltf / mtlx,
    a folder for textures) at ``size`` x ``size`` texels. ``tileable`` None detects it
    (``tiles``). ``progress(text)`` hears each step. Returns the report."""
    from texgraph import api

    from .pbr import pbr_maps

    if fmt not in FORMATS:
        raise ValueError(f"export format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if geometry not in GEOMETRIES:
        raise ValueError(f"geometry must be one of {', '.join(GEOMETRIES)}, got {geometry!r}")
    if flavour not in FLAVOURS:
        raise ValueError(f"MaterialX flavour must be one of {', '.join(FLAVOURS)}, got {flavour!r}")
    if not 1 <= int(size) <= 16384:
        raise ValueError(f"export size must be between 1 and 16384, got {size}")
    say = progress or (lambda text: None)
    t0 = _time.perf_counter()
    g = api.load(graph) if not hasattr(graph, "outputs") else graph
    out = Path(out)
    if tileable is None:
        tileable = tiles(g, time)
    report = {"format": fmt, "graph": g.name, "size": int(size), "time": float(time),
              "tileable": bool(tileable)}
    if fmt == "mtlx":
        write_mtlx = _writer("mtlx", "write_mtlx", "MaterialX", "MaterialX")
        say(f"writing MaterialX ({flavour}) at {size}x{size}")
        report.update(write_mtlx(g, out, size=int(size), time=float(time), flavour=flavour,
                                 tileable=bool(tileable)))
    else:
        say(f"baking {size}x{size} maps")
        maps = pbr_maps(g, int(size), time, tileable=bool(tileable), supersample=supersample)
        report["alpha_mode"] = maps.alpha_mode
        if fmt == "textures":
            from .textures import write_texture_set

            say(f"writing the texture set to {out}")
            manifest = write_texture_set(maps, out, normal=normal)
            files = [e["file"] for e in manifest["channels"].values()]
            files += [e["exr"] for e in manifest["channels"].values() if "exr" in e]
            report["files"] = [str(out / f) for f in [*files, "manifest.json"]]
        else:
            write_gltf = _writer("gltf", "write_gltf", "pygltflib", "glTF")
            say(f"writing {out.name} ({geometry})")
            written = write_gltf(maps, out, geometry=geometry, binary=fmt == "glb")
            report["files"] = [str(p) for p in written] if written else [str(out)]
    report["seconds"] = round(_time.perf_counter() - t0, 3)
    return report


def export_bytes(graph, fmt: str, **kw) -> tuple[bytes, str, str, dict]:
    """(payload, media type, file name, report): the .glb itself, else a zip of the files."""
    from .textures import file_stem

    g = graph
    with tempfile.TemporaryDirectory(prefix="texgraph-export-") as tmp:
        name = file_stem(getattr(g, "name", "") or "material")
        target = Path(tmp) / "out" / f"{name}{SUFFIX[fmt]}"
        target.parent.mkdir()
        report = export(g, fmt, target if fmt != "textures" else target.parent / name, **kw)
        if fmt == "glb":
            return target.read_bytes(), "model/gltf-binary", target.name, report
        buf = io.BytesIO()
        root = target.parent
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            for path in sorted(root.rglob("*")):
                if path.is_file():
                    z.write(path, path.relative_to(root).as_posix())
        report["files"] = [Path(f).relative_to(root).as_posix() for f in report.get("files", [])
                           if Path(f).is_relative_to(root)]
        return buf.getvalue(), "application/zip", f"{name}-{fmt}.zip", report
