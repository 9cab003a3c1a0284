// web/history.js: undo / redo over snapshots, with coalescing keys.

import assert from "node:assert/strict";
import { describe, test } from "node:test";

import { History } from "../../web/history.js";

// snapshots are graph JSON texts, compared by value
const snap = (n) => JSON.stringify({ texgraph: 1, nodes: { a: { type: "perlin", params: { seed: n } } } });
const S = [0, 1, 2, 3, 4, 5, 6].map(snap);

function started(limit) {
  const h = new History(limit);
  h.reset(S[0]);
  return h;
}

describe("History", () => {
  test("a fresh load has nothing to undo or redo", () => {
    const h = started();
    assert.equal(h.undo(), null);
    assert.equal(h.redo(), null);
    assert.equal(h.current, S[0]);
  });

  test("push / undo / redo return the exact snapshots, in order", () => {
    const h = started();
    assert.equal(h.push(S[1]), true);
    assert.equal(h.push(S[2]), true);
    assert.equal(h.push(S[3]), true);
    assert.equal(h.undo(), S[2]);
    assert.equal(h.undo(), S[1]);
    assert.equal(h.redo(), S[2]);
    assert.equal(h.redo(), S[3]);
    assert.equal(h.redo(), null);
    assert.equal(h.current, S[3]);
    assert.equal(h.undo(), S[2]);
    assert.equal(h.undo(), S[1]);
    assert.equal(h.undo(), S[0]);
    assert.equal(h.undo(), null);
    assert.equal(h.current, S[0]);
    assert.equal(h.redo(), S[1]);
  });

  test("consecutive pushes with one key are one step", () => {
    const h = started();
    h.push(S[1], "slider:a.seed");
    h.push(S[2], "slider:a.seed");
    h.push(S[3], "slider:a.seed");
    assert.equal(h.current, S[3]);
    assert.equal(h.undo(), S[0]);
    assert.equal(h.undo(), null);
    assert.equal(h.redo(), S[3]);
    assert.equal(h.redo(), null);
  });

  test("a step with a key after an unkeyed one keeps the unkeyed one", () => {
    const h = started();
    h.push(S[1]);
    h.push(S[2], "k");
    h.push(S[3], "k");
    assert.equal(h.undo(), S[1]);
    assert.equal(h.undo(), S[0]);
  });

  test("another key, or no key, starts a new step", () => {
    const h = started();
    h.push(S[1], "k1");
    h.push(S[2], "k2");
    h.push(S[3], "k2");
    h.push(S[4]);
    h.push(S[5]);
    assert.equal(h.undo(), S[4]);
    assert.equal(h.undo(), S[3]);
    assert.equal(h.undo(), S[1]);
    assert.equal(h.undo(), S[0]);
    assert.equal(h.undo(), null);
  });

  test("close() ends coalescing: the next push with the same key is a new step", () => {
    const h = started();
    h.push(S[1], "k");
    h.push(S[2], "k");
    h.close();
    h.push(S[3], "k");
    h.push(S[4], "k");
    assert.equal(h.undo(), S[2]);
    assert.equal(h.undo(), S[0]);
  });

  test("a keyed push never amends an unrelated step before it", () => {
    // e.g. a node moved on the canvas, then a slider dragged (editor.js setParam)
    const h = started();
    h.push(S[1]);
    h.push(S[2], "param:a:seed");
    h.push(S[3], "param:a:seed");
    assert.equal(h.undo(), S[1], "undoing the drag also undid the edit before it");
    assert.equal(h.undo(), S[0]);
  });

  test("close() between them: two drags of one slider are two steps", () => {
    const h = started();
    h.push(S[1], "param:a:seed"); // first drag
    h.push(S[2], "param:a:seed");
    h.close(); // pointer up
    h.push(S[3], "param:a:seed"); // second drag
    h.push(S[4], "param:a:seed");
    assert.equal(h.undo(), S[2], "the second drag merged into the first");
    assert.equal(h.undo(), S[0]);
  });

  test("undo ends coalescing: a keyed push after it is a new step", () => {
    const h = started();
    h.push(S[1]);
    h.push(S[2], "k");
    assert.equal(h.undo(), S[1]);
    h.push(S[3], "k");
    assert.equal(h.undo(), S[1]);
    assert.equal(h.undo(), S[0]);
  });

  test("a push after undo clears redo", () => {
    const h = started();
    h.push(S[1]);
    h.push(S[2]);
    h.push(S[3]);
    h.undo();
    h.undo();
    assert.equal(h.push(S[4]), true);
    assert.equal(h.redo(), null);
    assert.equal(h.current, S[4]);
    assert.equal(h.undo(), S[1]);
    assert.equal(h.undo(), S[0]);
    assert.equal(h.redo(), S[1]);
    assert.equal(h.redo(), S[4]);
    assert.equal(h.redo(), null);
  });

  test("pushing the current snapshot again is a no-op", () => {
    const h = started();
    assert.equal(h.push(S[1]), true);
    assert.equal(h.push(S[1]), false);
    assert.equal(h.push(snap(1)), false); // an equal text, another string object
    assert.equal(h.undo(), S[0]);
    assert.equal(h.undo(), null);
    // after an undo, the no-op keeps redo
    assert.equal(h.push(S[0]), false);
    assert.equal(h.redo(), S[1]);
  });

  test("reset forgets past and future", () => {
    const h = started();
    h.push(S[1]);
    h.push(S[2]);
    h.undo();
    h.reset(S[5]);
    assert.equal(h.current, S[5]);
    assert.equal(h.undo(), null);
    assert.equal(h.redo(), null);
  });

  test("the limit drops the oldest steps", () => {
    const h = started(3);
    for (const s of S.slice(1, 6)) h.push(s);
    assert.equal(h.undo(), S[4]);
    assert.equal(h.undo(), S[3]);
    assert.equal(h.undo(), S[2]);
    assert.equal(h.undo(), null);
    assert.equal(h.current, S[2]);
  });
});
