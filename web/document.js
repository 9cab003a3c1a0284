// The JSON panel and the document's text: what a save or download writes, opening a file's
// text (from the workspace or an upload), and edits typed in the panel.
//
// While the panel's text does not parse, it is the document's text: a broken file that was
// opened is saved or downloaded as it is (the service refuses to save text that is not
// JSON), never replaced by something else.

import { debounce } from "./api.js";
import { dropDraft } from "./drafts.js";
import { emptyGraph, formatJSON } from "./graphdoc.js";

const $ = (sel) => document.querySelector(sel);

/** `ctx`: {graph(), name(), files(), open(graph, name, keepText) (a load), apply(graph) (an
 * edit), showGlobal(problems)}. */
export function jsonPanel(ctx) {
  const box = () => $("#json");

  function status(text, error = false) {
    const s = $("#json-status");
    s.textContent = text;
    s.classList.toggle("error", error);
  }

  /** Show the document (unless the user is typing in the panel). */
  function write() {
    if (document.activeElement === box()) return; // never clobber what the user is typing
    box().value = formatJSON(ctx.graph());
    box().classList.remove("invalid");
    status("");
  }

  function text() {
    return box().classList.contains("invalid") ? box().value : formatJSON(ctx.graph()) + "\n";
  }

  /** Open a file's text (a load): a graph that does not validate opens as it is, its errors
   * shown by the preview; text that is not JSON stays in the panel, marked, to be fixed. */
  function open(fileText, name) {
    let graph;
    try {
      graph = JSON.parse(fileText);
    } catch (err) {
      ctx.open(emptyGraph(), name, false);
      box().value = fileText;
      box().classList.add("invalid");
      status(`${name} is not valid JSON (${err.message}): fix it here, then save`, true);
      return;
    }
    ctx.open(graph, name, true);
    box().value = fileText;
    status(`opened ${name}`);
  }

  const onEdit = debounce(() => {
    let graph;
    try {
      graph = JSON.parse(box().value);
    } catch (err) {
      box().classList.add("invalid");
      status(`JSON: ${err.message}`, true);
      return;
    }
    box().classList.remove("invalid");
    status("edited");
    ctx.apply(graph);
  }, 350);

  function download() {
    const a = document.createElement("a");
    a.href = URL.createObjectURL(new Blob([text()], { type: "application/json" }));
    a.download = `${ctx.name() || "graph"}.json`;
    a.click();
    // saved: nothing unsaved is left, unless it was a workspace file (saved there, or not)
    if (!ctx.files() || !ctx.files().file) dropDraft();
    setTimeout(() => URL.revokeObjectURL(a.href), 1000);
  }

  async function upload(e) {
    const file = e.target.files[0];
    if (!file) return;
    const fileText = await file.text();
    e.target.value = "";
    open(fileText, file.name.replace(/\.json$/i, ""));
    if (ctx.files()) ctx.files().detached();
  }

  function wire() {
    box().addEventListener("input", onEdit);
    box().addEventListener("blur", () => { if (!box().classList.contains("invalid")) write(); });
    $("#download").addEventListener("click", download);
    $("#upload").addEventListener("change", upload);
  }

  return { status, write, text, open, wire };
}
