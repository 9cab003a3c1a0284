// window.texgraphEditor: the page's contract for tests and integrators (docs/editor.md).
// Coordinates are page CSS pixels of what is drawn now.

import { engineText } from "./preview.js";
import { sceneJSON } from "./scene.js";

/** `editor` may be null (the canvas library is missing): the graph members still work. */
export function contract({ editor, preview, graph, previewed, previews, passes, load, files }) {
  const ed = editor;
  return {
    graph: () => JSON.parse(JSON.stringify(graph())),
    load,
    nodeIds: () => Object.keys(graph().nodes || {}),
    nodeRect: (id) => (ed ? ed.view.nodeRect(id) : null),
    socketPosition: (id, side, name) => (ed ? ed.view.socketPosition(id, side, name) : null),
    /** Resolves once the canvas has drawn and the preview of the current graph arrived. */
    ready: async () => {
      for (;;) {
        await new Promise((r) => requestAnimationFrame(() => setTimeout(r, 0)));
        if (previewed() === engineText(graph()) && !preview.busy) return true;
        await preview.settled();
      }
    },
    selected: () => (ed ? ed.view.selectedIds() : []),
    problems: () => (ed ? Object.fromEntries(ed.view.problems) : {}),
    thumbnails: () => (ed ? ed.thumbnailsShown() : []),
    previews,
    /** {pass: "coarse" | "full", factor, ms (server render time)} of the preview image shown
     * now (null: none yet). A coarse image's pixels are usually its coarse grid, W / factor x
     * H / factor (the <img> scales it to the frame: preview.js coarseBody). */
    pass: () => (passes.shown ? { ...passes.shown } : null),
    /** Every preview pass received, oldest first (the last 500). */
    passes: () => passes.list.map((p) => ({ ...p })),
    /** The server time a drag's coarse pass aims at, ms (default 40); `ms` sets it. */
    coarseTarget: (ms) => {
      if (ms !== undefined) passes.targetMs = ms;
      return passes.targetMs;
    },
    /** The open workspace file {path, etag, dirty} (path null: none), or null without a
     * workspace. */
    file: () => (files && files.enabled
      ? { path: files.file ? files.file.path : null, etag: files.file ? files.file.etag : null,
          dirty: files.dirty } : null),
    /** Save to the open workspace file (as the save button does); resolves true once saved. */
    save: () => files.save(),
    /** Open a workspace file; resolves true once opened. */
    open: (path) => files.open(path),
    scene: () => sceneJSON(), // the preview's scene (geometry: a shape or {type: "mesh", ...})
    undo: () => ed && ed.undo(),
    redo: () => ed && ed.redo(),
    fit: () => ed && ed.view.fit(),
    drawMs: () => (ed ? ed.view.timedDraw() : null),
    canvas: ed ? ed.view.canvas : null,
  };
}
