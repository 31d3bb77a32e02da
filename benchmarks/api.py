"""REST API latency under job load. Run: python benchmarks/api.py [--gets N] [--sims N]

Starts a real ``ipwec serve`` (``python -m server.cli serve``, two job workers) on a free
port and a temporary data dir, uploads emulated ``pendulum`` trials, and measures the p50
and p99 latency of

1. ``GET /api/jobs/{id}`` of a running job (target p99 <= 100 ms), and
2. ``POST /api/simulate`` of a stored 60 s trial (60 000 samples at 1 kHz, simulated in
   the request; target p99 <= 500 ms),

while two identification jobs run (pendulum, 3 x 120 s training trials, all parameters
free; more are queued behind them so that two keep running for the whole measurement).
The baseline in the same run is the same two latencies with no job running.

Then the data path (``--data-only`` runs it alone): a 750 s ``system`` trial at 1 kHz
(750 000 rows, seven columns) is uploaded as CSV, as the body of ``POST /api/trials/raw``
(target <= 1 s; the multipart form upload beside it), and read back whole with
``GET /api/trials/{id}/data?format=arrow`` (target <= 0.5 s), against the JSON answer of
the same request as the baseline; each the best of ``--data-reps``. The server is shut
down at the end, also on error or Ctrl-C.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

import model
from model.data.bench import bench_trials
from model.data.trials import write_trial
from server.launch import LiveServer

TERMINAL = ("succeeded", "failed", "cancelled")


def check(r: httpx.Response, *ok: int) -> httpx.Response:
    if r.status_code not in (ok or (200,)):
        raise RuntimeError(f"{r.request.method} {r.request.url.path}: {r.status_code} "
                           f"{r.text[:500]}")
    return r


def upload(c: httpx.Client, path: Path, name: str) -> str:
    with path.open("rb") as fh:
        r = c.post("/api/trials", data={"config": "pendulum", "name": name},
                   files={"file": (path.name, fh, "text/csv")})
    return check(r, 201).json()["id"]


def timed(fn, n: int) -> np.ndarray:
    out = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - t0
    return out * 1e3


def pct(ms: np.ndarray) -> tuple[float, float]:
    p50, p99 = np.percentile(ms, [50, 99])
    return float(p50), float(p99)


def wait_idle(c: httpx.Client, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while c.get("/api/health").json()["jobs_running"]:
        if time.monotonic() - t0 > timeout:
            raise RuntimeError("jobs still running")
        time.sleep(0.2)


def measure(c: httpx.Client, sim_body: dict, job_ids: list[str], gets: int, sims: int):
    """Latencies (ms) of GET /api/jobs/{id} (a running one when there is one) and simulate."""
    state = {"i": 0}

    def get_job():
        jid = job_ids[state["i"] % len(job_ids)]
        j = check(c.get(f"/api/jobs/{jid}")).json()
        if j["status"] != "running":  # follow a running job
            state["i"] += 1

    def sim():
        check(c.post("/api/simulate", json=sim_body))

    return timed(get_job, gets), timed(sim, sims)


def data_path(c: httpx.Client, tmp: Path, reps: int) -> None:
    """Upload and read back a 750 000-row trial: CSV upload, Arrow and JSON reads."""
    import pyarrow as pa

    trial = bench_trials("system", model.default_params("system"), seed=9,
                         duration=750.0)["train_1"]
    path = write_trial(tmp / "long.csv", trial)
    size = path.stat().st_size / 1e6
    ups: dict[str, list[float]] = {"raw": [], "form": [], "curl": []}
    tid = None
    for _ in range(reps):
        for how in ups:
            t0 = time.perf_counter()
            rec = _upload_once(c, how, path)
            ups[how].append(time.perf_counter() - t0)
            if tid is not None:
                check(c.delete(f"/api/trials/{rec['id']}"), 204)
            tid = tid or rec["id"]
    reads = {}
    for fmt in ("arrow", "json"):
        best = np.inf
        for _ in range(reps):
            t0 = time.perf_counter()
            r = check(c.get(f"/api/trials/{tid}/data", params={
                "format": fmt, "max_points": 2_000_000}))
            rows = (pa.ipc.open_stream(r.content).read_all().num_rows if fmt == "arrow"
                    else len(r.json()["t"]))
            best = min(best, time.perf_counter() - t0)
        reads[fmt] = (best, len(r.content) / 1e6, rows)
    up, form, curl = min(ups["raw"]), min(ups["form"]), min(ups["curl"])
    print(f"\nCSV upload of a {trial.n}-row system trial ({size:.0f} MB), best of {reps}: "
          f"POST /api/trials/raw {up:.2f} s (curl, the same request: {curl:.2f} s), "
          f"multipart POST /api/trials {form:.2f} s ({form / up:.1f}x); target <= 1 s: "
          f"{'met' if up <= 1.0 else 'MISSED'}")
    (ta, ma, na), (tj, mj, _) = reads["arrow"], reads["json"]
    print(f"GET /api/trials/{{id}}/data of its {na} rows: Arrow {ta:.2f} s ({ma:.0f} MB), "
          f"JSON {tj:.2f} s ({mj:.0f} MB): {tj / ta:.1f}x faster; target <= 0.5 s: "
          f"{'met' if ta <= 0.5 else 'MISSED'}")


def _upload_once(c: httpx.Client, how: str, path: Path) -> dict:
    """Upload ``path`` once: ``raw`` (the file as the body, streamed from disk in chunks as
    a browser's fetch or curl sends it), ``form`` (multipart) or ``curl`` (the raw request
    by curl, a client outside Python). A ``bytes`` body is not used: httpcore's send loop
    re-slices the remaining bytes after every partial write, which costs seconds for
    100 MB and would be measured as the server's time."""
    params = {"config": "system", "name": "long"}
    if how == "curl":
        url = f"{str(c.base_url).rstrip('/')}/api/trials/raw?config=system&name=long"
        out = subprocess.run(["curl", "-sS", "--fail-with-body", "-H", "Content-Type: text/csv",
                              "--data-binary", f"@{path}", url], capture_output=True,
                             check=True)
        return json.loads(out.stdout)
    with open(path, "rb") as fh:
        if how == "raw":
            r = c.post("/api/trials/raw", params=params, content=fh,
                       headers={"Content-Type": "text/csv"})
        else:
            r = c.post("/api/trials", data=params, files={"file": (path.name, fh, "text/csv")})
    return check(r, 201).json()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--gets", type=int, default=500, help="GET /api/jobs/{id} requests")
    ap.add_argument("--sims", type=int, default=30, help="POST /api/simulate requests")
    ap.add_argument("--train-s", type=float, default=120.0, help="training trial length")
    ap.add_argument("--data-only", action="store_true",
                    help="only the data path (upload and read back a 750 000-row trial)")
    ap.add_argument("--data-reps", type=int, default=3, help="repeats of each data request")
    ap.add_argument("--jobs", type=int, default=6,
                    help="identification jobs submitted (2 run at once, the rest queue)")
    args = ap.parse_args()

    truth = model.default_params("pendulum")
    with tempfile.TemporaryDirectory(prefix="ipwec-api-bench-") as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        train = bench_trials("pendulum", truth, seed=7, duration=args.train_s)
        sixty = bench_trials("pendulum", truth, seed=8, duration=60.0)["validation"]
        paths = {k: write_trial(tmp / f"{k}.csv", train[k])
                 for k in ("train_1", "train_2", "train_3")}
        paths["sim60"] = write_trial(tmp / "sim60.csv", sixty)
        print(f"emulated trials in {time.perf_counter() - t0:.1f} s", flush=True)
        server = LiveServer(tmp / "data", workers=2, log=tmp / "server.log", ready_s=60.0)
        try:
            with server, httpx.Client(base_url=server.url, timeout=300.0) as c:
                status = 0 if args.data_only else run(c, paths, args)
                data_path(c, tmp, args.data_reps)
                return status
        except BaseException:
            print("server log (tail):\n" + server.tail(), file=sys.stderr)
            raise


def run(c: httpx.Client, paths: dict, args) -> int:
    ids = {k: upload(c, p, k) for k, p in paths.items()}
    n60 = check(c.get(f"/api/trials/{ids['sim60']}")).json()["n"]
    sim_body = {"config": "pendulum", "trial_id": ids["sim60"]}
    train = [ids["train_1"], ids["train_2"], ids["train_3"]]
    ident = {"config": "pendulum", "train": train}  # free omitted: all parameters free

    # a job record for the idle baseline: cancelled at once, so no job runs and no result
    ref = check(c.post("/api/jobs/identify", json=ident), 202).json()["id"]
    check(c.post(f"/api/jobs/{ref}/cancel"))
    t0 = time.monotonic()
    while check(c.get(f"/api/jobs/{ref}")).json()["status"] not in TERMINAL:
        if time.monotonic() - t0 > 120:
            raise RuntimeError("the cancelled job did not stop")
        time.sleep(0.2)
    wait_idle(c)
    for _ in range(3):  # warm up: the server loads the compiled model on first use
        check(c.post("/api/simulate", json=sim_body))
        check(c.get(f"/api/jobs/{ref}"))

    print(f"idle: {args.gets} x GET /api/jobs/{{id}}, {args.sims} x POST /api/simulate "
          f"({n60} samples)", flush=True)
    idle_get, idle_sim = measure(c, sim_body, [ref], args.gets, args.sims)

    jobs = [check(c.post("/api/jobs/identify", json=ident), 202).json()["id"]
            for _ in range(max(2, args.jobs))]
    t0 = time.monotonic()
    while check(c.get("/api/health")).json()["jobs_running"] < 2:
        if time.monotonic() - t0 > 120:
            raise RuntimeError("the identification jobs did not start")
        time.sleep(0.2)
    while max(check(c.get(f"/api/jobs/{j}")).json()["progress"] for j in jobs[:2]) <= 0:
        time.sleep(0.2)  # the workers have imported the model and are identifying
    print("busy: the same requests while 2 identification jobs run", flush=True)
    t_busy = time.monotonic()
    busy_get, busy_sim = measure(c, sim_body, jobs, args.gets, args.sims)
    t_busy = time.monotonic() - t_busy
    states = [check(c.get(f"/api/jobs/{j}")).json() for j in jobs]
    done = [j for j in states if j["status"] in TERMINAL]
    left = len(states) - len(done)
    bad = [j for j in done if j["status"] != "succeeded"]
    for j in states:
        if j["status"] not in TERMINAL:
            c.post(f"/api/jobs/{j['id']}/cancel")
    wait_idle(c)

    print(f"\nbusy phase {t_busy:.1f} s; identification jobs finished during it: {len(done)}"
          f" ({len(bad)} not succeeded), still queued or running at its end: {left}"
          + ("" if left >= 2 else "  [WARNING: fewer than 2 ran for the whole phase]"))
    if bad:
        print("  failed:", [(j["id"], j["status"], (j["error"] or "")[:200]) for j in bad])
    for label, what, busy, idle, target in (
            ("GET /api/jobs/{id}", "", busy_get, idle_get, 100.0),
            ("POST /api/simulate", f" ({n60 // 1000} s trial, {n60} samples)", busy_sim,
             idle_sim, 500.0)):
        b50, b99 = pct(busy)
        i50, i99 = pct(idle)
        print(f"{label}{what} while 2 identification jobs run: p50 {b50:.1f} ms, "
              f"p99 {b99:.1f} ms (idle: p50 {i50:.1f} ms, p99 {i99:.1f} ms; ratio p50 "
              f"{b50 / i50:.2f}x, p99 {b99 / i99:.2f}x); target p99 <= {target:.0f} ms: "
              f"{'met' if b99 <= target else 'MISSED'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
