"""The decision rules of the gap diagnosis: thresholds and iteration caps, in one frozen object.

:class:`GapRules` is what :func:`model.gap.diagnose` decides with; the report shows it under
``decision`` (``dataclasses.asdict``). To try other rules, pass
``rules=dataclasses.replace(GapRules(), accept_closure=0.6)``; nothing is patched.

Shares and closures are fractions (0-1) of the validation gap, the residual energy above
the noise floor with each channel weighed by its own noise (each channel's energy in
units of its floor's, summed: :func:`model.gap.pipeline.verdict.weighted`); a gain is the drop of
that sum per channel, in floors; dBIC is the screen's information criterion
(:mod:`model.gap.pipeline.screen`). Each closure is measured twice, on free-run simulations of the
validation trials and on short simulations from measured states
(:mod:`model.gap.pipeline.prediction`); the free run decides unless no candidate passes on it, or
it cannot rank its two leaders apart and the short simulations can (when neither
can, the candidate with fewer parameters is named: :func:`model.gap.pipeline.diagnosis._near_tie`).
Iterations count Jacobian evaluations of the least-squares solver (its ``max_nfev``).
"""

from __future__ import annotations

from dataclasses import dataclass

from ...core.errors import ConfigError

__all__ = ["GapRules", "DISCOVER"]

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
    #: a second effect is looked for when the first closes less than this share
    second_below: float = 0.9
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
