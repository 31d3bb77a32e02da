"""Where the model's independent tasks run: in this process, in local processes, or on a
Dask cluster.

A task is a module-level function ``fn(item, shared, cancel)``: ``item`` is one piece of the
work (a chunk of sweep frequencies, a candidate effect to re-identify, one identification
of a batch, one gap case of a matrix), ``shared`` the large read-only inputs every item
needs (trials, parameters; sent to each process or the cluster once), ``cancel()`` the
cancel flag, to be checked between simulation chunks. Every executor has

- ``map(fn, items, shared=, label=, progress=, cancel=)``: the results in item order, at
  the end; ``progress(fraction, message)`` as tasks finish; IdentificationCancelled when
  ``cancel()`` says so; a task's exception raised as it raised it;
- ``stream(fn, shared=, label=, cancel=)``: a :class:`~model.runtime.streams.TaskStream`
  (``submit(item) -> index``, ``next_done() -> (index, result)`` as each task finishes,
  ``results()``; a task's exception as :class:`~model.runtime.streams.TaskFailed` with its
  index), for work that keeps each result as it comes (a resumable gap matrix);
- ``slots()``: how many tasks it runs at once; ``describe()``; ``close()``.

The executors:

- :class:`LocalExecutor` (default) runs the tasks one after another in this process; the
  simulations inside a task already use every core (numba threads).
- :class:`~model.runtime.processes.ProcessExecutor` runs them in ``workers`` spawned local
  processes, whole tasks each (the gap matrix's ``--workers``).
- :class:`~model.runtime.dask_cluster.DaskExecutor` submits them to a ``distributed``
  scheduler (``tcp://host:8786``). Cancelling sets a Dask ``Event`` the running tasks poll
  (at most every 0.5 s) and cancels the tasks not yet started. A task whose worker dies is
  retried on another worker by the scheduler (up to its ``allowed-failures``); a task whose
  scattered inputs died with a worker is submitted again (twice at most). After that, or
  if no worker is connected for ``no_worker_timeout`` s, the work fails with
  :class:`ExecutorError`; it never hangs.

:func:`make_executor` picks one from a setting: the ``IPWEC_DASK_SCHEDULER`` environment
variable unless an address is given. The CLI and the server use the same setting.
"""

from __future__ import annotations

import os
from typing import Callable, Sequence

from ..core.errors import ConfigError
from .cancel import check_cancel
from .dask_cluster import ENV_SCHEDULER, DaskExecutor
from .processes import ProcessExecutor
from .streams import LocalStream, TaskFailed, TaskStream

__all__ = ["LocalExecutor", "ProcessExecutor", "DaskExecutor", "TaskStream", "TaskFailed",
           "make_executor", "ENV_SCHEDULER"]


class LocalExecutor:
    """Tasks in this process, in order."""

    name = "local"

    def describe(self) -> str:
        return "local (this process)"

    def map(self, fn: Callable, items: Sequence, *, shared=None, label: str = "task",
            progress: Callable[[float, str], None] | None = None,
            cancel: Callable[[], bool] | None = None) -> list:
        out = []
        for i, item in enumerate(items):
            check_cancel(cancel)
            out.append(fn(item, shared, cancel))
            if progress is not None:
                progress((i + 1) / len(items), f"{label} {i + 1}/{len(items)}")
        return out

    def stream(self, fn: Callable, *, shared=None, label: str = "task",
               cancel: Callable[[], bool] | None = None) -> LocalStream:
        return LocalStream(fn, shared, label, cancel)

    def slots(self) -> int:
        return 1

    def close(self) -> None:
        pass


def make_executor(address: str | None = None, *, workers: int = 1, **kw):
    """The Dask executor if ``address`` (else ``$IPWEC_DASK_SCHEDULER``) is set, else
    ``workers`` local processes (:class:`ProcessExecutor`) when above 1, else this process.

    ``kw`` goes to :class:`DaskExecutor`. Raises ConfigError for ``workers`` > 1 with a
    scheduler (the cluster's workers run the tasks), ExecutorError if it cannot be reached.
    """
    address = address if address is not None else os.environ.get(ENV_SCHEDULER, "")
    address = address.strip()
    if not address or address.lower() == "local":
        return ProcessExecutor(workers) if workers != 1 else LocalExecutor()
    if workers != 1:
        raise ConfigError(f"{workers} local worker processes and the Dask scheduler "
                          f"{address} are two places to run; the cluster's workers run the "
                          f"tasks (for local processes leave the scheduler unset or 'local')")
    return DaskExecutor(address, **kw)
