// Checkbox lists of the stored trials of one configuration (training / validation picks),
// rebuilt when trials come and go, keeping what was ticked.

import { on, trialsOf } from "./store.js";
import { checkList, el, replace } from "./ui.js";

export class TrialPicker {
  constructor(id, label) {
    this.node = el("div", { id, "data-testid": id, class: "trial-picker" });
    this.label = label;
    this.id = id;
    this.config = null;  // set by setConfig
    this.list = null;
    on("trials", () => this.render());
  }

  setConfig(config) {
    this.config = config;
    this.render();
  }

  render() {
    const keep = new Set(this.list ? this.list.values() : []);
    const items = trialsOf(this.config).map((t) => ({ value: t.id,
      label: `${t.name} (${Math.round(t.duration_s)} s)`, title: `id ${t.id}` }));
    this.list = checkList(items, { name: this.id, checked: (it) => keep.has(it.value) });
    replace(this.node, el("div", { class: "muted small" }, this.label), this.list.node);
  }

  values() {
    return this.list ? this.list.values() : [];
  }

  set(ids) {
    for (const box of this.list?.boxes || []) box.checked = ids.includes(box.value);
  }
}
