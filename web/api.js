// HTTP helpers: JSON requests, the service's error shape, and "latest request wins".

export class ApiError extends Error {
  /** A refused request: `status` and the service's {error, problems} body. */
  constructor(status, body) {
    super(body && body.error ? body.error : `HTTP ${status}`);
    this.status = status;
    this.problems = (body && Array.isArray(body.problems)) ? body.problems : [];
  }
}

/** The JSON body of `fetch(path, init)`; a refusal throws ApiError. */
async function fetchJSON(path, init) {
  const r = await fetch(path, init);
  const body = await r.json().catch(() => null);
  if (!r.ok) throw new ApiError(r.status, body);
  return body;
}

export function getJSON(path) {
  return fetchJSON(path);
}

export function postJSON(path, payload, signal) {
  return fetchJSON(path, {
    method: "POST",
    headers: { "content-type": "application/json" },
    body: JSON.stringify(payload),
    signal,
  });
}

/**
 * Runs one request at a time per channel: starting a new one aborts the previous, and a
 * response that arrives after a newer request started is reported as stale.
 */
export class Latest {
  constructor() {
    this.seq = 0;
    this.ctrl = null;
  }

  async run(fn) {
    if (this.ctrl) this.ctrl.abort();
    const ctrl = new AbortController();
    this.ctrl = ctrl;
    const seq = ++this.seq;
    try {
      const value = await fn(ctrl.signal);
      return seq === this.seq ? { ok: true, value } : { stale: true };
    } catch (err) {
      if (err.name === "AbortError" || seq !== this.seq) return { stale: true };
      return { ok: false, error: err };
    } finally {
      if (this.ctrl === ctrl) this.ctrl = null;
    }
  }

  get busy() {
    return this.ctrl !== null;
  }
}

export function debounce(fn, ms) {
  let timer = null;
  return (...args) => {
    clearTimeout(timer);
    timer = setTimeout(() => fn(...args), ms);
  };
}
