"""Choose on one part, report on another: the split and the held-out figure."""

import numpy as np
import pytest

import model
from model.core.effects import Effect
from model.data.bench import bench_trials
from model.gap.pipeline.held_out import BLOCK_S, bootstrap_closure, held_out
from model.gap.pipeline.split import MIN_PART_S, split_validation


def _trial(seconds, rate=100.0):
    t = np.arange(int(seconds * rate)) / rate
    return model.trial_from_arrays(t, {"tau_gen": np.sin(t), "theta_rel": 0.1 * np.sin(t),
                                       "omega_rel": 0.1 * np.cos(t)}, config="pendulum")


def test_each_validation_trial_is_cut_in_time_and_a_short_one_kept_whole():
    long, short = _trial(200.0), _trial(1.5 * MIN_PART_S)
    split = split_validation([long, short], 0.4)
    sel, rep = split.selection, split.report
    assert len(sel) == 2 and len(rep) == 1
    whole, start = rep[0]
    assert whole is long and start == sel[0].n  # the report part is the rest of the trial
    assert long.n - start == round(0.4 * long.n)
    assert np.array_equal(sel[0].get("theta_rel"), long.get("theta_rel")[:start])
    assert sel[1] is short  # too short to cut: kept whole for the selection
    assert split.info["parts"][1]["report_s"] == 0.0 and split.info["has_report_part"]
    assert split_validation([long], 0.0).report == []


def _blocks(e0, e1, f, n_blocks=20, seed=0):
    """(models, blocks, channels, 2): one channel, each block's residual energies drawn
    around e0 (baseline) and e1 (model), floor f."""
    rng = np.random.default_rng(seed)
    b = np.zeros((2, n_blocks, 1, 2))
    b[0, :, 0, 0] = e0 * rng.uniform(0.5, 1.5, n_blocks)
    b[1, :, 0, 0] = e1 * rng.uniform(0.5, 1.5, n_blocks)
    b[:, :, 0, 1] = f
    return b


def test_the_bootstrap_closure_is_the_noise_weighted_one_and_its_interval_holds_it():
    blocks = _blocks(e0=10.0, e1=1.0, f=1.0)
    out = bootstrap_closure(blocks, seed=1)
    tot = blocks.sum(axis=1)[:, 0]
    want = (tot[0, 0] - tot[1, 0]) / (tot[0, 0] - tot[0, 1])
    assert out["closure"][1] == pytest.approx(want)
    lo, hi = out["closure_q"][:, 1]
    assert lo < want < hi and hi - lo < 0.1
    assert out["closure"][0] == 0.0  # the baseline closes nothing of its own gap
    # a noisier model gets a wider interval
    wide = bootstrap_closure(_blocks(e0=10.0, e1=5.0, f=1.0), seed=1)["closure_q"][:, 1]
    assert wide[1] - wide[0] > hi - lo


def test_the_held_out_figure_of_a_drag_on_its_report_part():
    """The true effect closes the gap on the report part, the baseline none of it; the
    interval holds the point estimate and is narrow; the report part is scored on the free
    run of the whole trial (a model started at the cut would not match it)."""
    truth = model.default_params("pendulum").replace(
        effects=[Effect("quadratic_drag", "pendulum", {"c_q": 0.12})])
    trial = bench_trials("pendulum", truth, seed=4, duration=120.0)["validation"]
    report = split_validation([trial], 0.4).report
    fig = held_out("pendulum", report, ["theta_rel", "omega_rel"],
                   model.default_params("pendulum"), [("quadratic_drag@pendulum", truth)], 4)
    assert fig["blocks"] == round(0.4 * 120.0 / BLOCK_S)
    assert fig["baseline_residual_to_floor"] > 10
    (row,) = fig["models"]
    lo, hi = row["closure_interval_pct"]
    assert 95.0 < row["closure_pct"] < 101.0 and lo <= row["closure_pct"] <= hi
    assert row["share_pct"] == row["closure_pct"]
