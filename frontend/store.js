// The state the panels share, and the events that say it changed. Only this module writes
// it: panels read it through the getters below, change it through the named actions, and
// subscribe with on(). Data flows one way: api.js -> store.js -> panels.
//
// Events (on(name, fn), fn gets the detail):
//   "constants"    the configurations, variants, channels, inputs and column units
//                  (GET /api/configs)
//   "trials"       the stored trials were refetched (detail: the list)
//   "job"          one job record changed (detail: the record, without its result)
//   "job-done"     a followed job reached its end (detail: the final record)
//   "jobs"         the job list was refetched (detail: the list)
//   "jobs-loaded"  the job list of start-up (detail: the list); panels show their latest job
//   "trajectories" a trajectory the 3D view can follow was added (detail: {key, trajectory})
//   "tab"          the shown tab changed (detail: its name)
//   "cursor"       the page's time cursor moved (detail: {t, source}); the 3D view and every
//                  trajectory plot follow it, and move it (source "view3d", "hover", "slider")

import { api, describeError, TERMINAL, watchJob } from "./api.js";

const EMPTY_CONSTANTS = Object.freeze({ configs: {}, variants: [], channels: {}, inputs: {},
  units: {} });

const data = {
  constants: EMPTY_CONSTANTS,  // GET /api/configs, frozen
  trials: Object.freeze([]),   // GET /api/trials records
  jobs: new Map(),             // id -> frozen job record (without result)
  results: new Map(),          // id -> result of a succeeded job
  trajectories: new Map(),     // key -> {label, scene: the body of POST /api/view3d/scene}
  tab: "trials",
};

// ---- events ---------------------------------------------------------------------------------
const bus = new EventTarget();

/** Subscribe to event `name` (see the list at the top); returns the unsubscribe function. */
export function on(name, fn) {
  const handler = (ev) => fn(ev.detail);
  bus.addEventListener(name, handler);
  return () => bus.removeEventListener(name, handler);
}

function emit(name, detail) {
  bus.dispatchEvent(new CustomEvent(name, { detail }));
}

// ---- constants: configurations, variants, channels, inputs ----------------------------------
function deepFreeze(value) {
  if (value && typeof value === "object" && !Object.isFrozen(value)) {
    Object.freeze(value);
    for (const v of Object.values(value)) deepFreeze(v);
  }
  return value;
}

/** GET /api/configs, once at start-up. */
export async function loadConstants() {
  data.constants = deepFreeze(await api.get("/api/configs"));
  emit("constants", data.constants);
  return data.constants;
}

/** The configuration names in the API's order; `first` (a panel's default) put in front. */
export function configNames(first) {
  const names = Object.keys(data.constants.configs);
  return first && names.includes(first) ? [first, ...names.filter((n) => n !== first)] : names;
}

/** The model variants ("nonlinear", "linear"). */
export function variantNames() {
  return [...data.constants.variants];
}

/** The output channels configuration `config` measures. */
export function measuredChannels(config) {
  return [...(data.constants.configs[config]?.measured || [])];
}

/** The input columns configuration `config` is driven by. */
export function inputsOf(config) {
  return [...(data.constants.configs[config]?.inputs || [])];
}

/** Every output channel name (theta_swing, ...). */
export function channelNames() {
  return Object.keys(data.constants.channels);
}

/** Every input column name (tau_swing, ...). */
export function inputNames() {
  return Object.keys(data.constants.inputs);
}

/** The output channels that are angles (SI unit rad): what the 3D view animates. */
export function angleChannels() {
  return channelNames().filter((ch) => data.constants.channels[ch].unit === "rad");
}

/** {label, unit} of an output channel or input column (unit in SI), or null. */
export function channelMeta(name) {
  return data.constants.channels[name] || data.constants.inputs[name] || null;
}

/** The unit suffixes a trial column of this SI unit may carry (what the server reads). */
export function unitsFor(siUnit) {
  return [...(data.constants.units[siUnit] || [])];
}

// ---- trials and parameters ------------------------------------------------------------------
/** The stored trials (a frozen list). */
export function trials() {
  return data.trials;
}

/** GET /api/trials (every page: no limit) into the store. */
export async function refreshTrials() {
  data.trials = Object.freeze((await api.get("/api/trials")).items);
  emit("trials", data.trials);
  return data.trials;
}

export function trialsOf(config) {
  return data.trials.filter((t) => t.config === config);
}

export function trialById(id) {
  return data.trials.find((t) => t.id === id) || null;
}

export function trialName(id) {
  return trialById(id)?.name || id;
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

/** Merge `job` into its stored record (a result is kept apart); no event. */
function putJob(job) {
  const merged = { ...(data.jobs.get(job.id) || {}), ...job };
  if ("result" in merged) {
    if (merged.result != null) data.results.set(job.id, merged.result);
    delete merged.result;
  }
  Object.freeze(merged);
  data.jobs.set(job.id, merged);
  return merged;
}

function upsertJob(job) {
  const merged = putJob(job);
  emit("job", merged);
  return merged;
}

/** Every known job record (frozen), in no particular order. */
export function jobs() {
  return [...data.jobs.values()];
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

/**
 * GET /api/jobs into the store and follow the running ones. `startup`: the event is
 * "jobs-loaded" (each panel shows its latest job), else "jobs".
 */
export async function loadJobs({ startup = false } = {}) {
  const list = (await api.get("/api/jobs")).items;
  for (const job of list) putJob(job);
  emit(startup ? "jobs-loaded" : "jobs", list);
  for (const job of list) {
    if (!TERMINAL.includes(job.status)) trackJob(job).catch(() => {});
  }
  return list;
}

/** The result of a succeeded job (fetched once). */
export async function jobResult(id) {
  if (!data.results.has(id)) {
    const full = await api.get(`/api/jobs/${encodeURIComponent(id)}`);
    upsertJob(full);
    if (full.status !== "succeeded") throw new Error(`job ${id} is ${full.status}`);
  }
  return data.results.get(id);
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
  setTab(handler.tab);
  handler.open(job);
  return true;
}

// ---- trajectories (what the 3D view can follow) ---------------------------------------------
export function addTrajectory(key, trajectory) {
  data.trajectories.set(key, trajectory);
  emit("trajectories", { key, trajectory });
}

export function trajectoryKeys() {
  return [...data.trajectories.keys()];
}

export function trajectory(key) {
  return data.trajectories.get(key) || null;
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

// ---- the shown tab --------------------------------------------------------------------------
export function currentTab() {
  return data.tab;
}

/** Show tab `name` (the shell draws it on the "tab" event). */
export function setTab(name) {
  data.tab = name;
  emit("tab", name);
}

// ---- the page's time cursor (one for the 3D view and every trajectory plot) -----------------
let cursor = { t: null, source: "" };

/** Move the time cursor to `t` (s); `source` says who moved it (a follower skips its own). */
export function setCursor(t, source) {
  if (!Number.isFinite(t)) return;
  cursor = { t, source };
  emit("cursor", cursor);
}

export function cursorTime() {
  return cursor.t;
}
