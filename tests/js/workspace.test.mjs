// web/workspace.js: the requests it makes (versions in If-Match / If-None-Match), a 409 as a
// Conflict carrying the current version, names, and asset uploads numbered when a different
// file has the name. Against a fake of the service's file API (docs/service.md); the real one
// is exercised by tests/test_editor_workspace_browser.py.

import assert from "node:assert/strict";
import { createHash } from "node:crypto";
import { describe, test } from "node:test";

import { ApiError } from "../../web/api.js";
import { Conflict, Workspace, graphFileName, numbered } from "../../web/workspace.js";

const tagOf = (bytes) => `"${createHash("sha256").update(bytes).digest("hex").slice(0, 32)}"`;

/** Files by path; PUT honours If-Match / If-None-Match (409 + ETag, 428) as the service does;
 * assets/ PUTs of the same bytes succeed whatever the precondition. */
function fakeService() {
  const files = new Map();
  const calls = [];
  const answer = (status, body, etag) => ({
    ok: status < 300, status, headers: { get: (h) => (h === "etag" ? etag ?? null : null) },
    json: async () => body, text: async () => (typeof body === "string" ? body : JSON.stringify(body)),
  });
  const fetcher = async (url, init = {}) => {
    const method = init.method || "GET";
    const h = init.headers || {};
    calls.push({ method, url, ifMatch: h["if-match"], ifNoneMatch: h["if-none-match"] });
    const path = decodeURIComponent(url.replace(/^\/api\/(files|assets)\/?/, ""));
    const current = files.get(path);
    const currentTag = current === undefined ? null : tagOf(current);
    if (method === "GET") {
      if (!path) return answer(200, { root: "/ws", files: [...files.keys()].map((p) => ({ path: p })) });
      return current === undefined ? answer(404, { error: "no such file" })
        : answer(200, current.toString(), currentTag);
    }
    if (method === "PUT") {
      const bytes = Buffer.from(typeof init.body === "string" ? init.body
        : await init.body.arrayBuffer());
      const same = url.startsWith("/api/assets/") && currentTag === tagOf(bytes);
      if (!same) {
        if (h["if-none-match"] === "*" && current !== undefined) return answer(409, { error: "exists" }, currentTag);
        if (h["if-match"] && h["if-match"] !== currentTag) return answer(409, { error: "conflict" }, currentTag);
        if (!h["if-match"] && !h["if-none-match"] && current !== undefined) return answer(428, { error: "version required" });
      }
      files.set(path, bytes);
      return answer(same ? 200 : 201, { path, name: `assets/${path}`, etag: tagOf(bytes) }, tagOf(bytes));
    }
    return answer(405, { error: "method" });
  };
  return { files, calls, fetcher };
}

describe("names", () => {
  test("numbered keeps the extension and the folder", () => {
    assert.equal(numbered("stone.png", 2), "stone-2.png");
    assert.equal(numbered("a.b/box.obj", 3), "a.b/box-3.obj");
    assert.equal(numbered("README", 2), "README-2");
    assert.equal(numbered(".hidden", 2), ".hidden-2");
  });
  test("graphFileName ends in .json once", () => {
    assert.equal(graphFileName("stone"), "stone.json");
    assert.equal(graphFileName(" walls/brick.JSON "), "walls/brick.json");
    assert.equal(graphFileName("a.json"), "a.json");
    assert.equal(graphFileName("a\\b"), "a/b.json");
  });
});

describe("Workspace", () => {
  test("save sends the base version; a newer version is a Conflict carrying it", async () => {
    const svc = fakeService();
    const ws = new Workspace(svc.fetcher);
    const first = await ws.save("g.json", "{\"a\": 1}\n", null);
    assert.equal(svc.calls.at(-1).ifNoneMatch, "*"); // a new file: only if it is new
    const { text, etag } = await ws.open("g.json");
    assert.equal(text, "{\"a\": 1}\n");
    assert.equal(etag, first);
    const second = await ws.save("g.json", "{\"a\": 2}\n", etag);
    assert.equal(svc.calls.at(-1).ifMatch, first);
    await assert.rejects(ws.save("g.json", "{\"a\": 3}\n", first), (err) => {
      assert.ok(err instanceof Conflict && err instanceof ApiError);
      assert.equal(err.status, 409);
      assert.equal(err.current, second); // what an overwrite must name
      return true;
    });
    assert.equal(svc.files.get("g.json").toString(), "{\"a\": 2}\n"); // nothing lost
    await ws.save("g.json", "{\"a\": 3}\n", second); // the knowing overwrite
    assert.equal(svc.files.get("g.json").toString(), "{\"a\": 3}\n");
    await assert.rejects(ws.save("g.json", "{}", null), Conflict); // save as onto a file
  });

  test("paths are encoded per component", async () => {
    const svc = fakeService();
    await new Workspace(svc.fetcher).save("my walls/a#1.json", "{}", null);
    assert.equal(svc.calls.at(-1).url, "/api/files/my%20walls/a%231.json");
  });

  test("an asset upload keeps a different file's name and numbers its own", async () => {
    const svc = fakeService();
    const ws = new Workspace(svc.fetcher);
    const a = await ws.uploadAsset(new Blob(["red"]), "tex/stone.png");
    assert.equal(a.name, "assets/stone.png"); // the base name: assets/ is flat per upload
    const again = await ws.uploadAsset(new Blob(["red"]), "stone.png");
    assert.equal(again.name, "assets/stone.png"); // the same bytes: the same file
    const b = await ws.uploadAsset(new Blob(["blue"]), "stone.png");
    assert.equal(b.name, "assets/stone-2.png");
    const c = await ws.uploadAsset(new Blob(["green"]), "stone.png");
    assert.equal(c.name, "assets/stone-3.png");
    assert.deepEqual([...svc.files.keys()].sort(), ["stone-2.png", "stone-3.png", "stone.png"]);
    assert.equal(svc.files.get("stone.png").toString(), "red");
  });

  test("available is false when the service has no workspace", async () => {
    const none = async () => ({ ok: false, status: 404, headers: { get: () => null },
                                json: async () => ({ error: "no workspace" }) });
    assert.equal(await new Workspace(none).available(), false);
    assert.equal(await new Workspace(fakeService().fetcher).available(), true);
  });
});
