"""Scores and judgement of the gap diagnosis: energies against the floor, closures, the verdict.

A model is scored on the validation trials by its residual energy per channel against the
noise floor's energy there (:func:`energies`), the fit % that gives (:func:`fits`), and the
share of the gap it closes (:func:`closure`): with E0 the baseline's residual energy, E1 the
model's and F the floor's (each summed over channels relative to the channel's signal
energy, :func:`normalised`), closure = (E0 - E1) / (E0 - F) and gain = (E0 - E1) / F.
The rest of the module turns those numbers into the report's ``verdict``, ``shrink`` and
``candidates`` entries.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..core.params import ParamSet
from .refit import RefitResult
from .rules import GapRules

__all__ = ["Scored", "energies", "fits", "normalised", "closure", "none_confidence",
           "share_of_the_rest", "second_accepted", "effect_verdict", "no_gap_verdict",
           "unexplained_verdict", "shrink_entry", "candidate_rows"]

Key = tuple[str, str]  # (effect, location)


@dataclass(frozen=True)
class Scored:
    """A re-identified model scored on the validation trials."""

    params: ParamSet
    refit: RefitResult  # the re-identification that gave ``params``
    fit: dict  # channel -> validation fit %
    closure: float  # share of the validation gap closed (1: down to the floor)
    gain: float  # drop of the validation residual energy, in floor energies
    sims: dict  # validation name -> SimulationResult


def energies(trials, sims, floors, channels) -> dict:
    """Per channel: (residual energy, floor energy, signal energy) summed over the trials."""
    out = {}
    for ch in channels:
        e = f = s = 0.0
        for name, tr in trials.items():
            if not tr.has(ch):
                continue
            y = tr.get(ch)
            r = y - sims[name].channel(ch)
            e += float(r @ r)
            f += floors[name][ch]["variance"] * y.size
            s += float(((y - y.mean()) ** 2).sum())
        out[ch] = (e, f, s)
    return out


def fits(energy) -> tuple[dict, dict]:
    """Fit % per channel from residual energy, and the noise-limited ceiling."""
    fit, ceil = {}, {}
    for ch, (e, f, s) in energy.items():
        fit[ch] = 100.0 * (1.0 - math.sqrt(e / s)) if s > 0 else 0.0
        ceil[ch] = 100.0 * (1.0 - math.sqrt(f / s)) if s > 0 else 0.0
    return fit, ceil


def normalised(energy) -> tuple[float, float]:
    """Residual and floor energy summed over channels, each relative to its signal."""
    e = sum(v[0] / v[2] for v in energy.values() if v[2] > 0)
    f = sum(v[1] / v[2] for v in energy.values() if v[2] > 0)
    return e, f


def closure(e0, e1, f) -> float:
    """Share (e0 - e1) / (e0 - f) of the gap above the floor ``f`` closed; 0 without a gap."""
    gap = e0 - f
    return float((e0 - e1) / gap) if gap > 0 else 0.0


def none_confidence(where, e0, f, rules: GapRules) -> float:
    """How clearly the gap is within noise: the larger of two margins, either of which
    makes it so: every validation channel below its threshold (1 at the floor, 0 at the
    threshold), and the validation energy below ``gap_ratio`` times the floor's."""
    rows = [r for r in where["channels"] if r["role"] == "validation"
            and r["ratio_to_floor"] is not None and (r.get("threshold") or 0.0) > 1.0]
    m_where = min(((r["threshold"] - r["ratio_to_floor"]) / (r["threshold"] - 1.0)
                   for r in rows), default=0.0)
    m_gap = 1.0 - (e0 / f - 1.0) / (rules.gap_ratio - 1.0) if f > 0 else 0.0
    return round(float(min(1.0, max(0.0, m_where, m_gap))), 3)


def share_of_the_rest(closure_one, closure_both) -> float:
    """The share of the gap left by the first effect that the second one closes."""
    return float((closure_both - closure_one) / max(1.0 - closure_one, 1e-9))


def second_accepted(one, both, rules: GapRules) -> bool:
    """A second effect stays when it closes ``second_closure`` of the gap the first leaves
    and lowers the validation energy by ``accept_gain`` floors more than the first alone
    (``one``, ``both``: anything with ``closure`` and ``gain``, such as :class:`Scored`)."""
    return (share_of_the_rest(one.closure, both.closure) >= rules.second_closure
            and both.gain - one.gain >= rules.accept_gain)


def _effect_of(params: ParamSet, key: Key):
    return next(e for e in params.effects if (e.name, e.location) == key)


def effect_verdict(chosen: list[Key], best: Scored, ranked: list[tuple[Key, Scored]]) -> dict:
    """The verdict naming the chosen effects; its confidence is the closure, discounted by
    how close the best model without them comes."""
    second_best = next((v.closure for k, v in ranked if k not in chosen), 0.0)
    confidence = max(0.0, min(1.0, best.closure)) * max(
        0.0, 1.0 - max(0.0, second_best) / max(best.closure, 1e-9)) ** 0.5
    return {"effect": chosen[0][0], "location": chosen[0][1],
            "effects": [{"effect": k[0], "location": k[1],
                         "params": dict(_effect_of(best.params, k).params)} for k in chosen],
            "confidence": round(float(confidence), 3)}


def no_gap_verdict(where, e0, f, rules: GapRules) -> dict:
    """The verdict ``none``: the baseline is within the noise."""
    return {"effect": "none", "location": None, "effects": [],
            "confidence": none_confidence(where, e0, f, rules)}


def unexplained_verdict(ranked: list[tuple[Key, Scored]]) -> dict:
    """The verdict ``unexplained``: a significant gap no effect closes; the confidence is
    what the best candidate leaves open."""
    top = ranked[0][1].closure if ranked else 0.0
    return {"effect": "unexplained", "location": None, "effects": [],
            "confidence": round(float(1.0 - max(0.0, min(1.0, top))), 3)}


def shrink_entry(fit_before, fit_after, fit_ceiling, channels, significant, e0, f) -> dict:
    """The report's ``shrink``: validation fit % before, after and at the ceiling, and the
    share of the gap (in fit %) closed, in all and per channel."""
    num = sum(fit_after[c] - fit_before[c] for c in channels)
    den = sum(fit_ceiling[c] - fit_before[c] for c in channels)
    return {
        "fit_before": fit_before, "fit_after": fit_after, "fit_ceiling": fit_ceiling,
        "closure_pct": float(100.0 * num / den) if den > 0 else 0.0,
        "closure_per_channel_pct": {c: float(100.0 * (fit_after[c] - fit_before[c]) /
                                             (fit_ceiling[c] - fit_before[c]))
                                    if fit_ceiling[c] > fit_before[c] else 0.0 for c in channels},
        "gap_significant": bool(significant),
        "residual_to_floor": float(e0 / f) if f > 0 else None,
    }


def candidate_rows(screened, evaluated: dict[Key, Scored]) -> list[dict]:
    """The report's ``candidates``: the re-identified ones first (by closure), then the
    rest by screen dBIC; each with its screen numbers and, if re-identified, its
    estimate, validation fit, closure (``score``) and refit record."""
    rows = []
    for c in sorted(screened, key=lambda c: (c.key not in evaluated,
                                             -(evaluated[c.key].closure
                                               if c.key in evaluated else 0.0),
                                             -c.dbic)):
        d = c.to_dict()
        ev = evaluated.get(c.key)
        if ev is not None:
            d["params"] = dict(_effect_of(ev.params, c.key).params)
            d["validation_fit"] = ev.fit
            d["score"] = ev.closure
            d["refit"] = ev.refit.to_dict()
        else:
            d["validation_fit"] = None
            d["score"] = None
            if not c.sign_ok:  # the screen found no physical size: no estimate to show
                d["params"] = {}
        rows.append(d)
    return rows
