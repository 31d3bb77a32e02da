"""The candidates: the screen of the catalogue, and their re-identification and scoring.

:func:`screen_catalogue` screens every catalogue effect at every location against the
baseline's training residual (:mod:`model.gap.pipeline.screen`); :func:`reidentify_leaders`
re-identifies its leaders (:func:`leaders`) and the candidates it cannot judge
(:func:`aliased_leaders`), each a task on the executor (:mod:`model.gap.pipeline.refit`),
and :func:`evaluate` scores each re-identified model on the validation trials on both bases.
:func:`blind_leaders` picks the candidates a screen blind to the gap leaves to a profile.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from ...core.configs import MEASURED
from ...core.errors import SimulationDiverged
from ...core.params import ParamSet
from ...data.evaluate import simulate_trial
from ...identification import residuals
from ...identification.options import IdentifyOptions
from ...identification.residuals import ResidualProblem, default_weights, filtered_inputs
from .key import Key
from .refit import SEGMENT_STRIDE, RefitData, RefitJob, profile_ratio, refit
from .request import Run
from .rules import GapRules
from .scores import channel_closures, energies, fits, score_against
from .screen import Candidate, screen
from .stages import Baseline, Residuals, Scored, Screened

__all__ = ["refit_options", "screen_problem", "noise_weights", "screen_catalogue", "evaluate",
           "leaders", "aliased_leaders", "reidentify_leaders", "refit_all", "blind_leaders"]


def refit_options(rules: GapRules) -> IdentifyOptions:
    """The identification settings of the screen and the refits: the defaults, every
    ``SEGMENT_STRIDE``-th segment, the segmented stage capped at ``rules.refit_iterations``
    evaluations, with this process's Jacobian (:data:`~model.identification.residuals.
    DEFAULT_JACOBIAN`)."""
    # the Jacobian is this process's choice, written into the options so that refits run
    # as tasks on other machines (a Dask cluster) use it too
    return IdentifyOptions(max_iterations=rules.refit_iterations,
                           segment_stride=SEGMENT_STRIDE, jacobian=residuals.DEFAULT_JACOBIAN)


def screen_problem(run: Run, data: RefitData, params: ParamSet, label: str):
    """The segmented residual problem a screen linearises around ``params``, with the
    refits' settings (every ``SEGMENT_STRIDE``-th segment), no regularisation rows and
    each channel weighed by its own noise (``data.screen_weights``)."""
    weights = data.screen_weights or data.weights
    return ResidualProblem.from_options(run.config, params, data.base_free, data.train,
                                        weights, data.options, regularised=False,
                                        cancel=run.cancel, label=label)


def noise_weights(run: Run, floors: dict, channels) -> dict:
    """Channel -> 1 / (RMS of its noise floor over the training trials); ``floors``: the
    "where" stage's (:attr:`~model.gap.pipeline.stages.Residuals.floors`)."""
    out = {}
    for ch in channels:
        v = [floors[k][ch]["variance"] for k, role in run.trials.role_of.items()
             if role == "train" and ch in floors[k]]
        out[ch] = 1.0 / float(np.sqrt(np.mean(v))) if v and np.mean(v) > 0 else 0.0
    return out


def screen_catalogue(run: Run, base: Baseline, gap: Residuals, train) -> Screened:
    """Screen every candidate against the baseline's training residual (the training
    torques filtered as identification filters them), each channel weighed by its noise;
    the refits keep identification's weights (the baseline's objective)."""
    run.report(0.5, "screening the effect catalogue")
    options = refit_options(run.rules)
    assert options.input_filter_hz is not None  # refit_options keeps the default filter
    ftrain = [filtered_inputs(t, options.input_filter_hz) for t in train]
    chans = [c for c in MEASURED[run.config] if any(t.has(c) for t in ftrain)]
    data = RefitData(run.config, base.params, base.free, ftrain,
                     default_weights(ftrain, chans), options,
                     screen_weights=noise_weights(run, gap.floors, chans))
    screened = screen(screen_problem(run, data, base.params, "screen"), base.params, run.pairs)
    return Screened(data, screened)


def evaluate(run: Run, data: RefitData, gap: Residuals, jobs: list[RefitJob],
             message: str) -> list[Scored | None]:
    """Re-identify each job on the training trials (tasks on the executor), then score
    each on the validation trials against the baseline's gap (None for a job whose
    validation simulation diverges)."""
    run.report(0.55, message)
    fitted = run.executor.map(
        refit, jobs, shared=data, label="gap refits", cancel=run.cancel,
        progress=lambda f, m: run.report(0.55 + 0.3 * f, f"{message}: {m}"))
    vtrials = run.trials.validation
    shorts = gap.short_sims.energies([r.params for r in fitted])
    out: list[Scored | None] = []
    for job, result, short in zip(jobs, fitted, shorts):
        try:
            vs = {k: simulate_trial(vtrials[k], run.config, result.params) for k in vtrials}
        except SimulationDiverged as exc:  # a refit whose rig falls over: not a candidate
            warnings.warn(f"{job.label}: the validation simulation of the re-identified "
                          f"model diverged ({exc}); the candidate is left out",
                          RuntimeWarning, stacklevel=2)
            out.append(None)
            continue
        e = energies(vtrials, vs, {k: gap.floors[k] for k in vtrials}, run.trials.channels)
        out.append(Scored(result.params, result, free_run=score_against(e, gap.free_run.energy),
                          short=score_against(short, gap.short.energy), fit=fits(e)[0], sims=vs,
                          channel_closure=channel_closures(gap.free_run.energy, e)))
    return out


def leaders(rules: GapRules, screened: list[Candidate]) -> list[Candidate]:
    """The screen's leaders: above the screen's threshold, the ``rules.refit_top`` that
    explain most, each at least ``rules.refit_share`` of what the first explains."""
    top = [c for c in screened if c.sign_ok and c.dbic > rules.screen_dbic]
    top = sorted(top, key=lambda c: -c.explained)[:rules.refit_top]
    return [c for c in top if c.explained >= rules.refit_share * top[0].explained]


def aliased_leaders(run: Run, data: RefitData, gap: Residuals, screened: list[Candidate],
                    first: list[Candidate], trail: list) -> list[Candidate]:
    """Candidates the screen cannot judge, profiled instead. When nearly all of an effect's
    signature lies in the span of the baseline's own sensitivities (``aliased_share`` at
    least ``rules.screen_aliased``), the identified baseline has already moved its
    parameters to mimic as much of it as they can, and the screen's statistic at zero
    effect sees only the small remainder: an input gain on the generator torque is in
    pendulum a common scale of every parameter but the spring curve, so a 19 % gain
    leaves a residual a cubic spring term explains to 99 % while the gain's own LM is 4.5.
    On a significant gap, with leaders (``first``) to compare with, each such candidate not
    a leader is profiled over its whole range with its joint's parameters re-identified at
    each point (:func:`~model.gap.pipeline.refit.profile_ratio`), and joins the refits when
    the profile removes at least ``rules.refit_share`` of what the first leader's screen
    explains (the same share the leaders are held to); the validation trials then judge it
    as any other."""
    rules = run.rules
    if not (gap.significant and first) or rules.screen_aliased >= 1.0:
        return []
    have = {c.key for c in first}
    pool = [c for c in screened if c.key not in have and c.aliased_share >= rules.screen_aliased]
    if not pool:
        return []
    ratios = run.executor.map(profile_ratio, [c.as_effect() for c in pool], shared=data,
                              label="aliased profiles", cancel=run.cancel)
    need = rules.refit_share * first[0].explained
    joined = [c for c, r in zip(pool, ratios) if 1.0 - r >= need]
    trail.append({"step": "profile the candidates the screen cannot judge (their signature "
                          f"at least {rules.screen_aliased:.0%} in the span of the baseline's "
                          "own parameters), over their whole range",
                  "profiled_ratio": {c.key.label: round(float(r), 4)
                                     for c, r in zip(pool, ratios) if math.isfinite(r)},
                  "joined": [c.key.label for c in joined], "needed_share": round(need, 4)})
    return joined


def reidentify_leaders(run: Run, data: RefitData, gap: Residuals,
                       screened: list[Candidate], trail: list) -> dict[Key, Scored]:
    """The leaders of the screen and the aliased candidates whose profile earns a place
    (:func:`aliased_leaders`), ranked on a segmented re-identification each (independent
    tasks) and scored on the validation trials."""
    first = leaders(run.rules, screened)
    return refit_all(run, data, gap, first + aliased_leaders(run, data, gap, screened,
                                                              first, trail))


def refit_all(run: Run, data: RefitData, gap: Residuals,
              chosen: list[Candidate]) -> dict[Key, Scored]:
    """Each candidate re-identified from a global profile of its parameters and scored
    (those whose validation simulation diverges left out)."""
    if not chosen:
        return {}
    results = evaluate(run, data, gap, [RefitJob([c.as_effect()], f"refit {c.effect}",
                                                 profile=True) for c in chosen],
                       "re-identifying " + ", ".join(f"{c.effect} at {c.location}"
                                                     for c in chosen))
    return {c.key: r for c, r in zip(chosen, results) if r is not None}


def blind_leaders(rules: GapRules, candidates, ratios: dict, skip=frozenset()) -> list:
    """The ``rules.blind_refits`` candidates not in ``skip`` whose profiled ratio
    (``ratios``: key -> :func:`~model.gap.pipeline.refit.profile_ratio`) is lowest, among
    those whose grid lowers the profile's cost at all (ratio < 1). The screen's LM and sign
    are not used: on a gap the screen is blind to, its linearisation at zero says nothing
    (a wide dead zone's can point either way)."""
    ranked = sorted((c for c in candidates if c.key not in skip
                     and ratios.get(c.key, math.inf) < 1.0), key=lambda c: ratios[c.key])
    return ranked[:rules.blind_refits]
