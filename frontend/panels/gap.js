// Gap: the sim-to-real gap diagnosis (POST /api/jobs/gap). The verdict, where the model
// misses (frequency bands and motion regimes as bar charts), the ranked candidate effects,
// and how far the gap shrinks on validation data.

import { clearError, showError } from "../errors.js";
import { JobView } from "../jobview.js";
import { channelInfo, plot, purge } from "../plots.js";
import { configNames } from "../store.js";
import { TrialPicker } from "../trialpick.js";
import { download, el, field, fmt, replace, select, table } from "../ui.js";

const PALETTE = ["#1f5fbf", "#e07020", "#2e7d32", "#8e44ad"];

let els = {};
let train;
let validate;
let view;

function changeConfig() {
  train.setConfig(els.config.value);
  validate.setConfig(els.config.value);
}

function start() {
  clearError(els.errors);
  const body = { config: els.config.value, train: train.values(), validate: validate.values() };
  if (!body.train.length || !body.validate.length) {
    showError(els.errors, "tick at least one training and one validation trial", "gap");
    return;
  }
  const effects = els.effects.value.split(",").map((s) => s.trim()).filter(Boolean);
  if (effects.length) body.effects = effects;
  body.discover = els.discover.value;
  view.start(body);
}

function restoreForm(job) {
  const req = job.request || {};
  if (!req.config) return;
  els.config.value = req.config;
  changeConfig();
  train.set(req.train || []);
  validate.set(req.validate || []);
  els.effects.value = (req.effects || []).join(", ");
  els.discover.value = req.discover || "auto";
}

const bandLabel = (b) => `${fmt(b.lo, 3)}–${fmt(b.hi, 3)} Hz`;

/** Grouped bars of energy_share and excess, one colour per channel. */
function barChart(div, items, labelOf, title) {
  const channels = [...new Set(items.map((b) => b.channel))];
  const traces = [];
  channels.forEach((ch, k) => {
    const mine = items.filter((b) => b.channel === ch);
    const x = mine.map(labelOf);
    const text = mine.map((b) => (b.significant ? "significant" : "within the floor"));
    const color = PALETTE[k % PALETTE.length];
    traces.push({ type: "bar", name: channelInfo(ch).label, legendgroup: ch, x,
      y: mine.map((b) => b.energy_share), text, textposition: "none",
      marker: { color, line: { color: "#000", width: mine.map((b) => (b.significant ? 2 : 0)) } },
      hovertemplate: "%{x}<br>energy share %{y:.3f}<br>%{text}<extra>%{fullData.name}</extra>" });
    traces.push({ type: "bar", name: channelInfo(ch).label, legendgroup: ch, showlegend: false,
      x, y: mine.map((b) => b.excess), text, textposition: "none", xaxis: "x2", yaxis: "y2",
      marker: { color, line: { color: "#000", width: mine.map((b) => (b.significant ? 2 : 0)) } },
      hovertemplate: "%{x}<br>excess over the floor %{y:.3g}<br>%{text}<extra>%{fullData.name}</extra>" });
  });
  return plot(div, traces, {
    title: { text: title, font: { size: 13 } }, barmode: "group", height: 460,
    grid: { rows: 2, columns: 1, pattern: "independent" },
    yaxis: { title: { text: "energy share" } },
    yaxis2: { title: { text: "excess (residual / floor)" } },
    xaxis: { matches: "x2", showticklabels: false }, xaxis2: { automargin: true },
    shapes: [{ type: "line", xref: "x2 domain", x0: 0, x1: 1, yref: "y2", y0: 1, y1: 1,
      line: { color: "#888", dash: "dot", width: 1 } }],
    margin: { b: 90 },
  });
}

function paramsText(p) {
  if (!p) return "—";
  return Object.entries(p).map(([k, v]) => `${k} = ${fmt(v)}`).join(", ");
}

function fitText(f) {
  if (!f) return "—";
  return Object.entries(f).map(([ch, v]) => `${channelInfo(ch).label} ${fmt(v)} %`).join("; ");
}

function clearResult() {
  for (const div of els.results.querySelectorAll(".plot")) purge(div);
  replace(els.results, el("p", { class: "muted" }, "No diagnosis yet."));
}

function shrinkSection(shrink, channels) {
  const ev = Object.fromEntries((shrink.evidence || []).map((r) => [r.channel, r]));
  return el("div", {},
    el("h3", {}, "Per-channel evidence and how far the gap shrinks (validation)"),
    el("p", { class: "small", id: "gap-evidence", "data-testid": "gap-evidence" },
      "Each channel is weighed by its own noise floor. Evidence carried by: ",
      el("strong", {}, shrink.evidence_channel ? channelInfo(shrink.evidence_channel).label
        : "no channel")),
    el("div", { class: "table-wrap" }, table([
      { key: "channel", label: "output" },
      { key: "ratio", label: "residual / floor", format: (x) => fmt(x, 3) },
      { key: "share", label: "share of gap, %", format: (x) => fmt(x, 3) },
      { key: "before", label: "fit before" },
      { key: "after", label: "fit after" },
      { key: "ceiling", label: "noise ceiling" },
      { key: "closure", label: "its gap closed, %", format: (x) => fmt(x, 3) },
    ], channels.map((ch) => ({ channel: channelInfo(ch).label, ratio: ev[ch]?.ratio_to_floor,
      share: ev[ch] ? 100 * ev[ch].share_of_gap : null, before: shrink.fit_before[ch],
      after: shrink.fit_after?.[ch], ceiling: shrink.fit_ceiling?.[ch],
      closure: shrink.closure_per_channel_pct?.[ch] })), { id: "gap-shrink" })),
    el("p", {}, `Share of the noise-weighted gap closed: ${fmt(shrink.closure_pct, 3)} %; gap `,
      shrink.gap_significant ? "significant" : "not significant",
      shrink.residual_to_floor != null ? ` (residual / noise floor ${fmt(shrink.residual_to_floor, 3)})` : ""));
}

function stabilitySection(st) {
  if (!st) return null;
  const rows = st.rows || [];
  const skipped = st.skipped || [];
  return el("div", { id: "gap-stability-section", "data-testid": "gap-stability-section" },
    el("h3", {}, "Parameter stability within each trial"),
    el("p", { class: "small" }, st.summary || ""),
    rows.length ? el("div", { class: "table-wrap" }, table([
      { key: "trial", label: "trial" },
      { key: "param", label: "parameter" },
      { key: "change_pct", label: "change over the trial, %", format: (x) => fmt(x, 3) },
      { key: "p_value", label: "p-value", format: (x) => fmt(x, 2) },
      { key: "drifts", label: "drifts", format: (x) => (x ? "yes" : "no") },
    ], rows, { id: "gap-stability", "data-testid": "gap-stability" })) : null,
    skipped.length ? el("ul", { class: "small muted" }, skipped.map((r) => el("li", {},
      `${r.param} on ${r.trial}: ${r.reason}`))) : null);
}

/** The force found beyond the catalogue: in words, its terms, and the residual force the
 * model leaves (inverse dynamics on the validation trial) against it. */
function discoverySection(d, plotDiv) {
  if (!d) return null;
  if (!d.found) {
    return el("div", { id: "gap-discovery", "data-testid": "gap-discovery" },
      el("h3", {}, "Beyond the catalogue"),
      el("p", {}, `No force beyond the catalogue was found: ${d.reason || ""}.`));
  }
  const close = d.closest_effect || {};
  const near = close.close ? ` It is closest to ${close.effect} at ${close.location} `
    + `(signature cosine ${fmt(close.cosine, 2)}).` : " No catalogue effect is close to it.";
  return el("div", { id: "gap-discovery", "data-testid": "gap-discovery" },
    el("h3", {}, "Beyond the catalogue: the missing force"),
    el("p", { id: "gap-discovery-sentence" }, `An extra torque on the ${d.joint} joint, `,
      el("code", { id: "gap-discovery-formula" }, d.formula), `, closes `,
      el("strong", {}, `${fmt(d.closure_pct, 3)} %`),
      ` of the validation gap (decided by ${(d.decided_by || "").replace("_", " ")} simulation).`,
      near),
    el("div", { class: "table-wrap" }, table([
      { key: "expression", label: "term" },
      { key: "coefficient", label: "coefficient", format: (x) => fmt(x, 4) },
      { key: "stderr", label: "standard error", format: (x) => fmt(x, 2) },
    ], d.terms || [], { id: "gap-discovery-terms" })),
    (d.alternatives || []).length ? el("p", { class: "small", id: "gap-discovery-alternatives" },
      "On these data the found terms also reproduce (R² of their signatures): ",
      d.alternatives.map((a) => `${a.expression} (${fmt(a.r2, 3)})`).join("; "),
      ". The data cannot tell these shapes apart.") : null,
    plotDiv);
}

function discoveryPlot(div, d) {
  const fc = d?.force_check;
  if (!fc || !fc.found?.length) return null;
  const lo = Math.min(...fc.found, ...fc.residual);
  const hi = Math.max(...fc.found, ...fc.residual);
  return plot(div, [
    { type: "scattergl", mode: "markers", x: fc.found, y: fc.residual, name: "samples",
      marker: { size: 3, color: PALETTE[0], opacity: 0.5 },
      hovertemplate: "found %{x:.3g} N m<br>residual %{y:.3g} N m<extra></extra>" },
    { type: "scatter", mode: "lines", x: [lo, hi], y: [lo, hi], name: "equal",
      line: { color: "#888", dash: "dot" } },
  ], {
    title: { text: `Residual force on the ${fc.joint} joint against the found force `
      + `(${fc.trial}; slope ${fmt(fc.slope, 3)}, correlation ${fmt(fc.correlation, 3)})`,
    font: { size: 13 } },
    height: 380, xaxis: { title: { text: "found force (N m)" } },
    yaxis: { title: { text: "residual force of the model without it (N m)" } },
  });
}

async function showResult(result, job) {
  const v = result.verdict || {};
  const where = result.where || {};
  const shrink = result.shrink || {};
  const bands = el("div", { class: "plot", id: "gap-bands", "data-testid": "gap-bands" });
  const regimes = el("div", { class: "plot", id: "gap-regimes", "data-testid": "gap-regimes" });
  const verdictWords = v.effect === "none" ? "no significant gap"
    : v.effect === "unexplained" ? "a significant gap that no allowed effect closes"
      + (v.discovery?.found ? " (a force beyond the catalogue was found: see below)" : "")
      : `${v.effect} at ${v.location}`;
  const discPlot = el("div", { class: "plot", id: "gap-discovery-plot",
    "data-testid": "gap-discovery-plot" });
  const channels = Object.keys(shrink.fit_before || {});
  replace(els.results,
    el("div", { class: "verdict", id: "gap-verdict", "data-testid": "gap-verdict" },
      "Verdict: ", el("strong", {}, verdictWords), ` (confidence ${fmt(100 * (v.confidence ?? 0), 3)} %)`,
      el("span", { class: "muted small", title: "for an effect: the share of the gap it closes "
        + "times tanh(L/2), L the validation log-likelihood ratio of the chosen model over the "
        + "best rival and over the baseline (0 when the data cannot tell them apart); for none: "
        + "how far every channel's residual is below its significance threshold" },
      " what is confidence?")),
    (v.effects || []).length ? el("ul", {}, v.effects.map((e) => el("li", {},
      `${e.effect} at ${e.location}: ${paramsText(e.params)}`))) : null,
    el("p", { id: "gap-summary" }, "Where: ", where.summary || "—"),
    (result.baseline?.warnings || []).length ? el("details", {}, el("summary", {},
      "baseline identification warnings"), el("ul", { class: "small" },
      result.baseline.warnings.map((w) => el("li", {}, w)))) : null,
    el("p", { id: "gap-decided", "data-testid": "gap-decided" }, "Decided by: ",
      v.decided_by || "free-run simulation of the validation trials"),
    v.note ? el("p", { class: "warnings", id: "gap-note" }, `Note: ${v.note}.`) : null,
    (v.equivalent || []).length ? el("p", { id: "gap-equivalent" },
      "Cannot be told apart (exactly the same outputs once other parameters change): ",
      v.equivalent.map((r) => `${r.of.replace("@", " at ")} and ${r.effect} at ${r.location}`
        + ` (with ${r.with.join(", ")})`).join("; ")) : null,
    (v.cannot_exclude || []).length ? el("p", { id: "gap-cannot-exclude" },
      "The verdict none cannot exclude (the baseline's own parameters reproduce it exactly): ",
      v.cannot_exclude.map((r) => `${r.effect} at ${r.location} (by ${r.absorbed_by.join(", ")})`)
        .join("; ")) : null,
    shrinkSection(shrink, channels),
    discoverySection(result.discovery, discPlot),
    el("h3", {}, "Candidate effects, ranked"),
    el("div", { class: "table-wrap" }, table([
      { key: "rank", label: "#" },
      { key: "effect", label: "effect" },
      { key: "location", label: "location" },
      { key: "params", label: "parameters", format: paramsText },
      { key: "screen_dbic", label: "screen ΔBIC", format: (x) => fmt(x, 3) },
      { key: "score", label: "closure, free run", format: (x) => fmt(x, 3) },
      { key: "short_score", label: "closure, short runs", format: (x) => fmt(x, 3) },
      { key: "aliased_share", label: "absorbed by baseline", format: (x) => fmt(x, 2) },
      { key: "validation_fit", label: "validation fit", format: fitText },
    ], (result.candidates || []).map((c, i) => ({ ...c, rank: i + 1 })),
    { id: "gap-candidates", "data-testid": "gap-candidates" })),
    stabilitySection(where.stability),
    el("h3", {}, "Where the residual is"), bands, regimes,
    el("button", { type: "button", class: "secondary", onclick: () => download(
      `gap-${job.id}.json`, JSON.stringify(result, null, 1)) }, "Download JSON"));
  await Promise.all([
    barChart(bands, where.bands || [], bandLabel, "Residual by frequency band"),
    barChart(regimes, where.regimes || [], (r) => r.label, "Residual by motion regime"),
    discoveryPlot(discPlot, result.discovery),
  ]);
}

export function init(root) {
  els.config = select(configNames("pendulum"), "pendulum", { id: "gap-config",
    "data-testid": "gap-config", onchange: changeConfig });
  train = new TrialPicker("gap-train", "training trials (baseline identified on these)");
  validate = new TrialPicker("gap-validate", "validation trials (only scored)");
  els.effects = el("input", { type: "text", id: "gap-effects", placeholder: "all catalogue effects",
    title: "comma-separated effect names, e.g. backlash, input_delay" });
  els.discover = select(["auto", "always", "never"], "auto", { id: "gap-discover",
    "data-testid": "gap-discover", title: "look for a force beyond the catalogue: auto when "
      + "no catalogue effect closes two thirds of a significant gap" });
  els.start = el("button", { type: "button", id: "gap-start", "data-testid": "gap-start",
    onclick: start }, "Diagnose");
  els.errors = el("div", { class: "error-slot" });
  els.results = el("div", { id: "gap-results", "data-testid": "gap-results" });
  view = new JobView({ kind: "gap", prefix: "gap", tab: "gap", errorAnchor: els.errors,
    onResult: showResult, onClear: clearResult, onShow: restoreForm });
  replace(root,
    el("div", { class: "card", "data-error-scope": "" }, el("h2", {}, "Sim-to-real gap"),
      el("div", { class: "row" }, field("configuration", els.config),
        field("effects to screen", els.effects),
        field("beyond the catalogue", els.discover)),
      el("div", { class: "cols" }, train.node, validate.node),
      el("div", { class: "row" }, els.start), view.node, els.errors),
    el("div", { class: "card" }, el("h2", {}, "Diagnosis"), els.results));
  changeConfig();
  clearResult();
}
