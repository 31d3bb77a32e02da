// The dashboard shell: tabs, the state the panels share (trials, jobs, trajectories),
// error banners next to where the user acted, and start-up (a reload restores everything
// from the server: trials, running jobs' progress, finished jobs' results).

import { api, describeError, TERMINAL, watchJob } from "./api.js";
import { el, replace } from "./ui.js";
import { resizeIn } from "./plots.js";

export const PANELS = ["trials", "simulate", "identify", "sweeps", "gap", "modes", "view3d"];

export const state = {
  trials: [],              // GET /api/trials records
  jobs: new Map(),         // id -> job record (without result)
  results: new Map(),      // id -> result of a succeeded job
  trajectories: new Map(), // key -> {label, scene: the body of POST /api/view3d/scene}
  tab: "trials",
};

// ---- events between panels ------------------------------------------------------------
const bus = new EventTarget();

/** on("trials" | "job" | "job-done" | "jobs-loaded" | "trajectories" | "tab", fn) */
export function on(name, fn) {
  const handler = (ev) => fn(ev.detail);
  bus.addEventListener(name, handler);
  return () => bus.removeEventListener(name, handler);
}

export function emit(name, detail) {
  bus.dispatchEvent(new CustomEvent(name, { detail }));
}

// ---- error banners ----------------------------------------------------------------------
function slotFor(anchor) {
  if (!anchor) return document.getElementById("global-error");
  if (anchor.classList?.contains("error-slot")) return anchor;
  const scope = anchor.closest?.("[data-error-scope]");
  const slot = scope?.querySelector(".error-slot");
  if (slot) return slot;
  const made = el("div", { class: "error-slot" });
  anchor.after(made);
  return made;
}

/**
 * Show `err` in words next to `anchor` (an .error-slot, or an element inside a
 * [data-error-scope] that has one); `what` names the action ("upload", "simulate").
 */
export function showError(anchor, err, what = "") {
  const slot = slotFor(anchor);
  const text = describeError(err);
  replace(slot, el("div", { class: "error-banner", role: "alert", "data-testid": "error-banner" },
    el("span", { class: "error-text" }, what ? el("strong", {}, `${what}: `) : null, text),
    el("button", { class: "close", type: "button", title: "dismiss",
      "aria-label": "dismiss", onclick: () => slot.replaceChildren() }, "×")));
  slot.hidden = false;
  return slot;
}

export function clearError(anchor) {
  const slot = anchor ? slotFor(anchor) : document.getElementById("global-error");
  slot?.replaceChildren();
}

// ---- trials and parameters ---------------------------------------------------------------
export async function refreshTrials() {
  state.trials = await api.get("/api/trials");
  emit("trials", state.trials);
  return state.trials;
}

export function trialsOf(config) {
  return state.trials.filter((t) => t.config === config);
}

export function trialName(id) {
  return state.trials.find((t) => t.id === id)?.name || id;
}

const paramCache = new Map();

/** GET /api/params/{config}, once per config. */
export function paramsInfo(config) {
  if (!paramCache.has(config)) {
    paramCache.set(config, api.get(`/api/params/${config}`).catch((err) => {
      paramCache.delete(config);
      throw err;
    }));
  }
  return paramCache.get(config);
}

// ---- jobs -----------------------------------------------------------------------------------
const watching = new Map();
const jobKinds = new Map();

function upsertJob(job) {
  const merged = { ...(state.jobs.get(job.id) || {}), ...job };
  if ("result" in merged) {
    if (merged.result != null) state.results.set(job.id, merged.result);
    delete merged.result;
  }
  state.jobs.set(job.id, merged);
  emit("job", merged);
  return merged;
}

/** Follow a job (once, however many panels ask); resolves to its final record. */
export function trackJob(job) {
  const known = upsertJob(job);
  if (TERMINAL.includes(known.status)) return Promise.resolve(known);
  if (watching.has(job.id)) return watching.get(job.id);
  const promise = watchJob(job.id, { onProgress: upsertJob })
    .then((full) => {
      const rec = upsertJob(full);
      emit("job-done", rec);
      return rec;
    })
    .catch((err) => {
      upsertJob({ id: job.id, message: `lost track: ${describeError(err)}` });
      throw err;
    })
    .finally(() => watching.delete(job.id));
  watching.set(job.id, promise);
  return promise;
}

/** The result of a succeeded job (fetched once). */
export async function jobResult(id) {
  if (!state.results.has(id)) {
    const full = await api.get(`/api/jobs/${encodeURIComponent(id)}`);
    upsertJob(full);
    if (full.status !== "succeeded") throw new Error(`job ${id} is ${full.status}`);
  }
  return state.results.get(id);
}

/** A panel shows results of jobs of `kind`: {tab, open(job)}. */
export function registerJobKind(kind, handler) {
  jobKinds.set(kind, handler);
}

export function jobKindHandler(kind) {
  return jobKinds.get(kind);
}

/** Open a job in the panel of its kind (and switch to that tab). */
export function openJob(job) {
  const handler = jobKinds.get(job.kind);
  if (!handler) return false;
  openTab(handler.tab);
  handler.open(job);
  return true;
}

// ---- trajectories (what the 3D view can follow) --------------------------------------------
export function addTrajectory(key, trajectory) {
  state.trajectories.set(key, trajectory);
  emit("trajectories", { key, trajectory });
}

let view3dHandler = null;

/** The 3D panel says how it shows a trajectory: fn(key) -> Promise<{frames}>. */
export function registerView3d(fn) {
  view3dHandler = fn;
}

/** Send trajectory `key` to the 3D view; rejects with words when there is none. */
export function showIn3d(key) {
  if (!view3dHandler) return Promise.reject(new Error("not available (the 3D panel did not start)"));
  return view3dHandler(key);
}

// ---- tabs ------------------------------------------------------------------------------------
export function openTab(name) {
  if (!PANELS.includes(name)) name = "trials";
  state.tab = name;
  for (const btn of document.querySelectorAll("#tabs [data-tab]")) {
    const on = btn.dataset.tab === name;
    btn.setAttribute("aria-selected", on ? "true" : "false");
    btn.classList.toggle("active", on);
  }
  for (const sec of document.querySelectorAll("main [data-panel]")) {
    sec.hidden = sec.dataset.panel !== name;
  }
  if (location.hash !== `#${name}`) history.replaceState(null, "", `#${name}`);
  const section = document.getElementById(`panel-${name}`);
  if (section) requestAnimationFrame(() => resizeIn(section));
  emit("tab", name);
}

// ---- start-up ----------------------------------------------------------------------------------
async function loadPanel(name, modulePath, root) {
  try {
    const mod = await import(modulePath);
    await mod.init(root);
  } catch (err) {
    console.warn(`panel ${name} failed to start`, err);
    showError(root.querySelector(".error-slot") || root, err, `the ${name} panel failed`);
  }
}

async function health() {
  const node = document.getElementById("server-status");
  try {
    const h = await api.get("/api/health");
    replace(node, el("span", { class: "dot ok" }), " connected");
    node.title = `data in ${h.data_dir}`;
  } catch (err) {
    replace(node, el("span", { class: "dot bad" }), " no server");
    showError(null, err, "server");
  }
}

async function start() {
  for (const btn of document.querySelectorAll("#tabs [data-tab]")) {
    btn.addEventListener("click", () => openTab(btn.dataset.tab));
  }
  window.addEventListener("hashchange", () => openTab(location.hash.slice(1)));
  window.addEventListener("unhandledrejection", (ev) => {
    if (ev.reason?.name === "AbortError") return;
    showError(null, ev.reason);
  });
  openTab(location.hash.slice(1) || "trials");
  health();
  await Promise.all([
    ...PANELS.map((p) => loadPanel(p, `./panels/${p}.js`, document.getElementById(`panel-${p}`))),
    loadPanel("jobs", "./panels/jobs.js", document.getElementById("jobs")),
  ]);
  try {
    await refreshTrials();
  } catch (err) {
    showError(null, err, "loading trials");
  }
  try {
    const jobs = await api.get("/api/jobs");
    for (const job of jobs) upsertJob(job);
    emit("jobs-loaded", jobs);
    for (const job of jobs) {
      if (!TERMINAL.includes(job.status)) trackJob(job).catch(() => {});
    }
  } catch (err) {
    showError(null, err, "loading jobs");
  }
  document.body.dataset.ready = "true";
}

start();
