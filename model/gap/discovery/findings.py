"""What a discovery reports: the term set taken, its errors, its closest catalogue effect.

Steps 3 and 4 of discovery (:mod:`model.gap.discovery`):

3. **Re-identification.** The leading term sets (:func:`model.gap.discovery.signatures.
   term_sets`) are re-identified by output error with their joint's baseline parameters on
   the training trials (:func:`jobs_for`, :func:`model.gap.pipeline.refit.refit`, executor
   tasks) and scored on the validation trials only. A set with more terms is taken over a
   smaller one only if it closes :data:`PARSIMONY` more of the gap (:func:`choose`). The
   chosen set is refined at full length (:func:`refined_job`); its coefficients' standard
   errors are the robust (segment batch-means) sandwich at the estimate (:func:`stderrs`).
4. **Closest catalogue effect.** The cosine between the found force's signature and each
   screened catalogue candidate's, the largest named when it is at least :data:`CLOSE`
   (:func:`closest_effect`); :func:`alternatives` lists the library terms that could as
   well have written the found force.

:func:`report_entry` is the report's ``discovery`` entry; the verdict is left as it was.
"""

from __future__ import annotations

import numpy as np

from ...core.effects import Effect
from ...core.params import ParamSet
from ...core.terms import KINDS, Term
from ...identification.residuals import ResidualProblem
from ..pipeline.refit import RefitData, RefitJob
from ..pipeline.screen import JOINT_PARAMS, SCREEN, Candidate
from ..pipeline.stages import Basis, Scored
from .signatures import Signatures, wald

__all__ = ["PARSIMONY", "CLOSE", "ALTERNATIVE_R2", "jobs_for", "refined_job", "choose",
           "alternatives", "stderrs", "closest_effect", "refusal", "report_entry", "not_found"]

#: a set with more terms must close this much more of the validation gap than a smaller one
PARSIMONY = 0.05
#: a catalogue effect whose signature has at least this |cosine| with the found force's is
#: named as the closest
CLOSE = 0.9


def _terms(joint: str, pairs, steps: dict) -> tuple[Term, ...]:
    """Terms from (kind, coefficient per unit step) pairs: the signatures are per unit of
    coefficient, so the coefficients are already in the term's units."""
    return tuple(Term(joint, kind, float(c)) for kind, c in pairs if c != 0)


def choose(scored: list, by: Basis) -> int | None:
    """The index of the set taken: the best deciding closure, a larger set only when it
    closes PARSIMONY more than the best smaller one."""
    best = None
    for i, (terms, s) in enumerate(scored):
        if s is None:
            continue
        if best is None:
            best = i
            continue
        bt, bs = scored[best]
        gain = s.on(by).closure - bs.on(by).closure
        if (len(terms) > len(bt) and gain >= PARSIMONY) or (len(terms) <= len(bt) and gain > 0):
            best = i
    return best


#: a library term whose projected signature the found terms' span explains to this share
#: (R^2) is an alternative way to write the found force on these data
ALTERNATIVE_R2 = 0.9


def alternatives(sig: Signatures, terms) -> list[dict]:
    """The library terms on the found force's joint that the found terms' signatures
    reproduce (R^2 of each term's projected signature on their span at least
    :data:`ALTERNATIVE_R2`), best first: on these data the found force could as well have
    been written with them (near-collinear shapes such as |tau_s| sign(omega), |tau_g|
    sign(omega) and |theta| sign(omega)); at most five."""
    idx = {k: i for i, k in enumerate(sig.keys)}
    cols = [idx[(t.joint, t.kind)] for t in terms if (t.joint, t.kind) in idx]
    if not cols:
        return []
    Q, _ = np.linalg.qr(sig.S[:, cols])
    joint = terms[0].joint
    out = []
    for i, (j, kind) in enumerate(sig.keys):
        if j != joint or i in cols:
            continue
        s = sig.S[:, i]
        ss = float(s @ s)
        proj = Q.T @ s
        r2 = float(proj @ proj) / ss if ss > 0 else 0.0
        if r2 >= ALTERNATIVE_R2:
            out.append({"kind": kind, "expression": KINDS[kind].expression(j),
                        "r2": round(r2, 4)})
    return sorted(out, key=lambda r: -r["r2"])[:5]


def stderrs(config: str, params: ParamSet, data: RefitData, cancel=None) -> dict:
    """Term name -> robust standard error of its coefficient at ``params`` (segment
    batch-means sandwich of the noise-weighted segmented residual on the training trials),
    with the terms' joints' baseline parameters free too (the refit's own freedom)."""
    names = [t.name for t in params.terms]
    joint = [n for t in params.terms for n in JOINT_PARAMS[t.joint] if n in data.base_free]
    free = names + list(dict.fromkeys(joint))
    problem = ResidualProblem.from_options(config, params, free, data.train,
                                           data.screen_weights or data.weights, data.options,
                                           regularised=False, cancel=cancel,
                                           label="discovery stderr")
    z = problem.z_init
    J, r = problem.jac(z), problem.fun(z)
    fit = wald(J, r, problem.segment_index(), int(problem.segment_index().max()) + 1)
    if fit is None:
        return {n: None for n in names}
    sd = np.sqrt(np.maximum(np.diag(fit[1]), 0.0)) * problem.scale
    return {n: float(s) if np.isfinite(s) else None for n, s in zip(names, sd[:len(names)])}


def closest_effect(sig: Signatures, problem: ResidualProblem, base: ParamSet,
                   found: tuple[Term, ...], screened: list[Candidate]) -> dict | None:
    """The screened catalogue candidate whose projected signature is most nearly parallel
    to the found force's (its terms' signatures with the found coefficients)."""
    idx = {k: i for i, k in enumerate(sig.keys)}
    f = np.zeros(sig.S.shape[0])
    for t in found:
        i = idx.get((t.joint, t.kind))
        if i is not None:
            f += t.coefficient * sig.S[:, i]
    nf = float(np.linalg.norm(f))
    present = {(e.name, e.location) for e in base.effects}
    cands = [c for c in screened if c.key not in present]
    if not nf > 0 or not cands:
        return None
    psets = []
    for c in cands:
        amp, h, _ = SCREEN[c.effect]
        shape = {k: v for k, v in c.params.items() if k != amp}
        psets.append(base.replace(effects=[*base.effects, Effect(c.effect, c.location,
                                                                  {amp: h, **shape})]))
    rows = []
    for c, rs in zip(cands, problem.residuals_for(psets)):
        s = sig.lin.project_out((rs - sig.lin.r0) / SCREEN[c.effect][1])
        ns = float(np.linalg.norm(s))
        if ns > 0 and np.all(np.isfinite(s)):
            rows.append((abs(float(f @ s)) / (nf * ns), c))
    if not rows:
        return None
    cos, c = max(rows, key=lambda x: x[0])
    return {"effect": c.effect, "location": c.location, "cosine": round(cos, 3),
            "close": bool(cos >= CLOSE)}


def refusal(s: Scored, by: Basis, significant: bool, accept: float) -> str | None:
    """Why the best term set is not a finding (None: it is): no significant gap to explain,
    or it closes less than ``accept`` of it on the validation trials."""
    if not significant:
        return ("the validation gap is not significant: there is nothing for a force to "
                "explain (the best term set is reported under 'best')")
    if s.on(by).closure < accept:
        return (f"the best term set closes only {100 * s.on(by).closure:.1f} % of the validation "
                f"gap, below the {100 * accept:.0f} % an effect must close (it is reported "
                f"under 'best')")
    return None


def report_entry(joint: str, chosen, stderr: dict, closest, by: Basis, path: dict,
                 tried: list, reason: str | None = None) -> dict:
    """The report's ``discovery``: the joint, the terms with coefficients and standard
    errors, the closures and validation fits, the closest catalogue effect and the path;
    with a ``reason``, the same numbers as the refused ``best`` set."""
    terms, s = chosen
    entry = _entry(joint, s, stderr, closest, by)
    if reason is not None:
        return {"found": False, "reason": reason, "best": entry, "path": path, "tried": tried}
    return {"found": True, **entry, "path": path, "tried": tried}


def _entry(joint: str, s: Scored, stderr: dict, closest, by: Basis) -> dict:
    return {
        "joint": joint,
        "terms": [{"kind": t.kind, "expression": t.expression, "coefficient": t.coefficient,
                   "stderr": stderr.get(t.name)} for t in s.params.terms],
        "formula": " + ".join(f"{t.coefficient:.4g}*{t.expression}" for t in s.params.terms),
        "closure_pct": 100.0 * s.on(by).closure,
        "closure_free_run_pct": 100.0 * s.free_run.closure,
        "closure_short_pct": 100.0 * s.short.closure,
        "closure_per_channel_pct": {c: None if v is None else 100.0 * v
                                    for c, v in s.channel_closure.items()},
        "validation_fit": dict(s.fit),
        "decided_by": by,
        "closest_effect": closest,
        "params": s.params.to_dict(),
    }


def not_found(reason: str, path: dict | None = None, tried: list | None = None) -> dict:
    return {"found": False, "reason": reason, "path": path or {}, "tried": tried or []}


def jobs_for(sets, steps: dict, start: ParamSet, label: str = "discovery") -> list:
    """The refit jobs of the term sets (from ``start``, the baseline)."""
    return [RefitJob([], f"{label} {j}: " + " + ".join(k for k, _ in pairs), start=start,
                     terms=_terms(j, pairs, steps)) for j, pairs in sets]


def refined_job(terms: tuple, start: ParamSet, iterations: int) -> RefitJob:
    """The chosen set's full-length refinement from its refit (all baseline parameters
    free, as the leader's refinement)."""
    return RefitJob([], "discovery refinement", start=start, segmented=False,
                    full_iterations=iterations, terms=terms)
