"""A blinded self-check of the gap diagnosis: hidden cases from the bench emulator.

:func:`run_benchmark` draws hidden cases (:func:`model.gap.selfcheck.cases.draw_case`),
emulates the protocol's trials, runs :func:`model.gap.diagnose` on them without telling it
anything, and scores its verdicts; :func:`format_benchmark` prints the confusion table and
the summary. The matrix, the detection ladder and the other self-checks run their cases as
tasks of the project's executor (:mod:`model.gap.selfcheck.runs`).
"""

from __future__ import annotations

import time
from collections import Counter
from typing import Callable

import numpy as np

from ...data.bench import bench_trials
from ..pipeline.diagnosis import diagnose
from ..pipeline.key import Key
from .cases import draw_case

__all__ = ["run_benchmark", "format_benchmark"]


def run_benchmark(config: str, cases: int, seed: int, *, duration: float | None = None,
                  progress: Callable[[str], None] | None = None) -> dict:
    """Run ``cases`` hidden cases; returns per-case rows and the summary numbers."""
    rows = []
    for i in range(cases):
        case = draw_case(config, seed * 1000 + i)
        trials = bench_trials(config, case["truth"], seed=seed * 1000 + i, duration=duration)
        t0 = time.perf_counter()
        rep = diagnose(config, [trials[k] for k in ("train_1", "train_2", "train_3")],
                       [trials["validation"]], seed=i).document
        elapsed = time.perf_counter() - t0
        v = rep["verdict"]
        truth_keys = [Key.of(e) for e in case["effects"]]
        found = [Key(e["effect"], e["location"]) for e in v["effects"]]
        row = {"case": i, "kind": case["kind"],
               "truth": [k.label for k in truth_keys] or ["none"],
               "truth_params": [e.label for e in case["effects"]],
               "verdict": [k.label for k in found] or [v["effect"]],
               "confidence": v["confidence"], "closure_pct": rep["shrink"]["closure_pct"],
               "elapsed_s": elapsed,
               "top1_effect": bool(truth_keys and found and found[0].effect in
                                   {k.effect for k in truth_keys}),
               "top1_location": bool(truth_keys and found and found[0] in truth_keys),
               "all_found": bool(truth_keys) and set(truth_keys) <= set(found),
               "none_ok": (not truth_keys) and v["effect"] == "none"}
        # the baseline method in the same run: the fast screen alone, its best candidate
        scr = [c for c in rep["candidates"] if c["sign_ok"] and
               c["screen_dbic"] > rep["decision"]["screen_dbic"]]
        scr_top = max(scr, key=lambda c: c["screen_explained"]) if scr else None
        row["screen_top1"] = ("none" if scr_top is None
                              else Key(scr_top["effect"], scr_top["location"]).label)
        row["screen_right"] = (scr_top is not None and (scr_top["effect"], scr_top["location"])
                               in truth_keys) if truth_keys else scr_top is None
        row["baseline_s"] = rep["timings"]["baseline_s"]
        rows.append(row)
        if progress is not None:
            progress(_row_line(row))
    return {"config": config, "cases": rows, "summary": _summary(rows)}


def _row_line(r) -> str:
    return (f"case {r['case']:3d} {r['kind']:6s} truth {'+'.join(r['truth']):45s} verdict "
            f"{'+'.join(r['verdict']):45s} conf {r['confidence']:.2f} closure "
            f"{r['closure_pct']:6.1f} % {r['elapsed_s']:6.1f} s")


def _summary(rows) -> dict:
    single = [r for r in rows if r["kind"] == "single"]
    none = [r for r in rows if r["kind"] == "none"]
    two = [r for r in rows if r["kind"] == "two"]
    right = [r for r in single if r["top1_effect"]]
    with_effect = [r for r in rows if r["kind"] != "none"]
    times = [r["elapsed_s"] for r in rows]

    def frac(a, b):
        return float(len(a) / len(b)) if b else None

    return {
        "single_cases": len(single), "none_cases": len(none), "two_cases": len(two),
        "top1_accuracy": frac(right, single),
        "location_right_when_effect_right": frac([r for r in right if r["top1_location"]], right),
        "none_accuracy": frac([r for r in none if r["none_ok"]], none),
        "false_alarms": len([r for r in none if not r["none_ok"]]),
        "two_effects_both_found": frac([r for r in two if r["all_found"]], two),
        "median_closure_pct": float(np.median([r["closure_pct"] for r in with_effect]))
        if with_effect else None,
        "screen_only_top1_accuracy": frac([r for r in single if r["screen_right"]], single),
        "screen_only_none_accuracy": frac([r for r in none if r["screen_right"]], none),
        "median_time_s": float(np.median(times)) if times else None,
        "median_baseline_s": float(np.median([r["baseline_s"] for r in rows])) if rows else None,
        "max_time_s": float(np.max(times)) if times else None,
        "confusion": _confusion(rows),
    }


def _confusion(rows) -> dict:
    """{truth label: {verdict label: count}}, first effects only (two-effect cases by pair)."""
    table: dict[str, Counter] = {}
    for r in rows:
        t = "+".join(sorted(r["truth"]))
        v = "+".join(sorted(r["verdict"]))
        table.setdefault(t, Counter())[v] += 1
    return {t: dict(c) for t, c in sorted(table.items())}


def format_benchmark(result: dict) -> str:
    """The printed form: the confusion table and the summary lines."""
    s = result["summary"]
    lines = [f"gap-benchmark {result['config']}: {len(result['cases'])} hidden cases",
             "confusion (truth -> verdicts):"]
    for t, row in s["confusion"].items():
        cells = ", ".join(f"{v} x{n}" for v, n in sorted(row.items(), key=lambda kv: -kv[1]))
        lines.append(f"  {t:50s} -> {cells}")

    def pct(x):
        return "n/a" if x is None else f"{100 * x:.1f} %"

    lines += [
        f"top-1 accuracy on single-effect cases: {pct(s['top1_accuracy'])} "
        f"({s['single_cases']} cases)",
        f"right location when the effect is right: {pct(s['location_right_when_effect_right'])}",
        f"'none' on no-effect cases: {pct(s['none_accuracy'])} ({s['none_cases']} cases, "
        f"{s['false_alarms']} false alarms)",
        f"both effects found on two-effect cases: {pct(s['two_effects_both_found'])} "
        f"({s['two_cases']} cases)",
        "median gap closure on effect cases: " + (
            "n/a" if s["median_closure_pct"] is None else f"{s['median_closure_pct']:.1f} %"),
        f"baseline method (the screen alone, no re-identification): top-1 "
        f"{pct(s['screen_only_top1_accuracy'])}, 'none' {pct(s['screen_only_none_accuracy'])}",
        f"time per case: median {s['median_time_s']:.1f} s, max {s['max_time_s']:.1f} s "
        f"(of which the baseline identification: median {s['median_baseline_s']:.1f} s)"
        if s["median_time_s"] is not None else "time per case: n/a",
    ]
    return "\n".join(lines)
