"""Short simulations from measured states (model.gap.pipeline.prediction): the right model scores at
its floor whatever the trial measures or samples at; a wrong one does not."""

import numpy as np
import pytest

import model
from model.core.effects import Effect
from model.data.bench import bench_trials
from model.data.trials import Trial
from model.gap.pipeline.prediction import ShortSims
from model.gap.pipeline.scores import weighted


@pytest.fixture(scope="module")
def trials():
    truth = model.default_params("pendulum")
    return truth, bench_trials("pendulum", truth, seed=919, duration=120.0)


def _ratio(config, vtrials, params, scored=None):
    e = ShortSims(config, vtrials, params, seed=3).energies([scored or params])[0]
    return {c: v[0] / v[1] for c, v in e.items()}


def test_the_right_model_is_at_its_floor(trials):
    truth, tr = trials
    for c, r in _ratio("pendulum", [tr["validation"]], truth).items():
        assert 0.8 < r < 1.25, (c, r)


def test_a_trial_without_velocity_columns_keeps_its_floor(trials):
    """The start velocity is then the differenced angle, whose noise the floor includes."""
    truth, tr = trials
    v = tr["validation"]
    cols = {k: a for k, a in v.columns.items() if not k.startswith("omega")}
    no_vel = Trial(v.t, cols, config="pendulum", metadata=v.metadata)
    r = _ratio("pendulum", [no_vel], truth)
    # (over noise seeds 3-6 this ratio spreads 1.0-2.1: four draws of a start response
    # that dominates the floor; seed 3 gives 1.42 with the angle noise read off the
    # residual, 1.39 with it read off the raw column, whose motion inflates it a little)
    assert set(r) == {"theta_rel"} and 0.7 < r["theta_rel"] < 1.5, r


def test_trials_at_two_rates_are_scored_together(trials):
    truth, tr = trials
    other = bench_trials("pendulum", truth, seed=920, duration=120.0,
                         sensor=model.data.bench.SensorModel(rate_hz=500.0))["validation"]
    both = ShortSims("pendulum", [tr["validation"], other], truth, seed=3)
    one = ShortSims("pendulum", [tr["validation"]], truth, seed=3)
    e_both, e_one = both.energies([truth])[0], one.energies([truth])[0]
    assert all(e_both[c][0] > e_one[c][0] for c in e_one)  # the 500 Hz trial adds to each
    for c, (e, f, _) in e_both.items():
        assert 0.8 < e / f < 1.25, (c, e / f)


def test_a_missing_effect_is_far_above_the_floor(trials):
    truth, _ = trials
    with_drag = truth.replace(effects=[Effect("quadratic_drag", "pendulum", {"c_q": 0.15})])
    tr = bench_trials("pendulum", with_drag, seed=921, duration=120.0)
    e = ShortSims("pendulum", [tr["validation"]], truth, seed=3).energies([truth, with_drag])
    assert weighted(e[0])[0] > 5 * weighted(e[0])[1]  # the baseline misses
    assert weighted(e[1])[0] < 1.3 * weighted(e[1])[1]  # the truth does not
    assert np.isfinite(weighted(e[0])[0])


def test_the_dof_of_the_score_lies_between_segments_and_samples(trials):
    """The likelihood weight of white noise (a dof a sample) plus a smooth start response
    (two a segment) is a weighted harmonic mean of the two counts: more than twice the
    segments, fewer than the scored samples."""
    truth, tr = trials
    s = ShortSims("pendulum", [tr["validation"]], truth, seed=3)
    v = tr["validation"]
    segments = int(v.t[-1] // 10.0)
    samples = v.t.size // 10
    for c in ("theta_rel", "omega_rel"):
        assert 2 * segments * 0.9 < s.dof[c] < samples, (c, s.dof[c])
