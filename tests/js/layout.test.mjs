// web/layout.js: the layered layout, checked by its geometry (not its arithmetic).

import assert from "node:assert/strict";
import { describe, test } from "node:test";
import { Worker } from "node:worker_threads";

import { OUTPUTS_ID, links } from "../../web/graphdoc.js";
import { layeredLayout } from "../../web/layout.js";
import { example, exampleNames, registry } from "./helpers.mjs";

const REG = registry();
const LAYOUT_URL = new URL("../../web/layout.js", import.meta.url).href;

/** A deterministic pseudo-random generator (LCG), values in [0, 1). */
function rng(seed) {
  let s = seed >>> 0;
  return () => {
    s = (Math.imul(s, 1664525) + 1013904223) >>> 0;
    return s / 2 ** 32;
  };
}

/** Box sizes that differ per node (so a column's width and heights vary). */
function sizesFor(ids, seed) {
  const r = rng(seed);
  return new Map(ids.map((id) => [id, [Math.round(100 + 180 * r()), Math.round(30 + 200 * r())]]));
}

/** The editor's inputs for a graph (web/editor.js placed()): node ids, then the outputs node. */
function fromGraph(g) {
  const ids = [...Object.keys(g.nodes), OUTPUTS_ID];
  const feeds = new Map(ids.map((id) => [id, []]));
  for (const l of links(g, REG)) if (feeds.has(l.to)) feeds.get(l.to).push(l.from.node);
  return { ids, feeds };
}

function overlap(a, sa, b, sb) {
  return a.x < b.x + sb[0] && b.x < a.x + sa[0] && a.y < b.y + sb[1] && b.y < a.y + sa[1];
}

/** The layout's promises: every node placed at finite integers; a node right of (and clear
 * of) everything that feeds it; no two boxes overlap; sinks right of everything else. */
function checkLayout(label, ids, feeds, sizes, sinks) {
  const pos = layeredLayout(ids, feeds, (id) => sizes.get(id), sinks);
  for (const id of ids) {
    const p = pos.get(id);
    assert.ok(p && Number.isFinite(p.x) && Number.isFinite(p.y), `${label}: ${id} has no position`);
  }
  for (const [id, srcs] of feeds) {
    for (const src of srcs) {
      if (!pos.has(src) || !pos.has(id) || src === id) continue;
      const a = pos.get(src);
      const b = pos.get(id);
      assert.ok(b.x > a.x, `${label}: ${id} (x ${b.x}) is not right of ${src} (x ${a.x})`);
      assert.ok(b.x >= a.x + sizes.get(src)[0],
                `${label}: ${id} starts before ${src} (width ${sizes.get(src)[0]}) ends`);
    }
  }
  for (let i = 0; i < ids.length; i++) {
    for (let j = i + 1; j < ids.length; j++) {
      const [a, b] = [ids[i], ids[j]];
      assert.ok(!overlap(pos.get(a), sizes.get(a), pos.get(b), sizes.get(b)),
                `${label}: ${a} ${JSON.stringify(pos.get(a))} overlaps ${b} ${JSON.stringify(pos.get(b))}`);
    }
  }
  for (const s of sinks.filter((id) => ids.includes(id))) {
    for (const id of ids) {
      if (sinks.includes(id)) continue;
      assert.ok(pos.get(s).x > pos.get(id).x, `${label}: sink ${s} is not right of ${id}`);
      assert.ok(pos.get(s).x >= pos.get(id).x + sizes.get(id)[0], `${label}: sink ${s} overlaps ${id}'s column`);
    }
  }
  return pos;
}

describe("layeredLayout", () => {
  test("every example graph: feeders left of what they feed, no overlaps, outputs last", () => {
    for (const name of exampleNames()) {
      const { ids, feeds } = fromGraph(example(name));
      for (const seed of [1, 2, 3]) checkLayout(name, ids, feeds, sizesFor(ids, seed), [OUTPUTS_ID]);
    }
  });

  test("layered.json: the longest chain decides the column", () => {
    const { ids, feeds } = fromGraph(example("layered.json"));
    const sizes = new Map(ids.map((id) => [id, [100, 50]]));
    const pos = layeredLayout(ids, feeds, (id) => sizes.get(id), [OUTPUTS_ID]);
    // cobbles -> grout -> joints -> stack (layers[0].mask): stack is 3 columns after cobbles
    const xs = [...new Set([...pos.values()].map((p) => p.x))].sort((a, b) => a - b);
    const col = (id) => xs.indexOf(pos.get(id).x);
    assert.equal(col("cobbles"), 0);
    assert.equal(col("grout"), 1);
    assert.equal(col("joints"), 2);
    assert.equal(col("stack"), 3);
    assert.equal(col(OUTPUTS_ID), xs.length - 1);
    assert.equal(col(OUTPUTS_ID), 4);
  });

  test("random DAGs keep the same promises", () => {
    const r = rng(42);
    for (let k = 0; k < 60; k++) {
      const n = 1 + Math.floor(r() * 24);
      const ids = Array.from({ length: n }, (_, i) => `n${i}`);
      // links only from lower to higher index: acyclic; shuffle the id order given
      const feeds = new Map(ids.map((id, i) => [id, ids.slice(0, i).filter(() => r() < 0.2)]));
      const order = [...ids].sort(() => r() - 0.5);
      const sinks = r() < 0.5 ? [ids[n - 1]] : [];
      checkLayout(`dag ${k}`, order, feeds, sizesFor(ids, k), sinks);
    }
  });

  test("a sink nothing feeds is still last; feeds outside ids are ignored", () => {
    const ids = ["a", "b", "c", OUTPUTS_ID];
    const feeds = new Map([["b", ["a", "ghost"]], ["c", ["b"]], [OUTPUTS_ID, []]]);
    checkLayout("loose sink", ids, feeds, sizesFor(ids, 7), [OUTPUTS_ID]);
  });

  test("unlinked nodes stack in one column without overlapping", () => {
    const ids = ["a", "b", "c", "d"];
    const sizes = sizesFor(ids, 9);
    const pos = checkLayout("unlinked", ids, new Map(), sizes, []);
    assert.equal(new Set([...pos.values()].map((p) => p.x)).size, 1);
  });

  test("a cycle does not hang and every node is placed without overlaps", async () => {
    // run in a worker so that a hang fails this test instead of stalling the runner
    const code = `
      const { parentPort } = require("node:worker_threads");
      import(${JSON.stringify(LAYOUT_URL)}).then(({ layeredLayout }) => {
        const feeds = new Map([["a", ["c"]], ["b", ["a"]], ["c", ["b", "c"]], ["d", ["c"]],
                               ["@outputs", ["d", "a"]]]);
        const ids = ["a", "b", "c", "d", "@outputs"];
        const pos = layeredLayout(ids, feeds, () => [120, 60], ["@outputs"]);
        parentPort.postMessage([...pos]);
      });`;
    const worker = new Worker(code, { eval: true });
    let timer;
    const result = await Promise.race([
      new Promise((resolve, reject) => {
        worker.once("message", resolve);
        worker.once("error", reject);
      }),
      new Promise((resolve) => { timer = setTimeout(() => resolve("timeout"), 10000); }),
    ]);
    clearTimeout(timer);
    await worker.terminate();
    assert.notEqual(result, "timeout", "layeredLayout did not return on a cyclic graph");
    const pos = new Map(result);
    const ids = ["a", "b", "c", "d", OUTPUTS_ID];
    for (const id of ids) assert.ok(pos.has(id), id);
    for (let i = 0; i < ids.length; i++) {
      for (let j = i + 1; j < ids.length; j++) {
        assert.ok(!overlap(pos.get(ids[i]), [120, 60], pos.get(ids[j]), [120, 60]),
                  `${ids[i]} overlaps ${ids[j]}`);
      }
    }
    for (const id of ids.slice(0, -1)) assert.ok(pos.get(OUTPUTS_ID).x > pos.get(id).x, id);
  });
});
