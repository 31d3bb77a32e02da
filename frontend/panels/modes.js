// Modes and power: natural frequencies and damping ratios of the linearisation, Bode plots
// with the natural frequencies marked, and the generator-as-damper power map job.

import { api } from "../api.js";
import { clearError, showError } from "../errors.js";
import { JobView } from "../jobview.js";
import { channelInfo, plot, purge } from "../plots.js";
import { channelMeta, configNames } from "../store.js";
import { download, el, field, fmt, gridInputs, numberInput, readNumber, replace, select, table } from "../ui.js";

const PALETTE = ["#1f5fbf", "#e07020", "#2e7d32", "#8e44ad"];

let els = {};
let damp;
let freq;
let view;
let loadSeq = 0;

function modeLines(modes, subplots) {
  const shapes = [];
  const annotations = [];
  modes.forEach((m, k) => {
    for (const [xa, ya] of subplots) {
      shapes.push({ type: "line", xref: xa, yref: `${ya} domain`, x0: m.natural_frequency_hz,
        x1: m.natural_frequency_hz, y0: 0, y1: 1, line: { color: "#888", dash: "dot", width: 1 } });
    }
    annotations.push({ xref: subplots[0][0], yref: "paper", x: Math.log10(m.natural_frequency_hz),
      y: 1.0, yanchor: "bottom", xanchor: k % 2 ? "left" : "right", showarrow: false,
      font: { size: 10, color: "#555" },
      text: `mode ${k + 1}: ${fmt(m.natural_frequency_hz, 4)} Hz` });
  });
  return { shapes, annotations };
}

async function drawBode(config, fr) {
  const inputs = fr.inputs;
  const traces = [];
  const layout = { height: 560, grid: { rows: 2, columns: inputs.length, pattern: "independent" },
    margin: { t: 60 }, legend: { orientation: "h", y: -0.12 } };
  const subplots = [];
  inputs.forEach((inp, j) => {
    const magAx = j + 1;
    const phAx = inputs.length + j + 1;
    const sfx = (n) => (n === 1 ? "" : String(n));
    fr.outputs.forEach((out, o) => {
      const color = PALETTE[o % PALETTE.length];
      const name = `${channelInfo(out).label}`;
      traces.push({ type: "scatter", mode: "lines", name, legendgroup: out, showlegend: j === 0,
        x: fr.frequency_hz, y: fr.magnitude.map((row) => row[o][j]), line: { color },
        xaxis: `x${sfx(magAx)}`, yaxis: `y${sfx(magAx)}`,
        hovertemplate: `%{x:.3g} Hz: %{y:.3g} ${channelMeta(out)?.unit || ""}/(N m)<extra>${name} from ${inp}</extra>` });
      traces.push({ type: "scatter", mode: "lines", name, legendgroup: out, showlegend: false,
        x: fr.frequency_hz, y: fr.phase_deg.map((row) => row[o][j]), line: { color },
        xaxis: `x${sfx(phAx)}`, yaxis: `y${sfx(phAx)}`,
        hovertemplate: `%{x:.3g} Hz: %{y:.1f}°<extra>${name} from ${inp}</extra>` });
    });
    layout[`xaxis${sfx(magAx)}`] = { type: "log", matches: `x${sfx(phAx)}`, showticklabels: false };
    layout[`xaxis${sfx(phAx)}`] = { type: "log", title: { text: "frequency, Hz" } };
    layout[`yaxis${sfx(magAx)}`] = { type: "log", title: { text: `|H| from ${inp}, per N m` } };
    layout[`yaxis${sfx(phAx)}`] = { title: { text: "phase, deg" } };
    subplots.push([`x${sfx(magAx)}`, `y${sfx(magAx)}`], [`x${sfx(phAx)}`, `y${sfx(phAx)}`]);
  });
  const marks = modeLines(fr.modes || [], subplots);
  layout.shapes = marks.shapes;
  layout.annotations = marks.annotations;
  layout.title = { text: `Frequency response of the ${config} linearisation`, font: { size: 14 } };
  await plot(els.bode, traces, layout);
  els.bode.dataset.drawn = "true";
}

async function loadModes() {
  const config = els.config.value;
  const seq = ++loadSeq;
  clearError(els.modesErr);
  replace(els.modes, el("p", { class: "muted" }, "loading…"));
  try {
    const [m, fr] = await Promise.all([api.get(`/api/modes/${config}`),
      api.get(`/api/frequency-response/${config}?fmin=0.05&fmax=3&n=300`)]);
    if (seq !== loadSeq) return;
    replace(els.modes, table([
      { key: "k", label: "mode" },
      { key: "natural_frequency_hz", label: "natural frequency, Hz", format: (v) => fmt(v, 5) },
      { key: "damped_frequency_hz", label: "damped frequency, Hz", format: (v) => fmt(v, 5) },
      { key: "damping_ratio", label: "damping ratio", format: (v) => fmt(v, 4) },
      { key: "stable", label: "stable", format: (v) => (v ? "yes" : "no") },
    ], m.modes.map((x, i) => ({ ...x, k: i + 1 })), { id: "modes-table", "data-testid": "modes-table" }),
    el("p", { class: "muted small" }, "Rest state: ", Object.entries(m.equilibrium || {})
      .filter(([k]) => k.startsWith("theta"))
      .map(([k, v]) => `${channelInfo(k).label} ${fmt(v * 180 / Math.PI, 4)} deg`).join(", ")));
    await drawBode(config, fr);
  } catch (err) {
    if (seq === loadSeq) {
      replace(els.modes);
      showError(els.modesErr, err, "modes");
    }
  }
}

function startPower() {
  clearError(els.powerErr);
  let body;
  try {
    body = { config: "system", dampings: damp.read(), frequencies: freq.read(),
      amplitude: readNumber(els.amplitude, "amplitude") };
  } catch (err) {
    showError(els.powerErr, err, "power map");
    return;
  }
  view.start(body);
}

function restorePower(job) {
  const r = job.request || {};
  for (const [g, spec] of [[damp, r.dampings], [freq, r.frequencies]]) {
    if (spec && !Array.isArray(spec)) {
      g.inputs.lo.value = String(spec.lo); g.inputs.hi.value = String(spec.hi);
      g.inputs.n.value = String(spec.n);
    }
  }
  if (r.amplitude != null) els.amplitude.value = String(r.amplitude);
}

function clearPower() {
  purge(els.powerPlot);
  replace(els.powerNote);
}

/** The axis range covering every heatmap cell (the linear optimum may lie off the grid). */
function cellRange(values) {
  if (!values || !values.length) return undefined;
  const lo = Math.min(...values);
  const hi = Math.max(...values);
  const half = values.length > 1 ? (hi - lo) / (values.length - 1) / 2 : Math.abs(lo) / 2 || 0.5;
  return [lo - half, hi + half];
}

async function showPower(result, job) {
  const traces = [{ type: "heatmap", x: result.frequencies, y: result.dampings, z: result.power_w,
    colorscale: "Viridis", hoverongaps: false, colorbar: { title: { text: "W", side: "right" } },
    hovertemplate: "f = %{x:.3g} Hz<br>c = %{y:.3g} N m s/rad<br>P = %{z:.4g} W<extra></extra>" }];
  if (result.best_damping) traces.push({ type: "scatter", mode: "markers+lines", name: "best on the grid",
    x: result.frequencies, y: result.best_damping, marker: { color: "#fff", size: 7,
      line: { color: "#000", width: 1 } }, line: { color: "#fff", width: 1 } });
  if (result.linear_optimum?.damping) traces.push({ type: "scatter", mode: "lines",
    name: "linear-model optimum", x: result.frequencies, y: result.linear_optimum.damping,
    line: { color: "#e07020", dash: "dash", width: 2 } });
  await plot(els.powerPlot, traces, {
    title: { text: `Mean absorbed power, sine of ${fmt(result.amplitude)} N m on the swing`,
      font: { size: 13 } },
    height: 420, xaxis: { title: { text: "frequency, Hz" } },
    yaxis: { title: { text: "generator damping c, N m s/rad" }, range: cellRange(result.dampings) },
    legend: { orientation: "h", y: -0.2 },
  });
  els.powerPlot.dataset.drawn = "true";
  replace(els.powerNote, `job ${job.id}`, result.diverged ? `; ${result.diverged} runs diverged` : "",
    " ", el("button", { type: "button", class: "secondary", onclick: () => download(
      `power-${job.id}.json`, JSON.stringify(result)) }, "Download JSON"));
}

export function init(root) {
  els.config = select(configNames("system"), "system", { id: "modes-config",
    "data-testid": "modes-config", onchange: loadModes });
  els.modes = el("div", { id: "modes-list", class: "table-wrap" });
  els.modesErr = el("div", { class: "error-slot" });
  els.bode = el("div", { class: "plot", id: "bode-plot", "data-testid": "bode-plot" });
  damp = gridInputs("pw-damp", "damping", { lo: 0.01, hi: 0.5, n: 8 }, "N m s/rad");
  freq = gridInputs("pw-freq", "frequency", { lo: 0.4, hi: 0.9, n: 8 }, "Hz");
  els.amplitude = numberInput(2, { id: "pw-amplitude" });
  els.powerErr = el("div", { class: "error-slot" });
  els.powerPlot = el("div", { class: "plot", id: "power-plot", "data-testid": "power-plot" });
  els.powerNote = el("p", { class: "muted small" });
  view = new JobView({ kind: "power", prefix: "pw", tab: "modes", errorAnchor: els.powerErr,
    onResult: showPower, onClear: clearPower, onShow: restorePower });
  replace(root,
    el("div", { class: "card" }, el("h2", {}, "Modes of the linearisation"),
      el("div", { class: "row" }, field("configuration", els.config)), els.modesErr, els.modes,
      els.bode),
    el("div", { class: "card", "data-error-scope": "" }, el("h2", {}, "Power map (system)"),
      el("p", { class: "muted small" }, "The generator as a damper, τ_gen = −c ω_rel, the swing ",
        "driven by a sine; mean absorbed power P = N_1 c ω_rel² over damping × frequency."),
      el("div", { class: "row" }, damp.node, freq.node, field("amplitude, N m", els.amplitude)),
      el("div", { class: "row" }, el("button", { type: "button", id: "pw-start",
        "data-testid": "pw-start", onclick: startPower }, "Run power map")),
      view.node, els.powerErr, els.powerPlot, els.powerNote));
  loadModes();
}
