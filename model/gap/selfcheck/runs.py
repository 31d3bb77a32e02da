"""Resumable runs of whole gap cases on the project's executor.

:func:`run_jobs` runs independent jobs (the cases of a matrix, a detection ladder, the
outside check) and :func:`run_adaptive` sequential searches whose next jobs depend on the
rows so far (the detection bisection). Each job is one task of an executor
(:mod:`model.runtime.executor`: this process; ``workers`` spawned local processes; or a
Dask cluster, whose tasks spread over as many machines as it has workers), and each
finished row is appended to a JSON-lines file at once, so that a long run survives
interruption and a rerun with the same design skips the jobs whose rows the file holds.

A runner that raises (rather than recording its failure in the row) stops the run with
ExecutorError naming the case; the rows finished before stay in the file.
"""

from __future__ import annotations

import itertools
import json
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator, Sequence

from ...core.errors import ConfigError, ExecutorError
from ...runtime.executor import LocalExecutor, ProcessExecutor, TaskFailed

__all__ = ["run_jobs", "run_adaptive", "read_rows"]


def read_rows(path) -> list[dict]:
    """The rows of a JSON-lines file ([] if it does not exist; a torn last line, left by
    an interrupted run, is ignored)."""
    p = Path(path)
    if not p.exists():
        return []
    rows = []
    for line in p.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows


class _Rows:
    """The finished rows of a resumable run: those of ``out`` (whose design must match)
    and each new one, appended to ``out`` at once."""

    def __init__(self, out, design: dict, progress):
        self.out, self.design, self.progress, self.done = out, design, progress, {}
        for r in read_rows(out) if out is not None else []:
            if r.get("design") != design:
                raise ConfigError(f"{out} holds rows of another design ({r.get('design')}, "
                                  f"this run is {design}); resume with the same options or "
                                  f"use a new output file")
            self.done[r["id"]] = r
        self.sink = open(out, "a") if out is not None else None
        if self.sink is not None and self.sink.tell() > 0:
            with open(out, "rb") as f:
                f.seek(-1, 2)
                if f.read(1) != b"\n":  # a torn last line: the next row starts a new one
                    self.sink.write("\n")

    def finish(self, job_id: str, row: dict) -> dict:
        row = {"id": job_id, "design": self.design, **row}
        self.done[job_id] = row
        if self.sink is not None:
            self.sink.write(json.dumps(row) + "\n")
            self.sink.flush()
        if self.progress is not None:
            self.progress(row)
        return row

    def failed(self, exc: TaskFailed, job_id) -> ExecutorError:
        """The error of a run stopped by case ``job_id``'s task."""
        kept = ("" if self.out is None else f"; the {len(self.done)} rows finished are in "
                f"{self.out}, and a rerun with the same options resumes from them")
        return ExecutorError(f"case {job_id} failed: {exc.detail}{kept}")

    def close(self) -> None:
        if self.sink is not None:
            self.sink.close()


def _run_job(job, runner, cancel):
    """The task of one job: its row (``runner``, the stream's shared input, sent once)."""
    return runner(job)


@contextmanager
def _executor(workers, executor) -> Iterator:
    """``executor`` as given (its owner closes it), else ``workers`` local processes (this
    process for 1), closed on leaving."""
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ConfigError(f"workers must be a positive integer, got {workers!r}")
    if executor is not None:
        if workers != 1:
            raise ConfigError(f"workers={workers} and an executor ({executor.describe()}) "
                              "are two places to run; give one of them")
        yield executor
        return
    ex = ProcessExecutor(workers) if workers > 1 else LocalExecutor()
    try:
        yield ex
    finally:
        ex.close()


def run_jobs(jobs: Sequence, runner: Callable, *, key: Callable, design: dict,
             workers: int = 1, executor=None, progress: Callable[[dict], None] | None = None,
             out=None) -> list[dict]:
    """Run ``runner(job)`` -> row for every job, each a task of ``executor`` (default:
    ``workers`` local processes, this process for 1).

    ``runner`` must be picklable (a module-level function or a partial of one) for local
    processes or a cluster. ``key(job)`` is the job's id (the row's ``"id"``); ``design``
    (JSON-ready) is written into every row and must match the rows already in ``out``,
    whose jobs are skipped (a resumed run). Each finished row is appended to ``out`` at
    once. Returns the rows in job order, those read back from ``out`` included. Raises
    ExecutorError naming the case if a runner raises.
    """
    rows = _Rows(out, design, progress)
    todo = [j for j in jobs if key(j) not in rows.done]
    try:
        with _executor(workers, executor) as ex:
            if todo:
                with ex.stream(_run_job, shared=runner, label="case") as stream:
                    for job in todo:
                        stream.submit(job)
                    try:
                        for i, row in stream.results():
                            rows.finish(key(todo[i]), row)
                    except TaskFailed as exc:
                        raise rows.failed(exc, key(todo[exc.index])) from exc.error
    finally:
        rows.close()
    return [rows.done[key(j)] for j in jobs if key(j) in rows.done]


def _feed(searches, rows: _Rows, key, record) -> list[tuple]:
    """The (search, job) pairs to run now, round robin over the searches (an early stop
    wastes the least); resumed jobs are recorded at once (which may ask for more)."""
    again = True
    while again:
        per: list[list[tuple]] = []
        again = False
        for s in searches:
            per.append([])
            for job in s.pending():
                if key(job) in rows.done:
                    s.start(job)
                    record(s, job, rows.done[key(job)])
                    again = True
                else:
                    per[-1].append((s, job))
    return [sj for rank in itertools.zip_longest(*per) for sj in rank if sj is not None]


def run_adaptive(searches: Sequence, runner: Callable, *, key: Callable, design: dict,
                 workers: int = 1, executor=None,
                 progress: Callable[[dict], None] | None = None, out=None) -> list[dict]:
    """Run sequential searches whose next jobs depend on the rows so far, as many jobs at
    a time as the executor runs at once (``slots()``; resumable as :func:`run_jobs`).

    Each search has ``pending()`` (the jobs it wants run now and has not seen start),
    ``start(job)`` and ``record(job, row)``; it is finished when ``pending()`` is empty
    and none of its jobs runs. Returns every row, in the order the jobs finished.
    """
    rows = _Rows(out, design, progress)
    order: list[dict] = []

    def record(s, job, row):
        order.append(row)
        s.record(job, row)

    try:
        with _executor(workers, executor) as ex, \
                ex.stream(_run_job, shared=runner, label="case") as stream:
            running: dict[int, tuple] = {}  # stream index -> (search, job)
            while True:
                ready = _feed(searches, rows, key, record)
                slots = ex.slots()
                while ready and len(running) < slots:
                    s, job = ready.pop(0)
                    s.start(job)
                    running[stream.submit(job)] = (s, job)
                if not running:
                    break
                try:
                    i, row = stream.next_done()
                except TaskFailed as exc:
                    raise rows.failed(exc, key(running[exc.index][1])) from exc.error
                s, job = running.pop(i)
                record(s, job, rows.finish(key(job), row))
    finally:
        rows.close()
    return order
