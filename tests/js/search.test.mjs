// web/search.js searchSpecs over the real registry (/api/nodes).

import assert from "node:assert/strict";
import { describe, test } from "node:test";

import { searchSpecs } from "../../web/search.js";
import { registryData } from "./helpers.mjs";

const SPECS = registryData().nodes;
const types = (query) => searchSpecs(SPECS, query).map((s) => s.type);
const words = (text) => text.toLowerCase().match(/[a-z]{4,}/gu) || [];
const text = (s) => `${s.type} ${s.category} ${s.doc}`.toLowerCase();

describe("searchSpecs", () => {
  test("the registry is the real one", () => {
    assert.ok(SPECS.length >= 20, `${SPECS.length} node types`);
    for (const t of ["fbm", "perlin", "layers", "color_ramp", "math"]) {
      assert.ok(SPECS.some((s) => s.type === t), t);
    }
  });

  test('"fbm" ranks the fbm type first', () => {
    assert.equal(types("fbm")[0], "fbm");
    assert.equal(types("FBM")[0], "fbm");
    assert.equal(types("  fbm ")[0], "fbm");
    assert.equal(types("fb")[0], "fbm");
  });

  test("a type name ranks its own type first", () => {
    for (const s of SPECS) {
      const found = types(s.type);
      // another type may share the prefix (e.g. "mix" / "mixer"): then the shortest wins
      const rivals = SPECS.filter((o) => o.type.startsWith(s.type)).map((o) => o.type).sort();
      assert.equal(found[0], rivals[0], `${s.type}: ${found.slice(0, 3)}`);
      assert.ok(found.includes(s.type));
    }
  });

  test("a category word finds every node of that category, before doc-only matches", () => {
    const categories = [...new Set(SPECS.map((s) => s.category))];
    assert.ok(categories.includes("noise") && categories.includes("pattern"));
    for (const cat of categories) {
      const found = searchSpecs(SPECS, cat);
      const members = SPECS.filter((s) => s.category === cat).map((s) => s.type).sort();
      const foundTypes = found.map((s) => s.type);
      for (const m of members) assert.ok(foundTypes.includes(m), `${cat}: ${m} not found`);
      // docs order: type prefix, type substring, category, then doc
      const rank = (s) => (s.type.includes(cat) ? 0 : s.category.includes(cat) ? 1 : 2);
      const ranks = found.map(rank);
      assert.deepEqual(ranks, [...ranks].sort((a, b) => a - b), `${cat}: ${foundTypes}`);
    }
    const noise = types("noise");
    for (const t of ["cells", "fbm", "perlin", "ridged", "turbulence"]) assert.ok(noise.includes(t), t);
  });

  test("a word only in a doc finds that node", () => {
    assert.ok(types("worley").includes("cells"));
    assert.ok(types("Musgrave").includes("ridged"));
    // for each node, a doc word no other node's type / category / doc contains: only that one
    let checked = 0;
    for (const s of SPECS) {
      const own = words(s.doc).find((w) => !SPECS.some((o) => o !== s && text(o).includes(w)) &&
                                           !s.type.includes(w) && !s.category.includes(w));
      if (!own) continue;
      assert.deepEqual(types(own), [s.type], `${s.type}: "${own}"`);
      checked++;
    }
    assert.ok(checked >= SPECS.length / 2, `only ${checked} nodes have a word of their own`);
  });

  test("several words must all match (AND), in any order", () => {
    const pairs = [["noise", "octaves"], ["color", "float"], ["pattern", "space"],
                   ["vector", "fbm"], ["perlin", "turbulence"], ["noise", "worley"]];
    for (const [a, b] of pairs) {
      const both = types(`${a} ${b}`).sort();
      const expected = SPECS.filter((s) => text(s).includes(a) && text(s).includes(b))
        .map((s) => s.type).sort();
      assert.deepEqual(both, expected, `${a} ${b}`);
      assert.deepEqual(types(`${b} ${a}`).sort(), expected, `${b} ${a}`);
      const ta = new Set(types(a));
      assert.deepEqual(types(b).filter((t) => ta.has(t)).sort(), expected, `${a} & ${b}`);
    }
    assert.deepEqual(types("worley"), ["cells"]);
    assert.deepEqual(types("worley perlin").filter((t) => t !== "cells"), []);
    assert.deepEqual(types("fbm zzzzqx"), []);
  });

  test("an empty query returns every node type", () => {
    for (const q of ["", " ", "\t  "]) {
      const found = types(q);
      assert.equal(found.length, SPECS.length, JSON.stringify(q));
      assert.deepEqual([...found].sort(), SPECS.map((s) => s.type).sort());
    }
  });

  test("no match gives an empty list; the registry list is not changed", () => {
    const before = SPECS.map((s) => s.type);
    assert.deepEqual(types("zzzzqx"), []);
    assert.deepEqual(SPECS.map((s) => s.type), before);
  });
});
