// Gap: the sim-to-real gap diagnosis (POST /api/jobs/gap). The verdict, where the model
// misses (frequency bands and motion regimes as bar charts), the ranked candidate effects,
// and how far the gap shrinks on validation data.

import { clearError, showError } from "../errors.js";
import { JobView } from "../jobview.js";
import { channelInfo, plot, purge } from "../plots.js";
import { drawOverlay, sceneTrajectory, simulateVariants } from "../simulation.js";
import { addTrajectory, angleChannels, configNames, showIn3d } from "../store.js";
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

/** A regime's short label (the full range is in the hover). */
function regimeShort(r) {
  const name = r.variable || "";
  const v = name.replace("theta_mag", "θmag").replace("omega_rel", "ωrel")
    .replace("omega_swing", "ωswing").replace("tau_gen", "τgen").replace("tau_swing", "τswing");
  if (name === "reversal") return `reversal < ${fmt(r.hi, 2)} s`;
  if (!Number.isFinite(r.hi)) return `${v} > ${fmt(r.lo, 3)}`;
  return `${v} ${fmt(r.lo, 3)}–${fmt(r.hi, 3)}`;
}

/** Horizontal bars, one row per regime (short labels, the full one on hover): its share of
 * the residual energy and its excess over the floor, one colour per channel. */
function regimeChart(div, items) {
  const channels = [...new Set(items.map((b) => b.channel))];
  const traces = [];
  channels.forEach((ch, k) => {
    const mine = items.filter((b) => b.channel === ch);
    const y = mine.map(regimeShort);
    const text = mine.map((b) => `${b.label}: ${b.significant ? "significant" : "within the floor"}`);
    const marker = { color: PALETTE[k % PALETTE.length],
      line: { color: "#000", width: mine.map((b) => (b.significant ? 2 : 0)) } };
    traces.push({ type: "bar", orientation: "h", name: channelInfo(ch).label, legendgroup: ch,
      y, x: mine.map((b) => b.energy_share), text, textposition: "none", marker,
      hovertemplate: "%{text}<br>energy share %{x:.3f}<extra>%{fullData.name}</extra>" });
    traces.push({ type: "bar", orientation: "h", name: channelInfo(ch).label, legendgroup: ch,
      showlegend: false, y, x: mine.map((b) => b.excess), text, textposition: "none",
      xaxis: "x2", yaxis: "y2", marker,
      hovertemplate: "%{text}<br>excess over the floor %{x:.3g}<extra>%{fullData.name}</extra>" });
  });
  const rows = new Set(items.map(regimeShort)).size;
  return plot(div, traces, {
    title: { text: "Residual by motion regime", font: { size: 13 } }, barmode: "group",
    height: Math.max(300, 26 * rows * Math.max(channels.length, 1) + 120),
    grid: { rows: 1, columns: 2, pattern: "independent" },
    xaxis: { title: { text: "energy share" } },
    xaxis2: { title: { text: "excess (residual / floor)" } },
    yaxis: { automargin: true, autorange: "reversed" },
    yaxis2: { matches: "y", showticklabels: false, autorange: "reversed" },
    shapes: [{ type: "line", yref: "y2 domain", y0: 0, y1: 1, xref: "x2", x0: 1, x1: 1,
      line: { color: "#888", dash: "dot", width: 1 } }],
  });
}

const JOINTS = { swing: "swing joint", pendulum: "pendulum joint" };

/** Where an effect sits, in words: a joint, or a channel (a sensor-side effect). */
function placeWords(loc) {
  if (JOINTS[loc]) return `on the ${JOINTS[loc]}`;
  return `on ${channelInfo(loc).label || loc}`;
}

/** The verdict as one sentence: what, where, how much of the gap it closes. */
function verdictSentence(v, shrink) {
  const closed = `${fmt(shrink.closure_pct ?? 0, 3)} %`;
  if (v.effect === "none") {
    return ["No significant gap: the model reproduces the validation trials to within their "
      + "noise floor."];
  }
  if (v.effect === "unexplained") {
    return ["A significant gap that no catalogue effect closes",
      v.discovery?.found ? " (a force beyond the catalogue was found: see below)." : "."];
  }
  const name = (v.effect || "").replaceAll("_", " ");
  return [el("strong", {}, `${name[0].toUpperCase()}${name.slice(1)} ${placeWords(v.location)}`),
    " closes ", el("strong", {}, closed), " of the validation gap",
    shrink.part === "selection" ? " (on the selection part)." : "."];
}

/** Confidence in words, beside the number, so that a low one on a full closure reads right. */
function confidenceWords(v) {
  const pct = `${fmt(100 * (v.confidence ?? 0), 3)} %`;
  if (v.effect === "none") {
    return `Confidence ${pct}: how far every channel's residual stays below its significance `
      + "threshold (100 % far below it, 0 % at it).";
  }
  const rival = v.rival ? ` The closest rival is ${String(v.rival).replace("@", " at ")}.` : "";
  return `Confidence ${pct}: not how much of the gap is closed, but how surely the data pick `
    + "this explanation over the next best one and over no effect (the closure times "
    + "tanh(L/2), L the validation log-likelihood ratio); it is low when another effect "
    + `explains the validation trials nearly as well.${rival}`;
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

const upFirst = (text) => text.slice(0, 1).toUpperCase() + text.slice(1);

const interval = (iv, digits = 3) => (iv && iv.length === 2
  ? `[${fmt(iv[0], digits)}, ${fmt(iv[1], digits)}]` : "");

/** The held-out figure in one line, as the report and `ipwec gap` print it: the closure on
 * the report parts (which no decision touched) and its interval, or why there is none. */
function heldOutLine(result) {
  const ho = result.held_out;
  const split = result.split || {};
  if (!ho) {
    return split.parts && !split.has_report_part
      ? "No held-out closure: the validation trials are too short to cut into a selection "
        + "and a report part; the closure above is measured on the whole trials."
      : "No held-out closure in this result.";
  }
  if (ho.error) return `No held-out closure: ${ho.error}.`;
  const where = split.report_share
    ? `on the last ${fmt(100 * split.report_share, 3)} % of each validation trial`
    : "on the report parts";
  if (ho.closure_pct == null) {
    return `Held-out: the baseline's residual is ${fmt(ho.baseline_residual_to_floor, 3)} times `
      + `its noise floor ${interval(ho.baseline_residual_to_floor_interval)} ${where} (no `
      + "effect chosen), untouched by any choice.";
  }
  const [lo, hi] = ho.closure_interval_pct || [];
  const iv = lo != null && hi != null ? ` [${lo.toFixed(1)}, ${hi.toFixed(1)}]` : "";
  return `Held-out closure ${ho.closure_pct.toFixed(1)} %${iv} ${where}, untouched by any `
    + "choice.";
}

/** What each chosen effect adds to the held-out closure of the model before it. */
function shareRows(ho) {
  return (ho?.models || []).map((m) => ({ ...m,
    effect: m.model.split("+").at(-1).replace("@", " at ") }));
}

/** The selection/report split, the held-out closure with its interval, each effect's share
 * and the noise floor the report part was judged against. */
function splitSection(result) {
  const split = result.split;
  if (!split) return null;
  const ho = result.held_out && !result.held_out.error ? result.held_out : null;
  const level = ho ? `${fmt(100 * (ho.level ?? 0.9), 3)} %` : "";
  const shares = shareRows(ho);
  return el("div", { id: "gap-split", "data-testid": "gap-split" },
    el("h3", {}, "Selection and report split"),
    el("p", { class: "small" }, `${upFirst(split.rule || "")}; the report part is the last `
      + `${fmt(100 * (split.report_share ?? 0), 3)} % of each trial. The closure and the `
      + `table above are measured on: ${result.shrink?.part || "the selection part"}.`),
    el("div", { class: "table-wrap" }, table([
      { key: "trial", label: "validation trial" },
      { key: "selection_s", label: "selection part, s", format: (x) => fmt(x, 4) },
      { key: "report_s", label: "report part, s", format: (x) => fmt(x, 4) },
    ], split.parts || [], { id: "gap-parts", "data-testid": "gap-parts" })),
    ho ? el("p", { class: "small", id: "gap-held-out-detail" },
      `On the report part (${fmt(ho.seconds, 4)} s, ${ho.blocks} blocks of ${fmt(ho.block_s)} s) `
      + `the baseline's residual is ${fmt(ho.baseline_residual_to_floor, 3)} times its noise `
      + `floor ${interval(ho.baseline_residual_to_floor_interval)}. Intervals are ${level}: `
      + `${ho.method || ""}.`) : null,
    shares.length ? el("div", { class: "table-wrap" }, table([
      { key: "effect", label: "effect added" },
      { key: "share_pct", label: "its share of the held-out closure, %", format: (x) => fmt(x, 3) },
      { key: "closure_pct", label: "held-out closure of the model, %", format: (x) => fmt(x, 3) },
      { key: "closure_interval_pct", label: `${level} interval, %`, format: (x) => interval(x) },
      { key: "residual_to_floor", label: "residual / floor", format: (x) => fmt(x, 3) },
    ], shares, { id: "gap-shares", "data-testid": "gap-shares" })) : null);
}

/** The noise floor each validation channel is judged against: its RMS and the residual's
 * ratio to it, and the floor's method (the document names the methods used on the report
 * part, not each channel's). */
function floorSection(result, spectraDiv) {
  const rows = (result.where?.channels || []).filter((r) => r.role === "validation");
  if (!rows.length) return null;
  const methods = result.held_out?.floor_methods || [];
  const cols = [
    { key: "channel", label: "output", format: (x) => channelInfo(x).label || x },
    { key: "floor_method", label: "floor", format: (x) => x || "" },
    { key: "floor_source", label: "noise", format: (x) => x || "" },
    { key: "noise_shape", label: "noise shape", format: (x) => x || "" },
    { key: "floor_rms", label: "floor RMS", format: (x, r) => {
      const c = channelInfo(r.channel);
      return `${fmt(x * c.scale, 3)} ${c.unit}`;
    } },
    { key: "ratio_to_floor", label: "residual / floor", format: (x) => fmt(x, 3) },
  ];
  return el("div", { id: "gap-floor", "data-testid": "gap-floor" },
    el("h3", {}, "Noise floor"),
    el("p", { class: "small", id: "gap-floor-method" }, "Each channel is judged against its "
      + "own noise floor: periodic (the period-to-period variation of a multisine trial) or "
      + "stated (the channel's noise spectrum and the model's response to the inputs' "
      + "noise), its noise stated by the trial's sensor metadata or estimated from the data. ",
    methods.length ? `Floor on the report part: ${methods.join(", ")}.` : ""),
    el("div", { class: "table-wrap" }, table(cols, rows, { id: "gap-floors" })),
    spectraDiv);
}

/** The validation residual's spectrum against its noise floor, per channel (log-log),
 * into ``div`` (left empty when the rows carry no spectra). */
function floorSpectra(div, result) {
  const rows = (result.where?.channels || []).filter((r) => r.role === "validation");
  const withSpec = rows.filter((r) => r.spectrum && r.spectrum.f_hz.length);
  if (!withSpec.length) return Promise.resolve(div);
  const traces = [];
  for (const r of withSpec) {
    const name = channelInfo(r.channel).label || r.channel;
    traces.push({ x: r.spectrum.f_hz, y: r.spectrum.residual_psd, mode: "lines",
      name: `${name} residual` });
    traces.push({ x: r.spectrum.f_hz, y: r.spectrum.floor_psd, mode: "lines",
      line: { dash: "dot" }, name: `${name} floor (${r.floor_method || "?"}, ${r.floor_source || "?"})` });
  }
  return plot(div, traces, {
    title: { text: "Validation residual against the noise floor (SI units²/Hz)" },
    xaxis: { title: { text: "frequency (Hz)" }, type: "log" },
    yaxis: { title: { text: "PSD" }, type: "log" } });
}

/** Bounds the baseline's identification widened, and parameters still on a bound. */
function boundsSection(b) {
  const rows = b?.widened || [];
  const still = b?.at_bound || [];
  if (!rows.length && !still.length) return null;
  const range = (x) => (x ? `[${fmt(x[0])}, ${fmt(x[1])}]` : "—");
  return el("div", { id: "gap-bounds", "data-testid": "gap-bounds" },
    el("h3", {}, "Bounds widened for the baseline"),
    rows.length ? el("div", { class: "table-wrap" }, table([
      { key: "parameter", label: "parameter" },
      { key: "at", label: "on the bound" },
      { key: "bounds_before", label: "range before", format: range },
      { key: "bounds_after", label: "range after", format: range },
      { key: "value_before", label: "value before" },
      { key: "value_after", label: "identified again" },
    ], rows, { id: "gap-bounds-widened" })) : null,
    still.length ? el("p", { class: "warnings" }, `Still on a bound: ${still.join(", ")}.`) : null);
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
  const spectraDiv = el("div", { class: "plot", id: "gap-floor-spectra",
    "data-testid": "gap-floor-spectra" });
  const discPlot = el("div", { class: "plot", id: "gap-discovery-plot",
    "data-testid": "gap-discovery-plot" });
  const channels = Object.keys(shrink.fit_before || {});
  replace(els.results,
    el("div", { class: "verdict", id: "gap-verdict", "data-testid": "gap-verdict" },
      el("p", { id: "gap-verdict-sentence", "data-testid": "gap-verdict-sentence" },
        "Verdict: ", ...verdictSentence(v, shrink)),
      el("p", { id: "gap-held-out", "data-testid": "gap-held-out" }, heldOutLine(result)),
      el("p", { class: "small", id: "gap-confidence", "data-testid": "gap-confidence" },
        confidenceWords(v))),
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
    splitSection(result),
    floorSection(result, spectraDiv),
    boundsSection({ widened: result.baseline?.bounds_widened, at_bound: result.baseline?.at_bound }),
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
    linkedSection(result, job),
    el("h3", {}, "Where the residual is"), bands, regimes,
    el("button", { type: "button", class: "secondary", onclick: () => download(
      `gap-${job.id}.json`, JSON.stringify(result, null, 1)) }, "Download JSON"));
  await Promise.all([
    barChart(bands, where.bands || [], bandLabel, "Residual by frequency band"),
    regimeChart(regimes, where.regimes || []),
    discoveryPlot(discPlot, result.discovery),
    floorSpectra(spectraDiv, result),
  ]);
}

// ---- the diagnosed gap in time: the validation trial with and without the effect -----------
function effectSpec(e) {
  const ps = Object.entries(e.params || {}).map(([k, x]) => `${k}=${x}`).join(",");
  return `${e.effect}:${e.location}:${ps}`;
}

/** The validation trial simulated by the baseline and by the model with the chosen
 * effect, on the page's time cursor, and sent to the 3D view on request. */
function linkedSection(result, job) {
  const tid = (job.request?.validate || [])[0];
  if (!tid || !result.baseline?.params) return null;
  const div = el("div", { class: "plot", id: "gap-linked-plot", "data-testid": "gap-linked-plot" });
  const status = el("span", { class: "muted small", id: "gap-linked-status" }, "simulating…");
  const btn = el("button", { type: "button", class: "secondary", id: "gap-show3d",
    "data-testid": "gap-show3d", disabled: true, onclick: () => {
      clearError(btn);
      showIn3d("gap").then((r) => replace(status, `in the 3D view (${r.frames} frames): `
        + "open the 3D view tab, or hover this plot to move the rig"))
        .catch((err) => showError(btn, err, "3D view"));
    } }, "Show in 3D");
  drawLinked(result, tid, div, status, btn);
  return el("div", { id: "gap-linked", "data-testid": "gap-linked" },
    el("h3", {}, "The gap in time (first validation trial)"),
    el("p", { class: "small muted" }, "Measured, the baseline and the model with the chosen ",
      "effect; the red line is the page's time cursor (hover to move it and the 3D rig)."),
    el("div", { class: "row" }, btn, status), div);
}

async function drawLinked(result, tid, div, status, btn) {
  const config = result.config;
  const base = result.baseline.params.values || {};
  const aug = result.augmented;
  try {
    const runs = [{ params: base }];  // the baseline, and the model with the effect
    if (aug?.effects?.length) runs.push({ params: aug.values, effects: aug.effects.map(effectSpec) });
    const answers = await Promise.all(runs.map((extra) => simulateVariants(
      { config, trial_id: tid, ...extra }, ["nonlinear"])));
    const [baseRun, fx] = answers.map((a) => {
      if (!a.results.nonlinear) throw a.errors.nonlinear;
      return a.results.nonlinear;
    });
    // drawn as the overlay's two slots: the model with the effect solid, the baseline dashed
    const results = fx ? { nonlinear: fx, linear: baseRun } : { nonlinear: baseRun };
    await drawOverlay(div, config, results, "", fx
      ? { linear: "baseline", nonlinear: "with the effect" } : { nonlinear: "baseline" });
    div.dataset.drawn = "true";
    const floor = Object.fromEntries((result.where?.channels || [])
      .filter((r) => r.role !== "train" && angleChannels().includes(r.channel) && r.floor_rms > 0)
      .map((r) => [r.channel, r.floor_rms]));
    addTrajectory("gap", { label: `Gap: ${config}, validation trial`, scene: sceneTrajectory(
      config, results, aug?.values || base, "diagnosed gap", Object.keys(floor).length ? floor : null) });
    btn.disabled = false;
    replace(status, "");
  } catch (err) {
    replace(status, "");
    showError(btn, err, "simulate");
  }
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
