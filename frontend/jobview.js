// One job shown in a panel: start it, a progress bar with a cancel button, and the result
// handed to the panel when it succeeds. The panel can also be pointed at any stored job of
// its kind (the Jobs list, or a reload restoring the latest one).

import { cancelJob, submitJob, TERMINAL } from "./api.js";
import { clearError, showError } from "./errors.js";
import { jobResult, on, registerJobKind, trackJob } from "./store.js";
import { el, replace } from "./ui.js";

const STATUS_WORDS = {
  queued: "queued",
  running: "running",
  succeeded: "done",
  failed: "failed",
  cancelled: "cancelled",
};

export class JobView {
  /**
   * kind: "identify" | "sweep" | "gap" | "power"; prefix: id prefix ("id" -> #id-progress,
   * #id-cancel); tab: the panel's tab; errorAnchor: where refusals are shown;
   * onResult(result, job): draw it; onClear(): forget the previous drawing;
   * onShow(job): put the job's request back into the controls.
   */
  constructor({ kind, prefix, tab, errorAnchor, onResult, onClear = () => {}, onShow = () => {} }) {
    Object.assign(this, { kind, prefix, errorAnchor, onResult, onClear, onShow });
    this.current = null;
    this.fill = el("div", { class: "fill" });
    this.bar = el("div", { class: "bar", role: "progressbar", "aria-valuemin": 0,
      "aria-valuemax": 100, "aria-valuenow": 0 }, this.fill);
    this.text = el("span", { class: "job-text", "data-testid": `${prefix}-job-text` });
    this.cancelBtn = el("button", { type: "button", id: `${prefix}-cancel`,
      "data-testid": `${prefix}-cancel`, class: "secondary", onclick: () => this.cancel() },
    "Cancel");
    this.node = el("div", { class: "job-progress", id: `${prefix}-progress`,
      "data-testid": `${prefix}-progress`, hidden: true }, this.bar, this.text, this.cancelBtn);
    on("job", (job) => {
      if (job.id === this.current) this.update(job);
    });
    on("jobs-loaded", (jobs) => {
      if (this.current) return;
      const mine = jobs.filter((j) => j.kind === kind).sort((a, b) => b.created - a.created);
      if (mine.length) this.show(mine[0]);
    });
    registerJobKind(kind, { tab, open: (job) => this.show(job) });
  }

  update(job) {
    const pct = Math.round(100 * (job.progress || 0));
    this.node.hidden = false;
    this.node.dataset.status = job.status;
    this.node.dataset.jobId = job.id;
    this.fill.style.width = `${pct}%`;
    this.bar.setAttribute("aria-valuenow", String(pct));
    const words = STATUS_WORDS[job.status] || job.status;
    const msg = job.message && job.message !== job.status && job.message !== words
      ? ` · ${job.message}` : "";
    replace(this.text, `${this.kind} ${job.id}: ${words}${msg}`,
      job.status === "running" ? ` (${pct} %)` : "");
    this.cancelBtn.hidden = TERMINAL.includes(job.status);
  }

  /** Submit a new job with this request body. */
  async start(body) {
    clearError(this.errorAnchor);
    let job;
    try {
      job = await submitJob(this.kind, body);
    } catch (err) {
      showError(this.errorAnchor, err, `${this.kind} not started`);
      return null;
    }
    this.show(job, { fromForm: true });
    return job;
  }

  /** Point the panel at `job`: progress while it runs, the result when it is done. */
  show(job, { fromForm = false } = {}) {
    if (job.id === this.current && this.rendered === job.id) return;  // already on show
    this.current = job.id;
    this.rendered = null;
    this.onClear();
    if (!fromForm) {
      Promise.resolve().then(() => this.onShow(job)).catch((err) => {
        console.warn("could not restore the controls of job", job.id, err);
      });
    }
    clearError(this.errorAnchor);
    this.update(job);
    trackJob(job).then((final) => this.finish(final)).catch((err) => {
      if (job.id === this.current) showError(this.errorAnchor, err, `following ${this.kind}`);
    });
  }

  async finish(job) {
    if (job.id !== this.current) return;
    this.update(job);
    if (job.status === "succeeded") {
      try {
        const result = await jobResult(job.id);
        if (job.id === this.current) {
          this.rendered = job.id;
          await this.onResult(result, job);
        }
      } catch (err) {
        showError(this.errorAnchor, err, `${this.kind} result`);
      }
    } else if (job.status === "failed") {
      showError(this.errorAnchor, job.error || job.message, `${this.kind} failed`);
    }
  }

  async cancel() {
    if (!this.current) return;
    try {
      const job = await cancelJob(this.current);
      this.update(job);
    } catch (err) {
      showError(this.errorAnchor, err, "cancel");
    }
  }
}
