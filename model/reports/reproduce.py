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
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from ..data.bench import bench_trials
from ..identification.fit import IdentifyResult, identify
from ..core.params import initial_params
from .identify import result_document, write_html_report
from .page import dump_json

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


def reproduce(out_dir, *, seed: int = 1, duration: float | None = None, progress=None) -> dict:
    """Run the workflow; writes tables.json, <config>.json and report.html in ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    sections, docs = [], {}
    results: dict[str, IdentifyResult] = {}
    plan = ["swing", "pendulum", "system"]
    for k, config in enumerate(plan):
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
        doc = result_document(res, train, validate)
        docs[config] = doc
        dump_json(out / f"{config}.json", doc)
        note = ("Seeded from the swing and pendulum estimates (pendulum joint from pendulum, "
                "swing friction from swing)." if config == "system" else
                "Started from the paper's initial values.")
        sections.append({"title": f"{config} model", "doc": doc, "params": res.params,
                         "config": config, "validation": trials["validation"],
                         "note": f"Emulated bench trials (seed {seed + 100 * k}; the truth is "
                                 f"the paper's Table A.1 estimate). {note}"})
    tables = {c: {"table_a1": d["table"], "combinations": d["combinations"],
                  "table_a2_fit": {"train_average": d["fit_average_train"],
                                   "validation": d["fit"]["validation"]},
                  "table_a3_rmse": d["rmse"], "warnings": d["warnings"]}
              for c, d in docs.items()}
    (out / "tables.json").write_text(json.dumps(tables, indent=2) + "\n")
    write_html_report(out / "report.html", sections)
    elapsed = time.perf_counter() - t0
    if progress is not None:
        progress(1.0, f"done in {elapsed:.0f} s")
    print(f"reproduced the paper's workflow in {elapsed:.0f} s -> {out}/report.html, "
          f"{out}/tables.json")
    return {"tables": tables, "elapsed_s": elapsed}
