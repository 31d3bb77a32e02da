"""The API's contract as a client generator reads it: every route typed, one error model,
202 with Location, cancel and delete, pages with a total, bounds at the boundary."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from server.app import create_app


@pytest.fixture
def csvs(bench_csvs):
    return bench_csvs("pendulum", seed=5, duration=40.0)


def test_every_route_has_a_typed_answer_and_one_error_model(tmp_path, make_settings):
    doc = create_app(make_settings(tmp_path), start_jobs=False).openapi()
    schemas = doc["components"]["schemas"]
    assert "HTTPValidationError" not in schemas and "ErrorBody" in schemas
    n = 0
    for path, ops in doc["paths"].items():
        for method, op in ops.items():
            n += 1
            assert op.get("summary") and op.get("tags"), (method, path)
            ok = [c for c in op["responses"] if c.startswith("2")]
            assert ok, (method, path)
            for code in ok:
                if code == "204":
                    continue
                content = op["responses"][code]["content"]
                schema = next(iter(content.values()))["schema"]
                assert schema not in ({}, {"type": "object"}), (method, path, code)
            for code, res in op["responses"].items():
                if code.startswith("4") and (code != "400" or "requestBody" in op):
                    ref = res["content"]["application/json"]["schema"]["$ref"]
                    assert ref.endswith("/ErrorBody"), (method, path, code)
            # uvicorn's own answer to a request it cannot parse, on every route
            assert "text/plain" in op["responses"]["400"]["content"], (method, path)
            assert "401" in op["responses"], (method, path)
    assert n >= 25


def test_queued_jobs_pages_cancel_and_delete(tmp_path, make_settings, upload, csvs):
    with TestClient(create_app(make_settings(tmp_path), start_jobs=False)) as c:
        tid = upload(c, csvs["train_1"]).json()["id"]
        ids = []
        for f in (0.3, 0.5, 0.7):
            r = c.post("/api/jobs/sweep", json={"config": "pendulum", "amplitudes": [0.1],
                                                "frequencies": [f]})
            assert r.status_code == 202 and r.headers["location"] == f"/api/jobs/{r.json()['id']}"
            ids.append(r.json()["id"])
        page = c.get("/api/jobs", params={"limit": 2, "offset": 1}).json()
        assert page["total"] == 3 and [j["id"] for j in page["items"]] == ids[1:]
        assert c.get("/api/jobs", params={"kind": "gap"}).json() == {
            "items": [], "total": 0, "limit": None, "offset": 0}
        for bad in ({"status": "bogus"}, {"kind": "x"}, {"limit": 0}, {"offset": -1}):
            r = c.get("/api/jobs", params=bad)
            assert r.status_code == 422 and next(iter(bad)) in r.json()["detail"], bad
        assert c.get("/api/trials", params={"config": "swing"}).json()["total"] == 0
        assert c.get("/api/trials", params={"config": "boat"}).status_code == 422
        r = c.delete(f"/api/jobs/{ids[0]}")  # queued: refused, kept
        assert r.status_code == 409 and c.get(f"/api/jobs/{ids[0]}").status_code == 200
        assert c.post(f"/api/jobs/{ids[0]}/cancel").json()["status"] == "cancelled"
        assert c.post(f"/api/jobs/{ids[0]}/cancel").status_code == 409
        assert c.delete(f"/api/jobs/{ids[0]}").status_code == 204
        assert c.get(f"/api/jobs/{ids[0]}").status_code == 404
        assert c.delete(f"/api/jobs/{ids[0]}").status_code == 404
        assert c.get("/api/jobs").json()["total"] == 2
        assert c.get(f"/api/trials/{tid}").status_code == 200  # trials untouched


def test_what_a_worker_would_refuse_is_refused_at_the_boundary(tmp_path, make_settings):
    with TestClient(create_app(make_settings(tmp_path, sync_samples=10), start_jobs=False)) as c:
        def simulate(signal):
            return c.post("/api/simulate", json={"config": "pendulum", "signal": signal})

        r = simulate({"kind": "sine", "duration": 1e9, "amplitude": 1, "frequency": 0.5})
        assert r.status_code == 422 and "signal.duration" in r.json()["detail"]
        r = simulate({"kind": "sine", "input": "tau_swing"})  # would be a job: checked now
        assert r.status_code == 422 and "tau_swing" in r.json()["detail"]
        r = simulate({"kind": "chirp"})
        assert r.status_code == 422 and "signal.kind" in r.json()["detail"]
        r = simulate({"kind": "sine", "rate": 1e6})
        assert r.status_code == 422 and "signal.rate" in r.json()["detail"]
        r = simulate({"kind": "sine", "wobble": 1})
        assert r.status_code == 422 and "signal.wobble" in r.json()["detail"]
        assert c.get("/api/jobs").json()["total"] == 0  # nothing was queued
        r = simulate({"kind": "sine", "duration": 1.0, "rate": 100})
        assert r.status_code == 202 and r.headers["location"].startswith("/api/jobs/")
        r = c.get("/api/frequency-response/system", params={"fmax": 1.7e308})
        assert r.status_code == 422 and "fmax" in r.json()["detail"]
        r = c.get("/api/frequency-response/system", params={"fmin": 2, "fmax": 1})
        assert r.status_code == 422 and "fmin < fmax" in r.json()["detail"]
        r = c.post("/api/modes/pendulum", json={"b_rel": "inf"})
        assert r.status_code == 422 and "b_rel" in r.json()["detail"]
        r = c.post("/api/jobs/sweep", json={"config": "pendulum", "amplitudes": {"lo": 0.1},
                                            "frequencies": [0.5]})
        assert r.status_code == 422 and "amplitudes" in r.json()["detail"]


def test_a_trial_as_the_raw_body_is_stored_as_the_form_upload_is(tmp_path, make_settings, csvs):
    size = len(csvs["train_1"])
    with TestClient(create_app(make_settings(tmp_path, max_upload_bytes=3 * size),
                               start_jobs=False)) as c:
        data = csvs["train_1"]
        r = c.post("/api/trials/raw", params={"config": "pendulum", "name": "raw one"},
                   content=data, headers={"Content-Type": "text/csv"})
        assert r.status_code == 201, r.text
        rec = r.json()
        assert rec["name"] == "raw one" and rec["n"] > 1000
        form = c.post("/api/trials", data={"config": "pendulum"},
                      files={"file": ("t.csv", data, "text/csv")}).json()
        assert form["sha256"] == rec["sha256"]  # the same stored data either way
        r = c.post("/api/trials/raw", params={"config": "pendulum"},
                   content=data.replace(b"theta_rel", b"theta_rel[furlong]", 1))
        assert r.status_code == 422 and "furlong" in r.json()["detail"]
        r = c.post("/api/trials/raw", params={"config": "pendulum"}, content=data * 4)
        assert r.status_code == 413 and "bytes" in r.json()["detail"]
        r = c.post("/api/trials/raw", params={"config": "boat"}, content=data)
        assert r.status_code == 422 and "boat" in r.json()["detail"]
        assert c.get("/api/trials").json()["total"] == 2  # the refused ones stored nothing
        assert c.options("/api/trials/raw").headers["allow"] == "POST"


def test_a_signal_of_fewer_than_two_samples_is_refused(tmp_path, make_settings):
    """Found by the fuzz run: a 2e-311 s noise signal was a 500."""
    with TestClient(create_app(make_settings(tmp_path), start_jobs=False)) as c:
        r = c.post("/api/simulate", json={"config": "swing", "variant": "linear",
                                          "signal": {"kind": "noise", "duration": 2.2e-311}})
        assert r.status_code == 422 and "fewer than 2 samples" in r.json()["detail"]


def test_simulation_and_trial_data_as_arrow(tmp_path, make_settings, upload, csvs):
    import json

    import numpy as np
    import pyarrow as pa

    with TestClient(create_app(make_settings(tmp_path), start_jobs=False)) as c:
        tid = upload(c, csvs["train_1"]).json()["id"]
        body = {"config": "pendulum", "trial_id": tid, "decimate": 10}
        as_json = c.post("/api/simulate", json=body).json()
        r = c.post("/api/simulate", json=body, params={"format": "arrow"})
        assert r.headers["content-type"] == "application/vnd.apache.arrow.stream"
        tab = pa.ipc.open_stream(r.content).read_all()
        meta = {k.decode(): v.decode() for k, v in tab.schema.metadata.items()}
        assert json.loads(meta["scores"]) == as_json["scores"]
        assert int(meta["decimate"]) == as_json["decimate"] == 10
        assert np.allclose(tab.column("theta_rel").to_numpy(),
                           as_json["trajectory"]["theta_rel"])
        assert np.allclose(tab.column("measured_theta_rel").to_numpy(),
                           as_json["measured"]["theta_rel"])
        data = c.get(f"/api/trials/{tid}/data").json()
        r = c.get(f"/api/trials/{tid}/data",
                  headers={"Accept": "application/vnd.apache.arrow.stream"})
        tab = pa.ipc.open_stream(r.content).read_all()
        assert tab.num_rows == len(data["t"]) and np.array_equal(
            tab.column("t").to_numpy(), np.array(data["t"]))
        doc = c.get("/openapi.json").json()
        content = doc["paths"]["/api/simulate"]["post"]["responses"]["200"]["content"]
        assert {"application/json", "application/vnd.apache.arrow.stream"} <= set(content)


def test_an_upload_with_nan_gaps_is_refused_or_split_on_request(tmp_path, make_settings):
    import numpy as np

    from model.data.trials import write_trial

    t = np.arange(1000) * 1e-3
    cols = {"tau_gen": np.sin(t), "theta_rel": 0.01 * np.sin(t), "omega_rel": 0.01 * np.cos(t)}
    cols["theta_rel"][500:505] = np.nan
    data = write_trial(tmp_path / "gaps.csv", t=t, columns=cols).read_bytes()
    with TestClient(create_app(make_settings(tmp_path / "d"), start_jobs=False)) as c:
        r = c.post("/api/trials/raw", params={"config": "pendulum"}, content=data)
        assert r.status_code == 422 and "501-505" in r.json()["detail"]
        r = c.post("/api/trials", data={"config": "pendulum", "split_gaps": "true",
                                        "name": "g"}, files={"file": ("g.csv", data)})
        assert r.status_code == 201, r.text
        rec = r.json()
        assert len(rec["parts"]) == 2 and rec["parts"][0] == rec["id"] and rec["n"] == 500
        assert "part 1 of 2" in rec["warnings"][-1]
        second = c.get(f"/api/trials/{rec['parts'][1]}").json()
        assert second["n"] == 495 and second["name"] == "g (2)"


def test_review_findings_stay_fixed(tmp_path, make_settings, upload, csvs):
    """Binary uploads are held to the row limit before decoding; a damaged .mat, a constant
    channel's NaN fit, an unknown field and HEAD are answered, not a 500; a finished job's
    cancel is refused by the store itself."""
    import io

    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq
    from scipy.io import savemat

    with TestClient(create_app(make_settings(tmp_path, max_rows=1000), start_jobs=False)) as c:
        t = np.arange(5000) * 1e-3
        sink = pa.BufferOutputStream()
        pq.write_table(pa.table({"t": t, "tau_gen": 0 * t, "theta_rel": 0 * t}), sink)
        r = c.post("/api/trials/raw", params={"config": "pendulum"},
                   content=sink.getvalue().to_pybytes())
        assert r.status_code == 413 and "5000 rows" in r.json()["detail"]
        buf = io.BytesIO()
        savemat(buf, {"t": t[:500], "theta_rel": 0 * t[:500], "tau_gen": 0 * t[:500]})
        r = c.post("/api/trials/raw", params={"config": "pendulum"},
                   content=buf.getvalue()[:200])
        assert r.status_code == 422 and "MATLAB" in r.json()["detail"]
        r = c.post("/api/trials/raw", params={"config": "pendulum"},
                   content=buf.getvalue().replace(b"theta_rel", b"theta_rex"))
        assert r.status_code == 422
        # a trial whose measured angle is constant: its fit is NaN, answered as null
        const = buf.getvalue()
        tid = c.post("/api/trials/raw", params={"config": "pendulum"}, content=const).json()["id"]
        r = c.post("/api/simulate", json={"config": "pendulum", "trial_id": tid})
        assert r.status_code == 200, r.text
        r = c.post("/api/jobs/identify", json={"config": "pendulum", "train": [tid],
                                               "validation": [tid]})
        assert r.status_code == 422 and "validation" in r.json()["detail"]
        # HEAD wherever GET: the GET's status and headers, no body
        head, get = c.head("/api/health"), c.get("/api/health")
        assert head.status_code == 200 and head.content == b""
        assert head.headers["content-type"] == get.headers["content-type"]
        assert c.head("/api/jobs/nope").status_code == 404
        assert c.head("/api/simulate").status_code == 405  # POST only
        assert "HEAD" in c.options("/api/health").headers["allow"]
        jid = c.post("/api/jobs/sweep", json={"config": "pendulum", "amplitudes": [0.1],
                                              "frequencies": [0.5]}).json()["id"]
        store = c.app.state.store
        store.finish(jid, "succeeded", result={"ok": True})
        assert store.request_cancel(jid) is None
        assert store.job(jid)["status"] == "succeeded" and not store.job(jid)["cancel"]


def test_the_store_reads_both_layouts_and_refuses_damaged_data(tmp_path, csvs):
    """Trials are stored as Arrow IPC files; a data dir of an earlier version has Parquet
    files, read the same; a damaged file fails its checksum instead of loading."""
    import hashlib
    import sqlite3

    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    from model.data.trials import read_trial
    from server.store import Store

    store = Store(tmp_path)
    trial = read_trial(csvs["train_1"], config="pendulum")
    new = store.add_trial(trial, "new")
    path = tmp_path / "trials" / f"{new['id']}.arrow"
    assert path.exists() and not path.with_suffix(".parquet").exists()
    back = store.load_trial(new["id"])
    assert np.array_equal(back.t, trial.t) and back.columns.keys() == trial.columns.keys()
    assert all(np.array_equal(back.columns[k], v) for k, v in trial.columns.items())
    # the layout of an earlier version: the same record, its data as Parquet
    old = store.add_trial(trial, "old")
    table = pa.table({"t": trial.t, **trial.columns})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    data = sink.getvalue().to_pybytes()
    (tmp_path / "trials" / f"{old['id']}.arrow").unlink()
    (tmp_path / "trials" / f"{old['id']}.parquet").write_bytes(data)
    with sqlite3.connect(tmp_path / "ipwec.sqlite") as db:
        db.execute("UPDATE trials SET sha256=? WHERE id=?",
                   (hashlib.sha256(data).hexdigest(), old["id"]))
    again = store.load_trial(old["id"])
    assert np.array_equal(again.columns["theta_rel"], trial.columns["theta_rel"])
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    path.write_bytes(bytes(raw))
    with pytest.raises(IOError, match="checksum"):
        store.load_trial(new["id"])
    store.delete_trial(old["id"])
    assert not (tmp_path / "trials" / f"{old['id']}.parquet").exists()
