"""The REST API as a real ``ipwec serve`` process: SSE progress, restart, concurrent load."""

import io
import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest

import model
from model.data.bench import bench_trials
from model.data.trials import write_trial

ROOT = Path(__file__).resolve().parents[2]
TERMINAL = ("succeeded", "failed", "cancelled")


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LiveServer:
    """One ``python -m server.cli serve`` process on a free port."""

    def __init__(self, data_dir: Path, log: Path, workers: int = 2):
        self.data_dir, self.log, self.workers = data_dir, log, workers
        self.port = _free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        env = {**os.environ, "IPWEC_LOAD_SAMPLES": "0", "IPWEC_VIEW3D": "0",
               "PYTHONUNBUFFERED": "1"}
        self._log = open(log, "ab")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "server.cli", "serve", "--port", str(self.port),
             "--data-dir", str(data_dir), "--workers", str(workers)],
            cwd=ROOT, env=env, stdout=self._log, stderr=subprocess.STDOUT)

    def wait_ready(self, timeout: float = 60.0) -> "LiveServer":
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            if self.proc.poll() is not None:
                raise AssertionError(f"server exited with {self.proc.returncode}:\n"
                                     + self.log.read_text(errors="replace")[-3000:])
            try:
                if httpx.get(self.url + "/api/health", timeout=2.0).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.25)
        raise AssertionError(f"server not healthy after {timeout} s:\n"
                             + self.log.read_text(errors="replace")[-3000:])

    def stop(self, timeout: float = 30.0) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        self._log.close()


@pytest.fixture
def live(tmp_path):
    """A factory: ``live()`` starts a server on ``tmp_path`` (again after a stop)."""
    servers = []

    def start(workers: int = 2) -> LiveServer:
        s = LiveServer(tmp_path, tmp_path / "server.log", workers)
        servers.append(s)
        return s.wait_ready()

    yield start
    for s in servers:
        s.stop()


@pytest.fixture(scope="module")
def csvs(tmp_path_factory):
    d = tmp_path_factory.mktemp("live_trials")
    trials = bench_trials("pendulum", model.default_params("pendulum"), seed=7, duration=40.0)
    out = {k: write_trial(d / f"{k}.csv", tr).read_bytes() for k, tr in trials.items()}
    tr = trials["validation"]
    n = 2500
    out["small"] = write_trial(d / "small.csv", t=tr.t[:n],
                               columns={k: v[:n] for k, v in tr.columns.items()},
                               metadata=dict(tr.metadata)).read_bytes()
    return out


def _upload(client, data, name, config="pendulum"):
    return client.post("/api/trials", data={"config": config, "name": name},
                       files={"file": (f"{name}.csv", io.BytesIO(data), "text/csv")})


def _wait(client, jid, timeout=900.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        j = client.get(f"/api/jobs/{jid}").json()
        if j["status"] in TERMINAL:
            return j
        time.sleep(0.5)
    raise AssertionError(f"job {jid} did not finish in {timeout} s: {j}")


def _events(client, jid, timeout=900.0):
    """The job's server-sent events until a terminal status, as a list of dicts."""
    seen = []
    t0 = time.monotonic()
    with client.stream("GET", f"/api/jobs/{jid}/events",
                       timeout=httpx.Timeout(30.0, read=timeout)) as r:
        assert r.status_code == 200
        assert r.headers["content-type"].startswith("text/event-stream")
        for line in r.iter_lines():
            if line.startswith("data: "):
                ev = json.loads(line[len("data: "):])
                seen.append(ev)
                if ev["status"] in TERMINAL:
                    break
            assert time.monotonic() - t0 < timeout, f"no terminal event in {timeout} s"
    return seen


def test_identify_with_progress_events(live, csvs):
    s = live()
    with httpx.Client(base_url=s.url, timeout=120.0) as c:
        ids = []
        for k in ("train_1", "train_2", "validation"):
            r = _upload(c, csvs[k], k)
            assert r.status_code == 201, r.text
            assert r.json()["n"] == 40_000
            ids.append(r.json()["id"])
        r = c.post("/api/simulate", json={"config": "pendulum", "trial_id": ids[2]})
        assert r.status_code == 200, r.text
        assert r.json()["scores"]["theta_rel"]["fit_percent"] > 99
        r = c.post("/api/jobs/identify", json={"config": "pendulum", "train": ids[:2],
                                               "free": ["J_2", "b_rel"]})
        assert r.status_code == 202, r.text
        jid = r.json()["id"]
        events = _events(c, jid)
        assert events[-1]["status"] == "succeeded", events[-1]
        assert events[-1]["progress"] == 1.0
        progress = [e["progress"] for e in events]
        assert progress == sorted(progress), progress  # never goes back
        assert any(0 < p < 1 for p in progress), progress  # reported along the way
        assert {e["status"] for e in events} <= {"queued", "running", "succeeded"}
        assert "running" in {e["status"] for e in events}
        job = c.get(f"/api/jobs/{jid}").json()
        assert job["status"] == "succeeded" and job["progress"] == 1.0
        assert set(job["result"]["estimates"]) >= {"J_2", "b_rel"}
        t0 = time.monotonic()  # the runner notices the worker's exit within a poll or so
        while c.get("/api/health").json()["jobs_running"] != 0:
            assert time.monotonic() - t0 < 30, "the finished job's worker is still counted"
            time.sleep(0.2)


def test_restart_keeps_trials_and_jobs(live, csvs):
    s = live()
    with httpx.Client(base_url=s.url, timeout=120.0) as c:
        for k in ("train_1", "train_3", "validation", "small"):
            assert _upload(c, csvs[k], k).status_code == 201
        trials = c.get("/api/trials").json()
        r = c.post("/api/jobs/identify", json={"config": "pendulum",
                                               "train": [trials[0]["id"]], "free": ["J_2"]})
        assert r.status_code == 202, r.text
        jid = r.json()["id"]
        job = _wait(c, jid)
        assert job["status"] == "succeeded", job
        data = c.get(f"/api/trials/{trials[1]['id']}/data", params={"decimate": 100}).json()
    s.stop()
    assert s.proc.returncode is not None

    s2 = live()
    with httpx.Client(base_url=s2.url, timeout=120.0) as c:
        assert c.get("/api/trials").json() == trials
        for t in trials:
            assert c.get(f"/api/trials/{t['id']}").json() == t
        assert c.get(f"/api/trials/{trials[1]['id']}/data",
                     params={"decimate": 100}).json() == data
        again = c.get(f"/api/jobs/{jid}").json()
        assert again["status"] == "succeeded"
        assert again["result"] == job["result"] and again["result"]["estimates"]["J_2"] > 0
        for k in ("id", "kind", "request", "progress", "message", "created", "started",
                  "finished"):
            assert again[k] == job[k], k
        assert [j["id"] for j in c.get("/api/jobs").json()] == [jid]
        r = c.post("/api/simulate", json={"config": "pendulum", "trial_id": trials[2]["id"]})
        assert r.status_code == 200, r.text


def test_stop_with_an_event_stream_open(live, tmp_path):
    """SIGTERM stops the server soon even while a client follows a running job's events
    (the stream would otherwise hold the shutdown until the job ends); the interrupted job
    is failed after the restart, and can be resubmitted."""
    trials = bench_trials("system", model.default_params("system"), seed=3, duration=120.0)
    s = live()
    with httpx.Client(base_url=s.url, timeout=120.0) as c:
        ids = []
        for k in ("train_1", "train_2", "train_3"):
            data = write_trial(tmp_path / f"{k}.csv", trials[k]).read_bytes()
            r = _upload(c, data, k, config="system")
            assert r.status_code == 201, r.text
            ids.append(r.json()["id"])
        r = c.post("/api/jobs/identify", json={"config": "system", "train": ids})
        assert r.status_code == 202, r.text
        jid = r.json()["id"]
        events, ended = [], threading.Event()

        def follow():
            try:
                with httpx.stream("GET", f"{s.url}/api/jobs/{jid}/events",
                                  timeout=httpx.Timeout(30.0, read=None)) as r:
                    for line in r.iter_lines():
                        if line.startswith("data: "):
                            events.append(json.loads(line[6:]))
            except httpx.HTTPError:
                pass
            ended.set()

        threading.Thread(target=follow, daemon=True).start()
        t0 = time.monotonic()
        while not events or events[-1]["status"] != "running":
            assert time.monotonic() - t0 < 60, events
            time.sleep(0.1)
    t0 = time.monotonic()
    s.stop(timeout=60)
    took = time.monotonic() - t0
    assert took < 20, f"the server took {took:.1f} s to stop"
    assert ended.wait(10), "the event stream did not end with the server"

    s2 = live()
    with httpx.Client(base_url=s2.url, timeout=120.0) as c:
        job = c.get(f"/api/jobs/{jid}").json()
        assert job["status"] == "failed" and "restart" in job["message"], job
        assert [t["id"] for t in c.get("/api/trials").json()] == ids
        r = c.post(f"/api/jobs/{jid}/resubmit")
        assert r.status_code == 202 and r.json()["resubmitted_from"] == jid


@pytest.mark.slow
def test_concurrent_clients_while_jobs_run(live, csvs):
    """50 clients for 15 s while two identification jobs run: no error, no lost upload."""
    s = live(workers=2)
    n_clients, duration, upload_every, small_rows = 50, 15.0, 5, 2500
    with httpx.Client(base_url=s.url, timeout=120.0) as c:
        train = []
        for j in range(2):
            ids = []
            for k in ("train_1", "train_2", "train_3"):
                r = _upload(c, csvs[k], f"job{j}-{k}")
                assert r.status_code == 201, r.text
                ids.append(r.json()["id"])
            train.append(ids)
        before = {t["id"] for t in c.get("/api/trials").json()}

    jids: list[str] = []
    errors, uploaded, latencies = [], [], []
    lock = threading.Lock()
    go = threading.Barrier(n_clients + 1)  # the clients start when the jobs run

    def client(i):
        lat, up, err = [], [], []
        with httpx.Client(base_url=s.url, timeout=120.0) as cl:
            go.wait()
            t_end = time.monotonic() + duration
            it = 0
            while time.monotonic() < t_end:
                reqs = [("GET", f"/api/jobs/{jids[(i + it) % 2]}"), ("GET", "/api/trials")]
                if it % upload_every == upload_every - 1:
                    reqs.append(("UPLOAD", f"c{i}-{it}"))
                for kind, arg in reqs:
                    t1 = time.perf_counter()
                    try:
                        r = (_upload(cl, csvs["small"], arg) if kind == "UPLOAD"
                             else cl.get(arg))
                    except httpx.HTTPError as exc:
                        err.append(f"{kind} {arg}: {exc!r}")
                        continue
                    lat.append((time.perf_counter() - t1, kind, arg))
                    if not 200 <= r.status_code < 300:
                        err.append(f"{kind} {arg}: {r.status_code} {r.text[:300]}")
                    elif kind == "UPLOAD":
                        up.append((r.json()["id"], arg))
                    elif kind == "GET" and arg.startswith("/api/jobs/"):
                        if r.json().get("id") != arg.rsplit("/", 1)[1]:
                            err.append(f"{kind} {arg}: wrong record {r.text[:200]}")
                it += 1
        with lock:
            latencies.extend(lat)
            uploaded.extend(up)
            errors.extend(err)

    threads = [threading.Thread(target=client, args=(i,), daemon=True)
               for i in range(n_clients)]
    for t in threads:
        t.start()
    with httpx.Client(base_url=s.url, timeout=120.0) as c:
        try:
            for ids in train:  # all parameters free (the default)
                r = c.post("/api/jobs/identify", json={"config": "pendulum", "train": ids})
                assert r.status_code == 202, r.text
                jids.append(r.json()["id"])
            t0 = time.monotonic()
            while not all(c.get(f"/api/jobs/{j}").json()["status"] == "running"
                          for j in jids):
                assert time.monotonic() - t0 < 120, "the jobs did not start"
                time.sleep(0.1)
        except BaseException:
            go.abort()
            raise
        go.wait()
        for t in threads:
            t.join(timeout=duration + 300)
        assert not any(t.is_alive() for t in threads), "a client hung"
        at_end = [c.get(f"/api/jobs/{j}").json()["status"] for j in jids]

        worst = max(latencies, key=lambda x: x[0])
        print(f"\n{len(latencies)} requests from {n_clients} clients in {duration:.0f} s, "
              f"{len(uploaded)} uploads; max latency {worst[0] * 1e3:.0f} ms ({worst[1]} "
              f"{worst[2]}); the jobs when the clients were done: {', '.join(at_end)}")
        assert errors == [], errors[:10]
        assert uploaded, "no uploads happened"

        listed = {t["id"]: t for t in c.get("/api/trials").json()}
        for tid, name in uploaded:
            assert tid in listed, f"uploaded trial {tid} ({name}) is not listed"
            assert listed[tid]["n"] == small_rows and listed[tid]["name"] == name
        assert len(uploaded) == len({tid for tid, _ in uploaded})
        assert set(listed) == before | {tid for tid, _ in uploaded}
        for jid in jids:
            job = _wait(c, jid, timeout=1800)
            assert job["status"] == "succeeded", job
            assert job["result"]["estimates"]
            print(f"job {jid}: {job['status']} in {job['elapsed_s']:.1f} s")
