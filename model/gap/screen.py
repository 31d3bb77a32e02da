"""Which effect: a fast screen of the catalogue, then re-identification of the leaders.

The screen linearises the segmented output-error residual of the baseline (the same residual
identification minimises) around the baseline: each candidate effect at each location has a
signature, the change of the residual per unit of the effect's amplitude parameter (for
parameters that set a shape rather than a size, such as the Stribeck velocity or the cogging
order, one signature per value of a grid). The signature is made orthogonal to the
baseline's own parameter sensitivities, because a re-fitted baseline absorbs whatever part
of an effect its parameters can (linear damping takes up part of a quadratic drag). The
score is a robust Wald statistic LM = c^2 / V(c): c is the least-squares size of the effect
along its signature and V(c) its variance from the spread of the per-segment scores of the
residual that remains (batch means over the simulation segments), so coloured residuals
do not inflate it. The information criterion is
dBIC = LM - k ln(number of segments).

The leading candidates are then re-identified (:mod:`model.gap.refit`): the effect's
parameters together with the baseline parameters of the joint it acts on (``JOINT_PARAMS``),
the rest of the baseline held.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.effects import CATALOGUE, Effect, locations_in
from ..core.params import ParamSet
from ..identification.residuals import ResidualProblem

__all__ = ["Candidate", "SCREEN", "candidate_list", "screen", "JOINT_PARAMS"]

#: per effect: the amplitude parameter, its signature step, and grids for shape parameters
SCREEN = {
    "quadratic_drag": ("c_q", 0.02, {}),
    "stribeck_friction": ("d_mu", 0.02, {"v_s": (0.01, 0.03, 0.1, 0.3)}),
    "backlash": ("delta", 0.004, {}),
    "spring_stiffness": ("k_3", 0.5, {}),
    "input_delay": ("d", 0.004, {}),
    "cogging_torque": ("A", 0.01, {"n": tuple(float(n) for n in range(6, 37, 2))}),
}

#: the baseline parameters re-fitted with an effect, by the joint the effect acts on
JOINT_PARAMS = {
    "pendulum": ("J_2", "r_2", "b_rel", "mu_2", "theta_s", "k_backlash"),
    "tau_gen": ("J_2", "r_2", "b_rel", "mu_2", "theta_s", "k_backlash"),
    "swing": ("J_1", "J_tot", "L_y", "b_1", "mu_1"),
    "tau_swing": ("J_1", "J_tot", "L_y", "b_1", "mu_1"),
}


@dataclass
class Candidate:
    effect: str
    location: str
    params: dict  # screen estimate (amplitude) and the best grid values
    lm: float
    dbic: float
    explained: float  # share of the baseline's residual energy the signature removes
    sign_ok: bool

    @property
    def key(self) -> tuple[str, str]:
        return (self.effect, self.location)

    def as_effect(self) -> Effect:
        return Effect(self.effect, self.location, self.params)

    def to_dict(self) -> dict:
        return {"effect": self.effect, "location": self.location,
                "params": {k: float(v) for k, v in self.params.items()},
                "screen_lm": float(self.lm), "screen_dbic": float(self.dbic),
                "screen_explained": float(self.explained), "sign_ok": bool(self.sign_ok)}


def candidate_list(config: str, only: list[str] | None = None) -> list[tuple[str, str]]:
    """(effect, location) pairs of the catalogue that exist in ``config``."""
    locs = set(locations_in(config))
    out = [(name, loc) for name, spec in CATALOGUE.items() for loc in spec.locations
           if loc in locs]
    if only:
        unknown = [n for n in only if n not in CATALOGUE]
        if unknown:
            from ..core.errors import ParameterError
            raise ParameterError(f"unknown effect {unknown[0]!r}; the catalogue has "
                                 f"{', '.join(CATALOGUE)}", "effects")
        out = [c for c in out if c[0] in only]
    return out


def _signature_sets(baseline: ParamSet, pairs):
    """The parameter sets whose residuals give each signature: [(effect, loc, grid, pset)]."""
    rows = []
    present = {(e.name, e.location) for e in baseline.effects}
    for name, loc in pairs:
        if (name, loc) in present:
            continue
        amp, h, grids = SCREEN[name]
        combos = [{}]
        for gname, values in grids.items():
            combos = [{**c, gname: v} for c in combos for v in values]
        for combo in combos:
            eff = Effect(name, loc, {amp: h, **combo})
            rows.append((name, loc, combo, baseline.replace(effects=[*baseline.effects, eff])))
    return rows


def screen(problem: ResidualProblem, baseline: ParamSet, pairs) -> list[Candidate]:
    """Score every (effect, location) in ``pairs`` against the baseline residual.

    ``problem`` is a segmented residual problem whose free parameters are the baseline's
    fitted ones (their sensitivities are projected out of each signature).
    """
    z0 = problem.z_init
    J = problem.jac(z0)
    r0 = problem.fun(z0)
    n_data = r0.size - (z0.size if problem.reg > 0 else 0)
    J, r0 = J[:n_data], r0[:n_data]
    seg = problem.segment_index()
    n_seg = int(seg.max()) + 1
    Q, _ = np.linalg.qr(J / np.maximum(np.linalg.norm(J, axis=0), 1e-300))
    r_perp = r0 - Q @ (Q.T @ r0)
    rss0 = float(r_perp @ r_perp)
    rows = _signature_sets(baseline, pairs)
    sims = problem.residuals_for([p for *_, p in rows]) if rows else []
    best: dict[tuple[str, str], Candidate] = {}
    for (name, loc, combo, _), rs in zip(rows, sims):
        amp, h, _ = SCREEN[name]
        s = (rs - r0) / h
        s = s - Q @ (Q.T @ s)
        ss = float(s @ s)
        if not ss > 0 or not np.all(np.isfinite(s)):
            continue
        g = float(s @ r_perp)
        coef = -g / ss  # r(c) ~ r0 + c s is smallest at c = -g/ss
        # robust Wald statistic: the variance of coef from the per-segment scores of the
        # residual left once the signature is fitted (batch means over the segments)
        e_seg = np.bincount(seg, weights=s * (r_perp + coef * s), minlength=n_seg)
        var = float(e_seg @ e_seg) / ss**2
        lm = coef * coef / var if var > 0 else 0.0
        lower = CATALOGUE[name].search[CATALOGUE[name].params.index(amp)][0]
        sign_ok = coef > lower
        k = 1 + len(combo)
        dbic = (lm if sign_ok else 0.0) - k * math.log(max(n_seg, 2))
        lo, hi = CATALOGUE[name].search[CATALOGUE[name].params.index(amp)]
        est = min(max(coef, lo if lo > 0 else 0.0), hi)
        if not sign_ok:
            est = h
        cand = Candidate(name, loc, {amp: float(est), **combo}, float(lm), float(dbic),
                         float(g * g / ss / rss0) if rss0 > 0 else 0.0, bool(sign_ok))
        old = best.get(cand.key)
        if old is None or (cand.dbic, cand.lm) > (old.dbic, old.lm):
            best[cand.key] = cand
    return sorted(best.values(), key=lambda c: (-c.dbic, -c.lm))

