"""Batches of identifications: each one a task of :mod:`model.runtime.executor` (local or
Dask)."""

from __future__ import annotations

from typing import Callable, Sequence

from ..core.params import ParamSet
from ..data.trials import Trial
from ..runtime.executor import LocalExecutor
from .fit import IdentifyResult, identify
from .options import IdentifyOptions

__all__ = ["identify_many"]


def _identify_task(train, shared, cancel):
    return identify(shared["config"], list(train), shared["options"], init=shared["init"],
                    cancel=cancel)


def identify_many(config: str, train_sets: Sequence[Sequence[Trial]],
                  options: IdentifyOptions | None = None, *, init: ParamSet | None = None,
                  executor=None, progress: Callable[[float, str], None] | None = None,
                  cancel: Callable[[], bool] | None = None) -> list[IdentifyResult]:
    """One identification per training set, with the same ``options`` and ``init`` (see
    :func:`identify`), in the order of ``train_sets``.

    On the local executor a single set runs in place with fine-grained progress; otherwise
    each set is one task and progress counts finished identifications. The results are
    the same on either executor.
    """
    ex = executor or LocalExecutor()
    if isinstance(ex, LocalExecutor) and len(train_sets) == 1:
        return [identify(config, list(train_sets[0]), options, init=init, progress=progress,
                         cancel=cancel)]
    return ex.map(_identify_task, [list(s) for s in train_sets],
                  shared={"config": config, "options": options, "init": init},
                  label="identifications", progress=progress, cancel=cancel)
