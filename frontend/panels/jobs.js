// The Jobs list (side bar): every job on the server, newest first, with live progress.
// Clicking a job opens it in its panel (progress while it runs, the result when done);
// running jobs can be cancelled, failed or cancelled ones resubmitted.

import { api, cancelJob, TERMINAL } from "../api.js";
import { showError } from "../errors.js";
import { jobKindHandler, jobs, loadJobs, on, openJob, trackJob } from "../store.js";
import { ago, el, replace } from "../ui.js";

let els = {};
const items = new Map();

function summary(job) {
  const r = job.request || {};
  const parts = [r.config];
  if (job.kind === "identify" || job.kind === "gap") {
    parts.push(`${(r.train || []).length} train, ${(r.validate || []).length} validation`);
  }
  if (job.kind === "sweep" || job.kind === "power") {
    const g = (s) => (Array.isArray(s) ? s.length : s?.n);
    const a = job.kind === "sweep" ? r.amplitudes : r.dampings;
    parts.push(`${g(a)} × ${g(r.frequencies)} grid`);
  }
  return parts.filter(Boolean).join(", ");
}

function actions(job) {
  const out = [];
  if (!TERMINAL.includes(job.status)) {
    out.push(el("button", { type: "button", class: "link", "data-action": "cancel",
      onclick: (ev) => {
        ev.stopPropagation();
        cancelJob(job.id).then((j) => trackJob(j)).catch((err) => showError(els.errors, err, "cancel"));
      } }, "cancel"));
  } else if (job.status !== "succeeded") {
    out.push(el("button", { type: "button", class: "link", "data-action": "resubmit",
      onclick: async (ev) => {
        ev.stopPropagation();
        try {
          const j = await api.post(`/api/jobs/${job.id}/resubmit`);
          trackJob(j).catch(() => {});
          openJob(j);
        } catch (err) {
          showError(els.errors, err, "resubmit");
        }
      } }, "resubmit"));
  }
  return out;
}

function renderItem(job) {
  const pct = Math.round(100 * (job.progress || 0));
  const openable = !!jobKindHandler(job.kind);
  const node = el("li", { class: "job-item", "data-job-id": job.id, "data-status": job.status,
    "data-kind": job.kind, "data-testid": "job-item", title: openable
      ? "open in its panel" : "no panel shows this kind of job", tabindex: 0,
    onclick: () => openJob(job), onkeydown: (ev) => { if (ev.key === "Enter") openJob(job); } },
  el("span", { class: "kind" }, job.kind), " ",
  el("span", { class: `st ${job.status}` }, job.status === "running" ? `${pct} %` : job.status),
  el("div", { class: "muted" }, summary(job)),
  el("div", { class: "muted small" }, job.message && job.message !== job.status ? job.message : "",
    job.created ? ` · ${ago(job.created)}` : ""),
  job.status === "running" || job.status === "queued"
    ? el("div", { class: "mini" }, el("div", { style: { width: `${pct}%` } })) : null,
  el("div", { class: "actions" }, actions(job)));
  return node;
}

function upsert(job) {
  const node = renderItem(job);
  const old = items.get(job.id);
  if (old) {
    old.replaceWith(node);
  } else {
    els.empty.hidden = true;
    els.list.prepend(node);
  }
  items.set(job.id, node);
}

function renderAll() {
  replace(els.list);
  items.clear();
  const all = jobs().sort((a, b) => (a.created || 0) - (b.created || 0));
  for (const job of all) upsert(job);
  els.empty.hidden = all.length > 0;
}

async function refresh() {
  try {
    await loadJobs();  // the store says "jobs", which redraws the list
  } catch (err) {
    showError(els.errors, err, "jobs");
  }
}

export function init(root) {
  els.list = el("ul", { class: "job-list", id: "jobs-list", "data-testid": "jobs-list" });
  els.empty = el("p", { class: "muted small" }, "No jobs yet. Identify, sweep, gap and power runs show here.");
  els.errors = el("div", { class: "error-slot" });
  replace(root, el("div", { class: "card" }, el("div", { class: "row" }, el("h2", {}, "Jobs"),
    el("button", { type: "button", class: "link", id: "jobs-refresh", onclick: refresh }, "refresh")),
  els.errors, els.empty, els.list));
  on("job", upsert);
  on("jobs-loaded", renderAll);
  on("jobs", renderAll);
  // keep the "x s ago" fresh without refetching
  setInterval(() => { for (const job of jobs()) if (items.has(job.id)) upsert(job); }, 30000);
}
