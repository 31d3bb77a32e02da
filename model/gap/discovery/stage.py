"""The discovery stage of a diagnosis: from the baseline's residual to the report's ``discovery``.

:func:`run_discovery` runs discovery's steps with the diagnosis' own machinery (its screen
problem and its evaluation of re-identified models on the validation trials,
:mod:`model.gap.pipeline.candidates`): signatures and paths
(:mod:`model.gap.discovery.signatures`), the term sets re-identified one at a time, smallest
first, stopping once one closes all but :data:`model.gap.discovery.findings.PARSIMONY` of
the gap (no larger set could then pay for itself), the chosen set refined at full length
unless it already does, its standard errors, closest catalogue effect, alternatives
(:mod:`model.gap.discovery.findings`) and the force check
(:mod:`model.gap.discovery.force_check`).
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import replace

from ...core.params import ParamSet
from ..pipeline.candidates import evaluate, screen_problem
from ..pipeline.refit import RefitData, RefitJob
from ..pipeline.request import Run
from ..pipeline.screen import Candidate
from ..pipeline.stages import Basis, Residuals, Scored
from . import findings
from .force_check import force_check
from .signatures import discover, term_sets

__all__ = ["run_discovery", "discovery_line"]


@contextmanager
def _timed(clock: dict, name: str):
    t0 = time.perf_counter()
    try:
        yield
    finally:
        clock[name] = clock.get(name, 0.0) + time.perf_counter() - t0


def _refit_sets(run: Run, data: RefitData, gap: Residuals, jobs: list[RefitJob],
                by: Basis) -> list[tuple[tuple, Scored | None]]:
    """(terms, Scored or None) of each job in order, evaluated one at a time until one
    closes at least 1 - PARSIMONY of the gap (the rest are not run: None for them)."""
    capped = replace(data, options=replace(data.options,
                                           max_iterations=run.rules.discovery_iterations))
    out: list[tuple[tuple, Scored | None]] = []
    for job in jobs:
        if any(s is not None and s.on(by).closure >= 1.0 - findings.PARSIMONY for _, s in out):
            break
        scored = evaluate(run, capped, gap, [job], f"re-identifying {job.label}")[0]
        out.append((job.terms, scored))
    return out


def _refined(run: Run, data: RefitData, gap: Residuals, s: Scored, by: Basis,
             clock: dict) -> Scored:
    """The chosen set refined at full length, unless it already closes all but PARSIMONY
    of the gap (the refinement kept only if it closes at least as much)."""
    if s.on(by).closure >= 1.0 - findings.PARSIMONY:
        return s
    job = findings.refined_job(s.params.terms, s.params, run.rules.discovery_refine)
    with _timed(clock, "refine_s"):
        refined = evaluate(run, data, gap, [job], "refining the found force")[0]
    return refined if refined is not None and refined.on(by).closure >= s.on(by).closure else s


def run_discovery(run: Run, data: RefitData, base_params: ParamSet, gap: Residuals,
                  screened: list[Candidate], by: Basis) -> dict:
    """The report's ``discovery`` entry (see the module docstring): around
    ``base_params`` (``data``'s baseline), the screened catalogue ``screened`` for the
    closest effect, closures on basis ``by``."""
    run.report(0.95, "looking for the missing force beyond the catalogue")
    clock: dict = {}
    problem = screen_problem(run, data, base_params, "discovery")
    sims = [(gap.sims[k], run.trials.named[k]) for k, role in run.trials.role_of.items()
            if role == "train"]
    with _timed(clock, "signatures_s"):
        sig, paths = discover(problem, base_params, sims, run.rules.screen_dbic)
    sets = term_sets(sig, paths, run.rules.screen_dbic)
    if not sets:
        return findings.not_found("no library term passes the screen's threshold", paths)
    jobs = findings.jobs_for(sets, sig.steps, base_params)
    with _timed(clock, "refits_s"):
        scored = _refit_sets(run, data, gap, jobs, by)
    tried = [{"joint": j, "terms": [t.kind for t in terms],
              "closure_pct": None if s is None else 100.0 * s.on(by).closure}
             for (j, _), (terms, s) in zip(sets, scored)]
    pick = findings.choose(scored, by)
    if pick is None:
        return findings.not_found("every re-identified term set diverged", paths, tried)
    joint, (terms, s) = sets[pick][0], scored[pick]
    assert s is not None  # choose picks a set that was scored
    s = _refined(run, data, gap, s, by, clock)
    with _timed(clock, "stderr_s"):
        stderr = findings.stderrs(run.config, s.params, data, run.cancel)
    with _timed(clock, "closest_s"):
        closest = findings.closest_effect(sig, problem, base_params, s.params.terms, screened)
    reason = findings.refusal(s, by, gap.significant, run.rules.accept_closure)
    entry = findings.report_entry(joint, (terms, s), stderr, closest, by, paths, tried, reason)
    body = entry if reason is None else entry["best"]
    body["alternatives"] = findings.alternatives(sig, s.params.terms)
    name, vtrial = next(iter(run.trials.validation.items()))
    with _timed(clock, "force_check_s"):
        body["force_check"] = force_check(run.config, s.params, vtrial, joint, name)
    # the closures are of the baseline's gap by the whole model: any accepted effect in it
    # (discovery then looks for what that effect leaves) counts too
    return {**entry, "with_effects": [e.to_dict() for e in base_params.effects],
            "timings": {k: round(v, 2) for k, v in clock.items()}}


def discovery_line(found: dict) -> dict:
    """The verdict's summary of the discovery: what was found, how much it closes."""
    if not found.get("found"):
        return {"found": False, "reason": found.get("reason")}
    close = found.get("closest_effect") or {}
    return {"found": True, "joint": found["joint"], "formula": found["formula"],
            "closure_pct": round(found["closure_pct"], 1),
            "closest_effect": close.get("effect") if close.get("close") else None}
