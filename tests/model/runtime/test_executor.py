"""The Dask executor: the local executor's results, cancellation, dead workers, no workers.

The clusters are ``distributed.LocalCluster``s started here (processes, one thread each).
"""

import os
import signal
import threading
import time

import dask
import numpy as np
import pytest
from distributed import Client, LocalCluster

import model
from model.identification import IdentifyOptions
from model.identification.batch import identify_many
from model.data.bench import bench_trials
from model.core.errors import ExecutorError, IdentificationCancelled
from model.runtime.executor import DaskExecutor, LocalExecutor, make_executor
from model.analysis.sweep import sweep

FAST = IdentifyOptions(free=["J_2", "b_rel", "mu_2"], max_iterations=6, refine_iterations=3)


def _cluster(n=2, **kw):
    return LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                        dashboard_address=None, **kw)


@pytest.fixture(scope="module")
def short_sets():
    truth = model.default_params("pendulum")
    out = []
    for seed in (3, 4):
        tr = bench_trials("pendulum", truth, seed=seed, duration=60.0)
        out.append([tr["train_1"], tr["train_2"]])
    return out


def _running_threads(client):
    return sum(client.run(lambda dask_worker: len(dask_worker.active_threads)).values())


def _seconds_until_idle(client, bound_s):
    """Seconds until no worker thread runs a task (None if still busy after bound_s).

    The scheduler forgets cancelled tasks at once, but their threads run on: only the
    workers know whether the work really stopped."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < bound_s:
        if _running_threads(client) == 0:
            return time.monotonic() - t0
        time.sleep(0.2)
    return None


def _kill_a_busy_worker(address, out, wait_s=0.0):
    """SIGKILL the process of the first worker seen running a task (after wait_s)."""
    with Client(address, set_as_default=False) as c:
        for _ in range(300):
            busy = [w for w, keys in c.processing().items() if keys]
            if busy:
                pid = c.run(os.getpid, workers=[busy[0]])[busy[0]]
                time.sleep(wait_s)  # mid-task
                os.kill(pid, signal.SIGKILL)
                out["pid"] = pid
                return
            time.sleep(0.05)


def test_make_executor_reads_the_setting(monkeypatch):
    monkeypatch.delenv("IPWEC_DASK_SCHEDULER", raising=False)
    assert isinstance(make_executor(), LocalExecutor)
    assert isinstance(make_executor("local"), LocalExecutor)
    monkeypatch.setenv("IPWEC_DASK_SCHEDULER", "tcp://127.0.0.1:1")
    with pytest.raises(ExecutorError, match="cannot reach the Dask scheduler at tcp://127"):
        make_executor(connect_timeout=1)


def test_sweep_is_the_same_on_dask_as_local(dask_ex):
    p = model.default_params("pendulum")
    amps, freqs = np.linspace(0.1, 0.7, 4), np.linspace(0.2, 1.3, 5)
    a = sweep("pendulum", p, amps, freqs)
    seen = []
    b = sweep("pendulum", p, amps, freqs, executor=dask_ex, chunk=2,
              progress=lambda f, m: seen.append(f))
    for ch in a.channels:
        for m in ("rmse", "fit", "thd"):
            np.testing.assert_array_equal(getattr(a, m)[ch], getattr(b, m)[ch])
    np.testing.assert_array_equal(a.steady, b.steady)
    np.testing.assert_array_equal(a.settle_time, b.settle_time)
    assert a.flags == b.flags and a.info["simulations"] == b.info["simulations"]
    assert seen[-1] == 1.0 and seen == sorted(seen)


def test_identifications_are_the_same_on_dask_as_local(dask_ex, short_sets):
    local = identify_many("pendulum", short_sets, FAST, executor=LocalExecutor())
    remote = identify_many("pendulum", short_sets, FAST, executor=dask_ex)
    assert len(remote) == 2
    for a, b in zip(local, remote):
        assert a.params.to_dict() == b.params.to_dict()
        assert a.ci95 == b.ci95
    # and the two sets really are different identifications
    assert local[0].params["b_rel"] != local[1].params["b_rel"]


@pytest.mark.slow
def test_gap_refits_are_the_same_on_dask_as_local(dask_ex):
    from model.core.effects import Effect
    from model.gap.pipeline.diagnosis import diagnose

    truth = model.default_params("pendulum").replace(
        effects=[Effect("quadratic_drag", "pendulum", {"c_q": 0.08})])
    tr = bench_trials("pendulum", truth, seed=31, duration=150.0)
    train, val = [tr["train_1"], tr["train_2"], tr["train_3"]], [tr["validation"]]
    a = diagnose("pendulum", train, val).document
    b = diagnose("pendulum", train, val, executor=dask_ex).document
    va, vb = a["verdict"]["effects"], b["verdict"]["effects"]
    assert [(e["effect"], e["location"]) for e in va] == [(e["effect"], e["location"]) for e in vb]
    for x, y in zip(va, vb):
        assert x["params"] == pytest.approx(y["params"], rel=1e-6)
    assert a["verdict"]["effect"] == "quadratic_drag"
    assert [(c["effect"], c["location"]) for c in a["candidates"]] == [
        (c["effect"], c["location"]) for c in b["candidates"]]
    # the same refits, to rounding: Dask's nanny starts its workers with one BLAS thread
    # (distributed.yaml: OMP/OPENBLAS_NUM_THREADS 1), and a multi-threaded BLAS sums the
    # profile's least-squares steps in another order (scores differed by 1e-10)
    for x, y in zip(a["candidates"], b["candidates"]):
        assert (x["score"] is None) == (y["score"] is None), x["effect"]
        if x["score"] is not None:
            assert x["score"] == pytest.approx(y["score"], rel=1e-6, abs=1e-9), x["effect"]
    assert a["verdict"]["confidence"] == pytest.approx(b["verdict"]["confidence"], abs=1e-3)


@pytest.mark.slow
def test_cancel_stops_the_running_dask_tasks(dask_ex):
    truth = model.default_params("pendulum")
    tr = bench_trials("pendulum", truth, seed=8, duration=600.0)
    one = [tr["train_1"], tr["train_2"], tr["train_3"]]
    flag = {"cancel": False}
    threading.Timer(4.0, lambda: flag.update(cancel=True)).start()
    with pytest.raises(IdentificationCancelled):
        identify_many("pendulum", [one] * 6, executor=dask_ex, cancel=lambda: flag["cancel"])
    assert flag["cancel"]  # it stopped because it was asked to, not for another reason
    # the tasks that were running stop too, at their next cancel check (about a second),
    # not after finishing their identification (tens of seconds each on one thread;
    # without the cancel event they ran on for more than 40 s)
    with Client(dask_ex.address, set_as_default=False) as c:
        assert _seconds_until_idle(c, 300.0) is not None


def test_a_submission_that_fails_halfway_stops_the_tasks_already_running(dask_ex):
    def wait_for_cancel(item, shared, cancel):  # works until it is cancelled, never ends else
        while not cancel():
            time.sleep(0.1)
        return item

    class Unsendable:  # the third input fails to go to the cluster, after the first two run
        def __reduce__(self):
            time.sleep(2.0)
            raise TypeError("this input cannot be pickled")

    with pytest.raises(TypeError, match="Unsendable|cannot be pickled"):
        dask_ex.map(wait_for_cancel, [1, 2, Unsendable()], label="halfway")
    # the tasks end only through the cancel event: idle at all means they were stopped (the
    # bound only keeps a broken executor from hanging the test)
    with Client(dask_ex.address, set_as_default=False) as c:
        assert _seconds_until_idle(c, 600.0) is not None


def test_a_killed_worker_is_retried_and_the_job_completes(cluster, short_sets):
    local = identify_many("pendulum", short_sets, FAST, executor=LocalExecutor())
    ex = DaskExecutor(cluster.scheduler_address, no_worker_timeout=60)
    killed = {}
    th = threading.Thread(target=_kill_a_busy_worker,
                          args=(cluster.scheduler_address, killed, 0.5))
    th.start()
    try:
        remote = identify_many("pendulum", short_sets, FAST, executor=ex)
    finally:
        th.join()
        ex.close()
    assert "pid" in killed
    for a, b in zip(local, remote):
        assert a.params.to_dict() == b.params.to_dict()


def test_workers_that_keep_dying_fail_the_job_clearly(short_sets):
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with _cluster(n=1) as cl:
            ex = DaskExecutor(cl.scheduler_address, no_worker_timeout=60)

            killed = {}
            th = threading.Thread(target=_kill_a_busy_worker,
                                  args=(cl.scheduler_address, killed))
            th.start()
            try:
                with pytest.raises(ExecutorError, match="died"):
                    identify_many("pendulum", short_sets, FAST, executor=ex)
            finally:
                th.join()
                ex.close()
            assert "pid" in killed


def test_no_workers_fails_instead_of_hanging():
    with _cluster(n=0) as cl:
        ex = DaskExecutor(cl.scheduler_address, no_worker_timeout=2.0)
        try:
            with pytest.raises(ExecutorError, match="no Dask worker has been connected"):
                sweep("pendulum", model.default_params("pendulum"), [0.2], [0.5],
                      executor=ex)
        finally:
            ex.close()
