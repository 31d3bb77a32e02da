"""Shared fixtures of the server tests: settings on a temporary data dir, uploads, waiting
for a job, emulated trial files, and real ``ipwec serve`` processes."""

from __future__ import annotations

import io
import json
import time

import pytest

from server.launch import LiveServer
from server.settings import Settings

TERMINAL = ("succeeded", "failed", "cancelled")


@pytest.fixture
def make_settings():
    """``make_settings(path, **overrides)``: test settings on ``path`` (no samples, no 3D
    view, two workers)."""

    def make(path, **kw) -> Settings:
        return Settings(**{"data_dir": str(path), "load_samples": False, "workers": 2,
                           "view3d": False, **kw})

    return make


@pytest.fixture
def upload():
    """``upload(client, data, config=..., name=..., mapping=..., filename=...)``: POST a
    trial file (bytes) to /api/trials; returns the response."""

    def post(client, data: bytes, config="pendulum", name=None, mapping=None,
             filename="t.csv", **kw):
        form = {"config": config}
        if name:
            form["name"] = name
        if mapping is not None:
            form["mapping"] = mapping
        return client.post("/api/trials", data=form,
                           files={"file": (filename, io.BytesIO(data), "text/csv")}, **kw)

    return post


def poll(fn, until, bound_s: float = 300.0, every_s: float = 0.2):
    """Call ``fn()`` until ``until(value)`` holds or ``bound_s`` s have passed; returns the
    last value either way, so the caller asserts the property itself (the bound is only
    there so that a broken server fails the test instead of hanging it)."""
    deadline = time.monotonic() + bound_s
    while True:
        value = fn()
        if until(value) or time.monotonic() > deadline:
            return value
        time.sleep(every_s)


@pytest.fixture
def eventually():
    """The :func:`poll` helper: ``eventually(fn, until, bound_s=300)``."""
    return poll


@pytest.fixture
def wait_job():
    """``wait_job(client, jid, until=TERMINAL, bound_s=...)``: the job's record once its
    status is in ``until`` (or when the bound runs out). What the job went through on the
    way is in its recorded events (:func:`job_events`), not in what polls happened to
    see: a job can finish between two polls."""

    def wait(client, jid, until=TERMINAL, bound_s: float = 900.0, **kw):
        return poll(lambda: client.get(f"/api/jobs/{jid}", **kw).json(),
                    lambda j: j["status"] in until, bound_s)

    return wait


@pytest.fixture
def job_events():
    """``job_events(client, jid)``: a finished job's recorded events, oldest first, as its
    event stream replays them: ``{id, status, progress, message, error, time}`` for every
    state it was in (queued, running, each progress report, its end)."""

    def get(client, jid, **kw) -> list[dict]:
        text = client.get(f"/api/jobs/{jid}/events", **kw).text
        return [json.loads(line[len("data: "):]) for line in text.splitlines()
                if line.startswith("data: ")]

    return get


@pytest.fixture(scope="session")
def bench_csvs(tmp_path_factory):
    """``bench_csvs(config, seed, duration)``: the bench emulator's trials of ``config``
    with the default parameters as CSV bytes, name -> bytes (made once per session)."""
    import model
    from model.data.bench import bench_trials
    from model.data.trials import write_trial

    made: dict = {}

    def get(config="pendulum", seed=5, duration=40.0) -> dict[str, bytes]:
        key = (config, seed, duration)
        if key not in made:
            d = tmp_path_factory.mktemp(f"{config}_{seed}")
            trials = bench_trials(config, model.default_params(config), seed=seed,
                                  duration=duration)
            made[key] = {k: write_trial(d / f"{k}.csv", tr).read_bytes()
                         for k, tr in trials.items()}
        return made[key]

    return get


@pytest.fixture
def live(tmp_path):
    """``live(workers=2)``: a started ``ipwec serve`` on ``tmp_path`` (call again after a
    stop to restart on the same data); every one is stopped at the end."""
    servers: list[LiveServer] = []

    def start(workers: int = 2, **kw) -> LiveServer:
        s = LiveServer(tmp_path, workers=workers, **kw)
        servers.append(s)
        return s.start()

    yield start
    for s in servers:
        s.close()
