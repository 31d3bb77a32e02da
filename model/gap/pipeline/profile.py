"""A global look at an effect's parameters before a refit refines them locally.

The screen (:mod:`model.gap.pipeline.screen`) sizes an effect by linearising the residual at zero
effect. That is right for a small effect whose residual is linear in its size (a quadratic
drag, a cubic spring term) and wrong where the cost is rugged or multimodal: a backlash's
dead zone, an input delay, the order of a cogging torque, the Stribeck velocity, and any
effect large enough to change the motion qualitatively (an inverted pendulum that rests on
either side of a wide dead zone). A local refit started from the screen's size then stops
in the nearest valley.

:func:`profile_start` evaluates a segmented cost (each segment simulated from the measured
state at its start, so a qualitative change of the motion does not derail the whole
trial) on a grid over each effect parameter's range (:data:`GRIDS`, plus the screen's
estimate), all grid points in one parallel batch. Its segments are shorter than
identification's (:data:`SEGMENT_S`, :func:`profile_problem`): a motion the start's
parameters get qualitatively wrong (the baseline's joint, fitted without a wide dead zone,
is far from the truth) then cannot run away within a segment, and the cost keeps a valley
at the truth that 10 s segments smooth into a rugged plateau. At each point the baseline
parameters of the effect's joint are profiled out: :data:`CHORD_STEPS` Gauss-Newton steps
with the Jacobian of the start (one Jacobian for all points), then a real
re-identification of the joint at the :data:`REFIT_LEADERS` best points, and on a
one-parameter grid a walk outwards from the best of them, each next point re-identified
from its neighbour's joint while the cost falls (:func:`_walk_valley`). The grid point
with the lowest profiled cost is where the local refit starts, with the joint where the
profile left it.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from ...core.effects import Effect
from ...core.params import ParamSet
from ...identification.residuals import ResidualProblem, solve

__all__ = ["GRIDS", "RELATIVE", "profile_grid", "profile_problem", "profile_start",
           "profiled_ratio"]


def _geom(lo, hi, n):
    return tuple(float(v) for v in np.geomspace(lo, hi, n))


def _signed(lo, hi, n):
    pos = _geom(lo, hi, n)
    return tuple(-v for v in reversed(pos)) + pos


#: per effect: the grid of every parameter (SI, or relative to :data:`RELATIVE`'s
#: parameter), over the realistic range and beyond
GRIDS = {
    "quadratic_drag": {"c_q": _geom(0.01, 5.0, 10)},
    "stribeck_friction": {"d_mu": _geom(0.1, 10.0, 7), "v_s": _geom(0.005, 0.5, 7)},
    "backlash": {"delta": _geom(0.002, 0.15, 14)},
    "spring_stiffness": {"k_3": _signed(0.3, 30.0, 6)},
    "input_delay": {"d": _geom(0.002, 0.15, 14)},
    "cogging_torque": {"A": _geom(0.01, 1.0, 6), "n": tuple(float(n) for n in range(6, 37, 2))},
    "input_gain": {"g": _signed(0.005, 0.3, 7)},
    "angle_offset": {"theta_0": _signed(0.001, 0.1, 8)},
    "input_offset": {"b_0": _signed(0.002, 1.5, 9)},
    "velocity_lag": {"tau_v": _geom(1e-4, 0.01, 8)},
}

#: grids in units of a baseline parameter of the effect's joint: a Stribeck excess in units
#: of that joint's Coulomb level (the swing's is a third of the pendulum's, and an absolute
#: grid put the swing's realistic excess, 0.6-1.5 of it, at the grid's bottom point)
RELATIVE = {("stribeck_friction", "d_mu"): {"swing": "mu_1", "pendulum": "mu_2"}}

#: the profile's segment length (s) and the samples it simulates at most per evaluation
SEGMENT_S = 1.0
MAX_SAMPLES = 150_000
#: Gauss-Newton steps of the joint's parameters at each grid point (:func:`_chord_steps`)
CHORD_STEPS = 3
#: grid points whose joint parameters are then re-identified, and the evaluations each
REFIT_LEADERS = 3
REFIT_NFEV = 6


def profile_problem(config: str, effect: str, start: ParamSet, joint_free: list[str], trials,
                    weights, options, *, cancel=None, label: str = "profile") -> ResidualProblem:
    """The profile's segmented problem (unregularised): segments of ``SEGMENT_S`` (see the
    module docstring), every k-th of them so that about ``MAX_SAMPLES`` samples are
    simulated. An input delay keeps identification's segments: each segment's input
    starts at the segment (the first sample held before it), so a delay d is wrong over
    the first d of every segment, 15 % of a 1 s one at the grid's largest d."""
    total = sum(t.n for t in trials)
    stride = max(1, math.ceil(total / MAX_SAMPLES))
    seg = options.segment_s if effect == "input_delay" else SEGMENT_S
    if seg != SEGMENT_S:
        stride = max(1, math.ceil(stride * SEGMENT_S / seg))
    return ResidualProblem(config, start, joint_free, trials, weights, segment_s=seg,
                           decimate=options.decimate, stride=stride, cancel=cancel, label=label)


def profile_grid(effect: Effect, base: ParamSet | None = None) -> list[dict]:
    """The parameter points of ``effect`` the profile evaluates: the grid (a
    :data:`RELATIVE` one scaled by ``base``'s value of its parameter), then the effect's
    own values (the screen's estimate)."""
    grid = {p: _scaled(effect, p, vals, base) for p, vals in GRIDS.get(effect.name, {}).items()}
    names = [p for p in effect.params if p in grid]
    points = [dict(zip(names, vals)) for vals in itertools.product(*(grid[p] for p in names))]
    return [{**dict(effect.params), **pt} for pt in points] + [dict(effect.params)]


def _scaled(effect: Effect, param: str, values: tuple, base: ParamSet | None) -> tuple:
    """``values`` in SI: a :data:`RELATIVE` grid times ``base``'s value of its joint's
    parameter (1 where there is none: a set without that parameter, or a zero level)."""
    unit = RELATIVE.get((effect.name, param), {}).get(effect.location)
    if unit is None:
        return values
    scale = float(base[unit]) if base is not None and unit in base.values else 0.0
    if not scale > 0.0:
        scale = 1.0
    return tuple(v * scale for v in values)


def profile_start(problem: ResidualProblem, start: ParamSet, effect: Effect,
                  joint_free: list[str]) -> tuple[ParamSet, dict]:
    """The start of a refit of ``effect``: ``start`` with the effect at the grid point of
    lowest profiled segmented cost (see the module docstring). ``problem``:
    :func:`profile_problem`'s, with ``joint_free`` as its free parameters. Returns the
    parameter set (the effect at that point, the joint's parameters where the profile left
    them; ``start`` itself when no point simulates) and a record for the report (the
    point, its profiled cost relative to the screen estimate's, the number of points, the
    points whose joint was re-identified)."""
    points = profile_grid(effect, start)
    others = [e for e in start.effects if (e.name, e.location) != (effect.name, effect.location)]
    sets = [start.replace(effects=[*others, Effect(effect.name, effect.location, pt)])
            for pt in points]
    res = problem.residuals_for(sets)
    costs = _costs(res)
    refitted: list[int] = []
    if joint_free:
        sets, costs = _chord_steps(problem, sets, costs, res)
        sets, costs, refitted = _refit_leaders(problem, sets, costs)
        if _one_axis(effect):
            sets, costs, refitted = _walk_valley(problem, sets, costs, refitted)
    record = {"points": len(points), "refitted": [
        {k: float(v) for k, v in points[i].items()} for i in refitted]}
    if not np.isfinite(costs).any():
        return start, {**record, "best": None, "cost_vs_screen_estimate": None}
    best, screen_cost = int(np.argmin(costs)), costs[-1]
    return sets[best], {**record, "best": {k: float(v) for k, v in points[best].items()},
                        "cost_vs_screen_estimate": float(costs[best] / screen_cost)
                        if np.isfinite(screen_cost) and screen_cost > 0 else None}


def profiled_ratio(problem: ResidualProblem, start: ParamSet, effect: Effect,
                   joint_free: list[str]) -> float:
    """How far the effect's grid can lower the profile's segmented cost: the lowest
    chord-profiled cost over :func:`profile_grid` relative to ``start``'s own (without the
    effect, its joint profiled the same way), inf when nothing simulates. A ranking of
    candidates that does not lean on the screen's linearisation at zero: where the screen
    is blind to a large gap (a dead zone the pendulum rests on either side of), every
    candidate is looked at over its whole range at the cost of a few batches."""
    others = [e for e in start.effects if (e.name, e.location) != (effect.name, effect.location)]
    sets = [start.replace(effects=[*others, Effect(effect.name, effect.location, pt)])
            for pt in profile_grid(effect, start)] + [start.replace(effects=others)]
    res = problem.residuals_for(sets)
    costs = _costs(res)
    if joint_free:
        sets, costs = _chord_steps(problem, sets, costs, res)
    base, best = costs[-1], float(np.min(costs[:-1]))
    return best / base if np.isfinite(best) and np.isfinite(base) and base > 0 else math.inf


def _refit_leaders(problem: ResidualProblem, sets: list, costs: np.ndarray,
                   leaders: int = REFIT_LEADERS) -> tuple[list, np.ndarray, list]:
    """The ``leaders`` grid points of lowest chord-profiled cost, each with the joint's
    parameters re-identified for real (``REFIT_NFEV`` evaluations, the effect held at the
    point): where the motion changes qualitatively the chord step's one Jacobian is far
    from the truth, and the ranking of the points can change once the joint has moved."""
    order = [int(i) for i in np.argsort(costs) if np.isfinite(costs[i])][:leaders]
    for i in order:
        local = problem.rebased(sets[i])
        sol = solve(local, REFIT_NFEV, ftol=1e-4)
        if 2.0 * sol.cost < costs[i]:
            sets[i], costs[i] = local.params_at(sol.x), 2.0 * sol.cost
        problem.simulations += local.simulations
    return sets, costs, order


def _one_axis(effect: Effect) -> bool:
    """Whether the effect's grid is one parameter's (its points then lie in order)."""
    return len(GRIDS.get(effect.name, {})) == 1


def _walk_valley(problem: ResidualProblem, sets: list, costs: np.ndarray,
                 refitted: list) -> tuple[list, np.ndarray, list]:
    """Continue the re-identified best point along a one-parameter grid (a continuation of
    the profile): the next point outwards is re-identified from this point's joint (warm,
    not from the start's), as long as each step lowers the cost. The chord step's one
    Jacobian at the start ranks the points wrongly where the joint must move far (a dead
    zone of 0.052 rad the pendulum rests on either side of: its chord-profiled cost rose
    past 0.029 rad, the refits stopped there), while a warm start follows the joint down
    the valley. ``sets``/``costs``: the grid points in order, then the screen's estimate."""
    n = len(sets) - 1  # the last entry is the screen's estimate, off the grid's order
    done = [i for i in refitted if i < n]
    if not done:
        return sets, costs, refitted
    best = min(done, key=lambda i: costs[i])
    refitted = list(refitted)
    for step in (1, -1):
        i = best
        while 0 <= i + step < n:
            j = i + step
            point = sets[j].effects[-1]
            local = problem.rebased(sets[i].replace(effects=[*sets[i].effects[:-1], point]))
            sol = solve(local, REFIT_NFEV, ftol=1e-4)
            problem.simulations += local.simulations
            if j not in refitted:
                refitted.append(j)
            if 2.0 * sol.cost < costs[j]:
                sets[j], costs[j] = local.params_at(sol.x), 2.0 * sol.cost
            if not costs[j] < costs[i]:
                break
            i = j
    return sets, costs, refitted


def _costs(residuals) -> np.ndarray:
    return np.array([float(r @ r) if np.all(np.isfinite(r)) else np.inf for r in residuals])


def _chord_steps(problem: ResidualProblem, sets: list, costs: np.ndarray, res: list,
                 steps: int = CHORD_STEPS) -> tuple[list, np.ndarray]:
    """Profile the joint's parameters out at every grid point: ``steps`` Gauss-Newton
    steps with the Jacobian at the start (a chord method: one Jacobian for all points and
    steps, so each step costs one simulation per point), each step kept only where it
    lowers that point's actual cost; a point whose step is refused stops there (the same
    step would be refused again). ``res``: the points' residuals at ``sets``."""
    J = problem.jac(problem.z_init)
    col = np.maximum(np.linalg.norm(J, axis=0), 1e-300)
    lo, hi = problem.bounds
    z = np.tile(problem.z_init, (len(sets), 1))
    live = [i for i in range(len(sets)) if np.isfinite(costs[i])]
    for _ in range(steps):
        if not live:
            break
        R = np.stack([res[i] for i in live], axis=1)
        dz = -np.linalg.lstsq(J / col, R, rcond=1e-8)[0] / col[:, None]
        trial_z = {i: np.clip(z[i] + dz[:, k], lo, hi) for k, i in enumerate(live)}
        trial = [sets[i].replace(**_values(problem, trial_z[i])) for i in live]
        new_res = problem.residuals_for(trial)
        new_costs = _costs(new_res)
        kept = []
        for k, i in enumerate(live):
            if new_costs[k] < costs[i]:
                sets[i], z[i], res[i], costs[i] = trial[k], trial_z[i], new_res[k], new_costs[k]
                kept.append(i)
        live = kept
    return sets, costs


def _values(problem: ResidualProblem, z) -> dict:
    """Parameter values at scaled ``z``, inside their bounds (the scaled bounds' round
    trip can overshoot by a rounding error)."""
    out = {}
    for n, v in zip(problem.free, z * problem.scale):
        lo, hi = problem.base.bound(n)
        out[n] = float(min(max(v, lo), hi))
    return out
