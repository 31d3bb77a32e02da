"""The leader's refinement on full-length simulations, beside the contenders it cannot yet beat.

The segmented re-identification ranks the candidates; the leader, and any candidate the
validation data cannot rank below it (:func:`contenders`), is then refined as
identification refines its segmented stage, every baseline parameter free
(:func:`refine_leader`).
"""

from __future__ import annotations

from dataclasses import replace

from ...core.params import ParamSet
from .candidates import evaluate
from .key import Key
from .refit import RefitData, RefitJob
from .request import Run
from .scores import log_odds, ranked
from .stages import BASES, FREE_RUN, Basis, Refined, Residuals, Scored
from .structural import equivalent_keys

__all__ = ["contenders", "refine_leader", "effects_at"]


def effects_at(params: ParamSet, key: Key) -> list:
    """The effects of ``params`` at ``key`` (its one effect there, or none)."""
    return [e for e in params.effects if Key.of(e) == key]


def contenders(run: Run, gap: Residuals, evaluated: dict[Key, Scored], by: Basis) -> list:
    """The leader and the candidates the validation data cannot yet rank below it (log-odds
    under ``rules.contender_log_odds`` on the free run or on the short simulations), at
    most ``rules.refine_contenders`` in all, and the leader's exact twin
    (:mod:`model.gap.pipeline.structural`) when it gains too: each is refined, so the
    leader's refinement (every baseline parameter free) does not decide a near tie by
    itself."""
    order = ranked(evaluated, by)
    lead = order[0][1]
    twins = equivalent_keys(run.config, order[0][0])  # the same model within the bounds

    def close_on(v: Scored, basis: Basis) -> bool:
        return (log_odds(lead.on(basis).energy, v.on(basis).energy, gap.on(basis).dof)
                < run.rules.contender_log_odds)

    gaining = [(k, v) for k, v in order[1:] if v.on(by).gain >= run.rules.accept_gain]
    rivals = [(k, v) for k, v in gaining if k not in twins
              and any(close_on(v, basis) for basis in BASES)]
    # an exactly equivalent entry is the same model only while its equivalent values lie
    # within the bounds (model.gap.pipeline.structural.equivalent); beyond them (a large
    # encoder offset moving theta_s past its bound) it is another model, whose shortfall
    # may be its own refit's: refined beside the leader, outside the contenders' count
    # (seed-79 case 93: a swing encoder offset of 0.075 rad in system named the
    # pendulum's; its segmented refit stopped at 0.031 and was never refined)
    twin = [kv for kv in gaining if kv[0] in twins][:1]
    return order[:1] + rivals[:max(run.rules.refine_contenders - 1, 0)] + twin


def refine_leader(run: Run, data: RefitData, gap: Residuals,
                  evaluated: dict[Key, Scored], by: Basis = FREE_RUN) -> Refined:
    """Refine the leader, and any close contender (:func:`contenders`), on full-length
    simulations (as identification does after its segmented stage), every baseline
    parameter free; each replaces its segmented estimate if it closes at least as much.
    Returns the candidates and the trail entries (the leader's first)."""
    pairs = contenders(run, gap, evaluated, by)
    run.report(0.85, "refining " + ", ".join(f"{k.effect} at {k.location}" for k, _ in pairs)
               + " on full-length simulations")
    jobs = [RefitJob(effects_at(v.params, k), "refine", start=v.params, segmented=False,
                     full_iterations=run.rules.refine_iterations) for k, v in pairs]
    steps: list[dict] = []
    for (key, lead), polished in zip(pairs, evaluate(run, data, gap, jobs, "refine")):
        if polished is None:  # the refinement diverged: the segmented estimate stays
            continue
        before, after = lead.on(by).closure, polished.on(by).closure
        steps.append({"step": "refine the leader on full-length simulations" if not steps
                      else "refine a close contender on full-length simulations",
                      "candidate": key.label, "score": by,
                      "closure_before": round(float(before), 4),
                      "closure_after": round(float(after), 4)})
        if after >= before:
            # the record keeps the global profile the leader's refit started from
            kept = replace(polished.refit, profile=lead.refit.profile)
            evaluated = {**evaluated, key: replace(polished, refit=kept)}
    return Refined(evaluated, steps)
