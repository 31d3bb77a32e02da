// Simulate: a configuration, the model variant(s), edited parameters, and a stored trial or
// a signal; overlays of measured vs nonlinear vs linear per channel (the paper's Figures 6,
// 9, 12), the fit % / RMSE table, and "show in 3D".

import { describeError } from "../api.js";
import { clearError, showError } from "../errors.js";
import { ParamTable } from "../params.js";
import { drawOverlay, sceneTrajectory, scoresTable, simulateVariants } from "../simulation.js";
import { addTrajectory, configNames, inputsOf, on, showIn3d, trialsOf, variantNames } from "../store.js";
import { el, field, numberInput, readNumber, replace, select } from "../ui.js";

let els = {};
let params;
let last = null;

function fillTrials() {
  const config = els.config.value;
  const keep = els.trial.value;
  const trials = trialsOf(config);
  replace(els.trial, trials.length
    ? trials.map((t) => el("option", { value: t.id, selected: t.id === keep },
      `${t.name} (${t.n} samples)`))
    : el("option", { value: "" }, `no ${config} trials stored`));
  if (!trials.length && els.srcTrial.checked) els.srcSignal.checked = true;
  if (trials.length && !els.userPickedSource) els.srcTrial.checked = true;
  syncSource();
}

function syncSource(ev) {
  if (ev?.target?.name === "sim-source") els.userPickedSource = true;
  const useTrial = els.srcTrial.checked;
  els.trialRow.hidden = !useTrial;
  els.signalRow.hidden = useTrial;
  const kind = els.kind.value;
  els.ampField.hidden = kind !== "sine";
  els.freqField.hidden = kind !== "sine";
  els.rmsField.hidden = kind === "sine";
  els.seedField.hidden = kind === "sine";
}

async function changeConfig() {
  const config = els.config.value;
  replace(els.input, inputsOf(config).map((i) => el("option", { value: i }, i)));
  fillTrials();
  try {
    await params.load(config);
  } catch (err) {
    showError(els.runBtn, err, "parameters");
  }
}

function readSignal() {
  const sig = { kind: els.kind.value, input: els.input.value,
    duration: readNumber(els.duration, "duration") };
  if (sig.kind === "sine") {
    sig.amplitude = readNumber(els.amplitude, "amplitude");
    sig.frequency = readNumber(els.frequency, "frequency");
  } else {
    sig.rms = readNumber(els.rms, "rms");
    sig.seed = Math.round(readNumber(els.seed, "seed"));
  }
  return sig;
}

async function run() {
  clearError(els.runBtn);
  const config = els.config.value;
  const body = { config };
  let title;
  try {
    body.params = params.changed();
    body.bounds = params.bounds();
    if (els.srcTrial.checked) {
      if (!els.trial.value) throw new Error(`no ${config} trial chosen: upload one or use a signal`);
      body.trial_id = els.trial.value;
      title = `trial ${els.trial.selectedOptions[0].textContent}`;
    } else {
      body.signal = readSignal();
      const s = body.signal;
      title = s.kind === "sine" ? `sine ${s.amplitude} N m at ${s.frequency} Hz on ${s.input}`
        : `${s.kind} on ${s.input}`;
    }
  } catch (err) {
    showError(els.runBtn, err, "simulate");
    return;
  }
  const variant = els.variant.value;
  const variants = variant === "both" ? variantNames() : [variant];
  els.runBtn.disabled = true;
  replace(els.status, `simulating ${variants.join(" and ")}…`);
  try {
    const { results, errors } = await simulateVariants(body, variants);
    const failed = Object.entries(errors).map(([v, err]) => [v, describeError(err)]);
    if (failed.length) {
      const same = failed.every(([, m]) => m === failed[0][1]);
      showError(els.runBtn, same ? failed[0][1] : failed.map(([v, m]) => `${v}: ${m}`).join("; "),
        same ? `${failed.map(([v]) => v).join(" and ")} model` : "simulate");
    }
    if (!Object.keys(results).length) {
      replace(els.status);
      return;
    }
    last = { config, results, title, params: params.values() };
    const diverged = Object.entries(results).filter(([, r]) => r.diverged).map(([v]) => v);
    replace(els.status, `${config}, ${title}: ${Object.values(results)[0].samples} samples`,
      Object.values(results)[0].decimate > 1 ? `, every ${Object.values(results)[0].decimate}th shown` : "",
      diverged.length ? ` — the ${diverged.join(", ")} model diverged` : "");
    replace(els.scores, scoresTable(config, results, { id: "sim-scores-table",
      "data-testid": "sim-scores-table" }));
    await drawOverlay(els.plot, config, results, title);
    els.plot.dataset.drawn = "true";
    addTrajectory("simulate", { label: `Simulate: ${config}, ${title}`,
      scene: sceneTrajectory(config, results, last.params, title) });
    els.show3d.disabled = false;
  } catch (err) {
    showError(els.runBtn, err, "simulate");
  } finally {
    els.runBtn.disabled = false;
  }
}

async function show3d() {
  clearError(els.show3d);
  try {
    const r = await showIn3d("simulate");
    replace(els.status3d, `sent to the 3D view (${r.frames} frames): open the 3D view tab`);
  } catch (err) {
    showError(els.show3d, err, "3D view");
  }
}

export function init(root) {
  els.config = select(configNames("pendulum"), "pendulum", { id: "sim-config",
    "data-testid": "sim-config", onchange: changeConfig });
  const variants = variantNames();
  els.variant = select([["both", variants.join(" and ")], ...variants.map((v) => [v, v])],
    "both", { id: "sim-variant", "data-testid": "sim-variant" });
  els.srcTrial = el("input", { type: "radio", name: "sim-source", id: "sim-source-trial",
    checked: true, onchange: syncSource });
  els.srcSignal = el("input", { type: "radio", name: "sim-source", id: "sim-source-signal",
    onchange: syncSource });
  els.trial = el("select", { id: "sim-trial", "data-testid": "sim-trial" });
  els.kind = select([["sine", "sine"], ["multisine", "pink multisine"], ["noise",
    "band-passed noise"]], "sine", { id: "sim-signal-kind", onchange: syncSource });
  els.input = el("select", { id: "sim-signal-input" });
  els.amplitude = numberInput(1, { id: "sim-amplitude" });
  els.frequency = numberInput(0.5, { id: "sim-frequency" });
  els.rms = numberInput(0.4, { id: "sim-rms" });
  els.seed = numberInput(1, { id: "sim-seed", step: 1 });
  els.duration = numberInput(30, { id: "sim-duration" });
  els.ampField = field("amplitude, N m", els.amplitude);
  els.freqField = field("frequency, Hz", els.frequency);
  els.rmsField = field("rms, N m", els.rms);
  els.seedField = field("seed", els.seed);
  els.trialRow = el("div", { class: "row" }, field("stored trial", els.trial));
  els.signalRow = el("div", { class: "row" }, field("signal", els.kind),
    field("input", els.input), els.ampField, els.freqField, els.rmsField, els.seedField,
    field("duration, s", els.duration));
  params = new ParamTable("sim");
  els.runBtn = el("button", { type: "button", id: "sim-run", "data-testid": "sim-run",
    onclick: run }, "Simulate");
  els.show3d = el("button", { type: "button", class: "secondary", id: "sim-show3d",
    "data-testid": "sim-show3d", disabled: true, onclick: show3d }, "Show in 3D");
  els.status = el("p", { class: "muted", id: "sim-status" });
  els.status3d = el("p", { class: "muted small", id: "sim-status3d" });
  els.scores = el("div", { id: "sim-scores", class: "table-wrap" });
  els.plot = el("div", { class: "plot", id: "sim-plot", "data-testid": "sim-plot" });

  replace(root,
    el("div", { class: "card", "data-error-scope": "" }, el("h2", {}, "Simulate"),
      el("div", { class: "row" }, field("configuration", els.config), field("model", els.variant),
        el("span", { class: "field" }, el("span", {}, "drive with"), el("span", {},
          el("label", {}, els.srcTrial, " a stored trial"), " ",
          el("label", {}, els.srcSignal, " a signal")))),
      els.trialRow, els.signalRow,
      el("details", { id: "sim-params-box" }, el("summary", {}, "Parameters (changed values and bounds are sent)"),
        params.node, el("button", { type: "button", class: "secondary", onclick: () => params.reset() },
          "Reset to defaults")),
      el("div", { class: "row" }, els.runBtn, els.show3d), el("div", { class: "error-slot" }),
      els.status, els.status3d),
    el("div", { class: "card" }, el("h2", {}, "Fit and RMSE"), els.scores,
      el("h2", {}, "Trajectories"), els.plot));
  on("trials", fillTrials);
  changeConfig();
}
