// The editable parameter table (GET /api/params/{config}): name, value, unit, bounds.
// `.changed()` gives only the values the user changed, which is what the API wants;
// `.bounds()` the bounds the user edited ({name: [lower, upper]}, the request's `bounds`:
// the paper's bounds are the default, widened here for a value beyond them).

import { paramsInfo } from "./store.js";
import { el, fmt, numberInput, replace, table } from "./ui.js";

export class ParamTable {
  constructor(prefix) {
    this.prefix = prefix;
    this.node = el("div", { class: "table-wrap", id: `${prefix}-params`,
      "data-testid": `${prefix}-params` });
    this.info = null;
    this.inputs = new Map();
    this.boundInputs = new Map();
  }

  async load(config) {
    this.config = config;
    replace(this.node, el("p", { class: "muted" }, "loading parameters…"));
    const info = await paramsInfo(config);
    if (this.config !== config) return;
    this.info = info;
    this.inputs.clear();
    this.boundInputs.clear();
    const rows = info.parameters.map((p) => {
      const input = numberInput(p.default, { "data-name": p.name,
        "aria-label": `${p.name}, ${p.unit}`, oninput: () => mark(input, p) });
      this.inputs.set(p.name, { input, spec: p });
      if (p.lower == null || p.upper == null) {  // a rig constant: no finite range to edit
        return { ...p, input, bounds: `${p.lower == null ? "−∞" : fmt(p.lower)} … ${
          p.upper == null ? "∞" : fmt(p.upper)}` };
      }
      const lo = boundInput(p, "lower");
      const hi = boundInput(p, "upper");
      this.boundInputs.set(p.name, { lo, hi, spec: p });
      return { ...p, input, bounds: el("span", { class: "bounds-edit" }, lo, " … ", hi) };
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

  /** {name: [lower, upper]} of the bounds edited away from the paper's, or null; throws
   *  on a non-number or a lower bound not below the upper one (the server checks physical
   *  sense and names the parameter). */
  bounds() {
    const out = {};
    for (const [name, { lo, hi, spec }] of this.boundInputs) {
      const a = Number(lo.value);
      const b = Number(hi.value);
      for (const [input, v, which] of [[lo, a, "lower"], [hi, b, "upper"]]) {
        if (input.value.trim() === "" || !Number.isFinite(v)) {
          throw new Error(`${which} bound of ${name}: "${input.value}" is not a number`);
        }
      }
      if (!(a < b)) throw new Error(`bounds of ${name}: lower ${a} must be below upper ${b}`);
      if (a !== spec.lower || b !== spec.upper) out[name] = [a, b];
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
    for (const { lo, hi, spec } of this.boundInputs.values()) {
      lo.value = String(spec.lower);
      hi.value = String(spec.upper);
      markBound(lo, spec.lower);
      markBound(hi, spec.upper);
    }
  }
}

/** An input for the lower or upper bound of a parameter (the paper's as the default). */
function boundInput(spec, which) {
  const paper = spec[which];
  const input = numberInput(paper, { class: "bound", "data-param": spec.name,
    "data-bound": which, "aria-label": `${which} bound of ${spec.name}, ${spec.unit}`,
    title: `${which} bound (the paper's: ${fmt(paper)} ${spec.unit}); widen it for a value `
      + "beyond", oninput: () => markBound(input, paper) });
  return input;
}

function markBound(input, paper) {
  input.classList.toggle("changed", Number(input.value) !== paper);
}

function mark(input, spec) {
  input.classList.toggle("changed", Number(input.value) !== spec.default);
}
