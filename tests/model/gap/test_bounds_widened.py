"""A rig outside the prior: a baseline parameter on a bound is widened and identified again."""

import pytest

import model
from model.core.effects import CATALOGUE
from model.data.bench import bench_trials
from model.gap.pipeline.baseline import at_bound, widen
from model.gap.pipeline.diagnosis import diagnose


def test_a_parameter_on_its_bound_is_found_and_its_bound_moved_out():
    p = model.default_params("pendulum")
    lo, hi = p.bounds["J_2"]
    on = p.replace(J_2=hi)
    assert at_bound(on, ["J_2", "b_rel"]) == ["J_2"]
    wider, rows = widen(on, ["J_2"])
    assert wider.bounds["J_2"] == (lo, hi + (hi - lo))
    assert rows[0]["at"] == "upper" and rows[0]["bounds_before"] == [lo, hi]
    # a lower bound of a parameter that must stay positive is halved, not crossed
    low = p.replace(m_2=p.bounds["m_2"][0])
    assert widen(low, ["m_2"])[0].bounds["m_2"][0] == pytest.approx(p.bounds["m_2"][0] / 2)
    assert at_bound(p, p.names) == []


@pytest.mark.slow
def test_an_inertia_beyond_the_prior_is_not_filled_by_an_effect():
    """A pendulum whose inertia is 10 % above the prior's upper bound: without widening
    the baseline sat on the bound and effects were named; widened, the verdict is none."""
    truth = model.default_params("pendulum").replace(J_2=0.72, bounds={"J_2": (0.3, 1.0)})
    tr = bench_trials("pendulum", truth, seed=11, duration=150.0)
    doc = diagnose("pendulum", [tr[k] for k in ("train_1", "train_2", "train_3")],
                   [tr["validation"]], seed=11,
                   effects=[e for e in CATALOGUE if e not in ("input_offset", "velocity_lag")]
                   ).document
    (row,) = doc["baseline"]["bounds_widened"]
    assert row["parameter"] == "J_2" and row["at"] == "upper"
    assert row["value_after"] == pytest.approx(0.72, rel=0.02)
    assert doc["baseline"]["at_bound"] == []
    assert doc["verdict"]["effect"] == "none", doc["verdict"]
