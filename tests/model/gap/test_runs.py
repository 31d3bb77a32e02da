"""Matrices on the project's executor (model.gap.selfcheck.runs): a 12-case matrix through a local
Dask scheduler with two worker processes, and through two local processes, gives the rows
of the run in this process; it resumes; a case whose task raises is named and the rows
already in the file stay.

The fast tests' runner is real and cheap: it draws each case's truth and emulates its four
trials (its configuration, effect, noise, excitation, level and rate) for 10 s instead of
minutes, and returns numbers of every column, so each row depends on the whole case.
"""

import dataclasses
import json
import time

import numpy as np
import pytest

from model.cli.main import main
from model.core.errors import ConfigError, ExecutorError
from model.gap.selfcheck import matrix as M
from model.gap.selfcheck.cases import ALL_KEYS, draw_case
from model.gap.selfcheck.detection import LADDER
from model.gap.selfcheck.limit_search import Bisection
from model.gap.selfcheck.runs import read_rows, run_adaptive
from model.runtime.executor import LocalExecutor

CASES, SEED = 12, 3
TIMING = {"elapsed_s", "diagnose_s"}
#: the fields of a real row that say what the diagnosis found
VERDICT = ("verdict", "top1_location", "none_ok", "gap_significant", "decided_by", "leader")


def _emulated_row(case: M.MatrixCase) -> dict:
    """The case's truth and four trials, 10 s long: per trial and column its RMS and its
    last sample, the mean input levels; the scored fields a summary reads (the closure
    the validation trial's RMS over the first training trial's, in %)."""
    t0 = time.perf_counter()
    drawn = draw_case(case.config, case.seed, case.kind, magnitude=case.magnitude or 1.0,
                      spread=False, effect=case.effect, pool=ALL_KEYS)
    trials, levels = M.emulated(dataclasses.replace(case, duration_s=10.0), drawn["truth"])
    cols = {f"{name}.{col}": [float(np.sqrt(np.mean(np.square(v)))), float(v[-1])]
            for name, tr in trials.items() for col, v in tr.columns.items()}
    first = M.MEASURED[case.config][0]
    closure = 100.0 * cols[f"validation.{first}"][0] / cols[f"train_1.{first}"][0]
    return {**case.strata(), "case": case.case, "truth": [e.label for e in drawn["effects"]],
            "columns": cols, **levels, "above_limit": case.effect is not None,
            "top1_location": closure > 100.0, "none_ok": case.effect is None,
            "closure_pct": closure, "verdict": ["x"], "error": None,
            "limit_source": "lower end of MAGNITUDES", "elapsed_s": time.perf_counter() - t0}


def _fails_on_case_7(case: M.MatrixCase) -> dict:
    if case.case == 7:
        raise RuntimeError("the emulator fell over")
    return _emulated_row(case)


def _assert_same_rows(got, want):
    """The same cases in the same order, every field equal but the timings."""
    assert [r["id"] for r in got] == [r["id"] for r in want]
    for a, b in zip(got, want):
        assert set(a) == set(b), a["id"]
        for k in set(a) - TIMING:
            assert a[k] == b[k], f"case {a['id']}: field {k}"


@pytest.fixture(scope="module")
def local_rows(tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "rows.jsonl"
    res = M.run_matrix(CASES, SEED, out=out, runner=_emulated_row)
    return res["rows"], out


def test_the_runner_depends_on_every_case(local_rows):
    rows, out = local_rows
    assert len(rows) == CASES == len(read_rows(out))
    assert {r["config"] for r in rows} == {"swing", "pendulum", "system"}
    assert len({json.dumps(r["columns"]) for r in rows}) == CASES
    assert any(r["truth"] for r in rows) and any(not r["truth"] for r in rows)


@pytest.mark.parametrize("where", ["dask", "processes"])
def test_a_matrix_on_dask_or_local_processes_gives_the_local_rows(where, local_rows, tmp_path,
                                                                  request):
    out = tmp_path / "rows.jsonl"
    kw = ({"executor": request.getfixturevalue("dask_ex")} if where == "dask"
          else {"workers": 2})
    res = M.run_matrix(CASES, SEED, out=out, runner=_emulated_row, **kw)
    _assert_same_rows(res["rows"], local_rows[0])
    assert sorted(r["id"] for r in read_rows(out)) == list(range(CASES))
    assert res["summary"] == M.summarise_matrix(local_rows[0], res["limits"])


def test_a_dask_rerun_runs_only_the_missing_cases(dask_ex, local_rows, tmp_path):
    out = tmp_path / "rows.jsonl"
    lines = local_rows[1].read_text().splitlines()
    # an interrupted run: five rows written, the sixth torn
    out.write_text("\n".join(lines[:5]) + "\n" + lines[5][:30])
    res = M.run_matrix(CASES, SEED, out=out, runner=_emulated_row, executor=dask_ex)
    _assert_same_rows(res["rows"], local_rows[0])
    after = out.read_text().splitlines()
    assert after[:5] == lines[:5]
    ran = [json.loads(line)["id"] for line in after[6:]]  # each task appends its row
    assert sorted(ran) == [json.loads(line)["id"] for line in lines[5:]]


def test_a_case_that_raises_on_a_worker_is_named_and_the_rows_stay(dask_ex, local_rows,
                                                                   tmp_path):
    out = tmp_path / "rows.jsonl"
    before = local_rows[1].read_text().splitlines()[:4]
    out.write_text("\n".join(before) + "\n")
    with pytest.raises(ExecutorError, match="case 7 failed: RuntimeError: the emulator fell "
                       "over; the .* rows finished are in .*rows.jsonl"):
        M.run_matrix(CASES, SEED, out=out, runner=_fails_on_case_7, executor=dask_ex)
    after = out.read_text().splitlines()
    assert after[:4] == before
    ids = [json.loads(line)["id"] for line in after]  # every line whole
    assert 7 not in ids and len(ids) == len(set(ids))
    res = M.run_matrix(CASES, SEED, out=out, runner=_emulated_row, executor=dask_ex)
    _assert_same_rows(res["rows"], local_rows[0])


def test_workers_and_an_executor_are_not_both_given(dask_ex):
    with pytest.raises(ConfigError, match="two places to run"):
        M.run_matrix(2, 1, workers=2, executor=dask_ex, runner=_emulated_row)


def _found_from_level_2(job):
    return {"effect": job.effect, "location": job.location, "level": job.level,
            "factor": job.factor, "rep": job.rep, "found": job.level >= 2, "error": None}


def test_searches_on_dask_find_the_limit_and_run_each_job_once(dask_ex, tmp_path):
    keys = [("backlash", "pendulum"), ("quadratic_drag", "pendulum")]
    searches = [Bisection("pendulum", k, i, reps=3, seed=5, start=s)
                for i, (k, s) in enumerate(zip(keys, (0, 4)))]
    out = tmp_path / "rows.jsonl"
    rows = run_adaptive(searches, _found_from_level_2, key=lambda j: j.id, design={"d": 1},
                        executor=dask_ex, out=out)
    ids = [r["id"] for r in rows]
    assert len(ids) == len(set(ids)) == len(read_rows(out))
    assert all(s.limit()["factor"] == LADDER[2] for s in searches)


def _real_short_case(case: M.MatrixCase) -> dict:
    """A real gap case (emulation and diagnosis) on 60 s trials."""
    return M.run_case(dataclasses.replace(case, duration_s=60.0))


def _assert_close(a, b, where):
    """Equal, numbers to 1e-3 relative: Dask's nanny starts its workers with one BLAS
    thread, a multi-threaded BLAS sums in another order, and the fits' last digits follow
    (a residual ratio differed by 2e-6 relative)."""
    if isinstance(a, dict) and isinstance(b, dict):
        assert set(a) == set(b), where
        for k in a:
            _assert_close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b)):
            _assert_close(x, y, f"{where}[{k}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-3, abs=1e-9), where
    else:
        assert a == b, where


@pytest.mark.slow
def test_a_real_short_matrix_on_dask_gives_the_local_verdicts(dask_ex, tmp_path):
    local = M.run_matrix(CASES, SEED, runner=_real_short_case, executor=LocalExecutor(),
                         out=tmp_path / "local.jsonl")
    remote = M.run_matrix(CASES, SEED, runner=_real_short_case, executor=dask_ex,
                          out=tmp_path / "dask.jsonl")
    for rows in (local["rows"], remote["rows"]):
        assert [r["error"] for r in rows] == [None] * CASES
    assert [r["id"] for r in remote["rows"]] == [r["id"] for r in local["rows"]]
    for a, b in zip(remote["rows"], local["rows"]):
        assert [a[k] for k in VERDICT] == [b[k] for k in VERDICT], a["id"]
        _assert_close({k: v for k, v in a.items() if k not in TIMING},
                      {k: v for k, v in b.items() if k not in TIMING}, f"case {a['id']}")


@pytest.mark.parametrize("how", ["--scheduler", "IPWEC_DASK_SCHEDULER"])
def test_the_cli_runs_a_matrix_on_the_scheduler_it_is_given(how, cluster, local_rows, tmp_path,
                                                            monkeypatch, capsys):
    real = M.run_matrix
    seen = {}

    def cheap(*args, **kw):  # the CLI's run with the cheap runner, on the executor it built
        seen["executor"] = kw["executor"]
        return real(*args, runner=_emulated_row, **kw)

    monkeypatch.setattr(M, "run_matrix", cheap)
    monkeypatch.delenv("IPWEC_DASK_SCHEDULER", raising=False)
    out = tmp_path / "rows.jsonl"
    argv = ["gap-benchmark", "--matrix", "--cases", str(CASES), "--seed", str(SEED),
            "--out", str(out)]
    if how == "--scheduler":
        argv += ["--scheduler", cluster.scheduler_address]
    else:
        monkeypatch.setenv("IPWEC_DASK_SCHEDULER", cluster.scheduler_address)
    assert main(argv) == 0
    assert seen["executor"].name == "dask"
    assert "executor: dask (" in capsys.readouterr().err
    _assert_same_rows(sorted(read_rows(out), key=lambda r: r["id"]), local_rows[0])


@pytest.mark.parametrize("argv, env, says", [
    (["--scheduler", "tcp://127.0.0.1:1"], None, "--scheduler is an option of --matrix"),
    (["--matrix", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], None,
     "--workers 2 asks for local processes and --scheduler names"),
    (["--matrix", "--workers", "2"], "tcp://127.0.0.1:1",
     "--workers 2 asks for local processes and $IPWEC_DASK_SCHEDULER names"),
])
def test_the_cli_refuses_two_places_to_run(argv, env, says, monkeypatch, capsys):
    monkeypatch.delenv("IPWEC_DASK_SCHEDULER", raising=False)
    if env:
        monkeypatch.setenv("IPWEC_DASK_SCHEDULER", env)
    assert main(["gap-benchmark", *argv]) == 2
    assert says in capsys.readouterr().err
