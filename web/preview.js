// The preview render and the channel thumbnails. A Pump keeps one request in flight and,
// when it returns, sends the newest graph if it changed meanwhile: during a slider drag the
// preview updates as fast as the service renders, and after the drag at most one stale
// render arrives before the final one.

import { ApiError, postJSON } from "./api.js";

export class Pump {
  /** `run()` resolves when one request is done; `request()` asks for a (new) run. */
  constructor(run) {
    this.run = run;
    this.busy = false;
    this.again = false;
    this.idle = [];
  }

  request() {
    if (this.busy) {
      this.again = true;
      return;
    }
    this.busy = true;
    this.again = false;
    Promise.resolve()
      .then(() => this.run())
      .catch(() => {})
      .finally(() => {
        this.busy = false;
        if (this.again) this.request();
        else for (const f of this.idle.splice(0)) f();
      });
  }

  /** Resolves when no request is in flight or asked for. */
  settled() {
    return this.busy ? new Promise((r) => this.idle.push(r)) : Promise.resolve();
  }
}

/** The graph without editor-only data: what the engine sees (and what a preview is of). */
export function engineText(graph) {
  const { ui, ...rest } = graph || {};
  return JSON.stringify(rest);
}

export function problemsOf(err) {
  if (err instanceof ApiError) {
    if (err.status === 503 || err.status === 504) {
      return [{ node: null, text: `${err.message}: ${err.problems.map((p) => p.message).join("; ")}` }];
    }
    return err.problems.length ? err.problems : [{ node: null, text: err.message }];
  }
  return [{ node: null, text: `request failed: ${err.message}` }];
}

function fmt(x) {
  return Math.abs(x) >= 100 ? x.toFixed(0) : x.toPrecision(3);
}

/** The channel thumbnails of a bake answer as <figure> elements. */
export function channelFigures(channels, size) {
  return Object.entries(channels).map(([name, ch]) => {
    const fig = document.createElement("figure");
    fig.className = "thumb";
    fig.dataset.channel = name;
    const img = new Image(size, size);
    img.src = `data:image/png;base64,${ch.png}`;
    img.alt = name;
    img.title = `${name}: ${ch.encoding}, ${ch.bits}-bit` + (ch.scale != null
      ? `, value = ${fmt(ch.offset)} + pixel × ${fmt(ch.scale)}` : "");
    const cap = document.createElement("figcaption");
    cap.textContent = name;
    fig.append(img, cap);
    return fig;
  });
}

/** One node output baked at `size`² as a data: URL (POST /api/bake with "node"). */
export async function bakeNodeURL(graph, nodeId, size, time, signal) {
  const body = { graph, width: size, height: size, time, node: nodeId, format: "json" };
  const res = await postJSON("/api/bake", body, signal);
  const ch = Object.values(res.channels)[0];
  return `data:image/png;base64,${ch.png}`;
}

export function statsHTML(st, clientMs) {
  const server = st.times && st.times.total != null ? st.times.total * 1000 : null;
  const parts = [`render <b>${clientMs.toFixed(0)} ms</b>`];
  if (server != null) parts.push(`server ${server.toFixed(0)} ms`);
  parts.push(`<b>${st.nodes_evaluated ?? 0}</b> evaluated / <b>${st.nodes_cached ?? 0}</b> cached`);
  if (st.points_shaded != null) parts.push(`${st.points_shaded.toLocaleString()} points`);
  return parts.join(" · ");
}
