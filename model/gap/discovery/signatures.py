"""The library terms' signatures around a baseline, and the stepwise selection of terms.

Steps 1 and 2 of discovery (:mod:`model.gap.discovery`):

1. **Signatures.** As the catalogue screen does (:mod:`model.gap.pipeline.screen`), each
   library term's signature is the change of the baseline's segmented output-error residual
   (each channel weighed by its own noise) per unit of its coefficient, with what the
   baseline's own parameters can absorb projected out. The step is set so that the term's
   torque has an RMS of :data:`STEP_TORQUE` along the baseline's simulation of the training
   trials.
2. **Selection.** Per joint, forward stepwise least squares on the signatures: at each step
   the term whose robust Wald statistic (the coefficient over its batch-means standard
   error over the segments, given the terms already in; as the chi-square value of its
   F(1, segments - terms) tail, :func:`calibrated`) is largest enters, if its information
   criterion LM - ln(segments) exceeds the screen's threshold (``rules.screen_dbic``): each
   term must pay for itself. :func:`term_sets` then lists the sets to re-identify.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...core.params import ParamSet
from ...core.terms import Term, kinds_for
from ...identification.residuals import ResidualProblem
from ...sim.term_series import term_series
from ..pipeline.screen import _Linearised

__all__ = ["discover", "library", "Signatures", "signatures", "wald", "calibrated",
           "select_terms", "term_sets", "STEP_TORQUE", "MAX_SELECTED", "REFIT_SETS"]

#: RMS torque (N m) of a term at its signature step
STEP_TORQUE = 0.01
#: at most this many terms in a found force (parsimony: each must pay for itself)
MAX_SELECTED = 3
#: term sets re-identified
REFIT_SETS = 3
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


def wald(X: np.ndarray, r: np.ndarray, seg: np.ndarray, n_seg: int):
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
            fit = wald(sig.S[:, chosen + [i]], lin.r_perp, lin.seg, lin.n_seg)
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
        fit = wald(sig.S[:, [i]], sig.lin.r_perp, sig.lin.seg, sig.lin.n_seg)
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


def discover(problem: ResidualProblem, base: ParamSet, sims, threshold: float) -> tuple:
    """Signatures and per-joint paths around ``base`` on the screen ``problem`` (``sims``:
    (baseline SimulationResult, trial) pairs of the training trials): (Signatures,
    {joint: path})."""
    keys = library(base.config)
    steps = _steps(base.config, base, keys, sims)
    sig = signatures(problem, base, steps)
    joints = sorted({j for j, _ in keys})
    return sig, {j: select_terms(sig, j, threshold) for j in joints}
