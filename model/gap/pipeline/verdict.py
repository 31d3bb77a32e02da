"""The verdict of the gap diagnosis: the effects named, ``none`` or ``unexplained``.

:func:`verdict` names the chosen effects (:func:`effect_verdict`), says ``none`` without a
significant gap (:func:`no_gap_verdict`) and ``unexplained`` for a significant gap no
effect closes (:func:`unexplained_verdict`), each with its confidence; :func:`annotated`
adds what the data cannot tell apart (:mod:`model.gap.pipeline.structural`);
:func:`decided_label` says which basis decided, and why.
"""

from __future__ import annotations

import math

from ...core.params import ParamSet
from .key import Key
from .prediction import SEGMENT_S
from .rules import GapRules
from .scores import log_odds
from .stages import FREE_RUN, Basis, Baseline, Residuals, Scored, Selection
from .structural import cannot_exclude, equivalent_keys, equivalent_rows

__all__ = ["verdict", "annotated", "decided_label", "effect_verdict", "no_gap_verdict",
           "unexplained_verdict", "none_confidence", "effect_of"]


def verdict(rules: GapRules, sel: Selection, ranked: list[tuple[Key, Scored]],
            gap: Residuals, by: Basis) -> dict:
    """The chosen effects, ``none`` without a significant gap, else ``unexplained``."""
    if sel.chosen:
        assert sel.best is not None  # chosen effects come with their model
        twins = {o for k in sel.chosen for o in equivalent_keys(gap.where["config"], k)}
        # a gap Where or the energy test does not find significant (only the held-out
        # test did) is too small for its closure to mean much
        return effect_verdict(sel.chosen, sel.best, ranked, by, gap.on(by).dof,
                              small_gap=not (gap.where["significant"] and gap.significant),
                              baseline_energy=gap.on(by).energy,
                              not_rivals=twins)
    if not gap.significant:
        return no_gap_verdict(gap.where, gap.energy, gap.floor, rules)
    return unexplained_verdict(ranked, by)


def annotated(verdict: dict, config: str, base: Baseline) -> dict:
    """The verdict with what it cannot tell apart (:mod:`model.gap.pipeline.structural`):
    under a ``none``, the effects the baseline's own parameters reproduce exactly
    (``cannot_exclude``); for each effect named, an exactly equivalent entry
    (``equivalent``)."""
    if verdict["effect"] == "none":
        verdict["cannot_exclude"] = cannot_exclude(config, base.free)
    verdict["equivalent"] = [row for e in verdict["effects"]
                             for row in equivalent_rows(config, Key(e["effect"], e["location"]))]
    return verdict


def decided_label(by: Basis, tie: dict | None = None) -> str:
    """The verdict's ``decided_by``: which validation basis decided, and why."""
    if tie is not None and tie.get("rule") == "parsimony":
        lead = tie["free_run_leader"]
        other = tie["over"] if lead == tie["winner"] else tie["winner"]
        return (f"parsimony: free-run simulation prefers {lead} by {tie['free_run']:.1f} "
                f"and short simulations from measured states prefer {other} by "
                f"{-tie['short']:.1f}, both under {tie['threshold']:g}, and {tie['winner']} "
                f"has fewer parameters ({tie['params'][0]} against {tie['params'][1]})")
    if by == FREE_RUN:
        return "free-run simulation of the validation trials"
    why = ("no candidate passed on free-run simulation" if tie is None else
           f"free-run simulation could not rank {tie['winner']} and {tie['over']} apart "
           f"(log-odds {tie['free_run']:.1f} for {tie['over']}, under "
           f"{tie['threshold']:g}) and these prefer {tie['winner']} by {-tie['short']:.1f}")
    return (f"short simulations ({SEGMENT_S:g} s) from measured states over the validation "
            f"trials: {why}")


def effect_of(params: ParamSet, key: Key):
    """The effect of ``params`` at ``key``."""
    return next(e for e in params.effects if Key.of(e) == key)


def effect_verdict(chosen: list[Key], best: Scored, ranked: list[tuple[Key, Scored]],
                   by: Basis = FREE_RUN, dof: dict | None = None,
                   small_gap: bool = False, baseline_energy: dict | None = None,
                   not_rivals=()) -> dict:
    """The verdict naming the chosen effects. Its confidence is the deciding closure
    (``by``) times how surely the data prefer it to the best model without it: 2 p - 1,
    p = 1 / (1 + exp(-L)) with L the :func:`~model.gap.pipeline.scores.log_odds` of the two
    on the deciding basis (1 with no rival; 0 when the data cannot tell them apart), each
    channel weighed by ``dof``, its residual's effective degrees of freedom (from the noise
    floor's spectrum, not one a sample: :mod:`model.gap.pipeline.where`).
    ``small_gap``: the gap is too small for its closure to mean much (only the matched test
    found it); the model reaching the noise counts as closing it. ``not_rivals``: entries
    exactly equivalent to the chosen ones (:mod:`model.gap.pipeline.structural`): the same
    model, not a rival."""
    closed = 1.0 if small_gap else best.on(by).closure
    rival = next(((k, v) for k, v in ranked if k not in chosen and k not in not_rivals), None)
    # odds over the best model without the chosen effects, and over the baseline (no
    # effect at all: an effect the baseline's own parameters nearly absorb has low odds)
    energy = best.on(by).energy
    odds = [log_odds(energy, rival[1].on(by).energy, dof or {})] if rival else []
    if baseline_energy is not None:
        odds.append(log_odds(energy, baseline_energy, dof or {}))
    preferred = math.tanh(0.5 * max(0.0, min(odds))) if odds else 1.0
    confidence = max(0.0, min(1.0, closed)) * preferred
    return {"effect": chosen[0].effect, "location": chosen[0].location,
            "effects": [{"effect": k.effect, "location": k.location,
                         "params": dict(effect_of(best.params, k).params)} for k in chosen],
            "confidence": round(float(confidence), 3),
            "rival": None if rival is None else _first_label(ranked, rival[1])}


def _first_label(ranked: list[tuple[Key, Scored]], scored: Scored) -> str:
    """The label of the first ranked entry whose model is ``scored``."""
    return next(k.label for k, v in ranked if v is scored)


def no_gap_verdict(where, e0, f, rules: GapRules) -> dict:
    """The verdict ``none``: the baseline is within the noise; or the validation trials
    miss where the training trials fit within theirs (``note`` says so; the confidence is
    then the training trials' margin)."""
    if where["significant"] and not where.get("gap_in_training", True):
        rows = {"channels": [{**r, "role": "validation"} for r in where["channels"]
                             if r["role"] == "train"]}
        return {"effect": "none", "location": None, "effects": [],
                "confidence": none_confidence(rows, 0.0, 0.0, rules),
                "note": "the validation trials miss but the training trials fit within "
                        "their noise: the training data do not determine the baseline well "
                        "enough to predict the validation trials (excite more, or "
                        "validate on a trial like the training ones); no effect is implied "
                        "(no candidate whose signature the training trials show passed the "
                        "held-out test)"}
    return {"effect": "none", "location": None, "effects": [],
            "confidence": none_confidence(where, e0, f, rules)}


def none_confidence(where, e0, f, rules: GapRules) -> float:
    """How clearly the gap is within noise, channel by channel: for each validation
    channel the larger of two margins, either of which makes it so (below its Where
    threshold: 1 at the floor, 0 at the threshold, which counts the residual's effective
    dof; below ``gap_ratio`` floors), and the smallest of those over the channels. (``e0``, ``f``:
    kept for the callers; the test is
    per channel.)"""
    rows = [r for r in where["channels"] if r["role"] == "validation"
            and r["ratio_to_floor"] is not None]
    margins = []
    for r in rows:
        thr = r.get("threshold") or 0.0
        m_where = (thr - r["ratio_to_floor"]) / (thr - 1.0) if thr > 1.0 else 0.0
        m_gap = 1.0 - (r["ratio_to_floor"] - 1.0) / (rules.gap_ratio - 1.0)
        margins.append(max(m_where, m_gap))
    return round(float(min(1.0, max(0.0, min(margins, default=0.0)))), 3)


def unexplained_verdict(ranked: list[tuple[Key, Scored]], by: Basis = FREE_RUN) -> dict:
    """The verdict ``unexplained``: a significant gap no effect closes; the confidence is
    what the best candidate leaves open."""
    top = ranked[0][1].on(by).closure if ranked else 0.0
    return {"effect": "unexplained", "location": None, "effects": [],
            "confidence": round(float(1.0 - max(0.0, min(1.0, top))), 3)}
