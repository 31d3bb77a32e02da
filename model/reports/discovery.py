"""The gap report's discovery section: the force found beyond the catalogue (docs/effects.md)."""

from __future__ import annotations

import html

from ..core.configs import OUTPUTS
from ..core.params import ParamSet
from ..gap.discovery.force_check import smoothed_states
from ..sim.term_series import force_series
from .page import table_html

__all__ = ["discovery_sentence", "discovery_section", "discovery_figure"]


def discovery_sentence(d: dict) -> str:
    """The finding in words: the joint, the formula and the share of the gap it closes."""
    if not d.get("found"):
        return f"No force beyond the catalogue was found: {d.get('reason', '')}."
    close = d.get("closest_effect") or {}
    near = (f" It is closest to the catalogue's {close['effect']} at {close['location']} "
            f"(signature cosine {close['cosine']:.2f})." if close.get("close") else
            " No catalogue effect is close to it" + (f" (nearest {close['effect']}, cosine "
                                                    f"{close['cosine']:.2f})." if close else "."))
    with_ = d.get("with_effects") or []
    lead = ("With " + " and ".join(f"{e['effect']} at {e['location']}" for e in with_)
            + " in the model, an" if with_ else "An")
    return (f"{lead} extra torque on the {d['joint']} joint, {d['formula']} (N m), closes "
            f"{d['closure_pct']:.1f} % of the validation gap (decided by "
            f"{d['decided_by'].replace('_', ' ')} simulation).{near}")


def discovery_section(doc: dict) -> str:
    d = doc.get("discovery")
    if not d:
        return ""
    parts = ["<h3>Beyond the catalogue: the missing force</h3>",
             f"<p>{html.escape(discovery_sentence(d))}</p>"]
    if d.get("found"):
        rows = [{"term": t["expression"], "coefficient": t["coefficient"],
                 "stderr": t["stderr"]} for t in d["terms"]]
        parts.append(table_html(rows, [("term", "term"), ("coefficient", "coefficient"),
                                       ("stderr", "standard error")]))
        alt = d.get("alternatives") or []
        if alt:
            parts.append("<p>On these data the found terms also reproduce (R<sup>2</sup> of "
                         "their output-error signatures): " + html.escape("; ".join(
                             f"{a['expression']} ({a['r2']:.3f})" for a in alt))
                         + ". The data cannot tell these shapes apart.</p>")
        ch = d.get("closure_per_channel_pct") or {}
        parts.append("<p>Per channel, share of its own gap closed: " + html.escape(", ".join(
            f"{c} {v:.1f} %" for c, v in ch.items() if v is not None)) + ".</p>")
    tried = d.get("tried") or []
    if tried:
        parts.append("<p>Term sets re-identified on the training trials, scored on the "
                     "validation trials:</p>" + table_html(
                         [{"joint": t["joint"], "terms": " + ".join(t["terms"]),
                           "closure": t["closure_pct"]} for t in tried],
                         [("joint", "joint"), ("terms", "terms"),
                          ("closure", "% of the gap closed")]))
    return "".join(parts)


def discovery_figure(res, name: str):
    """The found torque along validation trial ``name``'s measured states, against the
    joint's angle and velocity (its shape is what names the physics), or None."""
    d = res.document.get("discovery") or {}
    if not d.get("found"):
        return None
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    params = ParamSet.from_dict(d["params"])
    tr = res.trials[name]
    X, _ = smoothed_states(tr, params.config)
    force = force_series(params.config, params, X, tau_swing=tr.get("tau_swing"),
                         tau_gen=tr.get("tau_gen"))[d["joint"]]
    th, om = ("theta_rel", "omega_rel") if d["joint"] == "pendulum" else ("theta_swing",
                                                                          "omega_swing")
    step = max(1, tr.n // 4000)
    fig = make_subplots(rows=1, cols=2, subplot_titles=[f"against {th}", f"against {om}"])
    for col, c in ((1, th), (2, om)):
        fig.add_trace(go.Scattergl(x=X[::step, OUTPUTS.index(c)], y=force[::step],
                                   mode="markers", marker={"size": 3}, name=c), row=1, col=col)
        fig.update_xaxes(title_text=c, row=1, col=col)
    fig.update_yaxes(title_text="found torque (N m)", row=1, col=1)
    fig.update_layout(title=f"The found force on the {d['joint']} joint along {name}",
                      height=360, showlegend=False)
    return fig
