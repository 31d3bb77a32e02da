"""Batches of identifications: each one a task of :mod:`model.executor` (local or Dask)."""

from __future__ import annotations

from typing import Callable, Sequence

from ..runtime.executor import LocalExecutor
from .fit import IdentifyResult, identify
from ..data.trials import Trial

__all__ = ["identify_many"]


def _identify_task(train, shared, cancel):
    return identify(shared["config"], list(train), cancel=cancel, **shared["options"])


def identify_many(config: str, train_sets: Sequence[Sequence[Trial]], *, executor=None,
                  progress: Callable[[float, str], None] | None = None,
                  cancel: Callable[[], bool] | None = None, **options) -> list[IdentifyResult]:
    """One identification per training set, with the same ``options`` (see ``identify``).

    On the local executor a single set runs in place with fine-grained progress; otherwise
    each set is one task and progress counts finished identifications. The results are
    the same on either executor.
    """
    ex = executor or LocalExecutor()
    if isinstance(ex, LocalExecutor) and len(train_sets) == 1:
        return [identify(config, list(train_sets[0]), progress=progress, cancel=cancel,
                         **options)]
    return ex.map(_identify_task, [list(s) for s in train_sets],
                  shared={"config": config, "options": options}, label="identifications",
                  progress=progress, cancel=cancel)
