"""The HTML report of a gap diagnosis: self-contained (plotly.js inlined once)."""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from ..core.configs import CHANNEL_LABELS, CHANNEL_UNITS
from ..gap.pipeline.split import MIN_PART_S
from .discovery import discovery_figure, discovery_section, discovery_sentence
from .page import Page, table_html

__all__ = ["write_gap_html", "held_out_sentence", "effect_shares"]

def _spectra_figure(res, name):
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots
    from scipy.signal import welch

    tr, sim, floors = res.trials[name], res.baseline_sims[name], res.floors[name]
    chans = [c for c in floors]
    fig = make_subplots(rows=1, cols=len(chans),
                        subplot_titles=[CHANNEL_LABELS[c] for c in chans])
    for j, ch in enumerate(chans, start=1):
        r = tr.get(ch) - sim.channel(ch)
        f, p = welch(r, fs=1.0 / tr.dt, nperseg=min(r.size, int(20.0 / tr.dt)))
        keep = f > 0
        fig.add_trace(go.Scatter(x=f[keep], y=p[keep], name=f"residual {ch}",
                                 line={"color": "#d62728"}), row=1, col=j)
        ff, fp = np.asarray(floors[ch]["psd_f"]), np.asarray(floors[ch]["psd"])
        k2 = ff > 0
        fig.add_trace(go.Scatter(x=ff[k2], y=fp[k2], name=f"noise floor {ch} "
                                 f"({_floor_words(floors[ch])})",
                                 line={"color": "#7f7f7f", "dash": "dash"}), row=1, col=j)
        fig.update_xaxes(type="log", title_text="Hz", row=1, col=j)
        fig.update_yaxes(type="log", title_text=f"({CHANNEL_UNITS[ch]})^2/Hz", row=1, col=j)
    fig.update_layout(title=f"Residual spectrum of the baseline against the noise floor ({name})",
                      height=380)
    return fig


def _floor_words(fl) -> str:
    """A floor's method and where its noise came from, in a few words."""
    return f"{fl.get('method', '?')}, {fl.get('source', '?')}"


def _regime_figure(where):
    import plotly.graph_objects as go

    rows = [r for r in where.get("regimes", []) if r.get("role", "validation") != "train"]
    rows = rows or where.get("regimes", [])
    fig = go.Figure()
    for ch in dict.fromkeys(r["channel"] for r in rows):
        sel = [r for r in rows if r["channel"] == ch]
        labels = [f"{r['variable']} {r['lo']:g}-{r['hi']:g}" if r.get("hi") is not None
                  else f"{r['variable']} > {r['lo']:g}" for r in sel]
        fig.add_trace(go.Bar(x=labels, y=[r["concentration"] or 0 for r in sel],
                             name=CHANNEL_LABELS.get(ch, ch)))
    fig.add_hline(y=1.0, line_dash="dot")
    fig.update_layout(title="Residual by motion regime: energy share / sample share",
                      barmode="group", height=400, yaxis_title="concentration")
    return fig


def _candidates_figure(doc):
    import plotly.graph_objects as go

    cands = doc["candidates"]
    labels = [f"{c['effect']} @ {c['location']}" for c in cands]
    fig = go.Figure()
    fig.add_trace(go.Bar(x=labels, y=[max(c["screen_dbic"], 0.0) for c in cands],
                         name="screen dBIC", yaxis="y"))
    fig.add_trace(go.Scatter(x=labels, y=[None if c["score"] is None else 100 * c["score"]
                                          for c in cands], mode="markers",
                             marker={"size": 12, "color": "#2ca02c"},
                             name="validation gap closed, %", yaxis="y2"))
    fig.update_layout(title="Candidate effects: screen and re-identification", height=400,
                      yaxis={"title": "dBIC", "type": "log"},
                      yaxis2={"title": "% of gap closed", "overlaying": "y", "side": "right"})
    return fig


def _trajectory_figure(res, name, window=(100.0, 140.0)):
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    tr = res.trials[name]
    base, aug = res.baseline_sims[name], res.augmented_sims.get(name)
    t = tr.t
    t0 = min(window[0], max(t[0], t[-1] - (window[1] - window[0])))
    sel = (t >= t0) & (t <= t0 + window[1] - window[0])
    chans = list(res.floors[name])
    fig = make_subplots(rows=len(chans), cols=1, shared_xaxes=True,
                        subplot_titles=[CHANNEL_LABELS[c] for c in chans])
    for i, ch in enumerate(chans, start=1):
        fig.add_trace(go.Scatter(x=t[sel], y=tr.get(ch)[sel], name="measured",
                                 line={"color": "black"}, showlegend=i == 1), row=i, col=1)
        fig.add_trace(go.Scatter(x=t[sel], y=base.channel(ch)[sel], name="baseline",
                                 line={"color": "#d62728"}, showlegend=i == 1), row=i, col=1)
        if aug is not None:
            fig.add_trace(go.Scatter(x=t[sel], y=aug.channel(ch)[sel], name="with the effect",
                                     line={"color": "#2ca02c", "dash": "dash"},
                                     showlegend=i == 1), row=i, col=1)
        fig.update_yaxes(title_text=CHANNEL_UNITS[ch], row=i, col=1)
    fig.update_xaxes(title_text="t, s", row=len(chans), col=1)
    fig.update_layout(title=f"Validation trajectories before and after ({name})",
                      height=260 * len(chans))
    return fig


def _pct(x):
    return None if x is None else 100.0 * x


def _fit_section(s) -> str:
    """Validation fit per channel and each channel's share of the noise-weighted gap."""
    share = {r["channel"]: r for r in s.get("evidence", [])}
    rows = [{"channel": ch, "before": s["fit_before"][ch], "after": s["fit_after"][ch],
             "ceiling": s["fit_ceiling"][ch], "closed": s["closure_per_channel_pct"][ch],
             "ratio": share.get(ch, {}).get("ratio_to_floor"),
             "share": _pct(share.get(ch, {}).get("share_of_gap"))} for ch in s["fit_before"]]
    return ("<h3>Per-channel evidence and validation fit %</h3>"
            f"<p>Each channel is weighed by its own noise floor: "
            f"{html.escape(s.get('weighting', ''))}. The evidence is carried by "
            f"<b>{html.escape(str(s.get('evidence_channel') or 'no channel'))}</b>.</p>"
            + table_html(rows, [("channel", "channel"), ("ratio", "residual / floor"),
                                ("share", "share of the gap %"), ("before", "fit: baseline"),
                                ("after", "fit: with the effect"),
                                ("ceiling", "fit: noise-limited ceiling"),
                                ("closed", "this channel's gap closed %")]))


def _candidates_section(doc) -> str:
    crow = [{"effect": c["effect"], "location": c["location"],
             "params": ", ".join(f"{k}={val:.4g}" for k, val in c["params"].items()),
             "dbic": c["screen_dbic"], "explained": _pct(c["screen_explained"]),
             "aliased": _pct(c.get("aliased_share")), "alias": c.get("aliased_with") or "",
             "score": _pct(c["score"]), "short": _pct(c.get("short_score"))}
            for c in doc["candidates"]]
    notes = "".join(f"<li><b>{html.escape(c['effect'])} at {html.escape(c['location'])}"
                    f"</b>: {html.escape(c['identifiability'])}</li>"
                    for c in doc["candidates"] if c.get("identifiability"))
    return ("<h3>Candidates (ranked by the deciding score)</h3>"
            + (f"<p>Identifiability of the sensor-side entries:</p><ul>{notes}</ul>"
               if notes else "") + table_html(crow, [
        ("effect", "effect"), ("location", "location"), ("params", "parameters"),
        ("dbic", "screen dBIC"), ("explained", "screen: % of residual"),
        ("aliased", "signature the baseline absorbs %"), ("alias", "most like"),
        ("score", "free run: % of gap closed"),
        ("short", "short simulations: % of gap closed")]))


def _stability_section(where) -> str:
    st = where.get("stability")
    if not st:
        return ""
    rows = [{"trial": r["trial"], "param": r["param"], "baseline": r["baseline"],
             "change": r["change_pct"], "p": r["p_value"],
             "drifts": "drifts" if r["drifts"] else ""} for r in st["rows"]]
    return ("<h3>Parameter stability within each trial</h3>"
            f"<p>{html.escape(st['method'])} {html.escape(st['summary'])}</p>"
            + table_html(rows, [("trial", "trial"), ("param", "parameter"),
                                ("baseline", "baseline value"),
                                ("change", "change over the trial %"), ("p", "p-value"),
                                ("drifts", f"at level {st['level']:.2g}")]))


def _cannot_exclude_html(v) -> str:
    rows = v.get("cannot_exclude") or []
    if not rows:
        return ""
    items = "".join(f"<li>{html.escape(r['effect'])} at {html.escape(r['location'])}: "
                    f"reproduced exactly by {html.escape(', '.join(r['absorbed_by']))}</li>"
                    for r in rows)
    return (f"<p>The verdict none cannot exclude what the baseline's own parameters "
            f"reproduce exactly (no data can show it):</p><ul>{items}</ul>")


def _equivalent_html(v) -> str:
    rows = v.get("equivalent") or []
    items = "".join(f"<li>{html.escape(r['of'].replace('@', ' at '))} cannot be told apart "
                    f"from {html.escape(r['effect'])} at {html.escape(r['location'])}: the "
                    f"same outputs once {html.escape(', '.join(r['with']))} change</li>"
                    for r in rows)
    return f"<p>Exactly equivalent entries:</p><ul>{items}</ul>" if rows else ""


def _matched_html(v) -> str:
    m = v.get("matched_test") or {}
    if m.get("threshold") is None:
        return ""
    lo = ", ".join(f"{name} {m[k]:.1f}" for name, k in (("free run", "log_odds"),
                                                         ("short simulations", "short_log_odds"))
                   if m.get(k) is not None)
    return (f"<p>Held-out likelihood-ratio test of the best candidate against the baseline: "
            f"{html.escape(lo)} (threshold {m['threshold']:.1f}; "
            f"{'significant' if m.get('significant') else 'not significant'}).</p>")


def _first_up(text: str) -> str:
    return text[:1].upper() + text[1:]


def _interval(iv, spec=".1f") -> str:
    return "" if not iv else f"[{iv[0]:{spec}}, {iv[1]:{spec}}]"


def held_out_sentence(doc) -> str:
    """The held-out figure in one line: the closure on the report parts and its interval,
    or why there is none (shared by the HTML report and ``ipwec gap``)."""
    ho, split = doc.get("held_out"), doc.get("split") or {}
    if ho is None:
        if split and not split.get("has_report_part"):
            return (f"no held-out closure: the validation trials are too short to cut (each "
                    f"part needs {MIN_PART_S:g} s); the closure shown is the whole trials'")
        return "no held-out closure in this report"
    if ho.get("error"):
        return f"no held-out closure: {ho['error']}"
    share = split.get("report_share", 0.0)
    where = (f"on the last {100 * share:.0f} % of each validation trial" if share
             else "on the report parts")
    if ho.get("closure_pct") is None:
        return (f"held-out baseline residual {ho['baseline_residual_to_floor']:.3g} x its floor "
                f"{_interval(ho.get('baseline_residual_to_floor_interval'), '.3g')} {where} "
                "(no effect chosen), untouched by any choice")
    return (f"held-out closure {ho['closure_pct']:.1f} % "
            f"{_interval(ho.get('closure_interval_pct'))} {where}, untouched by any choice")


def effect_shares(doc) -> list[dict]:
    """Each chosen effect with what it adds to the held-out closure of the model before it
    (``held_out.models`` in the order the effects were added): effect, model, share_pct,
    closure_pct, closure_interval_pct, residual_to_floor."""
    ho = doc.get("held_out") or {}
    return [{"effect": m["model"].split("+")[-1].replace("@", " at "), **m}
            for m in ho.get("models") or []]


def _split_section(doc) -> str:
    """The selection and report parts, the held-out closure and each effect's share."""
    split, ho = doc.get("split"), doc.get("held_out")
    if not split:
        return ""
    rows = [{"trial": r["trial"], "sel": r["selection_s"], "rep": r["report_s"]}
            for r in split.get("parts", [])]
    out = ["<h3>Selection and report split</h3>",
           f"<p>{html.escape(_first_up(split.get('rule', '')))} (report share "
           f"{100 * split.get('report_share', 0.0):.0f} % of each trial). The closure above "
           f"and the per-channel table are measured on: "
           f"{html.escape(doc['shrink'].get('part', 'the selection part'))}.</p>",
           table_html(rows, [("trial", "validation trial"), ("sel", "selection part, s"),
                             ("rep", "report part, s")]),
           f"<p id='held-out'><b>{html.escape(_first_up(held_out_sentence(doc)))}</b>.</p>"]
    if ho and not ho.get("error"):
        lvl = int(round(100 * ho.get("level", 0.9)))
        out.append(
            f"<p>On the report part ({ho['seconds']:g} s, {ho['blocks']} blocks of "
            f"{ho['block_s']:g} s) the baseline's residual is "
            f"{ho['baseline_residual_to_floor']:.3g} times its noise floor "
            f"{_interval(ho.get('baseline_residual_to_floor_interval'), '.3g')}; intervals are "
            f"{lvl} %: {html.escape(ho.get('method', ''))}. Noise floor there: "
            f"{html.escape(', '.join(ho.get('floor_methods') or []) or 'n/a')}.</p>")
        shares = effect_shares(doc)
        if shares:
            out.append(table_html(
                [{**r, "interval": r["closure_interval_pct"]} for r in shares],
                [("effect", "effect added"), ("model", "model"),
                 ("share_pct", "its share of the held-out closure %"),
                 ("closure_pct", "held-out closure of the model %"),
                 ("interval", f"{lvl} % interval %"),
                 ("residual_to_floor", "residual / floor")]))
    return "".join(out)


def _floor_section(res) -> str:
    """Per trial and channel: the noise floor's method, whether its noise is stated by the
    trial's sensor metadata or estimated from the data, its shape and mains lines."""
    rows = []
    for name, fl in res.floors.items():
        for ch, f in fl.items():
            lines = f.get("lines_hz") or []
            rows.append({"trial": name, "channel": ch, "method": f.get("method"),
                         "source": f.get("source"), "shape": f.get("noise_method"),
                         "rms": float(np.sqrt(f["variance"])) if "variance" in f else None,
                         "unit": CHANNEL_UNITS.get(ch, ""),
                         "lines": ", ".join(f"{x:g}" for x in lines)})
    return ("<h3>Noise floor</h3><p>Each channel's residual is judged against its own noise "
            "floor: <i>periodic</i> (the period-to-period variation of a multisine trial) or "
            "<i>stated</i> (the channel's noise spectrum and the model's response to the "
            "inputs' noise); its noise is <i>stated</i> when the trial's sensor metadata give "
            "it, else <i>estimated</i> from the data. The first figure below plots each "
            "channel's floor spectrum (its method in the legend) against the residual's.</p>"
            + table_html(rows, [("trial", "trial"), ("channel", "channel"),
                                ("method", "floor"), ("source", "noise"),
                                ("shape", "noise shape"), ("rms", "floor RMS"),
                                ("unit", "unit"), ("lines", "mains lines, Hz")]))


def _baseline_section(b) -> str:
    """Bounds the baseline's identification widened, parameters still on a bound, and the
    sensor dynamics the trials state."""
    out = []
    if b.get("bounds_widened"):
        rows = [{**r, "before": r.get("bounds_before"), "after": r.get("bounds_after")}
                for r in b["bounds_widened"]]
        out += ["<h3>Bounds widened for the baseline</h3><p>A parameter identified on a bound "
                "of its range had that bound moved out and the baseline identified again:</p>",
                table_html(rows, [("parameter", "parameter"), ("at", "on the bound"),
                                  ("before", "bounds before"), ("after", "bounds after"),
                                  ("value_before", "value before"),
                                  ("value_after", "value after")])]
    if b.get("at_bound"):
        out.append(f"<p class='warn'>Still on a bound: {html.escape(', '.join(b['at_bound']))}"
                   f".</p>")
    if b.get("known_sensors"):
        items = "".join(f"<li>{html.escape(str(r.get('joint', '')))}: "
                        f"{html.escape(str(r.get('source', '')))}{_lag_text(r)}</li>"
                        for r in b["known_sensors"])
        out.append(f"<p>Known sensor dynamics, held on every model:</p><ul>{items}</ul>")
    hold = b.get("input_hold") or {}
    if hold.get("reading"):
        how = (f"decided {html.escape(str(hold.get('decided', '')))}"
               + (f" (output-error cost held {hold['cost_held']:.4g}, sampled "
                  f"{hold['cost_sampled']:.4g})" if hold.get("cost_held") is not None else ""))
        out.append(f"<p>Torque columns read as <b>{html.escape(str(hold['reading']))}</b>"
                   f": {how}.</p>")
    return "".join(out)


def _lag_text(row: dict) -> str:
    """A known lag's time constant and the range its stated cutoff leaves open."""
    if row.get("tau_v") is None:
        return ""
    rng = row.get("tau_v_range")
    within = (f" within [{1e3 * rng[0]:.3f}, {1e3 * rng[1]:.3f}] ms" if rng else "")
    return html.escape(f"; tau_v = {1e3 * row['tau_v']:.3f} ms{within}, "
                       f"{row.get('tau_v_chosen', '')}")


def write_gap_html(path, res) -> Path:
    """Write the gap report of a :class:`model.gap.GapResult`."""
    doc = res.document
    v, s = doc["verdict"], doc["shrink"]
    verdict = " + ".join(f"{e['effect']} at {e['location']}" for e in v["effects"]) or v["effect"]
    vname = next(k for k in res.trials if k.startswith("validation"))
    page = Page("ipwec gap diagnosis")
    page.add(f"<h1>ipwec: sim-to-real gap of the {html.escape(doc['config'])} model</h1>",
             f"<h2>Verdict: {html.escape(verdict)} (confidence {v['confidence']:.2f})</h2>",
             f"<p>Decided by: {html.escape(v.get('decided_by', 'free-run simulation'))}.</p>",
             f"<p><b>Beyond the catalogue:</b> "
             f"{html.escape(discovery_sentence(doc['discovery']))}</p>"
             if doc.get("discovery") else "",
             f"<p><b>Note:</b> {html.escape(v['note'])}.</p>" if v.get("note") else "",
             _cannot_exclude_html(v), _equivalent_html(v), _matched_html(v),
             f"<p>Where: {html.escape(doc['where'].get('summary', ''))}</p>",
             f"<p>Baseline: {html.escape(doc['baseline']['source'])}. Gap closed on the "
             f"validation trials{' (selection part)' if s.get('part') == 'selection' else ''}"
             f": {s['closure_pct']:.1f} %. "
             f"{html.escape(_first_up(held_out_sentence(doc)))}.</p>")
    page.add(_fit_section(s), _split_section(doc), _baseline_section(doc["baseline"]),
             _candidates_section(doc), discovery_section(doc), _stability_section(doc["where"]),
             _floor_section(res))
    figs = [_spectra_figure(res, vname), _regime_figure(doc["where"]), _candidates_figure(doc),
            _trajectory_figure(res, vname), discovery_figure(res, vname)]
    for fig in figs:
        if fig is not None:
            page.add(page.figure(fig))
    return page.write(path)
