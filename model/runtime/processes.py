"""Tasks in local worker processes (:class:`ProcessExecutor`), a stream each.

Each stream starts its own pool of ``workers`` processes in the ``spawn`` context (the
parent has numba and BLAS threads, which a fork would copy mid-state) and gives every
process ``fn``, the shared inputs and the stream's cancel event once, when it starts; a
task sends only its item. A raised cancel flag sets the event the tasks poll through their
``cancel()``; leaving a stream with tasks still running terminates its processes (a task
that never polls would otherwise run on). A worker process that dies (killed, out of
memory) breaks the pool: the task that reports it fails with :class:`ExecutorError`.
"""

from __future__ import annotations

import multiprocessing
from collections import deque
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Callable, Sequence

from ..core.errors import ConfigError, ExecutorError, IdentificationCancelled
from .cancel import check_cancel
from .streams import TaskFailed, TaskStream, ordered_map

__all__ = ["ProcessExecutor"]

#: how often (s) a stream waiting for results checks the caller's cancel flag
POLL_S = 0.2

_TASK: dict = {}  # in a worker process: the stream's fn, shared inputs and cancel event


def _start_worker(fn, shared, event) -> None:
    _TASK.update(fn=fn, shared=shared, event=event)


def _process_task(item):
    cancel = _TASK["event"].is_set
    check_cancel(cancel)
    return _TASK["fn"](item, _TASK["shared"], cancel)


class ProcessExecutor:
    """Tasks in ``workers`` local processes (whole tasks each; ``fn`` must be a
    module-level function and ``shared`` and the items picklable)."""

    name = "processes"

    def __init__(self, workers: int):
        if isinstance(workers, bool) or int(workers) != workers or workers < 1:
            raise ConfigError(f"workers must be a positive integer, got {workers!r}")
        self.workers = int(workers)

    def describe(self) -> str:
        return f"local processes ({self.workers})"

    def slots(self) -> int:
        return self.workers

    def map(self, fn: Callable, items: Sequence, *, shared=None, label: str = "task",
            progress: Callable[[float, str], None] | None = None,
            cancel: Callable[[], bool] | None = None) -> list:
        return ordered_map(self, fn, items, shared=shared, label=label, progress=progress,
                           cancel=cancel)

    def stream(self, fn: Callable, *, shared=None, label: str = "task",
               cancel: Callable[[], bool] | None = None) -> ProcessStream:
        return ProcessStream(self.workers, fn, shared, label, cancel)

    def close(self) -> None:
        pass


class ProcessStream(TaskStream):
    """One stream on its own process pool: the futures in flight, by index, and the
    finished ones not yet returned."""

    def __init__(self, workers: int, fn: Callable, shared, label: str, cancel):
        ctx = multiprocessing.get_context("spawn")
        self.label, self.cancel = label, cancel
        self.event = ctx.Event()
        self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                        initializer=_start_worker,
                                        initargs=(fn, shared, self.event))
        self.futures: dict[Future, int] = {}
        self.ready: deque = deque()  # (index, future), finished
        self._submitted = 0

    @property
    def in_flight(self) -> int:
        return len(self.futures) + len(self.ready)

    def submit(self, item) -> int:
        self.futures[self.pool.submit(_process_task, item)] = self._submitted
        self._submitted += 1
        return self._submitted - 1

    def next_done(self) -> tuple[int, object]:
        if not self.in_flight:
            raise self._nothing_in_flight()
        while not self.ready:
            if self.cancel is not None and self.cancel():
                self.event.set()
                check_cancel(lambda: True)
            done, _ = wait(self.futures, timeout=POLL_S, return_when=FIRST_COMPLETED)
            for i, f in sorted((self.futures.pop(f), f) for f in done):
                self.ready.append((i, f))
        i, f = self.ready.popleft()
        try:
            return i, f.result()
        except IdentificationCancelled:
            raise
        except BrokenProcessPool:
            raise TaskFailed(self.label, i, ExecutorError(
                "a worker process died while this task or another one ran (killed, out of "
                "memory or crashed)")) from None
        except Exception as exc:
            raise TaskFailed(self.label, i, exc) from exc

    def close(self) -> None:
        """Stop the pool; with tasks still running, set the cancel event and terminate
        the processes (their results would be dropped)."""
        if self.futures:
            self.event.set()
            for f in self.futures:
                f.cancel()
            # ProcessPoolExecutor (before Python 3.14's terminate_workers) has no public
            # way to stop a running task
            for p in list((getattr(self.pool, "_processes", None) or {}).values()):
                p.terminate()
        self.futures.clear()
        self.pool.shutdown(wait=True, cancel_futures=True)
