// Sweeps: where the linear model can stand in for the nonlinear one. A sine on one input
// over an amplitude x frequency grid (POST /api/jobs/sweep); heatmaps of RMSE, THD and fit
// per channel, with points that did not reach steady state or were flagged marked.

import { JobView } from "../jobview.js";
import { clearError, showError } from "../errors.js";
import { channelInfo, plot, purge } from "../plots.js";
import { configNames, inputsOf } from "../store.js";
import { download, el, field, fmt, gridInputs, replace, select } from "../ui.js";

/** The grid the form starts with for each configuration (the panel's choice, in N m and Hz). */
const DEFAULTS = {
  swing: { amp: { lo: 0.25, hi: 5, n: 6 }, freq: { lo: 0.1, hi: 1.5, n: 6 } },
  pendulum: { amp: { lo: 0.1, hi: 1, n: 6 }, freq: { lo: 0.2, hi: 1.5, n: 6 } },
  system: { amp: { lo: 0.25, hi: 4, n: 6 }, freq: { lo: 0.2, hi: 1.2, n: 6 } },
};

const METRICS = [
  { key: "rmse", short: "RMSE", label: "RMSE linear vs nonlinear", scale: "Viridis" },
  { key: "thd", short: "THD", label: "THD of the nonlinear response", scale: "Viridis" },
  { key: "fit", short: "fit", label: "fit of linear to nonlinear", scale: "Viridis", reverse: true },
];

let els = {};
let amp;
let freq;
let view;

function setGrid(g, values) {
  g.inputs.lo.value = String(values.lo);
  g.inputs.hi.value = String(values.hi);
  g.inputs.n.value = String(values.n);
}

function changeConfig() {
  const config = els.config.value;
  replace(els.input, el("option", { value: "" }, "default"),
    inputsOf(config).map((i) => el("option", { value: i }, i)));
  const grid = DEFAULTS[config];
  if (!grid) return;
  setGrid(amp, grid.amp);
  setGrid(freq, grid.freq);
}

function start() {
  clearError(els.errors);
  let body;
  try {
    body = { config: els.config.value, amplitudes: amp.read(), frequencies: freq.read() };
  } catch (err) {
    showError(els.errors, err, "sweep");
    return;
  }
  if (els.input.value) body.input = els.input.value;
  view.start(body);
}

function restoreForm(job) {
  const req = job.request || {};
  if (!req.config) return;
  els.config.value = req.config;
  changeConfig();
  els.input.value = req.input || "";
  if (req.amplitudes && !Array.isArray(req.amplitudes)) setGrid(amp, req.amplitudes);
  if (req.frequencies && !Array.isArray(req.frequencies)) setGrid(freq, req.frequencies);
}

function unitOf(result, metric, ch) {
  if (metric === "rmse") return result.units?.[`rmse.${ch}`] || channelInfo(ch).unit;
  return result.units?.[metric] || "%";
}

/** Markers for grid points that are not steady or carry flags (fell, spring, diverged). */
function markerTraces(result) {
  const A = result.amplitudes;
  const F = result.frequencies;
  const flagged = new Map();
  for (const f of result.flags || []) flagged.set(`${f.amplitude}|${f.frequency}`, f.flags);
  const notSteady = { x: [], y: [], text: [] };
  const flags = { x: [], y: [], text: [] };
  A.forEach((a, i) => F.forEach((f, j) => {
    const fl = flagged.get(`${a}|${f}`);
    if (fl && fl.length) {
      flags.x.push(f); flags.y.push(a); flags.text.push(fl.join(", "));
    } else if (result.steady && result.steady[i] && result.steady[i][j] === false) {
      notSteady.x.push(f); notSteady.y.push(a); notSteady.text.push("no steady state");
    }
  }));
  const out = [];
  if (notSteady.x.length) out.push({ type: "scatter", mode: "markers", name: "not steady",
    ...notSteady, marker: { symbol: "x-thin-open", size: 11, color: "#000000", line: { width: 2 } },
    hovertemplate: "f = %{x:.3g} Hz<br>A = %{y:.3g} N m<br>%{text}<extra></extra>" });
  if (flags.x.length) out.push({ type: "scatter", mode: "markers", name: "flagged",
    ...flags, marker: { symbol: "circle-open", size: 12, color: "#d62728", line: { width: 2 } },
    hovertemplate: "f = %{x:.3g} Hz<br>A = %{y:.3g} N m<br>%{text}<extra></extra>" });
  return out;
}

function clearResult() {
  for (const div of els.maps.querySelectorAll(".plot")) purge(div);
  replace(els.maps);
  replace(els.summary, el("p", { class: "muted" }, "No sweep yet."));
}

async function showResult(result, job) {
  const channels = result.info?.channels || Object.keys(result.rmse || {});
  const steady = (result.steady || []).flat();
  const nSteady = steady.filter(Boolean).length;
  replace(els.summary, el("p", {},
    `${result.config}, sine on ${result.input}: ${result.amplitudes.length} amplitudes × `,
    `${result.frequencies.length} frequencies; ${nSteady} of ${steady.length} points reached `,
    `steady state; ${(result.flags || []).length} flagged. ${fmt(result.elapsed_s, 3)} s (job ${job.id}).`),
  el("button", { type: "button", class: "secondary", onclick: () => download(
    `sweep-${job.id}.json`, JSON.stringify(result)) }, "Download JSON"));
  replace(els.maps);
  const markers = markerTraces(result);
  const draws = [];
  for (const m of METRICS) {
    for (const ch of channels) {
      const z = result[m.key]?.[ch];
      if (!z) continue;
      const unit = unitOf(result, m.key, ch);
      const div = el("div", { class: "plot", id: `sw-heat-${m.key}-${ch}`,
        "data-testid": "sweep-heatmap", "data-metric": m.key, "data-channel": ch });
      els.maps.append(div);  // every div is in the grid before any plot measures its cell
      const heat = { type: "heatmap", x: result.frequencies, y: result.amplitudes, z,
        colorscale: m.scale, reversescale: !!m.reverse, hoverongaps: false,
        colorbar: { title: { text: unit, side: "right" }, thickness: 14 },
        hovertemplate: `f = %{x:.3g} Hz<br>A = %{y:.3g} N m<br>${m.short} = `
          + `%{z:.4g} ${unit}<extra></extra>` };
      draws.push(() => plot(div, [heat, ...markers.map((t) => ({ ...t, showlegend: false }))], {
        title: { text: `${m.label}: ${channelInfo(ch).label}`, font: { size: 13 } },
        height: 320, margin: { l: 64, r: 16, t: 40, b: 48 },
        xaxis: { title: { text: "frequency, Hz" } },
        yaxis: { title: { text: "amplitude, N m" } },
      }));
    }
  }
  await Promise.all(draws.map((draw) => draw()));
  if (markers.length) {
    els.maps.append(el("p", { class: "muted small" },
      "× no steady state within the time limit; ○ flagged (fell, spring beyond 90°, diverged): ",
      "hover a marker for the flag. A fallen point has no metrics."));
  }
}

export function init(root) {
  els.config = select(configNames("pendulum"), "pendulum", { id: "sw-config",
    "data-testid": "sw-config", onchange: changeConfig });
  els.input = el("select", { id: "sw-input" });
  amp = gridInputs("sw-amp", "amplitude", DEFAULTS.pendulum.amp, "N m");
  freq = gridInputs("sw-freq", "frequency", DEFAULTS.pendulum.freq, "Hz");
  els.start = el("button", { type: "button", id: "sw-start", "data-testid": "sw-start",
    onclick: start }, "Run sweep");
  els.errors = el("div", { class: "error-slot" });
  els.summary = el("div", { id: "sw-summary" });
  els.maps = el("div", { class: "heatmaps", id: "sw-maps", "data-testid": "sw-maps" });
  view = new JobView({ kind: "sweep", prefix: "sw", tab: "sweeps", errorAnchor: els.errors,
    onResult: showResult, onClear: clearResult, onShow: restoreForm });
  replace(root,
    el("div", { class: "card", "data-error-scope": "" }, el("h2", {}, "Linear-validity sweep"),
      el("p", { class: "muted small" }, "A sine on one input, nonlinear and linear model run to ",
        "steady state at every grid point."),
      el("div", { class: "row" }, field("configuration", els.config), field("input", els.input)),
      el("div", { class: "row" }, amp.node, freq.node),
      el("div", { class: "row" }, els.start), view.node, els.errors),
    el("div", { class: "card" }, el("h2", {}, "Maps"), els.summary, els.maps));
  changeConfig();
  clearResult();
}
