// web/graphdoc.js against docs/format.md and the real registry / examples.

import assert from "node:assert/strict";
import { describe, test } from "node:test";

import {
  OUTPUTS_ID, channelSockets, freshId, inputSockets, linkRefusal, links, normalise, outputSockets,
  parseRef, pasteSnippet, readPath, removeNodes, renameNode, snippet, upstream, upstreamKey,
  uiNodes, validId, wouldCycle, writePath,
} from "../../web/graphdoc.js";
import { example, exampleNames, idCases, linkText, registry, registryData } from "./helpers.mjs";

const REG = registry();
const layered = () => example("layered.json");
const clone = (v) => JSON.parse(JSON.stringify(v));
const linkSet = (g) => links(g, REG).map(linkText).sort();
// every string anywhere in a value (to look for a stale id)
const strings = (v) => (typeof v === "string" ? [v]
  : v && typeof v === "object" ? Object.values(v).flatMap(strings) : []);

// examples/layered.json, read by hand: every link it holds (node inputs, the `stack` node's
// layer entries' `input` / `mask`, material outputs). The entries' modes are not links.
const LAYERED_LINKS = [
  "stone_tone inputs.t <- cobbles.id",
  "grout inputs.value <- cobbles.f2_f1",
  "moss_mask inputs.value <- moss_noise",
  "moss inputs.t <- moss_noise",
  "grime inputs.t <- grime_noise",
  "scratches inputs.value <- scratch_noise",
  "stack inputs.base <- stone_tone",
  "stack params.layers.0.mask <- joints.value",
  "stack params.layers.1.input <- grime",
  "stack params.layers.2.input <- moss",
  "stack params.layers.2.mask <- moss_mask",
  "stack params.layers.3.mask <- scratches",
  "wet inputs.a <- moss_mask",
  "bump inputs.a <- grout",
  "joints inputs.value <- grout",
  `${OUTPUTS_ID} outputs.diffuse <- stack`,
  `${OUTPUTS_ID} outputs.specular <- wet`,
  `${OUTPUTS_ID} outputs.height <- bump`,
].sort();

describe("parseRef", () => {
  test("a bare id is that node's first output, id.output names one", () => {
    assert.deepEqual(parseRef("cobbles"), { node: "cobbles", output: null });
    assert.deepEqual(parseRef("cobbles.f2_f1"), { node: "cobbles", output: "f2_f1" });
  });
  test("literals are not links", () => {
    for (const v of [0.3, 40, [0.1, 0.2, 0.3], "", null, undefined, true, { a: 1 }]) {
      assert.equal(parseRef(v), null, JSON.stringify(v));
    }
  });
});

describe("linkRefusal follows the conversion table of docs/format.md", () => {
  // float -> color / vector broadcast, color -> float luminance; color <-> vector and
  // vector -> float are refused; a socket always feeds its own type.
  const allowed = new Set(["float>float", "color>color", "vector>vector",
                           "float>color", "float>vector", "color>float"]);
  for (const from of ["float", "color", "vector"]) {
    for (const to of ["float", "color", "vector"]) {
      const ok = allowed.has(`${from}>${to}`);
      test(`${from} -> ${to} ${ok ? "connects" : "is refused"}`, () => {
        const why = linkRefusal(from, to);
        if (ok) assert.equal(why, null);
        else {
          assert.equal(typeof why, "string");
          assert.ok(why.includes(from) && why.includes(to), why);
        }
      });
    }
  }
  test("every real input / output pair is judged the same way", () => {
    const types = new Set();
    for (const s of REG.values()) {
      for (const io of [...s.inputs, ...s.outputs]) types.add(io.type);
    }
    assert.deepEqual([...types].sort(), ["color", "float", "vector"]);
  });
});

describe("sockets", () => {
  test("a layers node gets one input and one mask socket per stack entry, no mode socket", () => {
    const g = layered();
    const socks = inputSockets(REG.get("layers"), g.nodes.stack);
    const keys = socks.map((s) => s.key);
    assert.deepEqual(keys, ["base",
      "layers[0].input", "layers[0].mask", "layers[1].input", "layers[1].mask",
      "layers[2].input", "layers[2].mask", "layers[3].input", "layers[3].mask"]);
    const byKey = Object.fromEntries(socks.map((s) => [s.key, s]));
    assert.equal(byKey["layers[2].input"].type, "color");
    assert.equal(byKey["layers[2].mask"].type, "float");
    assert.equal(byKey["layers[2].input"].required, true); // docs: `input` is required
    assert.equal(byKey["layers[2].mask"].required, false); // default 1
    // each socket's path reads the value the graph holds there
    assert.equal(readPath(g, "stack", byKey["layers[2].mask"].path), "moss_mask");
    assert.equal(readPath(g, "stack", byKey.base.path), "stone_tone");
  });
  test("outputs and channels come from the declarations", () => {
    assert.deepEqual(outputSockets(REG.get("cells")).map((o) => o.name),
                     REG.get("cells").outputs.map((o) => o.name));
    assert.deepEqual(outputSockets(undefined), []);
    const ch = channelSockets(registryData().channels);
    assert.ok(ch.some((c) => c.key === "diffuse" && c.type === "color"));
    assert.ok(ch.some((c) => c.key === "normal" && c.type === "vector"));
    assert.deepEqual(ch.find((c) => c.key === "height").path, ["outputs", "height"]);
  });
  test("a node of an unknown type keeps one socket per input it sets", () => {
    const socks = inputSockets(undefined, { type: "nope", inputs: { a: "x", b: 1 } });
    assert.deepEqual(socks.map((s) => s.key), ["a", "b"]);
  });
});

describe("links", () => {
  test("finds every link of examples/layered.json, stack entries and outputs included", () => {
    assert.deepEqual(linkSet(layered()), LAYERED_LINKS);
  });
  test("a stack entry's mode string is not a link, even when a node has that name", () => {
    const g = layered();
    // a node called "multiply": two entries have mode "multiply", the math nodes op "multiply"
    g.nodes.multiply = { type: "constant" };
    const found = links(g, REG);
    assert.ok(!found.some((l) => l.from.node === "multiply"), found.map(linkText).join("\n"));
    assert.ok(!found.some((l) => ["multiply", "normal", "screen"].includes(l.ref)));
    assert.deepEqual(linkSet(g), LAYERED_LINKS);
  });
  test("every link of every example reads a node that exists and an output it declares", () => {
    for (const name of exampleNames()) {
      const g = example(name);
      const found = links(g, REG);
      assert.ok(found.length > 0, name);
      for (const l of found) {
        const src = g.nodes[l.from.node];
        assert.ok(src, `${name}: ${linkText(l)}: no node ${l.from.node}`);
        if (l.from.output !== null) {
          const outs = REG.get(src.type).outputs.map((o) => o.name);
          assert.ok(outs.includes(l.from.output), `${name}: ${linkText(l)}`);
        }
        assert.equal(readPath(g, l.to, l.path), l.ref, `${name}: ${linkText(l)}`);
      }
      // literal outputs (numbers, colours) are not links
      for (const [ch, v] of Object.entries(g.outputs)) {
        const linked = found.some((l) => l.to === OUTPUTS_ID && l.path[1] === ch);
        assert.equal(linked, typeof v === "string", `${name}: outputs.${ch}`);
      }
    }
  });
});

describe("upstream / wouldCycle", () => {
  test("upstream of the stack follows its entry links", () => {
    const up = upstream(layered(), "stack", REG);
    assert.deepEqual([...up].sort(), ["cobbles", "grime", "grime_noise", "grout", "joints", "moss",
      "moss_mask", "moss_noise", "scratch_noise", "scratches", "stone_tone"]);
    assert.deepEqual([...upstream(layered(), "moss_noise", REG)], []);
  });
  test("a back-edge closes a cycle", () => {
    const g = layered();
    assert.equal(wouldCycle(g, "joints", "grout", REG), true); // joints reads grout
    assert.equal(wouldCycle(g, "stack", "cobbles", REG), true); // long way round
    // moss_mask feeds stack only through layers[2].mask
    assert.equal(wouldCycle(g, "stack", "moss_mask", REG), true);
    assert.equal(wouldCycle(g, "bump", "bump", REG), true); // a self link
  });
  test("a forward edge does not", () => {
    const g = layered();
    assert.equal(wouldCycle(g, "grout", "joints", REG), false); // exists already
    assert.equal(wouldCycle(g, "moss_noise", "stack", REG), false);
    assert.equal(wouldCycle(g, "cobbles", "wet", REG), false); // unrelated branches
    assert.equal(wouldCycle(g, "wet", "bump", REG), false);
    assert.equal(wouldCycle(g, "stack", OUTPUTS_ID, REG), false);
  });
});

describe("validId / freshId", () => {
  // judged by texgraph's ID_PATTERN (Python, full match): the same rule on both sides
  for (const [id, valid] of idCases()) {
    test(`validId(${JSON.stringify(id)}) is ${valid} as in texgraph's ID_PATTERN`, () => {
      assert.equal(validId(id), valid);
    });
  }
  test("the outputs pseudo node id is never a node id", () => {
    assert.equal(validId(OUTPUTS_ID), false);
  });
  test("freshId: the type name, then _2, _3 ... skipping taken ids", () => {
    const g = layered();
    assert.equal(freshId(g, "perlin"), "perlin");
    g.nodes.perlin = { type: "perlin" };
    assert.equal(freshId(g, "perlin"), "perlin_2");
    assert.equal(freshId(g, "perlin", new Set(["perlin_2"])), "perlin_3");
    g.nodes.perlin_2 = { type: "perlin" };
    assert.equal(freshId(g, "perlin_2"), "perlin_3");
    for (const base of ["fbm", "3d", "a.b", "has space", "-x", ""]) {
      const id = freshId(g, base);
      assert.ok(validId(id) && !(id in g.nodes), `${JSON.stringify(base)} -> ${id}`);
    }
  });
});

describe("renameNode", () => {
  const withUi = () => {
    const g = layered();
    const ui = uiNodes(g);
    Object.keys(g.nodes).forEach((id, i) => { ui[id] = { x: 10 * i, y: 100 - 5 * i }; });
    return g;
  };
  test("updates inputs, output suffixes, stack entry links, outputs and ui", () => {
    const g = withUi();
    const posGrout = g.ui.nodes.grout;
    assert.equal(renameNode(g, "cobbles", "stones", REG), null);
    assert.equal(renameNode(g, "moss_mask", "cover", REG), null);
    assert.equal(renameNode(g, "joints", "j", REG), null);
    assert.equal(renameNode(g, "stack", "comp", REG), null);
    assert.equal(renameNode(g, "grout", "mortar", REG), null);
    assert.equal(g.nodes.stone_tone.inputs.t, "stones.id");
    assert.equal(g.nodes.mortar.inputs.value, "stones.f2_f1");
    assert.equal(g.nodes.wet.inputs.a, "cover");
    assert.equal(g.nodes.bump.inputs.a, "mortar");
    assert.equal(g.nodes.j.inputs.value, "mortar");
    const layers = g.nodes.comp.params.layers;
    assert.equal(layers[0].mask, "j.value");
    assert.equal(layers[2].mask, "cover");
    assert.equal(layers[2].input, "moss");
    assert.deepEqual(layers.map((e) => e.mode), ["multiply", "multiply", "normal", "screen"]);
    assert.equal(g.outputs.diffuse, "comp");
    assert.equal(g.outputs.shininess, 40);
    assert.deepEqual(g.ui.nodes.mortar, posGrout);
    for (const old of ["cobbles", "moss_mask", "joints", "stack", "grout"]) {
      assert.ok(!(old in g.nodes) && !(old in g.ui.nodes), old);
      assert.ok(!strings(g.nodes).concat(strings(g.outputs)).some((s) => s === old ||
        s.startsWith(`${old}.`)), `a reference to ${old} is left`);
    }
    assert.equal(links(g, REG).length, LAYERED_LINKS.length);
  });
  test("renaming a node to a blend mode's name leaves the modes alone", () => {
    const g = layered();
    assert.equal(renameNode(g, "grime", "multiply", REG), null);
    assert.equal(g.nodes.stack.params.layers[1].input, "multiply");
    assert.equal(renameNode(g, "multiply", "dirt", REG), null);
    assert.deepEqual(g.nodes.stack.params.layers.map((e) => e.mode),
                     ["multiply", "multiply", "normal", "screen"]);
    assert.equal(g.nodes.stack.params.layers[1].input, "dirt");
    assert.equal(g.nodes.wet.params.op, "multiply");
  });
  test("refuses invalid and taken ids, leaving the graph as it was", () => {
    const g = withUi();
    const before = clone(g);
    const bad = ["", "1moss", "-moss", "a.b", "a b", OUTPUTS_ID, "m".repeat(65), "moss\n"];
    for (const to of [...bad, "grout", "stack"]) {
      const why = renameNode(g, "moss", to, REG);
      assert.equal(typeof why, "string", JSON.stringify(to));
      assert.ok(why.length > 0);
    }
    assert.match(renameNode(g, "moss", "grout", REG), /exists/u);
    assert.equal(typeof renameNode(g, "no_such_node", "x", REG), "string");
    assert.deepEqual(g, before);
    assert.equal(renameNode(g, "moss", "moss", REG), null);
    assert.deepEqual(g, before);
    assert.equal(renameNode(g, "moss", "m".repeat(64), REG), null); // 64 is the limit
  });
  test("accepts ids in any script, as texgraph does (docs/format.md: letters of any script)", () => {
    const g = layered();
    assert.equal(renameNode(g, "moss", "mousse_été", REG), null);
    assert.equal(g.nodes.stack.params.layers[2].input, "mousse_été");
  });
  test("a free id that names an Object.prototype member is not 'taken'", () => {
    for (const to of ["constructor", "toString", "valueOf", "hasOwnProperty", "__proto__"]) {
      const g = layered();
      assert.equal(renameNode(g, "moss", to, REG), null, to);
      assert.ok(Object.keys(g.nodes).includes(to), `${to} is not a node after the rename`);
      assert.equal(g.nodes.stack.params.layers[2].input, to);
    }
  });
});

describe("removeNodes", () => {
  test("removes every link that reads a removed node, keeping the rest", () => {
    const g = layered();
    uiNodes(g).grout = { x: 1, y: 2 };
    g.ui.nodes.wet = { x: 3, y: 4 };
    removeNodes(g, ["moss_mask", "grout"], REG);
    assert.ok(!("moss_mask" in g.nodes) && !("grout" in g.nodes));
    assert.deepEqual(g.ui.nodes, { wet: { x: 3, y: 4 } });
    const gone = new Set(["wet inputs.a <- moss_mask", "stack params.layers.2.mask <- moss_mask",
      "bump inputs.a <- grout", "joints inputs.value <- grout",
      "moss_mask inputs.value <- moss_noise", "grout inputs.value <- cobbles.f2_f1"]);
    assert.deepEqual(linkSet(g), LAYERED_LINKS.filter((l) => !gone.has(l)));
    assert.equal(g.nodes.wet.inputs.b, 0.3); // literals stay
    const entry = g.nodes.stack.params.layers[2];
    assert.equal(entry.input, "moss");
    assert.equal(entry.mode, "normal");
    assert.equal(entry.opacity, 0.9);
    assert.equal(entry.mask, undefined);
    for (const s of strings(g)) assert.ok(!/^(moss_mask|grout)(\.|$)/u.test(s), s);
  });
  test("removing a node an output reads unsets that channel only", () => {
    const g = layered();
    removeNodes(g, ["stack"], REG);
    assert.deepEqual(g.outputs, { specular: "wet", shininess: 40, height: "bump" });
  });
});

describe("snippet", () => {
  test("keeps the chosen nodes with only the links between them", () => {
    const g = layered();
    const ui = uiNodes(g);
    ui.moss_noise = { x: 1, y: 1 };
    ui.stack = { x: 2, y: 2 };
    ui.bump = { x: 3, y: 3 };
    const before = clone(g);
    const s = snippet(g, ["moss_noise", "moss_mask", "wet", "stack", "not_a_node"], REG);
    assert.deepEqual(g, before); // the graph is not touched
    assert.deepEqual(Object.keys(s.nodes).sort(), ["moss_mask", "moss_noise", "stack", "wet"]);
    assert.deepEqual(linkSet(s), ["moss_mask inputs.value <- moss_noise",
      "stack params.layers.2.mask <- moss_mask", "wet inputs.a <- moss_mask"]);
    assert.deepEqual(s.outputs, {});
    assert.equal(s.texgraph, 1);
    // literals stay, stack entries keep their params
    assert.deepEqual(s.nodes.stack.params.layers[0].input, [0.12, 0.11, 0.1]);
    assert.deepEqual(s.nodes.stack.params.layers.map((e) => e.mode),
                     ["multiply", "multiply", "normal", "screen"]);
    assert.equal(s.nodes.wet.inputs.b, 0.3);
    assert.equal(s.nodes.stack.inputs.base, undefined);
    assert.deepEqual(s.ui, { nodes: { moss_noise: { x: 1, y: 1 }, stack: { x: 2, y: 2 } } });
    // a copy: editing the snippet does not edit the graph
    s.nodes.moss_noise.params.octaves = 1;
    assert.equal(g.nodes.moss_noise.params.octaves, 5);
  });
});

describe("pasteSnippet", () => {
  const part = () => {
    const s = snippet(layered(), ["moss_noise", "moss_mask", "wet", "stack"], REG);
    s.nodes.wet.inputs.b = "elsewhere"; // links out of the snippet
    s.nodes.stack.params.layers[1].input = "grime";
    s.ui = { nodes: { moss_noise: { x: 100, y: 50 }, moss_mask: { x: 300, y: 80 },
                      wet: { x: 500, y: 20 }, stack: { x: 400, y: 200 } } };
    return s;
  };
  test("into a graph holding those ids: fresh ids, internal links follow, external dropped", () => {
    const g = layered();
    g.nodes.elsewhere = { type: "constant" }; // same name as the snippet's external source
    const before = clone(g);
    const ids = pasteSnippet(g, part(), { x: 1000, y: 2000 }, REG);
    assert.equal(ids.length, 4);
    assert.equal(new Set(ids).size, 4);
    for (const id of ids) {
      assert.ok(validId(id) && !(id in before.nodes), id);
      assert.ok(id in g.nodes, id);
    }
    for (const id of Object.keys(before.nodes)) assert.deepEqual(g.nodes[id], before.nodes[id]);
    assert.deepEqual(g.outputs, before.outputs);
    const [noise, mask, wet, stack] = ids; // in the snippet's order
    assert.equal(g.nodes[noise].type, "fbm");
    assert.equal(g.nodes[mask].inputs.value, noise);
    assert.equal(g.nodes[wet].inputs.a, mask);
    assert.equal(g.nodes[wet].inputs.b, undefined);
    assert.equal(g.nodes[stack].params.layers[2].mask, mask);
    assert.equal(g.nodes[stack].params.layers[1].input, undefined);
    assert.equal(g.nodes[stack].inputs.base, undefined);
    const pasted = new Set(ids);
    const newLinks = links(g, REG).filter((l) => pasted.has(l.to)).map((l) => [l.to, l.from.node]);
    assert.deepEqual(newLinks.sort(), [[mask, noise], [stack, mask], [wet, mask]].sort());
    // top-left (100, 20) lands at (1000, 2000), the layout kept
    const pos = g.ui.nodes;
    assert.deepEqual(pos[noise], { x: 1000, y: 2030 });
    assert.deepEqual(pos[mask], { x: 1200, y: 2060 });
    assert.deepEqual(pos[wet], { x: 1400, y: 2000 });
    assert.deepEqual(pos[stack], { x: 1300, y: 2180 });
  });
  test("ids that are free are kept", () => {
    const g = { texgraph: 1, nodes: {}, outputs: {} };
    const ids = pasteSnippet(g, part(), { x: 0, y: 0 }, REG);
    assert.deepEqual(ids, ["moss_noise", "moss_mask", "wet", "stack"]);
    assert.equal(g.nodes.stack.params.layers[2].mask, "moss_mask");
  });
  test("pasting twice gives two separate copies", () => {
    const g = { texgraph: 1, nodes: {}, outputs: {} };
    const a = pasteSnippet(g, part(), { x: 0, y: 0 }, REG);
    const b = pasteSnippet(g, part(), { x: 0, y: 500 }, REG);
    assert.equal(new Set([...a, ...b]).size, 8);
    assert.equal(g.nodes[b[1]].inputs.value, b[0]);
    assert.equal(g.nodes[a[1]].inputs.value, a[0]);
  });
  test("a whole saved graph: positions of ids that are not nodes do not move the paste", () => {
    // the editor saves the outputs node's position too; docs/format.md: positions of ids
    // that are not nodes are ignored
    const data = part();
    data.ui.nodes[OUTPUTS_ID] = { x: -900, y: -900 };
    const g = { texgraph: 1, nodes: {}, outputs: {} };
    pasteSnippet(g, data, { x: 1000, y: 2000 }, REG);
    assert.deepEqual(g.ui.nodes.wet, { x: 1400, y: 2000 });
    assert.deepEqual(g.ui.nodes.moss_noise, { x: 1000, y: 2030 });
    assert.ok(!(OUTPUTS_ID in g.nodes));
  });
  test("throws a clear Error on data that is not a graph, changing nothing", () => {
    const g = layered();
    const before = clone(g);
    for (const data of [null, undefined, 42, "moss", [], [1, 2], {}, { nodes: [] },
      { nodes: "x" }, { texgraph: 1 }]) {
      assert.throws(() => pasteSnippet(g, data, { x: 0, y: 0 }, REG),
                    (e) => e instanceof Error && /graph/u.test(e.message) &&
                           /nodes/u.test(e.message), JSON.stringify(data));
    }
    assert.deepEqual(g, before);
  });
});

describe("upstreamKey", () => {
  const key = (g, id) => upstreamKey(g, id, REG);
  test("changes when an upstream node's param changes, through stack entries too", () => {
    const g = layered();
    const k0 = key(g, "stack");
    g.nodes.moss_noise.params.octaves = 6; // reaches stack via moss and the mask
    const k1 = key(g, "stack");
    assert.notEqual(k1, k0);
    g.nodes.scratch_noise.params.seed = 7; // only via layers[3].mask
    const k2 = key(g, "stack");
    assert.notEqual(k2, k1);
    g.nodes.cobbles.params.jitter = 0.5; // via base and via layers[0].mask
    assert.notEqual(key(g, "stack"), k2);
  });
  test("changes when the node itself changes", () => {
    const g = layered();
    const k0 = key(g, "moss_mask");
    g.nodes.moss_mask.params.in_max = 0.4;
    assert.notEqual(key(g, "moss_mask"), k0);
  });
  test("does not change for nodes that are not upstream, ui or outputs", () => {
    const g = layered();
    const k0 = key(g, "moss_mask");
    const s0 = key(g, "stack");
    g.nodes.wet.params.op = "add"; // downstream of moss_mask, unrelated to stack
    g.nodes.bump.inputs.b = 0.01;
    g.nodes.cobbles.params.scale = 9; // another branch for moss_mask
    assert.equal(key(g, "moss_mask"), k0);
    const s1 = key(g, "stack");
    assert.notEqual(s1, s0); // cobbles is upstream of stack
    g.nodes.wet.params.op = "subtract";
    uiNodes(g).stack = { x: 5, y: 5 };
    g.outputs.shininess = 10;
    g.nodes.extra = { type: "perlin" };
    assert.equal(key(g, "stack"), s1);
    assert.equal(key(g, "moss_mask"), k0);
  });
});

describe("normalise / readPath / writePath", () => {
  test("normalise adds what the editor writes to and keeps the rest, on a copy", () => {
    const src = { name: "x", ui: { view: 1 } };
    const g = normalise(src);
    assert.deepEqual(g, { name: "x", ui: { view: 1 }, texgraph: 1, nodes: {}, outputs: {} });
    assert.deepEqual(src, { name: "x", ui: { view: 1 } });
    assert.deepEqual(normalise(null), { texgraph: 1, nodes: {}, outputs: {} });
    const full = layered();
    assert.deepEqual(normalise(full), full);
  });
  test("writePath sets and deletes inside stack entries and outputs", () => {
    const g = layered();
    writePath(g, "stack", ["params", "layers", 1, "mask"], "moss_mask");
    assert.equal(g.nodes.stack.params.layers[1].mask, "moss_mask");
    assert.equal(readPath(g, "stack", ["params", "layers", 1, "mask"]), "moss_mask");
    writePath(g, "stack", ["params", "layers", 1, "mask"], undefined);
    assert.ok(!("mask" in g.nodes.stack.params.layers[1]));
    writePath(g, OUTPUTS_ID, ["outputs", "emission"], "moss");
    assert.equal(readPath(g, OUTPUTS_ID, ["outputs", "emission"]), "moss");
    writePath(g, "cobbles", ["inputs", "p"], "grout"); // creates the inputs object
    assert.deepEqual(g.nodes.cobbles.inputs, { p: "grout" });
    writePath(g, "moss_noise", ["inputs", "p"], undefined); // nothing to delete: no-op
    assert.ok(!("inputs" in g.nodes.moss_noise));
    assert.equal(readPath(g, "moss_noise", ["inputs", "p"]), undefined);
  });
});
