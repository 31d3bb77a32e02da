"""When no effect was chosen: the baseline refined, the blind refits, the held-out test's leader.

"unexplained" is only said of a gap a converged baseline leaves, and ``none`` only of a
gap the held-out test does not find either: :func:`after_polish` refines the baseline
(:func:`~model.gap.pipeline.baseline.polish_baseline`) and, when a significant gap
remains, re-identifies the candidates whose profile lowers the cost most (:func:`blind`);
:func:`matched_leader` takes the leader the held-out test still prefers against the
refined baseline.
"""

from __future__ import annotations

import math
from dataclasses import replace

from .baseline import polish_baseline
from .candidates import blind_leaders, leaders, refit_all
from .choice import choose
from .matched import matched_test
from .refit import RefitData, profile_ratio
from .request import Run, timed
from .rules import GapRules, closes
from .scores import weighted
from .stages import Baseline, Choice, Residuals, Screened, Selection

__all__ = ["after_polish", "blind", "matched_leader"]


def after_polish(run: Run, base: Baseline, gap: Residuals, screened: Screened,
                 chosen: Choice, train, log) -> tuple[Baseline, Residuals, Choice]:
    """Refine a baseline no effect explains and redo "where"; when the refined baseline
    still leaves a significant gap, the blind refits (:func:`blind`) of the candidates not
    re-identified yet: taken when the screen saw no candidate, or when one of them is
    chosen after the leaders failed. ``log``: (trail, timings, lm)."""
    trail, timings, lm = log
    with timed(timings, "baseline_refine_s"):
        polished = polish_baseline(run, base, train)
    base, gap = polished.base, polished.gap
    if gap.significant:
        # the next candidates by screen LM, from the refined baseline; after failed
        # leaders, kept only if one is chosen
        data = replace(screened.data, baseline=base.params)
        steps: list = []
        found = blind(run, data, gap, screened, steps, timings, lm,
                      skip={c.key for c in leaders(run.rules, screened.candidates)})
        if found is not None and (not chosen.evaluated or found.selection.chosen):
            trail.extend(steps)
            return base, gap, found
        if found is not None:
            trail.append({"step": "re-identified the next candidates by screen LM after the "
                                  "leaders failed; none was chosen, the leaders' result stands",
                          "candidates": steps[0]["candidates"] if steps else []})
    # the held-out tests against the refined baseline, the one the verdict is about
    return base, gap, replace(chosen, matched=matched_test(run.rules, gap, chosen.ranked, lm))


def blind(run: Run, data: RefitData, gap: Residuals, screened: Screened, trail: list,
          timings: dict, lm: dict, skip=frozenset()) -> Choice | None:
    """A significant gap that a refined baseline still leaves and that no candidate
    explains: either no candidate passed the screen (the segmented training residual is
    blind to it: a rest angle Coulomb friction holds off its equilibrium, a slow drift)
    or the leaders' refits (``skip``) all failed (the screen's linearisation at zero
    effect misranks an effect that changes the motion qualitatively, a dead zone wider
    than the pendulum's swing about its rest). Every candidate not yet re-identified is
    profiled over its whole range (:func:`~model.gap.pipeline.refit.profile_ratio`), and
    the ``rules.blind_refits`` whose profile lowers the cost most are re-identified from
    the refined baseline (its own parameters at their optimum: what a refit gains is the
    effect's; :func:`~model.gap.pipeline.candidates.blind_leaders`)."""
    pool = [c for c in screened.candidates if c.key not in skip]
    with timed(timings, "blind_rank_s"):
        ratios = dict(zip((c.key for c in pool), run.executor.map(
            profile_ratio, [c.as_effect() for c in pool], shared=data,
            label="gap profiles", cancel=run.cancel)))
    picked = blind_leaders(run.rules, pool, ratios)
    with timed(timings, "blind_refit_s"):
        evaluated = refit_all(run, data, gap, picked)
    if not evaluated:
        return None
    why = ("the screen's leaders closed nothing" if skip else "the screen saw no effect")
    trail.append({"step": f"re-identify the candidates whose profile over their whole range "
                          f"lowers the segmented cost most ({why}; the refined baseline still "
                          "leaves a significant gap)",
                  "candidates": [c.key.label for c in picked],
                  "profiled_ratio": {k.label: round(float(v), 4)
                                     for k, v in ratios.items() if math.isfinite(v)}})
    return choose(run, data, gap, evaluated, trail, timings, lm)


def matched_leader(rules: GapRules, gap: Residuals, chosen: Choice, trail: list) -> Choice:
    """``chosen`` with its leader taken when nothing was chosen, the gap is one only the
    held-out test finds and that test, against the refined baseline, still prefers the
    leader on the deciding basis, whose residual is below the refined baseline's and
    within the gap test's margin (:func:`~model.gap.pipeline.rules.closes`).

    Matrix seed 79: of the no-effect cases none had that test significant (0 of 51),
    while five effect cases whose leader gained 0.03-0.1 floors were said ``none`` with it
    significant (log-odds 12-25 against thresholds of 7.6-8.7), four with the truth leading."""
    if chosen.selection.chosen or gap.significant or not chosen.matched["significant"]:
        return chosen
    key, best = chosen.ranked[0]
    by = chosen.by
    if (by not in chosen.matched["passing"]
            or weighted(best.on(by).energy)[0] >= weighted(gap.on(by).energy)[0]
            or not closes(rules, gap, best, by, chosen.matched)):
        return chosen
    trail.append({"step": "take the leader on the held-out likelihood-ratio test against "
                          "the refined baseline (not accepted on its energy gain)",
                  "candidate": key.label, "gain": round(float(best.on(by).gain), 4),
                  "log_odds": chosen.matched["log_odds"],
                  "short_log_odds": chosen.matched["short_log_odds"],
                  "threshold": chosen.matched["threshold"]})
    return replace(chosen, selection=Selection([key], best))
