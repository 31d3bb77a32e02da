"""How an identification runs: one frozen options object for :func:`identify`.

The fields are the settings of the staged fit (see :mod:`model.identification.fit`); each is
checked once, here, when the options are made, so a bad setting fails before any simulation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

from ..core.errors import ConfigError

__all__ = ["IdentifyOptions", "METHODS"]

#: the stage plans :func:`identify` knows
METHODS = ("segmented+full", "segmented", "full")


@dataclass(frozen=True)
class IdentifyOptions:
    """Settings of one identification (times in s, frequencies in Hz).

    ``free`` or ``fixed``: which parameters to estimate (default: all but rig constants);
    give one of them, not both. With neither, parameters the data cannot separate are held
    and reported, and each structural ridge's mass is held while optimising.
    ``weights``: per channel, a factor (>= 0) multiplying the default 1/RMS normalisation.
    ``method``: ``segmented+full`` (default), ``segmented`` or ``full``.
    ``segment_s``: segment length of the segmented stages. ``decimate``: every k-th sample
    enters the residuals.
    ``max_iterations``: evaluation cap of the first stage; ``refine_iterations``: of the
    full-length refinement after a segmented stage (and of a stage releasing held masses).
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
    ``regularisation``: weight of a penalty pulling scaled parameters toward the start; the
    default 1e-8 is far too weak to move an estimate the data determine, but it pins the
    directions the data cannot see, so the optimiser stops instead of wandering along
    them.

    ``jacobian``: "auto" (the cheaper of the two below for each problem), "sensitivity"
    (forward sensitivities of the integrator) or "fd" (finite differences, the check path);
    None: the process default
    (:data:`model.identification.residuals.DEFAULT_JACOBIAN`, ``IPWEC_JACOBIAN``). The
    estimates agree within a small fraction of their standard errors.

    The sequences are stored as tuples, ``weights`` as a copy (left out of the hash).
    Raises ConfigError, when made, on a setting that cannot work.
    """

    free: Sequence[str] | None = None
    fixed: Sequence[str] | None = None
    weights: Mapping[str, float] | None = field(default=None, hash=False)
    method: str = "segmented+full"
    segment_s: float = 10.0
    decimate: int = 20
    regularisation: float = 1e-8
    max_iterations: int = 30
    refine_iterations: int = 10
    input_filter_hz: float | None = 20.0
    segment_stride: int = 1
    moved_iterations: int | None = None
    final_jacobian: bool = True
    jacobian: str | None = None

    def __post_init__(self):
        for name in ("free", "fixed"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, tuple(value))
        if self.weights is not None:
            object.__setattr__(self, "weights", dict(self.weights))
        if self.method not in METHODS:
            raise ConfigError(f"unknown method {self.method!r}: segmented+full, segmented or full")
        if self.jacobian is not None and self.jacobian not in ("auto", "sensitivity", "fd"):
            raise ConfigError(f"jacobian must be 'auto', 'sensitivity' or 'fd', got "
                              f"{self.jacobian!r}")
        mi = self.moved_iterations
        if mi is not None and not (isinstance(mi, int) and mi >= 1):
            raise ConfigError(f"moved_iterations must be a whole number >= 1, got {mi!r}")
        st = self.segment_stride
        if not (isinstance(st, int) and st >= 1):
            raise ConfigError(f"segment_stride must be a whole number >= 1, got {st!r}")
        if self.free is not None and self.fixed is not None:
            raise ConfigError("give free or fixed, not both")
        for ch, f in (self.weights or {}).items():
            if not (f >= 0 and math.isfinite(f)):
                raise ConfigError(f"weight for {ch!r} must be >= 0")
