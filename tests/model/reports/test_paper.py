"""The paper's tables, the output levels they imply, and the calibration to them."""

import math

import numpy as np
import pytest

import model
from model.data.bench import protocol_inputs
from model.data.levels import calibrate_levels
from model.reports.paper import PAPER, implied_rows, implied_sd, side_by_side
from model.reports.reproduce import remaining_text


def test_the_implied_level_is_rmse_over_one_minus_fit():
    sd = implied_sd("swing")["theta_swing"]
    # the issue's own reading: 0.41 / (1 - 0.9208) = 5.2 deg and 3.13 / (1 - 0.4081) = 5.3
    want = (0.41 / (1 - 0.9208) + 3.13 / (1 - 0.4081)) / 2
    assert math.degrees(sd["train"]) == pytest.approx(want)
    assert math.degrees(sd["validation"]) == pytest.approx(3.0, abs=0.1)
    assert math.degrees(implied_sd("pendulum")["theta_rel"]["train"]) == pytest.approx(9.5, abs=0.2)
    rows = implied_rows("system")
    assert len(rows) == 16 and all(r["implied_sd"] > 0 for r in rows)
    # the nonlinear and linear rows of a channel read about the same level
    for ch in ("theta_swing", "theta_rel"):
        pair = [r["implied_sd"] for r in rows if r["channel"] == ch and r["part"] == "train"]
        assert max(pair) / min(pair) < 1.1


def test_side_by_side_has_every_row_with_its_difference():
    doc = {"fit_average_train": {"nonlinear": {"theta_rel": {"fit_percent": 90.0, "rmse": 1.0,
                                                             "rmse_unit": "deg"}}},
           "fit": {"validation": [{"nonlinear": {"theta_rel": 80.0}}]},
           "rmse": {"validation": [{"nonlinear": {"theta_rel": 2.0}}]}}
    rows = side_by_side("pendulum", doc)
    assert len(rows) == 8  # 2 channels x 2 models x (train avg, validation)
    r = next(r for r in rows if r["output"] == "theta_rel" and r["model"] == "nonlinear"
             and r["part"] == "validation")
    assert r["paper_fit"] == PAPER[("pendulum", "theta_rel", "nonlinear")][1]
    assert r["fit_diff"] == pytest.approx(80.0 - 46.19)
    assert r["rmse_ratio"] == pytest.approx(2.0 / 5.09)
    text = remaining_text("pendulum", rows, None)
    assert "noise ceiling" in text


def test_calibrated_levels_meet_their_targets_and_keep_the_protocols_gains():
    truth = model.default_params("swing")
    targets = {"theta_swing": {"train": math.radians(3.0), "validation": math.radians(2.0)}}
    levels, sd = calibrate_levels("swing", truth, targets, seed=4, duration=60.0)
    train = np.mean([sd[n]["theta_swing"] for n in ("train_1", "train_2", "train_3")])
    assert train == pytest.approx(targets["theta_swing"]["train"], rel=0.03)
    assert sd["validation"]["theta_swing"] == pytest.approx(math.radians(2.0), rel=0.03)
    sets = dict((n, u) for n, u, _ in protocol_inputs("swing", seed=4, duration=60.0,
                                                      levels=levels))
    assert np.allclose(sets["train_3"]["tau_swing"], 1.25 * sets["train_1"]["tau_swing"])
    assert np.allclose(sets["validation"]["tau_swing"], 0.75 * sets["train_2"]["tau_swing"])
