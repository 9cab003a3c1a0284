// The node canvas: a view of the graph document drawn by @comfyorg/litegraph (see
// docs/editor.md for why). The document (texgraph/1 JSON) is the model; `render(doc)`
// rebuilds the litegraph graph from it, and the only edits made inside litegraph -- links
// drawn or dragged off, nodes moved -- come back through `derive(doc)`, which reads them into
// a copy of the document. Everything else (add, delete, paste, rename, undo) edits the
// document and re-renders. Coordinates: litegraph's graph units = ui.nodes x / y (the
// top-left of a node's title bar); page CSS pixels = canvas rect + (graph + offset) * scale.

import {
  OUTPUTS_ID, channelSockets, has, inputSockets, isObject, linkRefusal, links, outputSockets,
  parseRef, readPath, wouldCycle, writePath,
} from "./graphdoc.js";

export const SOCKET_COLORS = { float: "#a7aebb", color: "#e8b54a", vector: "#5fa4ff" };
const CATEGORY_COLORS = {
  noise: "#35557f", pattern: "#564680", texture: "#3b6a55", color: "#7f5535",
  composite: "#74385a", math: "#48535f", vector: "#2c6974", convert: "#5c5735",
  input: "#386638",
};
const WIDTH = 200;
const LINE = 14;
export const THUMB = 64;
const ERROR = "#ff6b6b";

function fmt(v) {
  if (typeof v === "number") return Number.isInteger(v) ? String(v) : String(Math.round(v * 1000) / 1000);
  if (Array.isArray(v)) {
    return v.length <= 4 && v.every((x) => typeof x === "number") ? `[${v.map(fmt).join(", ")}]`
      : `${v.length} entries`;
  }
  return typeof v === "string" ? (v.startsWith("data:") ? "embedded" : v.slice(0, 18)) : JSON.stringify(v);
}

/** The lines a node box shows under its sockets: its type, then up to 3 params it sets. */
export function summaryLines(spec, node) {
  const params = isObject(node && node.params) ? node.params : {};
  const lines = [`${node && node.type ? node.type : "?"}${spec ? "" : " (unknown type)"}`];
  const names = spec ? spec.params.map((p) => p.name).filter((n) => n in params) : Object.keys(params);
  for (const n of names.slice(0, 3)) lines.push(`${n}: ${fmt(params[n])}`);
  if (names.length > 3) lines.push(`+${names.length - 3} more`);
  return lines;
}

export class CanvasView {
  /**
   * `lib`: the litegraph module; `element`: the <canvas>; `registry`: Map type -> spec;
   * `channels`: the material channel declarations. Callbacks: `onEdit()` after an edit made
   * inside the canvas, `onSelect(ids)`, `onRefused(text)`, `onLinkToEmpty(info, event)`.
   */
  constructor(lib, element, registry, channels, callbacks) {
    this.lib = lib;
    this.element = element;
    this.registry = registry;
    this.channels = channels;
    this.cb = callbacks;
    this.doc = null;
    this.byId = new Map();
    this.drawn = new Set(); // "id|path" of the links drawn at the last render
    this.problems = new Map(); // node id -> messages
    this.thumbs = new Map(); // node id -> HTMLImageElement
    this.loading = false;
    this.pending = false;
    const { LGraph, LGraphCanvas, LiteGraph } = lib;
    LiteGraph.release_link_on_empty_shows_menu = false;
    LiteGraph.alt_drag_do_clone_nodes = false; // a clone would bypass the document
    // Every drop is tried; onConnectInput decides with the engine's conversion rules and
    // says why when it refuses (litegraph's own type check would refuse silently).
    LiteGraph.isValidConnection = () => true;
    this.graph = new LGraph();
    const canvas = new LGraphCanvas(element, this.graph, { skip_render: false });
    this.canvas = canvas;
    canvas.allow_searchbox = false; // our search box: see editor.js
    canvas.processContextMenu = () => {}; // litegraph's menus edit outside the document
    canvas.render_canvas_border = false;
    canvas.show_info = false;
    canvas.render_shadows = false; // blurred shadows cost more than the rest of a frame in software raster
    canvas.low_quality_zoom_threshold = 0.35; // titles and socket names stay readable at fit-to-view
    canvas.default_connection_color_byType = { ...SOCKET_COLORS };
    canvas.default_connection_color_byTypeOff = { ...SOCKET_COLORS };
    Object.assign(LGraphCanvas.link_type_colors, SOCKET_COLORS);
    canvas.onNodeMoved = () => this.changed();
    // a rebuild clears and restores the selection: not a change the page should hear about
    canvas.onSelectionChange = () => { if (!this.loading) this.cb.onSelect(this.selectedIds()); };
    canvas.linkConnector.events.addEventListener("dropped-on-canvas", (e) => {
      const lc = canvas.linkConnector;
      const first = lc.renderLinks[0];
      if (!first || lc.state.draggingExistingLinks) return; // dragging a link off: unlink
      const node = first.node;
      const fromOutput = lc.state.connectingTo === "input";
      const slot = first.fromSlot;
      this.cb.onLinkToEmpty({ node: node.tgId, socket: slot.tgKey || slot.name,
                              type: slot.type, fromOutput }, e.detail);
    });
    this.resize();
    new ResizeObserver(() => this.resize()).observe(element.parentElement);
  }

  resize() {
    const box = this.element.parentElement.getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.floor(box.width));
    const h = Math.max(1, Math.floor(box.height));
    if (this.element.width !== w * dpr || this.element.height !== h * dpr) {
      this.element.width = w * dpr;
      this.element.height = h * dpr;
      this.element.style.width = `${w}px`;
      this.element.style.height = `${h}px`;
      this.canvas.setDirty(true, true);
    }
  }

  spec(id) {
    const n = this.doc.nodes[id];
    return isObject(n) ? this.registry.get(n.type) : undefined;
  }

  /** Rebuild the litegraph graph from `doc` (positions from doc.ui.nodes; every node must
   * have one). Keeps the view (pan / zoom) and the selection of ids that still exist. */
  render(doc) {
    const keep = new Set(this.selectedIds());
    this.doc = doc;
    this.loading = true;
    try {
      this.graph.clear();
      this.byId.clear();
      this.drawn.clear();
      const ui = isObject(doc.ui) && isObject(doc.ui.nodes) ? doc.ui.nodes : {};
      const ids = [...Object.keys(doc.nodes), OUTPUTS_ID];
      for (const id of ids) {
        const n = this.makeNode(id);
        const p = isObject(ui[id]) ? ui[id] : { x: 0, y: 0 };
        n.pos = [Number(p.x) || 0, (Number(p.y) || 0) + this.lib.LiteGraph.NODE_TITLE_HEIGHT];
        this.graph.add(n);
        this.byId.set(id, n);
      }
      for (const l of links(doc, this.registry)) {
        const src = this.byId.get(l.from.node);
        const dst = this.byId.get(l.to);
        if (!src || !dst || l.from.node === OUTPUTS_ID) continue;
        const oi = l.from.output == null ? 0 : src.outputs.findIndex((o) => o.name === l.from.output);
        const key = l.path[0] === "inputs" || l.path[0] === "outputs" ? l.path[1]
          : `${l.path[1]}[${l.path[2]}].${l.path[3]}`;
        const ii = dst.inputs.findIndex((s) => s.tgKey === key);
        if (oi < 0 || oi >= src.outputs.length || ii < 0) continue; // dangling: the validator says so
        src.connect(oi, dst, ii);
        this.drawn.add(`${l.to}|${key}`);
      }
      const sel = [...keep].map((id) => this.byId.get(id)).filter(Boolean);
      if (sel.length) this.canvas.selectNodes(sel);
    } finally {
      this.loading = false;
    }
    if (this.selectedIds().length !== keep.size) this.cb.onSelect(this.selectedIds());
    this.canvas.setDirty(true, true);
  }

  makeNode(id) {
    const { LGraphNode } = this.lib;
    const isOut = id === OUTPUTS_ID;
    const node = isOut ? null : this.doc.nodes[id];
    const spec = isOut ? null : this.spec(id);
    const n = new LGraphNode(isOut ? "material outputs" : id);
    n.tgId = id;
    const sockets = isOut ? channelSockets(this.channels) : inputSockets(spec, node);
    for (const s of sockets) {
      const slot = n.addInput(s.name, s.type);
      slot.tgKey = s.key;
      slot.tgPath = s.path;
      slot.color_on = slot.color_off = SOCKET_COLORS[s.type];
    }
    for (const o of outputSockets(spec)) {
      const slot = n.addOutput(o.name, o.type);
      slot.color_on = slot.color_off = SOCKET_COLORS[o.type];
    }
    const lines = isOut ? [] : summaryLines(spec, node);
    const rows = Math.max(n.inputs.length, n.outputs.length, 1);
    const { NODE_SLOT_HEIGHT } = this.lib.LiteGraph;
    const top = rows * NODE_SLOT_HEIGHT + 4;
    const hasThumb = !isOut && spec && spec.outputs.length > 0;
    n.size = [WIDTH, top + lines.length * LINE + (hasThumb ? THUMB + 8 : 0) + 4];
    n.color = isOut ? "#2d5a2d" : (spec ? CATEGORY_COLORS[spec.category] || "#444b55" : "#5a2a2a");
    n.bgcolor = "#23272f";
    if (isOut) n.removable = false;
    n.tgLines = lines;
    n.tgTop = top;
    n.tgThumb = hasThumb;
    const view = this;
    n.onConnectInput = function (slotIndex, _type, output, origin) {
      if (view.loading) return true;
      const why = view.refusal(origin, output, this, this.inputs[slotIndex]);
      if (why) view.cb.onRefused(why);
      return !why;
    };
    n.onConnectionsChange = () => this.changed();
    n.onDrawForeground = function (ctx) { view.drawBox(this, ctx); };
    return n;
  }

  /** Why linking output `output` of `origin` into input `input` of `target` is refused. */
  refusal(origin, output, target, input) {
    if (!origin || origin.tgId === undefined || !input) return "not a texgraph socket";
    if (input.type !== "*" && output.type !== "*") {
      const why = linkRefusal(output.type, input.type);
      if (why) return `${origin.tgId}.${output.name} -> ${target.tgId}.${input.name}: ${why}`;
    }
    if (wouldCycle(this.doc, origin.tgId, target.tgId, this.registry)) {
      return `${origin.tgId} -> ${target.tgId} would make a cycle: ${target.tgId} already feeds ${origin.tgId}`;
    }
    return null;
  }

  drawBox(n, ctx) {
    const [w, h] = n.size;
    const titleH = this.lib.LiteGraph.NODE_TITLE_HEIGHT;
    ctx.save();
    ctx.font = "11px system-ui, sans-serif";
    ctx.textAlign = "left";
    let y = n.tgTop;
    const detail = !this.canvas.low_quality; // text too small to read is not drawn
    n.tgLines.forEach((text, i) => {
      if (detail) {
        ctx.fillStyle = i === 0 ? "#8fb7ff" : "#aab1bd";
        ctx.fillText(text, 8, y + 10);
      }
      y += LINE;
    });
    if (n.tgThumb) {
      const img = this.thumbs.get(n.tgId);
      const x = (w - THUMB) / 2;
      ctx.fillStyle = "#15171c";
      ctx.fillRect(x, y + 4, THUMB, THUMB);
      if (img && img.complete && img.naturalWidth) ctx.drawImage(img, x, y + 4, THUMB, THUMB);
    }
    const msgs = this.problems.get(n.tgId);
    if (msgs && msgs.length) {
      ctx.strokeStyle = ERROR;
      ctx.lineWidth = 2;
      ctx.strokeRect(-1, -titleH - 1, w + 2, h + titleH + 2);
      ctx.fillStyle = ERROR;
      ctx.font = "11px system-ui, sans-serif";
      if (detail) msgs.slice(0, 3).forEach((m, i) => ctx.fillText(m.slice(0, 60), 0, h + 14 + i * LINE));
    }
    ctx.restore();
  }

  /** Redraw node `id`'s summary after a param edit (its sockets are unchanged). */
  refreshNode(id) {
    const n = this.byId.get(id);
    if (!n || id === OUTPUTS_ID) return;
    n.tgLines = summaryLines(this.spec(id), this.doc.nodes[id]);
    n.size[1] = n.tgTop + n.tgLines.length * LINE + (n.tgThumb ? THUMB + 8 : 0) + 4;
    this.canvas.setDirty(true, false);
  }

  /** Mark nodes with the validator's messages (Map id -> [text]); redraws. */
  setProblems(byNode) {
    this.problems = byNode;
    this.canvas.setDirty(true, false);
  }

  setThumb(id, img) {
    this.thumbs.set(id, img);
    this.canvas.setDirty(true, false);
  }

  changed() {
    if (this.loading || this.pending) return;
    // A replaced link arrives as a disconnect then a connect: one edit.
    this.pending = true;
    queueMicrotask(() => {
      this.pending = false;
      this.cb.onEdit();
    });
  }

  /** `doc` with what was edited inside the canvas read back: links and positions. */
  derive(doc) {
    const out = JSON.parse(JSON.stringify(doc));
    const ui = out.ui = isObject(out.ui) ? out.ui : {};
    ui.nodes = isObject(ui.nodes) ? ui.nodes : {};
    const titleH = this.lib.LiteGraph.NODE_TITLE_HEIGHT;
    for (const [id, n] of this.byId) {
      if (!has(out.nodes, id) && id !== OUTPUTS_ID) continue;
      ui.nodes[id] = { x: Math.round(n.pos[0]), y: Math.round(n.pos[1] - titleH) };
      for (const slot of n.inputs) {
        const link = slot.link != null ? this.graph.getLink(slot.link) : null;
        const src = link ? this.graph.getNodeById(link.origin_id) : null;
        if (src && src.tgId !== undefined) {
          const name = src.outputs[link.origin_slot].name;
          const old = parseRef(readPath(out, id, slot.tgPath));
          const same = old && old.node === src.tgId &&
            (old.output === name || (old.output == null && link.origin_slot === 0));
          if (!same) writePath(out, id, slot.tgPath, src.outputs.length > 1 ? `${src.tgId}.${name}` : src.tgId);
        } else if (this.drawn.has(`${id}|${slot.tgKey}`)) {
          writePath(out, id, slot.tgPath, undefined);
        }
      }
    }
    return out;
  }

  selectedIds() {
    return [...this.canvas.selectedItems].map((n) => n.tgId).filter((id) => id !== undefined);
  }

  select(ids) {
    this.canvas.deselectAll();
    const nodes = ids.map((id) => this.byId.get(id)).filter(Boolean);
    if (nodes.length) this.canvas.selectNodes(nodes);
    this.canvas.setDirty(true, false);
  }

  /** Graph units under a page point (clientX, clientY). */
  toGraph(clientX, clientY) {
    const r = this.element.getBoundingClientRect();
    const ds = this.canvas.ds;
    return { x: (clientX - r.left) / ds.scale - ds.offset[0], y: (clientY - r.top) / ds.scale - ds.offset[1] };
  }

  toPage(x, y) {
    const r = this.element.getBoundingClientRect();
    const ds = this.canvas.ds;
    return { x: r.left + (x + ds.offset[0]) * ds.scale, y: r.top + (y + ds.offset[1]) * ds.scale };
  }

  /** A node's box (title bar included) in page CSS pixels. */
  nodeRect(id) {
    const n = this.byId.get(id);
    if (!n) return null;
    const titleH = this.lib.LiteGraph.NODE_TITLE_HEIGHT;
    const a = this.toPage(n.pos[0], n.pos[1] - titleH);
    const b = this.toPage(n.pos[0] + n.size[0], n.pos[1] + n.size[1]);
    return { x: a.x, y: a.y, width: b.x - a.x, height: b.y - a.y };
  }

  socketPosition(id, side, name) {
    const n = this.byId.get(id);
    if (!n) return null;
    const list = side === "in" ? n.inputs : n.outputs;
    const i = list.findIndex((s) => (s.tgKey || s.name) === name);
    if (i < 0) return null;
    const [x, y] = side === "in" ? n.getInputPos(i) : n.getOutputPos(i);
    return this.toPage(x, y);
  }

  /** Ids of nodes whose box is at least partly on screen (graph units: no DOM reads, so
   * it is cheap to ask after every pan). */
  visibleIds() {
    const ds = this.canvas.ds;
    const dpr = window.devicePixelRatio || 1;
    const x0 = -ds.offset[0];
    const y0 = -ds.offset[1];
    const x1 = x0 + this.element.width / dpr / ds.scale;
    const y1 = y0 + this.element.height / dpr / ds.scale;
    const titleH = this.lib.LiteGraph.NODE_TITLE_HEIGHT;
    const out = [];
    for (const [id, n] of this.byId) {
      const bx = n.pos[0];
      const by = n.pos[1] - titleH;
      if (bx < x1 && bx + n.size[0] > x0 && by < y1 && by + n.size[1] + titleH > y0) out.push(id);
    }
    return out;
  }

  /** Pan and zoom so every node is on screen (at most 1:1). */
  fit() {
    if (!this.byId.size) return;
    const titleH = this.lib.LiteGraph.NODE_TITLE_HEIGHT;
    let x0 = Infinity; let y0 = Infinity; let x1 = -Infinity; let y1 = -Infinity;
    for (const n of this.byId.values()) {
      x0 = Math.min(x0, n.pos[0]); y0 = Math.min(y0, n.pos[1] - titleH);
      x1 = Math.max(x1, n.pos[0] + n.size[0]); y1 = Math.max(y1, n.pos[1] + n.size[1] + 30);
    }
    const r = this.element.getBoundingClientRect();
    const pad = 30;
    const scale = Math.min(1, (r.width - 2 * pad) / (x1 - x0), (r.height - 2 * pad) / (y1 - y0));
    const ds = this.canvas.ds;
    ds.scale = Math.max(0.1, scale);
    ds.offset[0] = (r.width / ds.scale - (x1 - x0)) / 2 - x0;
    ds.offset[1] = (r.height / ds.scale - (y1 - y0)) / 2 - y0;
    this.canvas.setDirty(true, true);
  }

  /** Size [w, h] of node `id`'s box including its title bar, as render() would draw it. */
  boxSize(doc, id) {
    const saved = this.doc;
    this.doc = doc;
    try {
      const n = this.makeNode(id);
      return [n.size[0], n.size[1] + this.lib.LiteGraph.NODE_TITLE_HEIGHT];
    } finally {
      this.doc = saved;
    }
  }

  /** One full redraw, timed (ms): the benchmark's pan / zoom frame. */
  timedDraw() {
    const t0 = performance.now();
    this.canvas.draw(true, true);
    return performance.now() - t0;
  }
}
