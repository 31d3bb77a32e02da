"""Each matrix case's own detection limit: the paper-budget limit scaled to its data.

The detection limit of :mod:`model.gap.selfcheck.detection` is measured with the paper's data budget
(3 x 750 s training trials and a validation trial at 1 kHz, the bench's sensor). A matrix
case (:mod:`model.gap.selfcheck.matrix`) has its own: 120-900 s trials, 200 Hz-2 kHz, each channel's
noise x0.25-x4, the excitation x0.5-x2. A magnitude above the paper-budget limit can lie
below what that case's data can show (a 120 s, four-times-noisier case), so the matrix is
also judged against each case's own limit:

    case limit = measured paper-budget limit x (predicted limit of the case's design)
                                               / (predicted limit of the paper's design).

The predicted limit is :func:`model.gap.selfcheck.predicted.predict_limits`'s: the size at which the
screen's statistic passes its threshold 90 % of the time, from the robust sd of the
effect's size on no-effect data (and the threshold, which grows with the number of
segments). Here it comes from the case's own design with the effect removed (the same
seeds, the same sensor: the trials the case would have had without the effect), so it
never depends on how well the diagnosis did on the effect. Besides the data budget it
carries what one no-effect screen carries: the case's jittered truth and the baseline
fitted on it, and one noise realisation (the robust sd from some 30-300 segments, a few
per cent to 15 % uncertain); the paper's reference is one such prediction too (seed 1,
``model/gap/data/detection_predicted.json``). That the later stages lose a constant
share of the screen's power across budgets is the assumption (the measured pendulum limits
were 4-100 times the predicted ones, effect by effect, at one budget).
"""

from __future__ import annotations

import math
import time
from functools import partial
from typing import Callable

from ..pipeline.key import Key
from ..pipeline.rules import GapRules
from .cases import ALL_KEYS, draw_case
from .limits import predicted_factors
from .matrix import emulated, draw_matrix
from .predicted import predicted_entry, screen_of_trials
from .runs import run_jobs

__all__ = ["case_budget", "run_budgets", "budget_ratios"]



def case_budget(case, paper: dict, rules: GapRules | None = None) -> dict:
    """The budget row of one effect case: its predicted factor (the screen of its design
    without the effect) and the ratio to the paper design's. A failure is recorded in
    ``error``, not raised."""
    rules = rules or GapRules()
    key = Key(*case.effect)
    label = key.label
    row = {"case": case.case, "seed": case.seed, "config": case.config, "effect": label}
    t0 = time.perf_counter()
    try:
        drawn = draw_case(case.config, case.seed, case.kind, magnitude=case.magnitude or 1.0,
                          spread=False, effect=case.effect, pool=ALL_KEYS)
        null = drawn["truth"].replace(effects=[])
        trials, _ = emulated(case, null)
        rows, n_seg, _ = screen_of_trials(case.config, trials, case.case, rules, [key])
        entry = predicted_entry(key, rows, n_seg, rules, null)
        ref = paper.get(case.config, {}).get(label)
        ratio = (entry["factor"] / ref if entry["factor"] is not None and ref
                 and math.isfinite(entry["factor"]) else None)
        row.update(factor=entry["factor"], paper_factor=ref, ratio=ratio, n_seg=n_seg,
                   sd=entry["sd"], aliased=entry["aliased"], error=None)
    except Exception as exc:  # a long run records a failed case and goes on
        row.update(factor=None, paper_factor=None, ratio=None, error=f"{type(exc).__name__}: {exc}")
    row["elapsed_s"] = time.perf_counter() - t0
    return row


def run_budgets(cases: int, seed: int, *, workers: int = 1, executor=None, out=None,
                progress: Callable[[dict], None] | None = None, predicted=None) -> list[dict]:
    """The budget row of every effect case of ``draw_matrix(cases, seed)`` (resumable
    JSON lines in ``out``, on ``executor`` or ``workers``, as
    :func:`model.gap.selfcheck.matrix.run_matrix`)."""
    design = [c for c in draw_matrix(cases, seed) if c.effect]
    runner = partial(case_budget, paper=predicted_factors(predicted))
    return run_jobs(design, runner, key=lambda c: c.case,
                    design={"design": "matrix budget", "cases": int(cases), "seed": int(seed)},
                    workers=workers, executor=executor, progress=progress, out=out)


def budget_ratios(rows, predicted=None) -> dict[int, float]:
    """{case: ratio} of the budget rows that have a predicted factor: the row's factor
    over the paper design's predicted factor as it is now (``predicted``: that file,
    default :data:`model.gap.selfcheck.limits.PREDICTED_PATH`), so rows computed before a
    new prediction count against it. An effect the baseline absorbs (aliased, on either
    design) has none: its case counts among those whose limit is not known."""
    paper = predicted_factors(predicted)
    out = {}
    for r in rows:
        ref = paper.get(r.get("config"), {}).get(r.get("effect"))
        f = r.get("factor")
        if f is not None and ref and math.isfinite(f) and f > 0 and not r.get("aliased"):
            out[int(r["case"])] = float(f / ref)
    return out
