"""The model the gap is measured from: given or identified, its residuals, refined, restarted.

:func:`identify_baseline` takes the given baseline or identifies one on the training trials
(iterations capped: a baseline that lacks an effect converges slowly and no better for it);
a parameter that ends on a bound of its search range has that bound widened
(:func:`widen`) and the baseline identified again, so that an effect never fills what a
bound held back (a rig outside the prior);
:func:`residuals_of` is the "where" stage, a baseline's residuals against the noise floor
(:mod:`model.gap.pipeline.where`, :mod:`model.gap.pipeline.floor`,
:mod:`model.gap.pipeline.stability`) and its validation energies on both bases;
:func:`polish_baseline` refines a baseline no effect explains before "unexplained" is said;
:func:`restarted` drops a chosen effect from its model, to see whether the gap was the
capped identification's rather than the effect's.
"""

from __future__ import annotations

import numpy as np

from ...core.errors import ConfigError, SimulationDiverged
from ...core.params import ParamSet, param_specs
from ...data.evaluate import simulate_trial
from ...identification.fit import identify
from ...identification.identifiability import REFERENCE
from ...identification.options import IdentifyOptions
from .floor import noise_floor
from .key import Key
from .prediction import ShortSims
from .request import Run, timed
from .rules import CLEARLY_A_GAP, GapRules
from .scores import energies, fits, weighted
from .screen import JOINT_PARAMS
from .stability import stability_test
from .stages import Baseline, GapEnergy, Polished, Residuals, Selection
from .structural import absorbed
from .where import describe, where_splits

__all__ = ["identify_baseline", "residuals_of", "polish_baseline", "restarted", "at_bound",
           "converged",
           "widen", "AT_BOUND", "within_upper_floor"]


def identify_baseline(config, train, baseline, rules: GapRules, report, cancel,
                      initial: ParamSet | None = None) -> Baseline:
    """The given baseline, or one identified on the training trials (from ``initial``)."""
    if baseline is not None:
        if baseline.config != config:
            raise ConfigError(f"baseline parameters are for {baseline.config!r}, not {config!r}")
        free = [n for loc in JOINT_PARAMS.values() for n in loc if n in baseline.names]
        return Baseline(baseline, list(dict.fromkeys(free)),
                        {"source": "given", "method": None, "warnings": []})
    # a baseline that lacks an effect converges slowly and no better for it: cap its
    # iterations (a baseline without a gap converges well within them)
    options = IdentifyOptions(max_iterations=rules.baseline_iterations,
                              refine_iterations=rules.baseline_refine,
                              segment_stride=rules.baseline_stride,
                              moved_iterations=rules.baseline_moved, final_jacobian=False)
    res = identify(config, list(train), options, init=initial,
                   progress=lambda f, m: report(0.4 * f, "baseline: " + m), cancel=cancel)
    widened = []
    for _ in range(rules.widen_rounds):
        pinned = at_bound(res.params, res.free)
        if not pinned:
            break
        report(0.4, "baseline: " + ", ".join(pinned) + " at a bound; widened, identified again")
        wider, rows = widen(res.params, pinned)
        again = identify(config, list(train), options, init=wider, cancel=cancel)
        for r in rows:
            r["value_after"] = again.params[r["parameter"]]
        widened += rows
        res = again
    pinned = at_bound(res.params, res.free)
    info = {"source": "identified on the training trials", "method": res.method,
            "warnings": res.warnings, "bounds_widened": widened, "at_bound": pinned,
            "cost": float(res.cost), "converged": converged(res.stages)}
    if pinned:
        info["warnings"] = list(res.warnings) + [
            f"{', '.join(pinned)} still at a bound after {len(widened)} widening(s): "
            "the rig may be outside the model's physical range; effects are named on a "
            "baseline held there"]
    return Baseline(res.params, list(res.free), info)


def converged(stages) -> bool:
    """Whether every stage of an identification stopped on its tolerances (none on its
    iteration cap, none rejected)."""
    return bool(stages) and all("satisfied" in str(st.get("status", ""))
                                and not st.get("rejected") for st in stages)


#: a value within this share of its bounds' width from a bound is on it
AT_BOUND = 1e-3


def at_bound(params: ParamSet, free) -> list[str]:
    """The free parameters whose identified value sits on (within :data:`AT_BOUND` of the
    width) a bound of their search range."""
    out = []
    for n in free:
        lo, hi = params.bounds[n]
        w = hi - lo
        if np.isfinite(w) and w > 0 and min(params[n] - lo, hi - params[n]) <= AT_BOUND * w:
            out.append(n)
    return out


def widen(params: ParamSet, names) -> tuple[ParamSet, list[dict]]:
    """``params`` with the bound each of ``names`` sits on moved out by the range's width
    (a lower bound of a parameter that must stay positive halved, of one that must stay
    non-negative not below 0), and the report's rows."""
    specs = {sp.name: sp for sp in param_specs(params.config)}
    new, rows = {}, []
    for n in names:
        lo, hi = params.bounds[n]
        w, v = hi - lo, params[n]
        limit = specs[n].limit if n in specs else "any"
        if v - lo <= hi - v:
            side = "lower"
            nlo = lo / 2 if limit == "positive" else (max(0.0, lo - w) if limit == "nonneg"
                                                     else lo - w)
            if nlo == lo:
                continue
            new[n] = (nlo, hi)
        else:
            side = "upper"
            new[n] = (lo, hi + w)
        rows.append({"parameter": n, "at": side, "bounds_before": [lo, hi],
                     "bounds_after": list(new[n]), "value_before": v})
    return params.replace(bounds=new), rows


def residuals_of(run: Run, params: ParamSet, upper: bool = False) -> Residuals:
    """The baseline's residuals against the floor: splits, validation energies (``upper``:
    the floor with each torque column's noise at the upper end its spectrum leaves open,
    :func:`~model.gap.pipeline.floor.noise_floor`)."""
    config, named, vtrials = run.config, run.trials.named, run.trials.validation
    sims = {k: simulate_trial(t, config, params) for k, t in named.items()}
    floors = {k: noise_floor(t, sims[k], config, params, seed=run.seed + i, upper=upper)
              for i, (k, t) in enumerate(named.items())}
    where = where_splits(config, named, sims, floors, role_of=run.trials.role_of,
                         params=params)
    where["summary"] = describe(where)
    where["stability"] = stability_test(config, named, params, role_of=run.trials.role_of,
                                        cancel=run.cancel)
    e = energies(vtrials, {k: sims[k] for k in vtrials}, {k: floors[k] for k in vtrials},
                 run.trials.channels)
    before, ceiling = fits(e)
    e0, f = weighted(e)
    # a gap the training trials do not show (they fit within their noise) is the
    # baseline's extrapolation from data that do not determine it, not a missing effect
    # (the rig is the same in every trial): it does not count
    in_training = any(r["significant"] for r in where["channels"] if r["role"] == "train")
    where["gap_in_training"] = in_training
    # per channel: a validation channel significant in Where and above gap_ratio floors
    # (a mean over channels would let the others' noise dilute it)
    gap_channels = [r["channel"] for r in where["channels"] if r["role"] == "validation"
                    and r["significant"] and (r["ratio_to_floor"] or 0.0) > run.rules.gap_ratio]
    significant = bool(gap_channels) and in_training
    short = ShortSims(config, list(vtrials.values()), params, seed=run.seed)
    return Residuals(sims, floors, where, before, ceiling,
                     free_run=GapEnergy(e, _channel_dof(where)),
                     short=GapEnergy(short.energies([params])[0], dict(short.dof)),
                     energy=e0, floor=f, short_sims=short, gap_channels=gap_channels,
                     significant=significant)


def _channel_dof(where) -> dict:
    """Channel -> effective dof of its validation residual energy as a likelihood ratio
    weighs it: the Where row's ``lr_dof`` (a batch-means count from the floor's spectrum),
    else from the threshold of the Where test of that channel (1 + 5 sqrt(2 / nu))."""
    out = {}
    for r in where["channels"]:
        if r["role"] != "validation":
            continue
        if r.get("lr_dof"):
            out[r["channel"]] = float(r["lr_dof"])
        elif (r.get("threshold") or 0.0) > 1.0:
            out[r["channel"]] = 50.0 / (r["threshold"] - 1.0) ** 2
    return out


def polish_baseline(run: Run, base: Baseline, train) -> Polished:
    """Refine the identified baseline on full-length simulations and redo "where". The
    parameters the identification held because the data could not separate them at its
    start (a belt stiffness beside r_2; not the masses, whose ridges are exact) are freed
    too: that collinearity was the start's, and a rig constant off its nominal value
    leaves a gap the others absorb only in part (a k_backlash 15 % off left 6.8 floors)."""
    run.report(0.93, "refining the baseline no chosen effect explains")
    masses = REFERENCE.get(run.config, ())
    held = [n for n in base.params.names if n not in base.free and n not in masses]
    free = [n for n in base.free if n not in masses] + held if held else None
    options = IdentifyOptions(method="full", max_iterations=run.rules.polish_iterations,
                              final_jacobian=False, free=free)
    res = identify(run.config, list(train), options, init=base.params, cancel=run.cancel)
    gap = residuals_of(run, res.params)
    info = {**base.info, "method": base.info["method"] + " + refined on full-length "
            "simulations (no effect was accepted on the identified one)", "warnings": res.warnings}
    return Polished(Baseline(res.params, base.free, info), gap)


def restarted(run: Run, base: Baseline, gap: Residuals, sel: Selection, trail: list,
              timings: dict) -> tuple[Baseline, Residuals] | None:
    """The chosen model with its effects dropped (:func:`_without`), the joint's
    re-identified parameters kept: a baseline restarted where the candidate's refit left
    it. A refit frees the joint's parameters and starts from a profile that moves them,
    so it can find a better optimum of the baseline's own parameters than the capped
    identification did; if that baseline alone fits within the noise (no significant
    gap), the gap was the identification's, not an effect's, and it replaces the
    baseline (returned with its residuals; None otherwise). The cheap look first: the
    validation free runs against the baseline's floors, a channel above
    ``CLEARLY_A_GAP`` x ``gap_ratio`` of them clearly still a gap; otherwise the Where
    test decides, with the restarted model's own floors."""
    assert sel.best is not None  # restarted only from a chosen model
    params = _without(sel.best.params, set(sel.chosen))
    vtrials = run.trials.validation
    with timed(timings, "restart_s"):
        try:
            vs = {k: simulate_trial(vtrials[k], run.config, params) for k in vtrials}
        except SimulationDiverged:
            return None
        e = energies(vtrials, vs, {k: gap.floors[k] for k in vtrials}, run.trials.channels)
        ratios = {c: v[0] / v[1] for c, v in e.items() if v[1] > 0}
        step = {"step": "the chosen model with its effect dropped (a baseline restarted "
                        "from the re-identified joint)",
                "candidate": "+".join(k.label for k in sel.chosen),
                "validation_ratio_to_floor": {c: round(r, 3) for c, r in ratios.items()}}
        if any(r > CLEARLY_A_GAP * run.rules.gap_ratio for r in ratios.values()):
            trail.append({**step, "still_a_gap": True})
            return None
        again = residuals_of(run, params)
    trail.append({**step, "still_a_gap": bool(again.significant)})
    if again.significant:
        return None
    info = {**base.info, "method": f"{base.info['method']} + restarted from the joint "
            f"re-identified with {step['candidate']}, the effect dropped (the identified "
            "baseline had not converged: without the effect it fits within the noise)"}
    return Baseline(params, base.free, info), again


def _without(params: ParamSet, keys: set[Key]) -> ParamSet:
    """``params`` with the effects ``keys`` dropped; one the configuration's own parameters
    reproduce exactly (:func:`model.gap.pipeline.structural.absorbed`, within their bounds)
    is moved into them, so that the restarted baseline has its outputs (seed-83 matrix case
    111: a swing baseline stopped 10^5 floors off, a swing-torque gain's refit reached the
    optimum along J_tot, b_1, mu_1 and the gravity torque scaled by 1 + g; dropping the
    gain alone left 10^4 floors, and the gain was named on a rig without one)."""
    for e in [e for e in params.effects if Key.of(e) in keys]:
        values = absorbed(params, e) or {}
        params = params.replace(effects=[x for x in params.effects if x is not e], **values)
    return params


def _has_upper(floors: dict) -> bool:
    return any("upper" in (fl.get("noise", {}).get("inputs", {}).get(u) or {})
               for per in floors.values() for fl in per.values()
               for u in ("tau_swing", "tau_gen"))


def within_upper_floor(run: Run, base: Baseline, gap: Residuals, chosen: bool) -> Residuals:
    """A gap no effect explains, judged once more against the floor with each torque
    column's noise at the upper end of what its spectrum leaves open (a pure power law
    where the fitted knee lies under the fit band): "unexplained" claims a force the model
    lacks, which a gap the torque transducers' unresolved low-frequency noise may make does
    not show. When it is within that floor, that floor's residuals are returned (the
    verdict is then ``none``); the report's ``where.inputs_noise`` says which end was used."""
    if chosen or not gap.significant or not _has_upper(gap.floors):
        return gap
    up = residuals_of(run, base.params, upper=True)
    within = not up.significant
    note = {"tested_upper": True, "within_upper": within,
            "end": "upper" if within else "fitted",
            "why": ("the torque columns' noise spectra leave their level below the fit band "
                    "open (a knee under the band or none); the gap is judged against the "
                    "upper end before it is called unexplained")}
    out = up if within else gap
    out.where["inputs_noise"] = note
    return out
