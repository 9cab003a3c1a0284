// Unsaved edits survive a closed tab, a reload and a killed server: every edit of the
// document (not a load) is kept in the browser's localStorage, a quarter of a second after
// the last one, as {name, graph, file, at} (file: the workspace file {path, etag} the edits
// are based on, or null); at start-up the page offers to restore it. The draft is dropped
// when the user discards it, saves it to the workspace or downloads it. A
// browser without storage (disabled, full, private mode limits) simply keeps no draft.

const KEY = "texgraph:draft";
const DELAY_MS = 250;
let timer = null;

/** Keep `graph` (named `name`, edited from workspace file `file`) as the draft, debounced. */
export function keepDraft(name, graph, file = null) {
  clearTimeout(timer);
  timer = setTimeout(() => writeDraft(name, graph, file), DELAY_MS);
}

/** Write the draft now (also what `keepDraft` does when its delay has passed). */
export function writeDraft(name, graph, file = null) {
  clearTimeout(timer);
  try {
    localStorage.setItem(KEY, JSON.stringify({ name, graph, file, at: Date.now() }));
  } catch {
    // no storage here: nothing is kept, and nothing else changes
  }
}

/** The kept draft {name, graph, at}, or null (none, or unreadable). */
export function readDraft() {
  try {
    const d = JSON.parse(localStorage.getItem(KEY));
    return d && typeof d === "object" && d.graph && typeof d.graph === "object" ? d : null;
  } catch {
    return null;
  }
}

export function dropDraft() {
  clearTimeout(timer);
  try {
    localStorage.removeItem(KEY);
  } catch {
    // no storage: there is no draft to drop
  }
}
