"""The report of a diagnosis: the JSON-ready document, its ``shrink`` and ``candidates``."""

from __future__ import annotations

from dataclasses import asdict

from .key import Key
from .request import Run
from .scores import channel_closures, closure, evidence, weighted
from .screen import ALIAS_NOTES, Candidate
from .stages import FREE_RUN, Basis, Baseline, Residuals, Scored
from .verdict import effect_of

__all__ = ["document", "shrink_entry", "candidate_rows"]


def document(run: Run, base: Baseline, gap: Residuals, best: Scored | None, candidates,
             verdict, trail, timings) -> dict:
    """The JSON-ready report (keys in the order the report pages and the API expect)."""
    fit_after = best.fit if best else dict(gap.fit_before)
    after = best.free_run.energy if best else gap.free_run.energy
    return {
        "config": run.config,
        "baseline": {**base.info, "params": base.params.to_dict()},
        "augmented": best.params.to_dict() if best else None,
        "where": gap.where,
        "candidates": candidates,
        "verdict": verdict,
        "shrink": shrink_entry(gap.fit_before, fit_after, gap.fit_ceiling,
                               run.trials.channels, gap.significant, gap.free_run.energy,
                               after, gap.gap_channels),
        "decision": asdict(run.rules),
        "trail": trail,
        "timings": {k: round(v, 2) for k, v in timings.items()},
    }


def shrink_entry(fit_before, fit_after, fit_ceiling, channels, significant, before,
                 after, gap_channels=None) -> dict:
    """The report's ``shrink``: validation fit % before, after and at the ceiling; the
    share of the noise-weighted gap closed, in all and per channel (``before``/``after``:
    the :func:`~model.gap.pipeline.scores.energies` of the baseline and of the chosen
    model); which channels carry the evidence; and the old fit-%-based share for
    comparison."""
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


def candidate_rows(screened: list[Candidate], evaluated: dict[Key, Scored],
                   by: Basis = FREE_RUN) -> list[dict]:
    """The report's ``candidates``: the re-identified ones first (by their closure on the
    deciding basis ``by``), then the rest by screen dBIC; each with its screen numbers and,
    if re-identified, its estimate, validation fit, free-run closure (``score``), closure
    on short simulations (``short_score``), per-channel closures and refit record."""
    rows = []
    for c in sorted(screened, key=lambda c: (c.key not in evaluated,
                                             -(evaluated[c.key].on(by).closure
                                               if c.key in evaluated else 0.0),
                                             -c.dbic)):
        d = c.to_dict()
        d["identifiability"] = ALIAS_NOTES.get(c.key)
        ev = evaluated.get(c.key)
        if ev is not None:
            d["params"] = dict(effect_of(ev.params, c.key).params)
            d["validation_fit"] = ev.fit
            d["score"] = ev.free_run.closure
            d["short_score"] = ev.short.closure
            d["closure_per_channel"] = ev.channel_closure
            d["refit"] = ev.refit.to_dict()
        else:
            d["validation_fit"] = None
            d["score"] = d["short_score"] = d["closure_per_channel"] = None
            if not c.sign_ok:  # the screen found no physical size: no estimate to show
                d["params"] = {}
        rows.append(d)
    return rows
