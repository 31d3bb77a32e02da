"""The caveats of an identification: which estimates the data determine, and why not.

In the order they are reported: parameters held as collinear at the start, the structural
ridges (only combinations such as m_2*r_2 are seen), near-singular directions of the last
stage's Jacobian, near-perfect correlations, a skipped uncertainty, estimates not
determined to +-2 % (95 %), and estimates that ended at a bound (which one, and how to
widen it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .identifiability import COMBINATIONS, HIDDEN, Holds
from .uncertainty import Uncertainty

__all__ = ["Flags", "identifiability_flags"]

SINGULAR_RATIO = 1e-4  # a singular value below this share of the largest is near-singular
CORRELATED = 0.995  # |r| above this: the data barely separate the two
DETERMINED = 0.02  # the 95 % half-width this tool calls identified, share of the estimate
AT_BOUND = 1e-3  # an estimate this share of its bounds' width from one is at that bound


@dataclass
class Flags:
    """``warnings`` in report order and ``identifiable`` per free (and auto-held) name."""

    warnings: list[str] = field(default_factory=list)
    identifiable: dict[str, bool] = field(default_factory=dict)

    def flag(self, names, message: str | None = None) -> None:
        for n in names:
            self.identifiable[n] = False
        if message is not None:
            self.warnings.append(message)


def identifiability_flags(config: str, initial, params, free, holds: Holds, released: bool,
                          unc: Uncertainty, last_stage: dict) -> Flags:
    """Warnings and identifiable flags of an identification ending at ``params``."""
    flags = Flags(identifiable={n: True for n in free})
    hidden = set(HIDDEN[config]) & set(free)
    _held(flags, config, initial, params, free, holds, released, hidden)
    _directions(flags, free, unc, hidden)
    if not unc.computed:
        flags.warnings.append(
            f"uncertainty not computed: the last stage ({last_stage['stage']}) stopped at its "
            f"cap of {last_stage['iterations']} evaluations and was not differentiated again "
            f"(stderr, ci95 and correlations are NaN)")
    est = np.array([params[n] for n in free])
    for n, e, s in zip(free, est, unc.stderr):
        if flags.identifiable[n] and e != 0 and 1.96 * s > DETERMINED * abs(e):
            flags.flag([n], f"{n} is determined only to +-{100 * 1.96 * s / abs(e):.1f} % "
                            f"(95 %), looser than the +-2 % this tool calls identified")
    flags.warnings += at_bound_warnings(params, free)
    return flags


def at_bound_warnings(params, free) -> list[str]:
    """One warning per free parameter whose estimate ended at (within :data:`AT_BOUND` of
    the width from) its lower or upper bound, naming that bound (the configuration's own
    parameters: an effect's search range is not the user's to widen)."""
    from ..core.params import param_specs

    units = {s.name: s.unit for s in param_specs(params.config)}
    out = []
    for n in free:
        if n not in units:
            continue
        lo, hi = params.bound(n)
        if not (np.isfinite(lo) and np.isfinite(hi)):
            continue
        e, tol = params[n], AT_BOUND * (hi - lo)
        side = "lower" if e - lo <= tol else ("upper" if hi - e <= tol else None)
        if side is None:
            continue
        unit = f" {units[n]}"
        out.append(f"{n} = {e:.6g}{unit} ended at its {side} bound "
                   f"{lo if side == 'lower' else hi:g}{unit} (bounds [{lo:g}, {hi:g}]): the "
                   f"data pull it further and its uncertainty does not hold there; if a value "
                   f"beyond is physical, widen the bound (CLI --bound {n}=LO:HI, API "
                   f"\"bounds\": {{\"{n}\": [LO, HI]}}) and identify again")
    return out


def _held(flags, config, initial, params, free, holds, released, hidden) -> None:
    """The collinear pairs held at the start and the structural ridges."""
    seen = [c for c, (_, mem) in COMBINATIONS[config].items() if set(mem) & hidden]
    for a, b, rho in holds.auto:
        flags.flag([a], f"{a} held at its initial value {initial[a]:g}: the data cannot "
                        f"separate it from {b} (correlation {rho:+.4f} at the start); an "
                        f"error in {a} is absorbed by {b}")
    ridge = holds.ridge
    if ridge and not released:
        flags.flag(hidden, (
            f"{' and '.join(ridge)} held "
            f"({', '.join(f'{n} = {params[n]:g}' for n in ridge)}): {config} data only see "
            f"{', '.join(seen)}, so {', '.join(sorted(hidden))} are estimated given "
            f"{' and '.join(ridge)}; judge them through 'combinations'"))
    elif len(hidden) > 1 and any(set(mem) <= set(free) and len(mem) > 1
                                 for _, mem in COMBINATIONS[config].values()):
        flags.flag(hidden, (
            f"{', '.join(sorted(hidden))} cannot be separated by {config} data: the equations "
            f"only see {', '.join(seen)}; their individual estimates are arbitrary along "
            f"that ridge (see 'combinations')"))


def _directions(flags, free, unc, hidden) -> None:
    """Near-singular directions and near-perfect correlations (outside the ridges)."""
    sv, Vt, corr = unc.singular_values, unc.directions, unc.correlation
    for k in np.flatnonzero(sv <= SINGULAR_RATIO * sv[0]):
        v = Vt[k]
        members = [free[j] for j in np.argsort(-np.abs(v)) if abs(v[j]) > 0.2]
        if not set(members) <= hidden:
            flags.flag(members, f"near-singular direction (singular value ratio "
                                f"{sv[k] / sv[0]:.1e}) involving {', '.join(members)}")
    for i in range(len(free)):
        for j in range(i + 1, len(free)):
            a, b = free[i], free[j]
            if abs(corr[i, j]) > CORRELATED and not ({a, b} <= hidden):
                flags.warnings.append(f"{a} and {b} are almost perfectly correlated "
                                      f"(r = {corr[i, j]:+.4f}): the data barely separate "
                                      f"them")
