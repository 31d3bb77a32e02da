// Identify: training and validation trials, free parameters, the job with progress and
// cancel; the result as the paper's Table A.1 (parameters), Tables A.2/A.3 (fit), the
// warnings, and the validation trial simulated with the estimates.

import { clearError, showError } from "../errors.js";
import { JobView } from "../jobview.js";
import { channelInfo } from "../plots.js";
import { drawOverlay, sceneTrajectory, scoresTable, simulateVariants } from "../simulation.js";
import { addTrajectory, configNames, paramsInfo, showIn3d, trialName, variantNames } from "../store.js";
import { TrialPicker } from "../trialpick.js";
import { checkList, download, el, field, fmt, replace, select, table } from "../ui.js";

let els = {};
let train;
let validate;
let free = null;
let view;

async function changeConfig() {
  const config = els.config.value;
  train.setConfig(config);
  validate.setConfig(config);
  replace(els.free, el("p", { class: "muted" }, "loading…"));
  try {
    const info = await paramsInfo(config);
    if (els.config.value !== config) return;
    const items = info.parameters.filter((p) => p.estimable).map((p) => ({ value: p.name,
      label: `${p.name} (${p.unit})`, title: p.description }));
    free = checkList(items, { name: "id-free", checked: () => true, testid: "id-free-list" });
    replace(els.free, free.node, el("div", {},
      el("button", { type: "button", class: "link", onclick: () => free.setAll(true) }, "all"),
      el("button", { type: "button", class: "link", onclick: () => free.setAll(false) }, "none")));
  } catch (err) {
    showError(els.start, err, "parameters");
  }
}

function start() {
  clearError(els.start);
  const config = els.config.value;
  const body = { config, train: train.values(), validate: validate.values() };
  if (!body.train.length) {
    showError(els.start, "tick at least one training trial", "identify");
    return;
  }
  const names = free ? free.values() : [];
  if (free && !names.length) {
    showError(els.start, "tick at least one free parameter", "identify");
    return;
  }
  if (free && names.length < free.boxes.length) body.free = names;
  view.start(body);
}

const interval = (v) => (Array.isArray(v) ? `[${fmt(v[0])}, ${fmt(v[1])}]` : "—");

function paramTable(rows) {
  return table([
    { key: "name", label: "parameter", format: (v, r) => el("span", { title: r.description }, v) },
    { key: "unit", label: "unit" },
    { key: "initial", label: "initial" },
    { key: "min", label: "min" },
    { key: "max", label: "max" },
    { key: "estimate", label: "estimate" },
    { key: "deviation_percent", label: "deviation, %", format: (v) => fmt(v, 3) },
    { key: "stderr", label: "std. error" },
    { key: "ci95", label: "95 % interval", format: interval },
    { key: "free", label: "status", format: (v, r) => (!v ? "held"
      : r.identifiable === false ? "free, not identifiable" : "free") },
  ], rows.map((r) => ({ ...r, _attrs: { "data-param": r.name } })),
  { id: "id-param-table", "data-testid": "identify-param-table" });
}

/** Tables A.2 / A.3: one row per trial and channel, nonlinear and linear. */
function fitTable(fitPart, rmsePart, id) {
  const rows = [];
  fitPart.forEach((entry, i) => {
    const rm = rmsePart?.[i] || {};
    const channels = Object.keys(entry.nonlinear || entry.linear || {});
    for (const ch of channels) {
      const unit = channelInfo(ch).unit;
      rows.push({ trial: entry.trial, output: channelInfo(ch).label,
        nl_fit: entry.nonlinear?.[ch], li_fit: entry.linear?.[ch],
        nl_rmse: rm.nonlinear?.[ch] != null ? `${fmt(rm.nonlinear[ch])} ${unit}` : "—",
        li_rmse: rm.linear?.[ch] != null ? `${fmt(rm.linear[ch])} ${unit}` : "—" });
    }
    if (!channels.length) rows.push({ trial: entry.trial, output: "simulation diverged" });
  });
  if (!rows.length) return el("p", { class: "muted", id }, "none");
  return table([
    { key: "trial", label: "trial" },
    { key: "output", label: "output" },
    { key: "nl_fit", label: "nonlinear fit, %", format: (v) => fmt(v) },
    { key: "li_fit", label: "linear fit, %", format: (v) => fmt(v) },
    { key: "nl_rmse", label: "nonlinear RMSE" },
    { key: "li_rmse", label: "linear RMSE" },
  ], rows, { id, "data-testid": id });
}

async function restoreForm(job) {
  const req = job.request || {};
  if (!req.config) return;
  if (els.config.value !== req.config) {
    els.config.value = req.config;
    await changeConfig();
  }
  train.set(req.train || []);
  validate.set(req.validate || []);
  if (free && req.free) for (const b of free.boxes) b.checked = req.free.includes(b.value);
}

function clearResult() {
  replace(els.results, el("p", { class: "muted" }, "No result yet."));
}

async function showResult(result, job) {
  const warnings = result.warnings || [];
  const combos = result.combinations || {};
  const overlayDiv = el("div", { class: "plot", id: "id-overlay", "data-testid": "id-overlay" });
  const overlayScores = el("div", { class: "table-wrap", id: "id-overlay-scores" });
  const overlayErr = el("div", { class: "error-slot" });
  const btn3d = el("button", { type: "button", class: "secondary", id: "id-show3d",
    disabled: true, onclick: () => showIn3d("identify").catch((e) => showError(overlayErr, e,
      "3D view")) }, "Show in 3D");
  replace(els.results,
    el("div", { class: "row" }, el("p", { class: "muted" },
      `${result.config}: ${result.method || ""} — ${result.iterations ?? "?"} iterations, `,
      `${result.simulations ?? "?"} simulations, ${fmt(result.elapsed_s, 3)} s (job ${job.id})`),
    el("button", { type: "button", class: "secondary", onclick: () => download(
      `identify-${job.id}.json`, JSON.stringify(result, null, 1)) }, "Download JSON")),
    el("h3", {}, "Parameters (Table A.1)"), el("div", { class: "table-wrap" }, paramTable(result.table || [])),
    Object.keys(combos).length ? el("p", { class: "small" }, "What the equations see: ",
      Object.entries(combos).map(([k, v]) => (typeof v === "number" ? `${k} = ${fmt(v)}`
        : `${k} = ${fmt(v.estimate)} ± ${fmt(v.stderr)} (start ${fmt(v.initial)})`
          + (v.note ? `, ${v.note}` : "") + (v.identifiable === false ? ", not identified" : "")))
        .join("; ")) : null,
    el("h3", {}, "Warnings"),
    warnings.length ? el("div", { class: "warnings", id: "id-warnings" },
      el("ul", {}, warnings.map((w) => el("li", {}, w))))
      : el("div", { class: "warnings none", id: "id-warnings" }, "no warnings"),
    el("h3", {}, "Fit on the training trials (Table A.2)"),
    el("div", { class: "table-wrap" }, fitTable(result.fit?.train || [], result.rmse?.train, "id-fit-train")),
    el("h3", {}, "Fit on the validation trials (Table A.3)"),
    el("div", { class: "table-wrap" }, fitTable(result.fit?.validation || [], result.rmse?.validation,
      "id-fit-validation")),
    result.score_policy ? el("p", { class: "muted small" }, result.score_policy) : null,
    el("h3", {}, "Validation trial simulated with the estimates"), overlayErr, overlayScores,
    overlayDiv, btn3d);
  const req = job.request || {};
  const tid = (req.validate && req.validate[0]) || (req.train && req.train[0]);
  if (!tid) return;
  const title = `${trialName(tid)} with the estimates`;
  const { results, errors } = await simulateVariants({ config: result.config, trial_id: tid,
    params: result.estimates }, variantNames());
  for (const [v, err] of Object.entries(errors)) showError(overlayErr, err, `${v} model`);
  if (!Object.keys(results).length) return;
  replace(overlayScores, scoresTable(result.config, results));
  await drawOverlay(overlayDiv, result.config, results, title);
  overlayDiv.dataset.drawn = "true";
  addTrajectory("identify", { label: `Identify: ${title}`, scene: sceneTrajectory(
    result.config, results, result.estimates, title) });
  btn3d.disabled = false;
}

export function init(root) {
  els.config = select(configNames("pendulum"), "pendulum", { id: "id-config",
    "data-testid": "id-config", onchange: changeConfig });
  train = new TrialPicker("id-train", "training trials");
  validate = new TrialPicker("id-validate", "validation trials (scored, not fitted)");
  els.free = el("div", { id: "id-free" });
  els.start = el("button", { type: "button", id: "id-start", "data-testid": "id-start",
    onclick: start }, "Identify");
  els.results = el("div", { id: "id-results", "data-testid": "id-results" });
  const errSlot = el("div", { class: "error-slot" });
  view = new JobView({ kind: "identify", prefix: "id", tab: "identify", errorAnchor: errSlot,
    onResult: showResult, onClear: clearResult, onShow: restoreForm });
  replace(root,
    el("div", { class: "card", "data-error-scope": "" }, el("h2", {}, "Identify parameters"),
      el("div", { class: "row" }, field("configuration", els.config)),
      el("div", { class: "cols" }, train.node, validate.node,
        el("div", {}, el("div", { class: "muted small" }, "free parameters"), els.free)),
      el("div", { class: "row" }, els.start), view.node, errSlot),
    el("div", { class: "card" }, el("h2", {}, "Result"), els.results));
  clearResult();
  changeConfig();
}
