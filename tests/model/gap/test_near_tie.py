"""Which score decides between two candidates (model.gap.diagnosis): the free run unless it
cannot rank its two leaders apart and the short simulations from measured states rank
them the other way round by more; and the candidates refined beside the leader are those
the validation cannot rank below it on either score (seed-47 matrix case 10: a swing drag
in ``system`` whose free run trailed Stribeck by 8 nats before both were refined, 1.5
after, while the short simulations preferred the drag by 2.3)."""

from types import SimpleNamespace

import pytest

from model.gap.diagnosis import _contenders, _decided_label, _deciding_score, _near_tie
from model.gap.rules import GapRules

CH = ("theta_swing", "omega_swing")
DRAG, STRIBECK = ("quadratic_drag", "swing"), ("stribeck_friction", "swing")
DOF = 10.0  # per channel, both scores: log-odds = 2 x 10 / 2 x (floors between them) = 10 x


def _energy(floors):
    """channel -> (residual, floor, signal) with the residual ``floors`` floor energies."""
    return {c: (floors * 100.0, 100.0, 1e6) for c in CH}


def _scored(free, short, closure=None, gain=5.0):
    """A candidate whose free-run and short residuals are ``free`` and ``short`` floors
    (the closure falls as the residual grows, unless given)."""
    e = {"free_run": _energy(free), "short": _energy(short)}
    size = {"free_run": free, "short": short}
    return SimpleNamespace(energy=e["free_run"], short_energy=e["short"],
                           score=lambda by: 1.0 - 0.1 * size[by] if closure is None else closure,
                           gain_by=lambda by: gain, energy_by=lambda by: e[by])


GAP = SimpleNamespace(dof={c: DOF for c in CH}, short_dof={c: DOF for c in CH},
                      dof_by=lambda by: {c: DOF for c in CH})


def test_a_free_run_near_tie_is_decided_by_the_short_simulations():
    rules = GapRules()
    # free run: Stribeck ahead by 10 x 0.15 = 1.5 nats; short: drag ahead by 10 x 0.23
    ev = {STRIBECK: _scored(1.00, 1.33), DRAG: _scored(1.15, 1.10)}
    tie = _near_tie(rules, ev, GAP, "system")
    assert tie == {"free_run": pytest.approx(1.5), "short": pytest.approx(-2.3),
                   "threshold": rules.contender_log_odds}
    assert _deciding_score(rules, ev, GAP, "system") == "short"
    label = _decided_label("short", tie)
    assert "could not rank its two leaders apart (log-odds 1.5" in label and "by 2.3" in label


@pytest.mark.parametrize("free, short, why", [
    ((1.00, 1.15), (1.00, 1.20), "both scores agree"),
    ((1.00, 1.60), (1.30, 1.00), "the free run ranks them apart (6 nats)"),
    ((1.00, 1.20), (1.10, 1.00), "the short simulations prefer the runner-up by less"),
])
def test_the_free_run_decides_when_it_is_not_a_near_tie(free, short, why):
    rules = GapRules()
    ev = {STRIBECK: _scored(free[0], short[0]), DRAG: _scored(free[1], short[1])}
    assert _near_tie(rules, ev, GAP, "system") is None, why
    assert _deciding_score(rules, ev, GAP, "system") == "free_run", why


def test_a_runner_up_not_accepted_or_the_same_model_is_no_tie():
    rules = GapRules()
    weak = {STRIBECK: _scored(1.00, 1.33), DRAG: _scored(1.15, 1.10, closure=0.3)}
    assert _near_tie(rules, weak, GAP, "system") is None
    # the two encoder offsets of system are one model: nothing to decide
    twins = {("angle_offset", "swing"): _scored(1.00, 1.33),
             ("angle_offset", "pendulum"): _scored(1.15, 1.10)}
    assert _near_tie(rules, twins, GAP, "system") is None
    assert _deciding_score(rules, twins, GAP, "system") == "free_run"


def test_a_runner_up_close_on_the_short_simulations_is_refined_too():
    run = SimpleNamespace(config="system", rules=GapRules())
    # free run: the leader ahead by 8 nats (beyond ln 100); short: by 1
    ev = {STRIBECK: _scored(1.00, 1.00), DRAG: _scored(1.80, 1.10),
          ("backlash", "pendulum"): _scored(2.00, 2.00)}
    assert [k for k, _ in _contenders(run, GAP, ev, "free_run")] == [STRIBECK, DRAG]
    # far behind on both scores: the leader alone
    far = {STRIBECK: _scored(1.00, 1.00), DRAG: _scored(1.80, 1.80)}
    assert [k for k, _ in _contenders(run, GAP, far, "free_run")] == [STRIBECK]
