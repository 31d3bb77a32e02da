"""Scores and judgement of the gap diagnosis: energies against the floor, closures, the verdict.

A model is scored on the validation trials by its residual energy per channel against the
noise floor's energy there (:func:`energies`), the fit % that gives (:func:`fits`), and the
share of the gap it closes (:func:`closure`). Every decision weighs each channel by its own
noise (:func:`weighted`): E = sum over channels of e_c / f_c, the residual energy of each
channel in units of that channel's floor energy. That is the Gaussian log-likelihood of the
residual up to constants, so a channel whose residual is noise adds about 1 whatever its
noise level and cannot hide a gap in another channel (a sum relative to each channel's
signal energy lets noise-dominated velocity channels swamp an angle channel 7 times above
its floor). With E0 the baseline's, E1 a model's and F the floor's (the number of
channels), closure = (E0 - E1) / (E0 - F) and gain = (E0 - E1) / F, the drop in floors per
channel. :func:`evidence` says which channels carry the gap; :func:`channel_closures` how
much of each channel's own gap a model closes. The rest of the module turns those numbers
into the report's ``verdict``, ``shrink`` and ``candidates`` entries.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ...core.params import ParamSet
from .refit import RefitResult
from .rules import GapRules
from .screen import ALIAS_NOTES

__all__ = ["Scored", "log_odds", "energies", "fits", "weighted", "closure", "evidence",
           "channel_closures", "none_confidence",
           "share_of_the_rest", "second_accepted", "effect_verdict", "no_gap_verdict",
           "unexplained_verdict", "shrink_entry", "candidate_rows"]

Key = tuple[str, str]  # (effect, location)


@dataclass(frozen=True)
class Scored:
    """A re-identified model scored on the validation trials."""

    params: ParamSet
    refit: RefitResult  # the re-identification that gave ``params``
    fit: dict  # channel -> validation fit %
    energy: dict  # channel -> (residual, floor, signal) energy on the validation trials
    closure: float  # share of the validation gap closed (1: down to the floor)
    gain: float  # drop of the validation residual energy, in floor energies
    sims: dict  # validation name -> SimulationResult
    #: the same three numbers on short simulations from measured states
    #: (:mod:`model.gap.pipeline.prediction`)
    short_energy: dict
    short_closure: float
    short_gain: float
    channel_closure: dict  # channel -> share of that channel's own free-run gap closed

    def score(self, by: str) -> float:
        """The closure that decides: ``free_run`` or ``short``."""
        return self.closure if by == "free_run" else self.short_closure

    def gain_by(self, by: str) -> float:
        return self.gain if by == "free_run" else self.short_gain

    def energy_by(self, by: str) -> dict:
        """The per-channel validation energies of that score."""
        return self.energy if by == "free_run" else self.short_energy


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


def weighted(energy) -> tuple[float, float]:
    """Residual and floor energy summed over channels, each in units of its floor's energy
    (the noise-weighted, likelihood-consistent sum): (sum e_c / f_c, number of channels)."""
    rows = [v for v in energy.values() if v[1] > 0]
    return float(sum(v[0] / v[1] for v in rows)), float(len(rows))


def channel_closures(e0: dict, e1: dict) -> dict:
    """Per channel, the share of that channel's own gap above its floor a model closes
    (None for a channel without a gap): (e0_c - e1_c) / (e0_c - f_c)."""
    out = {}
    for ch, (a, f, _) in e0.items():
        b = e1[ch][0]
        out[ch] = float((a - b) / (a - f)) if a > f > 0 else None
    return out


def evidence(energy) -> list[dict]:
    """The channels by their share of the noise-weighted gap, largest first: each with its
    residual-to-floor ratio and that share (0 for a channel at or under its floor)."""
    excess = {ch: max(e / f - 1.0, 0.0) for ch, (e, f, _) in energy.items() if f > 0}
    total = sum(excess.values())
    rows = [{"channel": ch, "ratio_to_floor": float(energy[ch][0] / energy[ch][1]),
             "share_of_gap": float(x / total) if total > 0 else 0.0}
            for ch, x in excess.items()]
    return sorted(rows, key=lambda r: -r["share_of_gap"])


def closure(e0, e1, f) -> float:
    """Share (e0 - e1) / (e0 - f) of the gap above the floor ``f`` closed; 0 without a gap."""
    gap = e0 - f
    return float((e0 - e1) / gap) if gap > 0 else 0.0


def none_confidence(where, e0, f, rules: GapRules) -> float:
    """How clearly the gap is within noise, channel by channel: for each validation
    channel the larger of two margins, either of which makes it so (below its Where
    threshold: 1 at the floor, 0 at the threshold; below ``gap_ratio`` floors), and the
    smallest of those over the channels. (``e0``, ``f``: kept for the callers; the test is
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


def log_odds(best: dict, rival: dict, dof: dict) -> float:
    """Log-likelihood ratio of the best model over a rival from their validation residual
    energies (channel -> (residual, floor, signal)): sum over channels of
    (nu_c / 2) (e_rival - e_best) / f_c, nu_c the effective degrees of freedom of the
    channel's energy (``dof``; those of the Where analysis's test of that channel)."""
    total = 0.0
    for ch, (e, f, _) in best.items():
        if f > 0 and ch in rival and ch in dof:
            total += 0.5 * dof[ch] * (rival[ch][0] - e) / f
    return float(total)


def effect_verdict(chosen: list[Key], best: Scored, ranked: list[tuple[Key, Scored]],
                   by: str = "free_run", dof: dict | None = None,
                   small_gap: bool = False, baseline_energy: dict | None = None,
                   not_rivals=()) -> dict:
    """The verdict naming the chosen effects. Its confidence is the deciding closure
    (``by``) times how surely the data prefer it to the best model without it: 2 p - 1,
    p = 1 / (1 + exp(-L)) with L the :func:`log_odds` of the two on the deciding score
    (1 with no rival; 0 when the data cannot tell them apart). ``small_gap``: the gap is
    too small for its closure to mean much (only the matched test found it); the model
    reaching the noise counts as closing it. ``not_rivals``: entries exactly equivalent to
    the chosen ones (:mod:`model.gap.pipeline.structural`): the same model, not a rival."""
    closed = 1.0 if small_gap else best.score(by)
    rival = next((v for k, v in ranked if k not in chosen and k not in not_rivals), None)
    # odds over the best model without the chosen effects, and over the baseline (no
    # effect at all: an effect the baseline's own parameters nearly absorb has low odds)
    odds = [log_odds(best.energy_by(by), rival.energy_by(by), dof or {})] if rival else []
    if baseline_energy is not None:
        odds.append(log_odds(best.energy_by(by), baseline_energy, dof or {}))
    preferred = math.tanh(0.5 * max(0.0, min(odds))) if odds else 1.0
    confidence = max(0.0, min(1.0, closed)) * preferred
    return {"effect": chosen[0][0], "location": chosen[0][1],
            "effects": [{"effect": k[0], "location": k[1],
                         "params": dict(_effect_of(best.params, k).params)} for k in chosen],
            "confidence": round(float(confidence), 3),
            "rival": None if rival is None else next(f"{k[0]}@{k[1]}" for k, v in ranked
                                                      if v is rival)}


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


def unexplained_verdict(ranked: list[tuple[Key, Scored]], by: str = "free_run") -> dict:
    """The verdict ``unexplained``: a significant gap no effect closes; the confidence is
    what the best candidate leaves open."""
    top = ranked[0][1].score(by) if ranked else 0.0
    return {"effect": "unexplained", "location": None, "effects": [],
            "confidence": round(float(1.0 - max(0.0, min(1.0, top))), 3)}


def shrink_entry(fit_before, fit_after, fit_ceiling, channels, significant, before,
                 after, gap_channels=None) -> dict:
    """The report's ``shrink``: validation fit % before, after and at the ceiling; the
    share of the noise-weighted gap closed, in all and per channel (``before``/``after``:
    the :func:`energies` of the baseline and of the chosen model); which channels carry
    the evidence; and the old fit-%-based share for comparison."""
    e0, f = weighted(before)
    e1 = weighted(after)[0]
    per = channel_closures(before, after)
    num = sum(fit_after[c] - fit_before[c] for c in channels)
    den = sum(fit_ceiling[c] - fit_before[c] for c in channels)
    ev = evidence(before)
    # the evidence is carried by a channel whose gap is significant (none on a 'none')
    carrier = next((r["channel"] for r in ev if r["channel"] in (gap_channels or [])), None)
    return {
        "fit_before": fit_before, "fit_after": fit_after, "fit_ceiling": fit_ceiling,
        "closure_pct": 100.0 * closure(e0, e1, f),
        "closure_per_channel_pct": {c: None if per.get(c) is None else 100.0 * per[c]
                                    for c in channels},
        "fit_closure_pct": float(100.0 * num / den) if den > 0 else 0.0,
        "gap_significant": bool(significant),
        "residual_to_floor": float(e0 / f) if f > 0 else None,
        "residual_to_floor_per_channel": {r["channel"]: r["ratio_to_floor"] for r in ev},
        "evidence": ev,
        "evidence_channel": carrier,
        "gap_channels": list(gap_channels or []),
        "weighting": "each channel's residual energy in units of its own noise floor's "
                     "energy, summed (the noise-weighted, likelihood-consistent sum)",
    }


def candidate_rows(screened, evaluated: dict[Key, Scored], by: str = "free_run") -> list[dict]:
    """The report's ``candidates``: the re-identified ones first (by the deciding closure
    ``by``), then the rest by screen dBIC; each with its screen numbers and, if
    re-identified, its estimate, validation fit, free-run closure (``score``), closure on
    short simulations (``short_score``), per-channel closures and refit record."""
    rows = []
    for c in sorted(screened, key=lambda c: (c.key not in evaluated,
                                             -(evaluated[c.key].score(by)
                                               if c.key in evaluated else 0.0),
                                             -c.dbic)):
        d = c.to_dict()
        d["identifiability"] = ALIAS_NOTES.get(c.key)
        ev = evaluated.get(c.key)
        if ev is not None:
            d["params"] = dict(_effect_of(ev.params, c.key).params)
            d["validation_fit"] = ev.fit
            d["score"] = ev.closure
            d["short_score"] = ev.short_closure
            d["closure_per_channel"] = ev.channel_closure
            d["refit"] = ev.refit.to_dict()
        else:
            d["validation_fit"] = None
            d["score"] = d["short_score"] = d["closure_per_channel"] = None
            if not c.sign_ok:  # the screen found no physical size: no estimate to show
                d["params"] = {}
        rows.append(d)
    return rows
