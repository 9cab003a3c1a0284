// Node cards with controls generated from the registry (GET /api/nodes):
// sliders for ranged numbers (soft_max when present), colour pickers (linear <-> sRGB),
// selects for enums, seed fields, text fields for strings and files (a file can also be
// embedded as a data: URI), colour-ramp stops and stacks (one row per entry, a control per
// declared entry field). Params declared `advanced` are folded under "more" unless the graph
// sets them. A param or input whose declared `active_if` conditions (all of
// [{param, op, value}] must hold) do not hold for the node's current params has no effect:
// it is dimmed (still editable) with a tooltip naming what it depends on.
// Nothing here knows a node or param by name: the declarations say it all.

import { hexToLinear, isHdr, linearToHex, stopsGradient } from "./color.js";
import { el } from "./dom.js";
import { stringControl } from "./filecontrol.js";

export { setAssetUpload } from "./filecontrol.js";

const HUGE = 1e6; // bounds beyond this are "unbounded" for a slider

function fmt(x) {
  return Number.isInteger(x) ? String(x) : String(Math.round(x * 1e4) / 1e4);
}

/** Slider range for a numeric param, or null when it has no usable bounds. */
export function sliderRange(p, value) {
  let hi = p.soft_max ?? p.max;
  let lo = p.min;
  if (hi == null || Math.abs(hi) > HUGE) return null;
  // a hard minimum far below the soft top (e.g. -1e6 .. soft 20) gives a useless slider:
  // use -top .. top for signed params instead
  if (lo == null || hi - lo > 100 * Math.max(Math.abs(hi), 1)) lo = hi > 0 ? -hi : hi - 1;
  if (p.default != null && p.default < lo) lo = p.default;
  // a value set above the soft top widens the slider (up to the hard maximum)
  if (hi != null && Number.isFinite(value) && value > hi && value <= (p.max ?? Infinity)) {
    hi = Math.min(p.max ?? Infinity, value * 2);
  }
  if (hi <= lo) return null;
  const step = p.kind === "int" ? 1 : niceStep((hi - lo) / 200);
  return { lo, hi, step };
}

function niceStep(x) {
  const e = 10 ** Math.floor(Math.log10(x));
  const m = x / e;
  return (m < 2 ? 1 : m < 5 ? 2 : 5) * e;
}

function numberControl(p, value, set) {
  const range = sliderRange(p, value);
  const box = el("input", { type: "number", step: p.kind === "float" ? "any" : "1",
                            value: fmt(value) });
  if (p.min != null) box.min = p.min;
  if (p.max != null) box.max = p.max;
  const parse = (v) => (p.kind === "float" ? parseFloat(v) : parseInt(v, 10));
  if (!range) {
    box.addEventListener("change", () => {
      const v = parse(box.value);
      if (Number.isFinite(v)) set(v);
    });
    return [box];
  }
  const slider = el("input", { type: "range", min: range.lo, max: range.hi, step: range.step,
                               value, "aria-label": p.name });
  slider.addEventListener("input", () => {
    const v = parse(slider.value);
    box.value = fmt(v);
    set(v);
  });
  box.addEventListener("change", () => {
    const v = parse(box.value);
    if (!Number.isFinite(v)) return;
    slider.value = v; // values beyond the soft range stay in the box
    set(v);
  });
  return [slider, box];
}

function colorControl(value, set) {
  const picker = el("input", { type: "color", value: linearToHex(value) });
  const note = el("span", { class: "hint", text: isHdr(value) ? "HDR (>1): picker clamps" : "" });
  picker.addEventListener("input", () => {
    note.textContent = "";
    set(hexToLinear(picker.value));
  });
  return [picker, note];
}

function vectorControl(value, set) {
  const v = Array.isArray(value) ? [...value] : [value, value, value];
  return v.map((c, i) => {
    const box = el("input", { type: "number", step: "any", value: fmt(c) });
    box.addEventListener("change", () => {
      const x = parseFloat(box.value);
      if (!Number.isFinite(x)) return;
      v[i] = x;
      set([...v]);
    });
    return box;
  });
}

function seedControl(value, set) {
  const box = el("input", { type: "number", min: 0, max: 2147483647, step: 1, value });
  box.addEventListener("change", () => {
    const v = parseInt(box.value, 10);
    if (Number.isFinite(v)) set(v);
  });
  const dice = el("button", { type: "button", class: "small", title: "random seed",
                              text: "random", onclick: () => {
                                box.value = Math.floor(Math.random() * 2147483647);
                                set(parseInt(box.value, 10));
                              } });
  return [box, dice];
}

function stopsControl(value, set) {
  const stops = (Array.isArray(value) ? value : []).map(([t, c]) => [t, c]);
  const wrap = el("div", { class: "stops" });
  const bar = el("div", { class: "gradient" });
  const redraw = () => { bar.style.background = stopsGradient(stops); };
  const rows = el("div");
  const render = () => {
    rows.replaceChildren(...stops.map((s, i) => {
      const pos = el("input", { type: "number", min: 0, max: 1, step: 0.01, value: fmt(s[0]) });
      pos.addEventListener("change", () => {
        const t = parseFloat(pos.value);
        if (Number.isFinite(t)) { stops[i][0] = Math.min(Math.max(t, 0), 1); redraw(); set(copy()); }
      });
      const [picker] = colorControl(s[1], (c) => { stops[i][1] = c; redraw(); set(copy()); });
      const del = el("button", { type: "button", class: "small", text: "×", title: "remove",
                                 onclick: () => { if (stops.length > 1) { stops.splice(i, 1); render(); set(copy()); } } });
      return el("div", { class: "sub" }, pos, picker, del);
    }));
    redraw();
  };
  const copy = () => stops.map(([t, c]) => [t, Array.isArray(c) ? [...c] : c]);
  const add = el("button", { type: "button", class: "small", text: "+ stop", onclick: () => {
    stops.push([1, [1, 1, 1]]); render(); set(copy());
  } });
  render();
  wrap.append(bar, rows, add);
  return [wrap];
}

/** A placeholder literal for a new entry's required input field. */
function blankLiteral(socket) {
  return socket === "float" ? 1 : [1, 1, 1];
}

/** One control for an entry field: a text box for an input (a link or a literal; empty
 * removes an optional one), a select for an enum, a slider for a bounded number. */
function entryControl(field, isInput, entry, emit) {
  const name = field.name;
  const title = field.doc || name;
  if (isInput) {
    const v = entry[name];
    const text = v == null ? "" : typeof v === "string" ? v : JSON.stringify(v);
    const box = el("input", { type: "text", class: name, placeholder: name, title, value: text });
    box.addEventListener("change", () => {
      if (box.value.trim() === "" && field.default != null) delete entry[name];
      else entry[name] = parseLiteral(box.value);
      emit();
    });
    return box;
  }
  const value = entry[name] ?? field.default;
  if (field.kind === "enum") {
    const options = (field.choices || []).map((c) => el("option", { value: c, text: c }));
    const sel = el("select", { title }, ...options);
    sel.value = value;
    sel.addEventListener("change", () => { entry[name] = sel.value; emit(); });
    return sel;
  }
  const bounded = field.min != null && field.max != null && field.max - field.min <= HUGE;
  const box = el("input", bounded
    ? { type: "range", min: field.min, max: field.max, step: (field.max - field.min) / 100,
        value, "aria-label": name, title }
    : { type: "number", step: "any", value, "aria-label": name, title });
  box.addEventListener(bounded ? "input" : "change", () => {
    const v = parseFloat(box.value);
    if (Number.isFinite(v)) { entry[name] = v; emit(); }
  });
  return box;
}

/** A stack param: one row per entry with a control per declared entry field (p.entry). */
function stackControl(p, value, set) {
  const fields = p.entry || { inputs: [], params: [] };
  const entries = (Array.isArray(value) ? value : []).map((e) => ({ ...e }));
  const wrap = el("div");
  const emit = () => set(entries.map((e) => ({ ...e })));
  const render = () => {
    wrap.replaceChildren(...entries.map((entry, i) => {
      const controls = [...fields.inputs.map((f) => entryControl(f, true, entry, emit)),
                        ...fields.params.map((f) => entryControl(f, false, entry, emit))];
      const del = el("button", { type: "button", class: "small", text: "×", title: "remove",
                                 onclick: () => { entries.splice(i, 1); render(); emit(); } });
      return el("div", { class: "sub layer" }, ...controls, del);
    }));
  };
  render();
  const add = el("button", { type: "button", class: "small", text: "+ entry",
                             title: `add an entry on top of ${p.name}`, onclick: () => {
    const entry = {};
    for (const f of fields.inputs) if (f.default == null) entry[f.name] = blankLiteral(f.type);
    for (const f of fields.params) entry[f.name] = f.default;
    entries.push(entry); render(); emit();
  } });
  return [wrap, add];
}

function parseLiteral(text) {
  try {
    const v = JSON.parse(text);
    return typeof v === "number" || Array.isArray(v) ? v : text;
  } catch {
    return text;
  }
}

function paramControl(p, value, set) {
  switch (p.kind) {
    case "float":
    case "int":
      return numberControl(p, value, set);
    case "bool": {
      const box = el("input", { type: "checkbox" });
      box.checked = Boolean(value);
      box.addEventListener("change", () => set(box.checked));
      return [box];
    }
    case "enum": {
      const sel = el("select", {}, ...(p.choices || []).map((c) => el("option", { value: c, text: c })));
      sel.value = value;
      sel.addEventListener("change", () => set(sel.value));
      return [sel];
    }
    case "color":
      return colorControl(value, set);
    case "vector":
      return vectorControl(value, set);
    case "seed":
      return seedControl(value, set);
    case "string":
    case "file":
      return stringControl(p, value, set);
    case "stops":
      return stopsControl(value, set);
    case "stack":
      return stackControl(p, value, set);
    default:
      return [el("span", { class: "hint", text: JSON.stringify(value) })];
  }
}

const OPS = {
  "==": (a, b) => a === b, "!=": (a, b) => a !== b, ">": (a, b) => a > b,
  ">=": (a, b) => a >= b, "<": (a, b) => a < b, "<=": (a, b) => a <= b,
  in: (a, b) => Array.isArray(b) && b.includes(a),
};
const WORDS = { "==": "is", "!=": "is not", in: "is one of" };

function show(v) {
  return typeof v === "string" ? `'${v}'` : JSON.stringify(v);
}

/** "dims is '4d'", "octaves > 1" (as texgraph.conditions words them). */
export function conditionText(c) {
  const value = c.op === "in" && Array.isArray(c.value) ? c.value.map(show).join(", ")
    : show(c.value);
  return `${c.param} ${WORDS[c.op] || c.op} ${value}`;
}

/** The conditions of `conds` that fail for `params` (missing params take their default). */
export function failingConditions(conds, params, spec) {
  return (conds || []).filter((c) => {
    const decl = spec.params.find((p) => p.name === c.param);
    const value = c.param in params ? params[c.param] : decl && decl.default;
    const op = OPS[c.op];
    return op ? !op(value, c.value) : false; // an op this page does not know: never dims
  });
}

/** Dim the rows and chips of `card` whose active_if fails for the node's current params. */
function markInactive(card, spec, node) {
  const params = (node && typeof node.params === "object" && node.params) || {};
  const mark = (elem, decl) => {
    if (!elem || !decl.active_if) return;
    const bad = failingConditions(decl.active_if, params, spec);
    elem.classList.toggle("inactive", bad.length > 0);
    const now = bad.map((c) => `${c.param} is ${show(c.param in params ? params[c.param]
      : (spec.params.find((p) => p.name === c.param) || {}).default)}`);
    const tip = `no effect unless ${decl.active_if.map(conditionText).join(" and ")}`;
    if (bad.length) elem.title = `${tip} (${[...new Set(now)].join(", ")})`;
    else elem.removeAttribute("title");
  };
  for (const p of spec.params) mark(card.querySelector(`.param[data-param="${CSS.escape(p.name)}"]`), p);
  for (const i of spec.inputs) mark(card.querySelector(`.chip[data-input="${CSS.escape(i.name)}"]`), i);
}

/**
 * Fill `container` with one card per node. `onParam(nodeId, name, value)` is called on
 * every edit; `onJump(nodeId)` when a link chip is clicked.
 */
export function buildNodes(container, graph, registry, { onParam, onJump }) {
  const nodes = graph && typeof graph.nodes === "object" && graph.nodes ? graph.nodes : {};
  const cards = Object.entries(nodes).map(([id, node]) => {
    const spec = registry.get(node && node.type);
    const card = el("article", { class: "node", "data-node": id });
    card.append(el("header", {},
      el("span", { class: "id", text: id }),
      el("span", { class: "type", text: node && node.type ? String(node.type) : "?" }),
      el("span", { class: "cat", text: spec ? spec.category : "unknown type" })));
    if (spec) card.title = spec.doc;
    const params = (node && typeof node.params === "object" && node.params) || {};
    const inputs = (node && typeof node.inputs === "object" && node.inputs) || {};
    const chips = Object.entries(inputs).map(([name, ref]) => {
      const text = typeof ref === "string" ? `${name} ← ${ref}` : `${name} = ${JSON.stringify(ref)}`;
      const chip = el("span", { class: "chip", "data-input": name, text });
      if (typeof ref === "string") chip.addEventListener("click", () => onJump(ref.split(".")[0]));
      return chip;
    });
    if (chips.length) card.append(el("div", { class: "inputs" }, ...chips));
    const more = el("details", { class: "more" }, el("summary", { text: "more" }));
    for (const p of spec ? spec.params : []) {
      const value = p.name in params ? params[p.name] : p.default;
      const row = el("div", { class: "param", "data-param": p.name });
      const depends = p.active_if ? `\nonly has an effect when ${p.active_if.map(conditionText).join(" and ")}` : "";
      row.append(el("label", { text: p.name, title: p.doc + (p.unit ? ` [${p.unit}]` : "") + depends }));
      const set = (v) => { onParam(id, p.name, v); markInactive(card, spec, node); };
      row.append(el("div", { class: "ctl" }, ...paramControl(p, value, set)));
      (p.advanced && !(p.name in params) ? more : card).append(row);
    }
    if (more.childElementCount > 1) card.append(more);
    card.append(el("div", { class: "node-errors" }));
    if (spec) markInactive(card, spec, node);
    return card;
  });
  container.replaceChildren(...cards);
  return cards.length;
}

/**
 * Show problems (errors) and warnings next to the node and field they name; returns the ones
 * shown nowhere. Warnings (set values that have no effect) are styled apart from errors.
 */
export function showProblems(container, problems, warnings = []) {
  for (const c of container.querySelectorAll(".node.error, .param.error, .chip.error, .param.warn, .chip.warn")) {
    c.classList.remove("error", "warn");
  }
  for (const m of container.querySelectorAll(".msg")) m.remove();
  const rest = [];
  const place = (p, cls) => {
    const card = p.node != null ? container.querySelector(`.node[data-node="${CSS.escape(p.node)}"]`) : null;
    if (!card) { rest.push(p); return; }
    if (cls === "error") card.classList.add("error");
    const field = p.field || "";
    const param = field.startsWith("params.") ? field.slice(7).split(/[.[]/)[0] : null;
    const row = param && card.querySelector(`.param[data-param="${CSS.escape(param)}"]`);
    const msg = el("span", { class: `msg ${cls}`, text: p.text || p.message });
    if (row) {
      const folded = row.closest("details");
      if (folded) folded.open = true;
      row.classList.add(cls);
      row.append(msg);
    } else {
      const input = field.startsWith("inputs.") && card.querySelector(
        `.chip[data-input="${CSS.escape(field.slice(7))}"]`);
      if (input) input.classList.add(cls);
      card.querySelector(".node-errors").append(msg);
    }
  };
  for (const p of problems) place(p, "error");
  for (const w of warnings) place(w, "warn");
  return rest;
}
