"""The request a diagnosis runs: its checks, its named trials, and what every stage shares.

:class:`Run` carries the request (configuration, rules, seed, trials, the catalogue pairs
screened) and the hooks (progress, cancel, executor) to every stage after the baseline.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Callable

from ...core.configs import MEASURED, check_config
from ...core.errors import ConfigError
from ...runtime.executor import DaskExecutor, LocalExecutor
from .key import Key
from .rules import GapRules
from .screen import candidate_list
from .stages import TrialSet

__all__ = ["Run", "check_request", "trial_set", "reporter", "timed"]


@dataclass(frozen=True)
class Run:
    """The request and hooks every stage after the baseline shares."""

    config: str
    rules: GapRules
    seed: int
    trials: TrialSet
    pairs: list[Key]  # the catalogue (effect, location) pairs screened
    report: Callable[[float, str], None]
    cancel: Callable[[], bool] | None
    executor: LocalExecutor | DaskExecutor


def check_request(config, train, validation, effects) -> list[Key]:
    """Validate the request; returns the (effect, location) pairs to screen."""
    check_config(config)
    if not train:
        raise ConfigError("gap diagnosis needs at least one training trial")
    if not validation:
        raise ConfigError("gap diagnosis needs at least one validation trial; the "
                          "validation trials are never fitted, only scored")
    return candidate_list(config, effects)


def trial_set(config, train, validation) -> TrialSet:
    """Name the trials train_1.., validation_1.. and find the channels to score."""
    named = {f"train_{i + 1}": t for i, t in enumerate(train)}
    named.update({f"validation_{i + 1}": t for i, t in enumerate(validation)})
    role_of = {k: ("train" if k.startswith("train") else "validation") for k in named}
    vtrials = {k: named[k] for k in named if role_of[k] == "validation"}
    channels = [c for c in MEASURED[config] if any(t.has(c) for t in validation)]
    return TrialSet(named, role_of, vtrials, channels)


def reporter(progress):
    """The progress hook, clipped to [0, 0.99] (1 is the caller's: the job is done)."""
    def report(frac, msg):
        if progress is not None:
            progress(min(max(frac, 0.0), 0.99), msg)
    return report


@contextmanager
def timed(timings: dict, name: str):
    """Record the seconds the block takes as ``timings[name]``."""
    t0 = time.perf_counter()
    yield
    timings[name] = time.perf_counter() - t0
