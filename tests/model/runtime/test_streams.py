"""Task streams (model.runtime.streams) on every executor: each result once as it finishes,
items submitted while others run, a task's error with its index, cancelling and stopping.

The Dask cluster is the ``cluster`` fixture of tests/model/conftest.py (processes, one thread
each); the local processes are a :class:`ProcessExecutor` of two.
"""

import os
import threading
import time

import pytest

from model.core.errors import ConfigError, IdentificationCancelled
from model.runtime.executor import (DaskExecutor, LocalExecutor, ProcessExecutor, TaskFailed,
                                    make_executor)


def _square_plus(item, shared, cancel):
    return item * item + shared


def _fail_on_3(item, shared, cancel):
    if item == 3:
        raise ValueError(f"item {item} is bad")
    return item


def _wait_for_cancel(item, shared, cancel):  # works until it is cancelled, never ends else
    while not cancel():
        time.sleep(0.05)
    return item


def _pid_then_forever(item, shared, cancel):  # writes its pid, then never polls cancel
    with open(shared, "w") as f:
        f.write(str(os.getpid()))
    while True:
        time.sleep(0.1)


@pytest.fixture(params=["local", "processes", "dask"])
def executor(request):
    if request.param == "local":
        ex = LocalExecutor()
    elif request.param == "processes":
        ex = ProcessExecutor(2)
    else:
        ex = DaskExecutor(request.getfixturevalue("cluster").scheduler_address,
                          no_worker_timeout=30)
    yield ex
    ex.close()


def test_a_stream_returns_every_result_once_with_items_submitted_meanwhile(executor):
    with executor.stream(_square_plus, shared=10, label="square") as stream:
        assert [stream.submit(i) for i in range(4)] == [0, 1, 2, 3]
        first = stream.next_done()
        assert [stream.submit(i) for i in (4, 5)] == [4, 5]
        rest = list(stream.results())
        assert stream.in_flight == 0
    got = [first, *rest]
    assert sorted(got) == [(i, i * i + 10) for i in range(6)]
    assert executor.map(_square_plus, range(6), shared=1) == [i * i + 1 for i in range(6)]


def test_a_task_error_names_its_index_and_map_raises_it_as_it_was(executor):
    with executor.stream(_fail_on_3, label="item") as stream:
        for i in range(6):
            stream.submit(i)
        seen = []
        with pytest.raises(TaskFailed) as info:
            for _, result in stream.results():
                seen.append(result)
    assert info.value.index == 3 and isinstance(info.value.error, ValueError)
    assert "item 4: ValueError: item 3 is bad" in str(info.value)
    assert 3 not in seen
    with pytest.raises(ValueError, match="item 3 is bad"):
        executor.map(_fail_on_3, range(6))


def test_slots_are_the_tasks_run_at_once(executor):
    assert executor.slots() == (1 if executor.name == "local" else 2)


def test_cancel_stops_the_tasks_in_local_processes():
    flag = {"cancel": False}
    threading.Timer(1.0, lambda: flag.update(cancel=True)).start()
    with pytest.raises(IdentificationCancelled):
        ProcessExecutor(2).map(_wait_for_cancel, range(4), cancel=lambda: flag["cancel"])
    assert flag["cancel"]  # it stopped because it was asked to


def test_leaving_a_stream_terminates_a_task_that_never_polls(tmp_path):
    pid_file = tmp_path / "pid"
    with ProcessExecutor(1).stream(_pid_then_forever, shared=str(pid_file)) as stream:
        stream.submit(0)
        while not pid_file.exists() or not pid_file.read_text():
            time.sleep(0.05)
        pid = int(pid_file.read_text())
    # left with the task running: its process is gone (terminated and reaped), not waited on
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def test_make_executor_gives_local_processes_or_refuses_them_with_a_cluster(monkeypatch):
    monkeypatch.delenv("IPWEC_DASK_SCHEDULER", raising=False)
    ex = make_executor(workers=3)
    assert isinstance(ex, ProcessExecutor) and ex.slots() == 3
    assert isinstance(make_executor("local", workers=1), LocalExecutor)
    with pytest.raises(ConfigError, match="two places to run"):
        make_executor("tcp://127.0.0.1:1", workers=2)
    with pytest.raises(ConfigError, match="positive integer"):
        make_executor(workers=0)
