"""Figures of the linear model and of the power take-off (plotly, self-contained HTML).

- :func:`bode_data` / :func:`bode_figure`: magnitude and phase of
  :func:`model.frequency_response` (the exact LTI linearisation at the zero-input rest
  state, Coulomb terms dropped) from each input torque to each output, with the natural
  frequencies of :func:`model.modes` marked. Magnitudes are in dB re 1 rad/(N m) for the
  angle outputs and re 1 rad/s/(N m) for the velocity outputs; phases in deg, unwrapped.
- :func:`power_figure`: the heatmap of a :func:`model.analysis.power.power_map` with contours, the
  best damping on the grid and the linear-model optimal damping per frequency.
- :func:`power_series_figure`: torque, pendulum velocity and absorbed power of one run.
- :func:`write_figures_html`: one HTML file with plotly.js inlined (opens offline).
"""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from ..core.configs import CHANNEL_UNITS
from ..sim.lti import frequency_response, modes
from ..core.params import ParamSet
from .page import Page

__all__ = ["bode_data", "bode_figure", "power_figure", "power_series_figure",
           "write_figures_html", "DEFAULT_FREQUENCIES"]

#: default frequency grid of a Bode plot: 400 log-spaced points over [0.05, 3] Hz
DEFAULT_FREQUENCIES = np.logspace(np.log10(0.05), np.log10(3.0), 400)

_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd")
_TINY = 1e-300  # floor of |H| so that dB stays finite for an exactly zero response


def bode_data(config: str, params: ParamSet, frequencies=None) -> dict:
    """Frequency response and modes as plain numbers (lists, finite, JSON-ready).

    {"config", "frequency_hz", "modes" (natural frequency, damping ratio, stable),
    "responses": [{"input", "output", "unit", "magnitude", "magnitude_db", "phase_deg"}]}.
    """
    f = DEFAULT_FREQUENCIES if frequencies is None else np.asarray(frequencies, dtype=float)
    fr = frequency_response(config, params, f)
    H = fr["H"]
    responses = []
    for j, inp in enumerate(fr["inputs"]):
        # output unit per input unit: rad/(N m), rad/s/(N m)
        for i, out in enumerate(fr["outputs"]):
            h = H[:, i, j]
            mag = np.abs(h)
            phase = np.where(mag > 0, np.angle(h), 0.0)
            responses.append({
                "input": inp, "output": out,
                "unit": f"{CHANNEL_UNITS[out]}/({CHANNEL_UNITS[inp]})",
                "magnitude": mag.tolist(),
                "magnitude_db": (20.0 * np.log10(np.maximum(mag, _TINY))).tolist(),
                "phase_deg": np.rad2deg(np.unwrap(phase)).tolist()})
    ms = [{"natural_frequency_hz": float(m["natural_frequency_hz"]),
           "damping_ratio": float(m["damping_ratio"]), "stable": bool(m["stable"])}
          for m in modes(config, params)]
    return {"config": config, "frequency_hz": np.asarray(fr["frequency_hz"]).tolist(),
            "modes": ms, "responses": responses,
            "units": {"frequency_hz": "Hz", "magnitude": "see each response's unit",
                      "magnitude_db": "dB re 1 unit", "phase_deg": "deg"}}


def bode_figure(config: str, params: ParamSet, frequencies=None):
    """Bode plot (plotly Figure): one column per input, magnitude (dB) above phase (deg).

    Natural frequencies of the LTI model are dotted vertical lines, labelled in the
    magnitude panels.
    """
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    d = bode_data(config, params, frequencies)
    inputs = list(dict.fromkeys(r["input"] for r in d["responses"]))
    f = d["frequency_hz"]
    fig = make_subplots(rows=2, cols=len(inputs), shared_xaxes=True, vertical_spacing=0.06,
                        horizontal_spacing=0.08,
                        subplot_titles=[f"from {u} [N m]" for u in inputs] + [""] * len(inputs))
    outs = list(dict.fromkeys(r["output"] for r in d["responses"]))
    for r in d["responses"]:
        col = inputs.index(r["input"]) + 1
        k = outs.index(r["output"])
        colour = _COLOURS[k % len(_COLOURS)]
        name = f"{r['output']} [{r['unit']}]"
        fig.add_trace(go.Scatter(x=f, y=r["magnitude_db"], name=name, legendgroup=name,
                                 showlegend=col == 1, line=dict(color=colour, width=1.6)),
                      row=1, col=col)
        fig.add_trace(go.Scatter(x=f, y=r["phase_deg"], name=name, legendgroup=name,
                                 showlegend=False, line=dict(color=colour, width=1.6)),
                      row=2, col=col)
    db = np.concatenate([r["magnitude_db"] for r in d["responses"]])
    db = db[db > -600]
    ph = np.concatenate([r["phase_deg"] for r in d["responses"]])
    spans = {1: (float(db.min()), float(db.max())) if db.size else (-1.0, 1.0),
             2: (float(ph.min()), float(ph.max()))}
    fmin, fmax = min(f), max(f)
    for i, m in enumerate(d["modes"], 1):
        fn = m["natural_frequency_hz"]
        if not (fmin <= fn <= fmax):
            continue
        label = f"mode {i}: {fn:.3f} Hz (zeta {m['damping_ratio']:.3g})"
        for col in range(1, len(inputs) + 1):
            for row in (1, 2):
                lo, hi = spans[row]
                # the short label sits at a different height for each mode, so close modes
                # do not print over each other; the full one is in the legend and on hover
                y_text = hi - (i - 1) * 0.08 * (hi - lo)
                fig.add_trace(go.Scatter(
                    x=[fn, fn, fn], y=[lo, y_text, hi],
                    mode="lines+text" if row == 1 else "lines",
                    text=["", f"{fn:.3f} Hz", ""] if row == 1 else None,
                    textposition="middle right",
                    line=dict(color="#555", dash="dot", width=1), name=label,
                    legendgroup=f"mode{i}", showlegend=row == 1 and col == 1,
                    hovertemplate=label + "<extra></extra>"), row=row, col=col)
    for col in range(1, len(inputs) + 1):
        fig.update_xaxes(type="log", row=1, col=col)
        fig.update_xaxes(type="log", title_text="frequency [Hz]", row=2, col=col)
    fig.update_yaxes(title_text="magnitude [dB re 1 rad/(N m) or 1 rad/s/(N m)]", row=1, col=1)
    fig.update_yaxes(title_text="phase [deg]", row=2, col=1)
    fig.update_layout(title=f"{config}: frequency response of the LTI model (Coulomb dropped)",
                      height=720, margin=dict(l=80, r=20, t=70, b=50))
    return fig


def power_figure(map_result: dict):
    """Heatmap of a power map (mean absorbed power, W) over frequency and damping, with
    contour lines, the best damping on the grid and the linear-model optimum per frequency."""
    import plotly.graph_objects as go

    F = np.asarray(map_result["frequencies"], dtype=float)
    C = np.asarray(map_result["dampings"], dtype=float)
    P = np.asarray(map_result["power_w"], dtype=float)
    # an object array, None where not finite (plotly's gaps); numpy's stubs refuse None
    z = np.where(np.isfinite(P), P, None).tolist()  # type: ignore[call-overload]
    fig = go.Figure()
    fig.add_trace(go.Heatmap(x=F, y=C, z=z, colorscale="Viridis", name="mean power",
                             colorbar=dict(title="mean absorbed power [W]"),
                             hovertemplate="f %{x:.4g} Hz<br>c %{y:.4g} N m s/rad<br>"
                                           "P %{z:.4g} W<extra></extra>"))
    if F.size > 1 and C.size > 1:
        fig.add_trace(go.Contour(x=F, y=C, z=z, showscale=False, name="contours",
                                 contours=dict(coloring="lines", showlabels=True,
                                               labelfont=dict(color="white", size=10)),
                                 line=dict(color="white", width=1), hoverinfo="skip"))
    lo = map_result.get("linear_optimum")
    if lo is not None:
        fig.add_trace(go.Scatter(x=F, y=np.asarray(lo["damping"], float), mode="lines+markers",
                                 name="linear-model optimal damping",
                                 line=dict(color="#ff7f0e", width=2.5),
                                 hovertemplate="linear optimum: c %{y:.4g} N m s/rad at "
                                               "%{x:.4g} Hz<extra></extra>"))
    if "best_damping" in map_result:
        fig.add_trace(go.Scatter(x=F, y=np.asarray(map_result["best_damping"], float),
                                 mode="markers", name="best damping on the grid",
                                 marker=dict(symbol="x", size=9, color="#d62728")))
    fig.update_xaxes(title_text="drive frequency [Hz]", range=[F.min(), F.max()]
                     if F.size > 1 else None)
    fig.update_yaxes(title_text="PTO damping c [N m s/rad]", range=[C.min(), C.max()]
                     if C.size > 1 else None)
    amp = map_result.get("amplitude")
    title = "mean absorbed power of the PTO, P = N_1 c omega_rel^2"
    if amp is not None:
        title += f" (tau_swing = {amp:g} N m sine, {map_result.get('variant', '')} model)"
    fig.update_layout(title=title, height=600, margin=dict(l=80, r=20, t=70, b=50),
                      legend=dict(orientation="h", y=-0.15))
    return fig


def power_series_figure(t, tau_swing, omega_rel, power_w, *, title: str = "", stride=None):
    """Three stacked panels: tau_swing [N m], omega_rel [deg/s], absorbed power [W]."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    t = np.asarray(t, float)
    step = stride or max(1, t.size // 20000)
    sl = slice(None, None, step)
    fig = make_subplots(rows=3, cols=1, shared_xaxes=True, vertical_spacing=0.04)
    fig.add_trace(go.Scatter(x=t[sl], y=np.asarray(tau_swing)[sl], name="tau_swing",
                             line=dict(width=1)), row=1, col=1)
    fig.add_trace(go.Scatter(x=t[sl], y=np.rad2deg(np.asarray(omega_rel))[sl],
                             name="omega_rel", line=dict(width=1)), row=2, col=1)
    fig.add_trace(go.Scatter(x=t[sl], y=np.asarray(power_w)[sl], name="absorbed power",
                             line=dict(width=1)), row=3, col=1)
    fig.update_yaxes(title_text="tau_swing [N m]", row=1, col=1)
    fig.update_yaxes(title_text="omega_rel [deg/s]", row=2, col=1)
    fig.update_yaxes(title_text="power [W]", row=3, col=1)
    fig.update_xaxes(title_text="time [s]", row=3, col=1)
    fig.update_layout(title=title, height=700, margin=dict(l=80, r=20, t=60, b=40))
    return fig


def write_figures_html(path, figures, title: str, notes: list[str] | None = None) -> Path:
    """Write figures into one self-contained HTML file (plotly.js inlined once)."""
    page = Page(title)
    page.add(f"<h1>{html.escape(title)}</h1>")
    for n in notes or []:
        page.add(f"<p>{html.escape(n)}</p>")
    for fig in figures:
        page.add(page.figure(fig))
    return page.write(path)
