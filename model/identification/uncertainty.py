"""The uncertainty of an identification, from the Jacobian of its last stage.

The residuals are coloured (input noise filtered by the dynamics), so the covariance of the
scaled parameters is a batch-means sandwich ``A^-1 B A^-1`` (``A = J^T J``, ``B`` from
:func:`batch_means`), never taken below the white-noise value ``s^2 A^-1``: the variances
come from the sandwich, the correlations from the white-noise matrix. Held parameters enter
as consider parameters with 25 % standard uncertainty (:func:`with_consider`). From the
covariance: standard errors, 95 % intervals (1.96 standard errors), the correlation matrix,
and the structural combinations with their standard errors by the delta method.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .identifiability import COMBINATIONS

__all__ = ["BATCH_S", "Covariance", "Uncertainty", "batch_means", "sandwich_covariance",
           "with_consider", "summarise", "intervals", "combination_estimates"]

BATCH_S = 30.0  # batch length of the batch-means covariance, s (>> the ~5 s memory of pendulum)
CONSIDER_SHARE = 0.25  # standard uncertainty of a held parameter, share of its value


def batch_means(J, r, problem, chunk):
    """B = sum over time batches of g g^T, g = J_c^T r_c, with Bartlett lag-1 terms.

    A batch takes the same time window of every channel of a trial: the channels' residuals
    are driven by the same errors (an angle error and its velocity error), so summing them
    per channel and squaring separately would drop their cross terms and understate the
    variance. Neighbouring batches share the residual's memory at their boundary; the
    lag-1 terms with weight 1/2 (Newey-West on the batch sums) keep B positive semidefinite.
    ``problem.groups`` gives the trials' channel blocks; ``chunk``: samples per batch.
    """
    p = J.shape[1]
    B = np.zeros((p, p))
    i0 = 0
    for grp in problem.groups:
        k = len(grp["ys"])
        m = grp["ys"][0][1].size
        gs = []
        for c0 in range(0, m, chunk):
            c1 = min(c0 + chunk, m)
            g = np.zeros(p)
            for j in range(k):
                a, b = i0 + j * m + c0, i0 + j * m + c1
                g += J[a:b].T @ r[a:b]
            gs.append(g)
        i0 += k * m
        for a, g in enumerate(gs):
            B += np.outer(g, g)
            if a:
                cross = np.outer(g, gs[a - 1])
                B += 0.5 * (cross + cross.T)
    return B


@dataclass(frozen=True)
class Covariance:
    """The data part of the last stage and the covariance it gives (no held parameters).

    ``J``, ``residuals``: the data rows (regularisation rows dropped) of the Jacobian per
    unit of scaled parameter and of the weighted residuals; ``cov``: covariance of the
    parameters in their own units; ``A_inv``: (J^T J)^-1 in scaled parameters; ``scale``:
    the parameters' scales; ``singular_values`` / ``directions``: SVD of the
    column-normalised J (rows of ``directions`` are the right singular vectors)."""

    J: np.ndarray
    residuals: np.ndarray
    n_data: int
    cov: np.ndarray
    A_inv: np.ndarray
    scale: np.ndarray
    singular_values: np.ndarray
    directions: np.ndarray


def sandwich_covariance(J_final, r_final, problem, n_free: int, regularisation: float,
                        decimate: int) -> Covariance:
    """The batch-means sandwich covariance at the last stage's estimate (see module)."""
    n_data = r_final.size - (n_free if regularisation > 0 else 0)
    J = J_final[:n_data]
    r = r_final[:n_data]
    dof = max(n_data - n_free, 1)
    s2 = float(r @ r) / dof
    scale = problem.scale
    col = np.linalg.norm(J, axis=0)
    col[col == 0] = 1.0
    Jn = J / col
    U, sv, Vt = np.linalg.svd(Jn, full_matrices=False)
    rank_tol = 1e-7 * sv[0] if sv.size else 0.0
    inv = (Vt.T / np.where(sv > rank_tol, sv**2, np.inf)) @ Vt
    A_inv = inv / np.outer(col, col)  # (J^T J)^-1 in scaled parameters
    chunk = max(50, int(round(BATCH_S / (problem.dt * decimate))))
    B = batch_means(J, r, problem, chunk)
    cov_sandwich = A_inv @ B @ A_inv
    white = s2 * A_inv
    inflate = np.sqrt(np.maximum(np.diag(cov_sandwich), 0) / np.maximum(np.diag(white), 1e-300))
    f = np.maximum(inflate, 1.0)
    cov_z = white * np.outer(f, f)  # white-noise correlations, sandwich variances
    cov = cov_z * np.outer(scale, scale)
    return Covariance(J=J, residuals=r, n_data=n_data, cov=cov, A_inv=A_inv, scale=scale,
                      singular_values=sv, directions=Vt)


def with_consider(c: Covariance, Jh: np.ndarray, considered, ridge_held):
    """(cov, cov_combo) widened by the held ``considered`` parameters.

    Their effect on the free estimates, S = (J^T J)^-1 J^T J_h (``Jh``: data rows, per unit
    of scaled held parameter), enters with a variance of 25 % of the value. The combinations'
    covariance ``cov_combo`` leaves out the held ridge masses (the combinations do not move
    along those ridges)."""
    cov, cov_combo = c.cov, c.cov
    S = c.A_inv @ (c.J.T @ Jh)
    var_h = CONSIDER_SHARE**2  # scaled: 25 % of the value
    for k, name in enumerate(considered):
        term = var_h * np.outer(S[:, k], S[:, k]) * np.outer(c.scale, c.scale)
        cov = cov + term
        if name not in ridge_held:
            cov_combo = cov_combo + term
    return cov, cov_combo


@dataclass(frozen=True)
class Uncertainty:
    """Standard errors (units of each parameter), correlations, the combinations'
    covariance, and the last stage's SVD (for the identifiability warnings); all NaN but
    the SVD when ``computed`` is False (a capped stage not differentiated again)."""

    stderr: np.ndarray
    correlation: np.ndarray
    cov_combo: np.ndarray
    singular_values: np.ndarray
    directions: np.ndarray
    computed: bool


def summarise(c: Covariance, cov, cov_combo, computed: bool) -> Uncertainty:
    """Standard errors and correlations of ``cov``; NaN sizes unless ``computed``."""
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    if not computed:
        se = np.full(len(se), np.nan)
        corr = np.full_like(corr, np.nan)
        cov_combo = np.full_like(cov_combo, np.nan)
    return Uncertainty(stderr=se, correlation=corr, cov_combo=cov_combo,
                       singular_values=c.singular_values, directions=c.directions,
                       computed=computed)


def intervals(free, est, se) -> dict[str, tuple[float, float]]:
    """95 % intervals, estimate +- 1.96 standard errors, per free parameter."""
    return {n: (float(e - 1.96 * s), float(e + 1.96 * s)) for n, e, s in zip(free, est, se)}


def combination_estimates(config: str, params, initial, free, cov_combo,
                          auto_held) -> dict[str, dict]:
    """Each structural combination touching a free parameter: its estimate, initial value,
    standard error (delta method, forward differences of relative step 1e-7) and whether
    a held parameter's error is absorbed by it (``auto_held``: (held, partner, r))."""
    combos = {}
    for comb, (f, members) in COMBINATIONS[config].items():
        if not set(members) & set(free):
            continue
        vals = dict(params.values)
        g = np.zeros(len(free))
        base_v = f(vals)
        for j, n in enumerate(free):
            if n in members:
                h = 1e-7 * max(abs(vals[n]), 1e-9)
                v2 = dict(vals)
                v2[n] += h
                g[j] = (f(v2) - base_v) / h
        entangled = [a for a, b, _ in auto_held if b in members]
        combos[comb] = {"estimate": float(base_v), "initial": float(f(initial.values)),
                        "stderr": float(np.sqrt(max(g @ cov_combo @ g, 0.0))),
                        "identifiable": not entangled,
                        "note": (f"absorbs the error of held {', '.join(entangled)}"
                                 if entangled else "")}
    return combos
