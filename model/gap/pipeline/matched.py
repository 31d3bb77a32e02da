"""The held-out likelihood-ratio tests of the best candidate against the baseline.

Tests aimed at one alternative, and so far more powerful than the energy test of the gap:
they can find a gap the energy test misses (the report's ``verdict.matched_test``).
"""

from __future__ import annotations

import math
from typing import Any

from .key import Key
from .rules import GapRules
from .scores import log_odds
from .stages import BASES, FREE_RUN, SHORT, Residuals, Scored

__all__ = ["matched_test"]


def matched_test(rules: GapRules, gap: Residuals, ranked: list[tuple[Key, Scored]],
                 lm: dict) -> dict:
    """The held-out likelihood-ratio tests of the best re-identified candidate against the
    baseline on the validation trials (:func:`model.gap.pipeline.scores.log_odds`): one on
    the free-run simulations (the Where test's dof), one on the short simulations from
    measured states (their own dof, :class:`model.gap.pipeline.prediction.ShortSims`; the
    free run of a lightly damped joint has about one dof). Both weigh each channel by the
    effective degrees of freedom of its residual, from the noise floor's spectrum (an
    equivalent-dof or batch-means count: coloured noise has far fewer than one a sample),
    never by its number of samples. Threshold
    ``rules.matched_log_odds`` + ln(candidates) + ln 2 (Bonferroni over the candidates and
    the two tests); ``rules.matched_log_odds`` None turns them off (reported, never
    decides).

    A gap only the validation trials show (training within the noise) counts only when
    the training trials show this candidate's signature at the same odds (``lm``: its
    screen statistic LM, a likelihood ratio on the training trials' segments, with LM / 2
    above the threshold): an effect the baseline absorbs at the training trials'
    amplitudes, not the baseline's extrapolation from data that do not determine it."""
    out: dict[str, Any] = {"log_odds": None, "short_log_odds": None, "threshold": None,
                           "significant": False, "by": None, "passing": []}
    if not ranked:
        return out
    key, best = ranked[0]
    lo = {by: log_odds(best.on(by).energy, gap.on(by).energy, gap.on(by).dof) for by in BASES}
    out.update(log_odds=lo[FREE_RUN], short_log_odds=lo[SHORT])
    if rules.matched_log_odds is None:
        return out
    thr = rules.matched_log_odds + math.log(len(ranked)) + math.log(2.0)
    validation_only = gap.where["significant"] and not gap.where["gap_in_training"]
    seen_in_training = 0.5 * lm.get(key, -math.inf) > thr
    passing = [b for b in BASES if lo[b] > thr]
    ok = bool(passing) and (seen_in_training or not validation_only)
    return {**out, "threshold": thr, "significant": ok, "by": passing[0] if ok else None,
            "passing": passing if ok else []}
