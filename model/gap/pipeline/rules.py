"""The decision rules of the gap diagnosis: its thresholds, and the tests that apply them.

:class:`GapRules` holds the thresholds and iteration caps, in one frozen object; it is what
:func:`model.gap.diagnose` decides with, and the report shows it under ``decision``
(``dataclasses.asdict``). To try other rules, pass
``rules=dataclasses.replace(GapRules(), accept_closure=0.6)``; nothing is patched. The
functions below it are the decisions made with them: which basis decides
(:func:`deciding_basis`), whether a candidate passes (:func:`passes`,
:func:`accepted_leader`), whether the chosen model is accepted (:func:`closes`) and keeps a
second effect (:func:`second_accepted`), and when the baseline is refined
(:func:`needs_polish`, :func:`matched_only`) or discovery runs (:func:`needs_discovery`).

Shares and closures are fractions (0-1) of the validation gap, the residual energy above
the noise floor with each channel weighed by its own noise (each channel's energy in
units of its floor's, summed: :func:`model.gap.pipeline.scores.weighted`); a gain is the drop
of that sum per channel, in floors; dBIC is the screen's information criterion
(:mod:`model.gap.pipeline.screen`). Each closure is measured on two bases, free-run
simulations of the validation trials and short simulations from measured states
(:mod:`model.gap.pipeline.prediction`); the free run decides unless no candidate passes on
it, or it cannot rank its two leaders apart and the short simulations can (when neither
can, the candidate with fewer parameters is named:
:func:`model.gap.pipeline.choice.near_tie`). Iterations count Jacobian evaluations of the
least-squares solver (its ``max_nfev``).
"""

from __future__ import annotations

from dataclasses import dataclass

from ...core.errors import ConfigError
from .key import Key
from .scores import log_odds, share_of_the_rest, weighted
from .stages import FREE_RUN, SHORT, Basis, Baseline, Choice, Residuals, Score, Scored, Selection

__all__ = ["GapRules", "DISCOVER", "CLEARLY_A_GAP", "deciding_basis", "passes",
           "accepted_leader", "closes", "second_accepted", "needs_polish", "matched_only",
           "needs_discovery"]

#: when discovery beyond the catalogue runs (GapRules.discover)
DISCOVER = ("auto", "always", "never")


@dataclass(frozen=True)
class GapRules:
    """Thresholds and iteration caps of the gap diagnosis (defaults: the tuned ones)."""

    #: a screened candidate goes on to re-identification when its dBIC is above this
    screen_dbic: float = 10.0
    #: how many screened candidates are re-identified, and only those whose screen explains
    #: at least ``refit_share`` of what the leader explains
    refit_top: int = 3
    refit_share: float = 0.25
    #: a candidate whose screen signature lies at least this share in the span of the
    #: baseline's own sensitivities is profiled instead (the screen cannot judge it) and
    #: re-identified too when its profile removes ``refit_share`` of what the leader's
    #: screen explains (1: off)
    screen_aliased: float = 0.99
    #: on a significant gap no candidate passes the screen for and the refined baseline
    #: still leaves, this many (those whose profile over their whole range lowers the
    #: segmented cost most) are re-identified from the refined baseline anyway: the screen
    #: sees the segmented training residual linearised at zero effect, blind to a rest
    #: angle Coulomb friction holds off its equilibrium and to a dead zone the pendulum
    #: rests on either side of
    blind_refits: int = 2
    #: iteration caps of the baseline identification (segmented, full) and of a refit
    baseline_iterations: int = 12
    baseline_refine: int = 4
    #: the baseline's segmented stages use every k-th 10 s segment (its full-length stage
    #: then uses all the data)
    baseline_stride: int = 3
    #: and a segmented stage rerun after a held mass was moved (same model, products kept)
    baseline_moved: int = 5
    #: an identified baseline parameter on a bound of its range has that bound widened and
    #: the baseline identified again, at most this many times (0: never)
    widen_rounds: int = 2
    #: segmented iterations (at most) of each re-identification that decides whether the
    #: torque columns are held commands or samples of a continuous torque (:mod:`.hold`;
    #: 0: not tested, held)
    hold_iterations: int = 12
    refit_iterations: int = 8
    #: full-length iterations of the leader's refinement (all baseline parameters free)
    refine_iterations: int = 4
    #: a candidate the validation data prefer the leader to by less than this log-odds
    #: (ln 100) on the free run or on the short simulations is refined too, so a near tie
    #: is decided on equal footing (at most this many candidates are refined in all); two
    #: candidates the free run separates by less are a near tie the short simulations
    #: decide when they separate them the other way round by more, and parsimony (fewer
    #: parameters) when they separate them the other way round by less than this too
    contender_log_odds: float = 4.6
    refine_contenders: int = 2
    #: iterations of the full-length refinement of a baseline no effect explains (0: none):
    #: enough to converge (a no-effect system case of seed 67 capped at 8 left a gap ten
    #: times its floor that 10 more evaluations closed to within the noise)
    polish_iterations: int = 30
    #: full-length iterations of the two-effect refit (it starts from the refined leader)
    second_iterations: int = 3
    #: a further effect is looked for when the chosen ones close less than this share or
    #: leave a remainder significant against the floor, up to ``max_effects`` in all
    second_below: float = 0.9
    max_effects: int = 3
    #: the share of each validation trial (its last part) kept for the held-out report:
    #: no decision looks at it (model.gap.pipeline.split; 0: no report part)
    report_share: float = 0.4
    #: the validation gap counts as significant when a validation channel is significant
    #: in the Where analysis, its residual energy exceeds its floor's by this factor (the
    #: floor itself is an estimate, good to 10-20 %), and the training trials show a gap
    gap_ratio: float = 1.25
    #: an effect is accepted when the gap is significant and it closes at least this share
    #: of it and lowers the validation residual energy by at least this many floors per
    #: channel (on the deciding score)
    accept_closure: float = 0.5
    accept_gain: float = 0.1
    #: a gap the energy test misses also counts when the best candidate's held-out
    #: log-likelihood ratio against the baseline exceeds this + ln(candidates) (ln 1000:
    #: odds of a thousand to one, per candidate); None: off (the energy test alone
    #: decides; the ratio is still reported)
    matched_log_odds: float | None = 6.9
    #: a second effect is accepted when it closes at least this share of the gap the first
    #: leaves (a share, not an absolute closure: after a first effect that closes 85 %, no
    #: second could add an absolute 0.15)
    second_closure: float = 0.5
    #: discovery beyond the catalogue (docs/effects.md, model.gap.discovery): "auto" on a
    #: significant gap no accepted effect closes or the accepted one closes less than
    #: ``discover_below`` of, "always" on every diagnosis, "never" off
    discover: str = "auto"
    discover_below: float = 2.0 / 3.0
    #: evaluations of each term set's segmented refit, and full-length iterations of the
    #: chosen set's refinement
    discovery_iterations: int = 6
    discovery_refine: int = 3

    def __post_init__(self):
        if self.discover not in DISCOVER:
            raise ConfigError(f"discover must be one of {', '.join(DISCOVER)}, got "
                              f"{self.discover!r}")


#: a validation channel this many times ``gap_ratio`` above its floor needs no Where test
CLEARLY_A_GAP = 2.0


def passes(rules: GapRules, score: Score) -> bool:
    """Whether a candidate is accepted on that basis' score (closure and gain)."""
    return score.closure >= rules.accept_closure and score.gain >= rules.accept_gain


def deciding_basis(rules: GapRules, evaluated: dict[Key, Scored]) -> Basis:
    """``free_run`` (the paper's validation: each trial simulated from its start), unless
    no candidate passes on it and one does on short simulations from measured states
    (``short``): free-run output error can hang on small errors of the start or the
    effect's shape, where the short simulations still measure the model. A near tie of
    the free run is decided on the short simulations too
    (:func:`model.gap.pipeline.choice.near_tie`)."""
    if any(passes(rules, s.free_run) for s in evaluated.values()):
        return FREE_RUN
    return SHORT if any(passes(rules, s.short) for s in evaluated.values()) else FREE_RUN


def accepted_leader(rules: GapRules, ranked: list[tuple[Key, Scored]],
                    by: Basis = FREE_RUN) -> bool:
    """Whether the best candidate lowers the validation energy enough to be pursued."""
    return bool(ranked) and ranked[0][1].on(by).gain >= rules.accept_gain


def closes(rules: GapRules, gap: Residuals, best: Scored, by: Basis, matched: dict) -> bool:
    """Whether the chosen model is accepted: on a significant gap, when it closes
    ``accept_closure`` of it; on a gap only a matched test finds (too small for the
    free-run closure to mean much), when, found on the free runs, it brings their residual
    within the gap test's margin (or, the baseline's being above that margin, closes
    ``accept_closure`` of their gap) or, found on the short simulations, closes
    ``accept_closure`` of their gap (a baseline already within the margin does not make a
    model that only the short simulations prefer pass the first). A model chosen on the
    short simulations is refused when the free run prefers the baseline to it by more than
    ``contender_log_odds`` (the short simulations judge a model from measured states; one
    whose free run the data reject, by the likelihood ratio on each channel's effective
    dof, is not the rig)."""
    if by == SHORT and free_run_rejects(rules, gap, best):
        return False
    if gap.significant:
        return best.on(by).closure >= rules.accept_closure
    if matched["significant"]:  # each clause on the test that passed
        margin = rules.gap_ratio * gap.floor
        # the closure means something once the baseline is above the margin
        free_ok = (weighted(best.free_run.energy)[0] <= margin
                   or (gap.energy > margin and best.free_run.closure >= rules.accept_closure))
        return ((FREE_RUN in matched["passing"] and free_ok)
                or (SHORT in matched["passing"]
                    and best.short.closure >= rules.accept_closure))
    return False


def free_run_rejects(rules: GapRules, gap: Residuals, best: Scored) -> bool:
    """Whether the validation free runs prefer the baseline to ``best`` by more than
    ``rules.contender_log_odds`` (log-likelihood ratio on each channel's dof)."""
    return log_odds(gap.free_run.energy, best.free_run.energy,
                    gap.free_run.dof) > rules.contender_log_odds


def second_accepted(one: Score, both: Score, rules: GapRules) -> bool:
    """A second effect stays when it closes ``second_closure`` of the gap the first leaves
    and lowers the validation energy by ``accept_gain`` floors more than the first alone
    (``one``, ``both``: the free-run scores of the first effect's model and of the pair's;
    anything with ``closure`` and ``gain``)."""
    return (share_of_the_rest(one.closure, both.closure) >= rules.second_closure
            and both.gain - one.gain >= rules.accept_gain)


def needs_polish(rules: GapRules, base: Baseline, gap: Residuals) -> bool:
    """"unexplained" is only said of a gap a converged baseline leaves: an identified
    baseline's iterations were capped, so it is refined before the verdict."""
    return (gap.significant and bool(base.free) and base.info["method"] is not None
            and rules.polish_iterations > 0)


def matched_only(rules: GapRules, base: Baseline, gap: Residuals, chosen: Choice) -> bool:
    """Whether nothing was chosen on a gap only the held-out likelihood-ratio test finds:
    the leader lowered the validation energy by less than ``rules.accept_gain`` floors, an
    energy threshold blind to the trials' dof, while the dof-aware test prefers it. The
    baseline is then refined (as before "unexplained") and the test redone against it, so
    that a leader is not preferred only for being better converged
    (:func:`model.gap.pipeline.polish.matched_leader`)."""
    return (not gap.significant and bool(chosen.matched["significant"]) and bool(base.free)
            and base.info["method"] is not None and rules.polish_iterations > 0
            and closes(rules, gap, chosen.ranked[0][1], chosen.by, chosen.matched))


def needs_discovery(rules: GapRules, gap: Residuals, sel: Selection, by: Basis) -> bool:
    """Discovery runs always, never, or (``auto``) on a significant gap no accepted effect
    closes or one the accepted effect leaves more than ``1 - rules.discover_below`` of."""
    if rules.discover != "auto":
        return rules.discover == "always"
    if not sel.chosen:
        return gap.significant
    assert sel.best is not None  # chosen effects come with their model
    return gap.significant and sel.best.on(by).closure < rules.discover_below
