"""Sim-to-real gap diagnosis: where the model misses, which effect causes it, how far it shrinks.

:func:`diagnose` takes training trials (to fit anything), validation trials (never fitted,
only scored) and optionally a baseline parameter set (otherwise it identifies one on the
training trials with :func:`model.identification.fit.identify`), and returns a
:class:`~model.gap.pipeline.stages.GapResult` whose ``document`` is a JSON-ready report:

- ``where``: the baseline residual split by channel, frequency band, motion regime and time
  window, against the noise floor (:mod:`model.gap.pipeline.where`,
  :mod:`model.gap.pipeline.floor`), and the stability test of the joints' dissipative
  parameters per time window (``where.stability``, :mod:`model.gap.pipeline.stability`);
- ``candidates``: every catalogue effect at every location of the configuration, screened
  against the training residual (:mod:`model.gap.pipeline.screen`), the leaders
  re-identified on the training trials (:mod:`model.gap.pipeline.refit`) and scored on the
  validation trials (:mod:`model.gap.pipeline.scores`);
- ``verdict``: the effect (or effects) the data demand, ``none`` when the baseline is within
  the noise, or ``unexplained`` when a significant gap remains that no effect closes
  (:mod:`model.gap.pipeline.verdict`); ``matched_test`` holds the held-out
  likelihood-ratio tests (free run and short simulations) that can find a gap the energy
  test misses (:mod:`model.gap.pipeline.matched`), and a ``none`` lists under
  ``cannot_exclude`` the effects the baseline's own parameters reproduce exactly
  (:mod:`model.gap.pipeline.structural`);
- ``shrink``: validation fit per channel before, after and at the noise-limited ceiling,
  and the share of the gap closed;
- ``decision``: the :class:`~model.gap.pipeline.rules.GapRules` used; ``trail``: the
  decision steps taken after the screen, with their numbers; ``timings``: seconds per stage;
- ``discovery``, when it ran: the missing force found beyond the catalogue
  (:mod:`model.gap.discovery`).

The stages, in order, and the modules that hold them: the baseline and its residuals
(:mod:`~model.gap.pipeline.baseline`), the screen and the re-identification of its leaders
(:mod:`~model.gap.pipeline.candidates`), the leader's refinement, the deciding basis, the
first and second effect and their acceptance (:mod:`~model.gap.pipeline.choice`,
:mod:`~model.gap.pipeline.leader`), the refinement of a baseline no effect explains (then,
if the gap remains, blind refits of the candidates whose profile lowers the cost most:
:mod:`~model.gap.pipeline.polish`), a chosen effect checked against a baseline restarted
without it, the verdict (:mod:`~model.gap.pipeline.verdict`), discovery, and the document
(:mod:`~model.gap.pipeline.document`). The values they hand each other are in
:mod:`~model.gap.pipeline.stages`; the thresholds and the tests they decide with in
:mod:`~model.gap.pipeline.rules`.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Callable, Sequence

from ...core.params import ParamSet, initial_params
from ...data.starts import START_KEY, with_start_window
from ...data.trials import Trial
from ...runtime.cancel import check_cancel
from ...runtime.executor import LocalExecutor
from ..discovery.stage import discovery_line, run_discovery
from .baseline import identify_baseline, residuals_of, restarted, within_upper_floor
from .candidates import reidentify_leaders, screen_catalogue
from .choice import choose, remainder_significant
from .document import candidate_rows, document
from .held_out import held_out
from .hold import input_hold
from .known import known_sensors
from .matched import matched_test
from .polish import after_polish, matched_leader
from .request import Run, check_request, reporter, timed, trial_set
from .rules import GapRules, closes, matched_only, needs_discovery, needs_polish
from .split import Split, split_validation
from .stages import Baseline, Choice, GapResult, Residuals, Screened, Selection
from .verdict import annotated, decided_label, verdict

__all__ = ["diagnose"]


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
    Where every trial states the same derivative filter of a joint's velocity
    (``velocity_<joint>: derivative <f_c>``), its lag is known sensor dynamics
    (:mod:`model.gap.pipeline.known`): a ``velocity_lag`` there, held fixed, on the
    baseline (given, or on ``initial`` before the identification) and so on every candidate,
    and not screened; the report's ``baseline.known_sensors`` lists it.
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
    pairs = check_request(config, train, validation, effects)
    # start velocities over a few milliseconds (model.data.starts), unless a trial says
    train, validation = ([t if START_KEY in (t.metadata or {}) else with_start_window(t)
                          for t in ts] for ts in (train, validation))
    # the sensor dynamics every trial states are known: on every model, never a candidate
    known = known_sensors(config, [*train, *validation])
    pairs = known.screened(pairs)
    if baseline is not None and baseline.config == config:
        baseline, known = known.refined(train, known.applied(baseline))
    elif baseline is None and known.effects:  # each lag within what its cutoff leaves open
        initial, known = known.refined(
            train, known.applied(initial if initial is not None else initial_params(config)))
    report = reporter(progress)
    with timed(timings, "baseline_s"):
        base = identify_baseline(config, train, baseline, rules, report, cancel, initial)
    check_cancel(cancel)
    with timed(timings, "hold_s"):
        report(0.41, "baseline: torque columns held or sampled")
        hold = input_hold(config, train, base, rules, cancel)
    base, train = hold.base, hold.trials(train)
    split = split_validation(hold.trials(validation), rules.report_share)
    with timed(timings, "where_s"):
        report(0.42, "residuals and noise floor")
        run = Run(config, rules, seed, trial_set(config, train, split.selection), pairs,
                  report, cancel, executor or LocalExecutor())
        gap = residuals_of(run, base.params)
    with timed(timings, "screen_s"):
        screened = screen_catalogue(run, base, gap, train)
    with timed(timings, "refit_s"):
        evaluated = reidentify_leaders(run, screened.data, gap, screened.candidates, trail)
    lm = {c.key: c.lm for c in screened.candidates}
    chosen = choose(run, screened.data, gap, evaluated, trail, timings, lm)
    log = (trail, timings, lm)
    base, gap, chosen = _polished(run, base, gap, screened, chosen, train, log)
    base, gap, chosen = _restart_checked(run, base, gap, chosen, log)
    with timed(timings, "upper_floor_s"):
        gap = within_upper_floor(run, base, gap, bool(chosen.selection.chosen))
    result = _result(run, base, gap, screened, chosen, split, (trail, timings, t_start))
    known.report(result.document["baseline"])
    result.document["baseline"]["input_hold"] = hold.row
    return result


def _polished(run: Run, base: Baseline, gap: Residuals, screened: Screened, chosen: Choice,
              train, log) -> tuple[Baseline, Residuals, Choice]:
    """With no effect chosen, the baseline refined (:func:`~model.gap.pipeline.polish.
    after_polish`) when it leaves a significant gap or only the held-out test faults it;
    in the second case the leader that test still prefers taken."""
    rules, trail = run.rules, log[0]
    only = not chosen.selection.chosen and matched_only(rules, base, gap, chosen)
    if only or (not chosen.selection.chosen and needs_polish(rules, base, gap)):
        base, gap, chosen = after_polish(run, base, gap, screened, chosen, train, log)
        if only:
            chosen = matched_leader(rules, gap, chosen, trail)
    return base, gap, chosen


def _restart_checked(run: Run, base: Baseline, gap: Residuals, chosen: Choice,
                     log) -> tuple[Baseline, Residuals, Choice]:
    """A chosen effect on an identified baseline, checked against the baseline restarted
    without it (:func:`~model.gap.pipeline.baseline.restarted`): when that baseline fits
    within the noise it replaces the first, and the effect stays only if the held-out
    test still prefers it to the restarted baseline."""
    trail, timings, lm = log
    sel = chosen.selection
    if not (sel.chosen and gap.significant and base.info["method"] is not None):
        return base, gap, chosen
    restart = restarted(run, base, gap, sel, trail, timings)
    if restart is None:
        return base, gap, chosen
    base, gap = restart
    matched = matched_test(run.rules, gap, chosen.ranked, lm)
    assert sel.best is not None  # chosen effects come with their model
    keep = matched["significant"] and closes(run.rules, gap, sel.best, chosen.by, matched)
    chosen = replace(chosen, matched=matched, selection=sel if keep else Selection([], None))
    trail[-1]["effect_kept"] = bool(keep)  # by the held-out test against it
    return base, gap, chosen


def _result(run: Run, base: Baseline, gap: Residuals, screened: Screened, chosen: Choice,
            split: Split, log) -> GapResult:
    """The verdict, discovery when it is needed, the held-out figure and the report."""
    trail, timings, t_start = log
    by, sel = chosen.by, chosen.selection
    found = None
    decided = annotated({**verdict(run.rules, sel, chosen.ranked, gap, by),
                         "decided_by": decided_label(by, chosen.tie),
                         "matched_test": chosen.matched}, run.config, base)
    rival = competing(run.rules, gap, sel, by)
    if rival or needs_discovery(run.rules, gap, sel, by):
        with timed(timings, "discovery_s"):
            # from the baseline, beside any accepted effect: a rival to it, and the two
            # judged on the report part, which neither was chosen on
            found = run_discovery(run, screened.data, base.params, gap, screened.candidates,
                                  by)
        decided["discovery"] = discovery_line(found)
    with timed(timings, "held_out_s"):
        run.report(0.97, "the held-out figure on the report parts")
        models = [("+".join(k.label for k in sel.chosen[:i + 1]), m.params)
                  for i, m in enumerate(sel.models())]
        report_fig = held_out(run.config, split.report, run.trials.channels, base.params,
                              models, run.seed)
        if sel.chosen and found is not None and found.get("found"):
            duel = rival_on_report(run, split, base, found, report_fig)
            decided["rival_found_force"] = duel
            if duel["beats_catalogue"]:
                decided = {**decided, "effect": "unexplained", "location": None, "effects": [],
                           "closest": [k.label for k in sel.chosen],
                           "reason": "a force found beyond the catalogue closes clearly more "
                                     "of the gap on the report part than the catalogue's "
                                     "best (their intervals do not overlap)"}
    timings["total_s"] = time.perf_counter() - t_start
    run.report(1.0, "done")
    best = sel.best
    doc = document(run, base, gap, best, candidate_rows(screened.candidates, chosen.evaluated,
                                                        by), decided, trail, timings)
    doc["shrink"]["part"] = "selection" if split.report else "whole validation trials"
    doc["split"] = split.info
    doc["held_out"] = report_fig
    if found is not None:
        doc["discovery"] = found
    return GapResult(doc, run.trials.named, gap.sims, best.sims if best else {}, gap.floors)


def competing(rules: GapRules, gap: Residuals, sel: Selection, by) -> bool:
    """Whether discovery runs as a rival to the accepted effects because they leave a
    remainder significant against the floor (``rules.discover`` "auto"; it runs anyway
    when they close less than ``rules.discover_below``, :func:`~model.gap.pipeline.rules.
    needs_discovery`)."""
    if rules.discover != "auto" or not sel.chosen or not gap.significant:
        return False
    assert sel.best is not None
    return remainder_significant(rules, gap, sel.best.free_run)


def rival_on_report(run: Run, split: Split, base: Baseline, found: dict, report_fig) -> dict:
    """The found force against the catalogue's best on the report part: each one's
    closure and interval; the force beats the catalogue when its interval lies wholly
    above the catalogue model's."""
    model = ParamSet.from_dict(found["params"])
    fig = held_out(run.config, split.report, run.trials.channels, base.params,
                   [("found force", model)], run.seed)
    cat = (report_fig or {}).get("closure_interval_pct")
    own = (fig or {}).get("closure_interval_pct")
    beats = bool(cat and own and own[0] > cat[1])
    return {"formula": found.get("formula"), "joint": found.get("joint"),
            "closure_pct": (fig or {}).get("closure_pct"), "closure_interval_pct": own,
            "catalogue_closure_pct": (report_fig or {}).get("closure_pct"),
            "catalogue_closure_interval_pct": cat, "beats_catalogue": beats}
