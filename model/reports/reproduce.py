"""The paper's Figure 5 workflow on emulated bench trials (``ipwec reproduce``).

1. ``swing`` and ``pendulum`` are identified from their own emulated trials (the truth of
   each is the paper's Table A.1 estimate of that model), starting from the paper's
   initial values;
2. their estimates seed ``system``: the pendulum joint's parameters (m_2, J_2, r_2, b_rel,
   mu_2, k_backlash, theta_s) from ``pendulum``, the swing joint's friction (b_1, mu_1)
   from ``swing``, the rest from the paper's system initial values; each clipped to the
   system's bounds;
3. ``system`` is identified, and the three tables are written as JSON and as one
   self-contained HTML report with the validation overlays (the paper's Figures 6, 9, 12).

With ``levels="paper"`` (the default) each configuration's trials are first calibrated:
the base gains of its signals are chosen so that the trials' output standard deviations
match those the paper's Tables A.2 and A.3 imply (:mod:`model.reports.paper`,
:mod:`model.data.levels`), and the report puts the paper's numbers beside ipwec's, row by
row, with what remains explained per configuration.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ..core.configs import MEASURED
from ..core.params import default_params, initial_params
from ..data.bench import TRIAL_NAMES, bench_trials
from ..data.levels import DRIVES, calibrate_levels
from ..identification.fit import IdentifyResult, identify
from .identify import result_document, write_html_report
from .page import dump_json
from .paper import PAPER, implied_rows, implied_sd, side_by_side

__all__ = ["reproduce", "seed_system"]

_FROM_PENDULUM = ("m_2", "J_2", "r_2", "b_rel", "mu_2", "k_backlash", "theta_s")
_FROM_SWING = ("b_1", "mu_1")


def seed_system(swing_params, pendulum_params):
    """Initial system parameters from the 1-DOF estimates (clipped to the system bounds)."""
    base = initial_params("system")
    vals = {}
    for names, src in ((_FROM_PENDULUM, pendulum_params), (_FROM_SWING, swing_params)):
        for n in names:
            lo, hi = base.bounds[n]
            vals[n] = min(max(src[n], lo), hi)
    return base.replace(**vals)


#: how close an emulated trial's output level is asked to be to the paper's, and the linear
#: rows' fit (points) and RMSE (ratio) to the paper's
LEVEL_TOL, FIT_POINTS, RMSE_TOL = 0.10, 15.0, 0.30


def _level_rows(config: str, sd: dict, targets: dict) -> list[dict]:
    """Per channel and part: the paper-implied standard deviation, the emulated trials',
    their ratio, and whether the channel's input was calibrated on it."""
    rows = []
    for ch in MEASURED[config]:
        train = float(np.mean([sd[n][ch] for n in TRIAL_NAMES if n != "validation"]))
        for part, got in (("train avg", train), ("validation", sd["validation"][ch])):
            want = targets[ch]["train" if part == "train avg" else "validation"]
            unit, f = ("deg", np.degrees(1.0)) if ch.startswith("theta") else \
                ("deg/s", np.degrees(1.0))
            rows.append({"output": ch, "part": part, "paper_sd": want * f, "ipwec_sd": got * f,
                         "ratio": got / want, "unit": unit,
                         "within_10pct": abs(got / want - 1.0) <= LEVEL_TOL,
                         "calibrated_on": ch in DRIVES.values()})
    return rows


_COULOMB = {"swing": ("mu_1",), "pendulum": ("mu_2",), "system": ("mu_1", "mu_2")}


def coulomb_check(config: str, seed: int, duration: float | None, levels,
                  validation=None) -> dict:
    """The linear model's validation fit on trials of the emulated rig as it is, and of
    the rig with its Coulomb friction at the lower bound (the same levels): how much of the
    linear rows' shortfall is the Coulomb level. ``validation``: the rig's own validation
    trial at these levels and seed, when it is at hand (it is not emulated again)."""
    from ..data.evaluate import score, simulate_trial

    truth = default_params(config)
    lows: dict = {m: truth.bounds[m][0] for m in _COULOMB[config]}
    low = truth.replace(**lows)
    out: dict = {}
    for label, rig in (("as identified", truth), ("Coulomb at its lower bound", low)):
        tr = (validation if rig is truth and validation is not None else
              bench_trials(config, rig, seed=seed, duration=duration, levels=levels,
                           names=("validation",))["validation"])
        fits = score(tr, simulate_trial(tr, config, rig, variant="linear"))
        out[label] = {ch: float(v["fit_percent"]) for ch, v in fits.items()}
    out["coulomb"] = {m: [truth[m], low[m]] for m in _COULOMB[config]}
    return out


def _calibrated(config: str, seed: int, duration: float | None):
    """The levels, their check rows, and the four trials at those levels."""
    truth = default_params(config)
    targets = implied_sd(config)
    levels, sd = calibrate_levels(config, truth, targets, seed=seed, duration=duration)
    trials = bench_trials(config, truth, seed=seed, duration=duration, levels=levels)
    return levels, _level_rows(config, sd, targets), trials


def reproduce(out_dir, *, seed: int = 1, duration: float | None = None, progress=None,
              levels: str = "paper", effects: list[str] | None = None) -> dict:
    """Run the workflow; writes tables.json, <config>.json and report.html in ``out_dir``.
    ``levels``: "paper" (trials calibrated to the paper's output levels) or "default" (the
    protocol's unscaled signals). ``effects``: NAME:LOCATION specs whose magnitudes that
    give the paper's nonlinear fits are searched per configuration
    (:mod:`model.reports.effect_match`)."""
    if levels not in ("paper", "default"):
        raise ValueError(f"levels must be paper or default, not {levels!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    sections, docs = [], {}
    results: dict[str, IdentifyResult] = {}
    plan = ["swing", "pendulum", "system"]
    calib: dict[str, dict] = {}
    for k, config in enumerate(plan):
        if levels == "paper":
            lv, rows, trials = _calibrated(config, seed + 100 * k, duration)
            calib[config] = {"levels": {r: list(g) for r, g in lv.items()}, "rows": rows,
                             "coulomb_check": coulomb_check(config, seed + 100 * k,
                                                            duration, lv,
                                                            trials["validation"])}
        else:
            trials = bench_trials(config, seed=seed + 100 * k, duration=duration)
        train = {n: trials[n] for n in ("train_1", "train_2", "train_3")}
        validate = {"validation": trials["validation"]}
        init = (seed_system(results["swing"].params, results["pendulum"].params)
                if config == "system" else initial_params(config))

        def stage_progress(frac, msg, _k=k, _c=config):
            if progress is not None:
                progress((_k + frac) / len(plan), f"{_c}: {msg}")

        res = identify(config, list(train.values()), init=init, progress=stage_progress)
        results[config] = res
        if effects:
            calib.setdefault(config, {})["effect_match"] = _matches(
                config, effects, res.params, seed + 100 * k, duration,
                (calib.get(config) or {}).get("levels"))
        doc = result_document(res, train, validate)
        docs[config] = doc
        dump_json(out / f"{config}.json", doc)
        note = ("Seeded from the swing and pendulum estimates (pendulum joint from pendulum, "
                "swing friction from swing)." if config == "system" else
                "Started from the paper's initial values.")
        sections.append({"title": f"{config} model", "doc": doc, "params": res.params,
                         "config": config, "validation": trials["validation"],
                         "note": f"Emulated bench trials (seed {seed + 100 * k}; the truth is "
                                 f"the paper's Table A.1 estimate). {note}",
                         "extra": _paper_sections(config, doc, calib.get(config))})
    tables = {c: {"table_a1": d["table"], "combinations": d["combinations"],
                  "table_a2_fit": {"train_average": d["fit_average_train"],
                                   "validation": d["fit"]["validation"]},
                  "table_a3_rmse": d["rmse"], "warnings": d["warnings"],
                  "paper_side_by_side": side_by_side(c, d),
                  "levels": calib.get(c) if levels == "paper" else None,
                  "effect_match": (calib.get(c) or {}).get("effect_match")}
              for c, d in docs.items()}
    (out / "tables.json").write_text(json.dumps(tables, indent=2) + "\n")
    write_html_report(out / "report.html", sections)
    elapsed = time.perf_counter() - t0
    if progress is not None:
        progress(1.0, f"done in {elapsed:.0f} s")
    for config in plan:
        print_side_by_side(config, tables[config])
    print(f"reproduced the paper's workflow in {elapsed:.0f} s -> {out}/report.html, "
          f"{out}/tables.json")
    return {"tables": tables, "elapsed_s": elapsed}


def _paper_sections(config: str, doc: dict, calib: dict | None) -> list[dict]:
    """The report's paper-beside-ipwec parts of one configuration: the level inference,
    the levels reached, Tables A.2/A.3 side by side, and what remains, in words."""
    rows = side_by_side(config, doc)
    out = [{"heading": "The paper's output levels, inferred (sd = RMSE / (1 - fit/100))",
            "rows": implied_rows(config),
            "cols": [("channel", "output"), ("part", "trials"), ("model", "row of"),
                     ("fit", "paper fit %"), ("rmse", "paper RMSE"),
                     ("implied_sd", "implied sd (deg, deg/s)")]}]
    if calib is not None:
        out.append({"heading": "Emulated trial levels against the paper's (calibrated on "
                               "the angles each input drives)",
                    "rows": calib["rows"],
                    "cols": [("output", "output"), ("part", "trials"),
                             ("paper_sd", "paper sd"), ("ipwec_sd", "ipwec sd"),
                             ("ratio", "ratio"), ("unit", "unit"),
                             ("within_10pct", "within 10 %"),
                             ("calibrated_on", "calibrated on")]})
    out.append({"heading": "Tables A.2 and A.3: the paper beside ipwec", "rows": rows,
                "cols": [("output", "output"), ("model", "model"), ("part", "trials"),
                         ("paper_fit", "paper fit %"), ("ipwec_fit", "ipwec fit %"),
                         ("fit_diff", "difference, points"), ("paper_rmse", "paper RMSE"),
                         ("ipwec_rmse", "ipwec RMSE"), ("rmse_ratio", "RMSE ratio"),
                         ("unit", "unit")],
                "text": remaining_text(config, rows, calib)})
    matches = (calib or {}).get("effect_match") or []
    if matches:
        out.append({"heading": "Effect magnitudes that give the paper's nonlinear fits "
                               "(ipwec reproduce --effects), and the linear rows there",
                    "rows": effect_rows(config, matches),
                    "cols": [("effect", "effect"), ("magnitude", "magnitude"),
                             ("output", "output"), ("paper_nl", "paper nonlinear fit %"),
                             ("refit_nl", "refit nonlinear fit %"),
                             ("paper_lin_train", "paper linear train %"),
                             ("lin_train", "linear train %"),
                             ("paper_lin_val", "paper linear validation %"),
                             ("lin_val", "linear validation %")],
                    "text": " ".join(match_sentence(config, m) + "." for m in matches)})
    return out


def effect_rows(config: str, matches: list[dict]) -> list[dict]:
    """One row per found effect and channel: the refit's nonlinear fit and the linear
    model's rows at that magnitude, beside the paper's (the linear rows at a magnitude
    that gives the paper's nonlinear fits say whether the same effect explains them)."""
    out = []
    for m in matches:
        if not m.get("found"):
            continue
        lin = m.get("linear_refit") or {}
        for ch, fit in m["fits_refit"].items():
            p_lin = PAPER.get((config, ch, "linear"))
            row = {"effect": m["effect"], "magnitude": f"{m['size_param']} = "
                   f"{m['magnitude']:.4g}", "output": ch, "paper_nl": m["paper_fit"][ch],
                   "refit_nl": fit, "paper_lin_train": p_lin[0] if p_lin else None,
                   "paper_lin_val": p_lin[1] if p_lin else None,
                   "lin_train": (lin.get(ch) or {}).get("train_avg"),
                   "lin_val": (lin.get(ch) or {}).get("validation")}
            out.append(row)
    return out


def remaining_text(config: str, rows: list[dict], calib: dict | None) -> str:
    """What remains between the paper's numbers and ipwec's, from the rows themselves."""
    nl = [r for r in rows if r["model"] == "nonlinear" and r["ipwec_fit"] is not None]
    lin = [r for r in rows if r["model"] == "linear" and r["ipwec_fit"] is not None]
    parts = []
    if nl:
        mine = np.mean([r["ipwec_fit"] for r in nl])
        paper = np.mean([r["paper_fit"] for r in nl])
        parts.append(
            f"Nonlinear rows: ipwec's fits average {mine:.1f} % against the paper's "
            f"{paper:.1f} %. The emulated rig is the nonlinear model itself with sensor "
            "noise (no unmodelled effect), so its nonlinear fits sit at the noise ceiling; "
            "the paper's carry its own sim-to-real gap (ipwec reproduce --effects looks "
            "for the effect magnitudes that would give them).")
    if lin:
        off = [r for r in lin if abs(r["fit_diff"]) > FIT_POINTS
               or abs(r["rmse_ratio"] - 1.0) > RMSE_TOL]
        if not off:
            parts.append(f"Every linear row is within {FIT_POINTS:g} fit points and "
                         f"{100 * RMSE_TOL:g} % RMSE of the paper's.")
        else:
            parts.append("Linear rows outside 15 fit points or 30 % RMSE of the paper's: "
                         + "; ".join(f"{r['output']} {r['part']} ({r['ipwec_fit']:.1f} % "
                                     f"against {r['paper_fit']:.1f} %, RMSE x"
                                     f"{r['rmse_ratio']:.2f})" for r in off) + ".")
    check = (calib or {}).get("coulomb_check")
    if check and lin:
        names = ", ".join(f"{m} {a:.3g} -> {b:.3g} N m" for m, (a, b) in check["coulomb"].items())
        now = ", ".join(f"{c} {v:.1f} %" for c, v in check["as identified"].items())
        low = ", ".join(f"{c} {v:.1f} %" for c, v in check["Coulomb at its lower bound"].items())
        paper = {r["output"]: r["paper_fit"] for r in lin if r["part"] == "validation"}
        now_v, low_v = check["as identified"], check["Coulomb at its lower bound"]
        between = [c for c in paper if c in now_v and min(now_v[c], low_v[c]) - FIT_POINTS
                   <= paper[c] <= max(now_v[c], low_v[c]) + FIT_POINTS]
        others = [c for c in paper if c in now_v and c not in between]
        parts.append(
            f"Measured on the emulated validation trial: the linear model fits {now} of the "
            f"rig as identified, and {low} of the same rig with its Coulomb friction at the "
            f"lower bound ({names}). "
            + (f"The paper's linear fits of {', '.join(between)} lie within that span (or "
               f"{FIT_POINTS:g} points of it): the Coulomb level of the paper's own estimates "
               "accounts for the difference; the paper's rig behaves as if less of its "
               "friction were Coulomb, or its linear rows come from parameters tuned for "
               "that model. " if between else "")
            + (f"For {', '.join(others)} the Coulomb level does not account for it (the "
               "paper reports its linear model over-predicting at the pendulum's resonance; "
               "the emulated rig does not reproduce an error that large)." if others else ""))
    if calib is not None and calib.get("effect_match"):
        parts.append(_effect_linear_text(config, calib["effect_match"]))
    if calib is not None and calib.get("rows"):
        bad = [r for r in calib["rows"] if not r["within_10pct"]]
        if bad:
            parts.append("Levels not within 10 % of the paper's: " + "; ".join(
                f"{r['output']} {r['part']} x{r['ratio']:.2f}" for r in bad)
                + ". One gain per signal sets the driven angle; the other channels follow "
                  "from the emulated rig's own response (its velocity-to-angle ratio and, in "
                  "system, the swing's drive of the pendulum), which differ from the "
                  "paper's rig.")
    return " ".join(parts)


def _effect_linear_text(config: str, matches: list[dict]) -> str:
    """Per effect found by ``--effects``: which linear rows (channel and part) at its
    magnitude come within ``FIT_POINTS`` of the paper's, so the report says whether the
    effect that gives the paper's nonlinear fits also gives its linear ones."""
    out = []
    for m in matches:
        rows = effect_rows(config, [m])
        pairs = [(r["output"], part, r[f"lin_{key}"], r[f"paper_lin_{key}"])
                 for r in rows
                 for part, key in (("training", "train"), ("validation", "val"))
                 if r[f"lin_{key}"] is not None and r[f"paper_lin_{key}"] is not None]
        if not pairs:
            continue
        near = [f"{ch} {part} ({v:.1f} % against {p:.1f} %)" for ch, part, v, p in pairs
                if abs(v - p) <= FIT_POINTS]
        worst = max(abs(v - p) for _, _, v, p in pairs)
        out.append(f"At {m['effect']} with {rows[0]['magnitude']} (from --effects) the "
                   f"linear rows within {FIT_POINTS:g} points of the paper's: "
                   + (", ".join(near) if near else "none")
                   + f" (of {len(pairs)}; the largest difference {worst:.0f} points).")
    return " ".join(out)


def _matches(config, effects, base, seed, duration, levels) -> list[dict]:
    from .effect_match import match_effect

    lv = {r: tuple(g) for r, g in levels.items()} if levels else None
    return [m for m in (match_effect(config, e, base, seed=seed, duration=duration, levels=lv,
                                     progress=lambda msg: print(f"  {msg}", flush=True))
                        for e in effects) if m["applies"]]


def match_sentence(config: str, m: dict) -> str:
    """"The paper's 55.2 % pendulum angle fit is what a backlash of 0.012 gives" or the
    statement that the effect cannot."""
    name, loc = m["effect"].split(":")[:2]
    paper = ", ".join(f"{c} {v:.1f} %" for c, v in m["paper_fit"].items())
    if not m.get("found"):
        return f"{config}: the paper's nonlinear fits ({paper}): {m['statement']}."
    got = ", ".join(f"{c} {v:.1f} %" for c, v in m["fits_refit"].items())
    verdict = ("within 5 points on every channel" if m["within"] else
               "within 5 points on the mean" if m["mean_within"] else "not within 5 points")
    from .effect_match import SPAN, _range

    lo, hi = m.get("realistic") or [x * f for x, f in zip(_range(name, loc), (SPAN, 1 / SPAN))]
    where = (
        f"; inside the realistic range {lo:.3g}-{hi:.3g}" if lo <= m["magnitude"] <= hi else
        f"; {m['magnitude'] / hi:.2g} x the top of the realistic range {lo:.3g}-{hi:.3g}: not "
        "a plausible explanation alone" if m["magnitude"] > hi else
        f"; below the realistic range {lo:.3g}-{hi:.3g}")
    return (f"{config}: the paper's nonlinear fits ({paper}) are what {name} at {loc} with "
            f"{m['size_param']} = {m['magnitude']:.4g} gives: refit fits {got} ({verdict}"
            f"{where})")


def print_side_by_side(config: str, table: dict) -> None:
    """The paper beside ipwec on stdout: levels, then Tables A.2/A.3 row by row."""
    print(f"\n{config}")
    for r in (table.get("levels") or {}).get("rows", []):
        print(f"  level {r['output']:12s} {r['part']:10s} paper {r['paper_sd']:7.2f} "
              f"ipwec {r['ipwec_sd']:7.2f} {r['unit']:5s} x{r['ratio']:.2f}"
              f"{'' if r['within_10pct'] else '  (not within 10 %)'}")
    for m in table.get("effect_match") or []:
        print("  " + match_sentence(config, m))
    for r in effect_rows(config, table.get("effect_match") or []):
        if r["lin_val"] is not None and r["lin_train"] is not None:
            print(f"    {r['effect']} {r['magnitude']}: {r['output']} linear fit train "
                  f"{r['lin_train']:.1f} % (paper {r['paper_lin_train']:.1f}), validation "
                  f"{r['lin_val']:.1f} % (paper {r['paper_lin_val']:.1f})")
    check = (table.get("levels") or {}).get("coulomb_check")
    if check:
        for label in ("as identified", "Coulomb at its lower bound"):
            print(f"  linear model on the validation trial, rig {label}: " + ", ".join(
                f"{c} {v:.1f} %" for c, v in check[label].items()))
    for r in table["paper_side_by_side"]:
        fit = "   --  " if r["ipwec_fit"] is None else f"{r['ipwec_fit']:7.2f}"
        diff = "  --  " if r["fit_diff"] is None else f"{r['fit_diff']:+7.2f}"
        rm = "  --  " if r["ipwec_rmse"] is None else f"{r['ipwec_rmse']:6.2f}"
        print(f"  {r['output']:12s} {r['model']:9s} {r['part']:10s} fit paper "
              f"{r['paper_fit']:7.2f} ipwec {fit} ({diff})  RMSE paper {r['paper_rmse']:6.2f}"
              f" ipwec {rm} {r['unit']}")
