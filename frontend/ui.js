// Small DOM helpers shared by the panels: elements, tables, number formatting.

/**
 * el("button", {class: "primary", "data-testid": "x", onclick: fn}, "Run") -> element.
 * Keys starting with "on" add listeners; `dataset`, `style` objects are merged; other
 * keys become attributes (false/null are left out, true sets an empty attribute).
 */
export function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs || {})) {
    if (value === false || value == null) continue;
    if (key.startsWith("on") && typeof value === "function") {
      node.addEventListener(key.slice(2), value);
    } else if (key === "dataset") {
      Object.assign(node.dataset, value);
    } else if (key === "style" && typeof value === "object") {
      Object.assign(node.style, value);
    } else if (key === "value" || key === "checked" || key === "selected") {
      node[key] = value;
    } else {
      node.setAttribute(key, value === true ? "" : String(value));
    }
  }
  append(node, children);
  return node;
}

function append(node, children) {
  for (const child of children.flat(Infinity)) {
    if (child == null || child === false) continue;
    node.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
}

/** Replace the children of `node`. */
export function replace(node, ...children) {
  node.replaceChildren();
  append(node, children);
  return node;
}

/** A number for a table cell: 4 significant digits, "—" for null/NaN. */
export function fmt(value, digits = 4) {
  if (value == null || (typeof value === "number" && !Number.isFinite(value))) return "—";
  if (typeof value !== "number") return String(value);
  if (value === 0) return "0";
  const a = Math.abs(value);
  if (a >= 1e6 || a < 1e-3) return value.toExponential(digits - 1);
  return Number(value.toPrecision(digits)).toString();
}

export function fmtPercent(value, digits = 2) {
  return value == null || !Number.isFinite(value) ? "—" : `${value.toFixed(digits)} %`;
}

/**
 * A table. columns: [{key, label, format?(value, row) -> string|Node, title?, cls?}].
 */
export function table(columns, rows, attrs = {}) {
  const head = el("tr", {}, columns.map((c) => el("th", { title: c.title, scope: "col" },
    c.label)));
  const body = rows.map((row) => el("tr", row._attrs || {}, columns.map((c) => {
    const raw = typeof c.key === "function" ? c.key(row) : row[c.key];
    const shown = c.format ? c.format(raw, row) : (typeof raw === "number" ? fmt(raw) : raw);
    return el("td", { class: c.cls, "data-col": typeof c.key === "string" ? c.key : null },
      shown ?? "—");
  })));
  return el("table", { class: "data", ...attrs }, el("thead", {}, head), el("tbody", {}, body));
}

/** <select> of [value, label] pairs (or plain strings). */
export function select(options, value, attrs = {}) {
  return el("select", attrs, options.map((o) => {
    const [v, label] = Array.isArray(o) ? o : [o, o];
    return el("option", { value: v, selected: v === value }, label);
  }));
}

/** A labelled control: <label>text <control></label>. */
export function field(label, control, attrs = {}) {
  return el("label", { class: "field", ...attrs }, el("span", {}, label), control);
}

/** A number input. */
export function numberInput(value, attrs = {}) {
  return el("input", { type: "number", step: "any", value: String(value), ...attrs });
}

/** Read a finite number out of an input, or throw an Error naming the field. */
export function readNumber(input, name) {
  const v = Number(input.value);
  if (input.value.trim() === "" || !Number.isFinite(v)) {
    throw new Error(`${name}: "${input.value}" is not a number`);
  }
  return v;
}

/** lo / hi / n inputs for a grid; `.read()` gives {lo, hi, n} or throws. */
export function gridInputs(prefix, name, { lo, hi, n }, unit) {
  const inputs = {
    lo: numberInput(lo, { id: `${prefix}-lo`, "aria-label": `${name} from` }),
    hi: numberInput(hi, { id: `${prefix}-hi`, "aria-label": `${name} to` }),
    n: numberInput(n, { id: `${prefix}-n`, min: 1, step: 1, "aria-label": `${name} points` }),
  };
  const node = el("fieldset", { class: "grid-inputs" }, el("legend", {}, `${name}, ${unit}`),
    field("from", inputs.lo), field("to", inputs.hi), field("points", inputs.n));
  return {
    node,
    inputs,
    read() {
      const g = { lo: readNumber(inputs.lo, `${name} from`), hi: readNumber(inputs.hi,
        `${name} to`), n: readNumber(inputs.n, `${name} points`) };
      if (!Number.isInteger(g.n) || g.n < 1) throw new Error(`${name} points: a whole number >= 1`);
      if (g.n > 1 && !(g.hi > g.lo)) throw new Error(`${name}: "to" must be above "from"`);
      return g;
    },
  };
}

/** Checkbox list; `.values()` gives the checked values. */
export function checkList(items, { name, checked = () => false, testid } = {}) {
  const node = el("div", { class: "checklist", id: testid, "data-testid": testid, role: "group" });
  const boxes = items.map((it) => {
    const box = el("input", { type: "checkbox", name, value: it.value, checked: checked(it) });
    node.append(el("label", { class: "check", title: it.title }, box, " ", it.label));
    return box;
  });
  if (!items.length) node.append(el("p", { class: "muted" }, "none"));
  return {
    node,
    boxes,
    values: () => boxes.filter((b) => b.checked).map((b) => b.value),
    setAll: (on) => boxes.forEach((b) => { b.checked = on; }),
  };
}

/** A short relative time ("12 s ago", "3 min ago", a date for older). */
export function ago(epochSeconds) {
  if (!epochSeconds) return "";
  const s = Date.now() / 1000 - epochSeconds;
  if (s < 60) return `${Math.max(0, Math.round(s))} s ago`;
  if (s < 3600) return `${Math.round(s / 60)} min ago`;
  if (s < 86400) return `${Math.round(s / 3600)} h ago`;
  return new Date(epochSeconds * 1000).toLocaleString();
}

export function download(name, text, type = "application/json") {
  const url = URL.createObjectURL(new Blob([text], { type }));
  const a = el("a", { href: url, download: name });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 1000);
}
