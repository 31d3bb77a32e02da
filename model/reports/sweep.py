"""Heatmaps of a metric sweep, like the paper's Figures 7, 8, 10 and 11 (self-contained HTML)."""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from ..core.configs import CHANNEL_LABELS
from ..data.metrics import DISPLAY_UNITS
from .page import Page

__all__ = ["sweep_figures", "write_sweep_html"]

def _heatmap(doc, values, title, unit, colorscale):
    import plotly.graph_objects as go

    z = np.array([[np.nan if v is None else v for v in row] for row in values], dtype=float)
    f, a = doc["frequencies"], doc["amplitudes"]
    fig = go.Figure(go.Contour(
        x=f, y=a, z=z, colorscale=colorscale, contours={"coloring": "heatmap",
                                                       "showlabels": True},
        line={"width": 0.6, "color": "rgba(0,0,0,0.45)"},
        colorbar={"title": {"text": unit}},
        hovertemplate="f %{x:.3g} Hz<br>A %{y:.3g} N m<br>%{z:.4g} " + unit + "<extra></extra>"))
    bad_f, bad_a, text = [], [], []
    for i, row in enumerate(doc["steady"]):
        for j, ok in enumerate(row):
            if not ok:
                bad_f.append(f[j])
                bad_a.append(a[i])
                text.append("not steady")
    for fl in doc["flags"]:
        bad_f.append(fl["frequency"])
        bad_a.append(fl["amplitude"])
        text.append(", ".join(fl["flags"]))
    if bad_f:
        fig.add_trace(go.Scatter(x=bad_f, y=bad_a, mode="markers", text=text,
                                 marker={"symbol": "x", "color": "black", "size": 7},
                                 name="flagged", hovertemplate="%{text}<extra></extra>"))
    fig.update_layout(title=title, height=430, margin={"t": 60},
                      xaxis_title="frequency, Hz", yaxis_title=f"{doc['input']} amplitude, N m")
    return fig


def sweep_figures(doc: dict) -> list:
    """One heatmap per channel and metric: RMSE, THD, fit (from SWEEP.json's dict)."""
    figs = []
    for ch in doc["info"]["channels"]:
        unit = DISPLAY_UNITS[ch][0]
        name = CHANNEL_LABELS[ch]
        figs.append(_heatmap(doc, doc["rmse"][ch], f"RMSE nonlinear vs linear: {name} [{unit}]",
                             unit, "Viridis"))
        figs.append(_heatmap(doc, doc["thd"][ch], f"THD of the nonlinear model: {name} [%]",
                             "%", "Magma"))
        figs.append(_heatmap(doc, doc["fit"][ch], f"Fit of linear to nonlinear: {name} [%]",
                             "%", "RdYlGn"))
    return figs


def write_sweep_html(path, docs: list[dict]) -> Path:
    """Write the maps of one or more sweeps (one section per configuration)."""
    page = Page("ipwec sweep")
    page.add("<h1>ipwec: where the linear model can stand in for the nonlinear one</h1>")
    for doc in docs:
        n_steady = sum(sum(row) for row in doc["steady"])
        n = len(doc["amplitudes"]) * len(doc["frequencies"])
        page.add(f"<h2>{html.escape(doc['config'])}: sine on {html.escape(doc['input'])}"
                 f"</h2><p>{len(doc['amplitudes'])} amplitudes x "
                 f"{len(doc['frequencies'])} frequencies; steady state reached at "
                 f"{n_steady} of {n} points; {len(doc['flags'])} flagged points (x); "
                 f"initial state: {html.escape(doc['info']['x0'])}; computed in "
                 f"{doc['elapsed_s']:.1f} s.</p><div class='grid'>")
        for fig in sweep_figures(doc):
            page.add("<div>" + page.figure(fig) + "</div>")
        page.add("</div>")
    return page.write(path)
