// The graph editor: the document (texgraph/1 JSON) with its undo history, the node canvas
// that draws it, the add-node search box, keyboard shortcuts, the clipboard and the per-node
// thumbnails. The page (app.js) owns the preview and the param controls; it hears about
// every change through `onChange(doc, {structural})`. docs/editor.md documents the
// window.texgraphEditor contract built at the bottom.

import { CanvasView, THUMB } from "./canvas.js";
import {
  OUTPUTS_ID, emptyGraph, freshId, has, inputSockets, isObject, linkRefusal, links, normalise,
  feedsOf, outputSockets, pasteSnippet, removeNodes, renameNode, snippet, uiNodes, upstreamKey,
  writePath,
} from "./graphdoc.js";
import { History } from "./history.js";
import { layeredLayout } from "./layout.js";
import { SearchBox } from "./search.js";

const THUMB_JOBS = 2; // thumbnail bakes in flight at once
const TYPING = new Set(["input", "textarea", "select"]);

function typingIn(target) {
  return target && (TYPING.has(target.localName) || target.isContentEditable);
}

export class Editor {
  /** `lib`: the litegraph module; `host`: the element holding the <canvas>; `registry`:
   * Map type -> spec; `channels`: channel declarations; `bakeNode(graph, ref, size, signal)`
   * resolves to a data: URL (the page's POST /api/bake); `onChange(doc, info)`;
   * `onSelect(ids)`; `notify(text, kind)` shows a message; thumbnails wait while
   * `holdThumbs()` is true (the preview comes first). */
  constructor({ lib, host, registry, channels, bakeNode, onChange, onSelect, notify,
                holdThumbs = () => false }) {
    this.holdThumbs = holdThumbs;
    this.registry = registry;
    this.channels = channels;
    this.bakeNode = bakeNode;
    this.onChange = onChange;
    this.notify = notify;
    this.history = new History();
    this.doc = emptyGraph();
    this.time = 0;
    this.pointer = { x: 0, y: 0, over: false };
    this.clipboard = null; // the last copied snippet, when the system clipboard is refused
    this.thumbKeys = new Map(); // node id -> key of the thumbnail shown
    this.thumbQueue = new Set();
    this.thumbBusy = 0;
    const element = host.querySelector("canvas");
    this.element = element;
    this.view = new CanvasView(lib, element, registry, channels, {
      onEdit: () => this.commitCanvas(),
      onSelect: (ids) => onSelect(ids),
      onRefused: (why) => this.notify(why, "refused"),
      onLinkToEmpty: (info, e) => this.searchForLink(info, e),
    });
    this.search = new SearchBox(document.body);
    host.addEventListener("pointermove", (e) => {
      this.pointer = { x: e.clientX, y: e.clientY, over: true };
    });
    host.addEventListener("pointerleave", () => { this.pointer.over = false; });
    element.addEventListener("dblclick", (e) => {
      if (!this.nodeAt(e.clientX, e.clientY)) this.openSearch(e.clientX, e.clientY);
    });
    element.tabIndex = 0;
    document.addEventListener("keydown", (e) => this.key(e), true);
    document.addEventListener("copy", (e) => this.copy(e));
    document.addEventListener("paste", (e) => this.paste(e));
    // litegraph reports view changes from inside every draw: look once the view settles
    let viewTimer = null;
    this.view.canvas.ds.onChanged = () => {
      clearTimeout(viewTimer);
      viewTimer = setTimeout(() => this.scheduleThumbs(), 120);
    };
    setInterval(() => this.pumpThumbs(), 300);
  }

  // ---------------------------------------------------------------- document
  graph() {
    return JSON.parse(JSON.stringify(this.doc));
  }

  nodeIds() {
    return Object.keys(this.doc.nodes);
  }

  /** Open `graph` (any JSON: an invalid graph is drawn as far as it goes): positions for
   * nodes without one come from the layered layout; the history starts here. */
  load(graph) {
    this.doc = this.placed(normalise(graph));
    this.history.reset(JSON.stringify(this.doc));
    this.view.render(this.doc);
    this.view.fit();
    this.thumbKeys.clear();
    this.thumbQueue.clear();
    this.view.thumbs.clear();
    this.onChange(this.doc, { structural: true, loaded: true });
    this.scheduleThumbs();
  }

  /** `doc` with a ui position for every node (and the outputs node): a layered layout when
   * none has one, else new nodes go right of the others. */
  placed(doc) {
    const ids = [...Object.keys(doc.nodes), OUTPUTS_ID];
    const ui = uiNodes(doc);
    const missing = ids.filter((id) => !isObject(ui[id]) || !Number.isFinite(ui[id].x) || !Number.isFinite(ui[id].y));
    if (!missing.length) return doc;
    const feeds = new Map(ids.map((id) => [id, []]));
    for (const l of this.links(doc)) if (feeds.has(l.to)) feeds.get(l.to).push(l.from.node);
    const sizes = new Map(ids.map((id) => [id, this.view.boxSize(doc, id)]));
    const pos = layeredLayout(ids, feeds, (id) => sizes.get(id), [OUTPUTS_ID]);
    const placedOnes = ids.filter((id) => !missing.includes(id));
    if (!placedOnes.length) {
      for (const id of ids) ui[id] = pos.get(id);
    } else {
      const right = Math.max(...placedOnes.map((id) => ui[id].x + sizes.get(id)[0])) + 80;
      let y = Math.min(...placedOnes.map((id) => ui[id].y));
      for (const id of missing) {
        ui[id] = { x: right, y };
        y += sizes.get(id)[1] + 28;
      }
    }
    return doc;
  }

  links(doc) {
    return links(doc, this.registry);
  }

  /** Make `doc` the current graph as one undo step (`key`: coalesce with the open step). */
  apply(doc, { key = null, render = true } = {}) {
    const placed = this.placed(normalise(doc));
    const text = JSON.stringify(placed);
    this.doc = placed;
    if (!this.history.push(text, key)) return false;
    if (render) this.view.render(this.doc);
    this.onChange(this.doc, { structural: render });
    this.scheduleThumbs();
    return true;
  }

  commitCanvas() {
    this.apply(this.view.derive(this.doc), { render: true });
  }

  /** Set one param of node `id` (undefined removes it). Edits of the same param coalesce
   * until closeStep() (the page calls it when a slider drag ends or a value is committed). */
  setParam(id, name, value) {
    const node = this.doc.nodes[id];
    if (!isObject(node)) return;
    if (!isObject(node.params)) node.params = {};
    if (value === undefined) delete node.params[name];
    else node.params[name] = value;
    const spec = this.registry.get(node.type);
    const decl = spec && spec.params.find((p) => p.name === name);
    const structural = Boolean(decl && decl.kind === "stack"); // sockets per entry
    const key = `param:${id}:${name}`;
    this.history.push(JSON.stringify(this.doc), key);
    if (structural) this.view.render(this.doc);
    else this.view.refreshNode(id);
    this.onChange(this.doc, { structural: false, node: id });
    this.scheduleThumbs();
  }

  closeStep() {
    this.history.close();
  }

  undo() {
    const s = this.history.undo();
    if (s !== null) this.restore(s);
  }

  redo() {
    const s = this.history.redo();
    if (s !== null) this.restore(s);
  }

  restore(text) {
    this.doc = JSON.parse(text);
    this.view.render(this.doc);
    this.onChange(this.doc, { structural: true });
    this.scheduleThumbs();
  }

  rename(from, to) {
    const doc = this.graph();
    const why = renameNode(doc, from, to, this.registry);
    if (why) {
      this.notify(`rename ${from}: ${why}`, "refused");
      return false;
    }
    const sel = this.view.selectedIds().map((id) => (id === from ? to : id));
    this.apply(doc);
    this.view.select(sel);
    return true;
  }

  addNode(spec, at, link = null) {
    const doc = this.graph();
    const id = freshId(doc, spec.type);
    doc.nodes[id] = { type: spec.type };
    uiNodes(doc)[id] = this.freeSpot(at, this.view.boxSize(doc, id));
    if (link) this.connectNew(doc, id, spec, link);
    this.apply(doc);
    this.view.select([id]);
    return id;
  }

  /** Wire the new node `id` to the socket a dragged link came from. */
  connectNew(doc, id, spec, link) {
    if (link.fromOutput) {
      const socket = inputSockets(spec, doc.nodes[id]).find((s) => !linkRefusal(link.type, s.type));
      const src = doc.nodes[link.node];
      const outs = outputSockets(this.registry.get(src && src.type));
      if (socket) writePath(doc, id, socket.path, outs.length > 1 ? `${link.node}.${link.socket}` : link.node);
    } else {
      const out = outputSockets(spec).find((o) => !linkRefusal(o.type, link.type));
      if (!out) return;
      const ref = spec.outputs.length > 1 ? `${id}.${out.name}` : id;
      const target = this.view.byId.get(link.node);
      const slot = target && target.inputs.find((s) => s.tgKey === link.socket);
      if (slot) writePath(doc, link.node, slot.tgPath, ref);
    }
  }

  /** The first spot at or below `at` where a box of `size` overlaps no node. */
  freeSpot(at, [w, h]) {
    const boxes = [...this.view.byId.keys()].map((id) => {
      const n = this.view.byId.get(id);
      const t = this.view.lib.LiteGraph.NODE_TITLE_HEIGHT;
      return [n.pos[0], n.pos[1] - t, n.size[0], n.size[1] + t];
    });
    const gap = 12;
    let y = at.y;
    for (let tries = 0; tries < 500; tries++) {
      const hit = boxes.find(([bx, by, bw, bh]) => at.x < bx + bw + gap && at.x + w + gap > bx
        && y < by + bh + gap && y + h + gap > by);
      if (!hit) break;
      y = hit[1] + hit[3] + gap + 1;
    }
    return { x: Math.round(at.x), y: Math.round(y) };
  }

  deleteSelection() {
    const ids = this.view.selectedIds().filter((id) => id !== OUTPUTS_ID);
    if (!ids.length) return;
    const doc = this.graph();
    removeNodes(doc, ids, this.registry);
    this.apply(doc);
  }

  // ---------------------------------------------------------------- search box
  openSearch(x, y, { filter = null, title = "add node", link = null } = {}) {
    const at = this.view.toGraph(x, y);
    const specs = [...this.registry.values()].filter((s) => !filter || filter(s));
    this.search.open({ x, y, specs, title, onPick: (spec) => this.addNode(spec, at, link) });
  }

  searchForLink(info, e) {
    const compatible = info.fromOutput
      ? (s) => inputSockets(s, {}).some((i) => !linkRefusal(info.type, i.type))
      : (s) => s.outputs.some((o) => !linkRefusal(o.type, info.type));
    const what = info.fromOutput ? `taking ${info.type} from ${info.node}.${info.socket}`
      : `feeding ${info.node}.${info.socket} (${info.type})`;
    // after litegraph has finished the drop (it resets its link state on this pointerup)
    setTimeout(() => this.openSearch(e.clientX, e.clientY, { filter: compatible,
                                                            title: `add a node ${what}`, link: info }), 0);
  }

  /** The id of the node box under page point (x, y), if any. */
  nodeAt(x, y) {
    return [...this.view.byId.keys()].find((id) => {
      const r = this.view.nodeRect(id);
      return r && x >= r.x && x <= r.x + r.width && y >= r.y && y <= r.y + r.height;
    });
  }

  // ---------------------------------------------------------------- keyboard, clipboard
  key(e) {
    if (this.search.isOpen || typingIn(e.target)) return;
    const mod = e.ctrlKey || e.metaKey;
    const k = e.key.toLowerCase();
    let handled = true;
    if (e.key === "Tab" && this.pointer.over) {
      this.openSearch(this.pointer.x, this.pointer.y);
    } else if (mod && k === "z" && !e.shiftKey) {
      this.undo();
    } else if ((mod && k === "z" && e.shiftKey) || (mod && k === "y")) {
      this.redo();
    } else if (e.key === "Delete" || e.key === "Backspace") {
      this.deleteSelection();
    } else if (mod && (k === "c" || k === "v" || k === "x")) {
      // the copy / paste events follow (the browser's own command): only keep litegraph
      // from handling the key with its private clipboard
      e.stopPropagation();
      return;
    } else if (!mod && k === "f") {
      this.view.fit();
    } else {
      handled = false;
    }
    if (handled) {
      e.preventDefault();
      e.stopPropagation();
    }
  }

  copyText() {
    const ids = this.view.selectedIds().filter((id) => id !== OUTPUTS_ID);
    return ids.length ? JSON.stringify(snippet(this.doc, ids, this.registry), null, 2) : null;
  }

  copy(e) {
    if (typingIn(e.target) || this.search.isOpen) return;
    const text = this.copyText();
    if (!text) return;
    e.clipboardData.setData("text/plain", text);
    this.clipboard = text;
    e.preventDefault();
    this.notify(`copied ${this.view.selectedIds().length} node(s)`, "info");
  }

  paste(e) {
    if (typingIn(e.target) || this.search.isOpen) return;
    const text = (e.clipboardData && e.clipboardData.getData("text/plain")) || this.clipboard;
    if (!text) return;
    e.preventDefault();
    this.pasteText(text);
  }

  pasteText(text) {
    let data;
    try {
      data = JSON.parse(text);
    } catch (err) {
      this.notify(`paste: the clipboard is not JSON (${err.message})`, "refused");
      return null;
    }
    const doc = this.graph();
    const r = this.element.getBoundingClientRect();
    const p = this.pointer.over ? this.pointer : { x: r.left + r.width / 3, y: r.top + r.height / 3 };
    let ids;
    try {
      ids = pasteSnippet(doc, data, this.view.toGraph(p.x, p.y), this.registry);
    } catch (err) {
      this.notify(`paste: ${err.message}`, "refused");
      return null;
    }
    this.apply(doc);
    this.view.select(ids);
    return ids;
  }

  // ---------------------------------------------------------------- thumbnails
  setTime(t) {
    this.time = t;
    this.scheduleThumbs();
  }

  /** Which thumbnails are out of date: on-screen nodes whose upstream changed. */
  scheduleThumbs() {
    const feeds = feedsOf(this.doc, this.registry);
    for (const id of this.view.visibleIds()) {
      const n = this.view.byId.get(id);
      if (!n || !n.tgThumb) continue;
      if (this.thumbKeys.get(id) !== this.thumbKey(id, feeds)) this.thumbQueue.add(id);
    }
    this.pumpThumbs();
  }

  thumbKey(id, feeds) {
    return `${this.time}|${upstreamKey(this.doc, id, this.registry, feeds)}`;
  }

  pumpThumbs() {
    if (this.holdThumbs()) return; // the periodic pump tries again
    const feeds = this.thumbQueue.size ? feedsOf(this.doc, this.registry) : null;
    while (this.thumbBusy < THUMB_JOBS && this.thumbQueue.size) {
      const id = this.thumbQueue.values().next().value;
      this.thumbQueue.delete(id);
      if (!has(this.doc.nodes, id)) continue;
      const key = this.thumbKey(id, feeds);
      if (this.thumbKeys.get(id) === key) continue;
      this.thumbBusy++;
      this.thumbKeys.set(id, key);
      const graph = this.graph();
      this.bakeNode(graph, id, THUMB, this.time)
        .then((url) => {
          if (this.thumbKeys.get(id) !== key) return; // an edit since: a newer one is queued
          const img = new Image();
          img.onload = () => this.view.setThumb(id, img);
          img.src = url;
        })
        .catch(() => {
          if (this.thumbKeys.get(id) === key) this.view.setThumb(id, null);
        })
        .finally(() => {
          this.thumbBusy--;
          this.pumpThumbs();
        });
    }
  }

  thumbnailsShown() {
    return [...this.view.thumbs].filter(([id, img]) => img && has(this.doc.nodes, id)).map(([id]) => id);
  }
}
