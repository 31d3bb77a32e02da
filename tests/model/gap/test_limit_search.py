"""The bisection search for detection limits, on a runner whose answer is known."""

import math

import pytest

from model.gap.selfcheck.runs import read_rows, run_adaptive
from model.gap.selfcheck.detection import LADDER, NOT_REACHED
from model.gap.selfcheck.limit_search import UNDECIDED, Bisection, start_level


def _fake(limit_level, flaky=()):
    """A runner: found at or above ``limit_level``, except the (level, rep) in ``flaky``."""
    calls = []

    def run(job):
        calls.append((job.level, job.rep))
        found = job.level >= limit_level and (job.level, job.rep) not in flaky
        return {"effect": job.effect, "location": job.location, "level": job.level,
                "factor": job.factor, "rep": job.rep, "found": found, "error": None}
    return run, calls


def _search(start, reps=3):
    return Bisection("pendulum", ("backlash", "pendulum"), 2, reps=reps, seed=7, start=start)


@pytest.mark.parametrize("truth", range(len(LADDER) + 1))
@pytest.mark.parametrize("start", [0, 2, 5])
def test_bisection_finds_the_lowest_passing_level_from_any_start(truth, start):
    s = _search(start)
    run, calls = _fake(truth)
    run_adaptive([s], run, key=lambda j: j.id, design={"d": 1})
    lim = s.limit()
    if truth == len(LADDER):
        assert lim["factor"] is None and lim["method"] == NOT_REACHED
    else:
        assert lim["factor"] == LADDER[truth]
        assert math.isclose(lim["size_at_limit"], LADDER[truth] * 0.006)
    # a failing level stops at its first miss; at most ceil(log2(7)) + 1 levels are probed
    assert len({lv for lv, _ in calls}) <= 4
    for lv in {lv for lv, _ in calls}:
        n = sum(c[0] == lv for c in calls)
        assert n == (3 if lv >= truth else 1)


def test_one_miss_in_three_fails_a_level_and_ten_reps_allow_one():
    s = _search(2)
    run, _ = _fake(0, flaky={(2, 1)})
    run_adaptive([s], run, key=lambda j: j.id, design={"d": 1})
    assert s.limit()["factor"] == LADDER[3]  # level 2 failed on rep 1: the limit is above
    s10 = _search(2, reps=10)
    run, _ = _fake(0, flaky={(2, 1), (0, 4)})
    run_adaptive([s10], run, key=lambda j: j.id, design={"d": 1})
    assert s10.limit()["factor"] == LADDER[0] and s10.limit()["found_share"][LADDER[0]] == 0.9


def test_a_resumed_search_runs_only_what_is_missing(tmp_path):
    out = tmp_path / "rows.jsonl"
    run, calls = _fake(3)
    first = run_adaptive([_search(0)], run, key=lambda j: j.id, design={"d": 1}, out=out)
    n_rows = len(out.read_text().splitlines())
    assert n_rows == len(first) == len(calls)
    lines = out.read_text().splitlines()
    out.write_text("\n".join(lines[:2]) + "\n" + lines[2][:10])  # torn after two rows
    again, calls2 = _fake(3)
    s = _search(0)
    rows = run_adaptive([s], again, key=lambda j: j.id, design={"d": 1}, out=out)
    assert len(calls2) == len(calls) - 2 and len(rows) == len(calls)
    assert s.limit()["factor"] == LADDER[3]
    with pytest.raises(Exception, match="another design"):
        run_adaptive([_search(0)], again, key=lambda j: j.id, design={"d": 2}, out=out)
    assert len(read_rows(out)) == len(calls)  # the torn line does not swallow the next row


def test_several_searches_run_side_by_side():
    a, b = _search(1), Bisection("pendulum", ("quadratic_drag", "pendulum"), 0, reps=3,
                                 seed=7, start=1)
    run, calls = _fake(2)
    rows = run_adaptive([a, b], run, key=lambda j: j.id, design={"d": 1})
    assert a.limit()["factor"] == b.limit()["factor"] == LADDER[2]
    assert len(rows) == len(calls) == 2 * len({(r["level"], r["rep"]) for r in rows})


def test_start_level_is_the_lowest_at_or_above_the_prediction():
    assert start_level(None) == 2 and start_level(float("nan")) == 2
    assert start_level(0.001) == 0 and start_level(0.2) == 2 and start_level(0.21) == 3
    assert start_level(118.0) == len(LADDER) - 1 and start_level(math.inf) == len(LADDER) - 1


def test_limits_from_rows_take_the_lowest_pass_above_the_highest_failure():
    from model.gap.selfcheck.limit_search import limits_from_rows

    def rows(levels):
        return [{"effect": "backlash", "location": "pendulum", "level": lv, "found": f,
                 "error": None} for lv, fs in levels.items() for f in fs]
    # level 2 passed by luck below a failed level 3: the limit is level 4, not 2
    lim = limits_from_rows(rows({2: [True] * 3, 3: [True, False], 4: [True] * 3}), 3)
    assert lim["backlash@pendulum"]["factor"] == LADDER[4]
    assert lim["backlash@pendulum"]["found_share"] == {LADDER[2]: 1.0, LADDER[3]: 0.5,
                                                        LADDER[4]: 1.0}
    top = limits_from_rows(rows({5: [False]}), 3)["backlash@pendulum"]
    assert top["factor"] is None and top["method"] == NOT_REACHED
    open_ = limits_from_rows(rows({3: [True, True]}), 3)["backlash@pendulum"]
    assert open_["factor"] is None and open_["method"] == UNDECIDED  # nothing decided yet


def test_pooled_rows_pass_at_ninety_percent_and_a_stopped_search_is_an_upper_bound():
    from model.gap.selfcheck.limit_search import limits_from_rows

    def rows(levels):
        return [{"effect": "backlash", "location": "pendulum", "level": lv, "found": f,
                 "error": None} for lv, fs in levels.items() for f in fs]
    pooled = limits_from_rows(rows({1: [True] * 20 + [False], 0: [True] * 17 + [False] * 4}),
                              3)["backlash@pendulum"]
    assert pooled["factor"] == LADDER[1]  # 20 of 21 is 95 %; 17 of 21 is 81 %
    assert pooled["method"] == "bisection on the ladder"
    stopped = limits_from_rows(rows({3: [True] * 3}), 3)["backlash@pendulum"]
    assert stopped["factor"] == LADDER[3] and "at most" in stopped["method"]
    gap = limits_from_rows(rows({0: [False], 3: [True] * 3}), 3)["backlash@pendulum"]
    assert gap["factor"] == LADDER[3] and "above x0.05" in gap["method"]


def test_saved_limits_print_as_a_table_and_count_in_the_matrix(tmp_path):
    from model.gap.selfcheck.limits import (detection_limits, format_limits, limit_factor,
                                            save_limits)
    from model.gap.selfcheck.limit_search import limits_from_rows

    rows = [{"effect": "backlash", "location": "pendulum", "level": 2, "found": True,
             "error": None}] * 3 + [{"effect": "angle_offset", "location": "pendulum",
                                     "level": 5, "found": False, "error": None}]
    path = save_limits({"config": "pendulum", "reps": 3,
                        "limits": limits_from_rows(rows, 3)}, tmp_path / "limits.json")
    limits = detection_limits(path)
    text = format_limits(limits)
    assert "backlash@pendulum" in text and "x0.2" in text and "not reached" in text
    assert limit_factor(limits, "pendulum", ("backlash", "pendulum")) == (0.2, "measured")
    assert limit_factor(limits, "pendulum", ("angle_offset", "pendulum"))[0] is None


def _pool_runner(job):
    """A picklable runner for worker processes: found from level 2 up."""
    return {"effect": job.effect, "location": job.location, "level": job.level,
            "factor": job.factor, "rep": job.rep, "found": job.level >= 2, "error": None}


def test_searches_in_worker_processes_run_each_job_once_and_find_the_limit(tmp_path):
    keys = [("backlash", "pendulum"), ("quadratic_drag", "pendulum"),
            ("cogging_torque", "pendulum")]
    searches = [Bisection("pendulum", k, i, reps=3, seed=5, start=s)
                for i, (k, s) in enumerate(zip(keys, (0, 3, 5)))]
    out = tmp_path / "rows.jsonl"
    rows = run_adaptive(searches, _pool_runner, key=lambda j: j.id, design={"d": 1},
                        workers=2, out=out)
    ids = [r["id"] for r in rows]
    assert len(ids) == len(set(ids)) == len(read_rows(out))
    assert all(s.limit()["factor"] == LADDER[2] for s in searches)
    for s in searches:  # a failed level costs its first miss and what else was in flight
        for lv, got in s.found.items():
            assert len(got) == 3 if lv >= 2 else 1 <= len(got) <= 2
