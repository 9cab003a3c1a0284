// texgraph web preview: pick an example, edit params, see the render update.
// Every change re-renders (debounced; the latest request wins and older ones are aborted).

import { ApiError, Latest, debounce, getJSON, postJSON } from "./api.js";
import { buildNodes, failingConditions, showProblems } from "./controls.js";
import { sceneJSON, sceneState } from "./scene.js";

const $ = (sel) => document.querySelector(sel);
const THUMB = 96;
const TIME_MAX = 10;

const state = {
  registry: new Map(),
  graph: null,
  name: "graph",
  time: 0,
  playing: false,
  problems: { render: [], bake: [] },
  warnings: { render: [], bake: [] }, // the graph's: set values that have no effect
};
const renderReq = new Latest();
const bakeReq = new Latest();

// ------------------------------------------------------------------ startup
async function init() {
  const [nodes, examples] = await Promise.all([getJSON("/api/nodes"), getJSON("/api/examples")]);
  for (const spec of nodes.nodes) state.registry.set(spec.type, spec);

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
  const wanted = new URLSearchParams(location.hash.slice(1)).get("example");
  const first = examples.examples.find((e) => e.name === wanted) || examples.examples[0];
  if (first) {
    picker.value = first.name;
    await loadExample(first.name);
  } else {
    setGraph({ texgraph: 1, name: "empty", nodes: {}, outputs: {} }, "empty");
  }
}

async function loadExample(name) {
  try {
    setGraph(await getJSON(`/api/examples/${encodeURIComponent(name)}`), name);
    history.replaceState(null, "", `#example=${encodeURIComponent(name)}`);
  } catch (err) {
    showGlobal([{ text: `could not load example ${name}: ${err.message}` }]);
  }
}

/** Replace the graph: rebuild the node cards and the JSON text, then re-render. */
function setGraph(graph, name, { keepText = false } = {}) {
  state.graph = graph;
  state.name = name || (graph && graph.name) || "graph";
  $("#graph-name").textContent = graph && typeof graph.name === "string" ? graph.name : "";
  const count = buildNodes($("#nodes"), graph, state.registry, {
    onParam: setParam, onJump: jumpTo });
  $("#node-count").textContent = `(${count})`;
  $("#animated").hidden = !isAnimated(graph);
  if (!keepText) writeJSON();
  refreshNow();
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
  const node = state.graph.nodes[nodeId];
  if (!node.params || typeof node.params !== "object") node.params = {};
  node.params[name] = value;
  $("#animated").hidden = !isAnimated(state.graph); // e.g. a speed that now has an effect
  writeJSON();
  schedule();
}

function jumpTo(nodeId) {
  const card = document.querySelector(`.node[data-node="${CSS.escape(nodeId)}"]`);
  if (!card) return;
  card.scrollIntoView({ block: "nearest", behavior: "smooth" });
  card.classList.add("flash");
  setTimeout(() => card.classList.remove("flash"), 700);
}

// ------------------------------------------------------------------ JSON panel
function writeJSON() {
  const box = $("#json");
  if (document.activeElement === box) return; // never clobber what the user is typing
  box.value = formatJSON(state.graph);
  box.classList.remove("invalid");
  jsonStatus("");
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

function jsonStatus(text, error = false) {
  const s = $("#json-status");
  s.textContent = text;
  s.classList.toggle("error", error);
}

const onJSONEdit = debounce(() => {
  const box = $("#json");
  let graph;
  try {
    graph = JSON.parse(box.value);
  } catch (err) {
    box.classList.add("invalid");
    jsonStatus(`JSON: ${err.message}`, true);
    return;
  }
  box.classList.remove("invalid");
  jsonStatus("edited");
  setGraph(graph, state.name, { keepText: true });
}, 350);

// ------------------------------------------------------------------ rendering
const schedule = debounce(() => refreshNow(), 120);

function previewSize() {
  return parseInt($("#size").value, 10) || 384;
}

async function renderPreview() {
  const size = previewSize();
  const body = { graph: state.graph, scene: sceneJSON(), width: size, height: size,
                 time: state.time, format: "json" };
  const frame = $("#preview-frame");
  frame.classList.add("busy");
  const t0 = performance.now();
  const res = await renderReq.run((signal) => postJSON("/api/render", body, signal));
  if (!renderReq.busy) frame.classList.remove("busy");
  if (res.stale) return;
  frame.classList.toggle("stale", !res.ok);
  if (res.ok) {
    $("#preview").src = `data:image/png;base64,${res.value.image}`;
    state.problems.render = [];
    state.warnings.render = res.value.warnings || [];
    showStats(res.value.stats, performance.now() - t0);
  } else {
    state.problems.render = problemsOf(res.error);
    state.warnings.render = [];
  }
  showAllProblems();
}

async function bakeThumbs() {
  const outputs = state.graph && state.graph.outputs && typeof state.graph.outputs === "object"
    ? Object.keys(state.graph.outputs) : [];
  const channels = outputs.length ? outputs : ["diffuse"];
  const body = { graph: state.graph, width: THUMB, height: THUMB, time: state.time, channels,
                 format: "json" };
  const res = await bakeReq.run((signal) => postJSON("/api/bake", body, signal));
  if (res.stale) return;
  const box = $("#thumbs");
  if (res.ok) {
    state.problems.bake = [];
    state.warnings.bake = res.value.warnings || [];
    box.replaceChildren(...Object.entries(res.value.channels).map(([name, ch]) => {
      const fig = document.createElement("figure");
      fig.className = "thumb";
      fig.dataset.channel = name;
      const img = new Image(THUMB, THUMB);
      img.src = `data:image/png;base64,${ch.png}`;
      img.alt = name;
      img.title = `${name}: ${ch.encoding}, ${ch.bits}-bit` + (ch.scale != null
        ? `, value = ${fmt(ch.offset)} + pixel × ${fmt(ch.scale)}` : "");
      const cap = document.createElement("figcaption");
      cap.textContent = name;
      fig.append(img, cap);
      return fig;
    }));
  } else {
    state.problems.bake = problemsOf(res.error);
    state.warnings.bake = [];
  }
  showAllProblems();
}

function refreshNow({ thumbs = true } = {}) {
  if (!state.graph) return Promise.resolve();
  const jobs = [renderPreview()];
  if (thumbs) jobs.push(bakeThumbs());
  return Promise.all(jobs);
}

function problemsOf(err) {
  if (err instanceof ApiError) {
    if (err.status === 503 || err.status === 504) {
      return [{ node: null, text: `${err.message}: ${err.problems.map((p) => p.message).join("; ")}` }];
    }
    return err.problems.length ? err.problems : [{ node: null, text: err.message }];
  }
  return [{ node: null, text: `request failed: ${err.message}` }];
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

function showAllProblems() {
  const all = unique([...state.problems.render, ...state.problems.bake]);
  const warnings = unique([...state.warnings.render, ...state.warnings.bake]);
  const rest = showProblems($("#nodes"), all, warnings);
  showGlobal(rest);
}

function showGlobal(problems) {
  $("#errors").replaceChildren(...problems.map((p) => {
    const d = document.createElement("div");
    d.textContent = p.text || p.message;
    return d;
  }));
}

function fmt(x) {
  return Math.abs(x) >= 100 ? x.toFixed(0) : x.toPrecision(3);
}

function showStats(st, clientMs) {
  const server = st.times && st.times.total != null ? st.times.total * 1000 : null;
  const parts = [`render <b>${clientMs.toFixed(0)} ms</b>`];
  if (server != null) parts.push(`server ${server.toFixed(0)} ms`);
  parts.push(`<b>${st.nodes_evaluated ?? 0}</b> evaluated / <b>${st.nodes_cached ?? 0}</b> cached`);
  if (st.points_shaded != null) parts.push(`${st.points_shaded.toLocaleString()} points`);
  $("#stats").innerHTML = parts.join(" · ");
}

// ------------------------------------------------------------------ controls
function wireControls() {
  $("#json").addEventListener("input", onJSONEdit);
  $("#json").addEventListener("blur", () => { if (!$("#json").classList.contains("invalid")) writeJSON(); });
  $("#download").addEventListener("click", download);
  $("#upload").addEventListener("change", upload);

  for (const radio of document.querySelectorAll('input[name="model"]')) {
    radio.addEventListener("change", () => { sceneState.model = radio.value; schedulePreview(); });
  }
  $("#geometry").addEventListener("change", (e) => { sceneState.geometry = e.target.value; schedulePreview(); });
  $("#size").addEventListener("change", () => schedulePreview());
  for (const key of ["azimuth", "elevation", "intensity", "exposure"]) {
    $(`#${key}`).addEventListener("input", (e) => {
      sceneState[key] = parseFloat(e.target.value);
      lightLabel();
      schedulePreview();
    });
  }
  lightLabel();
  $("#time").addEventListener("input", (e) => {
    state.time = parseFloat(e.target.value);
    timeLabel();
    schedule();
  });
  $("#play").addEventListener("click", togglePlay);
}

const schedulePreview = debounce(() => renderPreview(), 100);

function lightLabel() {
  const s = sceneState;
  $("#light-out").textContent =
    `az ${s.azimuth}°, el ${s.elevation}°, I ${s.intensity.toFixed(2)}, ${s.exposure >= 0 ? "+" : ""}${s.exposure.toFixed(1)} EV`;
}

function timeLabel() {
  $("#time").value = state.time;
  $("#time-out").textContent = `${state.time.toFixed(2)} s`;
}

async function togglePlay() {
  state.playing = !state.playing;
  $("#play").setAttribute("aria-pressed", String(state.playing));
  $("#play").textContent = state.playing ? "pause" : "play";
  if (!state.playing) { refreshNow(); return; }
  let last = performance.now();
  // One frame in flight at a time: the next starts when the previous one has arrived.
  while (state.playing) {
    const now = performance.now();
    state.time = (state.time + (now - last) / 1000) % TIME_MAX;
    last = now;
    timeLabel();
    await refreshNow({ thumbs: false });
    await new Promise((r) => requestAnimationFrame(r));
  }
}

function download() {
  const text = $("#json").classList.contains("invalid") ? $("#json").value
    : formatJSON(state.graph) + "\n";
  const a = document.createElement("a");
  a.href = URL.createObjectURL(new Blob([text], { type: "application/json" }));
  a.download = `${state.name || "graph"}.json`;
  a.click();
  setTimeout(() => URL.revokeObjectURL(a.href), 1000);
}

async function upload(e) {
  const file = e.target.files[0];
  if (!file) return;
  const text = await file.text();
  e.target.value = "";
  $("#json").value = text;
  try {
    setGraph(JSON.parse(text), file.name.replace(/\.json$/i, ""), { keepText: true });
    jsonStatus(`loaded ${file.name}`);
  } catch (err) {
    $("#json").classList.add("invalid");
    jsonStatus(`JSON: ${err.message}`, true);
  }
}

init().catch((err) => showGlobal([{ text: `start-up failed: ${err.message}` }]));
