"""The REST API as a real ``ipwec serve`` process: SSE progress, restart, stop while a client
follows a job. (The concurrent-clients load run is ``benchmarks/load.py``.)"""

import json
import threading

import httpx
import pytest

import model
from model.data.bench import bench_trials
from model.data.trials import write_trial

TERMINAL = ("succeeded", "failed", "cancelled")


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


def _events(client, jid, read_s=900.0):
    """The job's server-sent events until a terminal status, as a list of dicts (an
    httpx.ReadTimeout if none comes for ``read_s`` s)."""
    seen = []
    with client.stream("GET", f"/api/jobs/{jid}/events",
                       timeout=httpx.Timeout(30.0, read=read_s)) as r:
        assert r.status_code == 200
        assert r.headers["content-type"].startswith("text/event-stream")
        for line in r.iter_lines():
            if line.startswith("data: "):
                ev = json.loads(line[len("data: "):])
                seen.append(ev)
                if ev["status"] in TERMINAL:
                    break
    return seen


def test_identify_with_progress_events(live, csvs, upload, eventually):
    s = live()
    with httpx.Client(base_url=s.url, timeout=120.0) as c:
        ids = []
        for k in ("train_1", "train_2", "validation"):
            r = upload(c, csvs[k], name=k, filename=f"{k}.csv")
            assert r.status_code == 201, r.text
            assert r.json()["n"] == 40_000
            ids.append(r.json()["id"])
        r = c.post("/api/simulate", json={"config": "pendulum", "trial_id": ids[2]})
        assert r.status_code == 200, r.text
        assert r.json()["scores"]["theta_rel"]["fit_percent"] > 99
        # the stream replays every event the job recorded, from its start: the progress
        # along the way is there however fast the job ran, even when it had finished
        # before the stream was opened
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
        assert _events(c, jid) == events  # a stream opened after the end: the same
        # the runner notices the worker's exit and stops counting it
        health = eventually(lambda: c.get("/api/health").json(),
                            lambda h: h["jobs_running"] == 0, bound_s=120)
        assert health["jobs_running"] == 0, "the finished job's worker is still counted"


def test_restart_keeps_trials_and_jobs(live, csvs, upload, wait_job):
    s = live()
    with httpx.Client(base_url=s.url, timeout=120.0) as c:
        for k in ("train_1", "train_3", "validation", "small"):
            assert upload(c, csvs[k], name=k, filename=f"{k}.csv").status_code == 201
        trials = c.get("/api/trials").json()["items"]
        r = c.post("/api/jobs/identify", json={"config": "pendulum",
                                               "train": [trials[0]["id"]], "free": ["J_2"]})
        assert r.status_code == 202, r.text
        jid = r.json()["id"]
        job = wait_job(c, jid)
        assert job["status"] == "succeeded", job
        data = c.get(f"/api/trials/{trials[1]['id']}/data", params={"decimate": 100}).json()
    assert s.stop(), "the server did not exit on SIGTERM"
    assert s.proc.returncode is not None

    s2 = live()
    with httpx.Client(base_url=s2.url, timeout=120.0) as c:
        assert c.get("/api/trials").json()["items"] == trials
        for t in trials:
            assert c.get(f"/api/trials/{t['id']}").json() == t
        assert c.get(f"/api/trials/{trials[1]['id']}/data",
                     params={"decimate": 100}).json() == data
        again = c.get(f"/api/jobs/{jid}").json()
        assert again["status"] == "succeeded"
        assert again["result"] == job["result"] and "J_2" in again["result"]["estimates"]
        for k in ("id", "kind", "request", "progress", "message", "created", "started",
                  "finished"):
            assert again[k] == job[k], k
        assert [j["id"] for j in c.get("/api/jobs").json()["items"]] == [jid]
        r = c.post("/api/simulate", json={"config": "pendulum", "trial_id": trials[2]["id"]})
        assert r.status_code == 200, r.text


def test_stop_with_an_event_stream_open(live, tmp_path, upload, eventually):
    """SIGTERM stops the server soon even while a client follows a running job's events
    (the stream would otherwise hold the shutdown until the job ends); the interrupted job
    is failed after the restart, and can be resubmitted."""
    trials = bench_trials("system", model.default_params("system"), seed=3, duration=120.0)
    s = live()
    with httpx.Client(base_url=s.url, timeout=120.0) as c:
        ids = []
        for k in ("train_1", "train_2", "train_3"):
            data = write_trial(tmp_path / f"{k}.csv", trials[k]).read_bytes()
            r = upload(c, data, config="system", name=k, filename=f"{k}.csv")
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
        eventually(lambda: events[-1]["status"] if events else None,
                   lambda status: status == "running", bound_s=120, every_s=0.1)
        assert events and events[-1]["status"] == "running", events
    # SIGTERM: the server exits by itself (not killed at the bound), the stream ends
    assert s.stop(timeout=120), "the server did not exit on SIGTERM; it was killed"
    assert s.proc.returncode is not None
    assert ended.wait(60), "the event stream did not end with the server"

    s2 = live()
    with httpx.Client(base_url=s2.url, timeout=120.0) as c:
        job = c.get(f"/api/jobs/{jid}").json()
        # it stopped while the job ran: the job did not finish, the restart failed it
        assert job["status"] == "failed" and "restart" in job["message"], job
        assert [t["id"] for t in c.get("/api/trials").json()["items"]] == ids
        r = c.post(f"/api/jobs/{jid}/resubmit")
        assert r.status_code == 202 and r.json()["resubmitted_from"] == jid
