// Unsaved edits survive a closed tab, a reload and a killed server: every edit of the
// document (not a load) is kept in the browser's localStorage, a quarter of a second after
// the last one, as {name, graph, file, at} (file: the workspace file {path, etag} the edits
// are based on, or null). One draft per document: a workspace file's under
// "texgraph:draft:file:<path>", a document that is no workspace file (an example, an upload,
// a new graph) under "texgraph:draft", so two tabs editing two files keep both. At start-up
// the page offers them, newest first. A draft is dropped when the user discards it, saves it
// to the workspace or downloads it. A browser without storage (disabled, full, private mode
// limits) simply keeps no draft.

const KEY = "texgraph:draft";
const DELAY_MS = 250;
let timer = null;

/** The storage key of the draft of a document edited from workspace file `file`. */
export function draftKey(file) {
  return file && typeof file.path === "string" ? `${KEY}:file:${file.path}` : KEY;
}

/** Keep `graph` (named `name`, edited from workspace file `file`) as the draft, debounced. */
export function keepDraft(name, graph, file = null) {
  clearTimeout(timer);
  timer = setTimeout(() => writeDraft(name, graph, file), DELAY_MS);
}

/** Write the draft now (also what `keepDraft` does when its delay has passed). */
export function writeDraft(name, graph, file = null) {
  clearTimeout(timer);
  try {
    localStorage.setItem(draftKey(file), JSON.stringify({ name, graph, file, at: Date.now() }));
  } catch {
    // no storage here: nothing is kept, and nothing else changes
  }
}

function parse(key) {
  try {
    const d = JSON.parse(localStorage.getItem(key));
    return d && typeof d === "object" && d.graph && typeof d.graph === "object"
      ? { ...d, key } : null;
  } catch {
    return null;
  }
}

/** Every kept draft {key, name, graph, file, at}, newest first (unreadable ones left out). */
export function readDrafts() {
  let keys = [];
  try {
    keys = Object.keys(localStorage).filter((k) => k === KEY || k.startsWith(`${KEY}:file:`));
  } catch {
    return [];
  }
  return keys.map(parse).filter(Boolean).sort((a, b) => (b.at || 0) - (a.at || 0));
}

/** Drop the draft of the document edited from `file` (null: the one that is no file); a
 * pending keepDraft is cancelled. */
export function dropDraft(file = null) {
  clearTimeout(timer);
  try {
    localStorage.removeItem(draftKey(file));
  } catch {
    // no storage: there is no draft to drop
  }
}
