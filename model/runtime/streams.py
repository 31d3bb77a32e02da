"""Task streams: tasks submitted one at a time, their results taken as each finishes.

A stream (``executor.stream(fn, shared=..., label=..., cancel=...)``, a context manager)
runs ``fn(item, shared, cancel)`` for every item given to :meth:`TaskStream.submit`,
which returns the item's index (0, 1, 2, ... in submission order);
:meth:`TaskStream.next_done` blocks until a task finishes and returns ``(index, result)``,
and items may be submitted while others run (an adaptive search feeds its next jobs as
rows arrive). A task that raises surfaces as :class:`TaskFailed` (its index and what it
raised) from the ``next_done`` that would have returned it, after the tasks that finished
before it; a raised cancel flag as IdentificationCancelled. Leaving the stream stops what
still runs. ``executor.slots()`` says how many tasks the executor runs at once.

:func:`ordered_map` is ``Executor.map`` on a stream: every result, in item order, the
task's own exception re-raised.
"""

from __future__ import annotations

from collections import deque
from typing import Callable, Iterator, Sequence

from ..core.errors import ExecutorError, IdentificationCancelled
from .cancel import check_cancel

__all__ = ["TaskFailed", "TaskStream", "LocalStream", "ordered_map"]


class TaskFailed(ExecutorError):
    """A task raised: ``index`` is its submission index, ``error`` what it raised."""

    def __init__(self, label: str, index: int, error: BaseException):
        self.label, self.index, self.error = label, index, error
        super().__init__(f"{label} {index + 1}: {self.detail}")

    @property
    def detail(self) -> str:
        """What went wrong: the executor's own message (workers died), else the task's
        exception type and message."""
        if isinstance(self.error, ExecutorError):
            return str(self.error)
        return f"{type(self.error).__name__}: {self.error}"


class TaskStream:
    """The interface of a stream; subclasses give ``submit``, ``next_done``, ``in_flight``
    (tasks submitted and not yet returned) and ``close`` (stop what still runs)."""

    label = "task"

    def submit(self, item) -> int:
        raise NotImplementedError

    def next_done(self) -> tuple[int, object]:
        raise NotImplementedError

    @property
    def in_flight(self) -> int:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def results(self) -> Iterator[tuple[int, object]]:
        """``(index, result)`` as each task finishes, until none is in flight (items
        submitted meanwhile included)."""
        while self.in_flight:
            yield self.next_done()

    def _nothing_in_flight(self) -> ExecutorError:
        return ExecutorError(f"{self.label}: next_done() with no task in flight")

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class LocalStream(TaskStream):
    """Tasks in this process, one at a time, each run when its result is asked for."""

    def __init__(self, fn: Callable, shared=None, label: str = "task",
                 cancel: Callable[[], bool] | None = None):
        self.fn, self.shared, self.label, self.cancel = fn, shared, label, cancel
        self._queue: deque = deque()
        self._submitted = 0

    def submit(self, item) -> int:
        self._queue.append((self._submitted, item))
        self._submitted += 1
        return self._submitted - 1

    @property
    def in_flight(self) -> int:
        return len(self._queue)

    def next_done(self) -> tuple[int, object]:
        if not self._queue:
            raise self._nothing_in_flight()
        i, item = self._queue.popleft()
        check_cancel(self.cancel)
        try:
            return i, self.fn(item, self.shared, self.cancel)
        except IdentificationCancelled:
            raise
        except Exception as exc:
            raise TaskFailed(self.label, i, exc) from exc

    def close(self) -> None:
        self._queue.clear()


def ordered_map(executor, fn: Callable, items: Sequence, *, shared=None, label: str = "task",
                progress: Callable[[float, str], None] | None = None,
                cancel: Callable[[], bool] | None = None, tag: str = "") -> list:
    """Every ``fn(item, shared, cancel)`` on ``executor``'s stream, in item order;
    ``progress(fraction, "label k/n" + tag)`` as each finishes. A task's exception is
    raised as the task raised it; the executor's (workers died) as TaskFailed."""
    items = list(items)
    n = len(items)
    if not n:
        return []
    check_cancel(cancel)
    out: list = [None] * n
    with executor.stream(fn, shared=shared, label=label, cancel=cancel) as stream:
        for item in items:
            stream.submit(item)
        try:
            for k, (i, result) in enumerate(stream.results(), 1):
                out[i] = result
                if progress is not None:
                    progress(k / n, f"{label} {k}/{n}{tag}")
        except TaskFailed as exc:  # the task's own exception; the executor's, named
            raise (exc if isinstance(exc.error, ExecutorError) else exc.error) from None
    return out
