"""Sim-to-real gap diagnosis: where the model misses, which effect causes it, how far it shrinks.

:func:`diagnose` takes training trials (to fit anything), validation trials (never fitted,
only scored) and optionally a baseline parameter set (otherwise it identifies one on the
training trials with :func:`model.identify.identify`), and returns a JSON-ready report:

- ``where``: the baseline residual split by channel, frequency band, motion regime and time
  window, against the noise floor (:mod:`model.gap_where`);
- ``candidates``: every catalogue effect at every location of the configuration, screened
  against the training residual (:mod:`model.gap_screen`), the leaders re-identified on the
  training trials and scored on the validation trials;
- ``verdict``: the effect (or effects) the data demand, ``none`` when the baseline is within
  the noise, or ``unexplained`` when a significant gap remains that no effect closes;
- ``shrink``: validation fit per channel before, after and at the noise-limited ceiling,
  and the share of the gap closed.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Sequence


from ..core.configs import MEASURED, check_config
from ..core.errors import ConfigError
from ..data.evaluate import simulate_trial
from ..runtime.executor import LocalExecutor
from .screen import JOINT_PARAMS, candidate_list, refit, screen
from .where import describe, noise_floor, where_splits
from ..identification.fit import identify
from ..core.params import ParamSet
from ..identification.residuals import ResidualProblem, default_weights, filtered_inputs
from ..runtime.cancel import check_cancel
from ..data.trials import Trial

__all__ = ["diagnose", "GapResult", "DECISION"]

#: decision thresholds (documented in the report under "decision")
DECISION = {
    # a screened candidate goes on to re-identification when its dBIC is above this
    "screen_dbic": 10.0,
    # how many screened candidates are re-identified, and only those whose screen explains
    # at least this share of what the leader explains
    "refit_top": 3,
    "refit_share": 0.25,
    # iteration caps of the baseline identification (segmented, full) and of a refit
    "baseline_iterations": 12,
    "baseline_refine": 4,
    # the baseline's segmented stages use every k-th 10 s segment (its full-length stage
    # then uses all the data)
    "baseline_stride": 3,
    # and a segmented stage rerun after a held mass was moved (same model, products kept)
    "baseline_moved": 5,
    "refit_iterations": 8,
    # full-length iterations of the leader's refinement (all baseline parameters free)
    "refine_iterations": 4,
    # iterations of the full-length refinement of a baseline no effect explains
    "polish_iterations": 8,
    # full-length iterations of the two-effect refit (it starts from the refined leader)
    "second_iterations": 3,
    # a second effect is looked for when the first closes less than this share
    "second_below": 0.9,
    # the validation gap counts as significant when the Where analysis finds a channel
    # significant and the residual energy exceeds the floor by this factor (the floor
    # itself is an estimate, good to 10-20 %)
    "gap_ratio": 1.25,
    # an effect is accepted when it closes at least this share of the validation gap and
    # lowers the validation residual energy by at least this share of the floor's energy
    "accept_closure": 0.5,
    "accept_gain": 0.1,
    # a second effect is accepted when it closes at least this share of the gap the first
    # leaves (a share, not an absolute closure: after a first effect that closes 85 %, no
    # second could add an absolute 0.15)
    "second_closure": 0.5,
}


def _energies(trials, sims, floors, channels):
    """Per channel: residual energy, floor energy and signal energy over the trials."""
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


def _fits(energies):
    """Fit % per channel from residual energy, and the noise-limited ceiling."""
    fit, ceil = {}, {}
    for ch, (e, f, s) in energies.items():
        fit[ch] = 100.0 * (1.0 - math.sqrt(e / s)) if s > 0 else 0.0
        ceil[ch] = 100.0 * (1.0 - math.sqrt(f / s)) if s > 0 else 0.0
    return fit, ceil


def _normalised(energies) -> tuple[float, float]:
    """Residual and floor energy summed over channels, each relative to its signal."""
    e = sum(v[0] / v[2] for v in energies.values() if v[2] > 0)
    f = sum(v[1] / v[2] for v in energies.values() if v[2] > 0)
    return e, f


def _closure(e0, e1, f) -> float:
    gap = e0 - f
    return float((e0 - e1) / gap) if gap > 0 else 0.0


def _none_confidence(where, e0, f) -> float:
    """How clearly the gap is within noise: the larger of two margins, either of which
    makes it so: every validation channel below its threshold (1 at the floor, 0 at the
    threshold), and the validation energy below ``gap_ratio`` times the floor's."""
    rows = [r for r in where["channels"] if r["role"] == "validation"
            and r["ratio_to_floor"] is not None and (r.get("threshold") or 0.0) > 1.0]
    m_where = min(((r["threshold"] - r["ratio_to_floor"]) / (r["threshold"] - 1.0)
                   for r in rows), default=0.0)
    m_gap = 1.0 - (e0 / f - 1.0) / (DECISION["gap_ratio"] - 1.0) if f > 0 else 0.0
    return round(float(min(1.0, max(0.0, m_where, m_gap))), 3)


def _share_of_the_rest(closure_one, closure_both) -> float:
    """The share of the gap left by the first effect that the second one closes."""
    return float((closure_both - closure_one) / max(1.0 - closure_one, 1e-9))


def _second_accepted(one, both) -> bool:
    """A second effect stays when it closes ``second_closure`` of the gap the first leaves
    and lowers the validation energy by ``accept_gain`` floors more than the first alone."""
    return (_share_of_the_rest(one["closure"], both["closure"]) >= DECISION["second_closure"]
            and both["gain"] - one["gain"] >= DECISION["accept_gain"])


def _refit_task(job, shared, cancel):
    """One candidate re-identification (a task of :mod:`model.executor`)."""
    effect_list, label, start, segmented, full_iterations = job
    return refit(shared["config"], start or shared["baseline"], effect_list,
                 shared["base_free"], shared["train"], shared["weights"], cancel=cancel,
                 label=label, stride=2, all_free=full_iterations > 0,
                 iterations=DECISION["refit_iterations"] if segmented else 0,
                 full_iterations=full_iterations)


def diagnose(config: str, train: Sequence[Trial], validation: Sequence[Trial], *,
             baseline: ParamSet | None = None, effects: list[str] | None = None,
             seed: int = 0, progress: Callable[[float, str], None] | None = None,
             cancel: Callable[[], bool] | None = None, executor=None) -> dict:
    """Diagnose the gap of ``config``'s model on these trials (see the module docstring).

    The candidates' re-identifications run as tasks on ``executor`` (:mod:`model.executor`;
    default local, in this process)."""
    t_start = time.perf_counter()
    check_config(config)
    if not train:
        raise ConfigError("gap diagnosis needs at least one training trial")
    if not validation:
        raise ConfigError("gap diagnosis needs at least one validation trial; the "
                          "validation trials are never fitted, only scored")
    pairs = candidate_list(config, effects)
    timings = {}
    trail = []  # the decision steps taken after the screen, with their numbers
    ex = executor or LocalExecutor()

    def report(frac, msg):
        if progress is not None:
            progress(min(max(frac, 0.0), 0.99), msg)

    # 1. the baseline
    t0 = time.perf_counter()
    if baseline is None:
        # a baseline that lacks an effect converges slowly and no better for it: cap its
        # iterations (a baseline without a gap converges well within them)
        res = identify(config, list(train), max_iterations=DECISION["baseline_iterations"],
                       refine_iterations=DECISION["baseline_refine"],
                       segment_stride=DECISION["baseline_stride"],
                       moved_iterations=DECISION["baseline_moved"], final_jacobian=False,
                       progress=lambda f, m: report(0.4 * f, "baseline: " + m), cancel=cancel)
        baseline = res.params
        base_free = list(res.free)
        base_info = {"source": "identified on the training trials", "method": res.method,
                     "warnings": res.warnings}
    else:
        if baseline.config != config:
            raise ConfigError(f"baseline parameters are for {baseline.config!r}, not {config!r}")
        base_free = [n for loc in JOINT_PARAMS.values() for n in loc if n in baseline.names]
        base_free = list(dict.fromkeys(base_free))
        base_info = {"source": "given", "method": None, "warnings": []}
    timings["baseline_s"] = time.perf_counter() - t0
    check_cancel(cancel)

    # 2. where: residuals of the baseline against the noise floor
    t0 = time.perf_counter()
    report(0.42, "residuals and noise floor")
    named = {f"train_{i + 1}": t for i, t in enumerate(train)}
    named.update({f"validation_{i + 1}": t for i, t in enumerate(validation)})
    role_of = {k: ("train" if k.startswith("train") else "validation") for k in named}
    vnames = [k for k in named if role_of[k] == "validation"]
    vtrials = {k: named[k] for k in vnames}
    channels = [c for c in MEASURED[config] if any(t.has(c) for t in validation)]

    def where_stage(params):
        """The baseline's residuals against the floor: splits, validation energies."""
        sims_ = {k: simulate_trial(t, config, params) for k, t in named.items()}
        floors_ = {k: noise_floor(t, sims_[k], config, params, seed=seed + i)
                   for i, (k, t) in enumerate(named.items())}
        where_ = where_splits(config, named, sims_, floors_, role_of=role_of, params=params)
        where_["summary"] = describe(where_)
        e = _energies(vtrials, {k: sims_[k] for k in vnames},
                      {k: floors_[k] for k in vnames}, channels)
        before, ceiling = _fits(e)
        e0, f = _normalised(e)
        significant = bool(where_["significant"]) and e0 > DECISION["gap_ratio"] * f
        return sims_, floors_, where_, before, ceiling, e0, f, significant

    (sims, floors, where, fit_before, fit_ceiling, E0, F,
     gap_significant) = where_stage(baseline)
    timings["where_s"] = time.perf_counter() - t0

    # 3. which: screen every candidate, re-identify the leaders, score on validation
    t0 = time.perf_counter()
    report(0.5, "screening the effect catalogue")
    ftrain = [filtered_inputs(t, 20.0) for t in train]
    w = default_weights(ftrain, [c for c in MEASURED[config] if any(t.has(c) for t in ftrain)])
    # every other segment, as the baseline's segmented stages: plenty for a signature's
    # size and its spread, half the simulations
    problem = ResidualProblem(config, baseline, base_free, ftrain, w, 10.0, 20, 0.0, None,
                              cancel, "screen", stride=2)
    screened = screen(problem, baseline, pairs)
    timings["screen_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    leaders = [c for c in screened if c.sign_ok and c.dbic > DECISION["screen_dbic"]]
    leaders = sorted(leaders, key=lambda c: -c.explained)[:DECISION["refit_top"]]
    leaders = [c for c in leaders if c.explained >= DECISION["refit_share"] * leaders[0].explained]
    evaluated = {}

    shared = {"config": config, "baseline": baseline, "base_free": base_free,
              "train": ftrain, "weights": w}

    def evaluate_many(jobs, message):
        """Re-identify each (effects, label, start, segmented, full-length iterations, all
        baseline parameters free when > 0) on the training trials
        (tasks on the executor), then score each on the validation trials."""
        report(0.55, message)
        fitted = ex.map(_refit_task, jobs, shared=shared, label="gap refits", cancel=cancel,
                        progress=lambda f, m: report(0.55 + 0.3 * f, f"{message}: {m}"))
        out = []
        for p, info in fitted:
            vs = {k: simulate_trial(vtrials[k], config, p) for k in vnames}
            e = _energies(vtrials, vs, {k: floors[k] for k in vnames}, channels)
            fit, _ = _fits(e)
            e1 = _normalised(e)[0]
            out.append({"params": p, "info": info, "fit": fit, "closure": _closure(E0, e1, F),
                        "gain": (E0 - e1) / F if F > 0 else 0.0, "sims": vs})
        return out

    def evaluate(effect_list, label, start=None, segmented=True, full=0):
        return evaluate_many([(effect_list, label, start, segmented, full)], label)[0]

    # the leaders are ranked on a segmented re-identification (independent tasks); the
    # chosen one is then refined on full-length simulations, as identification does
    if leaders:
        results = evaluate_many([([c.as_effect()], f"refit {c.effect}", None, True, 0)
                                 for c in leaders],
                                "re-identifying " + ", ".join(f"{c.effect} at {c.location}"
                                                              for c in leaders))
        evaluated = {c.key: r for c, r in zip(leaders, results)}
    timings["refit_s"] = time.perf_counter() - t0

    # 4. verdict
    ranked = sorted(evaluated.items(), key=lambda kv: -kv[1]["closure"])
    t0 = time.perf_counter()
    if ranked and ranked[0][1]["gain"] >= DECISION["accept_gain"]:
        # the leader is refined on full-length simulations before it is judged
        key, lead = ranked[0]
        report(0.85, f"refining {key[0]} at {key[1]} on full-length simulations")
        first = [e for e in lead["params"].effects if (e.name, e.location) == key]
        polished = evaluate(first, "refine", start=lead["params"], segmented=False,
                            full=DECISION["refine_iterations"])
        trail.append({"step": "refine the leader on full-length simulations",
                      "candidate": f"{key[0]}@{key[1]}",
                      "closure_before": round(float(lead["closure"]), 4),
                      "closure_after": round(float(polished["closure"]), 4)})
        if polished["closure"] >= lead["closure"]:
            evaluated[key] = polished
            ranked = sorted(evaluated.items(), key=lambda kv: -kv[1]["closure"])
        timings["refine_s"] = time.perf_counter() - t0
    # greedy forward selection: the best single effect, then a second one screened with the
    # first in the model; the set is accepted if together they close enough of the gap
    chosen, best = [], None
    if ranked and ranked[0][1]["gain"] >= DECISION["accept_gain"]:
        key, best = ranked[0]
        chosen = [key]
        # a second effect: screen again with the first in the model
        E1 = best["closure"]
        if E1 < DECISION["second_below"] and gap_significant:
            report(0.9, "looking for a second effect")
            t0 = time.perf_counter()
            p1 = best["params"]
            prob2 = ResidualProblem(config, p1, base_free, ftrain, w, 10.0, 20, 0.0, None,
                                    cancel, "screen 2", stride=2)
            second = [c for c in screen(prob2, p1, pairs) if c.sign_ok and
                      c.dbic > DECISION["screen_dbic"] and c.key != key]
            if second:
                c2 = max(second, key=lambda c: c.explained)
                first = [e for e in p1.effects if (e.name, e.location) == key]
                # from the refined first effect and the screen's estimate of the second:
                # straight to full length, every baseline parameter free
                both = evaluate(first + [c2.as_effect()], "refit two effects", start=p1,
                                segmented=False, full=DECISION["second_iterations"])
                trail.append({"step": "second effect", "candidate": f"{c2.effect}@{c2.location}",
                              "closure_one": round(float(E1), 4),
                              "closure_both": round(float(both["closure"]), 4),
                              "share_of_the_rest": round(_share_of_the_rest(
                                  E1, both["closure"]), 4)})
                if _second_accepted(best, both):
                    chosen.append(c2.key)
                    best = both
            timings["second_s"] = time.perf_counter() - t0
        if best["closure"] < DECISION["accept_closure"]:
            chosen, best = [], None
    if (not chosen and gap_significant and base_free and base_info["method"] is not None
            and DECISION["polish_iterations"] > 0):
        # "unexplained" is only said of a gap a converged baseline leaves: the baseline's
        # iterations were capped (step 1), so refine it on full-length simulations first
        t0 = time.perf_counter()
        report(0.93, "refining the baseline before calling the gap unexplained")
        res = identify(config, list(train), init=baseline, method="full",
                       max_iterations=DECISION["polish_iterations"], final_jacobian=False,
                       cancel=cancel)
        (sims, floors, where, fit_before, fit_ceiling, E0, F,
         gap_significant) = where_stage(res.params)
        baseline = res.params
        base_info = {**base_info, "method": base_info["method"] + " + refined on "
                     "full-length simulations (no catalogue effect closed the gap)",
                     "warnings": res.warnings}
        timings["baseline_refine_s"] = time.perf_counter() - t0
    if chosen:
        second_best = next((v["closure"] for k, v in ranked if k not in chosen), 0.0)
        confidence = max(0.0, min(1.0, best["closure"])) * max(
            0.0, 1.0 - max(0.0, second_best) / max(best["closure"], 1e-9)) ** 0.5
        verdict = {"effect": chosen[0][0], "location": chosen[0][1],
                   "effects": [{"effect": k[0], "location": k[1], "params": dict(next(
                       e for e in best["params"].effects if (e.name, e.location) == k).params)}
                       for k in chosen],
                   "confidence": round(float(confidence), 3)}
    elif not gap_significant:
        verdict = {"effect": "none", "location": None, "effects": [],
                   "confidence": _none_confidence(where, E0, F)}
    else:
        top = ranked[0][1]["closure"] if ranked else 0.0
        verdict = {"effect": "unexplained", "location": None, "effects": [],
                   "confidence": round(float(1.0 - max(0.0, min(1.0, top))), 3)}

    fit_after = best["fit"] if best else dict(fit_before)
    num = sum(fit_after[c] - fit_before[c] for c in channels)
    den = sum(fit_ceiling[c] - fit_before[c] for c in channels)
    shrink = {
        "fit_before": fit_before, "fit_after": fit_after, "fit_ceiling": fit_ceiling,
        "closure_pct": float(100.0 * num / den) if den > 0 else 0.0,
        "closure_per_channel_pct": {c: float(100.0 * (fit_after[c] - fit_before[c]) /
                                             (fit_ceiling[c] - fit_before[c]))
                                    if fit_ceiling[c] > fit_before[c] else 0.0 for c in channels},
        "gap_significant": bool(gap_significant),
        "residual_to_floor": float(E0 / F) if F > 0 else None,
    }

    candidates = []
    for c in sorted(screened, key=lambda c: (c.key not in evaluated,
                                             -evaluated.get(c.key, {}).get("closure", 0.0),
                                             -c.dbic)):
        d = c.to_dict()
        ev = evaluated.get(c.key)
        if ev is not None:
            eff = next(e for e in ev["params"].effects if (e.name, e.location) == c.key)
            d["params"] = dict(eff.params)
            d["validation_fit"] = ev["fit"]
            d["score"] = ev["closure"]
            d["refit"] = {k: v for k, v in ev["info"].items()}
        else:
            d["validation_fit"] = None
            d["score"] = None
            if not c.sign_ok:  # the screen found no physical size: no estimate to show
                d["params"] = {}
        candidates.append(d)

    timings["total_s"] = time.perf_counter() - t_start
    report(1.0, "done")
    doc = {
        "config": config,
        "baseline": {**base_info, "params": baseline.to_dict()},
        "augmented": best["params"].to_dict() if best else None,
        "where": where,
        "candidates": candidates,
        "verdict": verdict,
        "shrink": shrink,
        "decision": dict(DECISION),
        "trail": trail,
        "timings": {k: round(v, 2) for k, v in timings.items()},
    }
    return GapResult(doc, named, sims, best["sims"] if best else {}, floors)


@dataclass
class GapResult:
    """The report (``document``, JSON-ready) and the trajectories behind its plots."""

    document: dict
    trials: dict  # name -> Trial (train_1.., validation_1..)
    baseline_sims: dict  # name -> SimulationResult of the baseline
    augmented_sims: dict  # validation name -> SimulationResult of the chosen model
    floors: dict  # name -> channel -> noise floor
