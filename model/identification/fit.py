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
the parallel batch simulator (:mod:`.residuals`). Uncertainty comes from the final
Jacobian (:mod:`.uncertainty`): a batch-means sandwich covariance (the residuals are
coloured), standard errors, 95 % intervals and the correlation matrix; held parameters enter
as consider parameters. What the data cannot tell apart (:mod:`.identifiability`,
:mod:`.flags`) is named in warnings:
structural combinations of the equations (only m_tot*L_y is seen in ``swing``), parameters
collinear at the start, near-singular directions, near-perfect correlations, and
estimates not determined to +-2 %.

:func:`identify` is a pipeline of stages, each passing a typed result to the next:
:func:`_setup` (a :class:`FitSetup`: checked trials, weights, the parameters asked for),
:func:`_holds` (a :class:`Holds`: what is held because the data cannot separate it),
:func:`_fit_stages` (a :class:`FitOutcome`: the last :class:`StageOutcome` and every stage's
record), :func:`_uncertainty` (an :class:`Assessment`: the :class:`Uncertainty`, the cost),
then the flags (:mod:`.flags`) and the combinations, assembled by :func:`_result`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Callable, Sequence

import numpy as np

from ..core.configs import MEASURED, check_config
from ..core.errors import ConfigError, IdentificationCancelled, ParameterError, SimulationDiverged
from ..core.params import ParamSet, initial_params, param_specs
from ..data.trials import Trial
from .flags import Flags, identifiability_flags
from .identifiability import (COMBINATIONS, HIDDEN, REFERENCE, Holds, combination_values,
                              degenerate_pairs, ridge_masses)
from .options import IdentifyOptions
from .residuals import ResidualProblem, default_weights, filtered_inputs, solve
from .uncertainty import (Uncertainty, combination_estimates, intervals, sandwich_covariance,
                          summarise, with_consider)

if TYPE_CHECKING:
    from scipy.optimize import OptimizeResult

#: a mass-move probe cut off at its cap runs on when it lowered the cost by this share
MOVE_PAYS = 0.01
MOVE_TRIES = 3  # moves of the held masses after the first stage, at most

__all__ = ["identify", "IdentifyOptions", "IdentifyResult", "IdentificationCancelled",
           "COMBINATIONS", "combination_values"]

ProgressFn = Callable[[float, str], None]
CancelFn = Callable[[], bool]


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


@dataclass(frozen=True)
class FitSetup:
    """The checked inputs of one identification: ``train`` with its torques filtered,
    ``weights`` per channel (1/RMS times the options' factors), ``free`` the parameters
    asked for (in ``init``'s order)."""

    config: str
    init: ParamSet
    train: list[Trial]
    weights: dict[str, float]
    free: list[str]
    options: IdentifyOptions
    progress: ProgressFn | None = None
    cancel: CancelFn | None = None


@dataclass(frozen=True)
class StagePlan:
    """One stage to run: its ``index`` among ``of`` (for progress), its ``label``, its
    segment length (s; None: full length) and its evaluation cap."""

    index: int
    of: int
    label: str
    segment_s: float | None
    iterations: int


@dataclass(frozen=True)
class StageOutcome:
    """Where a stage ended: the estimate, the least-squares solution (``sol.x`` scaled,
    ``sol.jac_skipped``: its last Jacobian was not recomputed), the problem it solved and
    the record reported in :attr:`IdentifyResult.stages`."""

    params: ParamSet
    sol: OptimizeResult
    problem: ResidualProblem
    record: dict


@dataclass(frozen=True)
class MassMoves:
    """What moving the held masses gave (:func:`_move_masses`): the fit ``kept`` and the
    records of the reruns, in order (a rejected rerun's record says so)."""

    kept: StageOutcome
    records: tuple[dict, ...]


@dataclass(frozen=True)
class FitOutcome:
    """The staged fit: its ``last`` stage (the estimate), every stage's record in order,
    the parameters that stage estimated, and whether the held masses were released."""

    last: StageOutcome
    records: list[dict]
    free: list[str]
    released: bool


@dataclass(frozen=True)
class Assessment:
    """The uncertainty at the estimate, the cost there (half the sum of squared weighted
    data residuals) and the simulations its Jacobians took (final and consider columns)."""

    uncertainty: Uncertainty
    cost: float
    simulations: int


def identify(config: str, train: Sequence[Trial], options: IdentifyOptions | None = None, *,
             init: ParamSet | None = None, progress: ProgressFn | None = None,
             cancel: CancelFn | None = None) -> IdentifyResult:
    """Estimate the free parameters of ``config`` from the training trials (SI units).

    ``options``: how (:class:`IdentifyOptions`; default: the defaults there). ``init``:
    starting values and bounds (default: the paper's initial values and bounds).
    ``progress(fraction, message)`` is called after each cost evaluation; ``cancel()``
    returning True stops the work within about a second (IdentificationCancelled).
    Raises ConfigError or ParameterError on a request that cannot work, and
    SimulationDiverged if the model diverges at the starting values.

    Stages: the setup checks the trials and filters their torques; a probe at the start
    holds parameters the data cannot separate, and the structural ridges' masses are held
    while optimising; the planned stages run (segmented, full length), a held mass being
    moved when it pushes a length onto its bound (a move that does not lower the cost is
    undone) and released for a last full-length stage as a last resort; the uncertainty,
    the warnings and the structural combinations come from the last stage's Jacobian.
    """
    t_start = time.perf_counter()
    setup = _setup(config, train, options, init, progress, cancel)
    holds = _holds(setup)
    fit = _fit_stages(setup, holds)
    final = _uncertainty(setup, holds, fit)
    flags = identifiability_flags(config, setup.init, fit.last.params, fit.free, holds,
                                  fit.released, final.uncertainty, fit.records[-1])
    combos = combination_estimates(config, fit.last.params, setup.init, fit.free,
                                   final.uncertainty.cov_combo, holds.auto)
    if progress is not None:
        progress(1.0, "done")
    return _result(setup, holds, fit, final, flags, combos, t_start)


def _setup(config, train, options, init, progress, cancel) -> FitSetup:
    """Check the request; filter the trials' torques; weight the channels."""
    check_config(config)
    if not train:
        raise ConfigError("identification needs at least one training trial")
    opts = options if options is not None else IdentifyOptions()
    if not isinstance(opts, IdentifyOptions):
        raise TypeError(f"options must be an IdentifyOptions, not {type(opts).__name__}")
    init = init if init is not None else initial_params(config)
    if init.config != config:
        raise ConfigError(f"initial parameters are for {init.config!r}, not {config!r}")
    free = _free_names(config, list(init.names), opts)
    for i, tr in enumerate(train):
        missing = [c for c in MEASURED[config] if c.startswith("theta") and not tr.has(c)]
        if missing:
            raise ConfigError(f"training trial {i + 1} has no {missing[0]} column")
    if opts.input_filter_hz is not None:
        train = [filtered_inputs(t, opts.input_filter_hz) for t in train]
    channels = [c for c in MEASURED[config] if any(t.has(c) for t in train)]
    w = default_weights(train, channels)
    for ch, f in (opts.weights or {}).items():
        if ch not in w:
            raise ConfigError(f"weight for {ch!r}: not a measured channel of {config}")
        w[ch] *= f
    return FitSetup(config, init, list(train), w, free, opts, progress, cancel)


def _free_names(config: str, names: list[str], opts: IdentifyOptions) -> list[str]:
    """The parameters to estimate, in ``names``' order (ParameterError on unknown ones)."""
    if opts.free is not None:
        bad = [n for n in opts.free if n not in names]
        if bad:
            raise ParameterError(f"unknown free parameter {bad[0]!r}; estimable: "
                                 f"{', '.join(names)}", bad[0])
        free = [n for n in names if n in set(opts.free)]
    else:
        fixed = list(opts.fixed or [])
        known = {s.name for s in param_specs(config)}
        bad = [n for n in fixed if n not in names and n not in known]
        if bad:
            raise ParameterError(f"unknown fixed parameter {bad[0]!r}", bad[0])
        free = [n for n in names if n not in set(fixed)]
    if not free:
        raise ConfigError("no parameter is free")
    return free


def _holds(setup: FitSetup) -> Holds:
    """What to hold: with the free set left to the tool, the weaker of each pair the data
    cannot separate at the start (a segmented probe on every 4th segment, masses taken
    out: their structural ridges are exact and reported as combinations), and each
    structural ridge's mass while optimising (it removes the exactly flat directions)."""
    config, opts, free = setup.config, setup.options, setup.free
    auto, probe_sims = [], 0
    if opts.free is None and len(free) > 1:
        probe = ResidualProblem.from_options(
            config, setup.init, free, list(setup.train), setup.weights, opts, stride=4,
            decimate_factor=5, regularised=False, cancel=setup.cancel, label="probe")
        Jp = probe.jac(probe.z_init)
        keep = [i for i, n in enumerate(free) if n not in REFERENCE[config]]
        auto = degenerate_pairs(Jp[:, keep], [free[i] for i in keep])
        free = [n for n in free if n not in {a for a, _, _ in auto}]
        probe_sims = probe.simulations
    ridge = ridge_masses(config, free) if opts.free is None else []
    return Holds(free=free, auto=auto, ridge=ridge, probe_simulations=probe_sims)


def _stage_plan(opts: IdentifyOptions, ridge_held: bool) -> list[StagePlan]:
    """The method's stages; a last full-length stage may follow if masses are held."""
    specs: list[tuple[str, float | None, int]] = []
    if opts.method in ("segmented+full", "segmented"):
        specs.append(("segmented", opts.segment_s, opts.max_iterations))
    if opts.method in ("segmented+full", "full"):
        specs.append(("full", None, opts.refine_iterations if opts.method != "full"
                      else opts.max_iterations))
    of = len(specs) + (1 if ridge_held else 0)
    return [StagePlan(i, of, label, seg, its) for i, (label, seg, its) in enumerate(specs)]


def _run_stage(setup: FitSetup, plan: StagePlan, names, start: ParamSet) -> StageOutcome:
    """One bounded least-squares stage on ``names`` from ``start``.

    A stage stopped at its cap is not differentiated again at its end (``solve``): the
    uncertainty differentiates the last stage again when it needs it. Raises
    SimulationDiverged if the first stage's model diverges at its start."""
    opts, seg = setup.options, plan.segment_s
    problem = ResidualProblem.from_options(
        setup.config, start, names, list(setup.train), setup.weights, opts,
        full_length=seg is None, progress=setup.progress, cancel=setup.cancel,
        label=plan.label)
    r0 = problem.fun(problem.z_init)
    if plan.index == 0 and np.any(np.abs(r0) >= 1e3 - 1e-9):
        raise SimulationDiverged(
            f"the {setup.config} model diverges at the starting parameters on a training "
            f"trial ({plan.label} simulation); check the initial values and the trials' units",
            t=float("nan"), index=-1)
    sol = solve(problem, plan.iterations, ftol=1e-7, xtol=1e-8, gtol=1e-8,
                on_eval=_progress_hook(setup.progress, plan))
    record = {"stage": plan.label, "segment_s": seg, "iterations": int(sol.nfev),
              "cost": float(sol.cost), "status": sol.message,
              "simulations": problem.simulations, "free": list(names)}
    return StageOutcome(problem.params_at(sol.x), sol, problem, record)


def _progress_hook(progress: ProgressFn | None, plan: StagePlan):
    """``on_eval(n)`` for ``solve``: the overall fraction done after the n-th evaluation."""
    def on_eval(n):
        if progress is not None:
            frac = (plan.index + min(n / (plan.iterations + 1), 1.0)) / plan.of
            progress(min(frac, 0.99), f"{plan.label}: evaluation {n}")
    return on_eval


def _fit_stages(setup: FitSetup, holds: Holds) -> FitOutcome:
    """The planned stages, each from the last one's estimate; held masses moved after the
    first stage (``_move_masses``) and released for a last full-length stage if a length
    is still on its bound at the end."""
    plan = _stage_plan(setup.options, bool(holds.ridge))
    records, current, out = [], setup.init, None
    for step in plan:
        out = _run_stage(setup, step, holds.optimised, current)
        records.append(out.record)
        if step.index == 0 and holds.ridge:
            moves = _move_masses(setup, holds, step, out)
            out = moves.kept
            records.extend(moves.records)
        current = out.params
    assert out is not None  # the plan has at least one stage
    if holds.ridge and _lengths_at_bound(setup.config, holds.optimised, out):
        opts = setup.options
        step = StagePlan(len(plan), plan[0].of, "full, masses released",
                         None if opts.method != "segmented" else opts.segment_s,
                         opts.refine_iterations)
        out = _run_stage(setup, step, holds.free, current)
        records.append(out.record)
        return FitOutcome(out, records, holds.free, released=True)
    return FitOutcome(out, records, holds.optimised, released=False)


def _lengths_at_bound(config: str, names, out: StageOutcome) -> list[str]:
    """The ridge parameters among ``names`` that ended a stage on (or next to) a bound."""
    lo, hi = out.problem.bounds
    return [n for n, z, low, h in zip(names, out.sol.x, lo, hi)
            if n in HIDDEN[config] and min(z - low, h - z) < 1e-6 * max(1.0, abs(z))]


def _move_masses(setup: FitSetup, holds: Holds, step: StagePlan,
                 out: StageOutcome) -> MassMoves:
    """A held mass pushed a length onto its bound: move the mass so that the length returns
    to mid-range with the product kept, and fit again from there (up to three times).

    The rerun gets ``moved_iterations`` (default: the stage's cap) to show that the move
    pays. A move whose refit costs more than the fit on the bound (same segments, same
    weights) is undone and moving stops; one that lowered the cost by more than
    ``MOVE_PAYS`` but was cut off at that cap is finished (swing cases 14, 23: the cost
    falls 95 %; swing input-delay case 2: 46 %); one that barely lowers it (system case 6:
    0.1 %) is not worth the iterations and keeps the probe's fit. Returns the fit kept
    and each rerun's record."""
    config, opt_free = setup.config, holds.optimised
    moved_its, iters = setup.options.moved_iterations, step.iterations
    records: list[dict] = []
    for _ in range(MOVE_TRIES):
        hit = _lengths_at_bound(config, opt_free, out)
        if not hit:
            break
        moved = _moved_values(config, out.params, hit, holds.ridge, opt_free)
        if not moved:
            break
        before = out
        out = _run_stage(setup, replace(step, label=f"{step.label}, masses moved",
                                        iterations=moved_its or iters),
                         opt_free, before.params.replace(**moved))
        if out.sol.cost > before.sol.cost:
            rejected = {**out.record, "status": out.record["status"]
                        + "; rejected: the cost rose, the fit before it is kept",
                        "rejected": True}
            return MassMoves(before, (*records, rejected))
        records.append(out.record)
        if (out.sol.status == 0 and moved_its and moved_its < iters
                and out.sol.cost < (1.0 - MOVE_PAYS) * before.sol.cost):
            out = _run_stage(setup, replace(step, label=f"{step.label}, masses moved, "
                                            f"continued", iterations=iters - moved_its),
                             opt_free, out.params)
            records.append(out.record)
    return MassMoves(out, tuple(records))


def _moved_values(config: str, current: ParamSet, hit, ridge_held, opt_free) -> dict:
    """New values of the held masses whose ridge partners in ``hit`` are on a bound: each
    mass so that the first such length returns to mid-range, the products kept (the free
    lengths of the mass's combinations scaled by the inverse ratio, within bounds)."""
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
    return moved


def _uncertainty(setup: FitSetup, holds: Holds, fit: FitOutcome) -> Assessment:
    """The uncertainty from the last stage's Jacobian (:mod:`.uncertainty`).

    A capped last stage is differentiated again here (the Jacobian trf would have computed
    there) unless ``final_jacobian`` is False: then the Jacobian at hand is a step from the
    estimate, good for the structure (ridges, singular directions), not for sizes, and the
    sizes are NaN. Held parameters are consider parameters (their Jacobian columns at the
    estimate, on the last stage's segments)."""
    opts, out = setup.options, fit.last
    problem, sol = out.problem, out.sol
    J_final, sims = sol.jac, 0
    if sol.jac_skipped and opts.final_jacobian:
        before = problem.simulations
        J_final = problem.jac(sol.x)
        sims += problem.simulations - before
    computed = not (sol.jac_skipped and not opts.final_jacobian)
    c = sandwich_covariance(J_final, sol.fun, problem, len(fit.free), opts.regularisation,
                            opts.decimate)
    considered = [a for a, _, _ in holds.auto] + ([] if fit.released else holds.ridge)
    cov, cov_combo = c.cov, c.cov
    if considered and computed:
        # the last stage's segment length, every segment (stride 1), no regularisation rows
        hp = ResidualProblem.from_options(
            setup.config, out.params, considered, list(setup.train), setup.weights, opts,
            full_length=fit.records[-1]["segment_s"] is None, stride=1, regularised=False,
            cancel=setup.cancel, label="consider")
        Jh = hp.jac(hp.z_init)[:c.n_data]  # columns per unit of scaled held parameter
        sims += hp.simulations
        cov, cov_combo = with_consider(c, Jh, considered, holds.ridge)
    r = c.residuals
    return Assessment(summarise(c, cov, cov_combo, computed), float(0.5 * r @ r), sims)


def _method_text(records: list[dict]) -> str:
    """How the estimate was reached, in words, from the stages' records."""
    text = " + ".join(dict.fromkeys(
        f"segmented ({st['segment_s']:g} s segments from measured states)"
        if st["stage"].startswith("segmented") else (
            "full-length refinement" if st["stage"] == "full"
            else "full-length refinement with the masses released") for st in records))
    moves = [st for st in records if "masses moved" in st["stage"]]
    if any(not st.get("rejected") for st in moves):
        text += " (held masses moved once a length reached its bound)"
    elif moves:
        text += " (a move of the held masses was tried and undone: it raised the cost)"
    return text


def _result(setup: FitSetup, holds: Holds, fit: FitOutcome, final: Assessment, flags: Flags,
            combos: dict, t_start: float) -> IdentifyResult:
    """The stages' typed results assembled into an :class:`IdentifyResult`."""
    free, unc, params = fit.free, final.uncertainty, fit.last.params
    est = np.array([params[n] for n in free])
    simulations = (holds.probe_simulations + sum(st["simulations"] for st in fit.records)
                   + final.simulations)
    return IdentifyResult(
        config=setup.config, params=params, initial=setup.init, free=tuple(free),
        stderr={n: float(s) for n, s in zip(free, unc.stderr)},
        ci95=intervals(free, est, unc.stderr), correlation=unc.correlation,
        identifiable=flags.identifiable, combinations=combos, warnings=flags.warnings,
        method=_method_text(fit.records), iterations=sum(st["iterations"] for st in fit.records),
        simulations=simulations, elapsed_s=time.perf_counter() - t_start, cost=final.cost,
        stages=fit.records)
