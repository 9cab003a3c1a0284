"""The node editor's responsiveness: headless Chromium (1440 x 920) on `texgraph serve` with
the shipped examples, started as tests/browser_support.py does. Medians (p95) over --reps.

* load: a 200-node graph built here (22 strands noise -> remap -> math -> clamp -> invert ->
  color_ramp -> hsv_adjust, a mix / blend tree, a layers stack, a height sum tree; checked
  by texgraph.load), ``texgraphEditor.load(g)`` + one ``drawMs()`` timed in the page, without
  ui positions (auto layout) and with them, interleaved; "next frame" adds the next
  requestAnimationFrame and a task after it. Target < 1 s.
* pan / zoom, 200 nodes: --frames steps of ``ds.offset`` (at fit, at scale 1) or
  ``ds.changeScale`` (0.3 .. 1.5), a ``drawMs()`` each; a real mouse drag on empty canvas
  with a rAF loop sampling frame intervals (headless rAF is capped near 60 Hz: 16.7 ms is
  the floor) and litegraph's draw() timed where it drew. Target < 16 ms (verdict on p95).
* slider on `layered`: NODE's title clicked (selects it), its seed set fresh (uncached
  renders per repetition), its PARAM slider dragged back and forth by the mouse for --drag
  s. Updates/s = ``previews()`` answers during the drag / its time; after mouse up: answers
  until ``ready()``, stale = those of another value than the final one, the final param =
  the slider's. A/B, interleaved: the page's /api/bake requests (node thumbnails) as they
  are, or held in the page until mouse up. Context: server render time (stats.times.total)
  and POST /api/render timed directly at full size (what a drag would get without the page's
  half-size drag previews). Target >= 10 /s, <= 1 stale.

    python bench/editor.py [--reps 5] [--frames 60] [--drag 4]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from browser_support import browser_page, service  # noqa: E402

import texgraph  # noqa: E402

ED = "window.texgraphEditor"
NODE, PARAM, LO, HI = "cobbles", "scale", 0.55, 0.9  # slider fractions: scale 2 .. 16
NOISES = [("fbm", {"octaves": 4}), ("perlin", {}), ("cells", {"jitter": 0.8}),
          ("turbulence", {"octaves": 4}), ("ridged", {"octaves": 3})]
OPS = ["multiply", "add", "maximum", "minimum", "subtract"]
CHAIN = [("remap", "value"), ("math", "a"), ("clamp", "value"), ("invert", "value"),
         ("color_ramp", "t"), ("hsv_adjust", "color")]  # one strand after its noise


def big_graph(size: int = 200, strands: int = 22) -> dict:
    """A `size`-node graph shaped like a large hand-made material (no ui positions)."""
    nodes: dict[str, dict] = {}
    colors, masks = [], []
    for k in range(strands):
        (kind, extra), prev = NOISES[k % len(NOISES)], f"s{k}_src"
        nodes[prev] = {"type": kind, "params": {**extra, "scale": 2.0 + k % 7, "seed": k}}
        if k % 3 == 0:
            nodes[f"s{k}_warp"] = {"type": "domain_warp", "params": {"amplitude": 0.2, "seed": k}}
            nodes[prev]["inputs"] = {"p": f"s{k}_warp"}
        prev += ".f2_f1" if kind == "cells" else ""
        tint = [(k * f) % 1 for f in (0.13, 0.29, 0.41)]
        more = {"math": ({"op": OPS[k % len(OPS)]}, {"b": f"s{k - 1}_remap" if k else 0.5}),
                "color_ramp": ({"stops": [[0.0, [0.05, 0.05, 0.05]], [1.0, tint]]}, {}),
                "hsv_adjust": ({"hue": (k * 0.05) % 1}, {})}
        for typ, socket in CHAIN:
            params, inputs = more.get(typ, ({}, {}))
            nodes[f"s{k}_{typ}"] = {"type": typ, "params": params,
                                    "inputs": {socket: prev, **inputs}}
            prev = f"s{k}_{typ}"
        colors.append(prev)
        masks.append(f"s{k}_clamp")
    while len(colors) > 5:  # a mix / blend tree down to the layer stack's 5 inputs
        pairs, colors = colors, colors[len(colors) // 2 * 2:]
        for i in range(0, len(pairs) - 1, 2):
            nid, (c0, c1), m = f"c{len(nodes)}", pairs[i:i + 2], masks[i % len(masks)]
            nodes[nid] = ({"type": "mix", "inputs": {"a": c0, "b": c1, "factor": m}} if i % 4
                          else {"type": "blend", "inputs": {"base": c0, "layer": c1, "mask": m},
                                "params": {"mode": ["overlay", "multiply", "screen"][i % 3]}})
            colors.append(nid)
    nodes["stack"] = {"type": "layers", "inputs": {"base": colors[0]}, "params": {"layers": [
        {"input": c, "mode": "normal", "opacity": 0.6, "mask": masks[i]}
        for i, c in enumerate(colors[1:])]}}
    heights = [f"h{i}" for i in range((size - len(nodes) + 1) // 2)]  # leaves + (leaves-1) sums
    for i, h in enumerate(heights):
        nodes[h] = {"type": "remap", "inputs": {"value": masks[i % len(masks)]},
                    "params": {"in_min": 0.0, "in_max": 1.0, "out_max": 0.01}}
    while len(heights) > 1:
        j = f"hsum{len(nodes)}"
        nodes[j] = {"type": "math", "inputs": {"a": heights[0], "b": heights[1]}}
        heights = heights[2:] + [j]
    if len(nodes) < size:
        nodes["height"] = {"type": "clamp", "inputs": {"value": heights[0]}}
        heights = ["height"]
    graph = {"texgraph": 1, "name": f"big{size}", "nodes": nodes, "outputs": {
        "diffuse": "stack", "height": heights[0], "specular": 0.2, "shininess": 30}}
    assert len(nodes) == size, len(nodes)
    texgraph.load(graph)  # raises GraphError when invalid
    return graph


LOAD_JS = """async (g) => {
  const ed = window.texgraphEditor; const t0 = performance.now();
  ed.load(g); const draw = ed.drawMs(); const t1 = performance.now();
  await new Promise((r) => requestAnimationFrame(() => setTimeout(r, 0)));
  return {draw, total: t1 - t0, frame: performance.now() - t0};
}"""
DRAW_JS = """([mode, one, frames]) => {
  const ed = window.texgraphEditor; const ds = ed.canvas.ds; const out = [];
  ed.fit(); if (one) ds.changeScale(1);
  for (let i = 0; i < frames; i++) {
    if (mode === "pan") ds.offset[0] += (i < frames / 2 ? 12 : -12) / ds.scale;
    else ds.changeScale(0.9 - 0.6 * Math.cos(2 * Math.PI * i / frames));
    out.push(ed.drawMs());
  }
  ed.fit(); return out;
}"""
SAMPLE_JS = """() => {
  const c = window.texgraphEditor.canvas; const s = window.__bench = {frames: [], draws: []};
  const draw = c.draw; s.restore = () => { c.draw = draw; s.stop = true; };
  c.draw = function (...a) { const dirty = this.dirty_canvas || this.dirty_bgcanvas;
    const t = performance.now(); const r = draw.apply(this, a);
    if (dirty) s.draws.push(performance.now() - t); return r; };
  const tick = (t) => { s.frames.push(t); if (!s.stop) requestAnimationFrame(tick); };
  requestAnimationFrame(tick);
}"""
EMPTY_SPOT_JS = """() => {  // the empty canvas point nearest the centre
  const ed = window.texgraphEditor; const r = ed.canvas.canvas.getBoundingClientRect();
  const boxes = [...ed.nodeIds(), "@outputs"].map((id) => ed.nodeRect(id)).filter(Boolean);
  const free = (x, y) => boxes.every((b) => x < b.x - 15 || x > b.x + b.width + 15
                                         || y < b.y - 15 || y > b.y + b.height + 15);
  let best = null; const d = (p) => Math.hypot(p.x - r.x - r.width / 2, p.y - r.y - r.height / 2);
  for (let x = r.x + 20; x < r.right - 20; x += 8) for (let y = r.y + 20; y < r.bottom - 20; y += 8)
    if (free(x, y) && (!best || d({x, y}) < d(best))) best = {x, y};
  return best;
}"""
# each /api/render: sent / answered (page ms), NODE's PARAM, server ms; /api/bake held
# while window.__hold (released at pointerup)
FETCH_JS = """([node, param]) => {
  const log = window.__renders = []; const held = []; const f0 = window.fetch;
  window.fetch = async (url, init) => {
    if (String(url).endsWith("/api/bake") && window.__hold) await new Promise((r) => held.push(r));
    if (!String(url).endsWith("/api/render")) return f0(url, init);
    const body = JSON.parse(init.body); window.__lastBody = init.body;
    const e = {sent: performance.now(), value: body.graph.nodes[node].params[param]};
    const r = await f0(url, init); const j = await r.clone().json().catch(() => ({}));
    e.done = performance.now(); e.server = (((j.stats || {}).times || {}).total || NaN) * 1000;
    log.push(e); return r;
  };
  document.addEventListener("pointerup", () => {
    window.__up = {t: performance.now(), n: window.texgraphEditor.previews()};
    window.__hold = false; for (const r of held.splice(0)) r();
  }, true);
}"""


def bench_load(page, graph, reps):
    page.evaluate(f"{ED}.load({json.dumps(graph)})")
    page.evaluate(f"{ED}.ready()")
    placed, empty = page.evaluate(f"{ED}.graph()"), {"texgraph": 1, "nodes": {}}
    res = {"auto": [], "placed": []}
    for rep in range(reps):
        for kind in (("auto", "placed") if rep % 2 == 0 else ("placed", "auto")):
            page.evaluate(f"{ED}.load({json.dumps(empty)})")
            page.wait_for_timeout(300)
            res[kind].append(page.evaluate(LOAD_JS, graph if kind == "auto" else placed))
    page.evaluate(f"{ED}.load({json.dumps(placed)})")
    page.evaluate(f"{ED}.ready()")
    return res


def bench_draw(page, reps, frames):  # pan at fit, pan at scale 1, zoom: interleaved
    res = {"pan_fit": [], "pan_1": [], "zoom": []}
    for _ in range(reps):
        for key, args in (("pan_fit", ["pan", False]), ("pan_1", ["pan", True]),
                          ("zoom", ["zoom", False])):
            res[key] += page.evaluate(DRAW_JS, [*args, frames])
    return res


def sweep(page, x0, x1, y0, y1, seconds, periods, step):
    """The mouse (button down) from (x0, y0) to (x1, y1) and back, `periods` times."""
    t0 = time.perf_counter()
    while (t := time.perf_counter() - t0) < seconds:
        f = 1 - abs((t * periods * 2 / seconds) % 2 - 1)  # 0 .. 1 .. 0
        page.mouse.move(x0 + (x1 - x0) * f, y0 + (y1 - y0) * f)
        time.sleep(step)


def bench_mouse_pan(page, reps, seconds=2.0):
    page.evaluate(f"{ED}.fit()")
    spot, res = page.evaluate(EMPTY_SPOT_JS), {"frames": [], "draws": [], "panned": True}
    for _ in range(reps if spot else 0):
        page.wait_for_timeout(300)
        before = page.evaluate(f"{ED}.canvas.ds.offset[0]")
        page.evaluate(SAMPLE_JS)
        page.mouse.move(spot["x"], spot["y"])
        page.mouse.down()
        sweep(page, spot["x"] + 1, spot["x"] + 150, spot["y"], spot["y"] + 50, seconds, 1, 0.008)
        res["panned"] &= abs(page.evaluate(f"{ED}.canvas.ds.offset[0]") - before) > 0.5
        page.mouse.up()
        s = page.evaluate("(() => { const s = window.__bench; s.restore(); return s; })()")
        res["frames"] += [b - a for a, b in zip(s["frames"], s["frames"][1:], strict=False)]
        res["draws"] += s["draws"]
        page.evaluate(f"{ED}.fit()")
    return res if spot else None


def bench_slider(page, reps, seconds):
    page.evaluate("location.hash = 'example=layered'")
    page.wait_for_function(f"{ED}.nodeIds().includes({json.dumps(NODE)})")
    page.evaluate(f"{ED}.ready()")
    page.evaluate(FETCH_JS, [NODE, PARAM])
    r = page.evaluate(f"{ED}.nodeRect({json.dumps(NODE)})")
    page.mouse.click(r["x"] + r["width"] / 2, r["y"] + 8)  # its title bar: selects it
    page.wait_for_function(f"{ED}.selected().join() === {json.dumps(NODE)} && "
                           "document.querySelectorAll('#nodes .node').length === 1")
    card = f'#nodes .node[data-node="{NODE}"]'
    slider = page.locator(f'{card} .param[data-param="{PARAM}"] input[type=range]')
    seed = page.locator(f'{card} .param[data-param="seed"] input[type=number]')
    out = {False: [], True: []}
    for rep in range(reps):
        for hold in ((False, True) if rep % 2 == 0 else (True, False)):
            seed.fill(str(1000 + 2 * rep + hold))
            seed.dispatch_event("change")
            page.evaluate(f"{ED}.ready()")
            b = slider.bounding_box()
            y, n0 = b["y"] + b["height"] / 2, len(page.evaluate("window.__renders"))
            page.mouse.move(b["x"] + b["width"] * LO, y)
            page.evaluate(f"window.__hold = {json.dumps(hold)}")
            page.mouse.down()
            d0 = page.evaluate(f"[performance.now(), {ED}.previews()]")
            sweep(page, b["x"] + b["width"] * LO, b["x"] + b["width"] * HI, y, y, seconds, 2,
                  0.012)
            page.mouse.up()
            page.evaluate(f"{ED}.ready()")
            up, log = page.evaluate("[window.__up, window.__renders]")
            final = page.evaluate(f"{ED}.graph().nodes[{json.dumps(NODE)}].params")[PARAM]
            log = log[n0:]
            out[hold].append({
                "rate": (up["n"] - d0[1]) / ((up["t"] - d0[0]) / 1000),
                "after": page.evaluate(f"{ED}.previews()") - up["n"],
                "stale": sum(e["value"] != final for e in log if e["done"] > up["t"]),
                "consistent": abs(final - float(slider.input_value())) < 1e-9
                              and bool(log) and log[-1]["value"] == final,
                "server": [e["server"] for e in log if e["server"] == e["server"]],
                "trip": [e["done"] - e["sent"] for e in log if e["done"] < up["t"]]})
    return out, json.loads(page.evaluate("window.__lastBody"))


def direct_render(url, body, n=8):
    """POST /api/render of the slider's graph, NODE's seed fresh each time: ms."""
    ms = []
    with httpx.Client(base_url=url, timeout=120) as c:
        for i in range(n):
            body["graph"]["nodes"][NODE]["params"]["seed"] = 50_000 + i
            t0 = time.perf_counter()
            c.post("/api/render", json=body).raise_for_status()
            ms.append((time.perf_counter() - t0) * 1e3)
    return ms


def med(xs):
    return statistics.median(xs) if xs else float("nan")


def row(name, xs, target="", ok=None, tail=True):
    """A table row: median, p95 (nearest rank), target, verdict ok(median, p95)."""
    m, p = med(xs), sorted(xs)[min(len(xs) - 1, int(0.95 * len(xs)))] if xs else float("nan")
    verdict = "" if ok is None else "met" if ok(m, p) else "NOT met"
    return f"| {name} | {m:.1f} | {f'{p:.1f}' if tail else ''} | {target} | {verdict} |"


def table(load, draw, mouse, slider, direct):
    lines = ["| measurement | median | p95 | target | verdict |", "|---|---|---|---|---|"]
    for kind, label in (("auto", "auto layout"), ("placed", "ui positions")):
        lines += [row(f"load 200 nodes ({label}): load() + drawMs() ms",
                      [r["total"] for r in load[kind]], "< 1000 ms", lambda m, p: m < 1000),
                  row("  of which drawMs() ms", [r["draw"] for r in load[kind]]),
                  row("  until the next frame ms", [r["frame"] for r in load[kind]],
                      "< 1000 ms", lambda m, p: m < 1000)]
    for key, label in (("pan_fit", "pan at fit-to-view"), ("pan_1", "pan at scale 1"),
                       ("zoom", "zoom 0.3 .. 1.5")):
        lines.append(row(f"drawMs() {label}, 200 nodes", draw[key], "< 16 ms",
                         lambda m, p: p < 16))
    if mouse:
        lines += [row("mouse pan at fit: rAF frame interval ms" + (
                      "" if mouse["panned"] else " (did NOT pan)"), mouse["frames"],
                      "16.7 ms (60 Hz cap)", lambda m, p: p < 18),
                  row("mouse pan at fit: litegraph draw() ms", mouse["draws"], "< 16 ms",
                      lambda m, p: p < 16)]
    for hold, label in ((False, ""), (True, " [bakes held]")):
        s = slider[hold]
        after, stale = [x["after"] for x in s], max(x["stale"] for x in s)
        ok = stale <= 1 and all(x["consistent"] for x in s)
        lines += [row(f"slider {NODE}.{PARAM}{label}: preview updates/s",
                      [x["rate"] for x in s], ">= 10 /s", lambda m, p: m >= 10, tail=False),
                  row("  preview round trip during drag ms", [v for x in s for v in x["trip"]]),
                  row("  server render (answers' stats) ms", [v for x in s for v in x["server"]]),
                  f"| after mouse up: answers (max) / stale (max) / final = slider | "
                  f"{med(after):g} ({max(after)}) / {stale} / "
                  f"{'yes' if all(x['consistent'] for x in s) else 'NO'} | | stale <= 1, final "
                  f"= slider, last preview of it | {'met' if ok else 'NOT met'} |"]
    ceiling = 1000 / med(direct)
    # context, not a target: a full-size render's rate, which the half-size drag previews beat
    lines += [row("POST /api/render direct, full size (fresh seed, idle page) ms", direct),
              f"| full-size renders per second, 1 / direct render | {ceiling:.1f} /s | | | |"]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--drag", type=float, default=4.0, help="seconds per slider drag")
    args = ap.parse_args()
    graph = big_graph(200)
    with tempfile.TemporaryDirectory() as tmp, service(Path(tmp)) as url:
        httpx.post(f"{url}/api/render", json={"graph": graph, "width": 64, "height": 64},
                   timeout=300).raise_for_status()  # in the service's limits, and warm
        with browser_page(url + "/#empty") as page:
            page.wait_for_function(f"{ED} && {ED}.canvas", timeout=60_000)
            page.evaluate(f"{ED}.ready()")
            load = bench_load(page, graph, args.reps)
            draw = bench_draw(page, args.reps, args.frames)
            mouse = bench_mouse_pan(page, args.reps)
            slider, body = bench_slider(page, args.reps, args.drag)
            version, errors = page.context.browser.version, list(page.errors)
        direct = direct_render(url, body)
    print(table(load, draw, mouse, slider, direct))
    print(f"\n{args.reps} repetitions ({args.frames} frames per draw series, {args.drag:g} s per "
          f"slider drag, preview {body['width']} px); {platform.machine()}, {os.cpu_count()} "
          f"CPUs, load average {os.getloadavg()[0]:.1f} (shared machine), Chromium {version} "
          "headless (software raster), service TEXGRAPH_THREADS=2.")
    if errors:
        print(f"page errors: {errors[:3]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
