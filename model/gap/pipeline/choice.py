"""The choice of effects: the deciding basis, a near tie, the first effect and a second.

:func:`choose` runs the steps after the re-identification of the candidates: the leader's
refinement (:mod:`model.gap.pipeline.leader`), the basis that decides
(:func:`~model.gap.pipeline.rules.deciding_basis`) and a near tie of the free run
(:func:`near_tie`), the first effect (:func:`first_effect`), a second beside it
(:func:`second_effect`), and the acceptance of the chosen model against the held-out tests
(:func:`~model.gap.pipeline.rules.closes`, :mod:`model.gap.pipeline.matched`).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ...core.effects import CATALOGUE
from .candidates import evaluate, screen_problem
from .key import Key
from .leader import effects_at, refine_leader
from .matched import matched_test
from .refit import RefitData, RefitJob
from .request import Run, timed
from .rules import GapRules, accepted_leader, closes, deciding_basis, passes, second_accepted
from .scores import log_odds, ranked, share_of_the_rest
from .screen import screen
from .stages import (BASES, FREE_RUN, SHORT, Basis, Choice, Residuals, Score, Scored,
                     SecondLook, Selection)
from .structural import equivalent_keys

__all__ = ["choose", "near_tie", "tie_ranked", "first_effect", "second_effect",
           "further_effects", "remainder_significant"]


def choose(run: Run, data: RefitData, gap: Residuals, evaluated: dict[Key, Scored],
           trail: list, timings: dict, lm: dict) -> Choice:
    """Refine the leader, pick the deciding basis, select the first effect and look for a
    second; accept only on a significant gap (appends to ``trail`` and ``timings``;
    ``lm``: each candidate's screen statistic on the training trials)."""
    rules = run.rules
    every = dict(evaluated)
    evaluated = _within_range(evaluated, trail)
    by = deciding_basis(rules, evaluated)
    if accepted_leader(rules, ranked(evaluated, by), by):
        with timed(timings, "refine_s"):
            refined = refine_leader(run, data, gap, evaluated, by)
        every.update(refined.evaluated)
        evaluated = _within_range(refined.evaluated, trail)
        trail.extend(refined.step)
        by = deciding_basis(rules, evaluated)
    tie = near_tie(rules, evaluated, gap, run.config) if by == FREE_RUN else None
    if tie is not None:
        # parsimony keeps the free run's closures: neither score decided
        by = SHORT if tie["rule"] == "short" else by
        trail.append(_tie_step(tie))
    order = tie_ranked(evaluated, tie) if tie else ranked(evaluated, by)
    sel = first_effect(rules, order, by)
    # a near tie's pair both pass on the free run: its closure still says what is left
    if sel.best is not None and (by == FREE_RUN or tie is not None) and gap.significant:
        with timed(timings, "second_s"):
            sel = further_effects(run, data, gap, sel, trail, order)
    matched = matched_test(rules, gap, order, lm)
    if sel.best is not None and not closes(rules, gap, sel.best, by, matched):
        sel = Selection([], None)
    return Choice({**every, **evaluated}, by, order, sel, matched, tie)


#: an effect parameter within this share of its search range's width of the range's far
#: end is on it (the same share as a baseline parameter at a bound)
AT_END = 1e-3


def at_range_end(key: Key, scored: Scored) -> list[str]:
    """The effect parameters of ``key`` whose re-identified value sits at the far end of the
    catalogue's search range (the upper end, or a signed parameter's lower one): the data
    asked for more than the effect's form has, so the estimate is the range's, not the
    rig's (a swing drag at its largest damps the response to the segments' noisy start
    velocities and wins the short simulations on a clean rig)."""
    out = []
    prefix = f"{key.effect}:{key.location}:"
    for n in scored.refit.free:
        if not n.startswith(prefix):
            continue
        lo, hi = scored.params.bound(n)
        v, w = scored.params[n], hi - lo
        if not (np.isfinite(w) and w > 0):
            continue
        if hi - v <= AT_END * w or (lo < 0 and v - lo <= AT_END * w):
            out.append(n)
    return out


def _within_range(evaluated: dict[Key, Scored], trail: list) -> dict[Key, Scored]:
    """``evaluated`` without the candidates an effect parameter of which sits at the end of
    its range (:func:`at_range_end`), noted in ``trail``; they stay in the report."""
    ends = {k: at_range_end(k, s) for k, s in evaluated.items()}
    out = {k: s for k, s in evaluated.items() if not ends[k]}
    if len(out) < len(evaluated):
        trail.append({"step": "leave out the candidates whose effect parameter sits at the "
                              "end of its range (the estimate is the range's, not the rig's)",
                      "candidates": [k.label for k in evaluated if ends[k]],
                      "parameters": sorted(n for v in ends.values() for n in v)})
    return out


def _tie_step(tie: dict) -> dict:
    """The trail entry of a near tie's decision."""
    return {"step": "decide a near tie of the free run on short simulations"
            if tie["rule"] == "short" else "decide a near tie of both scores by "
            "parsimony (fewer parameters)",
            **{k: tie[k] for k in ("winner", "over", "threshold", "params")},
            "log_odds_free_run": tie["free_run"], "log_odds_short": tie["short"]}


def near_tie(rules: GapRules, evaluated: dict[Key, Scored], gap: Residuals,
             config: str) -> dict | None:
    """A near tie of the free run that the short simulations or parsimony decide, or None.

    The pair: the free run's leader and the first candidate after it that is not the same
    model (:func:`model.gap.pipeline.structural.equivalent_keys`), ordered by their
    free-run log-odds (each channel weighed by its own dof, which the closure's ranking is
    not). A near tie when both are accepted on both scores, the free run prefers one by
    less than ``rules.contender_log_odds`` and the short simulations prefer the other.
    When they do so by less than that threshold too and one has fewer parameters, that
    one is taken (parsimony: the two scores conflict and neither has evidence for the
    extra parameter; a swing drag and the Stribeck hump with the joint's Coulomb level
    lowered are close to one model there, and in the four such ties of matrix seeds 47,
    71 and 73, all swing drags, the short simulations' preference of 1.9-3.7 nats pointed
    either way); otherwise the short simulations decide when they prefer the other by
    more than the free run prefers the first. Returns {"free_run": that log-odds (>= 0),
    "short": the short one of the same order (< 0), "threshold", "winner", "over"
    (effect@location), "rule": "short" or "parsimony", "params": the winner's and the
    other's parameter counts, "free_run_leader"}; None for no near tie, or one the free
    run's leader wins on the short simulations' rule."""
    order = ranked(evaluated, FREE_RUN)
    rest = [kv for kv in order[1:] if kv[0] not in equivalent_keys(config, order[0][0])]
    if not rest:
        return None
    pair = [order[0], rest[0]]

    def pair_lo(by: Basis) -> float:
        return log_odds(pair[0][1].on(by).energy, pair[1][1].on(by).energy, gap.on(by).dof)

    if pair_lo(FREE_RUN) < 0:
        pair.reverse()
    lo = {by: pair_lo(by) for by in BASES}
    accepted = all(passes(rules, s.on(by)) for _, s in pair for by in BASES)
    # the two scores prefer different candidates, the free run by less than the threshold
    if not (accepted and lo[FREE_RUN] < rules.contender_log_odds and lo[SHORT] < 0):
        return None
    counts = [len(CATALOGUE[k.effect].params) for k, _ in pair]
    if -lo[SHORT] < rules.contender_log_odds and counts[0] != counts[1]:
        rule, won = "parsimony", int(counts[1] < counts[0])
    elif -lo[SHORT] > lo[FREE_RUN]:
        rule, won = "short", 1
    else:
        return None
    return {"free_run": round(lo[FREE_RUN], 3), "short": round(lo[SHORT], 3),
            "threshold": rules.contender_log_odds, "winner": pair[won][0].label,
            "over": pair[1 - won][0].label, "rule": rule,
            "params": [counts[won], counts[1 - won]], "free_run_leader": pair[0][0].label}


def tie_ranked(evaluated: dict[Key, Scored], tie: dict) -> list[tuple[Key, Scored]]:
    """The candidates after a near tie: its winner, the candidate it beat, then the rest
    in the free run's order."""
    first = [next(kv for kv in evaluated.items() if kv[0].label == tie[k])
             for k in ("winner", "over")]
    return first + [kv for kv in ranked(evaluated, FREE_RUN) if kv not in first]


def first_effect(rules: GapRules, order: list[tuple[Key, Scored]],
                 by: Basis = FREE_RUN) -> Selection:
    """Greedy forward selection, first step: the best single effect, if it gains enough."""
    if not accepted_leader(rules, order, by):
        return Selection([], None)
    key, best = order[0]
    return Selection([key], best)


def remainder_significant(rules: GapRules, gap: Residuals, score: Score) -> bool:
    """Whether the gap a model leaves is still significant against the floor: a validation
    channel whose residual energy is above ``rules.gap_ratio`` floors and above the
    threshold of the Where test of that channel (its energy test on the channel's
    effective degrees of freedom, :mod:`model.gap.pipeline.where`)."""
    thresholds = {r["channel"]: r.get("threshold") or 0.0 for r in gap.where["channels"]
                  if r["role"] == "validation"}
    for ch, (e, f, _) in score.energy.items():
        if f > 0 and ch in thresholds and e / f > max(rules.gap_ratio, thresholds[ch]):
            return True
    return False


def further_effects(run: Run, data: RefitData, gap: Residuals, first: Selection,
                    trail: list, order: list[tuple[Key, Scored]]) -> Selection:
    """Forward selection after the first effect: while fewer than ``rules.max_effects``
    are chosen and the chosen model leaves more than ``1 - rules.second_below`` of the gap
    or a remainder that is significant against the floor (:func:`remainder_significant`),
    look for one more (:func:`second_effect`; ``order``: the re-identified candidates,
    best first, whose own estimates are tried beside the new screen's); stop at the first
    that is not kept."""
    sel = first
    while len(sel.chosen) < run.rules.max_effects:
        assert sel.best is not None
        score = sel.best.free_run
        if not (score.closure < run.rules.second_below
                or remainder_significant(run.rules, gap, score)):
            break
        look = second_effect(run, data, gap, sel, order)
        trail += [look.step] if look.step else []
        if look.selection is sel:
            break
        sel = look.selection
    return sel


def second_effect(run: Run, data: RefitData, gap: Residuals, first: Selection,
                  order: Sequence[tuple[Key, Scored]] = ()) -> SecondLook:
    """Screen again with the effects chosen so far in the model; re-identify them with
    each of the screen's leaders (up to ``rules.refit_top``, those explaining
    ``rules.refit_share`` of the first's; from the chosen model and the screen's estimate,
    the new effect's parameters profiled over their range, a segmented stage, then full
    length with every baseline parameter free), and the candidates
    re-identified alone that passed (``order``: a second effect's signature at the first's
    model can be mostly in the span of the baseline's parameters, which the screen
    discounts, while alone it was refitted and scored); keep the one that closes most
    if :func:`~model.gap.pipeline.rules.second_accepted`. Returns the selection and the
    trail entry (None when no further candidate)."""
    rules, keys, best = run.rules, first.chosen, first.best
    assert best is not None  # a first effect was chosen
    n = len(keys) + 1
    run.report(0.9, f"looking for effect {n}")
    p1 = best.params
    taken = set(keys) | {k for key in keys for k in equivalent_keys(run.config, key)}
    looked = [c for c in screen(screen_problem(run, data, p1, f"screen {n}"), p1, run.pairs)
              if c.key not in taken]
    passing = [c for c in looked if c.sign_ok and c.dbic > rules.screen_dbic]
    # beside those the screen passes, any that explains as much of the residual as they do
    # (its dBIC can be low when most of its signature is in the span of the joint's own
    # parameters, which the refit frees anyway)
    bar = rules.refit_share * max((c.explained for c in passing), default=np.inf)
    second = passing + [c for c in looked if c.sign_ok and c not in passing
                        and c.explained >= bar]
    screened = {c.key.label: {"dbic": round(float(c.dbic), 1), "sign_ok": bool(c.sign_ok),
                              "explained": round(float(c.explained), 4)}
                for c in sorted(looked, key=lambda c: -c.dbic)[:6]}
    # the screen ranks them linearised at the chosen model: refit the few it cannot part
    top = sorted(second, key=lambda c: -c.explained)
    leaders: list[tuple[Key, list]] = [
        (c.key, [c.as_effect()]) for c in top[:rules.refit_top]
        if c.explained >= rules.refit_share * top[0].explained] if top else []
    alone: list[tuple[Key, list]] = [(k, effects_at(s.params, k)) for k, s in order
             if k not in taken and passes(rules, s.free_run)]
    # one try per candidate: a refitted-alone estimate before the screen's (the
    # linearised one is only a start where the refit has not been made)
    starts: dict[Key, list] = {}
    for k, effects in alone[:rules.refit_top] + leaders:
        starts.setdefault(k, effects)
    tries = list(starts.items())[:rules.refit_top]
    if not tries:
        return SecondLook(first, None)
    kept = [e for key in keys for e in effects_at(p1, key)]
    jobs = [RefitJob(kept + new, f"refit {n} effects", start=p1, segmented=True,
                     full_iterations=rules.second_iterations, profile=True)
            for _, new in tries]
    fits = [(k, s) for (k, _), s in zip(tries, evaluate(run, data, gap, jobs,
                                                        f"refit {n} effects"))
            if s is not None]
    if not fits:
        return SecondLook(first, {"step": f"effect {n}", "candidate": tries[0][0].label,
                                  "diverged": True})
    k2, both = max(fits, key=lambda cs: cs[1].free_run.closure)
    one_c, both_c = best.free_run.closure, both.free_run.closure
    step = {"step": "second effect" if n == 2 else f"effect {n}", "candidate": k2.label,
            "screened": screened,
            "tried": {k.label: round(float(sc.free_run.closure), 4) for k, sc in fits},
            "closure_one": round(float(one_c), 4), "closure_both": round(float(both_c), 4),
            "share_of_the_rest": round(share_of_the_rest(one_c, both_c), 4)}
    if second_accepted(best.free_run, both.free_run, rules):
        return SecondLook(Selection(keys + [k2], both, tuple(first.models()) + (both,)),
                          step)
    return SecondLook(first, step)
