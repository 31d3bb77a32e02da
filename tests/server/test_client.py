"""A client generated from the live server's OpenAPI document (openapi-python-client, at
test time, into tmp_path) drives the API: a trial upload, a simulation run as a job and an
identification job, each followed to its end and its result read as the kind's typed
model."""

from __future__ import annotations

import importlib
import io
import os
import shutil
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

PACKAGE = "ipwec_generated_client"


def _generator() -> str:
    exe = shutil.which("openapi-python-client", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.fail("openapi-python-client is not installed: pip install -e '.[test]'")
    return exe


@pytest.fixture
def generated(tmp_path):
    """``generated(url)``: the client package generated from ``url``/openapi.json,
    imported (and removed from sys.modules at the end)."""
    made = []

    def make(url: str):
        out = tmp_path / "client" / PACKAGE
        bin_dir = str(Path(sys.executable).parent)  # the generator formats with ruff
        res = subprocess.run(
            [_generator(), "generate", "--url", f"{url}/openapi.json", "--output-path",
             str(out), "--meta", "none"], capture_output=True, text=True, timeout=300,
            env={**os.environ, "PATH": bin_dir + os.pathsep + os.environ.get("PATH", "")})
        assert res.returncode == 0 and (out / "client.py").exists(), res.stdout + res.stderr
        sys.path.insert(0, str(out.parent))
        made.append(str(out.parent))
        importlib.invalidate_caches()
        return importlib.import_module(PACKAGE)

    yield make
    for p in made:
        sys.path.remove(p)
    for name in [m for m in sys.modules if m == PACKAGE or m.startswith(PACKAGE + ".")]:
        del sys.modules[name]


def test_a_generated_client_runs_simulate_and_identify_jobs(live, generated, bench_csvs,
                                                            eventually):
    # every simulation over 10 samples is a job: the client follows one to its result
    server = live(workers=1, env={"IPWEC_SYNC_SAMPLES": "10"})
    pkg = generated(server.url)

    def mod(name):
        return importlib.import_module(f"{PACKAGE}.{name}")

    models, types = mod("models"), mod("types")
    get_health, simulate = mod("api.health.get_health"), mod("api.simulate.simulate")
    upload_trial, list_trials = mod("api.trials.upload_trial"), mod("api.trials.list_trials")
    submit_identify_job = mod("api.jobs.submit_identify_job")
    get_job, list_jobs = mod("api.jobs.get_job"), mod("api.jobs.list_jobs")

    def follow(jid: str):
        """The job (the generated model of its kind) once it has ended."""
        job = eventually(lambda: get_job.sync(jid, client=client),
                         lambda j: str(j.status) in ("succeeded", "failed", "cancelled"),
                         bound_s=600)
        assert str(job.status) == "succeeded", job
        return job

    with pkg.Client(base_url=server.url, timeout=httpx.Timeout(120.0),
                    raise_on_unexpected_status=True) as client:
        health = get_health.sync(client=client)
        assert isinstance(health, models.Health) and health.status == "ok"

        csvs = bench_csvs("pendulum", seed=5, duration=40.0)
        ids = []
        for name in ("train_1", "validation"):
            body = models.BodyUploadTrial(
                file=types.File(payload=io.BytesIO(csvs[name]), file_name=f"{name}.csv",
                                mime_type="text/csv"),
                config=models.BodyUploadTrialConfig.PENDULUM, name=name)
            rec = upload_trial.sync(client=client, body=body)
            assert isinstance(rec, models.TrialPublic), rec
            assert rec.n == 40_000
            ids.append(rec.id)
        page = list_trials.sync(client=client)
        assert page.total == 2 and [t.id for t in page.items] == ids

        # a simulation of a test signal, queued (202) and run as a job
        sim = simulate.sync(client=client, body=models.SimulateRequest(
            config=models.SimulateRequestConfig.SWING,
            signal=models.Signal(kind=models.SignalKind.SINE, duration=2.0, rate=100.0)))
        assert isinstance(sim, models.JobQueued) and str(sim.kind) == "simulate", sim
        job = follow(sim.id)
        assert isinstance(job, models.SimulateJob)
        assert isinstance(job.result, models.SimulateResult)
        assert job.result.samples == 200 and job.result.config == "swing"
        assert len(job.result.trajectory["theta_swing"]) > 10

        # an identification, its estimates in the typed result
        req = models.IdentifyRequest(config=models.IdentifyRequestConfig.PENDULUM,
                                     train=[ids[0]], validate=[ids[1]], free=["J_2"])
        queued = submit_identify_job.sync(client=client, body=req)
        assert isinstance(queued, models.JobQueued), queued
        job = follow(queued.id)
        assert isinstance(job, models.IdentifyJob)
        assert isinstance(job.result, models.IdentifyResult)
        assert job.result.free == ["J_2"]
        estimate = job.result.estimates["J_2"]
        lo, hi = job.result.params.bounds["J_2"]
        assert lo <= estimate <= hi and job.result.params.values["J_2"] == estimate
        assert [row["name"] for row in job.result.table if row["free"]] == ["J_2"]

        # a refusal is the typed error body, each error with its place
        bad = submit_identify_job.sync_detailed(client=client, body=models.IdentifyRequest(
            config=models.IdentifyRequestConfig.PENDULUM, train=[ids[0]], free=["nosuch"]))
        assert bad.status_code == 422
        assert isinstance(bad.parsed, models.ErrorBody) and "nosuch" in bad.parsed.detail
        assert [list(e.loc) for e in bad.parsed.errors] == [["body", "free", 0]]
        listed = list_jobs.sync(client=client)
        assert listed.total == 2 and {str(j.kind) for j in listed.items} == {"simulate",
                                                                          "identify"}
