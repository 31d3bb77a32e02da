// The REST API of `ipwec serve`, for the panels: JSON and multipart requests whose 4xx
// answers ({"detail": "..."}) become readable ApiErrors, and jobs followed to their end.

export class ApiError extends Error {
  /** An answer the server refused (status >= 400) or a request that never got one. */
  constructor(message, { status = 0, detail = null, path = "" } = {}) {
    super(message);
    this.name = "ApiError";
    this.status = status;
    this.detail = detail;
    this.path = path;
  }
}

const REASONS = {
  401: "this server needs its API token",
  404: "not found",
  409: "conflict",
  413: "too large",
  422: "refused",
  429: "too many requests",
};

function detailText(detail) {
  if (detail == null) return "";
  if (typeof detail === "string") return detail;
  if (Array.isArray(detail)) {  // FastAPI's default validation answer, just in case
    return detail.map((d) => {
      const loc = (d.loc || []).filter((x) => x !== "body").join(".");
      return loc ? `${loc}: ${d.msg}` : d.msg;
    }).join("; ");
  }
  return JSON.stringify(detail);
}

async function errorFrom(response, path) {
  let detail = null;
  let text = "";
  try {
    text = await response.text();
    detail = JSON.parse(text).detail;
  } catch {
    detail = text && text.length < 300 ? text : null;
  }
  const words = detailText(detail) || REASONS[response.status] || response.statusText;
  const prefix = response.status >= 500 ? `server error ${response.status}` : "";
  return new ApiError(prefix ? `${prefix}: ${words}` : words,
    { status: response.status, detail, path });
}

// A server started with IPWEC_API_TOKEN wants it on every /api call. The dashboard takes it
// from the page address once (?token=...), keeps it in this browser, and asks for it when
// the server answers 401.
const TOKEN_KEY = "ipwec-api-token";

function storedToken() {
  const fromUrl = new URLSearchParams(window.location.search).get("token");
  if (fromUrl) {
    localStorage.setItem(TOKEN_KEY, fromUrl);
    const url = new URL(window.location.href);
    url.searchParams.delete("token");
    window.history.replaceState(null, "", url);
  }
  return localStorage.getItem(TOKEN_KEY) || "";
}

function askForToken() {
  const given = window.prompt("This ipwec server needs its API token (IPWEC_API_TOKEN):");
  if (given) localStorage.setItem(TOKEN_KEY, given.trim());
  return Boolean(given);
}

/** The address of a job's event stream (EventSource sends no headers: token in the query). */
function eventsUrl(id) {
  const token = storedToken();
  const base = `/api/jobs/${encodeURIComponent(id)}/events`;
  return token ? `${base}?token=${encodeURIComponent(token)}` : base;
}

/**
 * One request; resolves to the parsed JSON answer (null for 204), rejects with ApiError.
 * `json` is sent as a JSON body, `form` (a FormData) as multipart.
 */
export async function request(method, path, opts = {}, retried = false) {
  const { json, form, raw, signal } = opts;
  const init = { method, signal, headers: { Accept: "application/json" } };
  const token = storedToken();
  if (token) init.headers.Authorization = `Bearer ${token}`;
  if (json !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(json);
  } else if (form !== undefined) {
    init.body = form;  // the browser sets the multipart boundary
  } else if (raw !== undefined) {
    init.headers["Content-Type"] = "application/octet-stream";
    init.body = raw;
  }
  let response;
  try {
    response = await fetch(path, init);
  } catch (err) {
    if (err.name === "AbortError") throw err;
    throw new ApiError(`the server did not answer (${err.message}); is ipwec serve running?`,
      { path });
  }
  // another request may have asked for the token meanwhile: then just retry with it
  if (response.status === 401 && !retried && (storedToken() !== token || askForToken())) {
    return request(method, path, opts, true);
  }
  if (!response.ok) throw await errorFrom(response, path);
  if (response.status === 204) return null;
  const type = response.headers.get("Content-Type") || "";
  return type.includes("json") ? response.json() : response.text();
}

export const api = {
  get: (path, opts) => request("GET", path, opts),
  post: (path, json, opts = {}) => request("POST", path, { ...opts, json }),
  del: (path, opts) => request("DELETE", path, opts),
  upload: (path, form, opts = {}) => request("POST", path, { ...opts, form }),
  /** POST a file (a Blob) as the request body itself. */
  uploadRaw: (path, blob, opts = {}) => request("POST", path, { ...opts, raw: blob }),
};

/** A sentence for any error a panel catches. */
export function describeError(err) {
  if (err == null) return "unknown error";
  if (err instanceof ApiError) return err.message;
  if (err.name === "AbortError") return "cancelled";
  return err.message || String(err);
}

export const TERMINAL = ["succeeded", "failed", "cancelled"];

/**
 * Ask the server to stop a job (a running one stops within about a second). A job that
 * finished meanwhile (409) is not an error: its record is returned as it is.
 */
export async function cancelJob(id) {
  const path = `/api/jobs/${encodeURIComponent(id)}`;
  try {
    return await api.post(`${path}/cancel`);
  } catch (err) {
    if (err instanceof ApiError && err.status === 409) return api.get(path);
    throw err;
  }
}

// Browsers keep about six connections per host: a few event streams at once, then polling.
const MAX_STREAMS = 3;
let openStreams = 0;

function sleep(ms, signal) {
  return new Promise((resolve, reject) => {
    const timer = setTimeout(resolve, ms);
    signal?.addEventListener("abort", () => {
      clearTimeout(timer);
      reject(new DOMException("stopped watching", "AbortError"));
    }, { once: true });
  });
}

function streamUntilDone(id, onProgress, signal) {
  // resolves true when the job reached a terminal state, false if the stream broke
  return new Promise((resolve) => {
    openStreams += 1;
    const source = new EventSource(eventsUrl(id));
    let finished = false;
    const close = (result) => {
      if (finished) return;
      finished = true;
      source.close();
      openStreams -= 1;
      resolve(result);
    };
    signal?.addEventListener("abort", () => close(false), { once: true });
    source.onmessage = (ev) => {
      let job;
      try { job = JSON.parse(ev.data); } catch { return; }
      onProgress?.(job);
      if (TERMINAL.includes(job.status)) close(true);
    };
    source.onerror = () => close(false);
  });
}

/**
 * Follow job `id` to its end, calling onProgress({id, status, progress, message, error})
 * on every change; resolves to the full job record (with `result` when it succeeded).
 * Uses the job's event stream, or polls GET /api/jobs/{id} when streams are busy or broken.
 */
export async function watchJob(id, { onProgress, signal, pollMs = 700 } = {}) {
  const path = `/api/jobs/${encodeURIComponent(id)}`;
  if (typeof EventSource !== "undefined" && openStreams < MAX_STREAMS) {
    const done = await streamUntilDone(id, onProgress, signal);
    if (signal?.aborted) throw new DOMException("stopped watching", "AbortError");
    if (done) return api.get(path, { signal });
  }
  let last = "";
  for (;;) {
    const job = await api.get(path, { signal });
    const key = `${job.status}|${job.progress}|${job.message}`;
    if (key !== last) {
      last = key;
      onProgress?.(job);
    }
    if (TERMINAL.includes(job.status)) return job;
    await sleep(pollMs, signal);
  }
}

/** POST a job; resolves to the queued job record. */
export function submitJob(kind, body) {
  return api.post(`/api/jobs/${kind}`, body);
}
