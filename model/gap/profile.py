"""A global look at an effect's parameters before a refit refines them locally.

The screen (:mod:`model.gap.screen`) sizes an effect by linearising the residual at zero
effect. That is right for a small effect whose residual is linear in its size (a quadratic
drag, a cubic spring term) and wrong where the cost is rugged or multimodal: a backlash's
dead zone, an input delay, the order of a cogging torque, the Stribeck velocity, and any
effect large enough to change the motion qualitatively (an inverted pendulum that rests on
either side of a wide dead zone). A local refit started from the screen's size then stops
in the nearest valley.

:func:`profile_start` evaluates the refit's own segmented cost (each segment simulated
from the measured state at its start, so a qualitative change of the motion does not
derail the whole trial) on a grid over each effect parameter's range (:data:`GRIDS`, plus
the screen's estimate), all grid points in one parallel batch. At each point the baseline
parameters of the effect's joint are profiled out to first order: the residual is
projected off the span of their sensitivities at the baseline, the part a re-fitted
baseline absorbs. The grid point with the lowest profiled cost is where the local refit
starts.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..core.effects import Effect
from ..core.params import ParamSet
from ..identification.residuals import ResidualProblem

__all__ = ["GRIDS", "profile_grid", "profile_start"]


def _geom(lo, hi, n):
    return tuple(float(v) for v in np.geomspace(lo, hi, n))


def _signed(lo, hi, n):
    pos = _geom(lo, hi, n)
    return tuple(-v for v in reversed(pos)) + pos


#: per effect: the grid of every parameter (SI), over the realistic range and beyond
GRIDS = {
    "quadratic_drag": {"c_q": _geom(0.01, 5.0, 10)},
    "stribeck_friction": {"d_mu": _geom(0.01, 2.0, 7), "v_s": _geom(0.005, 0.5, 7)},
    "backlash": {"delta": _geom(0.002, 0.15, 14)},
    "spring_stiffness": {"k_3": _signed(0.3, 30.0, 6)},
    "input_delay": {"d": _geom(0.002, 0.15, 14)},
    "cogging_torque": {"A": _geom(0.01, 1.0, 6), "n": tuple(float(n) for n in range(6, 37, 2))},
    "input_gain": {"g": _signed(0.005, 0.3, 7)},
    "angle_offset": {"theta_0": _signed(0.001, 0.1, 8)},
}


def profile_grid(effect: Effect) -> list[dict]:
    """The parameter points of ``effect`` the profile evaluates: the grid, then the
    effect's own values (the screen's estimate)."""
    grid = GRIDS.get(effect.name, {})
    names = [p for p in effect.params if p in grid]
    points = [dict(zip(names, vals)) for vals in itertools.product(*(grid[p] for p in names))]
    return [{**dict(effect.params), **pt} for pt in points] + [dict(effect.params)]


def profile_start(problem: ResidualProblem, start: ParamSet, effect: Effect,
                  joint_free: list[str]) -> tuple[ParamSet, dict]:
    """The start of a refit of ``effect``: ``start`` with the effect at the grid point of
    lowest profiled segmented cost (see the module docstring). ``problem``: the refit's
    segmented problem with ``joint_free`` as its free parameters. Returns the parameter set
    and a record for the report (the point, its cost relative to the screen estimate's,
    the number of points)."""
    z0 = problem.z_init
    J = problem.jac(z0) if joint_free else np.zeros((0, 0))
    Q = np.linalg.qr(J / np.maximum(np.linalg.norm(J, axis=0), 1e-300))[0] if J.size else None
    points = profile_grid(effect)
    others = [e for e in start.effects if (e.name, e.location) != (effect.name, effect.location)]
    sets = [start.replace(effects=[*others, Effect(effect.name, effect.location, pt)])
            for pt in points]
    costs = []
    for r in problem.residuals_for(sets):
        if Q is not None:
            r = r - Q @ (Q.T @ r)
        costs.append(float(r @ r) if np.all(np.isfinite(r)) else np.inf)
    best = int(np.argmin(costs))
    record = {"points": len(points), "best": {k: float(v) for k, v in points[best].items()},
              "cost_vs_screen_estimate": float(costs[best] / costs[-1])
              if np.isfinite(costs[-1]) and costs[-1] > 0 else None}
    return sets[best], record
