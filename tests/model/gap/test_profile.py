"""The profile that starts a refit (model.gap.profile): short segments, the joint's
parameters profiled out per grid point, and a problem re-based at another start."""

import numpy as np
import pytest

import model
from model.core.configs import MEASURED
from model.core.effects import Effect
from model.data.bench import bench_trials
from model.gap.profile import GRIDS, profile_problem, profile_start
from model.identification.options import IdentifyOptions
from model.identification.residuals import default_weights

JOINT = ["J_2", "r_2", "b_rel", "mu_2"]


@pytest.fixture(scope="module")
def wide_dead_zone():
    """60 s pendulum trials of a 0.05 rad dead zone (beyond the realistic range)."""
    truth = model.default_params("pendulum").replace(
        effects=[Effect("backlash", "pendulum", {"delta": 0.05})])
    trials = bench_trials("pendulum", truth, seed=5150, duration=60.0)
    train = [trials[k] for k in ("train_1", "train_2")]
    return truth, train, default_weights(train, MEASURED["pendulum"])


def test_a_rebased_problem_evaluates_at_its_own_start(wide_dead_zone):
    truth, train, w = wide_dead_zone
    base = truth.replace(effects=[])
    problem = profile_problem("pendulum", "backlash", base, JOINT, train, w,
                              IdentifyOptions())
    problem.fun(problem.z_init)  # a cached evaluation the re-based copy must not reuse
    other = base.replace(J_2=1.2 * base["J_2"], b_rel=0.5 * base["b_rel"])
    moved = problem.rebased(other)
    assert np.allclose(moved.fun(moved.z_init), problem.residuals_for([other])[0])
    assert moved.params_at(moved.z_init)["J_2"] == pytest.approx(other["J_2"])
    # the original is untouched
    assert problem.params_at(problem.z_init)["J_2"] == pytest.approx(base["J_2"])


def test_the_profile_finds_a_wide_dead_zone_from_a_wrong_joint(wide_dead_zone):
    """Start with the joint's parameters off (as a baseline fitted without the dead zone
    leaves them) and the screen's estimate far too small: the grid point the profile picks
    is one of the two nearest the true width, and its joint is closer to the truth."""
    truth, train, w = wide_dead_zone
    start = truth.replace(J_2=0.85 * truth["J_2"], r_2=1.15 * truth["r_2"],
                          b_rel=1.8 * truth["b_rel"],
                          effects=[Effect("backlash", "pendulum", {"delta": 0.01})])
    problem = profile_problem("pendulum", "backlash", start, JOINT, train, w,
                              IdentifyOptions())
    found, record = profile_start(problem, start, start.effects[0], JOINT)
    grid = np.array(GRIDS["backlash"]["delta"])
    nearest = grid[np.argsort(np.abs(np.log(grid / 0.05)))[:2]]
    assert record["best"]["delta"] in nearest, record
    err = lambda p: sum(abs(p[n] / truth[n] - 1) for n in JOINT)  # noqa: E731
    assert err(found) < err(start)
    assert record["best"] in record["refitted"]


def test_an_input_delay_keeps_identification_segments(wide_dead_zone):
    """1 s segments would hold the input wrong over the first d of each: a delay's profile
    keeps the 10 s segments (and strides no more than the samples cap asks)."""
    truth, train, w = wide_dead_zone
    opts = IdentifyOptions()
    short = profile_problem("pendulum", "backlash", truth, JOINT, train, w, opts)
    delay = profile_problem("pendulum", "input_delay", truth, JOINT, train, w, opts)
    seg = lambda p: p.groups[0]["seg_n"] * p.dt  # noqa: E731
    assert seg(short) == pytest.approx(1.0) and seg(delay) == pytest.approx(opts.segment_s)
