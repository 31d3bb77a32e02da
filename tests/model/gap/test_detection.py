"""Predicted detection limits (model.gap.selfcheck.predicted.predict_limits and friends): the power
calculation, the shape grid value, the table, the refusals; one real prediction (slow).
The fast tests run no diagnosis."""

import math

import numpy as np
import pytest
from scipy import stats

from model.cli.main import main
from model.core.errors import ConfigError
from model.gap.selfcheck import predicted as P
from model.gap.selfcheck.detection import detection_keys
from model.gap.selfcheck.cases import size_range

#: (threshold, df, sd) drawn at random: thresholds like the screen's (10 + k ln n_seg)
#: and far from it, one and two degrees of freedom, sizes over many decades
RNG = np.random.default_rng(2024)
CASES = [(float(RNG.uniform(1.0, 60.0)), int(RNG.integers(1, 4)), float(10 ** RNG.uniform(-6, 2)))
         for _ in range(25)] + [(14.7, 1, 1.0), (19.5, 2, 1e-4)]


@pytest.mark.parametrize("threshold, df, sd", CASES)
def test_the_limit_is_where_the_noncentral_chi_square_exceeds_with_probability_90(
        threshold, df, sd):
    m = P.limit_size(sd, threshold, df)
    assert m > 0 and math.isfinite(m)
    assert stats.ncx2.sf(threshold, df, (m / sd) ** 2) == pytest.approx(0.9, abs=1e-6)
    # the size is proportional to the sd of its estimate
    for scale in (0.01, 3.0, 250.0):
        assert P.limit_size(scale * sd, threshold, df) == pytest.approx(scale * m, rel=1e-9)
    # and grows with the threshold and with the power asked for
    assert P.limit_size(sd, threshold * 1.5, df) > m
    assert P.limit_size(sd, threshold, df, power=0.95) > m > P.limit_size(sd, threshold, df,
                                                                          power=0.5)


def test_limit_edge_cases():
    # a threshold the central chi-square already exceeds 90 % of the time needs no effect
    assert P.noncentrality_at(0.01, 1) == 0.0
    assert P.limit_size(2.0, 0.01, 1) == 0.0
    # an effect the screen cannot see (no sd) has no finite limit
    for sd in (0.0, float("nan"), float("inf")):
        assert P.limit_size(sd, 14.7) == math.inf
    for bad in ({"power": 1.0}, {"power": 0.0}, {"df": 0}):
        with pytest.raises(ConfigError):
            P.noncentrality_at(14.7, **{"df": 1, **bad})


def test_shape_grid_value_is_the_one_nearest_the_middle_of_the_realistic_range():
    # v_s: range 0.02-0.2 (log middle 0.063) on the grid 0.01, 0.03, 0.1, 0.3
    assert P._mid_shape(("stribeck_friction", "swing")) == {"v_s": 0.1}
    # n: even 6-24 (log middle 12) on the grid 6, 8, ..., 36
    assert P._mid_shape(("cogging_torque", "pendulum")) == {"n": 12.0}
    assert P._mid_shape(("backlash", "pendulum")) == {}


def _lim(param, unit, size, lower, key, *, shape=None, k=1, **extra):
    lo, hi = size_range(key)
    return {"effect": key[0], "location": key[1], "param": param, "unit": unit,
            "shape": shape or {}, "k": k, "size": size,
            "factor": None if size is None else size / lower, "range": [1.0, hi / lo],
            "aliased_share": extra.pop("aliased_share", 0.5), **extra}


def _prediction():
    return {"config": "pendulum", "power": 0.9, "screen_dbic": 10.0, "n_seg": 100,
            "note": P.PREDICTION_NOTE, "limits": {
                "backlash@pendulum": _lim("delta", "rad", 0.0012, 0.006,
                                          ("backlash", "pendulum")),
                "stribeck_friction@pendulum": _lim(
                    "d_mu", "N m", 0.003, 0.012, ("stribeck_friction", "pendulum"),
                    shape={"v_s": 0.1}, k=2),
                "input_gain@tau_gen": _lim("g", "1", 0.9, 0.02, ("input_gain", "tau_gen"),
                                           beyond_search=True, aliased=True,
                                           aliased_share=1 - 2e-7),
                "angle_offset@pendulum": _lim("theta_0", "rad", None, 0.005,
                                              ("angle_offset", "pendulum"))}}


def test_table_shows_size_factor_range_and_verification():
    ver = {"pendulum": {"verified": {"backlash@pendulum": {
        "factor": 0.2, "reps": 4, "found": 3, "share": 0.75, "errors": 1}}}}
    text = P.format_predicted([_prediction()], ver)
    lines = text.splitlines()
    assert "screen's limit" in lines[0] and "linear signature" in lines[0]
    assert "pendulum: 100 screen segments" in text
    assert "10 + 1 ln 100 = 14.6" in text and "10 + 2 ln 100 = 19.2" in text
    row = {ln.split()[0]: ln for ln in lines if "@" in ln.split()[0]}
    assert "delta = 0.0012 rad" in row["backlash@pendulum"]
    assert "x0.2 " in row["backlash@pendulum"] and "x1-5" in row["backlash@pendulum"]
    assert "3/4 found (75 %) at x0.2, 1 errors" in row["backlash@pendulum"]
    assert "d_mu = 0.003 N m, v_s=0.1" in row["stribeck_friction@pendulum"]
    assert "x0.25" in row["stribeck_friction@pendulum"]
    assert "x1-2.5" in row["stribeck_friction@pendulum"]
    assert "found" not in row["stribeck_friction@pendulum"]  # not verified
    # a dimensionless size has no unit; the notes say why a number is not to be trusted
    assert "g = 0.9 " in row["input_gain@tau_gen"] and "x45" in row["input_gain@tau_gen"]
    assert "beyond the search range" in row["input_gain@tau_gen"]
    assert "aliased: 2.0e-07 of the signature left" in row["input_gain@tau_gen"]
    assert "not seen by the screen" in row["angle_offset@pendulum"]
    # one prediction alone formats the same
    assert P.format_predicted(_prediction()).splitlines()[1] == lines[1]


def test_default_verification_takes_both_ends_within_the_search_range():
    limits = _prediction()["limits"]
    # backlash x0.2 lowest, stribeck x0.25 highest; input_gain x45 is beyond the search range
    assert P._default_verify_keys(limits) == ["backlash@pendulum", "stribeck_friction@pendulum"]
    assert P._default_verify_keys(limits, 1) == ["backlash@pendulum"]


@pytest.mark.parametrize("keys, message", [
    (["quadratic_drag@swing"], "no prediction"),
    (["angle_offset@pendulum"], "no finite limit"),
])
def test_verify_refuses_what_it_cannot_check(keys, message):
    with pytest.raises(ConfigError, match=message):
        P.verify_limits("pendulum", _prediction(), keys=keys, reps=2)
    with pytest.raises(ConfigError, match="reps"):
        P.verify_limits("pendulum", _prediction(), keys=["backlash@pendulum"], reps=0)


@pytest.mark.parametrize("argv, option", [
    (["--predict"], "--predict"),
    (["--detection", "--predict", "--save-limits"], "--save-limits"),
    (["--detection", "--predict", "--out", "rows.jsonl"], "--out"),
    (["--detection", "--predict", "--reps", "0"], "--reps"),
])
def test_cli_predict_refusals_name_the_option(argv, option, capsys):
    assert main(["gap-benchmark", *argv]) == 2
    assert option in capsys.readouterr().err


@pytest.mark.slow
def test_real_swing_prediction_gives_every_candidate_a_finite_limit():
    p = P.predict_limits("swing", seed=1)
    assert set(p["limits"]) == {f"{a}@{b}" for a, b in detection_keys("swing")}
    assert p["n_seg"] > 10 and "screen" in p["note"]
    for label, lim in p["limits"].items():
        assert lim["size"] is not None and 0 < lim["size"] < math.inf, label
        assert lim["factor"] == pytest.approx(lim["size"] / lim["lower_si"]), label
        assert stats.ncx2.sf(lim["threshold"], 1, (lim["size"] / lim["sd"]) ** 2) == \
            pytest.approx(0.9, abs=1e-6)
