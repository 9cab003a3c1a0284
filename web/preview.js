// The preview render and the channel thumbnails. A Pump keeps one request in flight and,
// when it returns, sends the newest graph if it changed meanwhile: during a slider drag the
// preview updates as fast as the service renders, and after the drag at most one stale
// render arrives before the final one. While a drag is held a run is progressive
// (`progressive`): a coarse pass first (POST /api/render "coarse": f, docs/service.md), then
// the full image unless a newer edit is already waiting. A coarse pass is answered at its
// coarse size when it can be (`coarseBody`) and the browser scales it up.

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

  /** A newer run was asked for while this one is in flight. */
  get waiting() {
    return this.again;
  }

  /** Resolves when no request is in flight or asked for. */
  settled() {
    return this.busy ? new Promise((r) => this.idle.push(r)) : Promise.resolve();
  }
}

export const COARSE_TARGET_MS = 40; // a coarse pass aims at this server time
export const MAX_COARSE = 8; // the service's largest coarse factor

/** The coarse factor whose pass takes about `targetMs` when the full pass takes `fullMs`
 * (server time): clamp(ceil(sqrt(fullMs / targetMs)), 1, 8), the work falling with f².
 * 1 (also for an unknown time) means no coarse pass: a fast graph never shows one. */
export function coarseFactor(fullMs, targetMs = COARSE_TARGET_MS) {
  if (!(fullMs > 0) || !Number.isFinite(fullMs)) return 1;
  return Math.min(MAX_COARSE, Math.max(1, Math.ceil(Math.sqrt(fullMs / targetMs))));
}

/** The factor of a coarse pass the page can show at its coarse size: the smallest d in
 * f..8 that divides both `width` and `height` (the coarse grid W / d x H / d then has the
 * view's aspect ratio and no framing offset, so the browser's own image scaling puts it
 * exactly on the view), or null when there is none (e.g. 22 x 22 with f = 3). */
export function gridFactor(f, width, height) {
  for (let d = Math.max(2, f); d <= MAX_COARSE; d++) {
    if (width % d === 0 && height % d === 0) return d;
  }
  return null;
}

/**
 * The request of the coarse pass of factor `f` (> 1) for the full request `body`. When a
 * `gridFactor` d exists the pass is asked at factor d with "upsample": false: the service
 * answers the W / d x H / d grid itself (its PNG costs ~d² less to encode than a W x H one),
 * and the preview's <img>, sized by CSS to the frame like the full image (object-fit:
 * contain), scales it up with the browser's smoothing (in Chromium within 0.8-2.9 codes RMSE
 * on screen of the service's bilinear upsampling: tests/test_web_progressive_browser.py).
 * Else the pass keeps factor f and the service upsamples it to W x H (its framing offset
 * would need a crop the <img> cannot make).
 */
export function coarseBody(body, f) {
  const d = gridFactor(f, body.width, body.height);
  return d ? { ...body, coarse: d, upsample: false } : { ...body, coarse: f };
}

/**
 * One progressive preview of one edit: `send(factor)` for the coarse pass (factor > 1),
 * then `send(1)`, the full pass, unless the coarse one failed (`send` resolves false) or
 * `waiting()` says a newer edit arrived meanwhile (its passes supersede this edit's full
 * one). Resolves with the factors sent, in order.
 */
export async function progressive(factor, send, waiting) {
  const sent = [];
  if (factor > 1) {
    sent.push(factor);
    if (!(await send(factor)) || waiting()) return sent;
  }
  sent.push(1);
  await send(1);
  return sent;
}

/** The server render time of an answer in ms (stats.render_seconds: the part a coarse pass
 * shrinks, the one the factor rule scales), or null. */
export function serverMs(st) {
  return st && st.render_seconds != null ? st.render_seconds * 1000 : null;
}

/**
 * The passes a preview has shown: `shown` ({pass, factor, ms: server render time} of the
 * image on the page), `list`
 * (every pass received, the last `limit`), `shownKey` (the request key of the image shown),
 * and the last full pass's server time, from which `factor(pixels)` picks the next drag's
 * coarse factor (the time scaled by the pixel count: the preview size may have changed)
 * for a coarse pass of about `targetMs`.
 */
export class PassLog {
  constructor(limit = 500) {
    this.limit = limit;
    this.shown = null;
    this.list = [];
    this.shownKey = null;
    this.fullMs = null;
    this.fullPixels = 0;
    this.targetMs = COARSE_TARGET_MS;
  }

  record(st, key, pixels) {
    const entry = { pass: st.pass === "coarse" ? "coarse" : "full", factor: st.coarse || 1,
                    ms: serverMs(st) };
    this.shown = entry;
    this.shownKey = key;
    this.list.push(entry);
    if (this.list.length > this.limit) this.list.shift();
    if (entry.pass === "full") {
      this.fullMs = serverMs(st);
      this.fullPixels = pixels;
    }
  }

  /** The image shown is the full pass of the request `key`. */
  showsFull(key) {
    return this.shown !== null && this.shown.pass === "full" && this.shownKey === key;
  }

  factor(pixels) {
    if (this.fullMs == null || !(this.fullPixels > 0)) return 1;
    return coarseFactor((this.fullMs * pixels) / this.fullPixels, this.targetMs);
  }
}

/**
 * The preview's Pump. Each run renders `current()` (a POST /api/render body, format json)
 * with `post(body)`: while `dragging()` holds, progressively (a coarse pass of the factor the
 * PassLog picks, asked as `coarseBody` does, then the full pass unless a newer edit waits),
 * else the full pass only. `show(value, ms, pass)` puts an answer on the page (a coarse
 * answer's image may be its coarse grid, value.stats.coarse_grid pixels, to be shown scaled
 * to the view's size), `fail(err)` a refusal, `busy(on)` marks a pass in flight. `settle()`
 * (a drag ended) asks for the full image of the current request unless it is the last full
 * image shown. `previewed` is the engine text of the graph the last answer was for
 * ("coarse:" + text after a coarse image, so that the page contract's ready() waits for the
 * full one); `answers` counts every answer (coarse ones included).
 */
export class PreviewPump extends Pump {
  constructor({ current, post, dragging, show, fail, busy = () => {} }) {
    super(null);
    this.run = () => this.render();
    this.io = { current, post, dragging, show, fail, busy }; // (Pump has its own busy)
    this.passes = new PassLog();
    this.previewed = null;
    this.answers = 0;
    this.settling = false;
  }

  settle() {
    this.settling = true;
    this.request();
  }

  async render() {
    const body = this.io.current();
    const text = engineText(body.graph);
    const key = JSON.stringify([text, body.scene, body.width, body.height, body.time]);
    const settling = this.settling;
    this.settling = false;
    if (settling && this.passes.showsFull(key)) return;
    const factor = this.io.dragging() ? this.passes.factor(body.width * body.height) : 1;
    const coarse = factor > 1 ? coarseBody(body, factor) : null;
    const send = (f) => this.pass(f > 1 ? coarse : body, text, key);
    await progressive(coarse ? coarse.coarse : 1, send, () => this.waiting);
  }

  /** One pass; resolves whether its image was shown (false: refused or failed). */
  async pass(body, text, key) {
    this.io.busy(true);
    const t0 = performance.now();
    let value = null;
    let error = null;
    try {
      value = await this.io.post(body);
    } catch (err) {
      error = err;
    }
    this.io.busy(false);
    this.previewed = value && body.coarse ? `coarse:${text}` : text;
    this.answers += 1;
    if (!value) {
      this.io.fail(error);
      return false;
    }
    this.passes.record(value.stats, key, body.width * body.height);
    this.io.show(value, performance.now() - t0, this.passes.shown.pass);
    return true;
  }
}

/** "coarse 1/4" or "full": which pass an answer's image is. */
export function passLabel(st) {
  return st && st.pass === "coarse" ? `coarse 1/${st.coarse}` : "full";
}

/** The graph without editor-only data: what the engine sees (and what a preview is of). */
/** The graph as the engine sees it: without the editor's layout (`ui`) and the graph's
 * texts (`name`, `description`), none of which changes an image. What renders and bakes
 * send, so editing a description (or moving a node) re-renders nothing and a long
 * description is not sent with every preview. */
export function engineGraph(graph) {
  const { ui, name, description, ...rest } = graph || {};
  return rest;
}

export function engineText(graph) {
  return JSON.stringify(engineGraph(graph));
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
  const body = { graph: engineGraph(graph), width: size, height: size, time, node: nodeId,
                 format: "json" };
  const res = await postJSON("/api/bake", body, signal);
  const ch = Object.values(res.channels)[0];
  return `data:image/png;base64,${ch.png}`;
}

export function statsHTML(st, clientMs) {
  const server = st.times && st.times.total != null ? st.times.total * 1000 : null;
  const parts = [`<b>${passLabel(st)}</b>`, `render <b>${clientMs.toFixed(0)} ms</b>`];
  if (server != null) parts.push(`server ${server.toFixed(0)} ms`);
  parts.push(`<b>${st.nodes_evaluated ?? 0}</b> evaluated / <b>${st.nodes_cached ?? 0}</b> cached`);
  if (st.points_shaded != null) parts.push(`${st.points_shaded.toLocaleString()} points`);
  return parts.join(" · ");
}
