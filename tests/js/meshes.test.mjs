// web/meshes.js: the geometry a select value means, uploads kept for re-uploading, and a
// render refused as "unknown mesh" retried once after uploading the kept bytes again.

import assert from "node:assert/strict";
import { createHash } from "node:crypto";
import { describe, test } from "node:test";

import { ApiError } from "../../web/api.js";
import { Meshes, geometryOf, isUnknownMesh, sendMesh } from "../../web/meshes.js";

const unknown = () => new ApiError(422, {
  error: "unknown mesh", problems: [{ field: "scene.geometry.source", message: "gone" }] });

/** A fake POST /api/meshes answering the sha256 of the bytes, as the service does. */
function fakeService() {
  const calls = [];
  const send = async (blob, name) => {
    const bytes = Buffer.from(await blob.arrayBuffer());
    calls.push(name);
    return { id: `sha256:${createHash("sha256").update(bytes).digest("hex")}`, name };
  };
  return { calls, send };
}

const body = (source) => ({ graph: {}, scene: { geometry: { type: "mesh", source } } });

describe("geometryOf", () => {
  test("shape names stay names; ids and bundled names become mesh geometry", () => {
    for (const shape of ["sphere", "plane", "cube", "torus"]) assert.equal(geometryOf(shape), shape);
    assert.deepEqual(geometryOf("bundled:shader_ball"), { type: "mesh", source: "bundled:shader_ball" });
    const id = `sha256:${"a".repeat(64)}`;
    assert.deepEqual(geometryOf(id), { type: "mesh", source: id });
  });
});

describe("Meshes", () => {
  test("a render refused as unknown re-uploads the kept bytes once, then retries", async () => {
    const svc = fakeService();
    const m = new Meshes(svc.send);
    const info = await m.upload(new Blob(["v 0 0 0\n"]), "a.obj");
    let renders = 0;
    const request = async (b) => {
      renders += 1;
      if (renders === 1) throw unknown();
      return { image: "ok", source: b.scene.geometry.source };
    };
    const out = await m.retrying(request, body(info.id));
    assert.equal(out.source, info.id);
    assert.equal(renders, 2);
    assert.deepEqual(svc.calls, ["a.obj", "a.obj"]);
    assert.equal(m.sent, 2);
  });

  test("a second refusal is not retried again", async () => {
    const svc = fakeService();
    const m = new Meshes(svc.send);
    const info = await m.upload(new Blob(["v 1 0 0\n"]), "b.obj");
    let renders = 0;
    const request = async () => { renders += 1; throw unknown(); };
    await assert.rejects(m.retrying(request, body(info.id)), (e) => isUnknownMesh(e));
    assert.equal(renders, 2);
    assert.equal(svc.calls.length, 2);
  });

  test("other refusals, and ids this page did not upload, are not retried", async () => {
    const svc = fakeService();
    const m = new Meshes(svc.send);
    const info = await m.upload(new Blob(["v 2 0 0\n"]), "c.obj");
    const refused = new ApiError(422, { error: "invalid scene", problems: [] });
    await assert.rejects(m.retrying(async () => { throw refused; }, body(info.id)), refused);
    const other = `sha256:${"b".repeat(64)}`;
    await assert.rejects(m.retrying(async () => { throw unknown(); }, body(other)), isUnknownMesh);
    await assert.rejects(m.retrying(async () => { throw unknown(); }, { scene: { geometry: "sphere" } }),
      isUnknownMesh);
    assert.equal(svc.calls.length, 1);
  });
});

describe("sendMesh", () => {
  test("POSTs the bytes with the file name; a refusal is an ApiError with the problems", async () => {
    const seen = [];
    const fetcher = async (url, init) => {
      seen.push([url, init.method, init.body]);
      return { ok: false, status: 413, json: async () => ({ error: "mesh too large",
        problems: [{ field: "body", message: "too big" }] }) };
    };
    const blob = new Blob(["x"]);
    await assert.rejects(sendMesh(blob, "my mesh.obj", fetcher), (e) =>
      e instanceof ApiError && e.status === 413 && e.problems[0].field === "body");
    assert.deepEqual(seen, [["/api/meshes?filename=my%20mesh.obj", "POST", blob]]);
  });
});
