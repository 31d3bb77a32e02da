"""Deployment: the API token, jobs on a Dask cluster, and docker-compose.yml against the
settings the app reads."""

import re
from pathlib import Path

import pytest
import yaml
from distributed import LocalCluster
from fastapi.testclient import TestClient

from server import bridge
from server.app import create_app
from server.settings import Settings

ROOT = Path(__file__).resolve().parents[2]


def test_api_token_guards_every_api_call(tmp_path, make_settings):
    app = create_app(make_settings(tmp_path, api_token="s3cret"), start_jobs=False)
    with TestClient(app) as c:
        r = c.get("/api/health")
        assert r.status_code == 401 and "Authorization" in r.json()["detail"]
        assert c.get("/api/trials").status_code == 401
        assert c.post("/api/jobs/sweep", json={}).status_code == 401
        assert c.get("/api/health", headers={"Authorization": "Bearer wrong"}).status_code \
            == 401
        ok = c.get("/api/health", headers={"Authorization": "Bearer s3cret"})
        assert ok.status_code == 200 and ok.json()["auth"] is True
        assert c.get("/api/trials", headers={"X-API-Token": "s3cret"}).status_code == 200
        assert c.get("/api/health?token=s3cret").status_code == 200  # for EventSource
        assert c.get("/").status_code == 200  # the page itself; it asks for the token
        assert c.get("/api.js").status_code == 200  # a page module, not an /api call
    open_app = create_app(make_settings(tmp_path / "open", workers=1), start_jobs=False)
    with TestClient(open_app) as c:
        h = c.get("/api/health").json()
        assert h["auth"] is False and h["executor"] == "local worker processes"


@pytest.fixture(scope="module")
def cluster():
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cl:
        yield cl


def test_jobs_run_on_dask_with_the_local_result_and_cancel(tmp_path, cluster, make_settings,
                                                           wait_job):
    body = {"config": "pendulum", "amplitudes": {"lo": 0.1, "hi": 0.6, "n": 3},
            "frequencies": {"lo": 0.2, "hi": 1.2, "n": 4}}
    local = bridge._sweep(body, None, lambda f, m: None, lambda: False,
                          bridge.executor(""))
    app = create_app(make_settings(tmp_path, workers=1,
                                   dask_scheduler=cluster.scheduler_address))
    with TestClient(app) as c:
        assert c.get("/api/health").json()["executor"].startswith("dask tcp://")
        before = cluster.scheduler.transition_counter
        jid = c.post("/api/jobs/sweep", json=body).json()["id"]
        job = wait_job(c, jid)
        assert job["status"] == "succeeded", job
        assert cluster.scheduler.transition_counter > before  # its tasks ran on the cluster
        res = job["result"]
        for ch in local["rmse"]:
            assert res["rmse"][ch] == local["rmse"][ch]
            assert res["thd"][ch] == local["thd"][ch]
        # a big sweep, cancelled once its tasks run on the cluster
        big = {**body, "amplitudes": {"lo": 0.05, "hi": 1.0, "n": 40},
               "frequencies": {"lo": 0.1, "hi": 1.5, "n": 60}}
        jid = c.post("/api/jobs/sweep", json=big).json()["id"]
        wait_job(c, jid, until=("running", "succeeded", "failed"))
        assert c.post(f"/api/jobs/{jid}/cancel").status_code == 200
        job = wait_job(c, jid)
        assert job["status"] == "cancelled", job


def test_unreachable_scheduler_fails_the_job_clearly(tmp_path, make_settings, wait_job):
    app = create_app(make_settings(tmp_path, workers=1, dask_scheduler="tcp://127.0.0.1:9"))
    body = {"config": "pendulum", "amplitudes": [0.2], "frequencies": [0.5]}
    with TestClient(app) as c:
        jid = c.post("/api/jobs/sweep", json=body).json()["id"]
        job = wait_job(c, jid)
        assert job["status"] == "failed"
        assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in job["error"]


# ---- the compose stack, checked without a Docker engine --------------------------------
@pytest.fixture(scope="module")
def compose():
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())


def _env(service) -> dict:
    env = service.get("environment") or {}
    if isinstance(env, list):
        env = dict(e.split("=", 1) for e in env)
    return {k: str(v) for k, v in env.items()}


def test_compose_services_match_the_settings_the_app_reads(compose):
    services = compose["services"]
    assert {"api", "scheduler", "worker"} <= set(services)
    known = set(Settings.env_names())
    for name, svc in services.items():
        for var in _env(svc):
            if var.startswith("IPWEC_"):
                assert var in known, f"{name}: {var} is not a setting the app reads"
    api = _env(services["api"])
    assert api["IPWEC_HOST"] == "0.0.0.0"  # all interfaces, inside the container only
    assert Settings().host == "127.0.0.1"  # outside one, the default stays local
    # the API's scheduler is the one the workers join and the scheduler listens on
    sched = api["IPWEC_DASK_SCHEDULER"]
    host, port = re.match(r"tcp://([\w.-]+):(\d+)$", sched).groups()
    assert host == "scheduler"
    assert sched in services["worker"]["command"]
    assert port in services["scheduler"]["command"]
    # the data dir is a named volume
    mounts = services["api"]["volumes"]
    vol = next(m for m in mounts if m.endswith(":" + api["IPWEC_DATA_DIR"]))
    assert vol.split(":")[0] in compose["volumes"]
    # health checks on /api/health, sending the token when one is set
    check = " ".join(services["api"]["healthcheck"]["test"])
    assert "/api/health" in check and "IPWEC_API_TOKEN" in check
    assert f":{api['IPWEC_PORT']}/api/health" in check
    assert "healthcheck" in services["scheduler"]
    # workers scale: no fixed name, no published port
    assert "container_name" not in services["worker"] and "ports" not in services["worker"]
    for svc in services.values():
        assert svc["image"] == services["api"]["image"] and svc.get("build")


def test_the_docs_document_every_setting_and_the_deployment():
    page = (ROOT / "docs" / "deployment.md").read_text()
    for var in Settings.env_names():
        assert var in page, f"docs/deployment.md does not document {var}"
    assert "docker compose up" in page and "--scale worker=" in page
    assert "dask worker tcp://" in page  # workers on other machines
    dockerfile = (ROOT / "Dockerfile").read_text()
    assert 'CMD ["ipwec", "serve"]' in dockerfile and "RUN pip install '.[dask,view3d]'" in dockerfile
