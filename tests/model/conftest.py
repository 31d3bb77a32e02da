"""Fixtures shared by the model tests: emulated bench trials, trial files, parameter sets.

- ``bench(config, truth=None, seed=1, duration=None)``: the protocol's four emulated trials
  (:func:`model.data.bench.bench_trials`), made once per session for each argument set.
- ``pendulum_bench``: what ``ipwec bench --config pendulum --duration 40 --seed 3
  --effect quadratic_drag:pendulum:c_q=0.01`` writes (train_1..3.csv, validation.csv,
  truth.json), once per session, as a :class:`BenchRun` (folder, truth, seed, duration).
- ``csv_text(header, rows, meta=())``: trial CSV text; ``pendulum_rows(n, dt)``: rows of
  (t, tau_gen, theta_rel, omega_rel) with small smooth values, which
  ``pendulum_csv(rows, meta=())`` writes under that header.
- ``write_file(name, text)``: a file under the test's ``tmp_path``.
- ``drag_params``: the default pendulum with quadratic drag (c_q = 0.05) on its joint.

Trials are shared between tests: treat them as read-only.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from model.cli.main import main
from model.core.effects import Effect
from model.core.params import ParamSet, default_params
from model.data.bench import bench_trials

#: header of the trials ``pendulum_rows`` makes
PENDULUM_HEAD = ["t", "tau_gen", "theta_rel", "omega_rel"]



@dataclass(frozen=True)
class BenchRun:
    """An ``ipwec bench`` run: its folder and the arguments that made it."""

    dir: Path
    config: str
    truth: ParamSet
    seed: int
    duration: float


@pytest.fixture(scope="session")
def bench():
    """``bench(config, truth=None, *, seed=1, duration=None) -> {name: Trial}``, cached."""
    cache = {}

    def make(config, truth=None, *, seed=1, duration=None):
        key = (config, None if truth is None else truth.to_json(), seed, duration)
        if key not in cache:
            cache[key] = bench_trials(config, truth, seed=seed, duration=duration)
        return cache[key]
    return make


@pytest.fixture(scope="session")
def pendulum_bench(tmp_path_factory) -> BenchRun:
    """``ipwec bench --config pendulum --duration 40 --seed 3 --effect
    quadratic_drag:pendulum:c_q=0.01``, run once: its folder and its truth."""
    d = tmp_path_factory.mktemp("bench") / "pendulum"
    status = main(["bench", "--config", "pendulum", "--duration", "40", "--seed", "3",
                   "--effect", "quadratic_drag:pendulum:c_q=0.01", "--out-dir", str(d)])
    assert status == 0
    truth = default_params("pendulum").replace(
        effects=[Effect("quadratic_drag", "pendulum", {"c_q": 0.01})])
    return BenchRun(dir=d, config="pendulum", truth=truth, seed=3, duration=40.0)


@pytest.fixture(scope="session")
def reproduced(tmp_path_factory) -> Path:
    """``ipwec reproduce --duration 60`` run once (the whole workflow on 60 s trials, three
    configurations): its output folder, for every test that reads what it writes."""
    d = tmp_path_factory.mktemp("reproduce")
    assert main(["reproduce", "--out-dir", str(d), "--duration", "60"]) == 0
    return d


@pytest.fixture(scope="session")
def csv_text():
    """``csv_text(header, rows, meta=()) -> str``: ``# meta`` lines, header, rows."""
    def make(header, rows, meta=()):
        lines = [f"# {m}" for m in meta] + [",".join(header)]
        lines += [",".join(str(v) for v in r) for r in rows]
        return "\n".join(lines) + "\n"
    return make


@pytest.fixture(scope="session")
def pendulum_rows():
    """``pendulum_rows(n=50, dt=0.001)``: a fresh list of (t, tau_gen, theta_rel, omega_rel)
    tuples, for tests that spoil a cell."""
    def make(n=50, dt=0.001):
        t = np.arange(n) * dt
        return [(ti, 0.1 * np.sin(ti), 0.01 * ti, 0.02) for ti in t]
    return make


@pytest.fixture(scope="session")
def pendulum_csv(csv_text):
    """``pendulum_csv(rows, meta=()) -> str``: rows under the header ``PENDULUM_HEAD``."""
    def make(rows, meta=()):
        return csv_text(PENDULUM_HEAD, rows, meta)
    return make


@pytest.fixture
def write_file(tmp_path):
    """``write_file(name, text) -> Path`` under this test's tmp_path."""
    def write(name, text):
        path = tmp_path / name
        path.write_text(text)
        return path
    return write


@pytest.fixture
def drag_params():
    """The default pendulum parameters with quadratic drag c_q = 0.05 N m s^2/rad^2."""
    return default_params("pendulum").replace(
        effects=[Effect("quadratic_drag", "pendulum", {"c_q": 0.05})])


@pytest.fixture(scope="module")
def cluster():
    """A Dask LocalCluster of two worker processes, one thread each, for one test module."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cl:
        yield cl


@pytest.fixture
def dask_ex(cluster):
    """A DaskExecutor on :func:`cluster`."""
    from model.runtime.executor import DaskExecutor

    ex = DaskExecutor(cluster.scheduler_address, no_worker_timeout=30)
    yield ex
    ex.close()
