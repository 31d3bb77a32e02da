"""Which score decides between two candidates (model.gap.pipeline.choice): the free run unless it
cannot rank its two leaders apart and the short simulations from measured states prefer
the other, by more (the short simulations decide) or, when both are under the threshold
and one candidate has fewer parameters, by little (parsimony: the simpler one); and the
candidates refined beside the leader are those the validation
cannot rank below it on either score (seed-47 matrix case 10: a swing drag in ``system``
whose free run trailed Stribeck by 8 nats before both were refined, 1.5 after, while the
short simulations preferred the drag by 2.3)."""

from dataclasses import replace
from types import SimpleNamespace

import pytest

from model.gap.pipeline.choice import near_tie, tie_ranked
from model.gap.pipeline.key import Key
from model.gap.pipeline.leader import contenders
from model.gap.pipeline.rules import GapRules
from model.gap.pipeline.stages import GapEnergy, Residuals, Score, Scored
from model.gap.pipeline.verdict import decided_label

CH = ("theta_swing", "omega_swing")
DRAG, STRIBECK = Key("quadratic_drag", "swing"), Key("stribeck_friction", "swing")
BACKLASH = Key("backlash", "pendulum")
DELAY = Key("input_delay", "tau_swing")


def _energy(floors):
    """channel -> (residual, floor, signal) with the residual ``floors[c]`` floor energies
    (one number: the same on both channels)."""
    floors = floors if isinstance(floors, tuple) else (floors,) * len(CH)
    return {c: (f * 100.0, 100.0, 1e6) for c, f in zip(CH, floors)}


def _scored(free, short, closure=None, gain=5.0):
    """A candidate whose free-run and short residuals are ``free`` and ``short`` floors
    (its closure falls as the residual grows, unless given)."""
    def score(floors):
        energy = _energy(floors)
        c = 1.0 - 0.05 * sum(r / f for r, f, _ in energy.values()) if closure is None else closure
        return Score(energy, c, gain)

    return Scored(params=None, refit=None, free_run=score(free), short=score(short), fit={},
                  sims={}, channel_closure={})


def _gap(free_dof=(10.0, 10.0), short_dof=(10.0, 10.0)):
    """Per-channel dof; log-odds = sum over channels of dof / 2 x (floors between two)."""
    return Residuals(sims={}, floors={}, where={}, fit_before={}, fit_ceiling={},
                     free_run=GapEnergy({}, dict(zip(CH, free_dof))),
                     short=GapEnergy({}, dict(zip(CH, short_dof))), energy=0.0, floor=0.0,
                     short_sims=None, gap_channels=[], significant=True)


def test_a_free_run_near_tie_is_decided_by_the_short_simulations():
    """Two candidates with as many parameters each (a swing drag and an input delay): the
    short simulations decide the free run's near tie when they prefer the other by more."""
    rules = GapRules()
    # free run: the delay ahead by 2 x 5 x 0.15 = 1.5 nats; short: drag ahead by 2.3
    ev = {DELAY: _scored(1.00, 1.33), DRAG: _scored(1.15, 1.10),
          BACKLASH: _scored(1.20, 1.00)}
    tie = near_tie(rules, ev, _gap(), "system")
    assert tie == {"free_run": pytest.approx(1.5), "short": pytest.approx(-2.3),
                   "threshold": rules.contender_log_odds,
                   "winner": "quadratic_drag@swing", "over": "input_delay@tau_swing",
                   "rule": "short", "params": [1, 1],
                   "free_run_leader": "input_delay@tau_swing"}
    # the winner first, then the one it beat: not the short simulations' own leader
    assert [k for k, _ in tie_ranked(ev, tie)] == [DRAG, DELAY, BACKLASH]
    label = decided_label("short", tie)
    assert ("could not rank quadratic_drag@swing and input_delay@tau_swing apart "
            "(log-odds 1.5 for input_delay@tau_swing" in label)
    assert "prefer quadratic_drag@swing by 2.3" in label
    # by less than the free run: the free run's leader stays
    ev[DRAG] = _scored(1.15, 1.20)
    assert near_tie(rules, ev, _gap(), "system") is None


@pytest.mark.parametrize("free, short, winner", [
    ((1.00, 1.15), (1.33, 1.10), DRAG),  # Stribeck 1.5 ahead on the free run, drag 2.3 short
    ((1.00, 1.20), (1.10, 1.00), DRAG),  # the short simulations prefer the drag by less
    ((1.15, 1.00), (1.00, 1.30), DRAG),  # the drag leads the free run: parsimony keeps it
])
def test_a_conflict_of_the_two_scores_under_the_threshold_goes_to_fewer_parameters(
        free, short, winner):
    """A swing drag (1 parameter) and Stribeck (2) the two scores rank the other way round,
    each by less than ln 100: parsimony (seed-71 case 11 and seed-73 case 12, swing drags
    the short simulations preferred Stribeck for by 1.9 nats after the free run preferred
    the drag by 1.3 and 1.4)."""
    rules = GapRules()
    ev = {STRIBECK: _scored(free[0], short[0]), DRAG: _scored(free[1], short[1])}
    tie = near_tie(rules, ev, _gap(), "swing")
    assert tie is not None and tie["rule"] == "parsimony" and tie["params"] == [1, 2]
    assert [k for k, _ in tie_ranked(ev, tie)][0] == winner
    label = decided_label("free_run", tie)
    assert label.startswith("parsimony") and "quadratic_drag@swing has fewer parameters" in label
    lead = "stribeck_friction@swing" if free[0] < free[1] else "quadratic_drag@swing"
    assert f"free-run simulation prefers {lead} by" in label
    # the short simulations beyond the threshold decide by their own rule
    ev = {STRIBECK: _scored(1.00, 1.60), DRAG: _scored(1.15, 1.10)}
    tie = near_tie(rules, ev, _gap(), "swing")
    assert tie is not None and tie["rule"] == "short" and tie["winner"] == "quadratic_drag@swing"


@pytest.mark.parametrize("free, short, why", [
    ((1.00, 1.15), (1.00, 1.20), "both scores agree"),
    ((1.00, 1.60), (1.30, 1.00), "the free run ranks them apart (6 nats)"),
])
def test_the_free_run_decides_when_it_is_not_a_near_tie(free, short, why):
    ev = {STRIBECK: _scored(free[0], short[0]), DRAG: _scored(free[1], short[1])}
    assert near_tie(GapRules(), ev, _gap(), "system") is None, why


def test_the_pair_is_ordered_by_log_odds_not_by_closure():
    """Closure adds the channels alike; the log-odds weigh each by its dof. Stribeck leads
    on closure (2.3 floors against 2.5) but the drag has the lower residual on the channel
    with 100 dof: the free run prefers the drag by 100/2 x 0.3 - 1/2 x 0.5 = 14.75 nats,
    no near tie, whatever the short simulations say."""
    ev = {STRIBECK: _scored((1.5, 0.8), 1.0), DRAG: _scored((2.0, 0.5), 1.3)}
    assert ev[STRIBECK].free_run.closure > ev[DRAG].free_run.closure
    assert near_tie(GapRules(), ev, _gap(free_dof=(1.0, 100.0)), "swing") is None
    # with equal dof the same residuals are a near tie (Stribeck ahead by 1.0 nat) and
    # the short simulations prefer Stribeck too: still none
    assert near_tie(GapRules(), ev, _gap(), "swing") is None


def test_a_runner_up_not_accepted_is_no_tie_and_the_same_model_is_skipped():
    rules = GapRules()
    weak = {STRIBECK: _scored(1.00, 1.33), DRAG: _scored(1.15, 1.10, closure=0.3)}
    assert near_tie(rules, weak, _gap(), "system") is None
    # the two encoder offsets of system are one model: the pair is the first and the drag
    twins = {Key("angle_offset", "swing"): _scored(1.00, 1.33),
             Key("angle_offset", "pendulum"): _scored(1.01, 1.33),
             DRAG: _scored(1.15, 1.10)}
    tie = near_tie(rules, twins, _gap(), "system")
    assert tie is not None and (tie["winner"], tie["over"]) == ("quadratic_drag@swing",
                                                                "angle_offset@swing")


def test_a_runner_up_close_on_the_short_simulations_is_refined_too():
    run = SimpleNamespace(config="system", rules=replace(GapRules(), refine_contenders=3))
    # free run: the drag 8 nats behind the leader (beyond ln 100), short: 1; the dead
    # zone 10 behind on both
    ev = {STRIBECK: _scored(1.00, 1.00), DRAG: _scored(1.80, 1.10),
          BACKLASH: _scored(2.00, 2.00)}
    assert [k for k, _ in contenders(run, _gap(), ev, "free_run")] == [STRIBECK, DRAG]


def test_the_leaders_exact_twin_is_refined_however_far_behind():
    """In system the two encoder offsets are one model only within the bounds: the twin
    is refined beside the leader even when far behind (its refit may be what fell short),
    outside the contenders' count; a non-twin that far behind is not."""
    offset_rel, offset_swing = Key("angle_offset", "pendulum"), Key("angle_offset", "swing")
    run = SimpleNamespace(config="system", rules=GapRules())  # two contenders in all
    ev = {offset_rel: _scored(1.00, 1.00), DRAG: _scored(1.10, 1.05),
          offset_swing: _scored(5.00, 5.00), BACKLASH: _scored(5.00, 5.00)}
    keys = [k for k, _ in contenders(run, _gap(), ev, "free_run")]
    assert keys == [offset_rel, DRAG, offset_swing]
    # a twin that gains nothing is left out
    ev[offset_swing] = _scored(5.00, 5.00, gain=0.0)
    assert [k for k, _ in contenders(run, _gap(), ev, "free_run")] == [offset_rel, DRAG]
    # in pendulum the offset has no twin
    run = SimpleNamespace(config="pendulum", rules=GapRules())
    ev[offset_swing] = _scored(5.00, 5.00)
    assert offset_swing not in [k for k, _ in contenders(run, _gap(), ev, "free_run")]
