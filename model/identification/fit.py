"""Grey-box, output-error identification over several trials at once (issue 3).

The cost is the weighted squared error between measured and simulated outputs over all
training trials, each trial with its own initial state. The swing is so lightly damped
(damping ratio < 0.001) that a full-length simulation from a poor start drifts out of phase
and the cost has many local minima, so the default is two stages:

1. segmented simulation (multiple shooting): each trial is cut into segments of
   ``segment_s`` seconds, each started from the measured state at its start (angles from the
   encoders, velocities from the drives); all segments run in one parallel batch;
2. a full-length refinement from the segmented estimate, each trial from its first sample.

Both stages are bounded trust-region least squares (:func:`scipy.optimize.least_squares`)
on parameters scaled by their initial values, with a finite-difference Jacobian computed by
the parallel batch simulator (:mod:`model.residuals`). Uncertainty comes from the final
Jacobian: a batch-means sandwich covariance (the residuals are coloured), standard errors,
95 % intervals and the correlation matrix; held parameters enter as consider parameters.
What the data cannot tell apart (:mod:`model.identifiability`) is named in warnings:
structural combinations of the equations (only m_tot*L_y is seen in ``swing``), parameters
collinear at the start, near-singular directions, near-perfect correlations, and
estimates not determined to +-2 %.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from ..core.configs import MEASURED, check_config
from ..core.errors import ConfigError, IdentificationCancelled, ParameterError, SimulationDiverged
from .identifiability import (COMBINATIONS, HIDDEN, REFERENCE, combination_values,
                              degenerate_pairs)
from ..core.params import ParamSet, initial_params, param_specs
from .residuals import ResidualProblem, default_weights, filtered_inputs, solve
from ..data.trials import Trial

#: a mass-move probe cut off at its cap runs on when it lowered the cost by this share
MOVE_PAYS = 0.01
BATCH_S = 30.0  # batch length of the batch-means covariance, s (>> the ~5 s memory of pendulum)

__all__ = ["identify", "IdentifyResult", "IdentificationCancelled", "COMBINATIONS",
           "combination_values"]


@dataclass
class IdentifyResult:
    """What an identification found, with its uncertainty and its caveats (SI units)."""

    config: str
    params: ParamSet
    initial: ParamSet
    free: tuple[str, ...]
    stderr: dict[str, float]
    ci95: dict[str, tuple[float, float]]
    correlation: np.ndarray
    identifiable: dict[str, bool]
    combinations: dict[str, dict]
    warnings: list[str]
    method: str
    iterations: int
    simulations: int
    elapsed_s: float
    cost: float
    stages: list[dict] = field(default_factory=list)

    @property
    def estimates(self) -> dict[str, float]:
        return {n: self.params[n] for n in self.params.names}

    def table(self) -> list[dict]:
        """Rows as the paper's Table A.1 (SI units; theta_s in rad)."""
        specs = {s.name: s for s in param_specs(self.config)}
        rows = []
        for n in self.params.names:
            init, est = self.initial[n], self.params[n]
            lo, hi = self.params.bounds[n]
            free = n in self.free
            rows.append({
                "name": n, "unit": specs[n].unit, "description": specs[n].description,
                "initial": init, "min": lo, "max": hi, "estimate": est,
                "deviation_percent": (100.0 * (est - init) / init) if init != 0 else None,
                "stderr": self.stderr.get(n) if free else None,
                "ci95": list(self.ci95[n]) if free and n in self.ci95 else None,
                "free": free,
                "identifiable": self.identifiable.get(n, True) if free else None,
            })
        return rows


def _batch_means(J, r, problem, chunk):
    """B = sum over time batches of g g^T, g = J_c^T r_c, with Bartlett lag-1 terms.

    A batch takes the same time window of every channel of a trial: the channels' residuals
    are driven by the same errors (an angle error and its velocity error), so summing them
    per channel and squaring separately would drop their cross terms and understate the
    variance. Neighbouring batches share the residual's memory at their boundary; the
    lag-1 terms with weight 1/2 (Newey-West on the batch sums) keep B positive semidefinite.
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


def identify(config: str, train: Sequence[Trial], *, init: ParamSet | None = None,
             free: Sequence[str] | None = None, fixed: Sequence[str] | None = None,
             weights: dict | None = None, method: str = "segmented+full",
             segment_s: float = 10.0, decimate: int = 20, regularisation: float = 1e-8,
             max_iterations: int = 30, refine_iterations: int = 10,
             input_filter_hz: float | None = 20.0, segment_stride: int = 1,
             moved_iterations: int | None = None, final_jacobian: bool = True,
             progress: Callable[[float, str], None] | None = None,
             cancel: Callable[[], bool] | None = None) -> IdentifyResult:
    """Estimate the free parameters of ``config`` from the training trials.

    ``init``: starting values and bounds (default: the paper's initial values and bounds).
    ``free`` or ``fixed``: which parameters to estimate (default: all but rig constants).
    ``weights``: per channel, multiplying the default 1/RMS normalisation.
    ``method``: ``segmented+full`` (default), ``segmented`` or ``full``.
    ``input_filter_hz``: the measured torques are low-passed (zero phase, 4th-order
    Butterworth) at this frequency before simulation, far above the excitation band:
    transducer noise fed through the model biases the estimates (errors in variables);
    filtering shrinks that bias but does not remove it (about 1e-4 relative remains on
    emulated trials). None feeds the torques as measured.
    ``segment_stride``: use every k-th segment in segmented stages (faster; the full-length
    stage, which gives the uncertainty, always uses all the data).
    ``moved_iterations``: iterations a segmented stage rerun after a held mass was moved
    gets to show that the move lowers the cost (default ``max_iterations``); the rerun
    starts from the same model, the products of mass and lengths kept. A move that does
    not lower the cost within them is undone; one that lowers it by more than 1 % runs on to
    ``max_iterations`` (a move left half-converged would leave the full-length stage a worse
    start than no move at all).
    ``final_jacobian``: a stage that stops at its iteration cap is not differentiated
    again at its end (a simulation per free parameter, used only by the uncertainty); the
    last stage is, for the uncertainty, unless this is False (the gap diagnosis, which
    reports only the warnings): then, if that stage stopped at its cap, stderr, ci95 and
    correlations are NaN, a warning says so, and only the structural warnings (ridges,
    singular directions) are given. The estimates are the same either way.
    ``regularisation``: weight of a penalty pulling scaled parameters toward ``init``; the
    default 1e-8 is far too weak to move an estimate the data determine, but it pins the
    directions the data cannot see, so the optimiser stops instead of wandering along
    them.
    ``progress(fraction, message)`` is called after each cost evaluation; ``cancel()``
    returning True stops the work within about a second (IdentificationCancelled).
    Raises SimulationDiverged if the model diverges at the starting values.
    """

    t_start = time.perf_counter()
    check_config(config)
    if not train:
        raise ConfigError("identification needs at least one training trial")
    if method not in ("segmented+full", "segmented", "full"):
        raise ConfigError(f"unknown method {method!r}: segmented+full, segmented or full")
    if moved_iterations is not None and not (isinstance(moved_iterations, int)
                                             and moved_iterations >= 1):
        raise ConfigError(f"moved_iterations must be a whole number >= 1, got "
                          f"{moved_iterations!r}")
    if not (isinstance(segment_stride, int) and segment_stride >= 1):
        raise ConfigError(f"segment_stride must be a whole number >= 1, got {segment_stride!r}")
    init = init if init is not None else initial_params(config)
    if init.config != config:
        raise ConfigError(f"initial parameters are for {init.config!r}, not {config!r}")
    names = list(init.names)
    if free is not None and fixed is not None:
        raise ConfigError("give free or fixed, not both")
    if free is not None:
        bad = [n for n in free if n not in names]
        if bad:
            raise ParameterError(f"unknown free parameter {bad[0]!r}; estimable: "
                                 f"{', '.join(names)}", bad[0])
        free_names = [n for n in names if n in set(free)]
    else:
        fixed = list(fixed or [])
        bad = [n for n in fixed if n not in names and n not in {s.name for s in param_specs(config)}]
        if bad:
            raise ParameterError(f"unknown fixed parameter {bad[0]!r}", bad[0])
        free_names = [n for n in names if n not in set(fixed)]
    if not free_names:
        raise ConfigError("no parameter is free")
    for i, tr in enumerate(train):
        missing = [c for c in MEASURED[config] if c.startswith("theta") and not tr.has(c)]
        if missing:
            raise ConfigError(f"training trial {i + 1} has no {missing[0]} column")
    if input_filter_hz is not None:
        train = [filtered_inputs(t, input_filter_hz) for t in train]
    channels = [c for c in MEASURED[config] if any(t.has(c) for t in train)]
    w = default_weights(train, channels)
    for ch, f in (weights or {}).items():
        if ch not in w:
            raise ConfigError(f"weight for {ch!r}: not a measured channel of {config}")
        if not (f >= 0 and math.isfinite(f)):
            raise ConfigError(f"weight for {ch!r} must be >= 0")
        w[ch] *= f

    stages_plan = []
    if method in ("segmented+full", "segmented"):
        stages_plan.append(("segmented", segment_s, max_iterations))
    if method in ("segmented+full", "full"):
        stages_plan.append(("full", None, refine_iterations if method != "full" else max_iterations))

    # parameters the data cannot separate from others are held (and reported), so the
    # optimiser does not creep along a ridge it cannot resolve
    auto_held = []
    if free is None and len(free_names) > 1:
        probe = ResidualProblem(config, init, free_names, list(train), w, segment_s,
                                decimate * 5, 0.0, None, cancel, "probe", stride=4)
        Jp = probe.jac(probe.z_init)
        # the structural ridges (masses against lengths) are exact and are reported as
        # combinations; look for other degeneracies with the masses taken out
        keep = [i for i, n in enumerate(free_names) if n not in REFERENCE[config]]
        auto_held = degenerate_pairs(Jp[:, keep], [free_names[i] for i in keep])
        free_names = [n for n in free_names if n not in {a for a, _, _ in auto_held}]
        probe_sims = probe.simulations
    else:
        probe_sims = 0

    # each structural ridge (a mass against the lengths that only appear multiplied by
    # it) is held at the initial mass while optimising, which removes the exactly flat
    # directions; if that pushes a length onto a bound, the mass is moved (up to three
    # times; a move whose refit costs more is undone) and, as a last resort, released
    # for a final full-length stage
    ridge_held = []
    if free is None:
        for m in REFERENCE[config]:
            partners = {n for _, mem in COMBINATIONS[config].values() if m in mem for n in mem}
            if m in free_names and (partners - {m}) & set(free_names):
                ridge_held.append(m)
    opt_free = [n for n in free_names if n not in ridge_held]

    current = init
    stages, total_sims, total_iter = [], probe_sims, 0
    state = {"problem": None}
    plan_total = len(stages_plan) + (1 if ridge_held else 0)

    def run_stage(si, label, seg, iters, names, start):
        nonlocal total_sims, total_iter
        problem = ResidualProblem(config, start, names, list(train), w, seg, decimate,
                                  regularisation, progress, cancel, label,
                                  stride=segment_stride if seg is not None else 1)
        r0 = problem.fun(problem.z_init)
        if si == 0 and np.any(np.abs(r0) >= 1e3 - 1e-9):
            raise SimulationDiverged(
                f"the {config} model diverges at the starting parameters on a training trial "
                f"({label} simulation); check the initial values and the trials' units",
                t=float("nan"), index=-1)
        def on_eval(n):
            if progress is not None:
                frac = (si + min(n / (iters + 1), 1.0)) / plan_total
                progress(min(frac, 0.99), f"{label}: evaluation {n}")

        # a stage stopped at its cap is not differentiated again at its end (solve): the
        # uncertainty differentiates the last stage again when it needs it
        sol = solve(problem, iters, ftol=1e-7, xtol=1e-8, gtol=1e-8, on_eval=on_eval)
        state["jac_skipped"] = sol.jac_skipped
        stages.append({"stage": label, "segment_s": seg, "iterations": int(sol.nfev),
                       "cost": float(sol.cost), "status": sol.message,
                       "simulations": problem.simulations, "free": list(names)})
        total_sims += problem.simulations
        total_iter += int(sol.nfev)
        state["problem"] = problem
        return problem.params_at(sol.x), sol

    def lengths_at_bound(sol_):
        lo_, hi_ = state["problem"].bounds
        return [n for n, z, l, h in zip(opt_free, sol_.x, lo_, hi_)
                if n in HIDDEN[config] and min(z - l, h - z) < 1e-6 * max(1.0, abs(z))]

    for si, (label, seg, iters) in enumerate(stages_plan):
        current, sol = run_stage(si, label, seg, iters, opt_free, current)
        for _ in range(3 if si == 0 and ridge_held else 0):
            # a held mass pushed a length onto its bound: move the mass so that the length
            # returns to mid-range with the product kept, and fit again from there
            hit = lengths_at_bound(sol)
            if not hit:
                break
            moved = {}
            for m in ridge_held:
                partners = [n for n in hit if any(m in mem and n in mem for _, mem in
                                                  COMBINATIONS[config].values())]
                if not partners:
                    continue
                n0 = partners[0]
                mid = 0.5 * sum(current.bounds[n0])
                lo_m, hi_m = current.bounds[m]
                m_new = min(max(current[m] * current[n0] / mid, lo_m), hi_m)
                ratio = current[m] / m_new
                moved[m] = m_new
                for n in {n for _, mem in COMBINATIONS[config].values() if m in mem
                          for n in mem} - {m} - set(ridge_held):
                    if n in opt_free and n.startswith(("L_", "r_")):
                        lo_n, hi_n = current.bounds[n]
                        moved[n] = min(max(current[n] * ratio, lo_n), hi_n)
            if not moved:
                break
            before = (current, sol, state["problem"], state["jac_skipped"])
            current, sol = run_stage(si, f"{label}, masses moved", seg,
                                     moved_iterations or iters, opt_free,
                                     current.replace(**moved))
            if sol.cost > before[1].cost:
                # the moved fit is worse than the one on the bound (same segments, same
                # weights): keep the fit before the move and stop moving
                stages[-1]["status"] += "; rejected: the cost rose, the fit before it is kept"
                stages[-1]["rejected"] = True
                current, sol, state["problem"], state["jac_skipped"] = before
                break
            if (sol.status == 0 and moved_iterations and moved_iterations < iters
                    and sol.cost < (1.0 - MOVE_PAYS) * before[1].cost):
                # the move changed the fit (swing cases 14, 23: the cost falls 95 %; swing
                # input-delay case 2: 46 %), but its rerun stopped at the probe's cap:
                # finish it. A move that barely lowers the cost (system case 6: 0.1 %) is
                # not worth the iterations and keeps the probe's fit
                current, sol = run_stage(si, f"{label}, masses moved, continued", seg,
                                         iters - moved_iterations, opt_free, current)
    released = False
    if ridge_held:
        if lengths_at_bound(sol):
            released = True
            current, sol = run_stage(len(stages_plan), "full, masses released",
                                     None if method != "segmented" else segment_s,
                                     refine_iterations, free_names, current)
    if not released:
        free_names = opt_free
    problem = state["problem"]
    J_final, r_final = sol.jac, sol.fun
    if state["jac_skipped"] and final_jacobian:
        sims_before = problem.simulations
        J_final = problem.jac(sol.x)  # the Jacobian trf would have computed there
        total_sims += problem.simulations - sims_before
    # without that Jacobian (final_jacobian=False) the one at hand is a step from the
    # estimate: good for the structure (ridges, singular directions), not for sizes
    no_uncertainty = state["jac_skipped"] and not final_jacobian

    # uncertainty from the last stage's Jacobian (regularisation rows excluded)
    n_data = r_final.size - (len(free_names) if regularisation > 0 else 0)
    J = J_final[:n_data]
    r = r_final[:n_data]
    dof = max(n_data - len(free_names), 1)
    s2 = float(r @ r) / dof
    scale = problem.scale
    col = np.linalg.norm(J, axis=0)
    col[col == 0] = 1.0
    Jn = J / col
    U, sv, Vt = np.linalg.svd(Jn, full_matrices=False)
    rank_tol = 1e-7 * sv[0] if sv.size else 0.0
    inv = (Vt.T / np.where(sv > rank_tol, sv**2, np.inf)) @ Vt
    A_inv = inv / np.outer(col, col)  # (J^T J)^-1 in scaled parameters
    # The residuals are coloured (input noise filtered by the dynamics), so the covariance
    # is the batch-means sandwich A^-1 B A^-1, never below the white-noise value s^2 A^-1.
    chunk = max(50, int(round(BATCH_S / (problem.dt * decimate))))
    B = _batch_means(J, r, problem, chunk)
    cov_sandwich = A_inv @ B @ A_inv
    white = s2 * A_inv
    inflate = np.sqrt(np.maximum(np.diag(cov_sandwich), 0) / np.maximum(np.diag(white), 1e-300))
    f = np.maximum(inflate, 1.0)
    cov_z = white * np.outer(f, f)  # white-noise correlations, sandwich variances
    cov = cov_z * np.outer(scale, scale)
    # held parameters are "consider" parameters with 25 % standard uncertainty: their
    # effect on the free estimates, S = (J^T J)^-1 J^T J_h, widens the intervals
    considered = [a for a, _, _ in auto_held] + ([] if released else ridge_held)
    cov_combo = cov  # the combinations do not move along the ridges of the held masses
    if considered and not no_uncertainty:
        hp = ResidualProblem(config, current, considered, list(train), w,
                             stages[-1]["segment_s"], decimate, 0.0, None, cancel, "consider")
        Jh = hp.jac(hp.z_init)[:n_data]  # columns per unit of scaled held parameter
        total_sims += hp.simulations
        S = A_inv @ (J.T @ Jh)
        var_h = 0.25**2  # scaled: 25 % of the value
        for k, name in enumerate(considered):
            term = var_h * np.outer(S[:, k], S[:, k]) * np.outer(scale, scale)
            cov = cov + term
            if name not in ridge_held:
                cov_combo = cov_combo + term
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    if no_uncertainty:
        se = np.full(len(free_names), np.nan)
        corr = np.full_like(corr, np.nan)
        cov_combo = np.full_like(cov_combo, np.nan)
    est = np.array([current[n] for n in free_names])

    warnings_, identifiable = [], {n: True for n in free_names}
    hidden_all = set(HIDDEN[config])
    hidden = hidden_all & set(free_names)
    seen = [c for c, (_, mem) in COMBINATIONS[config].items() if set(mem) & hidden]
    for a, b, rho in auto_held:
        identifiable[a] = False
        warnings_.append(
            f"{a} held at its initial value {init[a]:g}: the data cannot separate it from {b} "
            f"(correlation {rho:+.4f} at the start); an error in {a} is absorbed by {b}")
    if ridge_held and not released:
        for n in hidden:
            identifiable[n] = False
        warnings_.append(
            f"{' and '.join(ridge_held)} held "
            f"({', '.join(f'{n} = {current[n]:g}' for n in ridge_held)}): {config} data only see "
            f"{', '.join(seen)}, so {', '.join(sorted(hidden))} are estimated given "
            f"{' and '.join(ridge_held)}; judge them through 'combinations'")
    elif len(hidden) > 1 and any(set(mem) <= set(free_names) and len(mem) > 1
                                 for _, mem in COMBINATIONS[config].values()):
        for n in hidden:
            identifiable[n] = False
        warnings_.append(
            f"{', '.join(sorted(hidden))} cannot be separated by {config} data: the equations "
            f"only see {', '.join(seen)}; their individual estimates are arbitrary along "
            f"that ridge (see 'combinations')")
    for i in np.flatnonzero(sv <= 1e-4 * sv[0]):
        v = Vt[i]
        members = [free_names[j] for j in np.argsort(-np.abs(v)) if abs(v[j]) > 0.2]
        if not set(members) <= hidden:
            for n in members:
                identifiable[n] = False
            warnings_.append(f"near-singular direction (singular value ratio "
                             f"{sv[i] / sv[0]:.1e}) involving {', '.join(members)}")
    for i in range(len(free_names)):
        for j in range(i + 1, len(free_names)):
            a, b = free_names[i], free_names[j]
            if abs(corr[i, j]) > 0.995 and not ({a, b} <= hidden):
                warnings_.append(f"{a} and {b} are almost perfectly correlated "
                                 f"(r = {corr[i, j]:+.4f}): the data barely separate them")
    if no_uncertainty:
        warnings_.append(
            f"uncertainty not computed: the last stage ({stages[-1]['stage']}) stopped at its "
            f"cap of {stages[-1]['iterations']} evaluations and was not differentiated again "
            f"(stderr, ci95 and correlations are NaN)")
    for n, e, s in zip(free_names, est, se):
        if identifiable[n] and e != 0 and 1.96 * s > 0.02 * abs(e):
            identifiable[n] = False
            warnings_.append(f"{n} is determined only to +-{100 * 1.96 * s / abs(e):.1f} % "
                             f"(95 %), looser than the +-2 % this tool calls identified")

    # combinations: value and standard error by the delta method
    combos = {}
    for comb, (f, members) in COMBINATIONS[config].items():
        if not set(members) & set(free_names):
            continue
        vals = dict(current.values)
        g = np.zeros(len(free_names))
        base_v = f(vals)
        for j, n in enumerate(free_names):
            if n in members:
                h = 1e-7 * max(abs(vals[n]), 1e-9)
                v2 = dict(vals)
                v2[n] += h
                g[j] = (f(v2) - base_v) / h
        entangled = [a for a, b, _ in auto_held if b in members]
        combos[comb] = {"estimate": float(base_v), "initial": float(f(init.values)),
                        "stderr": float(np.sqrt(max(g @ cov_combo @ g, 0.0))),
                        "identifiable": not entangled,
                        "note": (f"absorbs the error of held {', '.join(entangled)}"
                                 if entangled else "")}

    ci = {n: (float(e - 1.96 * s), float(e + 1.96 * s)) for n, e, s in zip(free_names, est, se)}
    method_text = " + ".join(dict.fromkeys(
        f"segmented ({st['segment_s']:g} s segments from measured states)"
        if st["stage"].startswith("segmented") else (
            "full-length refinement" if st["stage"] == "full"
            else "full-length refinement with the masses released") for st in stages))
    moves = [st for st in stages if "masses moved" in st["stage"]]
    if any(not st.get("rejected") for st in moves):
        method_text += " (held masses moved once a length reached its bound)"
    elif moves:
        method_text += " (a move of the held masses was tried and undone: it raised the cost)"
    if progress is not None:
        progress(1.0, "done")
    for a, _, _ in auto_held:
        identifiable[a] = False
    return IdentifyResult(
        config=config, params=current, initial=init, free=tuple(free_names),
        stderr={n: float(s) for n, s in zip(free_names, se)}, ci95=ci, correlation=corr,
        identifiable=identifiable, combinations=combos, warnings=warnings_,
        method=method_text, iterations=total_iter, simulations=total_sims,
        elapsed_s=time.perf_counter() - t_start, cost=float(0.5 * r @ r), stages=stages)
