"""Each foreign-bench case's own detection limit: the paper-budget limit scaled to its data.

The detection limits (:mod:`model.gap.selfcheck.limits`) are measured on ipwec's own bench
at the paper's data budget (3 x 750 s training trials, white sensors). A foreign
case has 120-300 s trials and, half of the time, a bench's sensors (coloured torque noise,
derivative velocities, coarse encoders), so a magnitude above the paper-budget limit can
lie below what its own data can show. As on the own bench
(:mod:`model.gap.selfcheck.budget`), the case's own limit is

    own limit = measured limit x (predicted limit of the case's design)
                               / (predicted limit of the paper's design),

the predicted limit being the screen's (:func:`model.gap.selfcheck.predicted.
predicted_entry`) on the case's own trials with its effects removed: the same rig,
sensors, excitations and seeds, emulated by the foreign bench without the effects, so it
never depends on how well the diagnosis did on the effect.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import replace
from pathlib import Path

from ...core.params import initial_params
from ..pipeline.rules import GapRules
from .limits import predicted_factors
from .predicted import predicted_entry, screen_of_trials

__all__ = ["foreign_budget"]


def foreign_budget(case, trials_of, paper: dict | None = None) -> list[float | None]:
    """Per effect of ``case`` (a :class:`~model.gap.selfcheck.foreign_matrix.ForeignCase`),
    the ratio of its design's predicted limit to the paper design's (None where either is
    unknown or the baseline absorbs the effect). ``trials_of(case, folder)`` emulates a
    case's trials (:func:`model.gap.selfcheck.foreign_matrix._trials`)."""
    keys = case.keys()
    if not keys:
        return []
    null = replace(case, effects=(), magnitudes=())
    with tempfile.TemporaryDirectory() as tmp:
        trials, truth = trials_of(null, Path(tmp))
    rules = GapRules()
    rows, n_seg, _ = screen_of_trials(case.config, trials, case.case, rules, keys)
    ref_params = initial_params(case.config).replace(T_peak=truth["rig"]["T_peak"])
    paper = predicted_factors() if paper is None else paper
    out: list[float | None] = []
    for key in keys:
        entry = predicted_entry(key, rows, n_seg, rules, ref_params)
        ref = paper.get(case.config, {}).get(key.label)
        f = entry["factor"]
        ok = f is not None and ref and math.isfinite(f) and f > 0 and not entry["aliased"]
        out.append(float(f / ref) if ok else None)
    return out
