// 3D view: the server's viser scene in an iframe (GET /api/view3d), following one of the
// trajectories simulated on this page (POST /api/view3d/scene), with play / pause / speed
// (POST /api/view3d/control). Without a 3D view on the server it says so and nothing else.

import { api, describeError } from "../api.js";
import { clearError, showError } from "../errors.js";
import { currentTab, on, registerView3d, trajectory, trajectoryKeys } from "../store.js";
import { el, field, replace, select } from "../ui.js";

let els = {};
let info = null;        // GET /api/view3d answer, or {enabled: false, detail}
let following = "";

const CAMERA = "initialCameraPosition=0.3,-0.9,-0.05&initialCameraLookAt=0.0,0.0,-0.15";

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
  return answer;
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
  els.frame = el("div", { id: "view3d-frame-box" });
  replace(root, el("div", { class: "card", "data-error-scope": "" }, el("h2", {}, "3D view"),
    el("p", { class: "muted small" }, "The simulated rig moves; the measured one is the ",
      "translucent ghost. The panel inside the view has its own play, pause, time and speed."),
    els.status, els.controls, els.errors, els.frame));
  fillSources();
  registerView3d(follow);
  on("trajectories", fillSources);
  on("tab", (name) => { if (name === "view3d") openFrame(); });
  await probe();
}
