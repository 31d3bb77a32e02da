"""The numbers a model is judged by: energies against the floor, closures, gains, log-odds.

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
channel (:func:`score_against`, one :class:`~model.gap.pipeline.stages.Score` per basis).
:func:`evidence` says which channels carry the gap; :func:`channel_closures` how much of
each channel's own gap a model closes; :func:`log_odds` how surely the data prefer one
model to another.
"""

from __future__ import annotations

import math

from .key import Key
from .stages import FREE_RUN, Basis, Score, Scored

__all__ = ["energies", "fits", "weighted", "closure", "score_against", "channel_closures",
           "evidence", "log_odds", "share_of_the_rest", "ranked"]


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


def closure(e0, e1, f) -> float:
    """Share (e0 - e1) / (e0 - f) of the gap above the floor ``f`` closed; 0 without a gap."""
    gap = e0 - f
    return float((e0 - e1) / gap) if gap > 0 else 0.0


def score_against(energy: dict, baseline: dict) -> Score:
    """A model's :class:`~model.gap.pipeline.stages.Score` on one basis from its energies
    and the baseline's on the same basis (channel -> (residual, floor, signal))."""
    e0, f0 = weighted(baseline)
    e1 = weighted(energy)[0]
    return Score(energy, closure(e0, e1, f0), (e0 - e1) / f0 if f0 > 0 else 0.0)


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


def share_of_the_rest(closure_one, closure_both) -> float:
    """The share of the gap left by the first effect that the second one closes."""
    return float((closure_both - closure_one) / max(1.0 - closure_one, 1e-9))


def ranked(evaluated: dict[Key, Scored], by: Basis = FREE_RUN) -> list[tuple[Key, Scored]]:
    """The re-identified candidates by their closure on basis ``by``, best first."""
    return sorted(evaluated.items(), key=lambda kv: -kv[1].on(by).closure)
