"""Beyond the catalogue: discovery of the missing generalised force (docs/effects.md).

When no catalogue effect explains a significant gap (or the accepted one leaves more than a
third of it), the missing force is looked for as an extra torque on one joint, a sum of at
most :data:`MAX_SELECTED` terms of the library (:mod:`model.core.terms`):

1. **Signatures.** As the catalogue screen does (:mod:`model.gap.pipeline.screen`), each library
   term's signature is the change of the baseline's segmented output-error residual (each
   channel weighed by its own noise) per unit of its coefficient, with what the baseline's
   own parameters can absorb projected out. The step is set so that the term's torque has an
   RMS of :data:`STEP_TORQUE` along the baseline's simulation of the training trials.
2. **Selection.** Per joint, forward stepwise least squares on the signatures: at each step
   the term whose robust Wald statistic (the coefficient over its batch-means standard
   error over the segments, given the terms already in; as the chi-square value of its
   F(1, segments - terms) tail, :func:`calibrated`) is largest enters, if its information
   criterion LM - ln(segments) exceeds the screen's threshold (``rules.screen_dbic``): each
   term must pay for itself.
3. **Re-identification.** The leading term sets (the path's prefixes of the best joint, the
   other joint's path, the next single terms) are re-identified by output error with their
   joint's baseline parameters on the training trials (:func:`model.gap.pipeline.refit.refit`,
   executor tasks) and scored on the validation trials only. A set with more terms is
   taken over a smaller one only if it closes :data:`PARSIMONY` more of the gap. The chosen
   set is refined at full length; its coefficients' standard errors are the robust
   (segment batch-means) sandwich at the estimate.
4. **Closest catalogue effect.** The cosine between the found force's signature and each
   screened catalogue candidate's, the largest named when it is at least :data:`CLOSE`.

The result is the report's ``discovery`` entry; the verdict is left as it was.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...core.effects import Effect
from ...core.params import ParamSet
from ...core.terms import KINDS, Term, kinds_for
from ...identification.residuals import ResidualProblem
from ...sim.term_series import term_series
from ..pipeline.refit import RefitData, RefitJob
from ..pipeline.screen import JOINT_PARAMS, SCREEN, Candidate, _Linearised

__all__ = ["discover", "library", "select_terms", "STEP_TORQUE", "MAX_SELECTED", "PARSIMONY",
           "CLOSE"]

#: RMS torque (N m) of a term at its signature step
STEP_TORQUE = 0.01
#: at most this many terms in a found force (parsimony: each must pay for itself)
MAX_SELECTED = 3
#: term sets re-identified
REFIT_SETS = 3
#: a set with more terms must close this much more of the validation gap than a smaller one
PARSIMONY = 0.05
#: a catalogue effect whose signature has at least this |cosine| with the found force's is
#: named as the closest
CLOSE = 0.9
#: a term whose signature the baseline's parameters absorb beyond this share is left out
ABSORBED = 0.999


def library(config: str) -> list[tuple[str, str]]:
    """(joint, term kind) pairs of the discovery library in ``config``."""
    joints = {"swing": ("swing",), "pendulum": ("pendulum",),
              "system": ("swing", "pendulum")}[config]
    return [(j, k.name) for j in joints for k in kinds_for(config, j)]


@dataclass(frozen=True)
class Signatures:
    """The library's projected signatures around a baseline (columns of ``S``)."""

    keys: list  # (joint, kind) per column
    S: np.ndarray  # per unit coefficient, the baseline's parameters projected out
    steps: dict  # (joint, kind) -> the coefficient step used
    aliased: dict  # (joint, kind) -> share of the raw signature the baseline absorbs
    lin: _Linearised


def _steps(config: str, base: ParamSet, keys, sims: dict) -> dict:
    """Per term, the coefficient giving an RMS torque of STEP_TORQUE along the baseline's
    simulations (None: the term is identically zero on these trials)."""
    out = {}
    for joint, kind in keys:
        sq, n = 0.0, 0
        for res, tr in sims:
            v = term_series(config, base, joint, kind, res.outputs,
                            tau_swing=tr.get("tau_swing"), tau_gen=tr.get("tau_gen"))
            sq += float(v @ v)
            n += v.size
        rms = math.sqrt(sq / n) if n else 0.0
        out[(joint, kind)] = STEP_TORQUE / rms if rms > 1e-12 else None
    return out


def signatures(problem: ResidualProblem, base: ParamSet, steps: dict) -> Signatures:
    """Each term's projected signature on ``problem`` (segmented, around ``base``)."""
    lin = _Linearised.of(problem)
    keys = [k for k, h in steps.items() if h is not None]
    psets = [base.replace(terms=[*base.terms, Term(j, k, steps[(j, k)])]) for j, k in keys]
    sims = problem.residuals_for(psets) if psets else []
    cols, kept, aliased = [], [], {}
    for key, rs in zip(keys, sims):
        s_raw = (rs - lin.r0) / steps[key]
        s = lin.project_out(s_raw)
        raw = float(s_raw @ s_raw)
        share = 1.0 - float(s @ s) / raw if raw > 0 else 1.0
        aliased[key] = share
        if np.all(np.isfinite(s)) and raw > 0 and share < ABSORBED:
            cols.append(s)
            kept.append(key)
    S = np.column_stack(cols) if cols else np.zeros((lin.r0.size, 0))
    return Signatures(kept, S, steps, aliased, lin)


def _wald(X: np.ndarray, r: np.ndarray, seg: np.ndarray, n_seg: int):
    """Least-squares coefficients c of r + X c = e and their robust covariance (batch means
    of the scores over the segments), with the residual energy left."""
    G = X.T @ X
    try:
        Gi = np.linalg.inv(G)
    except np.linalg.LinAlgError:
        return None
    c = -Gi @ (X.T @ r)
    e = r + X @ c
    scores = np.stack([np.bincount(seg, weights=X[:, j] * e, minlength=n_seg)
                       for j in range(X.shape[1])], axis=1)
    k = X.shape[1]
    # the batch-means variance with its small-sample correction (as model.gap.pipeline.stability)
    V = Gi @ (scores.T @ scores) @ Gi * (n_seg / max(n_seg - k, 1))
    return c, V, float(e @ e)


def calibrated(lm: float, n_seg: int, k: int) -> float:
    """A batch-means Wald statistic as the chi-square(1) value of the same tail probability:
    with its variance estimated from ``n_seg`` segment scores and ``k`` coefficients fitted,
    c / sd is t-distributed with n_seg - k degrees of freedom, so LM = t^2 is F(1, n_seg - k)
    and far heavier-tailed than chi-square(1) on few segments (4 segments of a short trial
    let a library term of no effect pass a threshold of 10 at once). Unchanged for many
    segments."""
    from scipy.stats import chi2, f

    df = n_seg - k
    if df < 1:
        return 0.0
    p = float(f.sf(lm, 1, df))
    return float(chi2.isf(p, 1)) if p > 0 else float(lm)


def select_terms(sig: Signatures, joint: str, threshold: float) -> list[dict]:
    """The forward-stepwise path on ``joint``'s terms: per step the entering term, the set's
    coefficients (per unit), their robust sd, each term's LM and the entering one's dBIC."""
    lin = sig.lin
    pen = math.log(max(lin.n_seg, 2))
    cols = [i for i, k in enumerate(sig.keys) if k[0] == joint]
    chosen: list[int] = []
    path = []
    while len(chosen) < MAX_SELECTED:
        best = None
        for i in cols:
            if i in chosen:
                continue
            fit = _wald(sig.S[:, chosen + [i]], lin.r_perp, lin.seg, lin.n_seg)
            if fit is None:
                continue
            c, V, rss = fit
            lm = c[-1] ** 2 / V[-1, -1] if V[-1, -1] > 0 else 0.0
            lm = calibrated(lm, lin.n_seg, len(chosen) + 1)
            if best is None or lm > best[1]:
                best = (i, lm, c, V, rss)
        if best is None or best[1] - pen <= threshold:
            break
        i, lm, c, V, rss = best
        chosen.append(i)
        sd = np.sqrt(np.maximum(np.diag(V), 0.0))
        path.append({"terms": [sig.keys[j][1] for j in chosen], "entered": sig.keys[i][1],
                     "coefficients": [float(x) for x in c], "sd": [float(x) for x in sd],
                     "lm": float(lm), "dbic": float(lm - pen),
                     "explained": 1.0 - rss / max(float(lin.r_perp @ lin.r_perp), 1e-300)})
    return path


def _singles(sig: Signatures, joint: str) -> list[tuple[str, float, float]]:
    """(kind, coefficient, LM) of each of ``joint``'s terms alone, largest LM first."""
    out = []
    for i, (j, kind) in enumerate(sig.keys):
        if j != joint:
            continue
        fit = _wald(sig.S[:, [i]], sig.lin.r_perp, sig.lin.seg, sig.lin.n_seg)
        if fit is not None and fit[1][0, 0] > 0:
            lm = calibrated(float(fit[0][0] ** 2 / fit[1][0, 0]), sig.lin.n_seg, 1)
            out.append((kind, float(fit[0][0]), lm))
    return sorted(out, key=lambda x: -x[2])


def term_sets(sig: Signatures, paths: dict, threshold: float) -> list[tuple[str, tuple]]:
    """The (joint, ((kind, start coefficient), ...)) sets to re-identify: the best joint's
    path prefixes, the other joint's whole path, then the best joint's next single terms."""
    order = sorted((j for j in paths if paths[j]), key=lambda j: -paths[j][0]["lm"])
    sets: list[tuple[str, tuple]] = []
    if not order:
        return sets
    lead = order[0]
    for step in paths[lead]:
        sets.append((lead, tuple(zip(step["terms"], step["coefficients"]))))
    for j in order[1:]:
        last = paths[j][-1]
        sets.append((j, tuple(zip(last["terms"], last["coefficients"]))))
    pen = math.log(max(sig.lin.n_seg, 2))
    first = paths[lead][0]["entered"]
    for kind, c, lm in _singles(sig, lead):
        if len(sets) >= REFIT_SETS:
            break
        if kind != first and lm - pen > threshold:
            sets.append((lead, ((kind, c),)))
    return sets[:REFIT_SETS]


def _terms(joint: str, pairs, steps: dict) -> tuple[Term, ...]:
    """Terms from (kind, coefficient per unit step) pairs: the signatures are per unit of
    coefficient, so the coefficients are already in the term's units."""
    return tuple(Term(joint, kind, float(c)) for kind, c in pairs if c != 0)


def choose(scored: list, by: str):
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
        gain = s.score(by) - bs.score(by)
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
    fit = _wald(J, r, problem.segment_index(), int(problem.segment_index().max()) + 1)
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


def refusal(s, by: str, significant: bool, accept: float) -> str | None:
    """Why the best term set is not a finding (None: it is): no significant gap to explain,
    or it closes less than ``accept`` of it on the validation trials."""
    if not significant:
        return ("the validation gap is not significant: there is nothing for a force to "
                "explain (the best term set is reported under 'best')")
    if s.score(by) < accept:
        return (f"the best term set closes only {100 * s.score(by):.1f} % of the validation "
                f"gap, below the {100 * accept:.0f} % an effect must close (it is reported "
                f"under 'best')")
    return None


def report_entry(joint: str, chosen, stderr: dict, closest, by: str, path: dict,
                 tried: list, reason: str | None = None) -> dict:
    """The report's ``discovery``: the joint, the terms with coefficients and standard
    errors, the closures and validation fits, the closest catalogue effect and the path;
    with a ``reason``, the same numbers as the refused ``best`` set."""
    terms, s = chosen
    entry = _entry(joint, s, stderr, closest, by)
    if reason is not None:
        return {"found": False, "reason": reason, "best": entry, "path": path, "tried": tried}
    return {"found": True, **entry, "path": path, "tried": tried}


def _entry(joint: str, s, stderr: dict, closest, by: str) -> dict:
    return {
        "joint": joint,
        "terms": [{"kind": t.kind, "expression": t.expression, "coefficient": t.coefficient,
                   "stderr": stderr.get(t.name)} for t in s.params.terms],
        "formula": " + ".join(f"{t.coefficient:.4g}*{t.expression}" for t in s.params.terms),
        "closure_pct": 100.0 * s.score(by),
        "closure_free_run_pct": 100.0 * s.closure,
        "closure_short_pct": 100.0 * s.short_closure,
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


def discover(problem: ResidualProblem, base: ParamSet, sims, threshold: float) -> tuple:
    """Signatures and per-joint paths around ``base`` on the screen ``problem`` (``sims``:
    (baseline SimulationResult, trial) pairs of the training trials): (Signatures,
    {joint: path})."""
    keys = library(base.config)
    steps = _steps(base.config, base, keys, sims)
    sig = signatures(problem, base, steps)
    joints = sorted({j for j, _ in keys})
    return sig, {j: select_terms(sig, j, threshold) for j in joints}
