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

Each candidate also carries how far the baseline could mimic it, from the same data:
``aliased_share`` = 1 - |s_perp|^2/|s|^2, the share of the raw signature s its parameters'
sensitivities absorb (near 1: the effect is nearly one of the baseline's parameters), and
``aliased_with``, the free parameter whose sensitivity is most nearly parallel to s.
:data:`ALIAS_NOTES` states, per sensor-side effect, what the equations say about it.
Signed parameters (k_3, g, theta_0, b_0) keep their sign in the screen estimate.

The leading candidates are then re-identified (:mod:`model.gap.pipeline.refit`): the effect's
parameters together with the baseline parameters of the joint it acts on (``JOINT_PARAMS``),
the rest of the baseline held.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...core.effects import CATALOGUE, Effect, locations_in
from ...core.params import ParamSet
from ...identification.residuals import ResidualProblem
from .key import Key

__all__ = ["Candidate", "SCREEN", "candidate_list", "screen", "JOINT_PARAMS", "EXTRA_PARAMS",
           "refit_params", "ALIAS_NOTES"]

#: per effect: the amplitude parameter, its signature step, and grids for shape parameters
SCREEN: dict[str, tuple[str, float, dict[str, tuple[float, ...]]]] = {
    "quadratic_drag": ("c_q", 0.02, {}),
    "stribeck_friction": ("d_mu", 0.02, {"v_s": (0.01, 0.03, 0.1, 0.3)}),
    "backlash": ("delta", 0.004, {}),
    "spring_stiffness": ("k_3", 0.5, {}),
    "input_delay": ("d", 0.004, {}),
    "cogging_torque": ("A", 0.01, {"n": tuple(float(n) for n in range(6, 37, 2))}),
    "input_gain": ("g", 0.02, {}),
    "angle_offset": ("theta_0", 0.002, {}),
    "input_offset": ("b_0", 0.01, {}),
    "velocity_lag": ("tau_v", 0.001, {}),
}

#: the baseline parameters re-fitted with an effect, by the joint the effect acts on: its
#: inertia, gravity lever, dissipation and rest angle (theta_s on the pendulum, L_x on the
#: swing). A baseline fitted without the effect can be off in any of them (an identified
#: swing baseline's rest angle term m_tot L_x was 2.7 % off on matrix seed 41, case 56, a
#: swing drag), so a refit that held the rest angle could not undo that part, and the
#: candidate that could (the encoder offset, which is that rest angle in swing) won by it.
JOINT_PARAMS = {
    "pendulum": ("J_2", "r_2", "b_rel", "mu_2", "theta_s", "k_backlash"),
    "tau_gen": ("J_2", "r_2", "b_rel", "mu_2", "theta_s", "k_backlash"),
    "swing": ("J_1", "J_tot", "L_y", "L_x", "b_1", "mu_1"),
    "tau_swing": ("J_1", "J_tot", "L_y", "L_x", "b_1", "mu_1"),
}

#: baseline parameters re-fitted with an effect besides its joint's, by (config, effect,
#: location): in system the two encoder offsets are exactly equivalent once these move
#: (model.gap.pipeline.structural.EQUIVALENT), so each refit frees what the equivalence needs
EXTRA_PARAMS = {
    ("system", "angle_offset", "swing"): ("L_x", "r_y", "r_x", "theta_s"),
    ("system", "angle_offset", "pendulum"): ("L_y", "L_x", "r_y", "r_x"),
}


def refit_params(config: str, effect: str, location: str) -> tuple[str, ...]:
    """The baseline parameters re-fitted with ``effect`` at ``location`` in ``config``."""
    return JOINT_PARAMS[location] + EXTRA_PARAMS.get((config, effect, location), ())


#: how far each sensor-side effect of the catalogue can be told apart from the baseline's
#: own parameters, from the equations of model.core.dynamics (checked by simulation)
ALIAS_NOTES = {
    ("angle_offset", "pendulum"): (
        "An encoder offset on the pendulum angle acts on the spring exactly as theta_s does "
        "(theta_mag = N_2 theta_rel - theta_s sees theta_s + N_2 theta_0) and on the gravity "
        "torque m_2 g r_2 sin(theta_2) as the near-constant torque -m_2 g r_2 theta_0 "
        "cos(theta_2), so a shift of theta_s reproduces it except through the nonlinearity of "
        "the gravity torque and of the spring curve at large angles (in system also through the "
        "coupling terms m12 and h, where it rotates the pin vector (L_y - r_y, r_x)): nearly "
        "the same as theta_s."),
    ("angle_offset", "swing"): (
        "An encoder offset on the swing angle rotates the swing's centre-of-mass vector "
        "(L_y, L_x) by theta_0 in its gravity torque, exactly, so in swing it cannot be told "
        "apart when L_y and L_x are both fitted (an identified baseline fits L_x, and every "
        "refit of a swing effect frees it: the offset is then exactly a change of the rest "
        "angle term L_x -> L_x + L_y theta_0, which a refit without the offset makes too), "
        "while in system the pendulum's gravity m_2 g r_2 sin(theta_1 + theta_rel) also "
        "sees it."),
    ("input_gain", "tau_swing"): (
        "An input gain on the swing torque is in swing exactly a common scale 1 + g of J_tot, "
        "b_1, mu_1 and the gravity torque (m_tot L_y, m_tot L_x), so it is structurally "
        "unidentifiable when J_tot, L_y, L_x, b_1 and mu_1 are all fitted (m_tot only enters "
        "through those products), and in system told apart only by the unscaled generator "
        "torque, the fixed spring curve and the masses held on the ridges."),
    ("input_gain", "tau_gen"): (
        "An input gain on the generator torque is in pendulum a common scale 1 + g of J_2, "
        "b_rel, mu_2, the gravity torque (m_2 r_2, with r_2 fitted) and the spring torque, so "
        "it is told apart only by what the identification holds fixed: the spring curve "
        "(T_peak, a rig constant; k_backlash in series with the much softer spring barely "
        "changes k_eq; m_2 only enters through m_2 r_2), and in system also by the unscaled "
        "swing torque and the masses held on the ridges. What the scale leaves, the spring "
        "curve times 1 + g, is what a cubic spring term k_3 theta^3 imitates over a bounded "
        "range of spring angles: on trials within that range the gain and spring_stiffness "
        "are nearly one model (matrix seed 79, cases 54 and 124: the validation trials "
        "preferred the spring by log-odds 0.06 and 0.4, the gain the rival)."),
    ("input_offset", "tau_gen"): (
        "A zero offset of the generator-torque transducer drives the model with a constant "
        "torque -N_1 b_0 on the pendulum joint (in system with its reaction on the swing, as "
        "the spring torque has), which shifts the pendulum's static equilibrium as theta_s "
        "does: a shift of theta_s changes the spring torque by N_2 k_s dtheta_s, constant "
        "where the spring curve is linear, so the offset is nearly theta_s, told apart only "
        "by the spring curve's and the gravity torque's nonlinearity over the motion (and "
        "nearly the same as angle_offset at pendulum, which is also nearly theta_s). A gain "
        "on the same column scales the zero-mean drive, the offset is constant: the two are "
        "separable."),
    ("input_offset", "tau_swing"): (
        "A zero offset of the swing-torque transducer drives the model with a constant "
        "torque -b_0 on the swing, which shifts its static equilibrium as the rest angle term "
        "of the gravity torque m g L_x cos(theta_1) does (dL_x = -b_0 / (m g), in system "
        "with m_1 and also through r_x): the same to first order in the swing angle, told "
        "apart only by 1 - cos(theta_1) over the swing's motion, so nearly L_x."),
    ("velocity_lag", "pendulum"): (
        "A velocity lag changes only the pendulum's velocity channel, by about -tau_v times "
        "its acceleration (the filter's first-order term), and leaves the angle as it is; "
        "every baseline parameter that changes a velocity changes its angle too, so with the "
        "angle measured the lag is separable from them (and from an input delay, which "
        "delays the angle as well)."),
    ("velocity_lag", "swing"): (
        "A velocity lag changes only the swing's velocity channel, by about -tau_v times its "
        "acceleration, and leaves the angle as it is; every baseline parameter that changes "
        "a velocity changes its angle too, so with the angle measured the lag is separable "
        "from them (and from an input delay, which delays the angle as well)."),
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
    #: share of the raw signature's energy the baseline's own parameter sensitivities can
    #: absorb, 1 - |s_perp|^2 / |s|^2 (1: the effect is aliased with the baseline)
    aliased_share: float = float("nan")
    #: the baseline free parameter whose sensitivity is most nearly parallel to the raw
    #: signature (largest |cosine|), None with no free parameters
    aliased_with: str | None = None
    #: the unclipped least-squares size along the signature (``params`` holds it clipped to
    #: the search range) and its robust standard deviation sqrt(V(c)), so LM = (coef/sd)^2
    coef: float = float("nan")
    sd: float = float("nan")

    @property
    def key(self) -> Key:
        return Key(self.effect, self.location)

    def as_effect(self) -> Effect:
        return Effect(self.effect, self.location, self.params)

    def to_dict(self) -> dict:
        return {"effect": self.effect, "location": self.location,
                "params": {k: float(v) for k, v in self.params.items()},
                "screen_lm": float(self.lm), "screen_dbic": float(self.dbic),
                "screen_explained": float(self.explained), "sign_ok": bool(self.sign_ok),
                "aliased_share": float(self.aliased_share), "aliased_with": self.aliased_with}


def candidate_list(config: str, only: list[str] | None = None) -> list[Key]:
    """(effect, location) pairs of the catalogue that exist in ``config``."""
    locs = set(locations_in(config))
    out = [Key(name, loc) for name, spec in CATALOGUE.items() for loc in spec.locations
           if loc in locs]
    if only:
        unknown = [n for n in only if n not in CATALOGUE]
        if unknown:
            from ...core.errors import ParameterError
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
        combos: list[dict[str, float]] = [{}]
        for gname, values in grids.items():
            combos = [{**c, gname: v} for c in combos for v in values]
        for combo in combos:
            eff = Effect(name, loc, {amp: h, **combo})
            rows.append((name, loc, combo, baseline.replace(effects=[*baseline.effects, eff])))
    return rows


@dataclass(frozen=True)
class _Linearised:
    """The baseline's residual linearised for the screen: its data rows only."""

    r0: np.ndarray  # the baseline's residual
    J: np.ndarray  # its sensitivities to the free parameters not at a bound
    names: tuple[str, ...]  # those parameters
    Q: np.ndarray  # orthonormal basis of the column space of J
    r_perp: np.ndarray  # r0 with what the free parameters can absorb taken out
    seg: np.ndarray  # segment number of each residual entry
    n_seg: int

    @classmethod
    def of(cls, problem: ResidualProblem) -> "_Linearised":
        z0 = problem.z_init
        J = problem.jac(z0)
        r0 = problem.fun(z0)
        n_data = r0.size - (z0.size if problem.reg > 0 else 0)
        J, r0 = J[:n_data], r0[:n_data]
        seg = problem.segment_index()
        # a parameter the baseline left at a bound cannot move further to absorb a
        # signature (its residual is not orthogonal to it): it is not projected out
        lo, hi = problem.bounds
        tol = 1e-6 * np.where(np.isfinite(hi - lo), hi - lo, np.maximum(np.abs(z0), 1.0))
        free = ~((z0 <= lo + tol) | (z0 >= hi - tol))
        names = tuple(n for n, f in zip(problem.free, free) if f)
        J = J[:, free]
        Q, _ = np.linalg.qr(J / np.maximum(np.linalg.norm(J, axis=0), 1e-300))
        return cls(r0, J, names, Q, r0 - Q @ (Q.T @ r0), seg, int(seg.max()) + 1)

    def project_out(self, s: np.ndarray) -> np.ndarray:
        return s - self.Q @ (self.Q.T @ s)

    def aliasing(self, s_raw: np.ndarray, s_perp: np.ndarray) -> tuple[float, str | None]:
        """(aliased_share, aliased_with) of a raw signature: the share of its energy the
        free parameters' sensitivities absorb, and the free parameter whose
        (column-normalised) sensitivity has the largest |cosine| with it."""
        raw = float(s_raw @ s_raw)
        if not raw > 0:
            return float("nan"), None
        share = min(max(1.0 - float(s_perp @ s_perp) / raw, 0.0), 1.0)
        norms = np.linalg.norm(self.J, axis=0)
        if not self.names or not np.any(norms > 0):
            return share, None
        cos = np.abs(self.J.T @ s_raw) / np.where(norms > 0, norms, np.inf) / math.sqrt(raw)
        return share, self.names[int(np.argmax(cos))]


def screen(problem: ResidualProblem, baseline: ParamSet, pairs, *,
           every_row: bool = False) -> list[Candidate]:
    """Score every (effect, location) in ``pairs`` against the baseline residual.

    ``problem`` is a segmented residual problem whose free parameters are the baseline's
    fitted ones (their sensitivities are projected out of each signature).
    ``every_row``: return one candidate per signature (per grid value of the shape
    parameters, in the grid's order) instead of the best one per (effect, location).
    """
    lin = _Linearised.of(problem)
    rows = _signature_sets(baseline, pairs)
    sims = problem.residuals_for([p for *_, p in rows]) if rows else []
    best: dict[tuple, Candidate] = {}  # (effect, location), or with the grid values
    for (name, loc, combo, _), rs in zip(rows, sims):
        cand = _candidate(lin, name, loc, combo, rs)
        if cand is None:
            continue
        if every_row:
            best[(name, loc, *combo.items())] = cand
            continue
        old = best.get(cand.key)
        if old is None or (cand.dbic, cand.lm) > (old.dbic, old.lm):
            best[cand.key] = cand
    if every_row:
        return list(best.values())
    return sorted(best.values(), key=lambda c: (-c.dbic, -c.lm))


def _candidate(lin: _Linearised, name: str, loc: str, combo: dict,
               rs: np.ndarray) -> Candidate | None:
    """The screen's score of one signature (residual ``rs`` at the signature step), or None
    when the baseline's parameters absorb it entirely (or it is not finite)."""
    amp, h, _ = SCREEN[name]
    s_raw = (rs - lin.r0) / h
    s = lin.project_out(s_raw)
    ss = float(s @ s)
    if not ss > 0 or not np.all(np.isfinite(s)):
        return None
    g = float(s @ lin.r_perp)
    coef = -g / ss  # r(c) ~ r0 + c s is smallest at c = -g/ss
    # robust Wald statistic: the variance of coef from the per-segment scores of the
    # residual left once the signature is fitted (batch means over the segments)
    e_seg = np.bincount(lin.seg, weights=s * (lin.r_perp + coef * s), minlength=lin.n_seg)
    var = float(e_seg @ e_seg) / ss**2
    lm = coef * coef / var if var > 0 else 0.0
    lo, hi = CATALOGUE[name].search[CATALOGUE[name].params.index(amp)]
    sign_ok = coef > lo
    dbic = (lm if sign_ok else 0.0) - (1 + len(combo)) * math.log(max(lin.n_seg, 2))
    est = min(max(coef, lo), hi) if sign_ok else h  # signed parameters keep their sign
    rss0 = float(lin.r_perp @ lin.r_perp)
    share, partner = lin.aliasing(s_raw, s)
    return Candidate(name, loc, {amp: float(est), **combo}, float(lm), float(dbic),
                     float(g * g / ss / rss0) if rss0 > 0 else 0.0, bool(sign_ok),
                     share, partner, float(coef), math.sqrt(var) if var > 0 else 0.0)
