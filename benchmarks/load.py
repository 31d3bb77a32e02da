"""Many clients while jobs run. Run: python benchmarks/load.py [--clients N] [--seconds S]

Starts a real ``ipwec serve`` (two job workers) on a free port and a temporary data dir,
uploads emulated ``pendulum`` trials (3 x 40 s per job), submits two identification jobs
(all parameters free) and, once both run, lets ``--clients`` clients (default 50) poll the
jobs, list the trials and upload a small trial every fifth round for ``--seconds`` s. It
prints the requests made, the errors, the latency percentiles (the baseline: the same
requests from one client with no job running, measured first in the same run) and checks
that every upload is listed once with its name and size. Exit status 1 when a request
failed or an upload was lost; latencies are reported, never judged.
"""

from __future__ import annotations

import argparse
import io
import sys
import threading
import time
from dataclasses import dataclass, field

import httpx
import numpy as np

import model
from model.data.bench import bench_trials
from model.data.trials import write_trial
from server.launch import LiveServer

TERMINAL = ("succeeded", "failed", "cancelled")
SMALL_ROWS = 2500


@dataclass
class Tally:
    """What the clients saw: latencies (s, kind, path), uploads (id, name), errors."""
    latencies: list = field(default_factory=list)
    uploaded: list = field(default_factory=list)
    errors: list = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def add(self, other: "Tally") -> None:
        with self.lock:
            self.latencies += other.latencies
            self.uploaded += other.uploaded
            self.errors += other.errors


def trial_files(tmp) -> dict[str, bytes]:
    """train_1..3 (40 s) and "small" (the first 2500 rows of validation), CSV bytes."""
    trials = bench_trials("pendulum", model.default_params("pendulum"), seed=7, duration=40.0)
    out = {k: write_trial(tmp / f"{k}.csv", tr).read_bytes() for k, tr in trials.items()}
    tr = trials["validation"]
    out["small"] = write_trial(tmp / "small.csv", t=tr.t[:SMALL_ROWS],
                               columns={k: v[:SMALL_ROWS] for k, v in tr.columns.items()},
                               metadata=dict(tr.metadata)).read_bytes()
    return out


def upload(client: httpx.Client, data: bytes, name: str) -> httpx.Response:
    return client.post("/api/trials", data={"config": "pendulum", "name": name},
                       files={"file": (f"{name}.csv", io.BytesIO(data), "text/csv")})


def one_round(cl: httpx.Client, i: int, it: int, jids: list[str], small: bytes,
              tally: Tally, upload_every: int = 5) -> None:
    """A client's round: GET a job, GET the trials, and every few rounds an upload."""
    reqs = [("GET", f"/api/jobs/{jids[(i + it) % len(jids)]}"), ("GET", "/api/trials")]
    if it % upload_every == upload_every - 1:
        reqs.append(("UPLOAD", f"c{i}-{it}"))
    for kind, arg in reqs:
        t1 = time.perf_counter()
        try:
            r = upload(cl, small, arg) if kind == "UPLOAD" else cl.get(arg)
        except httpx.HTTPError as exc:
            tally.errors.append(f"{kind} {arg}: {exc!r}")
            continue
        tally.latencies.append((time.perf_counter() - t1, kind, arg))
        if not 200 <= r.status_code < 300:
            tally.errors.append(f"{kind} {arg}: {r.status_code} {r.text[:300]}")
        elif kind == "UPLOAD":
            tally.uploaded.append((r.json()["id"], arg))
        elif arg.startswith("/api/jobs/") and r.json().get("id") != arg.rsplit("/", 1)[1]:
            tally.errors.append(f"{kind} {arg}: wrong record {r.text[:200]}")


def clients(url: str, n: int, seconds: float, jids: list[str], small: bytes,
            go: threading.Barrier) -> tuple[Tally, list[threading.Thread]]:
    """``n`` client threads that start at ``go`` and run rounds for ``seconds`` s."""
    total = Tally()

    def run(i):
        mine = Tally()
        with httpx.Client(base_url=url, timeout=120.0) as cl:
            go.wait()
            t_end, it = time.monotonic() + seconds, 0
            while time.monotonic() < t_end:
                one_round(cl, i, it, jids, small, mine)
                it += 1
        total.add(mine)

    threads = [threading.Thread(target=run, args=(i,), daemon=True) for i in range(n)]
    for t in threads:
        t.start()
    return total, threads


def percentiles(latencies, kind: str) -> str:
    ms = np.array([s for s, k, _ in latencies if k == kind]) * 1e3
    if ms.size == 0:
        return f"{kind}: none"
    p50, p99 = np.percentile(ms, [50, 99])
    return f"{kind}: {ms.size} requests, p50 {p50:.1f} ms, p99 {p99:.1f} ms, max {ms.max():.0f} ms"


def lost_uploads(c: httpx.Client, before: set, tally: Tally) -> list[str]:
    """Uploads not listed, listed wrong, or listed twice; trials that should not be there."""
    listed = {t["id"]: t for t in c.get("/api/trials").json()["items"]}
    bad = [f"{tid} ({name}): {listed.get(tid)}" for tid, name in tally.uploaded
           if tid not in listed or listed[tid]["n"] != SMALL_ROWS
           or listed[tid]["name"] != name]
    if len(tally.uploaded) != len({tid for tid, _ in tally.uploaded}):
        bad.append("an id was given to two uploads")
    if set(listed) != before | {tid for tid, _ in tally.uploaded}:
        bad.append("the trial list has trials nobody uploaded, or lacks some")
    return bad


def start_jobs(c: httpx.Client, files: dict[str, bytes]) -> tuple[list[str], set]:
    """Upload two training sets and submit one identification per set; wait until both
    run. Returns the job ids and the trial ids stored before the clients start."""
    train = [[upload(c, files[k], f"job{j}-{k}").json()["id"]
              for k in ("train_1", "train_2", "train_3")] for j in range(2)]
    before = {t["id"] for t in c.get("/api/trials").json()["items"]}
    jids = [c.post("/api/jobs/identify", json={"config": "pendulum", "train": ids}).json()["id"]
            for ids in train]
    deadline = time.monotonic() + 300
    while not all(c.get(f"/api/jobs/{j}").json()["status"] == "running" for j in jids):
        if time.monotonic() > deadline:
            raise RuntimeError("the identification jobs did not start")
        time.sleep(0.1)
    return jids, before


def run(server: LiveServer, files: dict[str, bytes], args) -> int:
    with httpx.Client(base_url=server.url, timeout=120.0) as c:
        idle = Tally()  # the baseline: one client, no job running yet
        ref = upload(c, files["small"], "baseline").json()["id"]
        job_ref = c.post("/api/jobs/sweep", json={"config": "pendulum", "amplitudes": [0.1],
                                                  "frequencies": [0.5]}).json()["id"]
        for it in range(50):
            one_round(c, 0, it, [job_ref], files["small"], idle)
        jids, before = start_jobs(c, files)
        go = threading.Barrier(args.clients + 1)
        tally, threads = clients(server.url, args.clients, args.seconds, jids,
                                 files["small"], go)
        go.wait()
        for t in threads:
            t.join(timeout=args.seconds + 300)
        hung = sum(t.is_alive() for t in threads)
        at_end = [c.get(f"/api/jobs/{j}").json()["status"] for j in jids]
        print(f"{len(tally.latencies)} requests from {args.clients} clients in "
              f"{args.seconds:.0f} s, {len(tally.uploaded)} uploads, {len(tally.errors)} "
              f"errors, {hung} clients hung; the jobs at the end: {', '.join(at_end)}")
        for kind in ("GET", "UPLOAD"):
            print(f"  busy {percentiles(tally.latencies, kind)}")
            print(f"  idle {percentiles(idle.latencies, kind)}")
        lost = lost_uploads(c, before | {ref}, tally)
        for line in (tally.errors[:10] + lost[:10]):
            print("  PROBLEM:", line)
        for jid in jids:
            c.delete(f"/api/jobs/{jid}")
    return 1 if tally.errors or lost or hung or not tally.uploaded else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=15.0)
    args = ap.parse_args()
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory(prefix="ipwec-load-") as tmp:
        files = trial_files(Path(tmp))
        server = LiveServer(Path(tmp) / "data", workers=2, log=Path(tmp) / "server.log")
        try:
            with server:
                return run(server, files, args)
        except BaseException:
            print("server log (tail):\n" + server.tail(), file=sys.stderr)
            raise


if __name__ == "__main__":
    sys.exit(main())
