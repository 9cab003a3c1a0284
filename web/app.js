// texgraph editor page: the node canvas (editor.js), the param inspector (controls.js), the
// preview and channel thumbnails (preview.js), the JSON panel, examples, upload / download.
// Every edit re-renders: one request in flight, the newest graph next (preview.js Pump).

import { getJSON, postJSON, debounce } from "./api.js";
import { buildNodes, failingConditions, setAssetUpload, showProblems } from "./controls.js";
import { contract } from "./contract.js";
import { jsonPanel } from "./document.js";
import { wireExport } from "./exportmenu.js";
import { Files } from "./files.js";
import { OUTPUTS_ID, emptyGraph, formatJSON } from "./graphdoc.js";
import {
  PreviewPump, Pump, bakeNodeURL, channelFigures, engineGraph, engineText, problemsOf,
  statsHTML,
} from "./preview.js";
import { meshes } from "./meshes.js";
import { postRender, sceneJSON, wireScene } from "./scene.js";

const $ = (sel) => document.querySelector(sel);
const THUMB = 96;
const INSPECT_ALL = 30; // with nothing selected, the inspector lists every node up to this many
const TIME_MAX = 10;
const LIBRARY = "@comfyorg/litegraph";

let files = null; // the workspace files and drafts (files.js)
const panel = jsonPanel({
  graph: () => state.graph, name: () => state.name, files: () => files, showGlobal,
  open: (graph, name, keepText) => setGraph(graph, name, { keepText }),
  apply: (graph) => {
    state.keepText = true;
    if (state.editor) state.editor.apply(graph, { key: "json" });
    else changed(graph, { structural: true });
    state.keepText = false;
  } });
const state = {
  registry: new Map(),
  channels: [],
  editor: null,
  graph: emptyGraph(),
  name: "graph",
  time: 0,
  playing: false,
  selected: [],
  problems: { render: [], bake: [] },
  warnings: { render: [], bake: [] }, // the graph's: set values that have no effect
  dragging: false, // a slider is held: progressive previews, thumbnails wait
};

// ------------------------------------------------------------------ startup
async function init() {
  const [nodes, examples] = await Promise.all([getJSON("/api/nodes"), getJSON("/api/examples")]);
  for (const spec of nodes.nodes) state.registry.set(spec.type, spec);
  state.channels = nodes.channels;
  let lib;
  try {
    lib = await import(LIBRARY);
  } catch (err) {
    const box = $("#canvas-missing");
    box.hidden = false;
    box.textContent = `The node canvas needs ${LIBRARY}, which is not installed here ` +
      `(${err.message}). Run \`make run\` (or \`npm ci\` in web/) and reload; the inspector, ` +
      "JSON panel and preview below still work.";
  }
  if (lib) {
    const { Editor } = await import("./editor.js");
    state.editor = new Editor({
      lib, host: $("#canvas-host"), registry: state.registry, channels: state.channels,
      bakeNode: (graph, id, size, time) => bakeNodeURL(graph, id, size, time),
      onChange: changed, onSelect: selected, notify: toast,
      holdThumbs: () => state.dragging || preview.busy,
    });
  }
  files = new Files({ doc: { text: panel.text, graph: () => state.graph, name: () => state.name,
                              open: panel.open }, notify: toast });
  window.texgraphEditor = contract({
    editor: state.editor, preview, graph: () => state.graph, previewed: () => preview.previewed,
    previews: () => preview.answers, passes: preview.passes, files,
    load: (g) => setGraph(g, (g && g.name) || "graph") });
  if (await files.start()) {
    setAssetUpload((file) => files.uploadAsset(file));
    meshes.send = async (blob, name) => (await files.ws.uploadAsset(blob, name)).mesh;
  }

  const picker = $("#example");
  picker.replaceChildren(...examples.examples.map((ex) => {
    const o = document.createElement("option");
    o.value = ex.name;
    o.textContent = ex.title;
    o.title = ex.description;
    return o;
  }));
  picker.addEventListener("change", () => loadExample(picker.value));
  window.addEventListener("hashchange", () => {
    const name = new URLSearchParams(location.hash.slice(1)).get("example");
    if (name && name !== picker.value && examples.examples.some((e) => e.name === name)) {
      picker.value = name;
      loadExample(name);
    }
  });
  wireControls();
  files.offerDrafts((graph, name) => setGraph(graph, name));
  const hash = new URLSearchParams(location.hash.slice(1));
  if (hash.has("file") && files.enabled && await files.open(hash.get("file"))) return;
  if (hash.has("empty")) {
    setGraph(emptyGraph(), "untitled");
    return;
  }
  const first = examples.examples.find((e) => e.name === hash.get("example")) || examples.examples[0];
  if (first) {
    picker.value = first.name;
    await loadExample(first.name);
  } else {
    setGraph(emptyGraph(), "untitled");
  }
}

async function loadExample(name) {
  try {
    setGraph(await getJSON(`/api/examples/${encodeURIComponent(name)}`), name);
    files.detached();
    history.replaceState(null, "", `#example=${encodeURIComponent(name)}`);
  } catch (err) {
    showGlobal([{ text: `could not load example ${name}: ${err.message}` }]);
  }
}

/** Open a graph (a new document: the undo history starts here). */
function setGraph(graph, name, { keepText = false } = {}) {
  state.name = name || (graph && graph.name) || "graph";
  state.keepText = keepText;
  if (state.editor) state.editor.load(graph);
  else changed(graph, { structural: true, loaded: true });
  state.keepText = false;
}

/** Every change of the document, from the canvas, the inspector, the JSON panel or undo. */
function changed(doc, info) {
  state.graph = doc;
  $("#graph-name").textContent = doc && typeof doc.name === "string" ? doc.name : "";
  $("#node-count").textContent = `(${Object.keys(doc.nodes || {}).length})`;
  $("#animated").hidden = !isAnimated(doc);
  if (info.structural) buildInspector();
  if (!state.keepText) panel.write();
  if (!info.loaded) files.edited(doc);
  // a moved node changes ui only: the engine's graph and so the preview stay as they are
  if (engineText(doc) === preview.previewed && !preview.busy) return;
  preview.request();
  scheduleChannels();
}

function selected(ids) {
  state.selected = ids.filter((id) => id !== OUTPUTS_ID);
  buildInspector();
}

/** The param controls of the selected nodes (of every node when none is selected). */
function buildInspector() {
  const all = (state.graph && state.graph.nodes) || {};
  const ids = state.selected.filter((id) => Object.hasOwn(all, id));
  const many = !ids.length && Object.keys(all).length > INSPECT_ALL;
  const shown = ids.length ? Object.fromEntries(ids.map((id) => [id, all[id]])) : many ? {} : all;
  buildNodes($("#nodes"), { nodes: shown }, state.registry, { onParam: setParam, onJump: jumpTo });
  $("#inspector-scope").textContent = ids.length ? `selected: ${ids.join(", ")}`
    : many ? "select nodes on the canvas to edit their params" : "all nodes";
  const rename = $("#rename");
  rename.hidden = ids.length !== 1;
  if (ids.length === 1) $("#rename-id").value = ids[0];
  showAllProblems();
}

/** Whether a node depends on time, as its declaration says: a param declared `animates` is
 * non-zero (set or by default) and its active_if holds (e.g. perlin's speed needs dims 4d);
 * a node with a rule of its own ("custom") counts as animated. */
export function nodeAnimates(spec, node) {
  if (!spec || !node) return false;
  if (spec.time_dependent === "custom") return true;
  const params = (node.params && typeof node.params === "object" && node.params) || {};
  return spec.params.some((p) => {
    if (!p.animates) return false;
    const v = p.name in params ? params[p.name] : p.default;
    return typeof v === "number" && v !== 0
      && failingConditions(p.active_if, params, spec).length === 0;
  });
}

function isAnimated(graph) {
  const nodes = graph && graph.nodes && typeof graph.nodes === "object" ? graph.nodes : {};
  return Object.values(nodes).some((n) => n && nodeAnimates(state.registry.get(n.type), n));
}

function setParam(nodeId, name, value) {
  if (state.editor) state.editor.setParam(nodeId, name, value);
  else {
    const node = state.graph.nodes[nodeId];
    if (!node.params || typeof node.params !== "object") node.params = {};
    node.params[name] = value;
    changed(state.graph, { structural: false });
  }
}

function jumpTo(nodeId) {
  if (state.editor) state.editor.view.select([nodeId]);
}

// ------------------------------------------------------------------ rendering
// While a slider is held the preview is progressive: a coarse pass sized from the last full
// pass's server time, then the full image unless a newer edit is waiting (preview.js).
const preview = new PreviewPump({
  current: previewRequest, post: postRender, dragging: () => state.dragging,
  busy: (on) => $("#preview-frame").classList.toggle("busy", on),
  show: showPreview, fail: previewFailed });
const channelPump = new Pump(bakeChannels);
const scheduleChannels = debounce(() => channelPump.request(), 150);

function previewRequest() {
  const size = parseInt($("#size").value, 10) || 384;
  return { graph: engineGraph(state.graph), scene: sceneJSON(), width: size, height: size,
           time: state.time, format: "json" };
}

function showPreview(value, ms, pass) {
  $("#preview").src = `data:image/png;base64,${value.image}`;
  $("#preview-frame").classList.remove("stale");
  $("#preview-frame").dataset.pass = pass;
  state.problems.render = [];
  state.warnings.render = value.warnings || [];
  $("#stats").innerHTML = statsHTML(value.stats, ms);
  showAllProblems();
}

function previewFailed(err) {
  $("#preview-frame").classList.add("stale");
  state.problems.render = problemsOf(err);
  state.warnings.render = [];
  showAllProblems();
}

async function bakeChannels() {
  const graph = state.graph;
  const outputs = graph && graph.outputs && typeof graph.outputs === "object" ? Object.keys(graph.outputs) : [];
  const channels = outputs.length ? outputs : ["diffuse"];
  const body = { graph: engineGraph(graph), width: THUMB, height: THUMB, time: state.time,
                 channels, format: "json" };
  try {
    const value = await postJSON("/api/bake", body);
    state.problems.bake = [];
    state.warnings.bake = value.warnings || [];
    $("#thumbs").replaceChildren(...channelFigures(value.channels, THUMB));
  } catch (err) {
    state.problems.bake = problemsOf(err);
    state.warnings.bake = [];
  }
  showAllProblems();
}

function unique(list) {
  const seen = new Set();
  return list.filter((p) => {
    const key = p.text || p.message;
    if (seen.has(key)) return false;
    seen.add(key);
    return true;
  });
}

/** Problems next to their node: on the canvas box and in the inspector card; the rest (no
 * node, or a node not shown) above the preview. An output's problem marks the outputs node. */
function showAllProblems() {
  const all = unique([...state.problems.render, ...state.problems.bake]);
  const warnings = unique([...state.warnings.render, ...state.warnings.bake]);
  const rest = showProblems($("#nodes"), all, warnings);
  if (state.editor) {
    const byNode = new Map();
    for (const p of all) {
      const id = p.node != null ? p.node : String(p.field || "").startsWith("outputs") ? OUTPUTS_ID : null;
      if (id == null || !state.editor.view.byId.has(id)) continue;
      if (!byNode.has(id)) byNode.set(id, []);
      byNode.get(id).push(p.field ? `${p.field}: ${p.message || p.text}` : p.message || p.text);
    }
    state.editor.view.setProblems(byNode);
  }
  showGlobal(rest);
}

function showGlobal(problems) {
  $("#errors").replaceChildren(...problems.map((p) => {
    const d = document.createElement("div");
    d.textContent = p.text || p.message;
    return d;
  }));
}

let toastTimer = null;
function toast(text, kind = "info") {
  const t = $("#toast");
  t.textContent = text;
  t.dataset.kind = kind;
  t.hidden = false;
  clearTimeout(toastTimer);
  toastTimer = setTimeout(() => { t.hidden = true; }, kind === "refused" ? 6000 : 2500);
}

// ------------------------------------------------------------------ controls
function wireControls() {
  panel.wire();
  $("#new").addEventListener("click", () => { setGraph(emptyGraph(), "untitled"); files.detached(); });
  $("#files-open").addEventListener("click", () => files.browse());
  $("#save").addEventListener("click", () => files.save());
  $("#save-as").addEventListener("click", () => files.saveAs());
  document.addEventListener("keydown", (e) => {
    if ((e.ctrlKey || e.metaKey) && e.key.toLowerCase() === "s" && files.enabled) {
      e.preventDefault();
      if (e.shiftKey) files.saveAs();
      else files.save();
    }
  });
  wireExport(() => state.graph, () => state.time);
  // a drag: any slider held (params, light and exposure, time); the page has no camera orbit
  document.addEventListener("pointerdown", (e) => {
    if (e.target.matches('input[type="range"]')) state.dragging = true;
  });
  document.addEventListener("pointerup", () => {
    if (!state.dragging) return;
    state.dragging = false;
    preview.settle(); // the full image of where the drag ended (when not shown yet)
  });
  if (state.editor) {
    const ed = state.editor;
    $("#add-node").addEventListener("click", () => {
      const r = $("#canvas-host").getBoundingClientRect();
      ed.openSearch(r.left + r.width / 2 - 160, r.top + 60);
    });
    $("#fit").addEventListener("click", () => ed.view.fit());
    $("#undo").addEventListener("click", () => ed.undo());
    $("#redo").addEventListener("click", () => ed.redo());
    // a slider drag (pointer down .. up) or a typed value (.. change) is one undo step
    document.addEventListener("pointerup", () => ed.closeStep());
    $("#nodes").addEventListener("change", () => setTimeout(() => ed.closeStep(), 0));
    $("#rename").addEventListener("submit", (e) => {
      e.preventDefault();
      const from = state.selected[0];
      const to = $("#rename-id").value.trim();
      if (from && to) ed.rename(from, to);
    });
  }

  wireScene(() => preview.request(), toast);
  $("#time").addEventListener("input", (e) => {
    setTime(parseFloat(e.target.value));
    preview.request();
    scheduleChannels();
  });
  $("#play").addEventListener("click", togglePlay);
}

function setTime(t) {
  state.time = t;
  if (state.editor) state.editor.setTime(t);
  timeLabel();
}

function timeLabel() {
  $("#time").value = state.time;
  $("#time-out").textContent = `${state.time.toFixed(2)} s`;
}

async function togglePlay() {
  state.playing = !state.playing;
  $("#play").setAttribute("aria-pressed", String(state.playing));
  $("#play").textContent = state.playing ? "pause" : "play";
  if (!state.playing) { preview.request(); scheduleChannels(); return; }
  let last = performance.now();
  // One frame in flight at a time: the next starts when the previous one has arrived.
  while (state.playing) {
    const now = performance.now();
    state.time = (state.time + (now - last) / 1000) % TIME_MAX;
    last = now;
    timeLabel();
    preview.request();
    await preview.settled();
    await new Promise((r) => requestAnimationFrame(r));
  }
  setTime(state.time);
}

init().catch((err) => showGlobal([{ text: `start-up failed: ${err.message}` }]));
