"""The discovery stage of a diagnosis: from the baseline's residual to the report's ``discovery``.

:func:`run_discovery` runs :mod:`model.gap.discovery`'s steps with the diagnosis' own
machinery (its screen problem and its evaluation of re-identified models on the validation
trials, passed in): signatures and paths, the term sets re-identified one at a time, smallest
first, stopping once one closes all but :data:`model.gap.discovery.signatures.PARSIMONY` of
the gap (no larger set could then pay for itself), the chosen set refined at full length unless it
already does, its standard errors, closest catalogue effect, alternatives and the force check.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import replace
from typing import TYPE_CHECKING, Callable

from . import signatures as discovery
from .force_check import force_check

if TYPE_CHECKING:
    from ..pipeline.verdict import Scored

__all__ = ["run_discovery", "discovery_line"]


@contextmanager
def _timed(clock: dict, name: str):
    t0 = time.perf_counter()
    try:
        yield
    finally:
        clock[name] = clock.get(name, 0.0) + time.perf_counter() - t0


def _refit_sets(run, data, gap, jobs, by: str, evaluate: Callable) -> list:
    """(terms, Scored or None) of each job in order, evaluated one at a time until one
    closes at least 1 - PARSIMONY of the gap (the rest are not run: None for them)."""
    capped = replace(data, options=replace(data.options,
                                           max_iterations=run.rules.discovery_iterations))
    out: list[tuple[tuple, Scored | None]] = []
    for job in jobs:
        if any(s is not None and s.score(by) >= 1.0 - discovery.PARSIMONY for _, s in out):
            break
        scored = evaluate(run, capped, gap, [job], f"re-identifying {job.label}")[0]
        out.append((job.terms, scored))
    return out


def run_discovery(run, data, base_params, gap, screened, by: str, *, evaluate: Callable,
                  screen_problem: Callable) -> dict:
    """The report's ``discovery`` entry (see the module docstring). ``evaluate(run, data,
    gap, jobs, message)`` re-identifies and scores refit jobs; ``screen_problem(run, data,
    params, label)`` is the noise-weighted segmented problem the screen linearises."""
    run.report(0.95, "looking for the missing force beyond the catalogue")
    clock: dict = {}
    rules = run.rules
    problem = screen_problem(run, data, base_params, "discovery")
    sims = [(gap.sims[k], run.trials.named[k]) for k, role in run.trials.role_of.items()
            if role == "train"]
    with _timed(clock, "signatures_s"):
        sig, paths = discovery.discover(problem, base_params, sims, rules.screen_dbic)
    sets = discovery.term_sets(sig, paths, rules.screen_dbic)
    if not sets:
        return discovery.not_found("no library term passes the screen's threshold", paths)
    jobs = discovery.jobs_for(sets, sig.steps, base_params)
    with _timed(clock, "refits_s"):
        scored = _refit_sets(run, data, gap, jobs, by, evaluate)
    tried = [{"joint": j, "terms": [t.kind for t in terms],
              "closure_pct": None if s is None else 100.0 * s.score(by)}
             for (j, _), (terms, s) in zip(sets, scored)]
    pick = discovery.choose(scored, by)
    if pick is None:
        return discovery.not_found("every re-identified term set diverged", paths, tried)
    joint, (terms, s) = sets[pick][0], scored[pick]
    if s.score(by) < 1.0 - discovery.PARSIMONY:
        job = discovery.refined_job(s.params.terms, s.params, rules.discovery_refine)
        with _timed(clock, "refine_s"):
            refined = evaluate(run, data, gap, [job], "refining the found force")[0]
        if refined is not None and refined.score(by) >= s.score(by):
            s = refined
    with _timed(clock, "stderr_s"):
        stderr = discovery.stderrs(run.config, s.params, data, run.cancel)
    with _timed(clock, "closest_s"):
        closest = discovery.closest_effect(sig, problem, base_params, s.params.terms, screened)
    reason = discovery.refusal(s, by, gap.significant, rules.accept_closure)
    entry = discovery.report_entry(joint, (terms, s), stderr, closest, by, paths, tried, reason)
    body = entry if reason is None else entry["best"]
    body["alternatives"] = discovery.alternatives(sig, s.params.terms)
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
