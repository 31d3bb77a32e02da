"""The gap matrix on the foreign bench: its design, and one case end to end."""

import json

import pytest

from model.gap.selfcheck.foreign_matrix import (DEVELOPMENT_SEEDS, KINDS, REPORT_SEED,
                                                draw_foreign, format_foreign,
                                                run_foreign_case, summarise_foreign)


def test_the_design_covers_every_stratum_in_its_share():
    design = draw_foreign(60, DEVELOPMENT_SEEDS[0])
    assert [c.case for c in design] == list(range(60))
    assert {c.config for c in design} == {"swing", "pendulum", "system"}
    for kind, share in KINDS.items():
        n = sum(c.kind == kind for c in design)
        assert abs(n - share * 60) <= 3, (kind, n)
    assert {c.sensors for c in design} == {"spec", "bench"}
    for c in design:
        assert (len(c.effects) == 0) == (c.kind in ("none", "outside"))
        assert len(c.effects) == (2 if c.kind == "two" else min(1, len(c.effects)))
        if c.kind == "two":
            assert c.keys()[0] != c.keys()[1]
        if c.kind == "sensor":
            assert c.keys()[0].effect in ("input_offset", "velocity_lag", "input_gain",
                                          "angle_offset")
        for e, m in zip(c.effects, c.magnitudes):
            assert 1.0 <= m <= 60.0, (e, m)  # inside the realistic range
    assert any(c.effects[0].get("form") for c in design if c.kind == "offgrid")
    # the same seed, the same design; the report seed is not a development seed
    assert draw_foreign(60, DEVELOPMENT_SEEDS[0]) == design
    assert REPORT_SEED not in DEVELOPMENT_SEEDS


def test_the_summary_counts_what_it_says():
    rows = [
        {"kind": "none", "sensors": "bench", "config": "pendulum", "correct": False,
         "above_limit": [], "truth": [], "diagnose_s": 10.0},
        {"kind": "none", "sensors": "spec", "config": "pendulum", "correct": True,
         "above_limit": [], "truth": [], "diagnose_s": 20.0},
        {"kind": "single", "sensors": "spec", "config": "system", "correct": True,
         "above_limit": [True], "truth": ["quadratic_drag@swing"], "diagnose_s": 50.0},
        {"kind": "sensor", "sensors": "spec", "config": "system", "correct": False,
         "above_limit": [True], "truth": ["velocity_lag@swing"], "diagnose_s": 70.0},
        {"kind": "two", "sensors": "spec", "config": "system", "correct": True,
         "above_limit": [True, True], "truth": ["a@swing", "b@swing"], "diagnose_s": 60.0},
        {"kind": "single", "config": "swing", "error": "boom", "sensors": "spec",
         "above_limit": [True], "truth": ["x@swing"]},
    ]
    rows[2]["interval_covers_truth"], rows[4]["interval_covers_truth"] = True, False
    rows[2]["above_own_limit"], rows[3]["above_own_limit"] = [True], [False]
    s = summarise_foreign(rows)
    assert s["false_alarms"] == (1, 2) and s["false_alarms_bench_sensors"] == (1, 1)
    assert s["top1_above_limit"] == (1, 2) and s["top1_new_sensor_entries"] == (0, 1)
    assert s["both_named_two_effects"] == (1, 1) and s["errors"] == (1, 6)
    assert s["median_s_system"] == 60.0 and s["median_s_swing"] is None
    assert s["interval_covers_true_closure"] == (1, 2)
    assert s["top1_above_own_limit"] == (1, 1)  # the sensor entry is under its own limit
    assert "false_alarms" in format_foreign(s)


@pytest.mark.slow
def test_one_case_goes_from_the_foreign_files_to_a_verdict():
    """A swing rig with no effect, white sensors: emulated apart from the model, written
    as files with sensor metadata, read back and diagnosed."""
    case = next(c for c in draw_foreign(12, DEVELOPMENT_SEEDS[0])
                if c.config == "swing" and c.kind == "none")
    row = run_foreign_case(case)
    assert row["error"] is None, row
    json.dumps(row)
    assert row["verdict"] == ["none"], row


@pytest.mark.slow
def test_the_truths_own_closure_is_scored_on_the_same_report_part():
    """A pendulum drag with a bench's sensors (development seed 103, case 4): named, and
    the rig's own parameters with the drag close most of the report part's gap, a figure
    the reported interval is then checked against."""
    case = draw_foreign(36, DEVELOPMENT_SEEDS[2])[4]
    assert (case.config, case.kind, case.keys()[0].label) == (
        "pendulum", "single", "quadratic_drag@pendulum")
    row = run_foreign_case(case)
    assert row["correct"], row
    assert row["true_closure_pct"] > 50.0
    lo, hi = row["closure_interval_pct"]
    assert row["interval_covers_truth"] == (lo <= row["true_closure_pct"] <= hi)
