"""Sim-to-real gap diagnosis: where the model misses, which effect causes it, how far it shrinks.

:func:`diagnose` takes training trials (to fit anything), validation trials (never fitted,
only scored) and optionally a baseline parameter set (otherwise it identifies one on the
training trials with :func:`model.identification.fit.identify`), and returns a
:class:`GapResult` whose ``document`` is a JSON-ready report:

- ``where``: the baseline residual split by channel, frequency band, motion regime and time
  window, against the noise floor (:mod:`model.gap.pipeline.where`,
  :mod:`model.gap.pipeline.floor`), and the stability test of the joints' dissipative
  parameters per time window (``where.stability``, :mod:`model.gap.pipeline.stability`);
- ``candidates``: every catalogue effect at every location of the configuration, screened
  against the training residual (:mod:`model.gap.pipeline.screen`), the leaders re-identified on the
  training trials (:mod:`model.gap.pipeline.refit`) and scored on the validation trials
  (:mod:`model.gap.pipeline.verdict`);
- ``verdict``: the effect (or effects) the data demand, ``none`` when the baseline is within
  the noise, or ``unexplained`` when a significant gap remains that no effect closes;
  ``matched_test`` holds the held-out likelihood-ratio tests (free run and short
  simulations) that can find a gap the energy test misses, and a ``none`` lists under
  ``cannot_exclude`` the effects the baseline's own parameters reproduce exactly
  (:mod:`model.gap.pipeline.structural`);
- ``shrink``: validation fit per channel before, after and at the noise-limited ceiling,
  and the share of the gap closed;
- ``decision``: the :class:`~model.gap.pipeline.rules.GapRules` used; ``trail``: the decision steps
  taken after the screen, with their numbers; ``timings``: seconds per stage.

The stages, in order: baseline, where, screen, re-identification of the leaders,
refinement of the leader, second effect, acceptance, refinement of a baseline no effect
explains (then, if the screen passed no candidate and the gap remains, blind refits of the
screen's largest), verdict and document.
"""

from __future__ import annotations

import math
import time
import warnings
from contextlib import contextmanager
from dataclasses import asdict, dataclass, replace
from typing import Any, Callable, Sequence

import numpy as np

from ...core.configs import MEASURED, check_config
from ...core.effects import CATALOGUE
from ...core.errors import ConfigError, SimulationDiverged
from ...core.params import ParamSet
from ...data.evaluate import simulate_trial
from ...data.trials import Trial
from ...identification.fit import identify
from ...identification.options import IdentifyOptions
from ...identification.residuals import ResidualProblem, default_weights, filtered_inputs
from ...runtime.cancel import check_cancel
from ...runtime.executor import DaskExecutor, LocalExecutor
from ..discovery.stage import discovery_line, run_discovery
from .refit import RefitData, RefitJob, profile_ratio, refit, refit_options
from .rules import GapRules
from .screen import JOINT_PARAMS, Candidate, candidate_list, screen
from .structural import absorbed, cannot_exclude, equivalent_keys, equivalent_rows
from .verdict import (Scored, candidate_rows, channel_closures, closure, log_odds,
                      effect_verdict, energies, fits,
                      no_gap_verdict, weighted, second_accepted, share_of_the_rest,
                      shrink_entry, unexplained_verdict)
from .floor import noise_floor
from .prediction import SEGMENT_S, ShortSims
from .stability import stability_test
from .where import describe, where_splits

__all__ = ["diagnose", "GapResult", "GapRules"]

Key = tuple[str, str]  # (effect, location)


@dataclass
class GapResult:
    """The report (``document``, JSON-ready) and the trajectories behind its plots."""

    document: dict
    trials: dict  # name -> Trial (train_1.., validation_1..)
    baseline_sims: dict  # name -> SimulationResult of the baseline
    augmented_sims: dict  # validation name -> SimulationResult of the chosen model
    floors: dict  # name -> channel -> noise floor


@dataclass(frozen=True)
class Baseline:
    """The model the gap is measured from."""

    params: ParamSet
    free: list[str]  # its fitted parameters (a refit frees those of an effect's joint)
    info: dict  # the report's "baseline" entry without the parameters: source, method, warnings


@dataclass(frozen=True)
class TrialSet:
    """The trials by report name (train_1.., validation_1..) and what is scored on them."""

    named: dict[str, Trial]
    role_of: dict[str, str]  # name -> "train" | "validation"
    validation: dict[str, Trial]
    channels: list[str]  # measured channels present in the validation trials


@dataclass(frozen=True)
class Residuals:
    """A baseline's residuals against the noise floor (the "where" stage)."""

    sims: dict  # name -> SimulationResult
    floors: dict  # name -> channel -> floor
    where: dict  # the report's "where" entry
    fit_before: dict  # channel -> validation fit %
    fit_ceiling: dict  # channel -> noise-limited validation fit %
    channel_energy: dict  # channel -> (residual, floor, signal) energy on validation
    energy: float  # validation residual energy, each channel in floors, summed
    floor: float  # the floor's, likewise (the number of channels)
    short: ShortSims  # short simulations from measured states over the validation trials
    short_energy: dict  # channel -> (residual, floor, signal) of the baseline's
    dof: dict  # channel -> effective dof of its validation energy (the Where test's)
    short_dof: dict  # channel -> effective dof of its short-simulation energy
    gap_channels: list  # the validation channels whose gap is significant
    significant: bool  # the validation gap counts (where significant, energy > gap_ratio floors)

    def dof_by(self, by: str) -> dict:
        """The per-channel dof of that score's energies (``free_run`` or ``short``)."""
        return self.dof if by == "free_run" else self.short_dof


@dataclass(frozen=True)
class Screened:
    """The screen of the catalogue: what the refits need, and the candidates ranked."""

    data: RefitData
    candidates: list[Candidate]


@dataclass(frozen=True)
class Refined:
    """The re-identified candidates after the leader's refinement, and its trail entry."""

    evaluated: dict  # Key -> Scored
    step: list  # the trail entries, the leader's first


@dataclass(frozen=True)
class Selection:
    """The effects chosen so far (keys in order) and the model with them (None: none)."""

    chosen: list[Key]
    best: Scored | None


@dataclass(frozen=True)
class SecondLook:
    """The selection after looking for a second effect, and its trail entry (None when
    the second screen found no candidate)."""

    selection: Selection
    step: dict | None


@dataclass(frozen=True)
class Polished:
    """The baseline refined on full-length simulations and its residuals."""

    base: Baseline
    gap: Residuals


@dataclass(frozen=True)
class Run:
    """The request and hooks every stage after the baseline shares."""

    config: str
    rules: GapRules
    seed: int
    trials: TrialSet
    pairs: list[Key]  # the catalogue (effect, location) pairs screened
    report: Callable[[float, str], None]
    cancel: Callable[[], bool] | None
    executor: LocalExecutor | DaskExecutor


def diagnose(config: str, train: Sequence[Trial], validation: Sequence[Trial], *,
             rules: GapRules | None = None, baseline: ParamSet | None = None,
             initial: ParamSet | None = None,
             effects: list[str] | None = None, seed: int = 0,
             progress: Callable[[float, str], None] | None = None,
             cancel: Callable[[], bool] | None = None, executor=None) -> GapResult:
    """Diagnose the gap of ``config``'s model on these trials (see the module docstring).

    ``baseline``: the model's parameters (default: identified on ``train`` from
    ``initial``, whose values and bounds are the start and search range of that
    identification; default the paper's initial values and bounds).
    ``rules``: the thresholds and iteration caps (default :class:`GapRules`); ``effects``:
    the catalogue effects to consider (default all); ``seed``: of the noise floors' draws.
    The candidates' re-identifications run as tasks on ``executor``
    (:mod:`model.runtime.executor`; default local, in this process).
    Raises ConfigError for a bad request, ParameterError for an unknown effect,
    Cancelled when ``cancel()`` turns true."""
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    trail: list[dict] = []
    rules = rules or GapRules()
    pairs = _check_request(config, train, validation, effects)
    report = _reporter(progress)
    with _timed(timings, "baseline_s"):
        base = _baseline(config, train, baseline, rules, report, cancel, initial)
    check_cancel(cancel)
    with _timed(timings, "where_s"):
        report(0.42, "residuals and noise floor")
        run = Run(config, rules, seed, _trial_set(config, train, validation), pairs, report,
                  cancel, executor or LocalExecutor())
        gap = _where(run, base.params)
    with _timed(timings, "screen_s"):
        screened = _screen_catalogue(run, base, gap, train)
    data = screened.data
    with _timed(timings, "refit_s"):
        evaluated = _reidentify_leaders(run, data, gap, screened.candidates, trail)
    lm = {c.key: c.lm for c in screened.candidates}
    chosen = _choose(run, data, gap, evaluated, trail, timings, lm)
    matched_only = not chosen.selection.chosen and _matched_only(rules, base, gap, chosen)
    if matched_only or (not chosen.selection.chosen and _needs_polish(rules, base, gap)):
        base, gap, chosen = _after_polish(run, base, gap, screened, chosen, train,
                                          (trail, timings, lm))
        if matched_only:
            chosen = _matched_leader(rules, gap, chosen, trail)
    if chosen.selection.chosen and gap.significant and base.info["method"] is not None:
        restart = _restarted(run, base, gap, chosen.selection, trail, timings)
        if restart is not None:
            # the effect stays only if the held-out test still prefers it to the
            # restarted baseline
            base, gap = restart
            matched = _matched(rules, gap, chosen.ranked, lm)
            assert chosen.selection.best is not None  # chosen effects come with their model
            keep = matched["significant"] and _closes(rules, gap, chosen.selection.best,
                                                      chosen.by, matched)
            chosen = replace(chosen, matched=matched,
                             selection=chosen.selection if keep else Selection([], None))
            trail[-1]["effect_kept"] = bool(keep)  # by the held-out test against it
    evaluated, by, ranked, sel = chosen.evaluated, chosen.by, chosen.ranked, chosen.selection
    verdict = _annotated({**_verdict(rules, sel, ranked, gap, by),
                          "decided_by": _decided_label(by, chosen.tie),
                          "matched_test": chosen.matched},
                         config, base)
    found = None
    if _needs_discovery(rules, gap, sel, by):
        with _timed(timings, "discovery_s"):
            # on top of an accepted effect that leaves more than a third: the rest of the gap
            start = base.params
            if sel.chosen:
                assert sel.best is not None  # chosen effects come with their model
                start = sel.best.params
            found = run_discovery(run, replace(data, baseline=start), start, gap,
                                  screened.candidates, by, evaluate=_evaluate,
                                  screen_problem=_screen_problem)
        verdict["discovery"] = discovery_line(found)
    timings["total_s"] = time.perf_counter() - t_start
    report(1.0, "done")
    best = sel.best
    doc = _document(run, base, gap, best, candidate_rows(screened.candidates, evaluated, by),
                    verdict, trail, timings)
    if found is not None:
        doc["discovery"] = found
    return GapResult(doc, run.trials.named, gap.sims, best.sims if best else {}, gap.floors)


# -- the stages ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Choice:
    """The re-identified candidates after refinement, the score that decides, the ranking
    by it and the effects chosen."""

    evaluated: dict
    by: str
    ranked: list
    selection: Selection
    matched: dict  # the held-out likelihood-ratio test of the best candidate (see _matched)
    #: the free run's near tie the short simulations decided (:func:`_near_tie`), scored
    #: against the first baseline, as ``by`` is
    tie: dict | None = None


def _choose(run: Run, data: RefitData, gap: Residuals, evaluated: dict, trail: list,
            timings: dict, lm: dict) -> Choice:
    """Refine the leader, pick the deciding score, select the first effect and look for a
    second; accept only on a significant gap (appends to ``trail`` and ``timings``;
    ``lm``: each candidate's screen statistic on the training trials)."""
    rules = run.rules
    by = _deciding_score(rules, evaluated)
    if _accepted_leader(rules, _ranked(evaluated, by), by):
        with _timed(timings, "refine_s"):
            refined = _refine_leader(run, data, gap, evaluated, by)
        evaluated = refined.evaluated
        trail.extend(refined.step)
        by = _deciding_score(rules, evaluated)
    tie = _near_tie(rules, evaluated, gap, run.config) if by == "free_run" else None
    if tie is not None:
        # parsimony keeps the free run's closures: neither score decided
        by = "short" if tie["rule"] == "short" else by
        trail.append({"step": "decide a near tie of the free run on short simulations"
                      if tie["rule"] == "short" else "decide a near tie of both scores by "
                      "parsimony (fewer parameters)",
                      **{k: tie[k] for k in ("winner", "over", "threshold", "params")},
                      "log_odds_free_run": tie["free_run"], "log_odds_short": tie["short"]})
    ranked = _tie_ranked(evaluated, tie) if tie else _ranked(evaluated, by)
    sel = _first_effect(rules, ranked, by)
    # a near tie's pair both pass on the free run: its closure still says what is left
    if (sel.best is not None and (by == "free_run" or tie is not None)
            and sel.best.closure < rules.second_below and gap.significant):
        with _timed(timings, "second_s"):
            look = _second_effect(run, data, gap, sel)
        sel = look.selection
        trail += [look.step] if look.step else []
    matched = _matched(rules, gap, ranked, lm)
    if sel.best is not None and not _closes(rules, gap, sel.best, by, matched):
        sel = Selection([], None)
    return Choice(evaluated, by, ranked, sel, matched, tie)


def _matched(rules: GapRules, gap: Residuals, ranked, lm: dict) -> dict:
    """The held-out likelihood-ratio tests of the best re-identified candidate against the
    baseline on the validation trials (:func:`model.gap.pipeline.verdict.log_odds`), tests aimed at
    that alternative and so far more powerful than the energy test of the gap: one on the
    free-run simulations (the Where test's dof), one on the short simulations from
    measured states (their own dof, :class:`model.gap.pipeline.prediction.ShortSims`; the free
    run of a lightly damped joint has about one dof). Threshold ``rules.matched_log_odds``
    + ln(candidates) + ln 2 (Bonferroni over the candidates and the two tests);
    ``rules.matched_log_odds`` None turns them off (reported, never decides).

    A gap only the validation trials show (training within the noise) counts only when
    the training trials show this candidate's signature at the same odds (its screen
    statistic LM, a likelihood ratio on the training trials' segments, with LM / 2 above
    the threshold): an effect the baseline absorbs at the training trials' amplitudes,
    not the baseline's extrapolation from data that do not determine it."""
    out: dict[str, Any] = {"log_odds": None, "short_log_odds": None, "threshold": None,
                           "significant": False, "by": None, "passing": []}
    if not ranked:
        return out
    key, best = ranked[0]
    lo = {"free_run": log_odds(best.energy, gap.channel_energy, gap.dof),
          "short": log_odds(best.short_energy, gap.short_energy, gap.short_dof)}
    out.update(log_odds=lo["free_run"], short_log_odds=lo["short"])
    if rules.matched_log_odds is None:
        return out
    thr = rules.matched_log_odds + math.log(len(ranked)) + math.log(2.0)
    validation_only = gap.where["significant"] and not gap.where["gap_in_training"]
    seen_in_training = 0.5 * lm.get(key, -math.inf) > thr
    passing = [b for b in ("free_run", "short") if lo[b] > thr]
    ok = bool(passing) and (seen_in_training or not validation_only)
    return {**out, "threshold": thr, "significant": ok, "by": passing[0] if ok else None,
            "passing": passing if ok else []}


def _closes(rules: GapRules, gap: Residuals, best: Scored, by: str, matched: dict) -> bool:
    """Whether the chosen model is accepted: on a significant gap, when it closes
    ``accept_closure`` of it; on a gap only a matched test finds (too small for the
    free-run closure to mean much), when it brings the free-run residual within the gap
    test's margin or, found on the short simulations, closes ``accept_closure`` of
    their gap."""
    if gap.significant:
        return best.score(by) >= rules.accept_closure
    if matched["significant"]:
        return (weighted(best.energy)[0] <= rules.gap_ratio * gap.floor
                or ("short" in matched["passing"] and best.short_closure >= rules.accept_closure))
    return False




def _check_request(config, train, validation, effects) -> list[Key]:
    """Validate the request; returns the (effect, location) pairs to screen."""
    check_config(config)
    if not train:
        raise ConfigError("gap diagnosis needs at least one training trial")
    if not validation:
        raise ConfigError("gap diagnosis needs at least one validation trial; the "
                          "validation trials are never fitted, only scored")
    return candidate_list(config, effects)


def _reporter(progress):
    """The progress hook, clipped to [0, 0.99] (1 is the caller's: the job is done)."""
    def report(frac, msg):
        if progress is not None:
            progress(min(max(frac, 0.0), 0.99), msg)
    return report


@contextmanager
def _timed(timings: dict, name: str):
    """Record the seconds the block takes as ``timings[name]``."""
    t0 = time.perf_counter()
    yield
    timings[name] = time.perf_counter() - t0


def _baseline(config, train, baseline, rules: GapRules, report, cancel,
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
    return Baseline(res.params, list(res.free),
                    {"source": "identified on the training trials", "method": res.method,
                     "warnings": res.warnings})


def _trial_set(config, train, validation) -> TrialSet:
    """Name the trials train_1.., validation_1.. and find the channels to score."""
    named = {f"train_{i + 1}": t for i, t in enumerate(train)}
    named.update({f"validation_{i + 1}": t for i, t in enumerate(validation)})
    role_of = {k: ("train" if k.startswith("train") else "validation") for k in named}
    vtrials = {k: named[k] for k in named if role_of[k] == "validation"}
    channels = [c for c in MEASURED[config] if any(t.has(c) for t in validation)]
    return TrialSet(named, role_of, vtrials, channels)


def _where(run: Run, params: ParamSet) -> Residuals:
    """The baseline's residuals against the floor: splits, validation energies."""
    config, named, vtrials = run.config, run.trials.named, run.trials.validation
    sims = {k: simulate_trial(t, config, params) for k, t in named.items()}
    floors = {k: noise_floor(t, sims[k], config, params, seed=run.seed + i)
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
    return Residuals(sims, floors, where, before, ceiling, e, e0, f, short,
                     short.energies([params])[0], _channel_dof(where), dict(short.dof),
                     gap_channels, significant)


def _channel_dof(where) -> dict:
    """Channel -> effective dof of its validation residual energy, from the threshold of
    the Where test of that channel (1 + 5 sqrt(2 / nu))."""
    return {r["channel"]: 50.0 / (r["threshold"] - 1.0) ** 2 for r in where["channels"]
            if r["role"] == "validation" and (r.get("threshold") or 0.0) > 1.0}


def _screen_problem(run: Run, data: RefitData, params: ParamSet, label: str):
    """The segmented residual problem a screen linearises around ``params``, with the
    refits' settings (every ``SEGMENT_STRIDE``-th segment), no regularisation rows and
    each channel weighed by its own noise (``data.screen_weights``)."""
    weights = data.screen_weights or data.weights
    return ResidualProblem.from_options(run.config, params, data.base_free, data.train,
                                        weights, data.options, regularised=False,
                                        cancel=run.cancel, label=label)


def _noise_weights(run: Run, floors: dict, channels) -> dict:
    """Channel -> 1 / (RMS of its noise floor over the training trials); ``floors``: the
    "where" stage's (:attr:`Residuals.floors`)."""
    out = {}
    for ch in channels:
        v = [floors[k][ch]["variance"] for k, role in run.trials.role_of.items()
             if role == "train" and ch in floors[k]]
        out[ch] = 1.0 / float(np.sqrt(np.mean(v))) if v and np.mean(v) > 0 else 0.0
    return out


def _screen_catalogue(run: Run, base: Baseline, gap: Residuals, train) -> Screened:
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
                     screen_weights=_noise_weights(run, gap.floors, chans))
    screened = screen(_screen_problem(run, data, base.params, "screen"), base.params, run.pairs)
    return Screened(data, screened)


def _evaluate(run: Run, data: RefitData, gap: Residuals, jobs: list[RefitJob],
              message: str) -> list[Scored | None]:
    """Re-identify each job on the training trials (tasks on the executor), then score
    each on the validation trials against the baseline's gap (None for a job whose
    validation simulation diverges)."""
    run.report(0.55, message)
    fitted = run.executor.map(
        refit, jobs, shared=data, label="gap refits", cancel=run.cancel,
        progress=lambda f, m: run.report(0.55 + 0.3 * f, f"{message}: {m}"))
    vtrials, channels = run.trials.validation, run.trials.channels
    e0, f0 = gap.energy, gap.floor
    s0, sf = weighted(gap.short_energy)
    shorts = gap.short.energies([r.params for r in fitted])
    out: list[Scored | None] = []
    for job, result, short in zip(jobs, fitted, shorts):
        p = result.params
        try:
            vs = {k: simulate_trial(vtrials[k], run.config, p) for k in vtrials}
        except SimulationDiverged as exc:  # a refit whose rig falls over: not a candidate
            warnings.warn(f"{job.label}: the validation simulation of the re-identified "
                          f"model diverged ({exc}); the candidate is left out",
                          RuntimeWarning, stacklevel=2)
            out.append(None)
            continue
        e = energies(vtrials, vs, {k: gap.floors[k] for k in vtrials}, channels)
        fit, _ = fits(e)
        e1, s1 = weighted(e)[0], weighted(short)[0]
        out.append(Scored(p, result, fit, e, closure(e0, e1, f0),
                          (e0 - e1) / f0 if f0 > 0 else 0.0, vs, short,
                          closure(s0, s1, sf), (s0 - s1) / sf if sf > 0 else 0.0,
                          channel_closures(gap.channel_energy, e)))
    return out


def _reidentify_leaders(run: Run, data: RefitData, gap: Residuals,
                        screened: list[Candidate], trail: list) -> dict[Key, Scored]:
    """The leaders of the screen and the aliased candidates whose profile earns a place
    (:func:`_aliased_leaders`), ranked on a segmented re-identification each (independent
    tasks) and scored on the validation trials."""
    leaders = _leaders(run.rules, screened)
    return _refit_all(run, data, gap, leaders + _aliased_leaders(run, data, gap, screened,
                                                                  leaders, trail))


def _aliased_leaders(run: Run, data: RefitData, gap: Residuals, screened: list[Candidate],
                     leaders: list[Candidate], trail: list) -> list[Candidate]:
    """Candidates the screen cannot judge, profiled instead. When nearly all of an effect's
    signature lies in the span of the baseline's own sensitivities (``aliased_share`` at
    least ``rules.screen_aliased``), the identified baseline has already moved its
    parameters to mimic as much of it as they can, and the screen's statistic at zero
    effect sees only the small remainder: an input gain on the generator torque is in
    pendulum a common scale of every parameter but the spring curve, so a 19 % gain
    leaves a residual a cubic spring term explains to 99 % while the gain's own LM is 4.5.
    On a significant gap, with leaders to compare with, each such candidate not a leader
    is profiled over its whole range with its joint's parameters re-identified at each
    point (:func:`~model.gap.pipeline.refit.profile_ratio`), and joins the refits when the profile
    removes at least ``rules.refit_share`` of what the first leader's screen explains
    (the same share the leaders are held to); the validation trials then judge it as any
    other."""
    rules = run.rules
    if not (gap.significant and leaders) or rules.screen_aliased >= 1.0:
        return []
    have = {c.key for c in leaders}
    pool = [c for c in screened if c.key not in have and c.aliased_share >= rules.screen_aliased]
    if not pool:
        return []
    ratios = run.executor.map(profile_ratio, [c.as_effect() for c in pool], shared=data,
                              label="aliased profiles", cancel=run.cancel)
    need = rules.refit_share * leaders[0].explained
    joined = [c for c, r in zip(pool, ratios) if 1.0 - r >= need]
    trail.append({"step": "profile the candidates the screen cannot judge (their signature "
                          f"at least {rules.screen_aliased:.0%} in the span of the baseline's "
                          "own parameters), over their whole range",
                  "profiled_ratio": {_label(c.key): round(float(r), 4)
                                     for c, r in zip(pool, ratios) if math.isfinite(r)},
                  "joined": [_label(c.key) for c in joined], "needed_share": round(need, 4)})
    return joined


def _leaders(rules: GapRules, screened: list[Candidate]) -> list[Candidate]:
    """The screen's leaders: above the screen's threshold, the ``rules.refit_top`` that
    explain most, each at least ``rules.refit_share`` of what the first explains."""
    leaders = [c for c in screened if c.sign_ok and c.dbic > rules.screen_dbic]
    leaders = sorted(leaders, key=lambda c: -c.explained)[:rules.refit_top]
    return [c for c in leaders if c.explained >= rules.refit_share * leaders[0].explained]


def _refit_all(run: Run, data: RefitData, gap: Residuals, leaders) -> dict[Key, Scored]:
    if not leaders:
        return {}
    results = _evaluate(run, data, gap, [RefitJob([c.as_effect()], f"refit {c.effect}",
                                                  profile=True)
                                         for c in leaders],
                        "re-identifying " + ", ".join(f"{c.effect} at {c.location}"
                                                      for c in leaders))
    return {c.key: r for c, r in zip(leaders, results) if r is not None}


def _after_polish(run: Run, base: Baseline, gap: Residuals, screened: Screened,
                  chosen: Choice, train, log) -> tuple[Baseline, Residuals, Choice]:
    """Refine a baseline no effect explains and redo "where"; when the refined baseline
    still leaves a significant gap, the blind refits (:func:`_blind`) of the candidates not
    re-identified yet: taken when the screen saw no candidate, or when one of them is
    chosen after the leaders failed. ``log``: (trail, timings, lm)."""
    trail, timings, lm = log
    with _timed(timings, "baseline_refine_s"):
        polished = _polish_baseline(run, base, train)
    base, gap = polished.base, polished.gap
    if gap.significant:
        # the next candidates by screen LM, from the refined baseline; after failed
        # leaders, kept only if one is chosen
        data = replace(screened.data, baseline=base.params)
        steps: list = []
        blind = _blind(run, data, gap, screened, steps, timings, lm,
                       skip={c.key for c in _leaders(run.rules, screened.candidates)})
        if blind is not None and (not chosen.evaluated or blind.selection.chosen):
            trail.extend(steps)
            return base, gap, blind
        if blind is not None:
            trail.append({"step": "re-identified the next candidates by screen LM after the "
                                  "leaders failed; none was chosen, the leaders' result stands",
                          "candidates": steps[0]["candidates"] if steps else []})
    # the held-out tests against the refined baseline, the one the verdict is about
    return base, gap, replace(chosen, matched=_matched(run.rules, gap, chosen.ranked, lm))


def _matched_only(rules: GapRules, base: Baseline, gap: Residuals, chosen: Choice) -> bool:
    """Whether nothing was chosen on a gap only the held-out likelihood-ratio test finds:
    the leader lowered the validation energy by less than ``rules.accept_gain`` floors, an
    energy threshold blind to the trials' dof, while the dof-aware test prefers it. The
    baseline is then refined (as before "unexplained") and the test redone against it, so
    that a leader is not preferred only for being better converged (:func:`_matched_leader`)."""
    return (not gap.significant and bool(chosen.matched["significant"]) and bool(base.free)
            and base.info["method"] is not None and rules.polish_iterations > 0
            and _closes(rules, gap, chosen.ranked[0][1], chosen.by, chosen.matched))


def _matched_leader(rules: GapRules, gap: Residuals, chosen: Choice, trail: list) -> Choice:
    """``chosen`` with its leader taken when nothing was chosen, the gap is one only the
    held-out test finds and that test, against the refined baseline, still prefers the
    leader on the deciding score, whose residual is below the refined baseline's and
    within the gap test's margin (:func:`_closes`).

    Matrix seed 79: of the no-effect cases none had that test significant (0 of 51),
    while five effect cases whose leader gained 0.03-0.1 floors were said ``none`` with it
    significant (log-odds 12-25 against thresholds of 7.6-8.7), four with the truth leading."""
    if chosen.selection.chosen or gap.significant or not chosen.matched["significant"]:
        return chosen
    key, best = chosen.ranked[0]
    base = gap.channel_energy if chosen.by == "free_run" else gap.short_energy
    if (chosen.by not in chosen.matched["passing"]
            or weighted(best.energy_by(chosen.by))[0] >= weighted(base)[0]
            or not _closes(rules, gap, best, chosen.by, chosen.matched)):
        return chosen
    trail.append({"step": "take the leader on the held-out likelihood-ratio test against "
                          "the refined baseline (not accepted on its energy gain)",
                  "candidate": _label(key), "gain": round(float(best.gain_by(chosen.by)), 4),
                  "log_odds": chosen.matched["log_odds"],
                  "short_log_odds": chosen.matched["short_log_odds"],
                  "threshold": chosen.matched["threshold"]})
    return replace(chosen, selection=Selection([key], best))


#: a validation channel this many times ``gap_ratio`` above its floor needs no Where test
CLEARLY_A_GAP = 2.0


def _restarted(run: Run, base: Baseline, gap: Residuals, sel: Selection, trail: list,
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
    with _timed(timings, "restart_s"):
        try:
            vs = {k: simulate_trial(vtrials[k], run.config, params) for k in vtrials}
        except SimulationDiverged:
            return None
        e = energies(vtrials, vs, {k: gap.floors[k] for k in vtrials}, run.trials.channels)
        ratios = {c: v[0] / v[1] for c, v in e.items() if v[1] > 0}
        step = {"step": "the chosen model with its effect dropped (a baseline restarted "
                        "from the re-identified joint)",
                "candidate": "+".join(f"{a}@{b}" for a, b in sel.chosen),
                "validation_ratio_to_floor": {c: round(r, 3) for c, r in ratios.items()}}
        if any(r > CLEARLY_A_GAP * run.rules.gap_ratio for r in ratios.values()):
            trail.append({**step, "still_a_gap": True})
            return None
        restarted = _where(run, params)
    trail.append({**step, "still_a_gap": bool(restarted.significant)})
    if restarted.significant:
        return None
    info = {**base.info, "method": f"{base.info['method']} + restarted from the joint "
            f"re-identified with {step['candidate']}, the effect dropped (the identified "
            "baseline had not converged: without the effect it fits within the noise)"}
    return Baseline(params, base.free, info), restarted


def _without(params: ParamSet, keys: set) -> ParamSet:
    """``params`` with the effects ``keys`` dropped; one the configuration's own parameters
    reproduce exactly (:func:`model.gap.pipeline.structural.absorbed`, within their bounds) is moved
    into them, so that the restarted baseline has its outputs (seed-83 matrix case 111: a
    swing baseline stopped 10^5 floors off, a swing-torque gain's refit reached the
    optimum along J_tot, b_1, mu_1 and the gravity torque scaled by 1 + g; dropping the
    gain alone left 10^4 floors, and the gain was named on a rig without one)."""
    for e in [e for e in params.effects if (e.name, e.location) in keys]:
        values = absorbed(params, e) or {}
        params = params.replace(effects=[x for x in params.effects if x is not e], **values)
    return params


def _annotated(verdict: dict, config: str, base: Baseline) -> dict:
    """The verdict with what it cannot tell apart (:mod:`model.gap.pipeline.structural`): under a
    ``none``, the effects the baseline's own parameters reproduce exactly
    (``cannot_exclude``); for each effect named, an exactly equivalent entry
    (``equivalent``)."""
    if verdict["effect"] == "none":
        verdict["cannot_exclude"] = cannot_exclude(config, base.free)
    verdict["equivalent"] = [row for e in verdict["effects"]
                             for row in equivalent_rows(config, (e["effect"], e["location"]))]
    return verdict


def blind_leaders(rules: GapRules, candidates, ratios: dict, skip=frozenset()) -> list:
    """The ``rules.blind_refits`` candidates not in ``skip`` whose profiled ratio
    (``ratios``: key -> :func:`~model.gap.pipeline.refit.profile_ratio`) is lowest, among those
    whose grid lowers the profile's cost at all (ratio < 1). The screen's LM and sign are
    not used: on a gap the screen is blind to, its linearisation at zero says nothing
    (a wide dead zone's can point either way)."""
    ranked = sorted((c for c in candidates if c.key not in skip
                     and ratios.get(c.key, math.inf) < 1.0), key=lambda c: ratios[c.key])
    return ranked[:rules.blind_refits]


def _blind(run: Run, data: RefitData, gap: Residuals, screened: Screened, trail: list,
           timings: dict, lm: dict, skip=frozenset()) -> Choice | None:
    """A significant gap that a refined baseline still leaves and that no candidate
    explains: either no candidate passed the screen (the segmented training residual is
    blind to it: a rest angle Coulomb friction holds off its equilibrium, a slow drift)
    or the leaders' refits (``skip``) all failed (the screen's linearisation at zero
    effect misranks an effect that changes the motion qualitatively, a dead zone wider
    than the pendulum's swing about its rest). Every candidate not yet re-identified is
    profiled over its whole range (:func:`~model.gap.pipeline.refit.profile_ratio`), and the
    ``rules.blind_refits`` whose profile lowers the cost most are re-identified from the
    refined baseline (its own parameters at their optimum: what a refit gains is the
    effect's; :func:`blind_leaders`)."""
    pool = [c for c in screened.candidates if c.key not in skip]
    with _timed(timings, "blind_rank_s"):
        ratios = dict(zip((c.key for c in pool), run.executor.map(
            profile_ratio, [c.as_effect() for c in pool], shared=data,
            label="gap profiles", cancel=run.cancel)))
    leaders = blind_leaders(run.rules, pool, ratios)
    with _timed(timings, "blind_refit_s"):
        evaluated = _refit_all(run, data, gap, leaders)
    if not evaluated:
        return None
    why = ("the screen's leaders closed nothing" if skip else "the screen saw no effect")
    trail.append({"step": f"re-identify the candidates whose profile over their whole range "
                          f"lowers the segmented cost most ({why}; the refined baseline still "
                          "leaves a significant gap)",
                  "candidates": [f"{c.effect}@{c.location}" for c in leaders],
                  "profiled_ratio": {f"{k[0]}@{k[1]}": round(float(v), 4)
                                     for k, v in ratios.items() if math.isfinite(v)}})
    return _choose(run, data, gap, evaluated, trail, timings, lm)


def _ranked(evaluated: dict[Key, Scored], by: str = "free_run") -> list[tuple[Key, Scored]]:
    """The re-identified candidates by the deciding closure, best first."""
    return sorted(evaluated.items(), key=lambda kv: -kv[1].score(by))


def _accepted_leader(rules: GapRules, ranked, by: str = "free_run") -> bool:
    """Whether the best candidate lowers the validation energy enough to be pursued."""
    return bool(ranked) and ranked[0][1].gain_by(by) >= rules.accept_gain


def _deciding_score(rules: GapRules, evaluated: dict[Key, Scored]) -> str:
    """``free_run`` (the paper's validation: each trial simulated from its start), unless
    no candidate passes on it and one does on short simulations from measured states
    (``short``): free-run output error can hang on small errors of the start or the
    effect's shape, where the short simulations still measure the model. A near tie of
    the free run is decided on the short simulations too (:func:`_near_tie`)."""
    if any(_passes(rules, s, "free_run") for s in evaluated.values()):
        return "free_run"
    return ("short" if any(_passes(rules, s, "short") for s in evaluated.values())
            else "free_run")


def _passes(rules: GapRules, s: Scored, by: str) -> bool:
    """Whether a candidate is accepted on that score (closure and gain)."""
    return s.score(by) >= rules.accept_closure and s.gain_by(by) >= rules.accept_gain


def _label(key: Key) -> str:
    return f"{key[0]}@{key[1]}"


def _near_tie(rules: GapRules, evaluated: dict[Key, Scored], gap: Residuals,
              config: str) -> dict | None:
    """A near tie of the free run that the short simulations or parsimony decide, or None.

    The pair: the free run's leader and the first candidate after it that is not the same
    model (:func:`model.gap.pipeline.structural.equivalent_keys`), ordered by their free-run
    log-odds (each channel weighed by its own dof, which the closure's ranking is not).
    A near tie when both are accepted on both scores, the free run prefers one by less
    than ``rules.contender_log_odds`` and the short simulations prefer the other. When
    they do so by less than that threshold too and one has fewer parameters, that one is
    taken (parsimony: the two scores conflict and neither has evidence for the extra
    parameter; a swing drag and the Stribeck hump with the joint's Coulomb level lowered
    are close to one model there, and in the four such ties of matrix seeds 47, 71 and 73,
    all swing drags, the short simulations' preference of 1.9-3.7 nats pointed either
    way); otherwise the short simulations decide when they prefer the other by more than
    the free run prefers the first. Returns {"free_run": that log-odds (>= 0), "short":
    the short one of the same order (< 0), "threshold", "winner", "over"
    (effect@location), "rule": "short" or "parsimony", "params": the winner's and the
    other's parameter counts, "free_run_leader"}; None for no near tie, or one the free
    run's leader wins on the short simulations' rule."""
    ranked = _ranked(evaluated, "free_run")
    rest = [kv for kv in ranked[1:] if kv[0] not in equivalent_keys(config, ranked[0][0])]
    if not rest:
        return None
    pair = [ranked[0], rest[0]]

    def pair_lo(by):
        return log_odds(pair[0][1].energy_by(by), pair[1][1].energy_by(by), gap.dof_by(by))

    if pair_lo("free_run") < 0:
        pair.reverse()
    lo = {by: pair_lo(by) for by in ("free_run", "short")}
    accepted = all(_passes(rules, s, by) for _, s in pair for by in ("free_run", "short"))
    # the two scores prefer different candidates, the free run by less than the threshold
    if not (accepted and lo["free_run"] < rules.contender_log_odds and lo["short"] < 0):
        return None
    counts = [len(CATALOGUE[k[0]].params) for k, _ in pair]
    if -lo["short"] < rules.contender_log_odds and counts[0] != counts[1]:
        rule, won = "parsimony", int(counts[1] < counts[0])
    elif -lo["short"] > lo["free_run"]:
        rule, won = "short", 1
    else:
        return None
    return {"free_run": round(lo["free_run"], 3), "short": round(lo["short"], 3),
            "threshold": rules.contender_log_odds, "winner": _label(pair[won][0]),
            "over": _label(pair[1 - won][0]), "rule": rule,
            "params": [counts[won], counts[1 - won]], "free_run_leader": _label(pair[0][0])}


def _tie_ranked(evaluated: dict[Key, Scored], tie: dict) -> list[tuple[Key, Scored]]:
    """The candidates after a near tie: its winner, the candidate it beat, then the rest
    in the free run's order."""
    first = [next(kv for kv in evaluated.items() if _label(kv[0]) == tie[k])
             for k in ("winner", "over")]
    return first + [kv for kv in _ranked(evaluated, "free_run") if kv not in first]


def _decided_label(by: str, tie: dict | None = None) -> str:
    """The verdict's ``decided_by``: which validation score decided, and why."""
    if tie is not None and tie.get("rule") == "parsimony":
        lead = tie["free_run_leader"]
        other = tie["over"] if lead == tie["winner"] else tie["winner"]
        return (f"parsimony: free-run simulation prefers {lead} by {tie['free_run']:.1f} "
                f"and short simulations from measured states prefer {other} by "
                f"{-tie['short']:.1f}, both under {tie['threshold']:g}, and {tie['winner']} "
                f"has fewer parameters ({tie['params'][0]} against {tie['params'][1]})")
    if by == "free_run":
        return "free-run simulation of the validation trials"
    why = ("no candidate passed on free-run simulation" if tie is None else
           f"free-run simulation could not rank {tie['winner']} and {tie['over']} apart "
           f"(log-odds {tie['free_run']:.1f} for {tie['over']}, under "
           f"{tie['threshold']:g}) and these prefer {tie['winner']} by {-tie['short']:.1f}")
    return (f"short simulations ({SEGMENT_S:g} s) from measured states over the validation "
            f"trials: {why}")


def _effects_at(params: ParamSet, key: Key) -> list:
    return [e for e in params.effects if (e.name, e.location) == key]


def _contenders(run: Run, gap: Residuals, evaluated: dict[Key, Scored], by: str) -> list:
    """The leader and the candidates the validation data cannot yet rank below it (log-odds
    under ``rules.contender_log_odds`` on the free run or on the short simulations), at
    most ``rules.refine_contenders`` in all, and the leader's exact twin
    (:mod:`model.gap.pipeline.structural`) when it gains too: each is refined, so the leader's
    refinement (every baseline parameter free) does not decide a near tie by itself."""
    ranked = _ranked(evaluated, by)
    lead = ranked[0][1]
    twins = equivalent_keys(run.config, ranked[0][0])  # the same model within the bounds

    def close_on(v, score):
        return (log_odds(lead.energy_by(score), v.energy_by(score), gap.dof_by(score))
                < run.rules.contender_log_odds)

    gaining = [(k, v) for k, v in ranked[1:] if v.gain_by(by) >= run.rules.accept_gain]
    rivals = [(k, v) for k, v in gaining if k not in twins
              and (close_on(v, "free_run") or close_on(v, "short"))]
    # an exactly equivalent entry is the same model only while its equivalent values lie
    # within the bounds (model.gap.pipeline.structural.equivalent); beyond them (a large encoder
    # offset moving theta_s past its bound) it is another model, whose shortfall may be
    # its own refit's: refined beside the leader, outside the contenders' count (seed-79
    # case 93: a swing encoder offset of 0.075 rad in system named the pendulum's; its
    # segmented refit stopped at 0.031 and was never refined)
    twin = [kv for kv in gaining if kv[0] in twins][:1]
    return ranked[:1] + rivals[:max(run.rules.refine_contenders - 1, 0)] + twin


def _refine_leader(run: Run, data: RefitData, gap: Residuals,
                   evaluated: dict[Key, Scored], by: str = "free_run") -> Refined:
    """Refine the leader, and any close contender (:func:`_contenders`), on full-length
    simulations (as identification does after its segmented stage), every baseline
    parameter free; each replaces its segmented estimate if it closes at least as much.
    Returns the candidates and the trail entries (the leader's first)."""
    pairs = _contenders(run, gap, evaluated, by)
    run.report(0.85, "refining " + ", ".join(f"{k[0]} at {k[1]}" for k, _ in pairs)
               + " on full-length simulations")
    jobs = [RefitJob(_effects_at(v.params, k), "refine", start=v.params, segmented=False,
                     full_iterations=run.rules.refine_iterations) for k, v in pairs]
    steps: list[dict] = []
    for (key, lead), polished in zip(pairs, _evaluate(run, data, gap, jobs, "refine")):
        if polished is None:  # the refinement diverged: the segmented estimate stays
            continue
        steps.append({"step": "refine the leader on full-length simulations" if not steps
                      else "refine a close contender on full-length simulations",
                      "candidate": f"{key[0]}@{key[1]}", "score": by,
                      "closure_before": round(float(lead.score(by)), 4),
                      "closure_after": round(float(polished.score(by)), 4)})
        if polished.score(by) >= lead.score(by):
            # the record keeps the global profile the leader's refit started from
            kept = replace(polished.refit, profile=lead.refit.profile)
            evaluated = {**evaluated, key: replace(polished, refit=kept)}
    return Refined(evaluated, steps)


def _first_effect(rules: GapRules, ranked, by: str = "free_run") -> Selection:
    """Greedy forward selection, first step: the best single effect, if it gains enough."""
    if not _accepted_leader(rules, ranked, by):
        return Selection([], None)
    key, best = ranked[0]
    return Selection([key], best)


def _second_effect(run: Run, data: RefitData, gap: Residuals, first: Selection) -> SecondLook:
    """Screen again with the first effect in the model; re-identify both from the refined
    first effect and the screen's estimate of the second (straight to full length, every
    baseline parameter free); keep the pair if :func:`second_accepted`. Returns the
    selection and the trail entry (None when no second candidate)."""
    rules, (key,), best = run.rules, first.chosen, first.best
    assert best is not None  # a first effect was chosen
    run.report(0.9, "looking for a second effect")
    p1 = best.params
    second = [c for c in screen(_screen_problem(run, data, p1, "screen 2"), p1, run.pairs)
              if c.sign_ok and c.dbic > rules.screen_dbic and c.key != key
              and c.key not in equivalent_keys(run.config, key)]
    if not second:
        return SecondLook(first, None)
    c2 = max(second, key=lambda c: c.explained)
    job = RefitJob(_effects_at(p1, key) + [c2.as_effect()], "refit two effects", start=p1,
                   segmented=False, full_iterations=rules.second_iterations)
    both = _evaluate(run, data, gap, [job], "refit two effects")[0]
    if both is None:
        return SecondLook(first, {"step": "second effect", "candidate":
                                  f"{c2.effect}@{c2.location}", "diverged": True})
    step = {"step": "second effect", "candidate": f"{c2.effect}@{c2.location}",
            "closure_one": round(float(best.closure), 4),
            "closure_both": round(float(both.closure), 4),
            "share_of_the_rest": round(share_of_the_rest(best.closure, both.closure), 4)}
    if second_accepted(best, both, rules):
        return SecondLook(Selection([key, c2.key], both), step)
    return SecondLook(first, step)


def _needs_polish(rules: GapRules, base: Baseline, gap: Residuals) -> bool:
    """"unexplained" is only said of a gap a converged baseline leaves: an identified
    baseline's iterations were capped, so it is refined before the verdict."""
    return (gap.significant and bool(base.free) and base.info["method"] is not None
            and rules.polish_iterations > 0)


def _polish_baseline(run: Run, base: Baseline, train) -> Polished:
    """Refine the identified baseline on full-length simulations and redo "where"."""
    run.report(0.93, "refining the baseline no chosen effect explains")
    options = IdentifyOptions(method="full", max_iterations=run.rules.polish_iterations,
                              final_jacobian=False)
    res = identify(run.config, list(train), options, init=base.params, cancel=run.cancel)
    gap = _where(run, res.params)
    info = {**base.info, "method": base.info["method"] + " + refined on full-length "
            "simulations (no effect was accepted on the identified one)", "warnings": res.warnings}
    return Polished(Baseline(res.params, base.free, info), gap)


def _needs_discovery(rules: GapRules, gap: Residuals, sel: Selection, by: str) -> bool:
    """Discovery runs always, never, or (``auto``) on a significant gap no accepted effect
    closes or one the accepted effect leaves more than ``1 - rules.discover_below`` of."""
    if rules.discover != "auto":
        return rules.discover == "always"
    if not sel.chosen:
        return gap.significant
    assert sel.best is not None  # chosen effects come with their model
    return gap.significant and sel.best.score(by) < rules.discover_below


def _verdict(rules: GapRules, sel: Selection, ranked, gap: Residuals, by: str) -> dict:
    """The chosen effects, ``none`` without a significant gap, else ``unexplained``."""
    if sel.chosen:
        assert sel.best is not None  # chosen effects come with their model
        base = gap.channel_energy if by == "free_run" else gap.short_energy
        twins = {o for k in sel.chosen for o in equivalent_keys(gap.where["config"], k)}
        # a gap Where or the energy test does not find significant (only the held-out
        # test did) is too small for its closure to mean much
        return effect_verdict(sel.chosen, sel.best, ranked, by, gap.dof_by(by),
                              small_gap=not (gap.where["significant"] and gap.significant),
                              baseline_energy=base,
                              not_rivals=twins)
    if not gap.significant:
        return no_gap_verdict(gap.where, gap.energy, gap.floor, rules)
    return unexplained_verdict(ranked, by)


def _document(run: Run, base: Baseline, gap: Residuals, best: Scored | None, candidates,
              verdict, trail, timings) -> dict:
    """The JSON-ready report (keys in the order the report pages and the API expect)."""
    fit_after = best.fit if best else dict(gap.fit_before)
    after = best.energy if best else gap.channel_energy
    return {
        "config": run.config,
        "baseline": {**base.info, "params": base.params.to_dict()},
        "augmented": best.params.to_dict() if best else None,
        "where": gap.where,
        "candidates": candidates,
        "verdict": verdict,
        "shrink": shrink_entry(gap.fit_before, fit_after, gap.fit_ceiling,
                               run.trials.channels, gap.significant, gap.channel_energy,
                               after, gap.gap_channels),
        "decision": asdict(run.rules),
        "trail": trail,
        "timings": {k: round(v, 2) for k, v in timings.items()},
    }
