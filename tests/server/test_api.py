"""The REST API through FastAPI's test client: trials, simulate, jobs, restart, refusals."""

import json
import time

import pytest
from fastapi.testclient import TestClient

import model
from server import bridge
from server.app import create_app
from server.launch import free_port


@pytest.fixture
def csvs(bench_csvs):
    return bench_csvs("pendulum", seed=5, duration=40.0)


def test_trials_simulate_and_identify_job(tmp_path, csvs, make_settings, upload, wait_job,
                                          job_events):
    with TestClient(create_app(make_settings(tmp_path))) as c:
        assert c.get("/api/health").json()["status"] == "ok"
        info = c.get("/api/params/pendulum").json()
        assert {"J_2", "b_rel"} <= {p["name"] for p in info["parameters"]}
        ids = []
        for k in ("train_1", "train_2", "validation"):
            r = upload(c, csvs[k], name=k)
            assert r.status_code == 201, r.text
            rec = r.json()
            assert rec["config"] == "pendulum" and rec["n"] == 40_000
            assert rec["rate_hz"] == pytest.approx(1000.0)
            ids.append(rec["id"])
        assert [t["id"] for t in c.get("/api/trials").json()["items"]] == ids
        d = c.get(f"/api/trials/{ids[0]}/data", params={"decimate": 100}).json()
        assert len(d["t"]) == 400 and set(d["columns"]) >= {"theta_rel", "tau_gen"}
        d = c.get(f"/api/trials/{ids[0]}/data", params={"t0": 10, "t1": 11}).json()
        assert d["t"][0] >= 10 and d["t"][-1] <= 11
        # simulate a stored trial: fit % per channel
        s = c.post("/api/simulate", json={"config": "pendulum", "trial_id": ids[2]}).json()
        assert s["scores"]["theta_rel"]["fit_percent"] > 99
        assert len(s["trajectory"]["t"]) <= 2501
        s = c.post("/api/simulate", json={"config": "swing", "variant": "linear", "signal": {
            "kind": "sine", "amplitude": 1, "frequency": 0.5, "duration": 10}}).json()
        assert len(s["trajectory"]["theta_swing"]) > 100
        # an identification job with progress, to completion
        truth = dict(model.default_params("pendulum").values)
        start = {k: truth[k] for k in ("m_2", "r_2", "mu_2", "k_backlash", "theta_s")}
        r = c.post("/api/jobs/identify", json={"config": "pendulum", "train": ids[:2],
                                               "validate": ids[2:], "free": ["J_2", "b_rel"],
                                               "params": start})
        assert r.status_code == 202, r.text
        job = wait_job(c, r.json()["id"])
        assert job["status"] == "succeeded", job
        assert job["result"]["estimates"]["J_2"] == pytest.approx(0.494, rel=0.02)
        assert job["progress"] == 1.0
        assert job["created"] <= job["started"] <= job["finished"]
        assert job["elapsed_s"] == pytest.approx(job["finished"] - job["started"])
        # its progress along the way, from the events the job recorded (however fast it
        # ran: the worker always records its first report between 0 and 1)
        events = job_events(c, job["id"])
        assert [e["status"] for e in events][:2] == ["queued", "running"]
        assert events[-1]["status"] == "succeeded" and events[-1]["progress"] == 1.0
        assert any(0 < e["progress"] < 1 for e in events), events
        assert all(e["time"] <= f["time"] for e, f in zip(events, events[1:]))
        text = c.get(f"/api/jobs/{job['id']}/events").text
        seqs = [int(line[4:]) for line in text.splitlines() if line.startswith("id: ")]
        assert len(seqs) == len(events) and seqs == sorted(seqs)
        resumed = c.get(f"/api/jobs/{job['id']}/events",
                        headers={"Last-Event-ID": str(seqs[0])}).text  # a reconnect
        assert resumed.count("data: ") == len(events) - 1
        assert c.head(f"/api/jobs/{job['id']}/events").headers["content-type"].startswith(
            "text/event-stream")
        assert c.delete(f"/api/trials/{ids[0]}").status_code == 204
        assert c.get(f"/api/trials/{ids[0]}").status_code == 404


def test_cancel_restart_and_resubmit(tmp_path, csvs, make_settings, upload, wait_job):
    with TestClient(create_app(make_settings(tmp_path, workers=1))) as c:
        tid = upload(c, csvs["train_1"]).json()["id"]
        body = {"config": "pendulum", "train": [tid]}
        a = c.post("/api/jobs/identify", json=body).json()
        b = c.post("/api/jobs/identify", json=body).json()  # queued behind a (one worker)
        q = c.post("/api/jobs/sweep", json={"config": "pendulum", "amplitudes": [0.2],
                                            "frequencies": [0.5]}).json()
        assert wait_job(c, a["id"], until=("running", "succeeded", "failed"))[
            "status"] == "running"
        assert c.post(f"/api/jobs/{b['id']}/cancel").json()["status"] == "cancelled"
        assert c.post(f"/api/jobs/{a['id']}/cancel").json()["cancel"] is True
        r = c.delete(f"/api/jobs/{a['id']}")  # running: refused, nothing removed
        assert r.status_code == 409 and "cancel it first" in r.json()["detail"]
        job = wait_job(c, a["id"], bound_s=300)
        assert job["status"] == "cancelled" and job["error"] is None, job
        assert job["progress"] < 1.0 and c.get(f"/api/jobs/{a['id']}").json()["result"] is None
        r = c.post(f"/api/jobs/{a['id']}/cancel")  # finished: nothing to cancel
        assert r.status_code == 409 and "cancelled" in r.json()["detail"]
    # a job that was "running" when the server went away, and a queued one
    app2 = create_app(make_settings(tmp_path, workers=1), start_jobs=False)
    store = app2.state.store
    stuck = store.add_job("sweep", {"config": "pendulum", "amplitudes": [0.2],
                                    "frequencies": [0.5]})
    store.claim_next()  # the queued sweep q or stuck moves to running
    with TestClient(create_app(make_settings(tmp_path, workers=1))) as c:
        assert c.get(f"/api/trials/{tid}").json()["id"] == tid
        jobs = {j["id"]: j for j in c.get("/api/jobs").json()["items"]}
        assert jobs[a["id"]]["status"] == "cancelled"
        failed = [j for j in jobs.values() if j["status"] == "failed"]
        assert failed and "restart" in failed[0]["message"]
        r = c.post(f"/api/jobs/{failed[0]['id']}/resubmit")
        assert r.status_code == 202
        job = wait_job(c, r.json()["id"])
        assert job["status"] == "succeeded" and job["resubmitted_from"] == failed[0]["id"]
        for jid in (q["id"], stuck["id"]):
            assert c.get(f"/api/jobs/{jid}").json()["status"] in ("succeeded", "failed")


def test_refusals(tmp_path, csvs, make_settings, upload):
    small = make_settings(tmp_path, max_upload_bytes=3_000_000, max_rows=30_000, max_queue=1,
                          max_grid_points=100)
    with TestClient(create_app(small, start_jobs=False)) as c:
        big = csvs["train_1"]
        r = upload(c, big + b"\n" * 3_000_000)
        assert r.status_code == 413 and "bytes" in r.json()["detail"]
        r = upload(c, big)  # 40 000 rows > 30 000
        assert r.status_code == 413 and "rows" in r.json()["detail"]
        head = b"t,tau_gen,theta_rel,omega_rel\n0,0,0,0\n0.001,0,zz,0\n0.002,0,0,0\n"
        r = upload(c, head)
        assert r.status_code == 422 and "theta_rel" in r.json()["detail"]
        r = upload(c, b"t,tau_gen,theta_rel[furlong],omega_rel\n0,0,0,0\n0.001,0,0,0\n")
        assert r.status_code == 422 and "furlong" in r.json()["detail"]
        r = upload(c, b"\x00\xff\xfe garbage")
        assert r.status_code == 422
        r = upload(c, head, config="boat")
        assert r.status_code == 422 and "boat" in r.json()["detail"]
        r = upload(c, head, mapping="{not json")
        assert r.status_code == 422 and "mapping" in r.json()["detail"]
        ok = upload(c, csvs["validation"][:200_000].rsplit(b"\n", 1)[0] + b"\n")
        assert ok.status_code == 201, ok.text
        tid = ok.json()["id"]
        r = c.post("/api/simulate", json={"config": "pendulum", "trial_id": tid,
                                          "params": {"J_2": -1}})
        assert r.status_code == 422 and "J_2" in r.json()["detail"]
        r = c.post("/api/simulate", json={"config": "pendulum", "trial_id": tid,
                                          "params": {"wobble": 1}})
        assert r.status_code == 422 and "wobble" in r.json()["detail"]
        r = c.post("/api/simulate", json={"config": "pendulum", "trial_id": tid,
                                          "params": {"b_rel": 1e9}})
        assert r.status_code == 422 and "b_rel" in r.json()["detail"]
        r = c.post("/api/simulate", json={"config": "swing", "trial_id": tid})
        assert r.status_code == 422 and "pendulum trial" in r.json()["detail"]
        r = c.post("/api/simulate", json={"config": "pendulum", "trial_id": "nope"})
        assert r.status_code == 404
        r = c.post("/api/jobs/identify", json={"config": "pendulum", "train": ["nope"]})
        assert r.status_code == 404 and "train" in r.json()["detail"]
        r = c.post("/api/jobs/identify", json={"config": "pendulum", "train": []})
        assert r.status_code == 422 and "train" in r.json()["detail"]
        r = c.post("/api/jobs/sweep", json={"config": "pendulum", "amplitudes": {
            "lo": 0.1, "hi": 1, "n": 20}, "frequencies": {"lo": 0.1, "hi": 1, "n": 20}})
        assert r.status_code == 422 and "20 x 20" in r.json()["detail"]
        r = c.post("/api/jobs/gap", json={"config": "pendulum", "train": [tid],
                                          "validate": [tid], "effects": ["wobble"]})
        assert r.status_code == 422 and "wobble" in r.json()["detail"]
        r = c.post("/api/jobs/gap", json={"config": "pendulum", "train": [tid],
                                          "validate": [tid], "discover": "sometimes"})
        assert r.status_code == 422 and "discover" in r.json()["detail"]
        assert c.post("/api/jobs/sweep", json={"config": "pendulum", "amplitudes": [0.1],
                                               "frequencies": [0.5]}).status_code == 202
        r = c.post("/api/jobs/sweep", json={"config": "pendulum", "amplitudes": [0.1],
                                            "frequencies": [0.5]})
        assert r.status_code == 429 and "queue" in r.json()["detail"]
        assert c.get("/api/jobs/nope").status_code == 404
        assert c.get("/api/trials/../../etc/passwd").status_code == 404
        assert c.get("/api/params/boat").status_code == 422
        r = c.post("/api/simulate", content=b"{not json", headers={
            "content-type": "application/json"})
        assert r.status_code == 400 and "not valid JSON" in r.json()["detail"]
        assert r.json()["errors"][0]["type"] == "json_invalid"
        # nothing stored was lost or corrupted by the refusals
        assert [t["id"] for t in c.get("/api/trials").json()["items"]] == [tid]
        assert c.post("/api/simulate", json={"config": "pendulum", "trial_id": tid}
                      ).status_code == 200
        json.dumps(c.get("/api/modes/system").json())


def test_view3d_scene_and_frontend(tmp_path, make_settings):
    port = free_port()
    with TestClient(create_app(make_settings(tmp_path, view3d=True, view3d_port=port))) as c:
        info = c.get("/api/view3d").json()
        assert info["enabled"] and info["port"] >= port
        t = [i * 0.01 for i in range(200)]
        r = c.post("/api/view3d/scene", json={
            "config": "system", "t": t, "simulated": {
                "theta_swing": [0.1] * 200, "theta_rel": [0.2] * 200},
            "measured": {"theta_swing": [0.0] * 200, "theta_rel": [0.1] * 200},
            "params": {"L_y": 0.4, "r_2": 0.1}, "title": "test"})
        assert r.json() == {"ok": True, "frames": 200}
        r = c.post("/api/view3d/scene", json={"config": "system", "t": t, "simulated": {
            "theta_rel": [0.2] * 5}})
        assert r.status_code == 422 and "samples" in r.json()["detail"]
        assert c.post("/api/view3d/control", json={"action": "pause", "time": 1.0}).json()[
            "playing"] is False
        state = c.get("/api/view3d/state").json()
        assert state["time"] == 1.0 and state["t_end"] == pytest.approx(1.99)
        # inputs colour the drive and the generator; a floor lights up the ghost
        r = c.post("/api/view3d/scene", json={
            "config": "system", "t": t, "simulated": {"theta_rel": [0.2] * 200},
            "measured": {"theta_rel": [0.25] * 200}, "inputs": {"tau_gen": [1.0] * 200},
            "floor": {"theta_rel": 0.01}})
        assert r.status_code == 200, r.text
        r = c.post("/api/view3d/scene", json={"config": "system", "t": t,
                                              "floor": {"omega_rel": 0.01}})
        assert r.status_code == 422 and "floor" in r.json()["detail"]
        before = c.get("/api/view3d").json()["frames_drawn"]
        for _ in range(300):  # the animation's thread draws on (waits up to 30 s for it)
            time.sleep(0.1)
            if c.get("/api/view3d").json()["frames_drawn"] > before:
                break
        assert c.get("/api/view3d").json()["frames_drawn"] > before
        js = c.get("/vendor/plotly.min.js")
        assert js.status_code == 200 and len(js.content) > 1_000_000
        page = c.get("/")
        assert page.status_code in (200, 404)  # 200 once frontend/index.html exists


def test_power_job_result(tmp_path, make_settings, wait_job):
    with TestClient(create_app(make_settings(tmp_path))) as c:
        body = {"config": "system", "dampings": [0.05, 0.2], "frequencies": [0.5, 0.75],
                "amplitude": 2.0}
        r = c.post("/api/jobs/power", json=body)
        assert r.status_code == 202, r.text
        job = wait_job(c, r.json()["id"])
        assert job["status"] == "succeeded", job
    pw = job["result"]["power_w"]
    assert len(pw) == 2 and len(pw[0]) == 2
    # the worker's map is the model's, through the JSON round trip unchanged
    here = bridge.run_job("power", body, None, lambda f, m: None, lambda: False)
    assert job["result"] == json.loads(json.dumps(here))
    assert job["result"]["dampings"] == body["dampings"]


def test_gap_job_result_carries_the_split_and_the_held_out_closure(tmp_path, csvs, bench_csvs,
                                                                    make_settings, upload,
                                                                    wait_job):
    """A gap job on a given baseline, one effect to consider (a short job): its typed
    result keeps ``split`` and ``held_out`` (a 100 s validation trial is cut into 60 s
    that select and 40 s that only report)."""
    from server.results import GapResult

    long = bench_csvs("pendulum", seed=5, duration=100.0)
    with TestClient(create_app(make_settings(tmp_path))) as c:
        train = [upload(c, csvs[k], name=k).json()["id"] for k in ("train_1", "train_2")]
        val = upload(c, long["validation"], name="validation").json()["id"]
        m_2 = model.default_params("pendulum")["m_2"]
        r = c.post("/api/jobs/gap", json={"config": "pendulum", "train": train,
                                          "validate": [val], "params": {"m_2": m_2},
                                          "effects": ["quadratic_drag"], "discover": "never"})
        assert r.status_code == 202, r.text
        job = wait_job(c, r.json()["id"])
        assert job["status"] == "succeeded", job
    res = job["result"]
    split = res["split"]
    assert split["has_report_part"] and split["report_share"] == 0.4
    assert split["parts"] == [{"trial": "validation_1", "selection_s": 60.0, "report_s": 40.0}]
    assert res["shrink"]["part"] == "selection"
    ho = res["held_out"]
    assert ho["part"] == "report" and ho["seconds"] == pytest.approx(40.0, abs=0.01)
    assert ho["level"] == 0.9 and ho["blocks"] == 4 and ho["floor_methods"]
    lo, hi = ho["baseline_residual_to_floor_interval"]
    assert lo <= ho["baseline_residual_to_floor"] <= hi
    for row in ho["models"]:  # no effect on these trials: most likely none
        assert set(row) >= {"model", "closure_pct", "closure_interval_pct", "share_pct"}
    # the typed result passes the entry through unchanged, and its error form too
    assert GapResult.model_validate(res).model_dump(mode="json")["held_out"] == ho
    assert GapResult.model_validate({**res, "held_out": {"error": "diverged"}}).held_out.error
