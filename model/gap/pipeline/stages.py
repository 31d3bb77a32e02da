"""The values the stages of the diagnosis hand each other, and its result.

In the order the stages make them: the model the gap is measured from (:class:`Baseline`)
and the trials (:class:`TrialSet`); the baseline's residuals against the noise floor
(:class:`Residuals`, with its validation energies on each basis, :class:`GapEnergy`); the
screen of the catalogue (:class:`Screened`); the re-identified candidates scored on the
validation trials (:class:`Scored`, a :class:`Score` per basis); the leader's refinement
(:class:`Refined`) and the effects chosen (:class:`Selection`, :class:`SecondLook`,
:class:`Choice`); a baseline refined when no effect explains it (:class:`Polished`); and the
result (:class:`GapResult`).

A *basis* (:data:`Basis`) is how a model is scored on the validation trials: ``free_run``,
each trial simulated from its start (the paper's validation), or ``short``, short
simulations from measured states (:class:`~model.gap.pipeline.prediction.ShortSims`).
Scores and energies of the two are the same kind of value, one of each per model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ...core.params import ParamSet
from ...data.trials import Trial
from .key import Key
from .prediction import ShortSims
from .refit import RefitData, RefitResult
from .screen import Candidate

__all__ = ["Basis", "FREE_RUN", "SHORT", "BASES", "GapResult", "Baseline", "TrialSet",
           "GapEnergy", "Residuals", "Screened", "Score", "Scored", "Refined", "Selection",
           "SecondLook", "Polished", "Choice"]

#: how a model is scored on the validation trials (the strings the report writes)
Basis = Literal["free_run", "short"]
FREE_RUN: Basis = "free_run"
SHORT: Basis = "short"
BASES: tuple[Basis, Basis] = (FREE_RUN, SHORT)


@dataclass
class GapResult:
    """The report (``document``, JSON-ready) and the trajectories behind its plots."""

    document: dict
    trials: dict  # name -> Trial (train_1.., validation_1..)
    baseline_sims: dict  # name -> SimulationResult of the baseline
    augmented_sims: dict  # validation name -> SimulationResult of the chosen model
    floors: dict  # name -> channel -> noise floor


@dataclass(frozen=True)
class Baseline:
    """The model the gap is measured from."""

    params: ParamSet
    free: list[str]  # its fitted parameters (a refit frees those of an effect's joint)
    info: dict  # the report's "baseline" entry without the parameters: source, method, warnings


@dataclass(frozen=True)
class TrialSet:
    """The trials by report name (train_1.., validation_1..) and what is scored on them."""

    named: dict[str, Trial]
    role_of: dict[str, str]  # name -> "train" | "validation"
    validation: dict[str, Trial]
    channels: list[str]  # measured channels present in the validation trials


@dataclass(frozen=True)
class GapEnergy:
    """The baseline's validation energies on one basis: what a model's are measured against."""

    energy: dict  # channel -> (residual, floor, signal) energy over the validation trials
    dof: dict  # channel -> effective degrees of freedom of that energy (the log-odds' weights)


@dataclass(frozen=True)
class Residuals:
    """A baseline's residuals against the noise floor (the "where" stage)."""

    sims: dict  # name -> SimulationResult
    floors: dict  # name -> channel -> floor
    where: dict  # the report's "where" entry
    fit_before: dict  # channel -> validation fit %
    fit_ceiling: dict  # channel -> noise-limited validation fit %
    #: the free runs' energies (each channel's dof from its Where test) and the short
    #: simulations' (their own dof)
    free_run: GapEnergy
    short: GapEnergy
    energy: float  # validation residual energy of the free runs, each channel in floors, summed
    floor: float  # the floor's, likewise (the number of channels)
    short_sims: ShortSims  # short simulations from measured states over the validation trials
    gap_channels: list  # the validation channels whose gap is significant
    significant: bool  # the validation gap counts (where significant, energy > gap_ratio floors)

    def on(self, by: Basis) -> GapEnergy:
        """The energies on that basis."""
        return self.free_run if by == FREE_RUN else self.short


@dataclass(frozen=True)
class Screened:
    """The screen of the catalogue: what the refits need, and the candidates ranked."""

    data: RefitData
    candidates: list[Candidate]


@dataclass(frozen=True)
class Score:
    """A model's score on one basis of the validation trials, against the baseline's gap."""

    energy: dict  # channel -> (residual, floor, signal) energy on the validation trials
    closure: float  # share of the validation gap closed (1: down to the floor)
    gain: float  # drop of the validation residual energy, in floor energies


@dataclass(frozen=True)
class Scored:
    """A re-identified model scored on the validation trials."""

    params: ParamSet
    refit: RefitResult  # the re-identification that gave ``params``
    free_run: Score
    short: Score
    fit: dict  # channel -> validation fit % of the free runs
    sims: dict  # validation name -> SimulationResult (the free runs)
    channel_closure: dict  # channel -> share of that channel's own free-run gap closed

    def on(self, by: Basis) -> Score:
        """The score on that basis."""
        return self.free_run if by == FREE_RUN else self.short


@dataclass(frozen=True)
class Refined:
    """The re-identified candidates after the leader's refinement, and its trail entry."""

    evaluated: dict[Key, Scored]
    step: list  # the trail entries, the leader's first


@dataclass(frozen=True)
class Selection:
    """The effects chosen so far (keys in order) and the model with them (None: none);
    ``nested``: with several effects, the model after each one was added (the last is
    ``best``), for each effect's share of the closure."""

    chosen: list[Key]
    best: Scored | None
    nested: tuple = ()

    def models(self) -> list[Scored]:
        """The nested models, the first effect's first (just ``best`` for one effect)."""
        if self.best is None:
            return []
        return list(self.nested) if self.nested else [self.best]


@dataclass(frozen=True)
class SecondLook:
    """The selection after looking for one more effect, and its trail entry (None when
    the screen found no further candidate)."""

    selection: Selection
    step: dict | None


@dataclass(frozen=True)
class Polished:
    """The baseline refined on full-length simulations and its residuals."""

    base: Baseline
    gap: Residuals


@dataclass(frozen=True)
class Choice:
    """The re-identified candidates after refinement, the basis that decides, the ranking
    on it and the effects chosen."""

    evaluated: dict[Key, Scored]
    by: Basis
    ranked: list[tuple[Key, Scored]]
    selection: Selection
    #: the held-out likelihood-ratio tests of the best candidate
    #: (:func:`model.gap.pipeline.matched.matched_test`)
    matched: dict
    #: the free run's near tie the short simulations decided
    #: (:func:`model.gap.pipeline.choice.near_tie`), scored against the first baseline, as
    #: ``by`` is
    tie: dict | None = None
