"""The held-out likelihood-ratio tests of the diagnosis (model.gap.pipeline.matched): the
short-simulation test finds a gap whose free run has about one dof, and a gap only the
validation trials show counts only when the training trials show the candidate too."""

import math
import pytest

from model.gap.pipeline.key import Key
from model.gap.pipeline.matched import matched_test
from model.gap.pipeline.rules import GapRules, closes
from model.gap.pipeline.stages import GapEnergy, Residuals, Score, Scored

KEY = Key("stribeck_friction", "swing")
CH = ("theta_swing", "omega_swing")


def _energy(ratio):
    """channel -> (residual, floor, signal) with the residual ``ratio`` floors."""
    return {c: (ratio * 100.0, 100.0, 1e6) for c in CH}


def _gap(*, in_training, free_dof=0.9, short_dof=400.0):
    where = {"significant": True, "gap_in_training": in_training}
    return Residuals(sims={}, floors={}, where=where, fit_before={}, fit_ceiling={},
                     free_run=GapEnergy(_energy(4.3), {c: free_dof for c in CH}),
                     short=GapEnergy(_energy(3.0), {c: short_dof for c in CH}),
                     energy=8.6, floor=2.0, short_sims=None, gap_channels=[], significant=False)


def _scored(free: Score, short: Score, params=None) -> Scored:
    """A re-identified candidate with these scores (no refit record, no simulations)."""
    return Scored(params=params, refit=None, free_run=free, short=short, fit={}, sims={},
                  channel_closure={})


def _best(free_ratio=1.4, short_ratio=1.5, short_closure=0.75):
    return _scored(Score(_energy(free_ratio), 0.0, 0.0),
                   Score(_energy(short_ratio), short_closure, 0.0))


def test_the_short_simulation_test_finds_what_the_free_run_cannot():
    rules = GapRules()
    m = matched_test(rules, _gap(in_training=True), [(KEY, _best())], {KEY: 50.0})
    # free run: 2 channels x 0.9/2 x 2.9 floors = 2.6 nats; short: 2 x 200 x 1.5 = 600
    assert m["log_odds"] == pytest.approx(2 * 0.45 * 2.9)
    assert m["short_log_odds"] == pytest.approx(600.0)
    assert m["threshold"] == pytest.approx(rules.matched_log_odds + math.log(2.0))
    assert m["significant"] and m["by"] == "short"
    # with short simulations of few dof the same numbers are not enough
    weak = matched_test(rules, _gap(in_training=True, short_dof=2.0), [(KEY, _best())],
                        {KEY: 50.0})
    assert not weak["significant"] and weak["by"] is None


def test_a_validation_only_gap_needs_the_candidate_in_the_training_screen():
    """The training screen's LM / 2 (its log-likelihood ratio) must pass the same
    threshold as the held-out test (7.6 here)."""
    rules = GapRules()
    ranked = [(KEY, _best())]
    assert matched_test(rules, _gap(in_training=False), ranked, {KEY: 230.0})["significant"]
    assert not matched_test(rules, _gap(in_training=False), ranked, {KEY: 14.0})["significant"]
    assert matched_test(rules, _gap(in_training=False), ranked, {KEY: 16.0})["significant"]
    assert not matched_test(rules, _gap(in_training=False), ranked, {})["significant"]
    off = matched_test(GapRules(matched_log_odds=None), _gap(in_training=True), ranked,
                       {KEY: 50.0})
    assert not off["significant"] and off["short_log_odds"] == pytest.approx(600.0)


def test_a_short_found_gap_is_accepted_on_its_own_closure():
    rules, gap = GapRules(), _gap(in_training=True)
    m = matched_test(rules, gap, [(KEY, _best())], {KEY: 50.0})
    assert closes(rules, gap, _best(), "free_run", m)  # short closure 0.75 >= 0.5
    assert not closes(rules, gap, _best(short_closure=0.3), "free_run", m)
    assert not closes(rules, gap, _best(), "free_run", {**m, "significant": False})


def test_both_tests_passing_still_allows_acceptance_on_the_short_closure():
    rules = GapRules()
    gap = _gap(in_training=True, free_dof=50.0)
    m = matched_test(rules, gap, [(KEY, _best())], {KEY: 50.0})
    assert m["passing"] == ["free_run", "short"] and m["by"] == "free_run"
    assert closes(rules, gap, _best(), "free_run", m)  # free-run residual 1.4 > 1.25


def test_an_exactly_equivalent_entry_is_not_the_rival():
    from model.core.effects import Effect
    from model.core.params import default_params
    from model.gap.pipeline.verdict import effect_verdict

    def scored(ratio, key):
        p = default_params("system").replace(effects=[Effect(*key, {"theta_0": 0.01})])
        score = Score(_energy(ratio), 0.95, 0.0)
        return _scored(score, score, params=p)
    sw, pd, drag = (Key("angle_offset", "swing"), Key("angle_offset", "pendulum"),
                    Key("quadratic_drag", "swing"))
    ranked = [(sw, scored(1.0, sw)), (pd, scored(1.0, pd)), (drag, scored(3.0, sw))]
    dof = {c: 50.0 for c in CH}
    tie = effect_verdict([sw], ranked[0][1], ranked, dof=dof)
    assert tie["rival"] == "angle_offset@pendulum" and tie["confidence"] == 0.0
    v = effect_verdict([sw], ranked[0][1], ranked, dof=dof, not_rivals={pd})
    assert v["rival"] == "quadratic_drag@swing" and v["confidence"] == pytest.approx(0.95)
