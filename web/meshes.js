// The preview's geometry choice: the built-in shapes, the bundled meshes (GET /api/meshes)
// and uploaded ones. A file is POSTed once to /api/meshes; the id it answers
// ("sha256:<hex>") is the scene's geometry source. The page keeps the bytes, so a render
// refused because the service no longer knows the id (it restarted) re-uploads them once and
// retries. A scene setting: the graph document and its undo history are not touched.

import { ApiError, getJSON } from "./api.js";

export const UPLOAD = "upload"; // the select's "Upload mesh…" entry

/** The scene geometry for a select value: a shape name, or a mesh id / bundled name. */
export function geometryOf(value) {
  return String(value).includes(":") ? { type: "mesh", source: value } : value;
}

/** A refusal saying the mesh id is not stored on the service (any more). */
export function isUnknownMesh(err) {
  return err instanceof ApiError && err.status === 422 && err.message === "unknown mesh";
}

/** POST the bytes to /api/meshes; the service's MeshInfo, or an ApiError. */
export async function sendMesh(blob, name, fetcher = fetch) {
  const r = await fetcher(`/api/meshes?filename=${encodeURIComponent(name)}`, {
    method: "POST", headers: { "content-type": "application/octet-stream" }, body: blob,
  });
  const body = await r.json().catch(() => null);
  if (!r.ok) throw new ApiError(r.status, body);
  return body;
}

export class Meshes {
  constructor(send = sendMesh) {
    this.send = send;
    this.kept = new Map(); // id -> {blob, name, info}: what this page uploaded
    this.sent = 0; // POSTs made (uploads and re-uploads)
  }

  /** Upload `blob` (a file named `name`) and keep it for re-uploads. */
  async upload(blob, name) {
    this.sent += 1;
    const info = await this.send(blob, name);
    this.kept.set(info.id, { blob, name, info });
    return info;
  }

  /** `request(body)`; if it is refused as an unknown mesh that this page uploaded, upload
   * the kept bytes again (once) and retry. */
  async retrying(request, body) {
    try {
      return await request(body);
    } catch (err) {
      const g = body && body.scene && body.scene.geometry;
      const kept = g && typeof g === "object" ? this.kept.get(g.source) : null;
      if (!kept || !isUnknownMesh(err)) throw err;
      this.sent += 1;
      const info = await this.send(kept.blob, kept.name);
      if (info.id !== g.source) throw err;
      return request(body);
    }
  }
}

export const meshes = new Meshes();

export function messageOf(err) {
  if (err instanceof ApiError && err.problems.length) {
    return err.problems.map((p) => p.message || p.text).join("; ");
  }
  return err.message;
}

function option(info, label) {
  const o = document.createElement("option");
  o.value = info.id;
  o.textContent = label;
  o.title = `${info.name}: ${info.triangles.toLocaleString()} triangles` +
    (info.has_uv ? "" : ", no uv");
  return o;
}

function addUploaded(group, info) {
  if (![...group.children].some((o) => o.value === info.id)) {
    group.append(option(info, `${info.name} (${info.triangles.toLocaleString()} tris)`));
  }
  group.hidden = false;
}

/** Fill the select's mesh groups and handle its choice: `choose(value)` sets the scene's
 * geometry; refusals go to `status` and `notify(text, "refused")`. */
export function wireMeshes({ select, file, status, choose, notify = () => {}, store = meshes }) {
  const bundled = select.querySelector("#geometry-bundled");
  const uploaded = select.querySelector("#geometry-uploaded");
  let previous = select.value;
  select.addEventListener("change", () => {
    if (select.value !== UPLOAD) {
      previous = select.value;
      choose(previous);
      return;
    }
    select.value = previous; // until a file is chosen and stored
    file.click();
  });
  file.addEventListener("change", async () => {
    const f = file.files[0];
    if (!f) return;
    status.textContent = `uploading ${f.name}…`;
    try {
      const blob = new Blob([await f.arrayBuffer()]);
      file.value = "";
      const info = await store.upload(blob, f.name);
      addUploaded(uploaded, info);
      select.value = previous = info.id;
      status.textContent = `${info.name}: ${info.triangles.toLocaleString()} triangles` +
        (info.warnings.length ? ` (${info.warnings.join("; ")})` : "");
      choose(info.id);
    } catch (err) {
      file.value = "";
      const text = `${f.name} refused: ${messageOf(err)}`;
      status.textContent = text;
      notify(text, "refused");
    }
  });
  getJSON("/api/meshes").then((list) => {
    for (const info of list.bundled) {
      bundled.append(option(info, info.name.replace(/\.\w+$/, "").replace(/_/g, " ")));
    }
    bundled.hidden = !list.bundled.length;
    for (const info of list.uploaded) addUploaded(uploaded, info);
  }).catch((err) => { status.textContent = `meshes unavailable: ${messageOf(err)}`; });
}
