"""Exceptions raised by the model package, each with a message a user can act on."""

from __future__ import annotations

__all__ = [
    "TrialTooLarge",
    "IpwecError",
    "ParameterError",
    "ConfigError",
    "TrialError",
    "SimulationDiverged",
    "IdentificationCancelled",
    "ExecutorError",
]


class IpwecError(ValueError):
    """Base class of every error the model package raises on bad input."""


class ConfigError(IpwecError):
    """An unknown configuration or model variant was named."""


class ParameterError(IpwecError):
    """A parameter is unknown, non-finite, physically impossible or outside its bounds.

    ``name`` holds the offending parameter's name (or ``None`` for whole-set problems).
    """

    def __init__(self, message: str, name: str | None = None):
        super().__init__(message)
        self.name = name


class TrialError(IpwecError):
    """A trial file or array cannot be used; the message names the row or column."""

    def __init__(self, message: str, column: str | None = None, row: int | None = None):
        super().__init__(message)
        self.column = column
        self.row = row


class TrialTooLarge(TrialError):
    """A trial file with more rows than the reader was allowed to take (``max_rows``)."""


class SimulationDiverged(IpwecError):
    """The integration produced a non-finite state.

    ``t`` is the time (s) of the first non-finite sample, ``index`` its sample index.
    """

    def __init__(self, message: str, t: float, index: int):
        super().__init__(message)
        self.t = t
        self.index = index


class IdentificationCancelled(IpwecError):
    """The cancel flag was raised; the identification stopped between simulations."""


class ExecutorError(IpwecError):
    """The Dask cluster could not run the work (unreachable, no workers, workers died)."""
