"""The OpenAPI document as a client generator reads it (readable operation ids, typed job
results, the token's security scheme, the error model) and the API keeping its word:
submit-time refusals naming the field, 400 for a body that is not JSON, HEAD, /docs from
this machine, ``ipwec --version``."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest
from fastapi.testclient import TestClient

from server.app import create_app


@pytest.fixture
def doc(tmp_path, make_settings):
    return create_app(make_settings(tmp_path), start_jobs=False).openapi()


def _ops(doc):
    return [(m, p, op) for p, ops in doc["paths"].items() for m, op in ops.items()]


def test_operation_ids_are_readable_and_unique(doc):
    ids = [op["operationId"] for _, _, op in _ops(doc)]
    assert len(set(ids)) == len(ids)
    for i in ids:
        assert re.fullmatch(r"[a-z][a-z0-9]*(_[a-z0-9]+)*", i) and "_api_" not in i, i
    assert {"list_trials", "get_trial_data", "submit_identify_job", "get_job",
            "follow_job_events", "upload_trial", "simulate"} <= set(ids)
    assert doc["paths"]["/api/trials/{tid}/data"]["get"]["operationId"] == "get_trial_data"


def test_job_results_are_typed_by_kind(doc):
    schemas = doc["components"]["schemas"]
    got = doc["paths"]["/api/jobs/{jid}"]["get"]["responses"]["200"]["content"][
        "application/json"]["schema"]
    assert got["discriminator"]["propertyName"] == "kind"
    mapping = got["discriminator"]["mapping"]
    assert set(mapping) == {"identify", "sweep", "gap", "power", "simulate"}
    for kind, ref in mapping.items():
        job = schemas[ref.rsplit("/", 1)[1]]
        assert job["properties"]["kind"]["const"] == kind
        result = job["properties"]["result"]["anyOf"]
        assert {"type": "null"} in result and any("$ref" in r for r in result), kind
    identify = schemas["IdentifyJob"]["properties"]["result"]["anyOf"]
    assert {r.get("$ref", "").rsplit("/", 1)[-1] for r in identify} >= {
        "IdentifyResult", "IdentifyBatchResult"}
    assert schemas["SweepResult"]["properties"]["steady"]["items"]["items"]["type"] == "boolean"
    for name in ("JobPublic", "JobQueued"):
        props = schemas[name]["properties"]
        assert props["status"]["enum"] == ["queued", "running", "succeeded", "failed",
                                           "cancelled"]
        assert set(props["kind"]["enum"]) == {"identify", "sweep", "gap", "power", "simulate"}


def test_the_token_is_a_security_scheme_of_every_api_operation(doc):
    schemes = doc["components"]["securitySchemes"]
    assert schemes["bearer"] == {**schemes["bearer"], "type": "http", "scheme": "bearer"}
    assert "IPWEC_API_TOKEN" in schemes["bearer"]["description"]
    for method, path, op in _ops(doc):
        assert path.startswith("/api")
        assert {"bearer": []} in op["security"], (method, path)


def test_the_error_model_keeps_each_errors_place_and_type(doc):
    schemas = doc["components"]["schemas"]
    assert set(schemas["ErrorBody"]["properties"]) == {"detail", "errors"}
    assert schemas["ErrorBody"]["required"] == ["detail"]
    assert set(schemas["ErrorItem"]["required"]) == {"loc", "type", "msg"}
    identify = schemas["IdentifyRequest"]
    # train xor train_sets, free or fixed, as JSON Schema says them
    assert identify["dependentSchemas"]["train"] == {"not": {"required": ["train_sets"]}}
    assert identify["dependentSchemas"]["free"] == {"not": {"required": ["fixed"]}}
    assert identify["properties"]["free"]["minItems"] == 1


@pytest.fixture
def api(tmp_path, make_settings, bench_csvs):
    """A client on an app that queues (and never runs) jobs, with a pendulum trial stored:
    (client, trial id)."""
    csv = bench_csvs("pendulum", seed=5, duration=40.0)["train_1"]
    with TestClient(create_app(make_settings(tmp_path, sync_samples=10),
                               start_jobs=False)) as c:
        r = c.post("/api/trials/raw", params={"config": "pendulum"}, content=csv,
                   headers={"Content-Type": "text/csv"})
        assert r.status_code == 201, r.text
        yield c, r.json()["id"]


def test_every_field_a_job_would_refuse_is_refused_at_submit(api):
    c, tid = api

    def refused(path, body, status, loc, word):
        r = c.post(path, json=body)
        assert r.status_code == status, (body, r.text)
        err = r.json()
        assert word in err["detail"], err
        assert [e["loc"] for e in err["errors"]] == [loc], err
        assert all(e["type"] and e["msg"] for e in err["errors"])

    ident = "/api/jobs/identify"
    base = {"config": "pendulum", "train": [tid]}
    refused(ident, {**base, "free": ["nosuch"]}, 422, ["body", "free", 0], "nosuch")
    refused(ident, {**base, "fixed": ["J_2", "wobble"]}, 422, ["body", "fixed", 1], "wobble")
    refused(ident, {**base, "free": ["J_2"], "fixed": ["J_2"]}, 422, ["body", "fixed"],
            "J_2 is in both")
    refused(ident, {**base, "params": {"wobble": 1.0}}, 422, ["body", "params", "wobble"],
            "unknown parameter")
    refused(ident, {**base, "params": {"J_2": -1.0}}, 422, ["body", "params", "J_2"], "J_2")
    refused(ident, {**base, "train": [tid, "nope"]}, 404, ["body", "train", 1], "nope")
    refused(ident, {**base, "validate": ["nope"]}, 404, ["body", "validate", 0], "nope")
    refused(ident, {**base, "train_sets": [[tid]]}, 422, ["body", "train"], "not both")
    refused(ident, {"config": "pendulum"}, 422, ["body", "train"], "train_sets")
    refused(ident, {"config": "swing", "train": [tid]}, 422, ["body", "train", 0],
            "pendulum trial")
    refused(ident, {"config": "pendulum", "train_sets": [[tid], [tid, "x"]]}, 404,
            ["body", "train_sets", 1, 1], "x")
    refused(ident, {**base, "free": []}, 422, ["body", "free"], "free")
    refused("/api/jobs/sweep", {"config": "pendulum", "input": "tau_swing",
                                "amplitudes": [0.1], "frequencies": [0.5]}, 422,
            ["body", "input"], "tau_swing")
    refused("/api/jobs/sweep", {"config": "pendulum", "amplitudes": [0.1],
                                "frequencies": [0.5], "params": {"m_1": 3.0}}, 422,
            ["body", "params", "m_1"], "m_1")
    refused("/api/jobs/gap", {"config": "pendulum", "train": [tid], "validate": ["zz"]}, 404,
            ["body", "validate", 0], "zz")
    refused("/api/jobs/gap", {"config": "pendulum", "train": [tid], "validate": [tid],
                              "effects": ["quadratic_drag", "wobble"]}, 422,
            ["body", "effects", 1], "wobble")
    # a simulation long enough to be a job: its parameters and effects are checked first
    sim = {"config": "pendulum", "signal": {"kind": "sine", "duration": 1.0, "rate": 100}}
    refused("/api/simulate", {**sim, "params": {"nope": 1.0}}, 422, ["body", "params", "nope"],
            "nope")
    refused("/api/simulate", {**sim, "effects": ["wobble:pendulum"]}, 422,
            ["body", "effects", 0], "wobble")
    refused("/api/simulate", {"config": "pendulum", "trial_id": "nope"}, 404,
            ["body", "trial_id", 0], "nope")
    # a schema's refusal keeps pydantic's place and type
    r = c.post(ident, json={**base, "free": "J_2"})
    assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["body", "free"]
    assert r.json()["errors"][0]["type"] == "list_type" and "free" in r.json()["detail"]
    assert c.get("/api/jobs").json()["total"] == 0  # nothing was queued
    assert c.post(ident, json={**base, "free": ["J_2", "b_rel"]}).status_code == 202
    assert c.post(ident, json={"config": "pendulum", "train_sets": [[tid], [tid]],
                               "fixed": ["J_2"]}).status_code == 202
    assert c.post("/api/simulate", json=sim).status_code == 202


def test_a_body_that_is_not_json_is_a_400(api):
    c, _ = api
    for content, ctype in ((b"{not json", "application/json"),
                           (b"\xff\xfe{}", "application/json"),
                           (b'{"config": "swing"}', "text/plain")):
        r = c.post("/api/jobs/identify", content=content, headers={"Content-Type": ctype})
        assert r.status_code == 400, (content, r.text)
        assert r.json()["detail"].startswith("body: ") and r.json()["errors"][0]["loc"] == [
            "body"]


def test_head_is_answered_wherever_get_is(api):
    c, tid = api
    for path in ("/api/health", "/api/trials", f"/api/trials/{tid}", f"/api/trials/{tid}/data",
                 "/api/params/pendulum", "/openapi.json", "/docs", "/vendor/docs/swagger-ui.css",
                 "/vendor/plotly.min.js", "/"):
        get, head = c.get(path), c.head(path)
        assert head.status_code == get.status_code, path
        assert head.content == b"", path
        assert head.headers.get("content-type") == get.headers.get("content-type"), path


def test_docs_are_served_from_this_machine(api):
    c, _ = api
    page = c.get("/docs")
    assert page.status_code == 200
    urls = re.findall(r"""(?:src|href|url)\s*[=:]\s*["']([^"']+)["']""", page.text)
    assert urls and all(u.startswith("/") for u in urls), urls
    for u in urls:
        assert c.get(u).status_code == 200, u
    assert "http://" not in page.text and "https://" not in page.text


def test_ipwec_version():
    out = subprocess.run([sys.executable, "-m", "server.cli", "--version"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and re.fullmatch(r"ipwec \d+\.\d+\.\S+\n", out.stdout), out
