"""Variant batches: one graph baked with many param sets, one Dask task per variant
(``texgraph batch``; docs/scale.md, "Variant batches"). ``parse_vary`` reads
``NODE.PARAM=VALUES``, ``make_batch`` checks it all before any work, ``run_batch`` runs it.
Workers write the texture sets and hand back thumbnails; the client keeps a bounded window
of tasks in flight, so its memory does not grow with the batch."""

from __future__ import annotations

import csv
import functools
import hashlib
import io
import json
import math
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from time import perf_counter
from typing import Any

import numpy as np

from texgraph.core.channels import CHANNELS
from texgraph.core.errors import EvaluationError, GraphError, Problem
from texgraph.core.fileio import open_atomic, write_atomic, write_text_atomic
from texgraph.core.values import check_param, suggest
from texgraph.scale.cluster import ScaleError, connect, dashboard_link, require
from texgraph.scale.tiled import Progress
from texgraph.scale.tiles import peak_rss

MAX_VARIANTS, MAX_SIDE = 1_000_000, 16384  # a variant is one whole bake, as `texgraph bake`
FULL_CHECK = 1000  # batches up to this many variants: texgraph.load checks each one's graph
PER_SHEET, THUMB, LABEL, GAP = 1024, 64, 12, 2  # thumbnails per contact sheet; their pixels
JOB_FILE = ".texgraph-batch.json"
NUMERIC = ("float", "int", "seed")
_NUM = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_RANGE = re.compile(rf"({_NUM})\.\.({_NUM})(?::({_NUM}))?")
_SPEC = re.compile(r"([A-Za-z_][\w-]*)\.([A-Za-z_]\w*)=(.*)", re.S)


@dataclass(frozen=True)
class Vary:
    """One varied param: its values as put in the graph (a ``range`` for integer ranges)."""

    node: str
    param: str
    values: Sequence
    text: str

    @property
    def key(self) -> str:
        return f"{self.node}.{self.param}"


def _item(text: str, kind: str) -> Any:
    """A comma-list item as a ``kind`` value, or the string (the validator then says why)."""
    t = text.strip()
    parts = [p.strip() for p in t.split("/")] if kind in ("color", "vector") else [t]
    if kind in (*NUMERIC, "color", "vector") and len(parts) in (1, 3) and all(
            re.fullmatch(_NUM, p) for p in parts):
        nums = [int(p) if re.fullmatch(r"[-+]?\d+", p) else float(p) for p in parts]
        return nums[0] if len(nums) == 1 else nums
    return {"true": True, "false": False}.get(t.lower(), t) if kind == "bool" else t


def _range(m: re.Match, fail) -> Sequence:
    a, b, step = Fraction(m[1]), Fraction(m[2]), Fraction(m[3] or 1)
    if m[3] is None and (a.denominator != 1 or b.denominator != 1):
        fail(f"a..b counts integers; give a step for other numbers, e.g. {m[1]}..{m[2]}:0.5")
    if m[3] is None and b < a:
        fail(f"the range {m[0]} is empty; count down with a negative step: {m[0]}:-1")
    n = math.floor((b - a) / step) + 1 if step else fail("the step must not be 0")
    if not 1 <= n <= MAX_VARIANTS:
        fail(f"the range {m[0]} is empty: the step goes away from {m[2]}" if n < 1 else
             f"the range {m[0]} has {n} values, more than the limit of {MAX_VARIANTS}")
    if a.denominator == 1 and step.denominator == 1:
        return range(int(a), int(a + n * step), int(step))
    return tuple(float(a + i * step) for i in range(n))  # exact decimal steps: 0..1:0.1


def parse_vary(spec: str, graph) -> Vary:
    """``NODE.PARAM=VALUES`` (docs/scale.md) checked against ``graph`` (a Graph): GraphError."""
    m = _SPEC.fullmatch(spec.strip())
    if not m:
        raise GraphError(Problem(None, "--vary", f"{spec!r} is not NODE.PARAM=VALUES "
                                 "(e.g. veins.seed=0..99 or veins.scale=2,4,8)"))
    node, param, text, where = m[1], m[2], m[3].strip(), f" (--vary {spec!r})"
    if node not in graph.nodes:
        raise GraphError(Problem(node, "--vary", "no such node in the graph" + suggest(
            node, graph.nodes) + "; nodes: " + ", ".join(graph.nodes) + where))
    nspec, field = graph.nodes[node].spec, f"params.{param}"
    p = nspec.param(param)
    if p is None:
        hint = " (that is an input; --vary sets params)" if nspec.input(param) else \
            suggest(param, [q.name for q in nspec.params])
        raise GraphError(Problem(node, field, f"unknown param for {nspec.type}{hint}{where}"))

    def fail(message: str):
        raise GraphError(Problem(node, field, message + where))

    if text.startswith("["):
        try:
            vals = tuple(json.loads(text))  # valid JSON starting with [ is a list
        except ValueError as e:
            fail(f"VALUES starting with '[' must be a JSON list ({e})")
    elif _RANGE.fullmatch(text):
        if p.kind not in NUMERIC:
            fail(f"a range a..b needs a number param; {param} is {p.kind}: list the values")
        vals = _range(_RANGE.fullmatch(text), fail)
    elif p.kind in ("stops", "stack"):
        fail(f"{p.kind} values need the JSON list form: {node}.{param}=[value, value, ...]")
    else:
        vals = tuple(_item(t, p.kind) for t in text.split(",")) if text else ()
    return Vary(node, param, vals, spec) if vals else fail("no values")


def _text(value: Any) -> str:
    if isinstance(value, list) and all(isinstance(c, (int, float)) for c in value):
        return "/".join(json.dumps(c) for c in value)  # the --vary colour syntax
    return value if isinstance(value, str) else json.dumps(value)


def sheet_name(s: int) -> str:
    return "contact_sheet.png" if s == 0 else f"contact_sheet_{s + 1}.png"


@dataclass(frozen=True)
class BatchJob:
    """A batch as workers receive it: plain picklable data; variant k is built from k."""

    graph: dict
    base_dir: str | None
    varies: tuple[Vary, ...]
    combine: str
    width: int
    height: int
    channels: tuple[str, ...]
    time: float
    supersample: int
    out_dir: str

    @functools.cached_property
    def count(self) -> int:
        lengths = [len(v.values) for v in self.varies]
        return math.prod(lengths) if self.combine == "product" else lengths[0]

    def stride(self, axis: int) -> int:  # variants from one value of ``axis`` to the next
        return 1 if self.combine == "zip" else math.prod(len(v.values)
                                                          for v in self.varies[axis + 1:])

    def params(self, k: int) -> dict[str, Any]:
        return {v.key: v.values[(k // self.stride(i)) % len(v.values)]
                for i, v in enumerate(self.varies)}

    @property
    def thumb(self) -> str:  # the channel thumbnails show
        return "diffuse" if "diffuse" in self.channels else self.channels[0]

    def describe(self) -> dict:  # index.json's head (and, with the digest, JOB_FILE)
        return {"texgraph": "batch/1", "graph": self.graph.get("name", ""),
                "combine": self.combine, "count": self.count, "width": self.width,
                "height": self.height, "channels": list(self.channels), "time": self.time,
                "supersample": self.supersample, "thumbnail": self.thumb,
                "vary": [{"key": v.key, "node": v.node, "param": v.param, "spec": v.text,
                          "count": len(v.values)} for v in self.varies],
                "sheets": [sheet_name(s) for s in range(math.ceil(self.count / PER_SHEET))]}

    @functools.cached_property
    def digest(self) -> str:  # of all the files depend on: what resuming compares
        text = json.dumps([self.graph, [(v.key, list(v.values)) for v in self.varies],
                           self.describe()], sort_keys=True)
        return hashlib.blake2b(text.encode(), digest_size=16).hexdigest()

    def vid(self, k: int) -> str:
        return f"{k:0{max(4, len(str(self.count - 1)))}d}"

    def graph_of(self, k: int) -> dict:
        g, params = json.loads(json.dumps(self.graph)), self.params(k)
        for v in self.varies:
            g["nodes"][v.node].setdefault("params", {})[v.param] = params[v.key]
        return g

    def named(self, err: GraphError, k: int) -> GraphError:  # naming variant k, its params
        where = ", ".join(f"{key}={_text(val)}" for key, val in self.params(k).items())
        return GraphError([Problem(p.node, p.field, f"{p.message} (variant {k}: {where})")
                           for p in err.problems])

    def sheet_of(self, k: int) -> tuple[int, int, int, int]:  # sheet, column, row, columns
        s, i = divmod(k, PER_SHEET)
        cols = math.ceil(math.sqrt(min(PER_SHEET, self.count - s * PER_SHEET)))
        return s, i % cols, i // cols, cols

    def row(self, k: int) -> dict:
        d, (s, col, r, _) = self.vid(k), self.sheet_of(k)
        files = {ch: f"{d}/{ch}.png" for ch in self.channels}
        return {"id": d, "variant": k, "params": self.params(k), "dir": d,
                "files": {**files, "manifest": f"{d}/manifest.json"},
                "sheet": sheet_name(s), "cell": [col, r]}


def make_batch(graph, varies, *, combine: str = "product", width: int = 512,
               height: int | None = None, channels=None, time: float = 0.0,
               supersample: int = 1, out_dir=".") -> BatchJob:
    """The BatchJob of ``varies`` (``NODE.PARAM=VALUES`` strings), checked (module doc)."""
    from texgraph import api

    g, height = api.load(graph), width if height is None else height
    if combine not in ("product", "zip"):
        raise ValueError(f"combine must be product or zip, got {combine!r}")
    if not (1 <= width <= MAX_SIDE and 1 <= height <= MAX_SIDE):
        raise ValueError(f"a batch variant is one bake: sizes from 1 to {MAX_SIDE} a side, "
                         f"got {width}x{height}")
    wanted = tuple(channels) if channels else tuple(g.outputs)
    bad = [ch for ch in wanted if ch not in CHANNELS]
    if bad or not wanted:
        raise ValueError(f"unknown channel {bad[0]!r}; channels are {', '.join(CHANNELS)}"
                         if bad else "the graph sets no channel: nothing to bake")
    parsed = [parse_vary(v, g) for v in ([varies] if isinstance(varies, str) else varies)]
    keys, lengths = [v.key for v in parsed], [len(v.values) for v in parsed]
    if not parsed:
        raise GraphError(Problem(None, "--vary", "give at least one NODE.PARAM=VALUES"))
    for v in (v for v in parsed if keys.count(v.key) > 1):
        raise GraphError(Problem(v.node, f"params.{v.param}", "varied more than once"))
    if combine == "zip" and len(set(lengths)) > 1:
        have = ", ".join(f"{k} has {n}" for k, n in zip(keys, lengths, strict=True))
        raise GraphError(Problem(None, "--vary", f"--combine zip needs equal lengths: {have}"))
    job = BatchJob(g.to_dict(), str(g.base_dir) if g.base_dir else None, tuple(parsed),
                   combine, int(width), int(height), wanted, float(time), int(supersample),
                   str(Path(out_dir).resolve()))
    if job.count > MAX_VARIANTS:
        raise GraphError(Problem(None, "--vary", f"{job.count} variants ("
                                 f"{' x '.join(map(str, lengths))}) exceed the limit of "
                                 f"{MAX_VARIANTS}; split the batch"))
    problems: list[Problem] = []  # each value (a range: its ends), named by its 1st variant
    for axis, v in enumerate(parsed):
        spec = g.nodes[v.node].spec.param(v.param)
        for j in (0, len(v.values) - 1) if isinstance(v.values, range) else range(lengths[axis]):
            try:
                check_param(spec, v.values[j])
            except ValueError as e:
                err = GraphError(Problem(v.node, f"params.{v.param}", str(e)))
                problems += job.named(err, j * job.stride(axis)).problems[:10 - len(problems)]
    if problems:
        raise GraphError(problems)
    for k in range(job.count) if job.count <= FULL_CHECK else sorted({0, job.count - 1}):
        try:
            api.load(job.graph_of(k), base_dir=job.base_dir)
        except GraphError as e:
            raise job.named(e, k) from None
    return job


def thumbnail(codes: np.ndarray, size: int = THUMB) -> np.ndarray:
    """(h, w, 3) uint8, long side ``size`` (box filter), of a channel's PNG codes."""
    from PIL import Image

    h, w = codes.shape[:2]
    c8 = (codes >> 8).astype(np.uint8) if codes.dtype == np.uint16 else codes
    rgb = np.repeat(c8[:, :, :1], 3, 2) if c8.shape[2] < 3 else c8[:, :, :3]
    box = (max(1, round(w * size / max(w, h))), max(1, round(h * size / max(w, h))))
    return np.asarray(Image.fromarray(np.ascontiguousarray(rgb)).resize(box, Image.BOX))


def run_variant(job: BatchJob, k: int, resume: bool = False) -> dict:
    """Variant k's task: bake and write its texture set (resuming: read its thumbnail back)."""
    from texgraph import api
    from texgraph.images.imagecodec import decode_codes, encode_png, png_codes
    from texgraph.images.maps import encode_channel

    folder = Path(job.out_dir) / job.vid(k)
    done = resume and (folder / "manifest.json").exists()  # written last: all files are in
    if done:
        entry = json.loads((folder / "manifest.json").read_text())["channels"][job.thumb]
        thumb = thumbnail(decode_codes((folder / entry["file"]).read_bytes(), 1 << 40,
                                       1 << 40)[0])
    else:
        try:
            graph = api.load(job.graph_of(k), base_dir=job.base_dir)
            images = api.bake(graph, job.width, job.height, job.time, list(job.channels),
                              supersample=job.supersample)
        except (GraphError, EvaluationError) as e:  # the variant's own fault: not retried
            return {"variant": k, "error": e.problems if isinstance(e, GraphError) else
                    [e.problem()], "type": getattr(e, "node_type", None)}
        folder.mkdir(parents=True, exist_ok=True)
        manifest = {"graph": graph.name, "width": job.width, "height": job.height,
                    "time": job.time, "channels": {}}  # as `texgraph bake` writes it
        for name, arr in images.items():
            pixels, bits, srgb, entry = encode_channel(name, arr)
            write_atomic(folder / f"{name}.png", encode_png(pixels, bits, srgb))
            manifest["channels"][name] = {**entry, "file": f"{name}.png"}
            if name == job.thumb:
                thumb = thumbnail(png_codes(pixels, bits, srgb))
        write_text_atomic(folder / "manifest.json", json.dumps(manifest, indent=2) + "\n")
    return {"variant": k, "thumb": thumb, "resumed": done, "pid": os.getpid(),
            "rss": peak_rss()}


def _paste(sheets: dict, job: BatchJob, folder: Path, k: int, thumb: np.ndarray) -> None:
    """Variant k's labelled thumbnail into its open sheet, written and dropped when full."""
    from PIL import Image, ImageDraw

    from texgraph.images.imagecodec import encode_png

    s, col, row, cols = job.sheet_of(k)
    m = min(PER_SHEET, job.count - s * PER_SHEET)
    if s not in sheets:
        size = (cols * (THUMB + GAP) + GAP, math.ceil(m / cols) * (THUMB + LABEL + GAP) + GAP)
        sheets[s] = [Image.new("RGB", size, (24, 24, 24)), 0]
    x, y, (th, tw) = GAP + col * (THUMB + GAP), GAP + row * (THUMB + LABEL + GAP), thumb.shape[:2]
    sheets[s][0].paste(Image.fromarray(thumb), (x + (THUMB - tw) // 2, y + (THUMB - th) // 2))
    ImageDraw.Draw(sheets[s][0]).text((x + 1, y + THUMB), job.vid(k), fill=(200, 200, 200))
    sheets[s][1] += 1
    if sheets[s][1] == m:
        write_atomic(folder / sheet_name(s), encode_png(np.asarray(sheets.pop(s)[0]), 8, True))


def _write_index(folder: Path, job: BatchJob) -> None:
    """index.json (the head and one line per variant) and index.csv, streamed."""
    n, keys = job.count, [v.key for v in job.varies]
    with open_atomic(folder / "index.json") as raw:
        f = io.TextIOWrapper(raw, encoding="utf-8", newline="")
        f.write(json.dumps(job.describe(), indent=1)[:-2] + ',\n "variants": [\n')
        for k in range(n):
            f.write(json.dumps(job.row(k)) + (",\n" if k < n - 1 else "\n"))
        f.write("]}\n")
        f.detach()  # flushes
    with open_atomic(folder / "index.csv") as raw:
        f = io.TextIOWrapper(raw, encoding="utf-8", newline="")
        out = csv.writer(f, lineterminator="\n")
        out.writerow(["id", *keys, "dir", *job.channels, "manifest", "sheet", "col", "row"])
        for r in map(job.row, range(n)):
            out.writerow([r["id"], *(_text(r["params"][key]) for key in keys), r["dir"],
                          *(r["files"][ch] for ch in job.channels), r["files"]["manifest"],
                          r["sheet"], *r["cell"]])
        f.detach()


@dataclass(frozen=True)
class Rows(Sequence):
    """index.json's variants, each built from k on access."""

    job: BatchJob

    def __len__(self) -> int:
        return self.job.count

    def __getitem__(self, k):
        return self.job.row(range(self.job.count)[k])  # an int; IndexError past the end


def run_batch(graph, varies, *, combine: str = "product", width: int = 512,
              height: int | None = None, channels=None, time: float = 0.0,
              supersample: int = 1, scheduler: str | None = None, workers: int | None = None,
              out_dir="batch", resume: bool = False,
              on_variant: Callable[[Progress], None] | None = None,
              note: Callable[[str], None] | None = None) -> dict:
    """Bake every variant into ``out_dir`` (module doc); index.json's content (``variants``
    lazy), seconds, baked / resumed counts, peak RSS. ``scheduler``, ``workers``: connect's;
    ``resume``: keep the variants the same batch already wrote in ``out_dir``."""
    require()
    from distributed import as_completed

    job = make_batch(graph, varies, combine=combine, width=width, height=height,
                     channels=channels, time=time, supersample=supersample, out_dir=out_dir)
    folder = Path(job.out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    path, text = folder / JOB_FILE, json.dumps({"digest": job.digest, **job.describe()})
    if path.exists() and not (resume and path.read_text() == text):
        raise ScaleError(f"{folder} already holds a batch ({JOB_FILE}): " + (
            "a different one (graph, varies, size, channels, time or supersampling differ); "
            "choose another folder" if resume else "pass --resume to continue it"))
    write_text_atomic(path, text)
    prog, rss, sheets, pending, t0 = Progress(job.count), {}, {}, {}, perf_counter()
    with connect(scheduler, workers=workers) as client:
        if note and scheduler not in (None, "threads") and (link := dashboard_link(client)):
            note(f"Dask dashboard: {link}")
        if note:
            note(f"{job.count} variants on {len(client.nthreads())} worker(s)")
        ref = client.scatter(job, broadcast=True)

        def submit(k: int):
            pending[k] = client.submit(run_variant, ref, k, resume, retries=3, pure=False,
                                       key=f"variant-{job.digest}-{k}")
            return pending[k]

        # in order, at most 4 tasks per worker thread in flight: flat memory, few open sheets
        nxt = min(max(8, 4 * sum(client.nthreads().values())), job.count)
        queue = as_completed([submit(k) for k in range(nxt)])
        try:
            for fut in queue:
                res = fut.result()
                if "error" in res:  # raised here, naming the variant
                    err = job.named(GraphError(res["error"]), res["variant"])
                    p = err.problems[0]
                    raise err if res["type"] is None else EvaluationError(
                        p.node, res["type"], p.message, p.field)
                del pending[res["variant"]]
                if nxt < job.count:
                    queue.add(submit(nxt))
                    nxt += 1
                _paste(sheets, job, folder, res["variant"], res["thumb"])
                rss[str(res["pid"])] = max(rss.get(str(res["pid"]), 0), res["rss"])
                prog.done, prog.skipped = prog.done + 1, prog.skipped + res["resumed"]
                if on_variant:
                    on_variant(prog)
        except BaseException:
            client.cancel(list(pending.values()))
            raise
    baked = perf_counter()
    _write_index(folder, job)
    return {**job.describe(), "variants": Rows(job), "out_dir": str(folder),
            "baked": prog.done - prog.skipped, "resumed": prog.skipped,
            "scheduler": scheduler or "threads", "peak_rss": {"client": peak_rss(), "workers": rss},
            "seconds": {"bake": baked - t0, "total": perf_counter() - t0}}
