// web/preview.js: the progressive preview's factor choice, its coarse requests (the coarse
// grid itself when the factor divides the size) and pass order (coarse while a drag is held,
// then full unless a newer edit waits), driven with a fake service whose answers the test
// releases one at a time.

import assert from "node:assert/strict";
import { describe, test } from "node:test";

import {
  PassLog, PreviewPump, coarseBody, coarseFactor, gridFactor, passLabel, progressive,
} from "../../web/preview.js";

describe("coarseFactor", () => {
  test("clamp(ceil(sqrt(t / 40 ms)), 1, 8), worked by hand", () => {
    const cases = [[0, 1], [10, 1], [40, 1], [40.01, 2], [160, 2], [161, 3], [360, 3],
                   [640, 4], [641, 5], [2560, 8], [2561, 8], [1e6, 8]];
    for (const [ms, f] of cases) assert.equal(coarseFactor(ms), f, `${ms} ms`);
  });
  test("an unknown or bad time means no coarse pass", () => {
    for (const ms of [null, undefined, NaN, -5, Infinity]) assert.equal(coarseFactor(ms), 1);
  });
  test("another target", () => assert.equal(coarseFactor(100, 25), 2));
});

describe("gridFactor and coarseBody", () => {
  test("the smallest factor of f..8 dividing both sides, worked by hand", () => {
    const cases = [[2, 512, 512, 2], [3, 512, 512, 4], [5, 512, 512, 8], [8, 512, 512, 8],
                   [3, 384, 384, 3], [5, 384, 384, 6], [7, 384, 384, 8], [5, 256, 256, 8],
                   [3, 250, 170, 5], [2, 250, 170, 2], [3, 22, 22, null], [6, 250, 170, null],
                   [2, 7, 7, 7], [2, 101, 333, null]];
    for (const [f, w, h, d] of cases) assert.equal(gridFactor(f, w, h), d, `${f} ${w}x${h}`);
  });
  test("a grid factor: the grid itself (upsample false); none: factor f, upsampled", () => {
    const body = { graph: {}, scene: null, width: 512, height: 512, time: 0, format: "json" };
    assert.deepEqual(coarseBody(body, 3), { ...body, coarse: 4, upsample: false });
    assert.deepEqual(coarseBody({ ...body, width: 22, height: 22 }, 3),
                     { ...body, width: 22, height: 22, coarse: 3 });
    assert.equal(body.coarse, undefined, "the full request is left as it is");
  });
});

describe("progressive", () => {
  test("factor 1: the full pass only", async () => {
    const sent = [];
    await progressive(1, async (f) => { sent.push(f); return true; }, () => false);
    assert.deepEqual(sent, [1]);
  });
  test("coarse then full when nothing newer waits", async () => {
    const sent = [];
    assert.deepEqual(await progressive(4, async (f) => { sent.push(f); return true; },
                                       () => false), [4, 1]);
    assert.deepEqual(sent, [4, 1]);
  });
  test("a newer edit waiting after the coarse answer skips the full pass", async () => {
    const sent = [];
    await progressive(3, async (f) => { sent.push(f); return true; }, () => true);
    assert.deepEqual(sent, [3]);
  });
  test("a refused coarse pass is not followed by a full one", async () => {
    const sent = [];
    await progressive(2, async (f) => { sent.push(f); return false; }, () => false);
    assert.deepEqual(sent, [2]);
  });
});

describe("PassLog", () => {
  test("picks the factor from the last full pass's server time, scaled by pixels", () => {
    const log = new PassLog();
    assert.equal(log.factor(512 * 512), 1); // nothing measured yet
    log.record({ pass: "full", coarse: 1, render_seconds: 0.64, encode_seconds: 0.5 }, "k",
               256 * 256); // the encoding is the same for every pass: it does not count
    assert.equal(log.factor(256 * 256), 4); // 640 ms
    assert.equal(log.factor(512 * 512), 8); // 2560 ms at 4x the pixels
    log.record({ pass: "coarse", coarse: 4, render_seconds: 0.03 }, "k2", 256 * 256);
    assert.equal(log.factor(256 * 256), 4, "a coarse pass does not change the estimate");
    assert.deepEqual(log.shown, { pass: "coarse", factor: 4, ms: 30 });
    assert.equal(log.showsFull("k2"), false);
    assert.equal(log.showsFull("k"), false, "the full image of k is no longer shown");
    assert.deepEqual(log.list.map((p) => p.pass), ["full", "coarse"]);
    log.record({ pass: "full", coarse: 1, render_seconds: 0.01, encode_seconds: 0.005 }, "k3",
               256 * 256);
    assert.equal(log.factor(256 * 256), 1, "a fast graph: no coarse pass");
    assert.equal(log.showsFull("k3"), true);
    log.targetMs = 2.5; // 10 ms / 2.5 ms: f = 2
    assert.equal(log.factor(256 * 256), 2);
  });
  test("passLabel", () => {
    assert.equal(passLabel({ pass: "coarse", coarse: 4 }), "coarse 1/4");
    assert.equal(passLabel({ pass: "full", coarse: 1 }), "full");
  });
});

/** A fake POST /api/render: each call waits until the test releases it. */
function fakeService(fullSeconds) {
  const calls = [];
  const post = (body) => new Promise((resolve) => {
    calls.push({ body, answer: () => resolve({
      image: "", warnings: [],
      stats: { pass: body.coarse ? "coarse" : "full", coarse: body.coarse || 1,
               render_seconds: body.coarse ? 0.01 : fullSeconds, encode_seconds: 0 } }) });
  });
  return { calls, post };
}

const tick = () => new Promise((r) => setTimeout(r, 0));

function pumpOn(service, state, size = 64) {
  const shown = [];
  const pump = new PreviewPump({
    current: () => ({ graph: { v: state.v }, scene: null, width: size, height: size, time: 0,
                      format: "json" }),
    post: service.post, dragging: () => state.dragging,
    show: (value, ms, pass) => shown.push(`${pass}:${value.stats.coarse}`), fail: () => {} });
  return { pump, shown };
}

async function answerNext(service, expect) {
  for (let i = 0; i < 50 && service.calls.length === 0; i++) await tick();
  const call = service.calls.shift();
  assert.ok(call, `a request was expected (${expect})`);
  const grid = call.body.upsample === false ? "/grid" : "";
  const got = call.body.coarse ? `coarse${call.body.coarse}${grid}:v${call.body.graph.v}`
    : `full:v${call.body.graph.v}`;
  assert.equal(got, expect);
  call.answer();
  await tick();
  await tick();
}

describe("PreviewPump", () => {
  test("a drag on a slow graph: coarse passes, the stale edit's full pass skipped", async () => {
    const svc = fakeService(0.64); // 640 ms: factor 4
    const state = { v: 0, dragging: false };
    const { pump, shown } = pumpOn(svc, state);
    pump.request();
    await answerNext(svc, "full:v0"); // not dragging: full only, and it measures the time
    state.dragging = true;
    state.v = 1;
    pump.request();
    await tick();
    state.v = 2; // a newer edit while the coarse pass of v1 is in flight
    pump.request();
    await answerNext(svc, "coarse4/grid:v1");
    await answerNext(svc, "coarse4/grid:v2"); // v1's full pass was skipped
    assert.equal(pump.previewed, 'coarse:{"v":2}');
    await answerNext(svc, "full:v2"); // nothing newer: the full image follows
    assert.equal(pump.previewed, '{"v":2}');
    state.dragging = false;
    pump.settle(); // the release: v2's full image is already shown, nothing is sent
    for (let i = 0; i < 5; i++) await tick();
    assert.equal(svc.calls.length, 0);
    assert.equal(pump.busy, false);
    assert.deepEqual(shown, ["full:1", "coarse:4", "coarse:4", "full:1"]);
    assert.equal(pump.answers, 4);
  });

  test("a release while a coarse pass is in flight renders the full image", async () => {
    const svc = fakeService(0.2); // 200 ms: factor 3, which divides 48
    const state = { v: 0, dragging: false };
    const { pump, shown } = pumpOn(svc, state, 48);
    pump.request();
    await answerNext(svc, "full:v0");
    state.dragging = true;
    state.v = 5;
    pump.request();
    await tick();
    state.dragging = false;
    pump.settle();
    await answerNext(svc, "coarse3/grid:v5");
    await answerNext(svc, "full:v5");
    await pump.settled();
    assert.equal(svc.calls.length, 0);
    assert.deepEqual(shown, ["full:1", "coarse:3", "full:1"]);
  });

  test("factor 3 at 64 px: the grid factor 4; at 22 px: factor 3, upsampled", async () => {
    for (const [size, expect, label] of [[64, "coarse4/grid:v1", "coarse:4"],
                                         [22, "coarse3:v1", "coarse:3"]]) {
      const svc = fakeService(0.2); // 200 ms: factor 3
      const state = { v: 0, dragging: false };
      const { pump, shown } = pumpOn(svc, state, size);
      pump.request();
      await answerNext(svc, "full:v0");
      state.dragging = true;
      state.v = 1;
      pump.request();
      await answerNext(svc, expect);
      await answerNext(svc, "full:v1");
      await pump.settled();
      assert.deepEqual(shown, ["full:1", label, "full:1"]);
    }
  });

  test("a fast graph never gets a coarse pass", async () => {
    const svc = fakeService(0.02); // 20 ms
    const state = { v: 0, dragging: false };
    const { pump, shown } = pumpOn(svc, state);
    pump.request();
    await answerNext(svc, "full:v0");
    state.dragging = true;
    for (const v of [1, 2, 3]) {
      state.v = v;
      pump.request();
      await answerNext(svc, `full:v${v}`);
    }
    assert.deepEqual(shown, ["full:1", "full:1", "full:1", "full:1"]);
  });
});
