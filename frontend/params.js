// The editable parameter table (GET /api/params/{config}): name, value, unit, bounds.
// `.changed()` gives only the values the user changed, which is what the API wants.

import { paramsInfo } from "./store.js";
import { el, fmt, numberInput, replace, table } from "./ui.js";

export class ParamTable {
  constructor(prefix) {
    this.prefix = prefix;
    this.node = el("div", { class: "table-wrap", id: `${prefix}-params`,
      "data-testid": `${prefix}-params` });
    this.info = null;
    this.inputs = new Map();
  }

  async load(config) {
    this.config = config;
    replace(this.node, el("p", { class: "muted" }, "loading parameters…"));
    const info = await paramsInfo(config);
    if (this.config !== config) return;
    this.info = info;
    this.inputs.clear();
    const rows = info.parameters.map((p) => {
      const input = numberInput(p.default, { "data-name": p.name,
        "aria-label": `${p.name}, ${p.unit}`, oninput: () => mark(input, p) });
      this.inputs.set(p.name, { input, spec: p });
      return { ...p, input, bounds: `${p.lower == null ? "−∞" : fmt(p.lower)} … ${
        p.upper == null ? "∞" : fmt(p.upper)}` };
    });
    replace(this.node, table([
      { key: "name", label: "name", format: (v, r) => el("span", { title: r.description }, v) },
      { key: "input", label: "value", format: (v) => v },
      { key: "unit", label: "unit" },
      { key: "bounds", label: "bounds" },
      { key: "description", label: "description", cls: "muted" },
    ], rows));
  }

  /** {name: value} of the changed entries, or null; throws on a non-number. */
  changed() {
    const out = {};
    for (const [name, { input, spec }] of this.inputs) {
      const v = Number(input.value);
      if (input.value.trim() === "" || !Number.isFinite(v)) {
        throw new Error(`parameter ${name}: "${input.value}" is not a number`);
      }
      if (v !== spec.default) out[name] = v;
    }
    return Object.keys(out).length ? out : null;
  }

  /** Every value as now entered (defaults where unchanged). */
  values() {
    const out = {};
    for (const [name, { input, spec }] of this.inputs) {
      const v = Number(input.value);
      out[name] = Number.isFinite(v) && input.value.trim() !== "" ? v : spec.default;
    }
    return out;
  }

  reset() {
    for (const { input, spec } of this.inputs.values()) {
      input.value = String(spec.default);
      mark(input, spec);
    }
  }
}

function mark(input, spec) {
  input.classList.toggle("changed", Number(input.value) !== spec.default);
}
