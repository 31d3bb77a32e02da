// POST /api/simulate for one or both model variants, and what the simulate and identify
// panels draw from the answers: overlays per channel, the fit/RMSE table, the trajectory
// the 3D view animates.

import { api } from "./api.js";
import { channelInfo, COLORS, linkCursor, overlayFigure, plot } from "./plots.js";
import { angleChannels, jobResult, measuredChannels, trackJob, variantNames } from "./store.js";
import { el, fmt, table } from "./ui.js";

/** One simulation; a long one comes back as a job (202), which is followed to its result. */
export async function simulateOnce(body) {
  const answer = await api.post("/api/simulate", body);
  if (answer && answer.kind === "simulate" && answer.id && !answer.trajectory) {
    const job = await trackJob(answer);
    if (job.status !== "succeeded") {
      throw new Error(`simulation job ${job.id} ${job.status}: ${job.error || job.message}`);
    }
    return jobResult(job.id);
  }
  return answer;
}

/**
 * Both variants (or one) of the same request, in parallel.
 * Resolves to {results: {nonlinear?, linear?}, errors: {variant: Error}}.
 */
export async function simulateVariants(body, variants) {
  const settled = await Promise.allSettled(
    variants.map((variant) => simulateOnce({ ...body, variant })));
  const results = {};
  const errors = {};
  settled.forEach((s, i) => {
    if (s.status === "fulfilled") results[variants[i]] = s.value;
    else errors[variants[i]] = s.reason;
  });
  return { results, errors };
}

function measuredOf(results) {
  return Object.values(results).find((r) => r.measured)?.measured || null;
}

/** Measured vs nonlinear vs linear, one subplot per channel (`names` relabels the two). */
export function drawOverlay(div, config, results, title = "", names = {}) {
  const measured = measuredOf(results);
  const series = [];
  if (measured) series.push({ name: "measured", color: COLORS.measured, t: measured.t,
    data: measured, width: 1.6 });
  if (results.nonlinear) series.push({ name: names.nonlinear || "nonlinear", color: COLORS.nonlinear,
    t: results.nonlinear.trajectory.t, data: results.nonlinear.trajectory });
  if (results.linear) series.push({ name: names.linear || "linear", color: COLORS.linear, dash: "dash",
    t: results.linear.trajectory.t, data: results.linear.trajectory });
  const { traces, layout } = overlayFigure(measuredChannels(config), series, { title });
  return plot(div, traces, layout).then((d) => {
    linkCursor(div);
    return d;
  });
}

/** Fit % and RMSE per channel and variant (only for a simulated trial). */
export function scoresTable(config, results, attrs = {}) {
  const variants = variantNames().filter((v) => results[v]?.scores);
  if (!variants.length) return el("p", { class: "muted" }, "No scores: a signal has no measurement to compare with.");
  const rows = measuredChannels(config).map((ch) => {
    const row = { channel: channelInfo(ch).label };
    for (const v of variants) {
      const s = results[v].scores[ch];
      row[`${v}_fit`] = s?.fit_percent;
      row[`${v}_rmse`] = s ? `${fmt(s.rmse)} ${s.rmse_unit}` : "—";
    }
    return row;
  });
  const cols = [{ key: "channel", label: "output" }];
  for (const v of variants) cols.push({ key: `${v}_fit`, label: `${v} fit, %`, format: (x) => fmt(x) });
  for (const v of variants) cols.push({ key: `${v}_rmse`, label: `${v} RMSE` });
  return table(cols, rows, attrs);
}

/** The body of POST /api/view3d/scene for these results (angles in rad; the inputs, and
 * as each angle's noise floor the trial's sensor noise unless `floor` gives one). */
export function sceneTrajectory(config, results, params, title, floor = null) {
  const sim = results.nonlinear || results.linear;
  if (!sim) return null;
  const pick = (src) => {
    const out = {};
    for (const ch of angleChannels()) if (src?.[ch]) out[ch] = src[ch];
    return out;
  };
  const t = sim.trajectory.t;
  const measured = measuredOf(results);
  const meas = measured && measured.t.length === t.length ? pick(measured) : null;
  const inputs = {};
  for (const [k, v] of Object.entries(sim.inputs || {})) {
    if (v?.length === t.length && v.every((x) => x != null)) inputs[k] = v;
  }
  const noise = floor || Object.fromEntries(angleChannels()
    .filter((ch) => Number.isFinite(sim.noise_sd?.[ch])).map((ch) => [ch, sim.noise_sd[ch]]));
  return { config, params, title, t, simulated: pick(sim.trajectory),
    measured: meas && Object.keys(meas).length ? meas : null,
    inputs: Object.keys(inputs).length ? inputs : null,
    floor: meas && Object.keys(noise).length ? noise : null };
}
