// The dashboard shell: the tabs (#trials, #simulate, ... in the URL), loading the panels,
// the server's health, and start-up: the constants (configurations, channels, inputs), the
// stored trials and the jobs come into the store, running jobs are followed. A reload
// restores everything from the server. The shared state itself lives in store.js.

import { api } from "./api.js";
import { showError } from "./errors.js";
import { resizeIn } from "./plots.js";
import { loadConstants, loadJobs, on, refreshTrials, setTab } from "./store.js";
import { el, replace } from "./ui.js";

const PANELS = ["trials", "simulate", "identify", "sweeps", "gap", "modes", "view3d"];

/** Switch to tab `name` (an unknown name shows the trials). */
function openTab(name) {
  setTab(PANELS.includes(name) ? name : "trials");
}

/** Draw tab `name`: its button selected, its section shown, the URL's hash. */
function drawTab(name) {
  for (const btn of document.querySelectorAll("#tabs [data-tab]")) {
    const selected = btn.dataset.tab === name;
    btn.setAttribute("aria-selected", selected ? "true" : "false");
    btn.classList.toggle("active", selected);
  }
  for (const sec of document.querySelectorAll("main [data-panel]")) {
    sec.hidden = sec.dataset.panel !== name;
  }
  if (location.hash !== `#${name}`) history.replaceState(null, "", `#${name}`);
  const section = document.getElementById(`panel-${name}`);
  if (section) requestAnimationFrame(() => resizeIn(section));
}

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

/** Run `step`; a failure is shown in the page's top banner as `what`. */
async function attempt(what, step) {
  try {
    await step();
  } catch (err) {
    showError(null, err, what);
  }
}

async function start() {
  on("tab", drawTab);  // before any panel subscribes: the tab is drawn first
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
  await attempt("loading the configurations", loadConstants);
  await Promise.all([
    ...PANELS.map((p) => loadPanel(p, `./panels/${p}.js`, document.getElementById(`panel-${p}`))),
    loadPanel("jobs", "./panels/jobs.js", document.getElementById("jobs")),
  ]);
  await attempt("loading trials", refreshTrials);
  await attempt("loading jobs", () => loadJobs({ startup: true }));
  document.body.dataset.ready = "true";
}

start();
