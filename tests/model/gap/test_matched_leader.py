"""A leader the held-out likelihood-ratio test prefers on a gap the energy test misses
(model.gap.pipeline.polish): its energy gain under ``accept_gain`` floors no longer vetoes it,
once the baseline is refined and the test, redone against it, still prefers it (seed-79
matrix case 156: a cogging torque in pendulum, leader, log-odds 18 against 8.3, gain
under 0.1 floors, said ``none``)."""

from types import SimpleNamespace

from model.gap.pipeline.key import Key
from model.gap.pipeline.polish import matched_leader
from model.gap.pipeline.rules import GapRules, matched_only
from model.gap.pipeline.stages import Choice, GapEnergy, Residuals, Score, Scored, Selection

CH = ("theta_rel", "omega_rel")
COGGING, SPRING = Key("cogging_torque", "pendulum"), Key("spring_stiffness", "pendulum")


def _scored(floors: float, gain: float = 0.05):
    """A candidate whose validation residual is ``floors`` floor energies per channel."""
    score = Score({c: (floors * 100.0, 100.0, 1e6) for c in CH}, 0.6, gain)
    return Scored(params=None, refit=None, free_run=score, short=score, fit={}, sims={},
                  channel_closure={})


def _gap(significant=False, baseline_floors=1.15):
    """The refined baseline's gap: its validation residual ``baseline_floors`` floors."""
    energy = GapEnergy({c: (baseline_floors * 100.0, 100.0, 1e6) for c in CH}, {})
    return Residuals(sims={}, floors={}, where={}, fit_before={}, fit_ceiling={},
                     free_run=energy, short=energy, energy=baseline_floors * len(CH),
                     floor=float(len(CH)), short_sims=None, gap_channels=[],
                     significant=significant)


def _choice(matched_significant=True, chosen=(), leader_floors=1.02):
    ranked = [(COGGING, _scored(leader_floors)), (SPRING, _scored(1.10))]
    sel = Selection(list(chosen), ranked[0][1] if chosen else None)
    matched = {"log_odds": 18.2, "short_log_odds": 3.4, "threshold": 8.3,
               "significant": matched_significant,
               "by": "free_run" if matched_significant else None,
               "passing": ["free_run"] if matched_significant else []}
    return Choice(dict(ranked), "free_run", ranked, sel, matched)


def test_the_held_out_test_takes_the_leader_the_energy_gain_left_out():
    trail: list = []
    out = matched_leader(GapRules(), _gap(), _choice(), trail)
    assert out.selection.chosen == [COGGING]
    assert out.selection.best is out.ranked[0][1]
    assert trail[-1]["candidate"] == "cogging_torque@pendulum"
    assert "held-out likelihood-ratio test" in trail[-1]["step"]
    assert trail[-1]["log_odds"] == 18.2 and trail[-1]["threshold"] == 8.3


def test_no_leader_without_the_test_or_with_a_residual_outside_the_margin():
    rules = GapRules()
    for choice in (_choice(matched_significant=False),
                   # the leader still leaves more than gap_ratio floors: not within the noise
                   _choice(leader_floors=rules.gap_ratio + 0.1)):
        trail: list = []
        out = matched_leader(rules, _gap(), choice, trail)
        assert out.selection.chosen == [] and trail == []


def test_a_significant_gap_or_a_chosen_effect_is_left_to_the_other_rules():
    chosen = _choice(chosen=[SPRING])
    assert matched_leader(GapRules(), _gap(), chosen, []) is chosen
    plain = _choice()
    # on a significant gap acceptance is the closure's (accept_closure), not this test's
    assert matched_leader(GapRules(), _gap(significant=True), plain, []) is plain


def test_the_baseline_is_refined_before_the_held_out_test_is_trusted():
    """The leader is taken only after the baseline's refinement (it may have been preferred
    for being better converged), and only an identified baseline can be refined."""
    rules = GapRules()
    identified = SimpleNamespace(free=("J_2", "b_rel"), info={"method": "segmented"})
    assert matched_only(rules, identified, _gap(), _choice())
    assert not matched_only(rules, identified, _gap(), _choice(matched_significant=False))
    assert not matched_only(rules, identified, _gap(significant=True), _choice())
    given = SimpleNamespace(free=(), info={"method": None})
    assert not matched_only(rules, given, _gap(), _choice())
    no_polish = GapRules(polish_iterations=0)
    assert not matched_only(no_polish, identified, _gap(), _choice())


def test_the_leader_must_pass_on_the_deciding_score_and_beat_the_refined_baseline():
    """Refused: the test passes only on the short simulations while the free run decides,
    or the leader's free-run residual is not below the refined baseline's."""
    rules = GapRules()
    short_only = _choice()
    short_only = Choice(short_only.evaluated, "free_run", short_only.ranked,
                        short_only.selection, {**short_only.matched, "passing": ["short"]})
    assert matched_leader(rules, _gap(), short_only, []).selection.chosen == []
    # the refined baseline at 1.01 floors per channel: a leader at 1.02 does not beat it
    assert matched_leader(rules, _gap(baseline_floors=1.01), _choice(),
                           []).selection.chosen == []
    assert matched_leader(rules, _gap(baseline_floors=1.10), _choice(),
                           []).selection.chosen == [COGGING]
