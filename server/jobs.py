"""Jobs: queued in SQLite, each run in its own worker process (spawn), never in a request.

The :class:`JobRunner` thread of the API process starts the oldest queued job whenever
fewer than ``workers`` are running. A worker process opens the data dir itself, writes
its progress there and checks the cancel flag between model iterations (the model's
``cancel`` callbacks), so cancelling stops it within about a second; a worker that does not
stop within ``grace_s`` is terminated. A worker that dies without finishing its job (killed,
crashed) leaves the job failed with the exit code. Every state a job goes through (queued,
running, each progress report, its end) is recorded as one of its events
(:meth:`~server.store.Store.events`), which its event stream replays. On start-up, jobs
that were running when the server stopped are marked failed with that reason; queued jobs
run. Workers run at a lower CPU priority (nice 10) than the API process. With a Dask
scheduler set (``IPWEC_DASK_SCHEDULER``) the worker process drives the job and its tasks
(sweep chunks, candidate re-identifications, identifications) run on the cluster.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import threading
import time
import logging
import traceback

from .store import NotFound, Store

__all__ = ["JobRunner", "worker_main"]

log = logging.getLogger(__name__)


def worker_main(data_dir: str, job_id: str, scheduler: str = "") -> None:
    """Entry point of a worker process: run one job to its end.

    With ``scheduler`` (a Dask address) the job's tasks run on that cluster and this
    process only drives them: progress and cancellation work the same."""
    from model.core.errors import IdentificationCancelled, IpwecError

    from . import bridge

    try:  # jobs yield the CPU to the API process, so requests stay fast while they run
        os.nice(10)
    except (AttributeError, OSError):
        pass
    store = Store(data_dir)
    job = store.job(job_id)
    state = {"t": 0.0, "cancel": False, "along": False}

    def progress(fraction, message):
        # at most five writes a second, but never the first report along the way (0 < f <
        # 1) or the last: every job that reports progress has it in its recorded events,
        # however fast it runs
        now = time.monotonic()
        f = min(max(float(fraction), 0.0), 0.999)
        first = f > 0 and not state["along"]
        if first or now - state["t"] >= 0.2 or fraction >= 1.0:
            state["t"] = now
            state["along"] = state["along"] or f > 0
            store.progress(job_id, f, message)

    def cancel():
        if not state["cancel"]:
            state["cancel"] = store.cancel_requested(job_id)
        return state["cancel"]

    executor = None
    try:
        executor = bridge.executor(scheduler)
        result = bridge.run_job(job["kind"], job["request"], store, progress, cancel,
                                executor)
    except IdentificationCancelled:
        store.finish(job_id, "cancelled", message="cancelled")
        log.info("job %s (%s) cancelled", job_id, job["kind"])
    except IpwecError as exc:
        store.finish(job_id, "failed", error=str(exc), message="failed: " + str(exc)[:150])
        log.info("job %s (%s) failed: %s", job_id, job["kind"], exc)
    except Exception as exc:  # a bug: record it, never hang the job
        log.exception("job %s (%s): internal error", job_id, job["kind"])
        store.finish(job_id, "failed", error=f"internal error: {exc!r}\n"
                     + traceback.format_exc(limit=5), message="failed: internal error")
    else:
        _store_result(store, job_id, result)
        log.info("job %s (%s) succeeded", job_id, job["kind"])
    finally:
        if executor is not None:
            try:
                executor.close()
            except Exception:  # a scheduler already gone: nothing to close
                pass


def _store_result(store, job_id, result) -> None:
    if store.cancel_requested(job_id):
        store.finish(job_id, "cancelled", message="cancelled")
        return
    try:
        store.finish(job_id, "succeeded", result=result, message="done")
    except (TypeError, ValueError) as exc:  # a result that is not JSON: a bug, said so
        store.finish(job_id, "failed", error=f"internal error: the result could not be "
                     f"stored as JSON ({exc})", message="failed: internal error")


class JobRunner(threading.Thread):
    """Starts queued jobs in worker processes and watches them."""

    def __init__(self, store: Store, workers: int = 2, grace_s: float = 5.0,
                 poll_s: float = 0.1, scheduler: str = ""):
        super().__init__(name="ipwec-jobs", daemon=True)
        self.store = store
        self.workers = max(1, int(workers))
        self.grace_s = grace_s
        self.poll_s = poll_s
        self.scheduler = scheduler or ""
        self.ctx = mp.get_context("spawn")
        self.running: dict[str, tuple] = {}  # job id -> (process, cancel seen at)
        self._stop_event = threading.Event()

    def stop(self, terminate: bool = True) -> None:
        self._stop_event.set()
        if terminate:
            for proc, _ in list(self.running.values()):
                if proc.is_alive():
                    proc.terminate()
        self.join(timeout=10)

    def run(self) -> None:
        while not self._stop_event.is_set():
            try:
                self._tick()
            except Exception:  # keep the runner alive whatever happens to one job
                log.exception("job runner: a tick failed; going on")
            self._stop_event.wait(self.poll_s)

    def _tick(self) -> None:
        for jid, (proc, seen) in list(self.running.items()):
            if not proc.is_alive():
                proc.join()
                self.running.pop(jid)
                try:
                    job = self.store.job(jid)
                except NotFound:  # deleted once it had finished
                    continue
                log.info("job %s (%s): %s", jid, job["kind"], job["status"])
                if job["status"] == "running":
                    if job["cancel"]:
                        self.store.finish(jid, "cancelled", message="cancelled")
                    else:
                        self.store.finish(jid, "failed", error=(
                            f"the worker process exited with code {proc.exitcode} before "
                            f"finishing; resubmit with POST /api/jobs/{jid}/resubmit"),
                            message="failed: worker exited")
                continue
            if self.store.cancel_requested(jid):
                if seen is None:
                    self.running[jid] = (proc, time.monotonic())
                elif time.monotonic() - seen > self.grace_s:
                    proc.terminate()
        while len(self.running) < self.workers and not self._stop_event.is_set():
            queued = self.store.claim_next()
            if queued is None:
                break
            proc = self.ctx.Process(target=worker_main,
                                    args=(str(self.store.root), queued["id"], self.scheduler),
                                    name=f"ipwec-job-{queued['id']}", daemon=True)
            proc.start()
            self.running[queued["id"]] = (proc, None)
