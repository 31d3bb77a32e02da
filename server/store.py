"""The data dir: SQLite for records, Arrow IPC files for trial data, JSON files for job
results.

Layout under the data dir::

    ipwec.sqlite           trials, jobs and each job's events (WAL mode, safe for the API
                           and the workers)
    trials/<id>.arrow      trial columns in SI (an Arrow IPC file, float64, uncompressed),
                           with a SHA-256 checksum in the database; trials stored by
                           earlier versions are trials/<id>.parquet, read as well
    results/<id>.json      a finished job's result

Every file is written to a temporary name and renamed into place, so a crash never leaves
a half-written trial or result behind. Ids are generated here (hex), never taken from a
request, so no request can name a path outside the data dir.
"""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import threading
import time
import uuid
from pathlib import Path

import numpy as np

__all__ = ["Store", "NotFound"]

_SCHEMA = """
CREATE TABLE IF NOT EXISTS trials (
    id TEXT PRIMARY KEY, name TEXT NOT NULL, config TEXT NOT NULL, n INTEGER NOT NULL,
    rate_hz REAL NOT NULL, duration_s REAL NOT NULL, columns TEXT NOT NULL,
    metadata TEXT NOT NULL, warnings TEXT NOT NULL, sha256 TEXT NOT NULL,
    created REAL NOT NULL);
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY, kind TEXT NOT NULL, status TEXT NOT NULL, progress REAL NOT NULL,
    message TEXT NOT NULL, request TEXT NOT NULL, error TEXT, created REAL NOT NULL,
    started REAL, finished REAL, cancel INTEGER NOT NULL DEFAULT 0, resubmitted_from TEXT);
CREATE INDEX IF NOT EXISTS jobs_status ON jobs(status);
CREATE TABLE IF NOT EXISTS job_events (
    seq INTEGER PRIMARY KEY AUTOINCREMENT, job TEXT NOT NULL, time REAL NOT NULL,
    status TEXT NOT NULL, progress REAL NOT NULL, message TEXT NOT NULL, error TEXT);
CREATE INDEX IF NOT EXISTS job_events_job ON job_events(job, seq);
"""

TERMINAL = ("succeeded", "failed", "cancelled")


class NotFound(KeyError):
    """No record with that id."""


def _atomic_write(path: Path, data) -> None:
    """``data`` (bytes or a buffer) at ``path``, durably: a temporary file, fsync, rename."""
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


class Store:
    """Thread-safe access to one data dir (one connection per thread)."""

    def __init__(self, data_dir):
        self.root = Path(data_dir).expanduser().resolve()
        (self.root / "trials").mkdir(parents=True, exist_ok=True)
        (self.root / "results").mkdir(parents=True, exist_ok=True)
        self.db_path = self.root / "ipwec.sqlite"
        self._local = threading.local()
        with self._conn() as c:
            c.executescript(_SCHEMA)

    def _conn(self) -> sqlite3.Connection:
        c = getattr(self._local, "conn", None)
        if c is None:
            c = sqlite3.connect(self.db_path, timeout=30.0, isolation_level=None)
            c.execute("PRAGMA journal_mode=WAL")
            c.execute("PRAGMA synchronous=NORMAL")
            c.row_factory = sqlite3.Row
            self._local.conn = c
        return c

    # ---- trials ----------------------------------------------------------------------
    def add_trial(self, trial, name: str) -> dict:
        """Store a validated model.data.trials.Trial; returns its record."""
        import pyarrow as pa

        tid = uuid.uuid4().hex[:12]
        cols = {"t": np.asarray(trial.t, float)}
        cols.update({k: np.asarray(v, float) for k, v in trial.columns.items()})
        table = pa.table(cols)
        sink = pa.BufferOutputStream()
        # an Arrow IPC file, uncompressed: a 750 000-row trial is written in 0.015 s
        # (Parquet with lz4, no dictionary, no statistics: 0.17 s), and noisy float
        # samples compress by only 10 % (lz4) anyway
        with pa.ipc.new_file(sink, table.schema) as writer:
            writer.write_table(table)
        data = sink.getvalue()  # written and hashed in place, not copied to bytes
        digest = hashlib.sha256(memoryview(data)).hexdigest()
        _atomic_write(self._trial_path(tid, new=True), data)
        rec = {"id": tid, "name": name, "config": trial.config, "n": int(trial.n),
               "rate_hz": float(trial.rate_hz), "duration_s": float(trial.duration),
               "columns": list(trial.columns), "metadata": dict(trial.metadata),
               "warnings": list(trial.warnings), "sha256": digest, "created": time.time()}
        self._conn().execute(
            "INSERT INTO trials VALUES (?,?,?,?,?,?,?,?,?,?,?)",
            (tid, name, rec["config"], rec["n"], rec["rate_hz"], rec["duration_s"],
             json.dumps(rec["columns"]), json.dumps(rec["metadata"]),
             json.dumps(rec["warnings"]), digest, rec["created"]))
        return rec

    @staticmethod
    def _trial_rec(row) -> dict:
        d = dict(row)
        for k in ("columns", "metadata", "warnings"):
            d[k] = json.loads(d[k])
        return d

    def trials(self, config: str | None = None, *, limit: int | None = None,
               offset: int = 0) -> tuple[list[dict], int]:
        """(trials, total): those of ``config`` (None: any), oldest first, ``limit`` of
        them from ``offset``; ``total`` counts every match."""
        cond, args = (" WHERE config=?", [config]) if config else ("", [])
        c = self._conn()
        total = int(c.execute("SELECT COUNT(*) FROM trials" + cond, args).fetchone()[0])
        rows = c.execute("SELECT * FROM trials" + cond + " ORDER BY created, id LIMIT ? "
                         "OFFSET ?", (*args, -1 if limit is None else int(limit),
                                      int(offset))).fetchall()
        return [self._trial_rec(r) for r in rows], total

    def trial(self, tid: str) -> dict:
        row = self._conn().execute("SELECT * FROM trials WHERE id=?", (tid,)).fetchone()
        if row is None:
            raise NotFound(tid)
        return self._trial_rec(row)

    def _trial_path(self, tid: str, new: bool = False) -> Path:
        """Where trial ``tid``'s data are: ``<id>.arrow``, or the ``<id>.parquet`` an earlier
        version stored (``new``: where a new trial goes)."""
        path = self.root / "trials" / f"{tid}.arrow"
        old = path.with_suffix(".parquet")
        return old if not new and not path.exists() and old.exists() else path

    def load_trial(self, tid: str):
        """The stored trial as a model.data.trials.Trial, checksum verified."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        from model.data.trials import Trial

        rec = self.trial(tid)
        path = self._trial_path(tid)
        data = path.read_bytes()
        if hashlib.sha256(data).hexdigest() != rec["sha256"]:
            raise IOError(f"trial {tid}: stored data fail their checksum")
        table = (pq.read_table(pa.BufferReader(data)) if path.suffix == ".parquet"
                 else pa.ipc.open_file(pa.BufferReader(data)).read_all())
        cols = {k: table.column(k).to_numpy() for k in table.column_names}
        t = cols.pop("t")
        return Trial(t, cols, rec["metadata"], tuple(rec["warnings"]), rec["config"],
                     rec["name"])

    def delete_trial(self, tid: str) -> None:
        self.trial(tid)
        self._conn().execute("DELETE FROM trials WHERE id=?", (tid,))
        try:
            self._trial_path(tid).unlink()
        except FileNotFoundError:
            pass

    # ---- jobs ------------------------------------------------------------------------
    def _changed(self, jid: str, sql: str, args) -> int:
        """Run the UPDATE ``sql`` on job ``jid`` and, if it changed the job, record its new
        state in ``job_events``, both in one transaction: a reader that sees the job's new
        state sees its event too. Returns the rows changed."""
        c = self._conn()
        c.execute("BEGIN IMMEDIATE")
        try:
            n = c.execute(sql, args).rowcount
            if n:
                c.execute("INSERT INTO job_events (job, time, status, progress, message, "
                          "error) SELECT id, ?, status, progress, message, error FROM jobs "
                          "WHERE id=?", (time.time(), jid))
            c.execute("COMMIT")
        except BaseException:
            c.execute("ROLLBACK")
            raise
        return n

    def events(self, jid: str, after: int = 0) -> list[dict]:
        """Job ``jid``'s recorded events after sequence number ``after``, oldest first:
        every state it was in (queued, running, each progress report, its end), as
        ``{seq, time, status, progress, message, error}``."""
        rows = self._conn().execute(
            "SELECT seq, time, status, progress, message, error FROM job_events WHERE "
            "job=? AND seq>? ORDER BY seq", (jid, int(after))).fetchall()
        return [dict(r) for r in rows]

    def add_job(self, kind: str, request: dict, resubmitted_from: str | None = None) -> dict:
        jid = uuid.uuid4().hex[:12]
        now = time.time()
        c = self._conn()
        c.execute("BEGIN IMMEDIATE")
        try:
            c.execute(
                "INSERT INTO jobs (id, kind, status, progress, message, request, created, "
                "resubmitted_from) VALUES (?,?,?,?,?,?,?,?)",
                (jid, kind, "queued", 0.0, "queued", json.dumps(request), now,
                 resubmitted_from))
            c.execute("INSERT INTO job_events (job, time, status, progress, message) "
                      "VALUES (?,?,?,?,?)", (jid, now, "queued", 0.0, "queued"))
            c.execute("COMMIT")
        except BaseException:
            c.execute("ROLLBACK")
            raise
        return self.job(jid)

    def job(self, jid: str, with_result: bool = False) -> dict:
        row = self._conn().execute("SELECT * FROM jobs WHERE id=?", (jid,)).fetchone()
        if row is None:
            raise NotFound(jid)
        d = dict(row)
        d["request"] = json.loads(d["request"])
        d["cancel"] = bool(d["cancel"])
        d["elapsed_s"] = ((d["finished"] or time.time()) - d["started"]) if d["started"] else None
        if with_result:
            d["result"] = self.result(jid) if d["status"] == "succeeded" else None
        return d

    def jobs(self, status: str | None = None, kind: str | None = None, *,
             limit: int | None = None, offset: int = 0) -> tuple[list[dict], int]:
        """(jobs, total): those of ``status`` and ``kind`` (None: any), oldest first,
        ``limit`` of them from ``offset``; ``total`` counts every match."""
        where, args = [], []
        for col, val in (("status", status), ("kind", kind)):
            if val is not None:
                where.append(f"{col}=?")
                args.append(val)
        cond = (" WHERE " + " AND ".join(where)) if where else ""
        c = self._conn()
        total = int(c.execute("SELECT COUNT(*) FROM jobs" + cond, args).fetchone()[0])
        q = ("SELECT id FROM jobs" + cond + " ORDER BY created, id LIMIT ? OFFSET ?")
        rows = c.execute(q, (*args, -1 if limit is None else int(limit), int(offset))).fetchall()
        return [self.job(r["id"]) for r in rows], total

    def delete_job(self, jid: str) -> None:
        """Remove a finished job and its result (NotFound for an unknown id; a job not
        finished is refused with ValueError: cancel it first)."""
        job = self.job(jid)
        if job["status"] not in TERMINAL:
            raise ValueError(f"job {jid} is {job['status']}")
        self._conn().execute("DELETE FROM jobs WHERE id=?", (jid,))
        self._conn().execute("DELETE FROM job_events WHERE job=?", (jid,))
        try:
            (self.root / "results" / f"{jid}.json").unlink()
        except FileNotFoundError:
            pass

    def count_jobs(self, statuses) -> int:
        q = f"SELECT COUNT(*) FROM jobs WHERE status IN ({','.join('?' * len(statuses))})"
        return int(self._conn().execute(q, tuple(statuses)).fetchone()[0])

    def claim_next(self) -> dict | None:
        """Atomically move the oldest queued job to running; None if there is none."""
        c = self._conn()
        c.execute("BEGIN IMMEDIATE")
        try:
            row = c.execute("SELECT id FROM jobs WHERE status='queued' ORDER BY created "
                            "LIMIT 1").fetchone()
            if row is None:
                c.execute("COMMIT")
                return None
            now = time.time()
            c.execute("UPDATE jobs SET status='running', started=?, message='starting' "
                      "WHERE id=?", (now, row["id"]))
            c.execute("INSERT INTO job_events (job, time, status, progress, message) "
                      "SELECT id, ?, status, progress, message FROM jobs WHERE id=?",
                      (now, row["id"]))
            c.execute("COMMIT")
        except Exception:
            c.execute("ROLLBACK")
            raise
        return self.job(row["id"])

    def progress(self, jid: str, fraction: float, message: str) -> None:
        """A running job's progress (0 to 1) and message, recorded as an event too."""
        self._changed(jid, "UPDATE jobs SET progress=?, message=? WHERE id=? AND "
                      "status='running'", (float(fraction), str(message)[:200], jid))

    def request_cancel(self, jid: str) -> dict | None:
        """Cancel a queued job at once, flag a running one; each step a guarded update, so
        that a job the runner claims or finishes meanwhile is handled by the state it is
        in. None when it had already finished (NotFound for an unknown id)."""
        self.job(jid)
        done = self._changed(jid, "UPDATE jobs SET status='cancelled', finished=?, message="
                             "'cancelled before it started' WHERE id=? AND status='queued'",
                             (time.time(), jid))
        if not done:
            done = self._changed(jid, "UPDATE jobs SET cancel=1, message='cancelling' WHERE "
                                 "id=? AND status='running'", (jid,))
        return self.job(jid) if done else None

    def cancel_requested(self, jid: str) -> bool:
        row = self._conn().execute("SELECT cancel FROM jobs WHERE id=?", (jid,)).fetchone()
        return bool(row and row["cancel"])

    def finish(self, jid: str, status: str, *, result: dict | None = None,
               error: str | None = None, message: str | None = None) -> None:
        if result is not None:
            _atomic_write(self.root / "results" / f"{jid}.json",
                          json.dumps(result, allow_nan=False).encode())
        # one statement, so no reader sees a succeeded job short of progress 1; a failed or
        # cancelled job keeps its last progress
        self._changed(
            jid, "UPDATE jobs SET status=?, finished=?, error=?, message=?, progress=CASE "
            "WHEN ?='succeeded' THEN 1.0 ELSE progress END WHERE id=?",
            (status, time.time(), error, message or status, status, jid))

    def result(self, jid: str):
        try:
            return json.loads((self.root / "results" / f"{jid}.json").read_text())
        except FileNotFoundError:  # none, or the job was deleted meanwhile
            return None

    def recover(self) -> list[str]:
        """After a restart: jobs that were running are failed, with the reason."""
        c = self._conn()
        rows = c.execute("SELECT id FROM jobs WHERE status='running'").fetchall()
        for r in rows:
            self._changed(r["id"], "UPDATE jobs SET status='failed', finished=?, error=?, "
                          "message=? WHERE id=?", (
                              time.time(), "the server stopped while this job was running; "
                              "resubmit it with POST /api/jobs/{id}/resubmit",
                              "interrupted by a server restart", r["id"]))
        return [r["id"] for r in rows]
