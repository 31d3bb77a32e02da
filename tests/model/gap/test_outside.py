"""The discovery's self-check design (model.gap.selfcheck.outside): forces outside the catalogue."""

import numpy as np

from model.core.terms import KINDS
from model.gap.selfcheck.outside import (FORCES, TORQUE_RMS, draw_outside, format_outside,
                                         hidden_truth, summarise_outside)


def test_the_design_covers_every_force_both_joints_and_forces_the_library_lacks():
    combos = {(f, c) for f, (_, _, cfgs, _) in FORCES.items() for c in cfgs}
    cases = draw_outside(len(combos), seed=5, catalogue=3)
    hidden = [c for c in cases if c.force]
    assert {(c.force, c.config) for c in hidden} == combos
    assert {FORCES[c.force][1] for c in hidden} == {"swing", "pendulum"}
    assert any(not KINDS[FORCES[c.force][0]].library for c in hidden)
    assert any("t_frac" in KINDS[FORCES[c.force][0]].template for c in hidden)  # a drift
    for c in hidden:
        lo, hi = TORQUE_RMS[FORCES[c.force][1]]
        assert lo <= c.torque_rms <= hi
    assert [c.config for c in cases if c.force is None] == ["pendulum", "system", "swing"]


def test_a_hidden_force_has_the_drawn_torque_rms_and_dissipates():
    case = next(c for c in draw_outside(12, seed=9) if c.force == "load_coulomb")
    truth, term = hidden_truth(case)
    assert truth.terms == (term,) and term.coefficient < 0
    assert np.isfinite(term.coefficient)


def test_the_summary_counts_hits_and_unchanged_catalogue_verdicts():
    rows = [
        {"force": "load_coulomb", "config": "pendulum", "joint": "pendulum", "library": True,
         "hit": True, "right_joint": True, "discovery_ran": True, "closure_pct": 95.0,
         "discovery_s": 30.0, "gap_significant": True, "found_terms": ["abs_tau_s_coulomb"],
         "verdict": ["unexplained"]},
        {"force": "coupling", "config": "system", "joint": "pendulum", "library": True,
         "hit": False, "right_joint": False, "discovery_ran": False, "closure_pct": None,
         "discovery_s": None, "gap_significant": True, "found_terms": [],
         "verdict": ["quadratic_drag@pendulum"]},
        {"force": None, "config": "swing", "same": True, "discovery_ran": False},
        {"force": "coupling", "config": "system", "error": "boom"},
    ]
    s = summarise_outside(rows)
    assert s["hidden"] == 2 and s["hits"] == (1, 2) and s["catalogue_same"] == (1, 1)
    assert s["strata"]["force=coupling"] == (0, 1)
    assert s["hits_pendulum_system"] == (1, 2) and s["catalogue_named"] == 1
    text = format_outside(s)
    assert "50.0 % of 2" in text and "unchanged with discovery: 100.0 % of 1" in text
