// Trials: upload (file picker or drag and drop) with config, name, a column/unit mapping
// and the file's format (a CSV's separator and decimal mark, a MATLAB matrix's column
// names); the server's warnings; the stored trials; a preview plot; delete.

import { api } from "../api.js";
import { clearError, showError } from "../errors.js";
import { channelTitle, overlayFigure, plot, purge } from "../plots.js";
import { channelMeta, channelNames, configNames, inputNames, on, refreshTrials, trialById,
  trials, unitsFor } from "../store.js";
import { el, field, fmt, replace, select, table } from "../ui.js";

/** The columns a trial file can have: time, the inputs, the output channels. */
function roles() {
  return ["t", ...inputNames(), ...channelNames()];
}

/** The units a mapped column of this role may be in (from the API). */
function unitChoices(role) {
  return unitsFor(role === "t" ? "s" : channelMeta(role)?.unit);
}

let els = {};
let chosenFile = null;
let previewId = null;

// the first bytes of the binary formats the server reads (their columns are not text)
const BINARY = [["MATLAB ", "MATLAB file"], ["\x89HDF", "HDF5 (MATLAB v7.3) file"],
  ["PAR1", "Parquet file"]];

/** The header columns and `# config:` of a CSV, read from its first 64 kB; for a MATLAB,
 * HDF5 or Parquet file only what it is (`binary`): the server reads its columns. */
async function sniff(file) {
  const head = String.fromCharCode(...new Uint8Array(await file.slice(0, 8).arrayBuffer()));
  const binary = BINARY.find(([magic]) => head.startsWith(magic));
  if (binary) return { config: null, columns: [], binary: binary[1] };
  const text = await file.slice(0, 65536).text();
  const lines = text.split(/\r?\n/);
  let config = null;
  for (const line of lines) {
    const s = line.trim();
    if (!s) continue;
    if (s.startsWith("#")) {
      const m = /^#\s*config\s*:\s*(\w+)/i.exec(s);
      if (m) config = m[1].toLowerCase();
      continue;
    }
    const sep = s.includes(";") && !s.includes(",") ? ";" : (s.includes("\t") ? "\t" : ",");
    return { config, columns: s.split(sep).map((c) => c.trim().replace(/^"|"$/g, "")) };
  }
  return { config, columns: [] };
}

function mappingRow(role = "theta_rel", column = "", unit = "") {
  const roleSel = select(roles(), role, { "aria-label": "role", class: "map-role" });
  const colIn = el("input", { type: "text", value: column, placeholder: "column in the file",
    list: "trial-columns", class: "map-column", "aria-label": "column" });
  const unitSel = el("select", { class: "map-unit", "aria-label": "unit" });
  const fillUnits = () => {
    const keep = unitSel.value || unit;
    replace(unitSel, el("option", { value: "" }, "(as named / SI)"),
      unitChoices(roleSel.value).map((u) => el("option", { value: u, selected: u === keep }, u)));
  };
  roleSel.addEventListener("change", fillUnits);
  fillUnits();
  const row = el("tr", { class: "map-row" }, el("td", {}, roleSel), el("td", {}, colIn),
    el("td", {}, unitSel), el("td", {}, el("button", { type: "button", class: "link",
      title: "remove this row", onclick: () => row.remove() }, "remove")));
  return row;
}

/** {role: "column[unit]"} from the editor, or null when it is empty. */
function readMapping() {
  const out = {};
  for (const row of els.mapRows.querySelectorAll("tr.map-row")) {
    const role = row.querySelector(".map-role").value;
    const column = row.querySelector(".map-column").value.trim();
    const unit = row.querySelector(".map-unit").value;
    if (!column) continue;
    if (out[role]) throw new Error(`mapping: ${role} is mapped twice`);
    out[role] = unit ? `${column}[${unit}]` : column;
  }
  return Object.keys(out).length ? out : null;
}

async function chooseFile(file) {
  chosenFile = file;
  replace(els.fileName, file ? `${file.name} (${fmt(file.size / 1e6, 3)} MB)` : "no file chosen");
  if (!file) return;
  try {
    const { config, columns, binary } = await sniff(file);
    if (config && configNames().includes(config)) els.config.value = config;
    replace(els.columns, columns.map((c) => el("option", { value: c })));
    replace(els.sniffed, binary ? `${binary}: its columns are read on upload`
      : (columns.length ? `columns: ${columns.join(", ")}` : ""));
  } catch {
    replace(els.sniffed, "");
  }
}

function warningsBlock(warnings, testid) {
  if (!warnings || !warnings.length) {
    return el("div", { class: "warnings none", "data-testid": testid }, "no warnings");
  }
  return el("div", { class: "warnings", "data-testid": testid },
    el("ul", {}, warnings.map((w) => el("li", {}, w))));
}

async function upload() {
  clearError(els.uploadBtn);
  if (!chosenFile) {
    showError(els.uploadBtn, "choose a CSV file first (or drop one on the box)", "upload");
    return;
  }
  let mapping;
  try {
    mapping = readMapping();
  } catch (err) {
    showError(els.uploadBtn, err, "upload");
    return;
  }
  // the file as the request body (POST /api/trials/raw): no multipart parsing on the server
  const query = new URLSearchParams({ config: els.config.value,
    name: (els.name.value.trim() || chosenFile.name).slice(0, 200) });
  if (mapping) query.set("mapping", JSON.stringify(mapping));
  if (els.sep.value) query.set("sep", els.sep.value);
  if (els.decimal.value) query.set("decimal", els.decimal.value);
  const matColumns = els.matColumns.value.trim();
  if (matColumns) query.set("columns", matColumns);
  els.uploadBtn.disabled = true;
  replace(els.result, el("p", { class: "muted" }, `uploading ${chosenFile.name}…`));
  try {
    const rec = await api.uploadRaw(`/api/trials/raw?${query}`, chosenFile);
    replace(els.result, el("div", { "data-testid": "upload-result", dataset: { trialId: rec.id } },
      el("p", { class: "note" }, `Stored “${rec.name}” (${rec.config}): ${rec.n} samples at `,
        `${fmt(rec.rate_hz)} Hz, ${fmt(rec.duration_s)} s; columns ${rec.columns.join(", ")}.`),
      el("h3", {}, "Warnings from the server"), warningsBlock(rec.warnings, "upload-warnings")));
    await refreshTrials();
    preview(rec.id);
  } catch (err) {
    replace(els.result);
    showError(els.uploadBtn, err, "upload refused");
  } finally {
    els.uploadBtn.disabled = false;
  }
}

function deleteButton(trial) {
  const btn = el("button", { type: "button", class: "danger", "data-testid": "trial-delete",
    title: "delete this trial from the server" }, "Delete");
  let timer = null;
  btn.addEventListener("click", async (ev) => {
    ev.stopPropagation();
    if (!btn.classList.contains("armed")) {  // a second click within 4 s deletes
      btn.classList.add("armed");
      btn.textContent = "Confirm";
      timer = setTimeout(() => { btn.classList.remove("armed"); btn.textContent = "Delete"; }, 4000);
      return;
    }
    clearTimeout(timer);
    try {
      await api.del(`/api/trials/${trial.id}`);
      if (previewId === trial.id) {
        previewId = null;
        purge(els.plot);
        replace(els.previewTitle, "Choose a trial above.");
      }
      await refreshTrials();
    } catch (err) {
      showError(els.listErr, err, `delete ${trial.name}`);
    }
  });
  return btn;
}

function renderList(list) {
  if (!list.length) {
    replace(els.list, el("p", { class: "muted", "data-testid": "trials-empty" },
      "No trials stored yet: upload one above."));
    return;
  }
  const rows = list.map((t) => ({ ...t, _attrs: { class: `clickable${t.id === previewId
    ? " selected" : ""}`, "data-trial-id": t.id, "data-testid": "trial-row",
  onclick: () => preview(t.id) } }));
  replace(els.list, el("div", { class: "table-wrap" }, table([
    { key: "name", label: "name" },
    { key: "config", label: "config" },
    { key: "n", label: "samples" },
    { key: "rate_hz", label: "rate, Hz", format: (v) => fmt(v) },
    { key: "duration_s", label: "duration, s", format: (v) => fmt(v) },
    { key: "columns", label: "columns", format: (v) => v.join(", ") },
    { key: "warnings", label: "warnings", format: (v) => warningsBlock(v, "trial-warnings") },
    { key: "id", label: "", format: (_, t) => deleteButton(t) },
  ], rows, { id: "trials-table", "data-testid": "trials-table" })));
}

async function preview(id) {
  previewId = id;
  renderList(trials());
  const rec = trialById(id);
  replace(els.previewTitle, rec ? `${rec.name} (${rec.config}, ${rec.n} samples)` : id);
  clearError(els.previewErr);
  try {
    const d = await api.get(`/api/trials/${id}/data?max_points=5000`);
    if (previewId !== id) return;
    const channels = Object.keys(d.columns);
    const fig = overlayFigure(channels, [{ name: "measured", color: "#1f5fbf", t: d.t,
      data: d.columns }], { height: 150 * channels.length + 60 });
    fig.layout.showlegend = false;
    fig.layout.margin = { t: 16 };
    channels.forEach((ch, i) => {
      fig.layout[`yaxis${i ? i + 1 : ""}`].title.text = channelTitle(ch);
    });
    await plot(els.plot, fig.traces, fig.layout);
    els.plot.dataset.trialId = id;
    if (d.decimate > 1) {
      replace(els.previewNote, `every ${d.decimate}th sample shown`);
    } else {
      replace(els.previewNote);
    }
  } catch (err) {
    showError(els.previewErr, err, "preview");
  }
}

export function init(root) {
  els.fileInput = el("input", { type: "file", id: "trial-file", "data-testid": "trial-file",
    accept: ".csv,.txt,text/csv,.parquet,.mat", onchange: () => chooseFile(els.fileInput.files[0] || null) });
  els.fileName = el("span", { class: "file-name", id: "trial-file-name" }, "no file chosen");
  els.sniffed = el("div", { class: "muted small", id: "trial-sniffed" });
  els.drop = el("div", { class: "drop", id: "trial-drop", "data-testid": "trial-drop",
    onclick: (ev) => { if (ev.target === els.drop) els.fileInput.click(); } },
  el("p", {}, "Drop a trial file (CSV, Parquet, MATLAB .mat) here, or "), els.fileInput, el("p", {}, els.fileName),
  els.sniffed);
  for (const type of ["dragenter", "dragover"]) {
    els.drop.addEventListener(type, (ev) => { ev.preventDefault(); els.drop.classList.add("over"); });
  }
  els.drop.addEventListener("dragleave", () => els.drop.classList.remove("over"));
  els.drop.addEventListener("drop", (ev) => {
    ev.preventDefault();
    els.drop.classList.remove("over");
    const file = ev.dataTransfer?.files?.[0];
    if (file) chooseFile(file);
  });
  els.config = select(configNames("pendulum"), "pendulum", { id: "trial-config", "data-testid": "trial-config" });
  els.name = el("input", { type: "text", id: "trial-name", placeholder: "optional",
    "data-testid": "trial-name" });
  els.columns = el("datalist", { id: "trial-columns" });
  els.sep = select([["", "auto (',', or ';' / tab)"], [",", ", (comma)"], [";", "; (semicolon)"],
    ["tab", "tab"]], "", { id: "trial-sep", "data-testid": "trial-sep" });
  els.decimal = select([["", "auto ('.', or ',' when unambiguous)"], [".", ". (point)"],
    [",", ", (comma)"]], "", { id: "trial-decimal", "data-testid": "trial-decimal" });
  els.matColumns = el("input", { type: "text", id: "trial-mat-columns",
    "data-testid": "trial-mat-columns", placeholder: "t,tau_gen,theta_rel[deg]" });
  const format = el("details", { id: "trial-format", "data-testid": "trial-format" },
    el("summary", {}, "File format (CSV separator and decimal mark, MATLAB matrix columns)"),
    el("p", { class: "muted small" }, "A CSV written with ';' or tabs and decimal commas (0,5) ",
      "is read as such when it is unambiguous; say so here otherwise. A MATLAB file (v5, v7 or ",
      "v7.3) may hold one vector per column, a struct of them, or an N x k matrix with its ",
      "column names in a cell array, or named here."),
    el("div", { class: "row" }, field("CSV separator", els.sep),
      field("decimal mark", els.decimal), field("MATLAB matrix columns", els.matColumns)));
  els.mapRows = el("tbody", { id: "trial-mapping-rows" });
  const mapping = el("details", { id: "trial-mapping", "data-testid": "trial-mapping" },
    el("summary", {}, "Column and unit mapping (for headers that are not role names)"),
    el("p", { class: "muted small" }, "Each row reads a role from a column of the file, in the ",
      "unit given (a header like theta_rel[deg] needs no row)."),
    el("table", { class: "data" }, el("thead", {}, el("tr", {}, el("th", {}, "role"),
      el("th", {}, "column"), el("th", {}, "unit"), el("th", {}))), els.mapRows),
    el("button", { type: "button", class: "secondary", id: "trial-mapping-add",
      onclick: () => els.mapRows.append(mappingRow()) }, "Add a row"));
  els.uploadBtn = el("button", { type: "button", id: "trial-upload", "data-testid": "trial-upload",
    onclick: upload }, "Upload");
  els.result = el("div", { id: "trial-upload-result" });
  els.list = el("div", { id: "trials-list" });
  els.listErr = el("div", { class: "error-slot" });
  els.plot = el("div", { class: "plot", id: "trial-preview-plot", "data-testid": "trial-preview-plot" });
  els.previewTitle = el("p", { class: "muted", id: "trial-preview-title" }, "Choose a trial above.");
  els.previewNote = el("p", { class: "muted small" });
  els.previewErr = el("div", { class: "error-slot" });

  replace(root,
    el("div", { class: "card", "data-error-scope": "" }, el("h2", {}, "Upload a trial"), els.drop,
      el("div", { class: "row" }, field("configuration", els.config), field("name", els.name)),
      mapping, format, els.columns, el("div", { class: "row" }, els.uploadBtn),
      el("div", { class: "error-slot" }), els.result),
    el("div", { class: "card" }, el("div", { class: "row" }, el("h2", {}, "Stored trials"),
      el("button", { type: "button", class: "secondary", id: "trials-refresh",
        onclick: () => refreshTrials().catch((e) => showError(els.listErr, e, "refresh")) },
      "Refresh")), els.listErr, els.list),
    el("div", { class: "card" }, el("h2", {}, "Preview"), els.previewTitle, els.previewErr,
      els.plot, els.previewNote));
  renderList(trials());
  on("trials", renderList);
}
