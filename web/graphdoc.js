// The editor's model: a texgraph/1 graph as plain JSON, and the edits the canvas makes to it.
// Pure functions over plain data (no DOM), so they run under `node --test` (tests/js/).
//
// Conventions (docs/format.md): an input is a link ("id" = that node's first output, or
// "id.output") or a literal; a stack param's entries hold links in their declared entry
// inputs (socket key "layers[0].input"); the material outputs are the pseudo node
// OUTPUTS_ID, one input socket per channel. Conversions: float -> color/vector broadcast,
// color -> float luminance, anything else (color <-> vector, vector -> float) is refused.

export const OUTPUTS_ID = "@outputs";
// texgraph's id rule (texgraph/core/graph.py ID_PATTERN, Python's Unicode \w): a letter of
// any script, _ or a non-decimal number, then letters, numbers, _ or -; 64 at most.
const ID_RE = /^[\p{L}\p{Nl}\p{No}_][\p{L}\p{N}_-]{0,63}$/u;

/** Own keys only: a node may be called "constructor" or "__proto__". */
export function has(obj, key) {
  return obj !== null && typeof obj === "object" && Object.hasOwn(obj, key);
}

/** obj[key] = value, also for "__proto__" (which plain assignment would not store). */
export function setOwn(obj, key, value) {
  Object.defineProperty(obj, key, { value, enumerable: true, writable: true, configurable: true });
}

export function clone(value) {
  return value === undefined ? undefined : JSON.parse(JSON.stringify(value));
}

export function isObject(v) {
  return v !== null && typeof v === "object" && !Array.isArray(v);
}

/** A graph with every container the editor writes to, leaving what it does not know alone. */
export function normalise(graph) {
  const g = isObject(graph) ? clone(graph) : {};
  if (g.texgraph === undefined) g.texgraph = 1;
  if (!isObject(g.nodes)) g.nodes = {};
  if (!isObject(g.outputs)) g.outputs = {};
  return g;
}

export function emptyGraph(name = "untitled") {
  return { texgraph: 1, name, nodes: {}, outputs: {} };
}

/** "id" | "id.output" -> {node, output|null}; null for anything that is not a link. */
export function parseRef(ref) {
  if (typeof ref !== "string" || !ref) return null;
  const dot = ref.indexOf(".");
  return dot < 0 ? { node: ref, output: null } : { node: ref.slice(0, dot), output: ref.slice(dot + 1) };
}

/** Why a link from an `from` socket into a `to` socket is refused, or null if it connects. */
export function linkRefusal(from, to) {
  if (!from || !to || from === to) return null;
  if (from === "float" && (to === "color" || to === "vector")) return null;
  if (from === "color" && to === "float") return null;
  return `a ${from} output cannot feed a ${to} input (only float -> color/vector and ` +
    `color -> float convert; use separate / combine)`;
}

/** The input sockets of a node: declared inputs, then each stack entry's entry inputs.
 * Each: {key, name, type, doc, required, path: [...]} where path locates the value in the
 * node ("inputs", name) or ("params", stack, index, field). */
export function inputSockets(spec, node) {
  if (!spec) {
    // an unknown type: one socket per input the graph sets, so its links still draw
    const inputs = isObject(node && node.inputs) ? node.inputs : {};
    return Object.keys(inputs).map((name) => ({ key: name, name, type: "*", doc: "",
                                                 required: false, path: ["inputs", name] }));
  }
  const out = spec.inputs.map((i) => ({ key: i.name, name: i.name, type: i.type, doc: i.doc || "",
                                        required: i.default == null, path: ["inputs", i.name] }));
  const params = isObject(node && node.params) ? node.params : {};
  for (const p of spec.params) {
    if (p.kind !== "stack" || !p.entry) continue;
    const entries = Array.isArray(params[p.name]) ? params[p.name] : [];
    entries.forEach((_, i) => {
      for (const f of p.entry.inputs) {
        out.push({ key: `${p.name}[${i}].${f.name}`, name: `${p.name}[${i}].${f.name}`,
                   type: f.type, doc: f.doc || "", required: f.default == null,
                   path: ["params", p.name, i, f.name] });
      }
    });
  }
  return out;
}

export function outputSockets(spec) {
  return spec ? spec.outputs.map((o) => ({ name: o.name, type: o.type, doc: o.doc || "" })) : [];
}

/** The sockets of the OUTPUTS_ID pseudo node: one per material channel. */
export function channelSockets(channels) {
  return channels.map((c) => ({ key: c.name, name: c.name, type: c.type, doc: c.doc || "",
                                required: false, path: ["outputs", c.name] }));
}

export function readPath(graph, nodeId, path) {
  let v = nodeId === OUTPUTS_ID ? graph : graph.nodes[nodeId];
  for (const k of path) {
    if (v === null || typeof v !== "object") return undefined;
    v = v[k];
  }
  return v;
}

/** Set (value !== undefined) or delete the value at `path` of node `nodeId`. */
export function writePath(graph, nodeId, path, value) {
  let v = nodeId === OUTPUTS_ID ? graph : graph.nodes[nodeId];
  for (const k of path.slice(0, -1)) {
    if (v[k] === null || typeof v[k] !== "object") {
      if (value === undefined) return;
      v[k] = {};
    }
    v = v[k];
  }
  const last = path[path.length - 1];
  if (value === undefined) delete v[last];
  else v[last] = value;
}

/** Every link in the graph: {from: {node, output|null}, to: nodeId, path, ref}. A stack
 * entry's field is a link only where its declaration (registry `reg`: type -> spec) says
 * the field is an entry input. */
export function links(graph, reg) {
  const out = [];
  for (const [id, node] of Object.entries(graph.nodes)) {
    if (!isObject(node)) continue;
    for (const [name, ref] of Object.entries(isObject(node.inputs) ? node.inputs : {})) {
      const r = parseRef(ref);
      if (r) out.push({ from: r, to: id, path: ["inputs", name], ref });
    }
    const spec = reg && reg.get(node.type);
    const params = isObject(node.params) ? node.params : {};
    for (const p of spec ? spec.params : []) {
      if (p.kind !== "stack" || !p.entry || !Array.isArray(params[p.name])) continue;
      params[p.name].forEach((entry, i) => {
        if (!isObject(entry)) return;
        for (const f of p.entry.inputs) {
          const r = parseRef(entry[f.name]);
          if (r) out.push({ from: r, to: id, path: ["params", p.name, i, f.name], ref: entry[f.name] });
        }
      });
    }
  }
  for (const [ch, ref] of Object.entries(graph.outputs)) {
    const r = parseRef(ref);
    if (r) out.push({ from: r, to: OUTPUTS_ID, path: ["outputs", ch], ref });
  }
  return out;
}

/** Map node id -> ids of the nodes it reads from (one pass over the links). */
export function feedsOf(graph, reg) {
  const byNode = new Map();
  for (const l of links(graph, reg)) {
    if (!byNode.has(l.to)) byNode.set(l.to, []);
    byNode.get(l.to).push(l.from.node);
  }
  return byNode;
}

/** Ids of the nodes `id` reads from, directly or not (the ones a link into `id` depends on).
 * `feeds` (from feedsOf) saves re-reading the links when asking for many nodes. */
export function upstream(graph, id, reg, feeds = feedsOf(graph, reg)) {
  const seen = new Set();
  const stack = [id];
  while (stack.length) {
    for (const src of feeds.get(stack.pop()) || []) {
      if (!seen.has(src) && has(graph.nodes, src)) {
        seen.add(src);
        stack.push(src);
      }
    }
  }
  return seen;
}

/** True when a link from node `from` into node `to` would close a cycle. */
export function wouldCycle(graph, from, to, reg) {
  return from === to || (to !== OUTPUTS_ID && upstream(graph, from, reg).has(to));
}

/** A fresh node id for `type`: the type name, then type_2, type_3, ... */
export function freshId(graph, base, taken = new Set()) {
  let stem = String(base).replace(/[^\w-]/gu, "_");
  if (!ID_RE.test(stem)) stem = `n_${stem}`.slice(0, 60);
  if (!has(graph.nodes, stem) && !taken.has(stem)) return stem;
  const root = stem.replace(/_\d+$/u, "");
  for (let i = 2; ; i++) {
    const id = `${root}_${i}`;
    if (!has(graph.nodes, id) && !taken.has(id)) return id;
  }
}

export function validId(id) {
  return typeof id === "string" && ID_RE.test(id) && id !== OUTPUTS_ID;
}

function retarget(ref, rename) {
  const r = parseRef(ref);
  if (!r || !rename.has(r.node)) return ref;
  return r.output == null ? rename.get(r.node) : `${rename.get(r.node)}.${r.output}`;
}

/** Rewrite every link whose source is renamed (Map old -> new) in place. */
function retargetLinks(graph, rename, reg) {
  for (const l of links(graph, reg)) {
    writePath(graph, l.to, l.path, retarget(l.ref, rename));
  }
}

/** Rename node `from` to `to` everywhere (links, outputs, ui). Returns an error text or null. */
export function renameNode(graph, from, to, reg) {
  if (!has(graph.nodes, from)) return `no node ${from}`;
  if (from === to) return null;
  if (!validId(to)) return `'${to}' is not a node id (a letter or _, then letters, digits, _ or -; at most 64)`;
  if (has(graph.nodes, to)) return `a node '${to}' exists already`;
  const nodes = {};
  for (const [id, n] of Object.entries(graph.nodes)) setOwn(nodes, id === from ? to : id, n);
  graph.nodes = nodes;
  retargetLinks(graph, new Map([[from, to]]), reg);
  const ui = isObject(graph.ui) && isObject(graph.ui.nodes) ? graph.ui.nodes : null;
  if (ui && has(ui, from)) {
    setOwn(ui, to, ui[from]);
    delete ui[from];
  }
  return null;
}

/** Remove nodes `ids` with every link from them (inputs and outputs that read them). */
export function removeNodes(graph, ids, reg) {
  const gone = new Set(ids);
  for (const id of gone) delete graph.nodes[id];
  for (const l of links(graph, reg)) {
    if (gone.has(l.from.node)) writePath(graph, l.to, l.path, undefined);
  }
  const ui = isObject(graph.ui) && isObject(graph.ui.nodes) ? graph.ui.nodes : null;
  if (ui) for (const id of gone) delete ui[id];
}

/** The nodes `ids` as a texgraph/1 snippet, keeping only links between them. */
export function snippet(graph, ids, reg) {
  const keep = new Set(ids.filter((id) => has(graph.nodes, id)));
  const out = { texgraph: 1, name: "snippet", nodes: {}, outputs: {} };
  for (const id of keep) setOwn(out.nodes, id, clone(graph.nodes[id]));
  for (const l of links(out, reg)) {
    if (!keep.has(l.from.node)) writePath(out, l.to, l.path, undefined);
  }
  const ui = isObject(graph.ui) && isObject(graph.ui.nodes) ? graph.ui.nodes : {};
  const pos = {};
  for (const id of keep) if (has(ui, id) && isObject(ui[id])) setOwn(pos, id, clone(ui[id]));
  if (Object.keys(pos).length) out.ui = { nodes: pos };
  return out;
}

/** Paste a snippet (a texgraph/1 graph, e.g. from the clipboard) into `graph`: ids that are
 * taken get fresh ones (links follow), positions move so the snippet's top-left lands at
 * `at` ({x, y}); links to nodes outside the snippet are dropped. Returns the new ids, or
 * throws an Error saying why the text is not a snippet. */
export function pasteSnippet(graph, data, at, reg) {
  if (!isObject(data) || !isObject(data.nodes)) {
    throw new Error("the clipboard holds no texgraph graph (a JSON object with \"nodes\")");
  }
  const rename = new Map();
  const taken = new Set();
  for (const id of Object.keys(data.nodes)) {
    const fresh = freshId(graph, validId(id) ? id : "node", taken);
    taken.add(fresh);
    rename.set(id, fresh);
  }
  const part = { nodes: {}, outputs: {} };
  for (const [id, n] of Object.entries(data.nodes)) setOwn(part.nodes, rename.get(id), clone(n));
  for (const l of links(part, reg)) {
    const value = rename.has(l.from.node) ? retarget(l.ref, rename) : undefined;
    writePath(part, l.to, l.path, value);
  }
  const ui = isObject(data.ui) && isObject(data.ui.nodes) ? data.ui.nodes : {};
  // the snippet's own nodes only (a copied "@outputs" position is not a node's)
  const xs = Object.keys(data.nodes).filter((id) => has(ui, id) && isObject(ui[id])).map((id) => ui[id]);
  const x0 = xs.length ? Math.min(...xs.map((p) => Number(p.x) || 0)) : 0;
  const y0 = xs.length ? Math.min(...xs.map((p) => Number(p.y) || 0)) : 0;
  for (const [id, n] of Object.entries(part.nodes)) setOwn(graph.nodes, id, n);
  const pos = uiNodes(graph);
  let k = 0;
  for (const [old, id] of rename) {
    const p = has(ui, old) ? ui[old] : null;
    setOwn(pos, id, isObject(p)
      ? { x: Math.round(at.x + (Number(p.x) || 0) - x0), y: Math.round(at.y + (Number(p.y) || 0) - y0) }
      : { x: Math.round(at.x + 30 * k), y: Math.round(at.y + 30 * k) });
    k++;
  }
  return [...rename.values()];
}

/** graph.ui.nodes, created when missing. */
export function uiNodes(graph) {
  if (!isObject(graph.ui)) graph.ui = {};
  if (!isObject(graph.ui.nodes)) graph.ui.nodes = {};
  return graph.ui.nodes;
}

/** A stable text of what node `id`'s output depends on: its own data and its upstream
 * nodes' (sorted), so a thumbnail is re-baked only when something upstream changed. */
export function upstreamKey(graph, id, reg, feeds = feedsOf(graph, reg)) {
  const ids = [id, ...[...upstream(graph, id, reg, feeds)].sort()];
  return JSON.stringify(ids.map((n) => [n, graph.nodes[n]]));
}

/** JSON with 2-space indents, short arrays of numbers ([r, g, b], stops) on one line. */
export function formatJSON(value, indent = "") {
  const flat = (v) => v === null || typeof v !== "object" ||
    (Array.isArray(v) && v.every((x) => x === null || typeof x !== "object" || flat(x)));
  if (Array.isArray(value) && flat(value)) {
    const one = JSON.stringify(value).replace(/,/g, ", ");
    if (one.length <= 72) return one;
  }
  if (value === null || typeof value !== "object") return JSON.stringify(value);
  const inner = indent + "  ";
  const items = Array.isArray(value)
    ? value.map((v) => inner + formatJSON(v, inner))
    : Object.entries(value).map(([k, v]) => `${inner}${JSON.stringify(k)}: ${formatJSON(v, inner)}`);
  if (!items.length) return Array.isArray(value) ? "[]" : "{}";
  const [open, close] = Array.isArray(value) ? ["[", "]"] : ["{", "}"];
  return `${open}\n${items.join(",\n")}\n${indent}${close}`;
}
