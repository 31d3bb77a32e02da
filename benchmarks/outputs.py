"""Record the numbers a refactor must not change. Run: python benchmarks/outputs.py OUT.json

Writes, as JSON, the identification estimates of ``benchmarks/identify.py`` (pendulum and
system, the paper's protocol, seed 7) and the 20 x 20 sweep maps of ``benchmarks/sweep.py``
(every configuration, RMSE, fit and THD per channel). ``--compare A.json B.json`` prints
the largest relative difference of every entry between two such files; run it on the
output of the code before and after a change that should not change behaviour.
The gap verdicts are recorded by ``ipwec gap-benchmark --out``; ``--compare-gap`` compares
two of those.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

import model


def _identify(config: str) -> dict:
    try:  # the layout before issue 18 first: an editable install finds new modules anywhere
        from model.bench import bench_trials
        from model.identify import identify
    except ImportError:
        from model.data.bench import bench_trials
        from model.identification import identify
    trials = bench_trials(config, model.default_params(config), seed=7)
    res = identify(config, [trials[k] for k in ("train_1", "train_2", "train_3")])
    return {"params": {n: float(res.params[n]) for n in res.params.names},
            "stderr": {k: float(v) for k, v in res.stderr.items()},
            "iterations": res.iterations, "simulations": res.simulations,
            "warnings": list(res.warnings)}


def _sweep(config: str, n: int = 20) -> dict:
    try:  # the layout before issue 18 first
        from model.sweep import DEFAULT_GRID, DEFAULT_INPUT, sweep
    except ImportError:
        from model.analysis.sweep import DEFAULT_GRID, DEFAULT_INPUT, sweep
    inp = DEFAULT_INPUT[config]
    (a0, a1), (f0, f1) = DEFAULT_GRID[inp]
    res = sweep(config, model.default_params(config), np.linspace(a0, a1, n),
                np.linspace(f0, f1, n))
    maps = {f"{kind}.{ch}": np.asarray(getattr(res, kind)[ch], float).tolist()
            for kind in ("rmse", "fit", "thd") for ch in res.channels}
    return {"maps": maps, "steady": np.asarray(res.steady).tolist(),
            "flags": [str(f) for f in res.flags]}


def _flat(doc, prefix=""):
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _flat(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _flat(v, f"{prefix}[{i}]")
    else:
        yield prefix, doc


def _rel(a, b) -> float:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        if math.isnan(a) and math.isnan(b):
            return 0.0
        return abs(a - b) / max(abs(a), abs(b), 1e-300) if a != b else 0.0
    return 0.0 if a == b else math.inf


def compare(a: dict, b: dict) -> float:
    fa, fb = dict(_flat(a)), dict(_flat(b))
    worst = 0.0
    for k in sorted(set(fa) | set(fb)):
        d = _rel(fa.get(k), fb.get(k)) if k in fa and k in fb else math.inf
        if d > 0:
            print(f"  {k}: {fa.get(k)!r} vs {fb.get(k)!r} (rel {d:.3g})")
        worst = max(worst, d)
    print(f"{len(fa)} entries; largest relative difference {worst:.3g}")
    return worst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("out", nargs="?")
    ap.add_argument("--compare", nargs=2, metavar=("A", "B"))
    ap.add_argument("--compare-gap", nargs=2, metavar=("A", "B"))
    ap.add_argument("--only", choices=("identify", "sweep"))
    args = ap.parse_args()
    if args.compare or args.compare_gap:
        a, b = (json.loads(Path(p).read_text()) for p in (args.compare or args.compare_gap))
        if args.compare_gap:  # verdicts and closures only, not timings
            keep = ("case", "truth", "verdict", "confidence", "closure_pct", "screen_top1")
            a, b = ([{k: r[k] for k in keep} for res in d for r in res["cases"]] for d in (a, b))
        compare(a, b)
        return
    doc = {}
    if args.only in (None, "identify"):
        doc["identify"] = {c: _identify(c) for c in ("pendulum", "system")}
    if args.only in (None, "sweep"):
        doc["sweep"] = {c: _sweep(c) for c in ("pendulum", "swing", "system")}
    Path(args.out).write_text(json.dumps(doc, indent=0) + "\n")


if __name__ == "__main__":
    main()
