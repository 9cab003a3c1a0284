// The page's files: the workspace's graph files (open, save, save as, rename, delete, with
// thumbnails), the conflict dialog, uploads into the workspace's assets/, and the draft of
// unsaved edits (drafts.js). web/workspace.js talks to the service.
//
// The open file is {path, etag}: the version the edits are based on. Saving sends it; a
// save over a newer version (another tab or user saved since) opens the conflict dialog:
// reload theirs, save mine under another name, or overwrite theirs knowingly. Nothing is
// ever saved without the user asking, so a file that no longer validates opens as it is.

import { el } from "./dom.js";
import { messageOf } from "./meshes.js";
import { dropDraft, keepDraft, readDrafts, writeDraft } from "./drafts.js";
import { Conflict, Workspace, enc, graphFileName } from "./workspace.js";

const $ = (sel) => document.querySelector(sel);
const THUMB = 64;

/** The #ask dialog: `text`, and a name field holding the initial name when one is given
 * (a string); resolves to the name (or true) on ok, null on cancel. */
export function ask(text, value = null, ok = "ok") {
  const dlg = $("#ask");
  const input = $("#ask-input");
  $("#ask-text").textContent = text;
  $("#ask-ok").textContent = ok;
  input.hidden = value === null;
  input.value = value ?? "";
  return new Promise((resolve) => {
    dlg.onclose = () => {
      const yes = dlg.returnValue === "ok";
      resolve(!yes ? null : value === null ? true : input.value.trim() || null);
    };
    dlg.returnValue = "";
    dlg.showModal();
    if (value !== null) input.select();
  });
}

export class Files {
  /** `doc`: {text() (what a save writes), graph(), name(), open(text, name) (a load)};
   * `notify(text, kind)`. */
  constructor({ doc, notify, ws = new Workspace() }) {
    this.doc = doc;
    this.notify = notify;
    this.ws = ws;
    this.file = null; // {path, etag} of the open workspace file
    this.dirty = false;
    this.edits = 0; // edits so far: a save clears `dirty` only if none came during it
    this.enabled = false;
  }

  async start() {
    this.enabled = await this.ws.available();
    for (const id of ["#files-open", "#save", "#save-as"]) $(id).hidden = !this.enabled;
    $("#files-close").addEventListener("click", () => $("#files").close());
    $("#asset-file").addEventListener("change", (e) => this.uploadFromInput(e.target));
    this.show();
    return this.enabled;
  }

  // -- state -------------------------------------------------------------------------
  /** An edit of the document (not a load): unsaved, and kept as the draft. */
  edited(graph) {
    this.dirty = true;
    this.edits += 1;
    keepDraft(this.doc.name(), graph, this.file);
    this.show();
  }

  /** A new document that is no workspace file (an example, an upload, new). */
  detached() {
    this.file = null;
    this.dirty = false;
    this.show();
  }

  show(text = null, error = false) {
    const s = $("#file-state");
    const where = this.file ? this.file.path : this.enabled ? "not saved in the workspace" : "";
    s.textContent = text ?? (where + (this.file && this.dirty ? " •" : ""));
    s.classList.toggle("error", error);
    s.title = this.dirty ? "unsaved edits (kept in this browser until saved)" : "";
    document.title = `${this.file ? this.file.path.replace(/\.json$/, "") : this.doc.name()}` +
      `${this.dirty ? " •" : ""} — texgraph`;
  }

  // -- open / save -------------------------------------------------------------------
  async open(path) {
    if (this.dirty && !(await ask(`Open ${path}? The unsaved edits of ${this.label()} stay ` +
                                  "only as this browser's draft.", null, "open"))) return false;
    let got;
    try {
      got = await this.ws.open(path);
    } catch (err) {
      this.show(`could not open ${path}: ${messageOf(err)}`, true);
      return false;
    }
    this.file = { path, etag: got.etag };
    this.dirty = false;
    this.doc.open(got.text, path.replace(/\.json$/, "").split("/").pop());
    $("#example").value = ""; // no example is open now
    history.replaceState(null, "", `#file=${encodeURIComponent(path)}`); // a reload reopens it
    this.show();
    return true;
  }

  label() {
    return this.file ? this.file.path : `"${this.doc.name()}"`;
  }

  async save() {
    if (!this.file) return this.saveAs();
    return this.write(this.file.path, this.file.etag);
  }

  async saveAs(suggested = null) {
    const name = await ask("Save as (a name in the workspace, folders with /):",
                           suggested || (this.file ? this.file.path : graphFileName(this.doc.name())),
                           "save");
    if (!name) return false;
    return this.write(graphFileName(name), null);
  }

  /** PUT the document as `path` over version `etag` (null: a new file). */
  async write(path, etag) {
    const text = this.doc.text();
    const edits = this.edits;
    this.show(`saving ${path}…`);
    try {
      const tag = await this.ws.save(path, text, etag);
      const before = this.file;
      this.file = { path, etag: tag };
      $("#example").value = "";
      history.replaceState(null, "", `#file=${encodeURIComponent(path)}`);
      if (this.edits === edits) {
        this.dirty = false;
        dropDraft(before); // saved: nothing unsaved is left (under the old name either)
        dropDraft(this.file);
      } else {
        if (!before || before.path !== path) dropDraft(before);
        keepDraft(this.doc.name(), this.doc.graph(), this.file);
      }
      this.show();
      this.notify(`saved ${path}`);
      return true;
    } catch (err) {
      if (err instanceof Conflict) return this.conflict(path, etag, err);
      const why = err instanceof TypeError ? "the service did not answer" : messageOf(err);
      this.show(`${path} not saved: ${why} (the edits are kept in this browser)`, true);
      this.notify(`${path} not saved: ${why}`, "refused");
      return false;
    }
  }

  /** A save refused: the file changed (or appeared, or went) since `etag`. */
  async conflict(path, etag, err) {
    const dlg = $("#conflict");
    $("#conflict-text").textContent = !etag
      ? `${path} already exists in the workspace.`
      : err.current ? `${path} was saved by someone else since you opened it.`
        : `${path} was deleted or renamed since you opened it.`;
    $("#conflict-reload").hidden = !err.current;
    $("#conflict-overwrite").textContent = err.current ? "overwrite theirs" : "save it again";
    dlg.returnValue = "";
    const choice = await new Promise((resolve) => {
      dlg.onclose = () => resolve(dlg.returnValue);
      dlg.showModal();
    });
    if (choice === "overwrite") return this.write(path, err.current);
    if (choice === "save-as") return this.saveAs(path.replace(/\.json$/, "-mine.json"));
    if (choice === "reload") {
      this.dirty = false; // asked for: theirs replaces mine
      return this.open(path);
    }
    this.show(`${path} not saved (conflict)`, true);
    return false;
  }

  // -- the files dialog --------------------------------------------------------------
  async browse() {
    $("#files").showModal();
    await this.refresh();
  }

  async refresh() {
    const list = $("#files-list");
    try {
      const [files, assets] = await Promise.all([this.ws.list(), this.ws.listAssets()]);
      $("#files-root").textContent = files.root;
      list.replaceChildren(...files.files.map((f) => this.row(f)));
      if (!files.files.length) list.append(el("tr", {}, el("td", { colspan: 4, class: "muted",
        text: "no graph files yet: save one" })));
      $("#assets-list").replaceChildren(...assets.files.map((a) => this.assetRow(a)));
    } catch (err) {
      list.replaceChildren(el("tr", {}, el("td", { text: `workspace unavailable: ${messageOf(err)}` })));
    }
  }

  row(f) {
    const thumb = el("img", { src: `/api/thumbnails/${enc(f.path)}?size=${THUMB}`, alt: "",
                              width: THUMB, height: THUMB, loading: "lazy" });
    thumb.addEventListener("error", () => thumb.replaceWith(el("span", {
      class: "badge invalid", text: "invalid", title: "not a valid graph: open it to see why" })));
    const when = new Date(f.modified * 1000).toLocaleString();
    const act = (text, fn) => el("button", { type: "button", class: "small", text, onclick: fn });
    return el("tr", { "data-path": f.path },
      el("td", {}, thumb),
      el("td", {}, el("button", { type: "button", class: "link", text: f.path,
                                  onclick: async () => { if (await this.open(f.path)) $("#files").close(); } })),
      el("td", { class: "muted", text: `${(f.size / 1024).toFixed(1)} KB, ${when}` }),
      el("td", {}, act("rename", () => this.rename(f)), act("delete", () => this.remove(f))));
  }

  async rename(f) {
    const to = await ask(`Rename ${f.path} to:`, f.path, "rename");
    if (!to) return;
    const target = graphFileName(to);
    try {
      const etag = await this.ws.rename(f.path, target, f.etag);
      if (this.file && this.file.path === f.path) {
        const before = this.file;
        this.file = { path: target, etag };
        if (this.dirty) { // the draft follows the file's new name
          dropDraft(before);
          writeDraft(this.doc.name(), this.doc.graph(), this.file);
        }
      }
      this.show();
    } catch (err) {
      this.notify(`${f.path} not renamed: ${messageOf(err)}`, "refused");
    }
    await this.refresh();
  }

  async remove(f) {
    if (!(await ask(`Delete ${f.path} from the workspace?`, null, "delete"))) return;
    try {
      await this.ws.remove(f.path, f.etag);
      if (this.file && this.file.path === f.path) {
        dropDraft(this.file);
        this.file = null; // the document stays open, now saved nowhere
        this.dirty = true;
        writeDraft(this.doc.name(), this.doc.graph(), null);
      }
      this.show();
    } catch (err) {
      this.notify(`${f.path} not deleted: ${messageOf(err)}`, "refused");
    }
    await this.refresh();
  }

  // -- assets ------------------------------------------------------------------------
  assetRow(a) {
    return el("li", { "data-name": a.name },
      el("code", { text: a.name }),
      el("span", { class: "muted", text: ` ${a.kind}, ${(a.size / 1024).toFixed(1)} KB ` }),
      el("button", { type: "button", class: "small", text: "delete", onclick: async () => {
        if (!(await ask(`Delete ${a.name}? Graphs that name it will not find it.`, null, "delete"))) return;
        try {
          await this.ws.removeAsset(a.path, a.etag);
        } catch (err) {
          this.notify(`${a.name} not deleted: ${messageOf(err)}`, "refused");
        }
        await this.refresh();
      } }));
  }

  /** Upload a texture or mesh file into assets/; the service's AssetSaved answer. */
  async uploadAsset(file) {
    return this.ws.uploadAsset(new Blob([await file.arrayBuffer()]), file.name);
  }

  async uploadFromInput(input) {
    const f = input.files[0];
    input.value = "";
    if (!f) return;
    const status = $("#asset-status");
    status.textContent = `uploading ${f.name}…`;
    try {
      const saved = await this.uploadAsset(f);
      status.textContent = `${saved.name} stored: graphs and scenes name it "${saved.name}"`;
    } catch (err) {
      status.textContent = `${f.name} refused: ${messageOf(err)}`;
    }
    await this.refresh();
  }

  // -- drafts ------------------------------------------------------------------------
  /** The drafts kept from earlier tabs, newest first: each restore opens one (attached to
   * the file and version it was based on), each discard drops one. */
  offerDrafts(restore) {
    const box = $("#draft");
    const drafts = readDrafts();
    const rows = drafts.map((draft, i) => {
      const when = new Date(draft.at || 0).toLocaleString();
      const of = draft.file ? draft.file.path : `"${draft.name || "graph"}"`;
      const id = (part) => (i === 0 ? { id: `draft-${part}` } : {});
      const row = el("div", { class: "draft-row", "data-key": draft.key });
      const done = () => {
        row.remove();
        box.hidden = !box.children.length;
      };
      row.append(
        el("span", { ...id("text"), text: `Unsaved edits of ${of} from ${when}.` }),
        el("button", { ...id("restore"), type: "button", class: "small", text: "restore",
                       onclick: () => {
                         done();
                         this.restoreDraft(draft, restore);
                       } }),
        el("button", { ...id("discard"), type: "button", class: "small", text: "discard",
                       onclick: () => {
                         done();
                         dropDraft(draft.file);
                       } }));
      return row;
    });
    box.replaceChildren(...rows);
    box.hidden = !rows.length;
  }

  restoreDraft(draft, restore) {
    restore(draft.graph, draft.name);
    this.file = draft.file && typeof draft.file.path === "string" ? draft.file : null;
    this.dirty = true; // still unsaved: kept until saved, downloaded or discarded
    writeDraft(draft.name, draft.graph, this.file);
    this.show();
  }
}
