"""Tasks on a Dask cluster (:class:`DaskExecutor`; described in :mod:`model.runtime.executor`).

Each item and the shared inputs are scattered to the cluster (as data, not inside the task
graph: trials are large) and the task submitted under a key of its stream; the stream polls
the futures' states every ``poll_s``. Scattered data dies with its worker, so an item whose
inputs died is scattered and submitted again, twice at most (:data:`RESENDS`).
"""

from __future__ import annotations

import time
import uuid
from collections import deque
from typing import TYPE_CHECKING, Callable, Sequence

from ..core.errors import ExecutorError
from .cancel import check_cancel
from .streams import TaskFailed, TaskStream, ordered_map

if TYPE_CHECKING:
    from distributed import Future

__all__ = ["DaskExecutor", "RESENDS"]

#: how often one item whose scattered inputs died with a worker is submitted again
RESENDS = 2
ENV_SCHEDULER = "IPWEC_DASK_SCHEDULER"


def _dask_task(fn, item, shared, event_name):
    """Runs on a Dask worker: ``fn`` with a cancel flag read from the stream's Event."""
    from distributed import Event

    event = Event(event_name)
    seen = {"t": 0.0, "set": False}

    def cancel():
        now = time.monotonic()
        if not seen["set"] and now - seen["t"] >= 0.5:
            seen["t"] = now
            seen["set"] = bool(event.is_set())
        return seen["set"]

    check_cancel(cancel)
    return fn(item, shared, cancel)


class DaskExecutor:
    """Tasks on a Dask cluster. ``address``: the scheduler, e.g. ``tcp://scheduler:8786``."""

    name = "dask"

    def __init__(self, address: str, *, no_worker_timeout: float = 60.0,
                 connect_timeout: float = 15.0, poll_s: float = 0.2):
        try:
            from distributed import Client
        except ImportError:
            raise ExecutorError("running jobs on a Dask cluster needs dask.distributed, an "
                                "optional part of ipwec: pip install 'ipwec[dask]' (or "
                                "leave IPWEC_DASK_SCHEDULER unset for local processes)") \
                from None
        self.address = address
        self.no_worker_timeout = float(no_worker_timeout)
        self.poll_s = poll_s
        try:
            self.client = Client(address, timeout=connect_timeout, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise ExecutorError(f"cannot reach the Dask scheduler at {address} "
                                f"({ENV_SCHEDULER}): {exc}") from None

    def describe(self) -> str:
        return f"dask ({self.address}, {len(self.workers())} workers)"

    def workers(self) -> dict:
        """The scheduler's {address: info} of the connected workers."""
        try:
            return self.client.scheduler_info(n_workers=-1).get("workers", {})
        except TypeError:  # older distributed: no n_workers argument
            return self.client.scheduler_info().get("workers", {})

    def slots(self) -> int:
        """The tasks the cluster runs at once now: its workers' threads (at least 1)."""
        return max(1, sum(int(w.get("nthreads", 1)) for w in self.workers().values()))

    def map(self, fn: Callable, items: Sequence, *, shared=None, label: str = "task",
            progress: Callable[[float, str], None] | None = None,
            cancel: Callable[[], bool] | None = None) -> list:
        return ordered_map(self, fn, items, shared=shared, label=label, progress=progress,
                           cancel=cancel, tag=" (Dask)")

    def stream(self, fn: Callable, *, shared=None, label: str = "task",
               cancel: Callable[[], bool] | None = None) -> DaskStream:
        return DaskStream(self, fn, shared, label, cancel)

    def no_workers(self, label) -> ExecutorError:
        return ExecutorError(
            f"no Dask worker has been connected to {self.address} for "
            f"{self.no_worker_timeout:g} s while {label} tasks waited; start workers "
            f"(docker compose up --scale worker=N, or dask worker {self.address})")

    def wait_for_workers(self, label, cancel) -> None:
        """Return once a worker is connected; ExecutorError after ``no_worker_timeout``."""
        t0 = time.monotonic()
        while not self.workers():
            check_cancel(cancel)
            if time.monotonic() - t0 > self.no_worker_timeout:
                raise self.no_workers(label)
            time.sleep(self.poll_s)

    def close(self) -> None:
        self.client.close()


class DaskStream(TaskStream):
    """One stream of tasks on a :class:`DaskExecutor`: per item in flight its scattered
    input and future, the finished ones not yet returned, how often each was resent."""

    def __init__(self, ex: DaskExecutor, fn: Callable, shared, label: str, cancel):
        from distributed import Event

        self.ex, self.fn, self.shared, self.label, self.cancel = ex, fn, shared, label, cancel
        tag = uuid.uuid4().hex[:12]
        self.event_name = f"ipwec-cancel-{tag}"
        self.event = Event(self.event_name, client=ex.client)
        safe = "".join(ch if ch.isalnum() else "-" for ch in label)[:40]
        self.key_prefix = f"ipwec-{safe}-{tag}"
        self.items: list = []  # by index; None once its result is taken
        self.futures: dict[int, Future] = {}
        self.refs: dict[int, Future] = {}
        self.resent: dict[int, int] = {}
        self.ready: deque = deque()  # (index, result, error) finished, not yet returned
        self.shared_ref: Future | None = None
        self.shared_sent = False
        self.no_worker_since: float | None = None

    @property
    def in_flight(self) -> int:
        return len(self.futures) + len(self.ready)

    def submit(self, item) -> int:
        i = len(self.items)
        self.items.append(item)
        if not self.shared_sent:
            self._send_shared()
        self._send(i)
        return i

    def _send_shared(self) -> None:
        """Scatter the shared inputs (again, after a worker holding them died)."""
        self.ex.wait_for_workers(self.label, self.cancel)
        if self.shared_ref is not None:
            self.shared_ref.release()  # the tasks still running on it keep it alive
        self.shared_ref = (self.ex.client.scatter([self.shared], hash=False)[0]
                           if self.shared is not None else None)
        self.shared_sent = True

    def _send(self, i: int) -> None:
        client = self.ex.client
        if i in self.refs:
            self.refs[i].release()
        self.refs[i] = client.scatter([self.items[i]], hash=False)[0]
        self.futures[i] = client.submit(
            _dask_task, self.fn, self.refs[i], self.shared_ref, self.event_name,
            key=f"{self.key_prefix}-{i}-{self.resent.get(i, 0)}", pure=False)

    def next_done(self) -> tuple[int, object]:
        if not self.in_flight:
            raise self._nothing_in_flight()
        while not self.ready:
            self._poll()
        i, result, error = self.ready.popleft()
        if error is not None:
            raise TaskFailed(self.label, i, error)
        return i, result

    def _poll(self) -> None:
        """Take what finished; resend lost items; else honour a cancel, check that workers
        are connected and sleep ``poll_s``."""
        lost = self._collect()
        if lost:
            self._resend(lost)
            return
        if self.ready:
            return
        if self.cancel is not None and self.cancel():
            self.event.set()
            self.ex.client.cancel(list(self.futures.values()))
            check_cancel(lambda: True)
        self._check_workers()
        time.sleep(self.ex.poll_s)

    def _collect(self) -> list[int]:
        """Move the finished items to ``ready`` (in index order); return the lost ones."""
        lost = []
        for i in sorted(self.futures):
            f = self.futures[i]
            st = f.status
            if st == "finished":
                try:
                    self.ready.append((i, f.result(), None))
                except Exception:  # its result died with a worker: run it again
                    lost.append(i)
                    continue
                self._forget(i)
            elif st == "error":
                self.ready.append((i, None, self._task_error(f)))
                self._forget(i)
            elif st in ("cancelled", "lost"):
                lost.append(i)
        return lost

    def _forget(self, i: int) -> None:
        self.futures.pop(i).release()
        self.refs.pop(i).release()
        self.items[i] = None

    def _resend(self, lost: list[int]) -> None:
        """Scatter and submit again the items whose inputs died with a worker (the
        scheduler cannot recompute scattered data); an item resent :data:`RESENDS` times
        already fails with ExecutorError."""
        for i in [i for i in lost if self.resent.get(i, 0) >= RESENDS]:
            self.ready.append((i, None, ExecutorError(
                f"Dask workers holding its work died {RESENDS + 1} times; the job failed, "
                f"resubmit it when the cluster at {self.ex.address} is healthy")))
            self._forget(i)
            lost.remove(i)
        if not lost:
            return
        self._send_shared()
        for i in lost:
            self.resent[i] = self.resent.get(i, 0) + 1
            self._send(i)

    def _check_workers(self) -> None:
        """Note since when no worker is connected; past ``no_worker_timeout`` cancel the
        tasks and raise ExecutorError."""
        if self.ex.workers():
            self.no_worker_since = None
        elif self.no_worker_since is None:
            self.no_worker_since = time.monotonic()
        elif time.monotonic() - self.no_worker_since > self.ex.no_worker_timeout:
            self.ex.client.cancel(list(self.futures.values()))
            raise self.ex.no_workers(self.label)

    def _task_error(self, future) -> BaseException:
        exc = future.exception()
        if type(exc).__name__ == "KilledWorker":
            return ExecutorError(
                f"the Dask workers running it died repeatedly (KilledWorker: {exc}); the "
                f"job failed, resubmit it when the workers are healthy")
        return exc

    def close(self) -> None:
        """Drop the futures and scattered data; tell still-running tasks to stop."""
        running = bool(self.futures)
        for f in [*self.futures.values(), *self.refs.values(), self.shared_ref]:
            if f is not None:
                f.release()
        self.futures.clear()
        self.refs.clear()
        self.shared_ref = None
        try:
            if running:  # cancelled or failed: running tasks stop at their next check
                self.event.set()  # (and it stays set for them to read)
            else:  # nothing runs any more: drop the event from the scheduler
                self.event.clear()
        except Exception:  # the scheduler may be gone; nothing to stop or clean up then
            pass
