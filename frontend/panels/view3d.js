// 3D view: the server's viser scene in an iframe (GET /api/view3d), following one of the
// trajectories simulated on this page (POST /api/view3d/scene), with play / pause / speed
// (POST /api/view3d/control). Without a 3D view on the server it says so and nothing else.
//
// Its time is the page's time cursor: while it plays, the page reads where it is
// (GET /api/view3d/state, four times a second, moved on smoothly in between) and every
// trajectory plot's cursor follows; the time slider here, or hovering a plot, seeks it.

import { api, describeError } from "../api.js";
import { clearError, showError } from "../errors.js";
import { COLORS, linkCursor, overlayFigure, plot } from "../plots.js";
import { currentTab, cursorTime, on, registerView3d, setCursor, trajectory,
  trajectoryKeys } from "../store.js";
import { el, field, fmt, replace, select } from "../ui.js";

let els = {};
let info = null;        // GET /api/view3d answer, or {enabled: false, detail}
let following = "";
let clock = null;       // the last GET /api/view3d/state, and when it came: {state, at}
let polling = null;
let seekTimer = null;
let seeking = 0;        // seeks sent and not answered: the view's state is stale until then

const CAMERA = "initialCameraPosition=0.85,-0.95,0.0&initialCameraLookAt=0.2,0.0,-0.3";

function frameUrl(url) {
  const u = new URL(url, location.href);
  if (u.hostname === "0.0.0.0" || u.hostname === "::") u.hostname = location.hostname;
  const local = ["127.0.0.1", "localhost", "::1", "[::1]", location.hostname];
  if (!local.includes(u.hostname)) throw new Error(`the 3D view is at ${u.host}, not on this machine`);
  return `${u.origin}${u.pathname}${u.search ? `${u.search}&` : "?"}${CAMERA}`;
}

function unavailable(why) {
  replace(els.status, el("p", { class: "note", id: "view3d-unavailable",
    "data-testid": "view3d-unavailable" }, `3D view not available: ${why}`));
  els.controls.hidden = true;
}

async function probe() {
  try {
    info = await api.get("/api/view3d");
  } catch (err) {
    info = { enabled: false, detail: err.status === 404
      ? "this server has no 3D view (GET /api/view3d: not found)" : describeError(err) };
  }
  if (!info.enabled || !info.url) {
    unavailable(info.detail || "the 3D view is off on this server");
    return;
  }
  replace(els.status, el("p", { class: "muted small" }, `viser at ${info.url}`));
  els.controls.hidden = false;
  if (currentTab() === "view3d") openFrame();
}

/** The iframe is made the first time the tab is shown (WebGL costs nothing before). */
function openFrame() {
  if (!info?.enabled || els.frame.querySelector("iframe")) return;
  let src;
  try {
    src = frameUrl(info.url);
  } catch (err) {
    unavailable(describeError(err));
    return;
  }
  els.frame.append(el("iframe", { src, id: "view3d-frame", class: "view3d-frame",
    "data-testid": "view3d-frame", title: "3D view of the rig (viser)" }));
}

function fillSources() {
  const keys = trajectoryKeys();
  replace(els.source, keys.length
    ? [el("option", { value: "" }, "(choose a trajectory)"),
      ...keys.map((k) => el("option", { value: k, selected: k === following },
        trajectory(k).label))]
    : el("option", { value: "" }, "nothing simulated on this page yet"));
}

/** Send trajectory `key` to the 3D view. */
async function follow(key) {
  if (!info?.enabled) throw new Error(`not available (${info?.detail || "not started"})`);
  const traj = trajectory(key);
  if (!traj?.scene) throw new Error(`no trajectory ${key} on this page`);
  const answer = await api.post("/api/view3d/scene", traj.scene);
  following = key;
  fillSources();
  replace(els.following, `following: ${traj.label} (${answer.frames} frames)`);
  const t = traj.scene.t;
  els.time.min = String(t[0]);
  els.time.max = String(t[t.length - 1]);
  els.time.step = "any";
  els.time.disabled = false;
  drawFollowed(traj);
  startClock();
  return answer;
}

/** The followed trajectory's angles beside the view, linked to the cursor. */
function drawFollowed(traj) {
  const sc = traj.scene;
  const chans = Object.keys(sc.simulated || {});
  const series = [];
  if (sc.measured) series.push({ name: "measured", color: COLORS.measured, t: sc.t, data: sc.measured });
  series.push({ name: "simulated", color: COLORS.nonlinear, t: sc.t, data: sc.simulated });
  const { traces, layout } = overlayFigure(chans, series, { height: 150 * chans.length + 80 });
  plot(els.plot, traces, { ...layout, margin: { t: 16, b: 40 } }).then(() => {
    linkCursor(els.plot);
    els.plot.dataset.drawn = "true";
  });
}

// ---- the clock: the view's time as the page's cursor ----------------------------------------
async function poll() {
  try {
    const state = await api.get("/api/view3d/state");
    if (seekTimer || seeking) return;  // a seek of the user's is on its way
    clock = { state, at: performance.now() };
    if (!state.playing && state.time !== cursorTime()) setCursor(state.time, "view3d");
  } catch {
    clock = null;  // a restarted server: the next tick tries again
  }
}

/** Where the view is now: the last state moved on by the time since, while it plays. */
function viewTime() {
  if (!clock) return null;
  const { state, at } = clock;
  if (!state.playing) return state.time;
  const span = state.t_end - state.t_start;
  let t = state.time + ((performance.now() - at) / 1000) * state.speed;
  if (span > 0 && t > state.t_end) t = state.t_start + ((t - state.t_start) % span);
  return t;
}

function startClock() {
  if (polling) return;
  let last = 0;
  let drawn = 0;
  const tick = (now) => {
    if (!following) {
      polling = null;
      return;
    }
    if (document.visibilityState === "visible") {
      if (now - last > 250) {
        last = now;
        poll();
      }
      const t = viewTime();
      // twenty cursor moves a second: smooth to the eye, a third of the plots' redraws
      if (clock?.state.playing && t != null && now - drawn >= 50) {
        drawn = now;
        setCursor(t, "view3d");
      }
    }
    polling = requestAnimationFrame(tick);
  };
  polling = requestAnimationFrame(tick);
}

/** Seek the view to the cursor moved by the user (a plot hover or this slider), paused,
 * at most ten times a second. */
function seekTo(t) {
  if (!following || seekTimer) return;
  seekTimer = setTimeout(() => {
    seekTimer = null;
    const now = cursorTime();
    if (now == null) return;
    seeking += 1;
    api.post("/api/view3d/control", { action: "pause", time: Math.max(now, 0) })
      .then((state) => { clock = { state, at: performance.now() }; })
      .catch((err) => showError(els.errors, err, "3D view"))
      .finally(() => { seeking -= 1; });
  }, 100);
  if (els.clockText) replace(els.clockText, `t = ${fmt(t, 4)} s`);
}

function followCursor({ t, source }) {
  if (source !== "slider") els.time.value = String(t);
  replace(els.clockText, `t = ${fmt(t, 4)} s`);
  if (source === "hover" || source === "slider") seekTo(t);
}

async function control(body) {
  clearError(els.errors);
  try {
    await api.post("/api/view3d/control", body);
  } catch (err) {
    showError(els.errors, err, "3D view");
  }
}

export async function init(root) {
  els.status = el("div", { id: "view3d-status" }, el("p", { class: "muted" }, "looking for the 3D view…"));
  els.source = el("select", { id: "view3d-source", "data-testid": "view3d-source",
    onchange: () => {
      if (!els.source.value) return;
      clearError(els.errors);
      follow(els.source.value).catch((err) => showError(els.errors, err, "3D view"));
    } });
  els.speed = select(["0.25", "0.5", "1", "2", "5"], "1", { id: "view3d-speed",
    onchange: () => control({ speed: Number(els.speed.value) }) });
  els.following = el("span", { class: "muted small", id: "view3d-following" });
  els.errors = el("div", { class: "error-slot" });
  els.controls = el("div", { class: "row", hidden: true },
    field("follows", els.source),
    el("button", { type: "button", class: "secondary", id: "view3d-play",
      onclick: () => control({ action: "play" }) }, "Play"),
    el("button", { type: "button", class: "secondary", id: "view3d-pause",
      onclick: () => control({ action: "pause" }) }, "Pause"),
    el("button", { type: "button", class: "secondary", id: "view3d-rewind",
      onclick: () => control({ time: 0 }) }, "Rewind"),
    field("speed", els.speed), els.following);
  els.time = el("input", { type: "range", id: "view3d-time", "data-testid": "view3d-time",
    min: "0", max: "1", step: "0.01", value: "0", disabled: true, class: "time-slider",
    title: "the page's time: the 3D view and every trajectory plot follow it",
    oninput: () => setCursor(Number(els.time.value), "slider") });
  els.clockText = el("span", { class: "muted small", id: "view3d-clock" }, "t = —");
  els.frame = el("div", { id: "view3d-frame-box" });
  els.plot = el("div", { class: "plot", id: "view3d-plot", "data-testid": "view3d-plot" });
  replace(root, el("div", { class: "card", "data-error-scope": "" }, el("h2", {}, "3D view"),
    el("p", { class: "muted small" }, "The bench as the model sees it: the A-frame and the ",
      "swing, the inverted pendulum with its steel mass, the belt to the magnetic spring (coloured ",
      "by its deflection: green at rest, amber at the end of its 45° quasi-linear range, red at ",
      "90°), the generator and the swing drive (red or blue by their torque). The measured rig is ",
      "the translucent ghost; its mass turns red, joined to the model's by a line, where it parts ",
      "from the model by more than three noise standard deviations. The time below is the ",
      "page's: every trajectory plot shows it as a red line, and hovering a plot moves the rig."),
    els.status, els.controls,
    el("div", { class: "row" }, field("time", els.time), els.clockText), els.errors,
    el("div", { class: "view3d-linked" }, els.frame, els.plot)));
  fillSources();
  registerView3d(follow);
  on("trajectories", fillSources);
  on("cursor", followCursor);
  on("tab", (name) => { if (name === "view3d") openFrame(); });
  await probe();
}
