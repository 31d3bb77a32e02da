"""Identification results as JSON (the paper's Tables A.1-A.3) and as a self-contained HTML.

Fit % and RMSE are computed over all samples of each trial, per measured channel, for the
``nonlinear`` and ``linear`` models with the estimated parameters, each trial simulated from
its first measured sample (docs/model.md: samples, channels and x0 policy are stated in
the report).
"""

from __future__ import annotations

import html
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..core.configs import CHANNEL_LABELS, MEASURED
from ..data.evaluate import score, simulate_trial
from ..data.metrics import DISPLAY_UNITS
from ..core.errors import SimulationDiverged
from ..identification.fit import IdentifyResult
from ..data.trials import Trial
from .page import Page, table_html

__all__ = ["fit_tables", "result_document", "write_html_report"]

def _trial_scores(config, params, trial: Trial, name: str):
    row = {"trial": name, "samples": trial.n}
    for variant in ("nonlinear", "linear"):
        try:
            res = simulate_trial(trial, config, params, variant=variant, x0="first-sample")
            row[variant] = score(trial, res)
        except SimulationDiverged as exc:
            row[variant] = {"diverged": str(exc)}
    return row


def fit_tables(config, params, train: dict[str, Trial], validate: dict[str, Trial]) -> dict:
    """{"train": [...], "validation": [...], "average_train": {...}} of fit % and RMSE."""
    out: dict[str, Any] = {
        "train": [_trial_scores(config, params, t, n) for n, t in train.items()],
        "validation": [_trial_scores(config, params, t, n) for n, t in validate.items()]}
    avg: dict[str, dict[str, dict]] = {}
    for variant in ("nonlinear", "linear"):
        for ch in MEASURED[config]:
            vals = [r[variant][ch] for r in out["train"] if ch in r.get(variant, {})]
            if vals:
                avg.setdefault(variant, {})[ch] = {
                    "fit_percent": float(np.mean([v["fit_percent"] for v in vals])),
                    "rmse": float(np.mean([v["rmse"] for v in vals])),
                    "rmse_unit": vals[0]["rmse_unit"]}
    out["average_train"] = avg
    out["policy"] = ("all samples of each trial; channels " + ", ".join(MEASURED[config]) +
                     "; x0 = first measured sample; RMSE in deg and deg/s")
    return out


def _clean(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, (np.floating, np.integer)):
        return _clean(x.item())
    return x


def result_document(result: IdentifyResult, train: dict[str, Trial],
                    validate: dict[str, Trial]) -> dict:
    """RESULT.json content: estimates, table, fit, rmse, warnings, method, elapsed_s, ..."""
    fits = fit_tables(result.config, result.params, train, validate)

    def pick(key):
        return {part: [{"trial": r["trial"],
                        **{v: {ch: s[key] for ch, s in r[v].items() if isinstance(s, dict)}
                           for v in ("nonlinear", "linear") if "diverged" not in r[v]}}
                       for r in fits[part]] for part in ("train", "validation")}

    doc = {
        "config": result.config,
        "estimates": result.estimates,
        "params": result.params.to_dict(),
        "table": result.table(),
        "combinations": result.combinations,
        "free": list(result.free),
        "correlation": {"names": list(result.free), "matrix": result.correlation},
        "fit": pick("fit_percent"),
        "rmse": pick("rmse"),
        "fit_average_train": fits["average_train"],
        "score_policy": fits["policy"],
        "warnings": result.warnings,
        "method": result.method,
        "stages": result.stages,
        "iterations": result.iterations,
        "simulations": result.simulations,
        "elapsed_s": result.elapsed_s,
    }
    return _clean(doc)


def _fit_rows(doc: dict) -> list[dict]:
    rows = []
    avg = doc["fit_average_train"]
    val = doc["fit"]["validation"][0] if doc["fit"]["validation"] else {}
    val_r = doc["rmse"]["validation"][0] if doc["rmse"]["validation"] else {}
    for variant in ("nonlinear", "linear"):
        for ch, s in avg.get(variant, {}).items():
            rows.append({"model": variant, "output": CHANNEL_LABELS[ch],
                         "fit_train_avg": s["fit_percent"],
                         "fit_validation": val.get(variant, {}).get(ch),
                         "rmse_train_avg": s["rmse"],
                         "rmse_validation": val_r.get(variant, {}).get(ch),
                         "unit": s["rmse_unit"]})
    return rows


def _overlay_figure(config, params, trial: Trial, title: str, window=(100.0, 130.0)):
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    nl = simulate_trial(trial, config, params, variant="nonlinear")
    try:
        li = simulate_trial(trial, config, params, variant="linear")
    except SimulationDiverged:
        li = None
    t = trial.t
    lo, hi = window if t[-1] > window[1] else (t[0], min(t[-1], t[0] + 30.0))
    sel = (t >= lo) & (t <= hi)
    idx = np.flatnonzero(sel)[::5]
    inputs = [r for r in ("tau_swing", "tau_gen") if trial.has(r)]
    chans = MEASURED[config]
    rows = len(inputs) + len(chans)
    fig = make_subplots(rows=rows, cols=1, shared_xaxes=True, vertical_spacing=0.03)
    k = 1
    for r in inputs:
        fig.add_trace(go.Scatter(x=t[idx], y=trial.get(r)[idx], name=r, line=dict(width=1)),
                      row=k, col=1)
        fig.update_yaxes(title_text=f"{r} [N m]", row=k, col=1)
        k += 1
    for ch in chans:
        deg = np.rad2deg
        unit = DISPLAY_UNITS[ch][0]
        fig.add_trace(go.Scatter(x=t[idx], y=deg(trial.get(ch)[idx]), name="measured",
                                 line=dict(color="#1f77b4", width=1.5),
                                 showlegend=k == len(inputs) + 1), row=k, col=1)
        fig.add_trace(go.Scatter(x=t[idx], y=deg(nl.channel(ch)[idx]), name="nonlinear",
                                 line=dict(color="#d62728", dash="dash", width=1.5),
                                 showlegend=k == len(inputs) + 1), row=k, col=1)
        if li is not None:
            fig.add_trace(go.Scatter(x=t[idx], y=deg(li.channel(ch)[idx]), name="linear",
                                     line=dict(color="#2ca02c", dash="dot", width=1),
                                     showlegend=k == len(inputs) + 1), row=k, col=1)
        fig.update_yaxes(title_text=f"{CHANNEL_LABELS[ch]} [{unit}]", row=k, col=1)
        k += 1
    fig.update_xaxes(title_text="time [s]", row=rows, col=1)
    fig.update_layout(title=title, height=180 * rows + 80, margin=dict(l=70, r=20, t=50, b=40))
    return fig


def write_html_report(path, sections: list[dict]) -> Path:
    """A self-contained HTML report (plotly.js inlined once; opens with no internet).

    Each section: {"title", "doc" (result_document), "params", "config", "validation"
    (Trial), "note"}.
    """
    page = Page("ipwec identification report")
    page.add("<h1>ipwec: identification report</h1>")
    for sec in sections:
        doc = sec["doc"]
        page.add(f"<h2>{html.escape(sec['title'])}</h2><p>{html.escape(sec.get('note', ''))}"
                 f"</p><p>Method: {html.escape(doc['method'])}; {doc['iterations']} "
                 f"iterations, {doc['simulations']} simulations, "
                 f"{doc['elapsed_s']:.1f} s. {html.escape(doc['score_policy'])}.</p>")
        page.add("<h3>Parameters (Table A.1; SI units, theta_s in rad)</h3>")
        page.add(table_html(doc["table"], [
            ("name", "parameter"), ("unit", "unit"), ("initial", "initial"), ("min", "min"),
            ("max", "max"), ("estimate", "estimate"), ("deviation_percent", "deviation %"),
            ("stderr", "std. error"), ("ci95", "95 % interval"),
            ("identifiable", "identifiable")]))
        if doc["combinations"]:
            rows = [{"name": k, **v} for k, v in doc["combinations"].items()]
            page.add("<h3>Identifiable combinations</h3>" + table_html(rows, [
                ("name", "combination"), ("initial", "initial"), ("estimate", "estimate"),
                ("stderr", "std. error"), ("identifiable", "identifiable"), ("note", "note")]))
        for w in doc["warnings"]:
            page.add(f"<p class='warn'>warning: {html.escape(w)}</p>")
        page.add("<h3>Fit % and RMSE (Tables A.2, A.3)</h3>" + table_html(_fit_rows(doc), [
            ("model", "model"), ("output", "output"), ("fit_train_avg", "fit % train avg"),
            ("fit_validation", "fit % validation"), ("rmse_train_avg", "RMSE train avg"),
            ("rmse_validation", "RMSE validation"), ("unit", "unit")]))
        for extra in sec.get("extra", []):
            page.add(f"<h3>{html.escape(extra['heading'])}</h3>"
                     + table_html(extra["rows"], extra["cols"]))
            if extra.get("text"):
                page.add(f"<p>{html.escape(extra['text'])}</p>")
        fig = _overlay_figure(sec["config"], sec["params"], sec["validation"],
                              f"{sec['title']}: validation trial, measured vs models")
        page.add(page.figure(fig))
    return page.write(path)
