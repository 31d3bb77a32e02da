"""Schemathesis against a live ``ipwec serve`` (loopback, a bounded time): every check that
applies (tests/server/schemathesis.toml says which do not, and why), zero failures."""

from __future__ import annotations

import io
import os
import shutil
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from server.launch import LiveServer

pytestmark = pytest.mark.slow

HERE = Path(__file__).resolve().parent
#: the run's time budget (s) and seed (the same cases in every run, so that CI does not
#: depend on luck; change it to look elsewhere); the checks are every one but those
#: schemathesis.toml turns off
MAX_TIME_S = 150
SEED = 20261217


def _cli() -> list[str]:
    exe = shutil.which("schemathesis", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.fail("schemathesis is not installed: pip install -e '.[test]'")
    return [exe]


def _records(server: LiveServer, csv: bytes) -> dict[str, str]:
    """A stored trial and a finished (cancelled) job for the path parameters."""
    with httpx.Client(base_url=server.url, headers=server.headers, timeout=60) as c:
        tid = c.post("/api/trials", data={"config": "pendulum"},
                     files={"file": ("t.csv", io.BytesIO(csv), "text/csv")}).json()["id"]
        jid = c.post("/api/jobs/sweep", json={"config": "pendulum", "amplitudes": [0.1],
                                              "frequencies": [0.5]}).json()["id"]
        c.post(f"/api/jobs/{jid}/cancel")
    return {"IPWEC_FUZZ_TRIAL": tid, "IPWEC_FUZZ_JOB": jid}


def run_fuzz(server: LiveServer, env: dict[str, str], max_time_s: int = MAX_TIME_S):
    cmd = [*_cli(), "--config-file", str(HERE / "schemathesis.toml"), "run",
           f"{server.url}/openapi.json", "--max-time", str(max_time_s), "--seed", str(SEED),
           "--workers", "1", "--request-timeout", "60",
           "--no-color"]
    return subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, **env},
                          timeout=max_time_s + 600)


def test_schemathesis_finds_nothing(tmp_path, bench_csvs):
    csv = bench_csvs("pendulum", seed=5, duration=20.0)["train_1"]
    env = {"IPWEC_MAX_QUEUE": "4", "IPWEC_MAX_GRID_POINTS": "4"}
    with LiveServer(tmp_path / "data", workers=1, env=env) as server:
        res = run_fuzz(server, _records(server, csv))
    out = res.stdout + res.stderr
    (tmp_path / "schemathesis.txt").write_text(out)
    summary = out[out.rfind("SUMMARY"):] if "SUMMARY" in out else out[-4000:]
    assert res.returncode == 0, out[-20000:]
    assert "generated" in summary and "failure" not in summary.split("Test cases:")[-1], summary
