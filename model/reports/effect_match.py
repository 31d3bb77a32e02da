"""``ipwec reproduce --effects``: the catalogue effect magnitudes that bring the emulated
nonlinear fits down to the paper's.

The paper's nonlinear fits (92 % swing, 55-65 % pendulum, 43-79 % system) carry its own
sim-to-real gap; the emulated rig has none. For each configuration and each effect asked
for, the emulated trials (at the calibrated levels) are made again with the effect in the
rig at a magnitude m, and m is searched (bisection in log m over a wide range around the
effect's realistic one) until the baseline model's mean nonlinear training fit equals the
paper's mean. Each step scores the baseline identified on the clean trials (cheap); the
magnitude found is then checked the way the paper's number was made: the baseline is
identified again on the effect's trials (it absorbs part of the effect, which raises the
fit), and the search is corrected once by the offset that refit showed. The answer is the
magnitude and its refit fits per channel, or the statement that no magnitude in the range
brings the fits there.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.configs import MEASURED
from ..core.errors import SimulationDiverged
from ..core.effects import Effect, locations_in
from ..core.params import ParamSet, default_params
from ..data.bench import TRIAL_NAMES, bench_trials
from ..data.evaluate import score, simulate_trial
from ..gap.pipeline.key import Key
from ..gap.selfcheck.cases import COULOMB, MAGNITUDES, SHAPE_PARAMS
from ..identification.fit import identify
from .identify import fit_tables
from .paper import PAPER

__all__ = ["DEFAULT_EFFECTS", "match_effect", "paper_target"]

#: what the paper's discussion suspects: spring nonlinearity, belt backlash and friction
#: quadratic in velocity
DEFAULT_EFFECTS = ("spring_stiffness:pendulum", "backlash:pendulum",
                   "quadratic_drag:pendulum", "quadratic_drag:swing")
TOLERANCE = 5.0  # fit points
SPAN = 30.0  # the search runs from the realistic range's low end / SPAN to its top x SPAN


def paper_target(config: str) -> dict[str, float]:
    """channel -> the paper's nonlinear training-average fit %."""
    return {ch: PAPER[(config, ch, "nonlinear")][0] for ch in MEASURED[config]}


def _effect(name: str, loc: str, m: float, truth: ParamSet) -> tuple[Effect, str]:
    """The effect at size ``m`` (a Stribeck excess in units of the joint's Coulomb level),
    its shape parameters at the middle of their ranges; and the size parameter's name."""
    params, size = {}, ""
    for p, spec in MAGNITUDES[Key(name, loc)].items():
        if p in SHAPE_PARAMS:
            params[p] = 12.0 if spec == "even 6-24" else float(math.sqrt(spec[0] * spec[1]))
        elif spec[0] == "mu":
            mu = COULOMB[loc] if COULOMB[loc] in truth.values else "mu_1"
            params[p], size = float(truth[mu] * m), p
        else:
            params[p], size = float(m), p
    return Effect(name, loc, params), size


def _range(name: str, loc: str) -> tuple[float, float]:
    for p, spec in MAGNITUDES[Key(name, loc)].items():
        if p not in SHAPE_PARAMS:
            lo, hi = (spec[1], spec[2]) if spec[0] == "mu" else (spec[0], spec[1])
            return lo / SPAN, hi * SPAN
    raise KeyError((name, loc))


def _fits(config, params, trials) -> dict[str, float]:
    """channel -> the nonlinear model's fit %, averaged over the training trials."""
    per = [score(trials[n], simulate_trial(trials[n], config, params, variant="nonlinear"))
           for n in TRIAL_NAMES if n != "validation"]
    return {ch: float(np.mean([p[ch]["fit_percent"] for p in per])) for ch in MEASURED[config]}


def _trials(config, name, loc, m, seed, duration, levels):
    truth = default_params(config)
    eff, _ = _effect(name, loc, m, truth)
    return bench_trials(config, truth.replace(effects=[eff]), seed=seed, duration=duration,
                        levels=levels)


def _search(config, name, loc, base, seed, duration, levels, goal, lo, hi, steps=9):
    """log-bisection of m for mean fit == ``goal``; (m, fits) or None if out of reach."""
    def mean_fit(m):
        f = _fits(config, base, _trials(config, name, loc, m, seed, duration, levels))
        return float(np.mean(list(f.values()))), f

    f_hi, _ = mean_fit(hi)
    if f_hi > goal:
        return None
    a, b = math.log(lo), math.log(hi)
    for _ in range(steps):
        mid = 0.5 * (a + b)
        f, _ = mean_fit(math.exp(mid))
        a, b = (mid, b) if f > goal else (a, mid)
    m = math.exp(0.5 * (a + b))
    return m, mean_fit(m)[1]


def _refit(config, name, loc, m, base, seed, duration, levels):
    """The fits of the baseline identified again on the effect's trials at magnitude m
    (channel -> nonlinear fit %, averaged over the training trials), and its linear
    model's rows on the same trials (channel -> {"train_avg", "validation"}, None where it
    diverged), both from the fit tables of Tables A.2/A.3 (:func:`.identify.fit_tables`)."""
    trials = _trials(config, name, loc, m, seed, duration, levels)
    params = identify(config, [trials[n] for n in TRIAL_NAMES if n != "validation"],
                      init=base).params
    tables = fit_tables(config, params, {n: trials[n] for n in TRIAL_NAMES if n != "validation"},
                        {"validation": trials["validation"]})
    avg, val = tables["average_train"], tables["validation"][0]
    missing = [ch for ch in MEASURED[config] if ch not in avg.get("nonlinear", {})]
    if missing:
        raise SimulationDiverged(f"{config}: the refit at {name}:{loc} = {m:.4g} diverged "
                                 f"on every training trial ({', '.join(missing)})")

    def fit(table, ch):
        return float(table[ch]["fit_percent"]) if ch in table else None

    linear = {ch: {"train_avg": fit(avg.get("linear", {}), ch),
                   "validation": fit(val.get("linear", {}), ch)} for ch in MEASURED[config]}
    return {ch: fit(avg["nonlinear"], ch) for ch in MEASURED[config]}, linear


def match_effect(config: str, spec: str, base: ParamSet, *, seed: int, duration, levels,
                 progress=None, refits: int = 4) -> dict:
    """The magnitude of effect ``spec`` (NAME:LOCATION) that brings ``config``'s emulated
    nonlinear fits to the paper's (see the module docstring): the cheap search, then up to
    ``refits`` identifications, the second aimed by the first's offset, the others by the
    secant through the last two."""
    name, loc = spec.split(":")[:2]
    if loc not in locations_in(config) or (name, loc) not in MAGNITUDES:
        return {"effect": spec, "applies": False}
    target = paper_target(config)
    goal = float(np.mean(list(target.values())))
    lo, hi = _range(name, loc)
    out: dict = {"effect": spec, "applies": True, "paper_fit": target, "search": [lo, hi],
                 "realistic": [lo * SPAN, hi / SPAN]}
    found = _search(config, name, loc, base, seed, duration, levels, goal, lo, hi)
    if found is None:
        out.update(found=False, statement=(
            f"no {name} at {loc} up to {hi:.3g} brings the mean nonlinear fit down to "
            f"{goal:.1f} %"))
        return out
    m, cheap = found
    tried: list[tuple[float, float, dict, dict]] = []  # (log m, mean fit, fits, linear)
    for k in range(refits):
        fits, linear = _refit(config, name, loc, m, base, seed, duration, levels)
        mean = float(np.mean(list(fits.values())))
        tried.append((math.log(m), mean, fits, linear))
        if progress is not None:
            progress(f"{config}: {spec} at {m:.4g}: refit mean fit {mean:.1f} % (the "
                     f"paper's {goal:.1f} %)")
        if abs(mean - goal) <= TOLERANCE or k == refits - 1:
            break
        if k == 0:  # aim the cheap search by the offset the refit showed
            again = _search(config, name, loc, base, seed, duration, levels,
                            goal - (mean - float(np.mean(list(cheap.values())))), lo, hi)
            nxt = math.log(again[0]) if again else math.log(hi)
        else:
            (x0, f0, _, _), (x1, f1, _, _) = tried[-2], tried[-1]
            nxt = x1 + (goal - f1) * (x1 - x0) / (f1 - f0) if f1 != f0 else x1 + 0.3
        nxt = min(max(nxt, math.log(lo)), math.log(hi))
        if any(abs(nxt - x) < 1e-9 for x, _, _, _ in tried):  # held at an end of the range
            break
        m = math.exp(nxt)
    log_m, mean, fits, linear = min(tried, key=lambda r: abs(r[1] - goal))
    _, size = _effect(name, loc, 1.0, default_params(config))
    out.update(found=True, magnitude=math.exp(log_m), size_param=size,
               fits_baseline=cheap, fits_refit=fits, linear_refit=linear,
               refits=len(tried),
               within=bool(all(abs(fits[c] - target[c]) <= TOLERANCE for c in target)),
               mean_within=bool(abs(mean - goal) <= TOLERANCE))
    return out
