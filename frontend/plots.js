// plotly.js (the global `Plotly` from /vendor/plotly.min.js) behind a few helpers. Channel
// and input names and labels come from the API (the store's constants); the API speaks SI
// (rad, rad/s), and plots show deg, deg/s like the paper: that conversion is a display
// concern and lives here.

import { channelMeta, cursorTime, on, setCursor } from "./store.js";

const DEG = 180 / Math.PI;

/** SI unit -> the unit plots show and the factor to it. */
const DISPLAY_UNITS = {
  rad: { unit: "deg", scale: DEG },
  "rad/s": { unit: "deg/s", scale: DEG },
};

export const COLORS = {
  measured: "#222222",
  nonlinear: "#1f5fbf",
  linear: "#e07020",
  ghost: "#999999",
};

/** {label, unit, scale} of a channel or input as plots show it (unit and scale for display). */
export function channelInfo(ch) {
  const meta = channelMeta(ch);
  if (!meta) return { label: ch, unit: "", scale: 1 };
  const shown = DISPLAY_UNITS[meta.unit] || { unit: meta.unit, scale: 1 };
  return { label: meta.label, unit: shown.unit, scale: shown.scale };
}

/** "pendulum angle, deg" */
export function channelTitle(ch) {
  const c = channelInfo(ch);
  return c.unit ? `${c.label}, ${c.unit}` : c.label;
}

/** A series in display units. */
export function toDisplay(ch, values) {
  const s = channelInfo(ch).scale;
  return s === 1 ? values : values.map((v) => (v == null ? null : v * s));
}

export function hasPlotly() {
  return typeof window.Plotly !== "undefined";
}

const CONFIG = { responsive: true, displaylogo: false, showLink: false,
  modeBarButtonsToRemove: ["sendDataToCloud", "lasso2d", "select2d"] };

export const BASE_LAYOUT = {
  font: { family: "system-ui, -apple-system, Segoe UI, Roboto, sans-serif", size: 12 },
  margin: { l: 64, r: 24, t: 36, b: 48 },
  paper_bgcolor: "#ffffff",
  plot_bgcolor: "#ffffff",
  legend: { orientation: "h", y: 1.02, yanchor: "bottom", x: 1, xanchor: "right" },
};

/** Draw (or redraw) into `div`; a note instead when plotly.js did not load. */
export function plot(div, traces, layout = {}, config = {}) {
  if (!hasPlotly()) {
    div.classList.add("no-plot");
    div.textContent = "Plots need plotly.js, which did not load from /vendor/plotly.min.js.";
    return Promise.resolve(div);
  }
  const lay = { ...BASE_LAYOUT, ...layout,
    margin: { ...BASE_LAYOUT.margin, ...(layout.margin || {}) },
    font: { ...BASE_LAYOUT.font, ...(layout.font || {}) } };
  return window.Plotly.react(div, traces, lay, { ...CONFIG, ...config });
}

export function purge(div) {
  if (hasPlotly() && div) window.Plotly.purge(div);
  div?.replaceChildren();
}

/** Resize every plot inside `root` (a tab just became visible). */
export function resizeIn(root) {
  if (!hasPlotly()) return;
  for (const div of root.querySelectorAll(".js-plotly-plot")) {
    if (div.offsetParent !== null) window.Plotly.Plots.resize(div);
  }
  schedule();
}

/**
 * Overlays per channel, one subplot each (the paper's Figures 6, 9, 12).
 * series: [{name, color, dash, t: [...], data: {channel: [...]}, opacity}]
 */
export function overlayFigure(channels, series, { title = "", height } = {}) {
  const n = channels.length;
  const traces = [];
  const layout = {
    title: title ? { text: title, font: { size: 14 }, x: 0.01, xanchor: "left" } : undefined,
    height: height || Math.max(260, 190 * n + 60),
    grid: { rows: n, columns: 1, pattern: "independent", roworder: "top to bottom" },
    hovermode: "x unified",
  };
  channels.forEach((ch, i) => {
    const ax = i === 0 ? "" : String(i + 1);
    for (const s of series) {
      const y = s.data?.[ch];
      if (!y || !y.length) continue;
      traces.push({
        type: "scatter", mode: "lines", name: s.name, legendgroup: s.name,
        showlegend: i === 0 || !traces.some((t) => t.legendgroup === s.name),
        x: s.t, y: toDisplay(ch, y), xaxis: `x${ax}`, yaxis: `y${ax}`,
        line: { color: s.color, width: s.width || 1.3, dash: s.dash || "solid" },
        opacity: s.opacity ?? 1,
        hovertemplate: `%{y:.4g} ${channelInfo(ch).unit}<extra>${s.name}</extra>`,
      });
    }
    layout[`yaxis${ax}`] = { title: { text: channelTitle(ch), font: { size: 11 } },
      zeroline: false };
    layout[`xaxis${ax}`] = { title: i === n - 1 ? { text: "time, s" } : undefined,
      matches: i === 0 ? undefined : "x" };
  });
  return { traces, layout };
}

// ---- the time cursor on trajectory plots ------------------------------------------------------
const linked = new Set();   // plot divs that show the page's time cursor
let pending = false;

function cursorShape(t) {
  return { type: "line", name: "cursor", xref: "x", yref: "paper", x0: t, x1: t, y0: 0, y1: 1,
    line: { color: "#c0392b", width: 1.5 } };
}

/** Put the cursor line on one plot (relayout of that shape only: cheap). */
function moveCursor(div, t) {
  const shapes = div.layout?.shapes || [];
  const k = shapes.findIndex((s) => s.name === "cursor");
  if (k < 0) return window.Plotly.relayout(div, { shapes: [...shapes, cursorShape(t)] });
  if (shapes[k].x0 === t) return null;
  return window.Plotly.relayout(div, { [`shapes[${k}].x0`]: t, [`shapes[${k}].x1`]: t });
}

/** Redraw the cursor on the linked plots that are on screen, once per animation frame;
 * the others are brought up to date when they are shown (resizeIn). */
function schedule() {
  if (pending || !hasPlotly()) return;
  pending = true;
  requestAnimationFrame(() => {
    pending = false;
    const t = cursorTime();
    for (const div of linked) {
      if (!div.isConnected) linked.delete(div);
      else if (div.offsetParent !== null && t != null) moveCursor(div, t);
    }
  });
}
on("cursor", schedule);

/**
 * Link a drawn trajectory plot to the time cursor: it shows the cursor as a vertical line,
 * and hovering it moves the cursor (source "hover"), and with it the 3D view.
 */
export function linkCursor(div) {
  if (!hasPlotly() || !div?.on) return;
  div.dataset.cursor = "linked";
  if (!linked.has(div)) {
    linked.add(div);
    div.on("plotly_hover", (ev) => {
      const x = Number(ev?.points?.[0]?.x);
      if (Number.isFinite(x)) setCursor(x, "hover");
    });
  }
  const t = cursorTime();
  if (t != null && div.offsetParent !== null) moveCursor(div, t);
}

/** The cursor's time as drawn on `div` (null without one): what the browser tests read. */
export function cursorOn(div) {
  const s = (div?.layout?.shapes || []).find((x) => x.name === "cursor");
  return s ? s.x0 : null;
}
