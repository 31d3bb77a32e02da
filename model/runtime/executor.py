"""Where the model's independent tasks run: in this process, or on a Dask cluster.

A task is a module-level function ``fn(item, shared, cancel)``: ``item`` is one piece of the
work (a chunk of sweep frequencies, a candidate effect to re-identify, one identification
of a batch), ``shared`` the large read-only inputs every item needs (trials, parameters;
sent to the cluster once), ``cancel()`` the cancel flag, to be checked between simulation
chunks. ``Executor.map`` returns the results in item order, reports
``progress(fraction, message)`` as tasks finish and raises IdentificationCancelled when
``cancel()`` says so.

- :class:`LocalExecutor` (default) runs the tasks one after another in this process; the
  simulations inside a task already use every core (numba threads).
- :class:`DaskExecutor` submits them to a ``distributed`` scheduler (``tcp://host:8786``).
  Cancelling sets a Dask ``Event`` the running tasks poll (at most every 0.5 s) and
  cancels the tasks not yet started. A task whose worker dies is retried on another worker
  by the scheduler (up to its ``allowed-failures``); a task whose scattered inputs died
  with a worker is submitted again (twice at most). After that, or if no worker is
  connected for ``no_worker_timeout`` s, the map fails with :class:`ExecutorError`; it
  never hangs.

:func:`make_executor` picks one from a setting: the ``IPWEC_DASK_SCHEDULER`` environment
variable unless an address is given. The CLI and the server use the same setting.
"""

from __future__ import annotations

import os
import time
import uuid
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, Sequence

from ..core.errors import ExecutorError
from .cancel import check_cancel

if TYPE_CHECKING:
    from distributed import Future

__all__ = ["LocalExecutor", "DaskExecutor", "make_executor", "ENV_SCHEDULER"]

ENV_SCHEDULER = "IPWEC_DASK_SCHEDULER"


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

    def close(self) -> None:
        pass


def _dask_task(fn, item, shared, event_name):
    """Runs on a Dask worker: ``fn`` with a cancel flag read from the job's Event."""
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


@dataclass
class _DaskMap:
    """The state of one :meth:`DaskExecutor.map`: per item its scattered input, future and
    result; the items still pending; how often lost items were submitted again."""

    fn: Callable
    items: list
    shared: object
    label: str
    event_name: str
    key_prefix: str
    shared_ref: Future | None = None
    futures: list = field(init=False)
    item_refs: list = field(init=False)
    results: list = field(init=False)
    pending: set = field(init=False)
    resubmits: int = 0

    def __post_init__(self):
        n = len(self.items)
        self.futures, self.item_refs, self.results = [None] * n, [None] * n, [None] * n
        self.pending = set(range(n))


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
        return f"dask ({self.address}, {len(self._workers())} workers)"

    def _workers(self) -> dict:
        try:
            return self.client.scheduler_info(n_workers=-1).get("workers", {})
        except TypeError:  # older distributed: no n_workers argument
            return self.client.scheduler_info().get("workers", {})

    def map(self, fn: Callable, items: Sequence, *, shared=None, label: str = "task",
            progress: Callable[[float, str], None] | None = None,
            cancel: Callable[[], bool] | None = None) -> list:
        from distributed import Event

        items = list(items)
        n = len(items)
        if not n:
            return []
        check_cancel(cancel)
        tag = uuid.uuid4().hex[:12]
        event_name = f"ipwec-cancel-{tag}"
        event = Event(event_name, client=self.client)
        safe = "".join(ch if ch.isalnum() else "-" for ch in label)[:40]
        run = _DaskMap(fn=fn, items=items, shared=shared, label=label, event_name=event_name,
                       key_prefix=f"ipwec-{safe}-{tag}")
        try:
            self._submit(run, range(n), 0, cancel)
            self._wait(run, event, progress, cancel)
        finally:
            self._release(run, event)
        if progress is not None:
            progress(1.0, f"{label} {n}/{n} (Dask)")
        return run.results

    def _submit(self, run: _DaskMap, indices, attempt: int, cancel) -> None:
        """Scatter the inputs and submit the items ``indices`` (attempt 0, then 1, 2)."""
        self._wait_for_workers(run.label, cancel)
        # the inputs go to the cluster as data, not inside the task graph (trials are
        # large); scattered data dies with its worker, so a resubmission scatters again
        if run.shared_ref is not None:
            run.shared_ref.release()
        run.shared_ref = (self.client.scatter([run.shared], hash=False)[0]
                          if run.shared is not None else None)
        for i in indices:
            if run.item_refs[i] is not None:
                run.item_refs[i].release()
            run.item_refs[i] = self.client.scatter([run.items[i]], hash=False)[0]
            run.futures[i] = self.client.submit(
                _dask_task, run.fn, run.item_refs[i], run.shared_ref, run.event_name,
                key=f"{run.key_prefix}-{i}-{attempt}", pure=False)

    def _wait(self, run: _DaskMap, event, progress, cancel) -> None:
        """Poll until every item has its result; resubmit lost items, honour a cancel,
        fail when no worker has been connected for ``no_worker_timeout`` s."""
        n = len(run.items)
        done_before, no_worker_since = -1, None
        while run.pending:
            lost = self._collect(run)
            if lost:
                # a worker died holding this work's inputs: the scheduler cannot
                # recompute scattered data, so scatter and submit those items again
                if run.resubmits >= 2:
                    raise ExecutorError(
                        f"{run.label}: Dask workers holding the work died "
                        f"{run.resubmits + 1} times; the job failed, resubmit it when the "
                        f"cluster at {self.address} is healthy")
                run.resubmits += 1
                self._submit(run, lost, run.resubmits, cancel)
                continue
            done = n - len(run.pending)
            if done != done_before and progress is not None and run.pending:
                progress(done / n, f"{run.label} {done}/{n} (Dask)")
            done_before = done
            if not run.pending:
                break
            if cancel is not None and cancel():
                event.set()
                self.client.cancel([run.futures[i] for i in run.pending])
                check_cancel(lambda: True)
            no_worker_since = self._check_workers(run, no_worker_since)
            time.sleep(self.poll_s)

    def _collect(self, run: _DaskMap) -> list[int]:
        """Take the results of the finished items; return the items to run again."""
        lost = []
        for i in sorted(run.pending):
            st = run.futures[i].status
            if st == "finished":
                try:
                    run.results[i] = run.futures[i].result()
                except Exception:  # its result died with a worker: run it again
                    lost.append(i)
                    continue
                run.pending.discard(i)
                run.futures[i].release()
                run.item_refs[i].release()
                run.futures[i] = run.item_refs[i] = None
            elif st == "error":
                self._raise_task_error(run.futures[i], i, len(run.items), run.label)
            elif st in ("cancelled", "lost"):
                lost.append(i)
        return lost

    def _check_workers(self, run: _DaskMap, no_worker_since: float | None) -> float | None:
        """Since when (time.monotonic()) no worker is connected, None if one is; cancels
        the pending tasks and raises ExecutorError past ``no_worker_timeout``."""
        if self._workers():
            return None
        if no_worker_since is None:
            return time.monotonic()
        if time.monotonic() - no_worker_since > self.no_worker_timeout:
            self.client.cancel([run.futures[i] for i in run.pending])
            raise self._no_workers(run.label)
        return no_worker_since

    def _release(self, run: _DaskMap, event) -> None:
        """Drop the futures and scattered data; tell still-running tasks to stop."""
        started = any(f is not None for f in run.futures)
        for f in run.futures + run.item_refs + [run.shared_ref]:
            if f is not None:
                f.release()
        try:
            if run.pending and started:  # cancelled or failed: running tasks stop at their
                # next check
                event.set()  # (and it stays set for them to read)
            else:  # nothing runs any more: drop the event from the scheduler
                event.clear()
        except Exception:  # the scheduler may be gone; nothing to stop or clean up then
            pass

    def _no_workers(self, label) -> ExecutorError:
        return ExecutorError(
            f"no Dask worker has been connected to {self.address} for "
            f"{self.no_worker_timeout:g} s while {label} tasks waited; start workers "
            f"(docker compose up --scale worker=N, or dask worker {self.address})")

    def _wait_for_workers(self, label, cancel) -> None:
        t0 = time.monotonic()
        while not self._workers():
            check_cancel(cancel)
            if time.monotonic() - t0 > self.no_worker_timeout:
                raise self._no_workers(label)
            time.sleep(self.poll_s)

    def _raise_task_error(self, future, i, n, label):
        exc = future.exception()
        if type(exc).__name__ == "KilledWorker":
            raise ExecutorError(
                f"{label} {i + 1}/{n}: the Dask workers running it died repeatedly "
                f"(KilledWorker: {exc}); the job failed, resubmit it when the workers are "
                f"healthy") from None
        raise exc

    def close(self) -> None:
        self.client.close()


def make_executor(address: str | None = None, **kw):
    """The Dask executor if ``address`` (else ``$IPWEC_DASK_SCHEDULER``) is set, else local."""
    address = address if address is not None else os.environ.get(ENV_SCHEDULER, "")
    address = address.strip()
    if not address or address.lower() == "local":
        return LocalExecutor()
    return DaskExecutor(address, **kw)
