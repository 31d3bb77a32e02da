"""Predicted detection limits of the gap diagnosis, checked by a few real diagnoses.

Run: python benchmarks/detection.py [--verify-reps 5] [--configs swing,pendulum,system]
[--verify-configs swing,pendulum] [--verify-keys 2] [--seed 1] [--replot]
or:  python benchmarks/detection.py --measured [ROWS.jsonl ...]

Per configuration, :func:`model.gap.selfcheck.predicted.predict_limits` screens one no-effect
case at the paper's protocol and turns each candidate's screen sd into the size the screen
finds 9 times in 10 (a noncentral chi-square power calculation; the screen's limit, so the
whole diagnosis can only do worse); :func:`model.gap.selfcheck.predicted.verify_limits` then
diagnoses ``--verify-reps`` hidden cases of ``--verify-keys`` effects per configuration at their
predicted limit. Prints the table and the time taken, writes
``model/gap/data/detection_predicted.json`` and the figure ``docs/detection.png``
(plotly, rendered by Debian's chromium through playwright).

``--measured`` instead reads the rows of ``ipwec gap-benchmark --detection --out`` runs
(default ``benchmarks/results/detection-<config>.jsonl``), prints each configuration's
measured limits (:func:`model.gap.selfcheck.limit_search.limits_from_rows`) beside the
predicted ones and draws ``docs/detection-measured.png``: the share found at every level the search
tried, the measured limit and the screen's predicted one.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
from pathlib import Path

from model.gap.selfcheck.limits import PREDICTED_PATH
from model.gap.selfcheck.predicted import (PREDICTION_NOTE, format_predicted, predict_limits,
                                           verify_limits)

ROOT = Path(__file__).resolve().parents[1]
JSON_OUT = PREDICTED_PATH  # package data: the diagnosis reads it at run time
PNG_OUT = ROOT / "docs" / "detection.png"
MEASURED_PNG = ROOT / "docs" / "detection-measured.png"
COLOURS = {"swing": "#1f77b4", "pendulum": "#d62728", "system": "#2ca02c"}
CONFIGS = ("swing", "pendulum", "system")


def figure(predictions: list[dict], verifications: dict):
    """The plotly figure: per effect/location and config, the predicted limit as a factor
    of the lower end of its realistic range (log x), over the range [1, upper/lower] drawn
    as a bar; verified points carry their found share."""
    import plotly.graph_objects as go

    rows = [(p["config"], label, lim) for p in predictions for label, lim in p["limits"].items()]
    finite = [lim["factor"] for *_, lim in rows if lim["factor"] is not None]
    x_lo = min([0.5, *finite]) / 2
    x_hi = max([lim["range"][1] for *_, lim in rows] + finite) * 2
    fig = go.Figure()
    names = [f"{label} ({cfg})" for cfg, label, _ in rows]
    fig.add_trace(go.Bar(y=names, x=[lim["range"][1] - 1 for *_, lim in rows], base=1.0,
                         orientation="h", marker_color="rgba(120,120,120,0.25)",
                         name="realistic range", width=0.55, hoverinfo="skip"))
    for cfg in dict.fromkeys(c for c, *_ in rows):
        sub = [(n, lim, label) for n, (c, label, lim) in zip(names, rows) if c == cfg]
        ver = (verifications.get(cfg) or {}).get("verified", {})
        xs = [lim["factor"] if lim["factor"] is not None else x_hi / 1.5 for _, lim, _ in sub]
        text = [" ".join(t for t in (
            f"{ver[label]['found']}/{ver[label]['reps']} found" if label in ver else "",
            "beyond the search range" if lim.get("beyond_search") else "",
            "not seen by the screen" if lim["factor"] is None else "") if t)
            for _, lim, label in sub]
        fig.add_trace(go.Scatter(x=[None], y=[None], mode="markers", name=cfg,
                                 marker=dict(color=COLOURS.get(cfg), size=11)))
        fig.add_trace(go.Scatter(
            x=xs, y=[n for n, *_ in sub], mode="markers+text", name=cfg, text=text,
            showlegend=False,
            textposition=["middle left" if x > lim["range"][1] else "middle right"
                          for x, (_, lim, _) in zip(xs, sub)],
            textfont=dict(size=11, color=COLOURS.get(cfg)),
            marker=dict(color=COLOURS.get(cfg), size=11, line=dict(width=1, color="white"),
                        symbol=["diamond" if label in ver else "circle"
                                for _, _, label in sub])))
    fig.add_vline(x=1.0, line=dict(color="grey", dash="dot", width=1))
    return _laid_out(fig, "Predicted 90 % detection limits of the gap screen at the paper's "
                     "data budget", "diamonds: verified by real diagnoses at that factor",
                     (x_lo, x_hi), "predicted limit / lower end of the realistic range",
                     len(rows), legend_right=True)


def _laid_out(fig, title: str, note: str, x_range, x_title: str, n_rows: int,
              legend_right: bool = False):
    """The figures' common layout: log x over ``x_range``, one row per effect."""
    fig.update_layout(
        title=f"{title}<br><sup>factor x the lower end of the realistic range (grey bar: the "
              f"range); {note}</sup>",
        xaxis=dict(type="log", range=[math.log10(x_range[0]), math.log10(x_range[1])],
                   title=x_title),
        yaxis=dict(autorange="reversed", automargin=True), barmode="overlay",
        width=1100, height=170 + 26 * n_rows, template="plotly_white",
        legend=dict(orientation="h", x=1.0 if legend_right else 0.0,
                    xanchor="right" if legend_right else "left", y=1.0, yanchor="bottom"),
        margin=dict(l=10, r=30, t=100, b=50))
    return fig


def measured_figure(measured: dict, predicted: dict):
    """Per effect/location and config: the found share at each level tried (colour),
    the measured 90 % limit (black diamond; an arrow at the right when not reached on the
    ladder) and the screen's predicted limit (open circle), over the realistic range."""
    import plotly.graph_objects as go

    from model.gap.selfcheck.cases import size_range
    from model.gap.selfcheck.detection import LADDER

    rows = [(cfg, label, lim) for cfg, lims in measured.items() for label, lim in lims.items()]
    names = [f"{label} ({cfg})" for cfg, label, _ in rows]
    top = max(LADDER) * 2
    fig = go.Figure()
    fig.add_trace(go.Bar(y=names, base=1.0, orientation="h", width=0.55,
                         x=[size_range(tuple(label.split("@")))[1]
                            / size_range(tuple(label.split("@")))[0] - 1 for _, label, _ in rows],
                         marker_color="rgba(120,120,120,0.22)", name="realistic range",
                         hoverinfo="skip"))
    tried = [(n, float(f), sh) for n, (_, _, lim) in zip(names, rows)
             for f, sh in lim["found_share"].items()]
    fig.add_trace(go.Scatter(
        x=[f for _, f, _ in tried], y=[n for n, *_ in tried], mode="markers",
        name="share found at a level tried",
        text=[f"{100 * sh:.0f} % found" for *_, sh in tried], hoverinfo="text+x",
        marker=dict(size=10, color=[sh for *_, sh in tried], cmin=0, cmax=1,
                    colorscale=[[0, "#d62728"], [0.5, "#ffbf00"], [1, "#2ca02c"]],
                    colorbar=dict(title="found", len=0.5, y=0.75, thickness=12),
                    line=dict(width=0.5, color="grey"))))
    fig.add_trace(go.Scatter(
        x=[lim["factor"] if lim["factor"] is not None else top for *_, lim in rows], y=names,
        mode="markers", name="measured 90 % limit",
        marker=dict(size=14, color="black", line=dict(width=1, color="white"),
                    symbol=["diamond" if lim["factor"] is not None else "arrow-right"
                            for *_, lim in rows])))
    px, py = [], []
    for n, (cfg, label, _) in zip(names, rows):
        f = ((predicted.get(cfg) or {}).get("limits") or {}).get(label, {}).get("factor")
        if f is not None and math.isfinite(f):
            px.append(min(f, top))
            py.append(n)
    fig.add_trace(go.Scatter(x=px, y=py, mode="markers", name="predicted (screen) limit",
                             marker=dict(size=11, symbol="circle-open", color="#1f77b4",
                                         line=dict(width=2))))
    x_range = (min([min(LADDER), *px]) / 2,
               max([top, *(b + 1 for b in fig.data[0].x)]) * 1.3)
    return _laid_out(fig, "Measured 90 % detection limits of the gap diagnosis at the paper's "
                     "data budget", "bisection over the ladder: a level passes when all 3 of "
                     "its hidden cases are found (one found 90 % of the time passes 73 % of "
                     "the time)", x_range, "effect size / lower end of the realistic range",
                     len(rows))


def measured(paths: list[Path]) -> None:
    """Print the measured limits of each rows file and draw :data:`MEASURED_PNG`."""
    from model.gap.selfcheck.runs import read_rows
    from model.gap.selfcheck.detection import detection_keys, format_detection
    from model.gap.selfcheck.limit_search import limits_from_rows

    pred = json.loads(JSON_OUT.read_text())["predictions"] if JSON_OUT.exists() else {}
    out = {}
    for path in paths:
        rows = read_rows(path)
        if not rows:
            print(f"{path}: no rows", file=sys.stderr)
            continue
        design = rows[0]["design"]
        cfg, reps, ladder = design["config"], design["reps"], design["ladder"]
        got = limits_from_rows(rows, reps, ladder)
        order = [f"{a}@{b}" for a, b in detection_keys(cfg)]
        out[cfg] = {k: got[k] for k in sorted(got, key=lambda k: order.index(k)
                                               if k in order else len(order))}
        print(format_detection({"config": cfg, "reps": reps, "ladder": ladder,
                                "search": design.get("search"), "limits": out[cfg]}))
        print(f"  ({len(rows)} diagnoses, {sum(r['elapsed_s'] for r in rows) / 60:.0f} "
              f"worker-minutes)")
        for label, lim in out[cfg].items():
            p = ((pred.get(cfg) or {}).get("limits") or {}).get(label, {}).get("factor")
            m = lim["factor"]
            ratio = f"{m / p:.3g}" if m is not None and p and math.isfinite(p) else "-"
            print(f"  {label:30s} measured / predicted: {ratio}")
    if out:
        png = write_png(measured_figure(out, pred), MEASURED_PNG)
        print(f"-> {png.relative_to(ROOT)}")


def write_png(fig, path: Path) -> Path:
    """Render the figure in chromium (playwright) and screenshot it to ``path``."""
    import plotly.io as pio
    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium")
    if chromium is None:
        raise RuntimeError("chromium is not installed (apt-get install -y chromium)")
    html = pio.to_html(fig, include_plotlyjs=True, full_html=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, headless=True,
                                    args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": int(fig.layout.width) + 20,
                                              "height": int(fig.layout.height) + 20})
            page.set_content(html, wait_until="load")
            page.wait_for_selector(".main-svg", timeout=30_000)
            page.locator(".plotly-graph-div").screenshot(path=str(path))
        finally:
            browser.close()
    return path


def _list(text: str) -> list[str]:
    out = [c.strip() for c in text.split(",") if c.strip()]
    bad = [c for c in out if c not in CONFIGS]
    if bad:
        raise argparse.ArgumentTypeError(f"unknown config {bad[0]!r}; use {', '.join(CONFIGS)}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--configs", type=_list, default=list(CONFIGS))
    ap.add_argument("--verify-configs", type=_list, default=None,
                    help="configs whose predictions are verified (default: --configs)")
    ap.add_argument("--verify-reps", type=int, default=5, help="0: no verification")
    ap.add_argument("--verify-keys", type=int, default=2, help="effects verified per config")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--replot", action="store_true",
                    help="only redraw the figure from the JSON a previous run wrote")
    ap.add_argument("--measured", nargs="*", type=Path, default=None, metavar="ROWS",
                    help="print and plot measured limits from detection rows files "
                    "(default benchmarks/results/detection-<config>.jsonl)")
    args = ap.parse_args()
    if args.measured is not None:
        measured(args.measured or [p for c in CONFIGS if (p := ROOT / "benchmarks" /
                                   "results" / f"detection-{c}.jsonl").exists()])
        return
    if args.replot:
        doc = json.loads(JSON_OUT.read_text())
        png = write_png(figure(list(doc["predictions"].values()), doc["verifications"]),
                        PNG_OUT)
        print(f"-> {png.relative_to(ROOT)}")
        return
    vconfigs = args.configs if args.verify_configs is None else args.verify_configs
    preds, vers, timing = [], {}, {}
    for cfg in args.configs:
        t0 = time.perf_counter()
        preds.append(predict_limits(cfg, seed=args.seed))
        timing[f"predict {cfg}"] = time.perf_counter() - t0
        print(f"predicted {cfg}: {timing[f'predict {cfg}']:.1f} s", file=sys.stderr, flush=True)
    for p in preds:
        if args.verify_reps < 1 or p["config"] not in vconfigs:
            continue
        t0 = time.perf_counter()
        vers[p["config"]] = verify_limits(p["config"], p, n_keys=args.verify_keys,
                                          reps=args.verify_reps, seed=7, progress=_show)
        timing[f"verify {p['config']}"] = time.perf_counter() - t0
    print(format_predicted(preds, vers))
    print(f"note: {PREDICTION_NOTE}")
    print("timings: " + ", ".join(f"{k} {v:.1f} s" for k, v in timing.items()))
    JSON_OUT.parent.mkdir(parents=True, exist_ok=True)
    JSON_OUT.write_text(json.dumps({"note": PREDICTION_NOTE, "timings_s": timing,
                                    "predictions": {p["config"]: p for p in preds},
                                    "verifications": vers}, indent=1) + "\n")
    png = write_png(figure(preds, vers), PNG_OUT)
    print(f"-> {JSON_OUT.relative_to(ROOT)}, {png.relative_to(ROOT)}")


def _show(row: dict) -> None:
    print(f"  verify {row['config']} {row['effect']}@{row['location']} x{row['factor']:.3g} "
          f"rep {row['rep']}: {'found' if row['found'] else 'missed'} "
          f"({'+'.join(row['verdict'])}, {row['elapsed_s']:.1f} s)"
          + (f" error: {row['error']}" if row.get("error") else ""), file=sys.stderr,
          flush=True)


if __name__ == "__main__":
    main()
