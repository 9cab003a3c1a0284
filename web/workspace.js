// The service's workspace (docs/service.md, "Workspace files"): graph files with versions
// (ETags) and the uploaded assets. No DOM here: web/files.js is the page's side, and
// tests/js/workspace.test.mjs runs this module against a fake fetch.
//
// A save names the version the edit was based on (If-Match), or that the file is new
// (If-None-Match: *); a save over a newer version is refused with 409, thrown here as a
// Conflict that carries the current version, so the page can reload, save as, or overwrite
// knowingly (a save with If-Match: that version).

import { ApiError } from "./api.js";

export class Conflict extends ApiError {
  /** A 409: `current` is the file's version now (null: it no longer exists). */
  constructor(status, body, current) {
    super(status, body);
    this.current = current;
  }
}

/** A workspace path as a URL path: each component encoded, the slashes kept. */
export const enc = (path) => path.split("/").map(encodeURIComponent).join("/");

/** "stone.png", 2 -> "stone-2.png"; "a/b.obj", 3 -> "a/b-3.obj". */
export function numbered(name, n) {
  const dot = name.lastIndexOf(".");
  const slash = name.lastIndexOf("/");
  return dot > slash + 1 ? `${name.slice(0, dot)}-${n}${name.slice(dot)}` : `${name}-${n}`;
}

/** "stone" or "stone.json" or "a/stone.JSON" -> a graph file name ending in ".json". */
export function graphFileName(name) {
  const n = String(name).trim().replace(/\\/g, "/");
  return /\.json$/i.test(n) ? n.replace(/\.json$/i, ".json") : `${n}.json`;
}

export class Workspace {
  constructor(fetcher = (...a) => fetch(...a)) {
    this.fetch = fetcher;
  }

  async request(path, init = {}) {
    const r = await this.fetch(path, init);
    if (r.ok) return r;
    const body = await r.json().catch(() => null);
    if (r.status === 409) throw new Conflict(r.status, body, r.headers.get("etag"));
    throw new ApiError(r.status, body);
  }

  async json(path, init) {
    return (await this.request(path, init)).json();
  }

  /** Whether this service has a workspace (GET /api/files answers). */
  async available() {
    try {
      await this.request("/api/files");
      return true;
    } catch {
      return false;
    }
  }

  list() {
    return this.json("/api/files");
  }

  /** {text, etag}: the file's bytes as saved (it may not even be JSON). */
  async open(path) {
    const r = await this.request(`/api/files/${enc(path)}`);
    return { text: await r.text(), etag: r.headers.get("etag") };
  }

  /** Save `text` as `path` over version `etag` (null: a new file); the new version. */
  async save(path, text, etag) {
    const headers = { "content-type": "application/json" };
    if (etag) headers["if-match"] = etag;
    else headers["if-none-match"] = "*";
    const r = await this.request(`/api/files/${enc(path)}`, { method: "PUT", headers, body: text });
    return r.headers.get("etag");
  }

  async rename(path, to, etag) {
    const body = await this.json(`/api/files/${enc(path)}`, {
      method: "PATCH", headers: { "content-type": "application/json", "if-match": etag },
      body: JSON.stringify({ rename_to: to }) });
    return body.etag;
  }

  async remove(path, etag) {
    await this.request(`/api/files/${enc(path)}`, { method: "DELETE", headers: { "if-match": etag } });
  }

  listAssets() {
    return this.json("/api/assets");
  }

  async removeAsset(path, etag) {
    await this.request(`/api/assets/${enc(path)}`, { method: "DELETE", headers: { "if-match": etag } });
  }

  /** Upload `blob` as assets/`name`; a different file of that name already there keeps its
   * name and this one is numbered (name-2, name-3...). The service's AssetSaved answer. */
  async uploadAsset(blob, name, tries = 50) {
    const base = String(name).replace(/\\/g, "/").split("/").pop();
    for (let n = 1; n <= tries; n++) {
      const as = n === 1 ? base : numbered(base, n);
      try {
        return await this.json(`/api/assets/${enc(as)}`, {
          method: "PUT", headers: { "content-type": "application/octet-stream", "if-none-match": "*" },
          body: blob });
      } catch (err) {
        if (!(err instanceof Conflict)) throw err;
      }
    }
    throw new ApiError(409, { error: `${tries} files named like ${base} exist already` });
  }
}
