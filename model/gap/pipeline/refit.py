"""Re-identification of candidate effects: a small staged identification for the gap.

:func:`refit` re-identifies a :class:`RefitJob`'s effects (all their parameters) together
with the baseline parameters of the joints they act on, the rest of the baseline held, on
the training trials of a :class:`RefitData`. As identification does: a segmented stage
(from measured states, robust), then a full-length stage, which is what pins damping and
friction levels down. The identification settings (segment length, decimation,
regularisation, segment stride, the segmented stage's cap) are an
:class:`~model.identification.options.IdentifyOptions`
(:func:`model.gap.pipeline.candidates.refit_options`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from ...core.effects import qualified
from ...core.params import ParamSet
from ...data.trials import Trial
from ...identification.options import IdentifyOptions
from ...identification.residuals import ResidualProblem, solve
from .profile import profile_problem, profile_start, profiled_ratio
from .screen import JOINT_PARAMS, refit_params

__all__ = ["RefitData", "RefitJob", "RefitStage", "RefitResult", "refit", "profile_ratio",
           "SEGMENT_STRIDE", "FTOL"]

#: the screen and the refits use every k-th segment in their segmented stages (plenty for a
#: signature's size and its spread, or a candidate's ranking; half the simulations)
SEGMENT_STRIDE = 2
#: relative cost change at which a refit stage stops (scipy's ``ftol``)
FTOL = 1e-6


@dataclass(frozen=True)
class RefitData:
    """What every candidate re-identification needs (shipped once to the executor)."""

    config: str
    baseline: ParamSet
    base_free: list[str]  # the baseline's fitted parameters
    train: list[Trial]  # the training trials, inputs filtered as identification does
    weights: dict  # channel -> residual weight (1/RMS over ``train``, as identification's)
    options: IdentifyOptions  # the settings (candidates.refit_options)
    #: channel -> residual weight of the screens: 1/(noise floor RMS), so that the screen
    #: weighs each channel by its own noise (None: ``weights``)
    screen_weights: dict | None = None


@dataclass(frozen=True)
class RefitJob:
    """One re-identification: these effects from ``start`` (default the baseline)."""

    effects: list
    label: str
    start: ParamSet | None = None
    segmented: bool = True  # a segmented stage first (``options.max_iterations``)
    full_iterations: int = 0  # full-length iterations, every baseline parameter free if > 0
    #: a global profile of each effect's parameters first (:mod:`model.gap.pipeline.profile`)
    profile: bool = False
    #: extra-torque terms re-identified too (beyond the catalogue, :mod:`model.gap.discovery`):
    #: their coefficients from the values given, with their joints' baseline parameters
    terms: tuple = ()


@dataclass(frozen=True)
class RefitStage:
    """One stage of a refit: ``segmented`` or ``full``, its evaluations, scipy's message."""

    stage: str
    iterations: int
    status: str

    def to_dict(self) -> dict:
        return {"stage": self.stage, "iterations": self.iterations, "status": self.status}


@dataclass(frozen=True)
class RefitResult:
    """A refit's estimate, the parameters it freed (those of the last stage), its
    evaluations and simulations over all stages, and the stages run."""

    params: ParamSet
    free: tuple[str, ...]
    iterations: int
    simulations: int
    stages: tuple[RefitStage, ...]
    profile: tuple = ()  # the profile's record per effect (:func:`profile_start`)

    def to_dict(self) -> dict:
        """The report's ``refit`` entry of a candidate (without the parameters)."""
        return {"free": list(self.free), "iterations": self.iterations,
                "simulations": self.simulations,
                "stages": [st.to_dict() for st in self.stages],
                "profile": list(self.profile)}


def _free_names(config, effects, base_free, all_free: bool,
                terms=()) -> tuple[list[str], list[str]]:
    """The parameters of the segmented and of the full-length stage: every parameter of
    the effects (shape parameters too: the screen's grid value is only a start) and the
    baseline parameters of their joints (:func:`model.gap.pipeline.screen.refit_params`), every
    term's coefficient and its joint's baseline parameters; at full length every baseline
    one if ``all_free`` (a final refinement)."""
    free = []
    for e in effects:
        free += [qualified(e.name, e.location, p) for p in e.params]
        free += [n for n in refit_params(config, e.name, e.location)
                 if n in base_free and n not in free]
    for t in terms:
        free += [t.name] + [n for n in JOINT_PARAMS[t.joint] if n in base_free and n not in free]
    free_full = free + [n for n in base_free if n not in free] if all_free else free
    return free, free_full


def profile_ratio(effect, data: RefitData, cancel: Callable[[], bool] | None = None) -> float:
    """:func:`model.gap.pipeline.profile.profiled_ratio` of one effect (an
    :class:`~model.core.effects.Effect`) from ``data.baseline``, with its joint's fitted
    parameters profiled out (a task of :mod:`model.runtime.executor`)."""
    joint = [n for n in refit_params(data.config, effect.name, effect.location)
             if n in data.base_free]
    problem = profile_problem(data.config, effect.name, data.baseline, joint, list(data.train),
                              data.weights, data.options, cancel=cancel,
                              label=f"rank {effect.name}")
    return profiled_ratio(problem, data.baseline, effect, joint)


def refit(job: RefitJob, data: RefitData,
          cancel: Callable[[], bool] | None = None) -> RefitResult:
    """Re-identify ``job.effects`` on ``data.train`` from ``job.start`` (default the
    baseline; an effect it lacks is added): a segmented stage (if ``job.segmented``, capped
    at ``data.options.max_iterations``), then ``job.full_iterations`` full-length ones
    with every baseline parameter free. The signature of a task of
    :mod:`model.runtime.executor` (``cancel()`` True: IdentificationCancelled)."""
    start = job.start or data.baseline
    have = {(e.name, e.location) for e in start.effects}
    current = start.replace(effects=[*start.effects, *[e for e in job.effects
                                                       if (e.name, e.location) not in have]],
                            terms=[*start.terms, *[t for t in job.terms if t.name not in
                                                   {u.name for u in start.terms}]])
    free, free_full = _free_names(data.config, job.effects, data.base_free,
                                  job.full_iterations > 0, job.terms)
    records, simulations = [], 0
    for effect in (job.effects if job.profile else ()):
        joint = [n for n in refit_params(data.config, effect.name, effect.location)
                 if n in data.base_free]
        problem = profile_problem(data.config, effect.name, current, joint, list(data.train),
                                  data.weights, data.options, cancel=cancel,
                                  label=job.label + " profile")
        current, rec = profile_start(problem, current, effect, joint)
        records.append({"effect": effect.name, "location": effect.location, **rec})
        simulations += problem.simulations
    plan = (("segmented", data.options.max_iterations if job.segmented else 0, free),
            ("full", job.full_iterations, free_full))
    iterations = 0
    stages = []
    for stage, iters, names in plan:
        if iters <= 0:
            continue
        problem = ResidualProblem.from_options(
            data.config, current, names, list(data.train), data.weights, data.options,
            full_length=stage == "full", cancel=cancel, label=job.label)
        sol = solve(problem, iters, ftol=FTOL)
        current = problem.params_at(sol.x)
        iterations += int(sol.nfev)
        simulations += problem.simulations
        stages.append(RefitStage(stage, int(sol.nfev), sol.message))
    return RefitResult(current, tuple(free_full), iterations, simulations, tuple(stages),
                       tuple(records))
