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


def test_effect_match_builds_effects_and_says_what_it_found():
    from model.cli.identify import _DEFAULT_EFFECTS
    from model.reports.effect_match import DEFAULT_EFFECTS, _effect, _range, paper_target
    from model.reports.reproduce import match_sentence

    assert tuple(_DEFAULT_EFFECTS) == tuple(DEFAULT_EFFECTS)
    truth = model.default_params("pendulum")
    eff, size = _effect("backlash", "pendulum", 0.02, truth)
    assert size == "delta" and eff.params == {"delta": 0.02}
    eff, size = _effect("stribeck_friction", "pendulum", 1.0, truth)
    assert size == "d_mu" and eff.params["d_mu"] == pytest.approx(truth["mu_2"])
    lo, hi = _range("backlash", "pendulum")
    assert lo < 0.006 and hi > 0.03
    assert paper_target("pendulum") == {"theta_rel": 55.22, "omega_rel": 65.15}
    found = {"effect": "backlash:pendulum", "found": True, "magnitude": 0.0377,
             "size_param": "delta", "paper_fit": paper_target("pendulum"),
             "fits_refit": {"theta_rel": 56.0, "omega_rel": 64.0}, "within": True,
             "mean_within": True}
    text = match_sentence("pendulum", found)
    assert "backlash at pendulum with delta = 0.0377" in text and "every channel" in text
    none = {"effect": "quadratic_drag:swing", "found": False, "statement": "no drag reaches",
            "paper_fit": paper_target("swing")}
    assert "no drag reaches" in match_sentence("swing", none)
    from model.reports.reproduce import effect_rows

    found["linear_refit"] = {"theta_rel": {"train_avg": 3.0, "validation": -2.0},
                             "omega_rel": {"train_avg": 1.0, "validation": 0.5}}
    rows = effect_rows("pendulum", [found, none])
    assert [r["output"] for r in rows] == ["theta_rel", "omega_rel"]
    assert rows[0]["lin_val"] == -2.0 and rows[0]["paper_lin_train"] == 7.63
    assert rows[1]["refit_nl"] == 64.0 and rows[1]["paper_nl"] == 65.15
    from model.reports.reproduce import _effect_linear_text

    # paper: theta_rel 7.63 / 6.38, omega_rel 4.60 / 4.53; within 15 points: all but one
    found["linear_refit"]["omega_rel"]["validation"] = 40.0
    text = _effect_linear_text("pendulum", [found, none])
    assert "theta_rel training (3.0 % against 7.6 %)" in text
    assert "omega_rel validation" not in text and "(of 4; the largest difference 35 points)" in text
    assert _effect_linear_text("pendulum", [none]) == ""


@pytest.mark.slow
def test_a_backlash_magnitude_brings_the_pendulum_fit_down_to_the_papers():
    """On short trials (60 s, the protocol's levels): the search finds a dead zone whose
    refit fits are within 5 points of the paper's on the mean, and says which magnitude."""
    from model.core.params import initial_params
    from model.data.bench import bench_trials
    from model.identification.fit import identify
    from model.reports.effect_match import match_effect

    tr = bench_trials("pendulum", model.default_params("pendulum"), seed=101, duration=60.0)
    base = identify("pendulum", [tr[n] for n in ("train_1", "train_2", "train_3")],
                    init=initial_params("pendulum")).params
    m = match_effect("pendulum", "backlash:pendulum", base, seed=101, duration=60.0,
                     levels=None)
    assert m["found"] and m["mean_within"] and m["size_param"] == "delta"
    assert 0.006 < m["magnitude"] < 0.2
    mean = np.mean(list(m["fits_refit"].values()))
    assert abs(mean - np.mean([55.22, 65.15])) <= 5.0
    assert set(m["linear_refit"]) == {"theta_rel", "omega_rel"}
    assert all(np.isfinite(v["validation"]) for v in m["linear_refit"].values())
    assert not match_effect("pendulum", "quadratic_drag:swing", base, seed=101,
                            duration=60.0, levels=None)["applies"]


@pytest.mark.slow
@pytest.mark.xdist_group("reproduce")
def test_reproduce_puts_the_papers_tables_beside_its_own(reproduced):
    """The tables the reproduction wrote (``ipwec reproduce --duration 60``, the workflow's
    command, run once for this and the CLI's test)."""
    import json

    tables = json.loads((reproduced / "tables.json").read_text())
    for config in ("swing", "pendulum", "system"):
        table = tables[config]
        rows = table["paper_side_by_side"]
        assert len(rows) == 4 * len({r["output"] for r in rows})
        assert all(r["ipwec_fit"] is not None for r in rows)
        driven = [r for r in table["levels"]["rows"] if r["calibrated_on"]]
        assert driven and all(0.8 < r["ratio"] < 1.25 for r in driven)
    assert "the paper beside ipwec" in (reproduced / "report.html").read_text()


def test_the_coulomb_check_emulates_the_same_validation_trial_as_the_bench():
    """The check emulates only the validation trial (and reuses the rig's own): the one it
    emulates is the bench's, sample for sample, so the check's fits are those of the trial
    the identification is scored on."""
    import numpy as np

    from model.data.bench import bench_trials
    from model.core.errors import ConfigError
    from model.reports.reproduce import coulomb_check

    rig = model.default_params("system").replace(mu_1=0.005, mu_2=0.01)
    lv = {"tau_swing": (1.3, 0.8), "tau_gen": (0.9, 1.1)}
    mine = bench_trials("system", rig, seed=7, duration=20.0, levels=lv,
                        names=("validation",))
    assert list(mine) == ["validation"]
    mine = mine["validation"]
    bench = bench_trials("system", rig, seed=7, duration=20.0, levels=lv)["validation"]
    for ch in ("theta_swing", "theta_rel", "tau_swing", "tau_gen"):
        assert np.array_equal(mine.get(ch), bench.get(ch)), ch
    own = bench_trials("pendulum", seed=3, duration=20.0)["validation"]
    assert coulomb_check("pendulum", 3, 20.0, None, own) == coulomb_check("pendulum", 3, 20.0,
                                                                            None)
    with pytest.raises(ConfigError, match="validaton"):
        bench_trials("pendulum", seed=3, duration=5.0, names=("validaton",))
