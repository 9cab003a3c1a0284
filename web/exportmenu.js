// The Export menu: POST /api/export with the current graph, then the browser downloads the
// answer (a .glb, or a zip of glTF / MaterialX / texture-set files; docs/export.md). While
// it runs the menu shows the elapsed time; a refusal shows the service's message.

const $ = (sel) => document.querySelector(sel);

/** Wire the menu; `graph()` gives the current graph, `time()` the page's time. */
export function wireExport(graph, time) {
  const status = $("#export-status");
  $("#export-run").addEventListener("click", async () => {
    const body = {
      graph: graph(), time: time(), format: $("#export-format").value,
      size: parseInt($("#export-size").value, 10), geometry: $("#export-geometry").value,
      normal: $("#export-normal").value, flavour: $("#export-flavour").value,
    };
    const button = $("#export-run");
    button.disabled = true;
    const t0 = performance.now();
    const tick = setInterval(() => {
      status.textContent = `exporting ${body.format} at ${body.size}²… ${((performance.now() - t0) / 1000).toFixed(1)} s`;
    }, 100);
    try {
      const r = await fetch("/api/export", { method: "POST", headers: { "content-type": "application/json" },
                                             body: JSON.stringify(body) });
      if (!r.ok) {
        const err = await r.json().catch(() => null);
        const text = err && err.problems && err.problems.length
          ? err.problems.map((p) => p.text || p.message).join("; ") : (err && err.error) || `HTTP ${r.status}`;
        throw new Error(text);
      }
      const blob = await r.blob();
      const name = /filename="([^"]+)"/u.exec(r.headers.get("content-disposition") || "");
      const a = document.createElement("a");
      a.href = URL.createObjectURL(blob);
      a.download = name ? name[1] : `material.${body.format === "glb" ? "glb" : "zip"}`;
      a.click();
      setTimeout(() => URL.revokeObjectURL(a.href), 1000);
      const report = JSON.parse(r.headers.get("x-texgraph-export") || "{}");
      status.textContent = `exported ${a.download} (${(blob.size / 1024).toFixed(0)} KB) in ` +
        `${((performance.now() - t0) / 1000).toFixed(1)} s` + (report.tileable ? ", tileable" : "");
      status.dataset.kind = "ok";
    } catch (err) {
      status.textContent = `export failed: ${err.message}`;
      status.dataset.kind = "error";
    } finally {
      clearInterval(tick);
      button.disabled = false;
    }
  });
  const format = $("#export-format");
  const sync = () => {
    $("#export-geometry").parentElement.hidden = !["glb", "gltf"].includes(format.value);
    $("#export-normal").parentElement.hidden = format.value !== "textures";
    $("#export-flavour").parentElement.hidden = format.value !== "mtlx";
  };
  format.addEventListener("change", sync);
  sync();
}
