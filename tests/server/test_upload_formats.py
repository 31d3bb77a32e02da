"""Uploads of the files benches write (MATLAB structs, matrices with a column list, v7.3,
';'/decimal-comma CSVs; written by scipy and h5py, not ipwec) with the sep, decimal and
columns fields, and parameter bounds widened through the API (simulate, an identify job)."""

from __future__ import annotations

import io

import numpy as np
import pytest
from fastapi.testclient import TestClient

import model
from model.core.params import check_bounds
from model.data.bench import bench_trials
from server.app import create_app
from tests.bench_files import columns_of, european_csv, mat73_bytes, savemat_bytes


@pytest.fixture(scope="module")
def trial():
    return bench_trials("pendulum", model.default_params("pendulum"), seed=4,
                        duration=10.0)["validation"]


def _post(c, data: bytes, filename: str, **form):
    return c.post("/api/trials", data={"config": "pendulum", **form},
                  files={"file": (filename, io.BytesIO(data), "application/octet-stream")})


def _files(cols):
    names = list(cols)
    m = np.column_stack(list(cols.values()))
    return {
        "struct.mat": (savemat_bytes({"data": cols}), {}),
        "matrix.mat": (savemat_bytes({"M": m, "columns": np.array(names, dtype=object)}), {}),
        "bare.mat": (savemat_bytes({"M": m}), {"columns": ",".join(names)}),
        "v73_struct.mat": (mat73_bytes({"data": cols}), {}),
        "v73_matrix.mat": (mat73_bytes({"M": m, "columns": names}), {}),
        "v73_bare.mat": (mat73_bytes({"M": m}), {"columns": ",".join(names)}),
        "semicolon.csv": (european_csv(cols), {}),
        "semicolon_told.csv": (european_csv(cols), {"sep": ";", "decimal": ","}),
        "tabs.csv": (european_csv(cols, sep="\t"), {"sep": "tab", "decimal": ","}),
    }


def test_every_bench_format_uploads(tmp_path, make_settings, trial):
    cols = columns_of(trial)
    with TestClient(create_app(make_settings(tmp_path))) as c:
        for name, (data, form) in _files(cols).items():
            for raw in (False, True):  # the form upload, and the dashboard's raw body
                r = (c.post("/api/trials/raw", params={"config": "pendulum", "name": name,
                                                       **form}, content=data,
                            headers={"Content-Type": "application/octet-stream"})
                     if raw else _post(c, data, name, **form))
                assert r.status_code == 201, (name, raw, r.text)
                rec = r.json()
                assert rec["n"] == trial.n and set(rec["columns"]) == set(trial.columns)
                d = c.get(f"/api/trials/{rec['id']}/data").json()
                for k, v in trial.columns.items():
                    np.testing.assert_allclose(d["columns"][k], v, rtol=1e-12, atol=1e-15,
                                               err_msg=f"{name} {k}")


def test_upload_refusals_name_the_column_row_or_field(tmp_path, make_settings, trial):
    cols = columns_of(trial)
    m5 = np.column_stack([*cols.values(), cols["t"]])
    with TestClient(create_app(make_settings(tmp_path))) as c:
        r = _post(c, savemat_bytes({"M": m5, "columns": np.array(list(cols), dtype=object)}),
                  "five.mat")
        assert r.status_code == 422
        assert "5 columns" in r.json()["detail"] and "4 names" in r.json()["detail"]
        assert r.json()["detail"].startswith("'five.mat'")  # the file, by its name
        r = _post(c, mat73_bytes({"M": m5}), "five73.mat", columns="t,tau_gen,theta_rel")
        assert r.status_code == 422 and "3 names" in r.json()["detail"]
        r = _post(c, savemat_bytes({"M": m5}), "bare.mat")
        assert r.status_code == 422 and "without column names" in r.json()["detail"]
        bad = european_csv(cols).replace(b"\n0,05;", b"\n0,05;x", 1)
        r = _post(c, bad, "bad.csv")
        assert r.status_code == 422
        assert "column 'tau_gen'" in r.json()["detail"] and "row 51" in r.json()["detail"]
        r = _post(c, european_csv(cols), "sep.csv", sep=",", decimal=",")
        assert r.status_code == 422 and "needs another separator" in r.json()["detail"]
        r = _post(c, european_csv(cols), "sep.csv", sep="|")
        assert r.status_code == 422 and "sep" in r.json()["detail"]
        r = c.post("/api/trials/raw", params={"config": "pendulum", "decimal": "x"},
                   content=european_csv(cols))
        assert r.status_code == 422 and "decimal" in r.json()["detail"]
        assert c.get("/api/trials").json()["total"] == 0


def test_widened_bounds_through_the_api(tmp_path, make_settings, wait_job, trial):
    body = {"config": "pendulum", "params": {"m_2": 20.0}}
    with TestClient(create_app(make_settings(tmp_path))) as c:
        tid = _post(c, savemat_bytes({"data": columns_of(trial)}), "t.mat").json()["id"]
        r = c.post("/api/simulate", json={**body, "trial_id": tid})
        assert r.status_code == 422
        assert "m_2 = 20 kg is outside its bounds [13, 15]" in r.json()["detail"]
        r = c.post("/api/simulate", json={**body, "trial_id": tid,
                                          "bounds": {"m_2": [0.5, 30]}})
        assert r.status_code == 200, r.text
        s = r.json()
        p = model.default_params("pendulum").replace(bounds={"m_2": (0.5, 30.0)}, m_2=20.0)
        want = model.simulate_trial(trial, "pendulum", p).channel("theta_rel")
        np.testing.assert_allclose(s["trajectory"]["theta_rel"], want[::s["decimate"]],
                                   rtol=1e-9, atol=1e-12)
        for bounds, words in (({"m_2": [-1, 30]}, "lower bound -1 kg is physically "
                                                  "impossible"),
                              ({"m_2": [30, 1]}, "lower 30 must be below upper 1"),
                              ({"b_rel": [-0.1, 3]}, "b_rel"),
                              ({"mass": [1, 2]}, "unknown parameter 'mass'")):
            r = c.post("/api/simulate", json={**body, "trial_id": tid, "bounds": bounds})
            assert r.status_code == 422 and words in r.json()["detail"], (bounds, r.text)
        r = c.post("/api/simulate", json={**body, "trial_id": tid, "bounds": {"m_2": [1]}})
        assert r.status_code == 422 and "bounds" in r.json()["detail"]
        r = c.post("/api/jobs/gap", json={"config": "pendulum", "train": [tid],
                                          "validate": [tid], "bounds": {"m_2": [0, 30]}})
        assert r.status_code == 422 and "m_2" in r.json()["detail"]


def test_an_identify_job_searches_within_widened_bounds(tmp_path, make_settings, wait_job):
    """A 20 kg pendulum (the paper's bound is 15 kg), its trials a v7.3 file and a
    ';'/decimal-comma CSV: identified within the request's bounds."""
    b = check_bounds("pendulum", {"m_2": [5, 30]})
    truth = model.default_params("pendulum").replace(bounds=b, m_2=20.0)
    trials = bench_trials("pendulum", truth, seed=3, duration=40.0)
    with TestClient(create_app(make_settings(tmp_path))) as c:
        ids = [_post(c, mat73_bytes({"data": columns_of(trials["train_1"])}), "1.mat"),
               _post(c, european_csv(columns_of(trials["train_2"])), "2.csv")]
        assert all(r.status_code == 201 for r in ids), [r.text for r in ids]
        req = {"config": "pendulum", "train": [r.json()["id"] for r in ids], "free": ["m_2"]}
        r = c.post("/api/jobs/identify", json={**req, "params": {"m_2": 20.0}})
        assert r.status_code == 422 and "bounds" in r.json()["detail"]  # refused now
        r = c.post("/api/jobs/identify", json={**req, "bounds": {"m_2": [5, 30]}})
        assert r.status_code == 202, r.text
        job = wait_job(c, r.json()["id"])
        assert job["status"] == "succeeded", job
        row = next(x for x in job["result"]["table"] if x["name"] == "m_2")
        assert (row["min"], row["max"]) == (5.0, 30.0)
        assert row["estimate"] == pytest.approx(20.0, rel=0.03)
        assert job["request"]["bounds"] == {"m_2": [5.0, 30.0]}
