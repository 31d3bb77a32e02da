"""The profile that starts a refit (model.gap.pipeline.profile): short segments, the joint's
parameters profiled out per grid point, and a problem re-based at another start."""

import numpy as np
import pytest

import model
from model.core.configs import MEASURED
from model.core.effects import Effect
from model.data.bench import bench_trials
from model.gap.pipeline.profile import GRIDS, profile_problem, profile_start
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


def test_blind_refits_rank_by_the_profile_not_the_screen():
    """On a gap the screen is blind to, the candidates re-identified are those whose
    profile lowers the cost most, whatever their screen LM or sign; a candidate whose grid
    lowers nothing (ratio >= 1) and skipped keys stay out."""
    from model.gap.pipeline.candidates import blind_leaders
    from model.gap.pipeline.rules import GapRules
    from model.gap.pipeline.screen import Candidate

    def cand(effect, loc, lm, sign_ok):
        return Candidate(effect, loc, {}, lm, 0.0, 0.0, sign_ok)

    cands = [cand("input_delay", "tau_gen", 7.7, True), cand("cogging_torque", "pendulum", 7.5, True),
             cand("spring_stiffness", "pendulum", 2.5, True), cand("backlash", "pendulum", 1.4, False)]
    ratios = {("input_delay", "tau_gen"): 1.02, ("cogging_torque", "pendulum"): 0.7,
              ("spring_stiffness", "pendulum"): 0.9, ("backlash", "pendulum"): 0.01}
    got = [c.effect for c in blind_leaders(GapRules(blind_refits=2), cands, ratios)]
    assert got == ["backlash", "cogging_torque"]
    got = [c.effect for c in blind_leaders(GapRules(blind_refits=3), cands, ratios)]
    assert got == ["backlash", "cogging_torque", "spring_stiffness"]
    got = [c.effect for c in blind_leaders(GapRules(blind_refits=2), cands, ratios,
                                           skip={("backlash", "pendulum")})]
    assert got == ["cogging_torque", "spring_stiffness"]


def test_the_profiled_ratio_ranks_a_wide_dead_zone_first(wide_dead_zone):
    """From a baseline without the dead zone, the dead zone's grid lowers the profile's
    cost far more than a smooth effect's (drag, cubic spring), which the screen's
    linearisation at zero could have ranked ahead."""
    from model.gap.pipeline.profile import profiled_ratio

    truth, train, w = wide_dead_zone
    start = truth.replace(J_2=0.9 * truth["J_2"], b_rel=1.5 * truth["b_rel"], effects=[])

    def ratio(name, params):
        effect = Effect(name, "pendulum", params)
        problem = profile_problem("pendulum", name, start, JOINT, train, w, IdentifyOptions())
        return profiled_ratio(problem, start, effect, JOINT)

    dead = ratio("backlash", {"delta": 0.001})
    drag = ratio("quadratic_drag", {"c_q": 0.01})
    spring = ratio("spring_stiffness", {"k_3": 1.0})
    assert 0.0 < dead < 0.1 * min(drag, spring), (dead, drag, spring)


@pytest.mark.parametrize("config,location,mu", [("swing", "swing", "mu_1"),
                                                  ("pendulum", "pendulum", "mu_2"),
                                                  ("system", "swing", "mu_1"),
                                                  ("system", "pendulum", "mu_2")])
def test_the_stribeck_grid_spans_the_realistic_excess_of_each_joint(config, location, mu):
    """A Stribeck excess is gridded in units of its joint's Coulomb level: the realistic
    excess (0.6-1.5 of it), over the matrix's whole span of magnitudes, lies inside the grid on
    every joint,
    whatever that joint's level (the swing's is a third of the pendulum's), and scaling the
    level scales the grid."""
    from model.gap.selfcheck.cases import MAGNITUDES, size_range
    from model.gap.selfcheck.matrix import HIGH_FACTOR, LOW_FACTOR
    from model.gap.pipeline.profile import profile_grid
    base = model.default_params(config)
    effect = Effect("stribeck_friction", location, {"d_mu": 0.01, "v_s": 0.05})
    d_mu = sorted({p["d_mu"] for p in profile_grid(effect, base)[:-1]})
    lo, hi = size_range(("stribeck_friction", location))
    assert MAGNITUDES[("stribeck_friction", location)]["d_mu"][0] == "mu"
    assert d_mu[0] <= LOW_FACTOR * lo * base[mu] and d_mu[-1] >= HIGH_FACTOR * hi * base[mu]
    doubled = sorted({p["d_mu"]
                      for p in profile_grid(effect, base.replace(**{mu: 2 * base[mu]}))[:-1]})
    assert np.allclose(doubled, 2 * np.array(d_mu))
    # the screen's own estimate is the last point, unscaled
    assert profile_grid(effect, base)[-1] == {"d_mu": 0.01, "v_s": 0.05}
