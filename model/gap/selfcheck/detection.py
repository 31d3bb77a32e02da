"""Detection power of the gap diagnosis: the smallest effect it finds 9 times in 10.

For each (effect, location) of :data:`model.gap.selfcheck.cases.MAGNITUDES` that exists in
a configuration, a ladder of magnitude factors (:data:`LADDER`, x the lower end of the
effect's realistic range, size parameters only; :func:`model.gap.selfcheck.cases.draw_case`
with ``spread=False``) gets ``reps`` hidden single-effect cases each, at the paper's data
budget (the protocol's trials, default sensor: :func:`model.data.bench.bench_trials`). A
case is *found* when the verdict names that effect at that location. The detection limit
is the factor where a logistic fit of found against log factor crosses 90 %, when the fit
exists and the crossing lies on the ladder; otherwise the first ladder level found >= 90 %
of the time (None when no level is).

The limits measured are kept as package data (:mod:`model.gap.selfcheck.limits`); the
ladder costs hours, and :mod:`model.gap.selfcheck.predicted` predicts each limit from one
diagnosis' worth of work instead; :mod:`model.gap.selfcheck.limit_search` bisects the
ladder from the prediction.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ...core.configs import check_config
from ...core.effects import CATALOGUE, locations_in
from ...core.errors import ConfigError
from ...data.bench import bench_trials
from ..pipeline.diagnosis import diagnose
from ..pipeline.key import Key
from .cases import ALL_KEYS, draw_case, size_range
from .runs import run_jobs

__all__ = ["LADDER", "FOUND_LEVEL", "NOT_REACHED", "DetectionJob", "detection_keys",
           "ladder_job", "detection_jobs", "run_detection_job", "detection_limit",
           "detection_power", "format_detection"]

#: magnitude factors (x the lower end of the realistic range), log-spaced
LADDER = (0.05, 0.1, 0.2, 0.4, 0.8, 1.6)
#: the share of cases an effect must be found in
FOUND_LEVEL = 0.9
NOT_REACHED = "not reached on the ladder"  # the method of a limit above the ladder


@dataclass(frozen=True)
class DetectionJob:
    """One hidden case of the ladder: ``rep`` of ``factor`` (level ``level``) for ``key``."""

    config: str
    effect: str
    location: str
    level: int
    factor: float
    rep: int
    seed: int

    @property
    def id(self) -> str:
        return f"{self.config}:{Key(self.effect, self.location).label}:{self.level}:{self.rep}"


def detection_keys(config: str) -> list[Key]:
    """The (effect, location) pairs with a magnitude range that exist in ``config``."""
    locs = set(locations_in(check_config(config)))
    return [k for k in ALL_KEYS if k.location in locs and k.effect in CATALOGUE]


def ladder_job(config: str, key, index: int, level: int, rep: int, seed: int,
               ladder=LADDER) -> DetectionJob:
    """Case ``rep`` of ladder ``level`` for the ``index``-th key of :func:`detection_keys`,
    with its own seed (the full ladder and the bisection draw the same cases)."""
    return DetectionJob(config, key[0], key[1], level, float(ladder[level]), rep,
                        seed * 1_000_000 + index * 10_000 + level * 1000 + rep)


def detection_jobs(config: str, reps: int, seed: int = 1, ladder=LADDER) -> list[DetectionJob]:
    """Every case of the ladder for ``config``, each with its own seed."""
    if int(reps) != reps or reps < 1:
        raise ConfigError(f"reps must be a positive integer, got {reps!r}")
    jobs = []
    for i, key in enumerate(detection_keys(config)):
        for li in range(len(ladder)):
            for r in range(int(reps)):
                jobs.append(ladder_job(config, key, i, li, r, seed, ladder))
    return jobs


def run_detection_job(job: DetectionJob) -> dict:
    """Draw, emulate (protocol trials, default sensor) and diagnose one ladder case."""
    key = Key(job.effect, job.location)
    row = {"config": job.config, "effect": job.effect, "location": job.location,
           "level": job.level, "factor": job.factor, "rep": job.rep, "seed": job.seed}
    t0 = time.perf_counter()
    try:
        case = draw_case(job.config, job.seed, "single", magnitude=job.factor, spread=False,
                         effect=key, pool=ALL_KEYS)
        trials = bench_trials(job.config, case["truth"], seed=job.seed)
        v = diagnose(job.config, [trials[k] for k in ("train_1", "train_2", "train_3")],
                     [trials["validation"]], seed=job.rep).document["verdict"]
        found = [Key(e["effect"], e["location"]) for e in v["effects"]]
        row.update(truth=[e.label for e in case["effects"]],
                   verdict=[k.label for k in found] or [v["effect"]],
                   found=key in found, error=None)
    except Exception as exc:  # a long run records a failed case and goes on
        row.update(truth=None, verdict=["error"], found=False,
                   error=f"{type(exc).__name__}: {exc}")
    row["elapsed_s"] = time.perf_counter() - t0
    return row


def _logistic_fit(x, y):
    """(a, b) of P(found) = 1/(1 + exp(-(a + b x))) by Newton's method, or None when the
    maximum-likelihood fit does not exist (separated data) or does not converge."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if y.min() == y.max():
        return None
    X = np.column_stack([np.ones_like(x), x])
    beta = np.zeros(2)
    for _ in range(50):
        p = 1.0 / (1.0 + np.exp(-(X @ beta)))
        w = np.maximum(p * (1 - p), 1e-12)
        step = np.linalg.lstsq(X.T @ (w[:, None] * X), X.T @ (y - p), rcond=None)[0]
        beta = beta + step
        if np.abs(beta).max() > 1e3:
            return None  # diverging: (quasi-)separated data
        if np.abs(step).max() < 1e-9:
            return float(beta[0]), float(beta[1])
    return None


def detection_limit(factors, found, ladder=LADDER) -> dict:
    """The smallest factor found >= :data:`FOUND_LEVEL` of the time (see the module
    docstring): {"factor", "method", "found_share": per ladder level}."""
    factors, found = np.asarray(factors, float), np.asarray(found, bool)
    share = {float(f): float(found[np.isclose(factors, f)].mean())
             for f in ladder if np.isclose(factors, f).any()}
    if not share:
        return {"factor": None, "method": "no cases", "found_share": share}
    fit = _logistic_fit(np.log(factors), found)
    if fit is not None and fit[1] > 0:
        x90 = (np.log(FOUND_LEVEL / (1 - FOUND_LEVEL)) - fit[0]) / fit[1]
        if np.log(min(share)) <= x90 <= np.log(max(share)):
            return {"factor": float(np.exp(x90)), "method": "logistic fit",
                    "found_share": share}
    first = next((f for f in sorted(share) if share[f] >= FOUND_LEVEL), None)
    return {"factor": first, "method": "first ladder level >= 90 %" if first else
            NOT_REACHED, "found_share": share}


def detection_power(config: str, *, reps: int = 10, seed: int = 1, ladder=LADDER,
                    workers: int = 1, executor=None,
                    progress: Callable[[dict], None] | None = None, out=None) -> dict:
    """Run the ladder for ``config``; {"config", "reps", "rows", "limits": {label: ...}}.

    ``out``: a JSON-lines file every finished case is appended to (a rerun with the same
    options skips the cases it holds); the cases run on ``executor``, else on ``workers``
    local processes (:func:`model.gap.selfcheck.runs.run_jobs`)."""
    jobs = detection_jobs(config, reps, seed, ladder)
    design = {"design": "detection", "config": config, "reps": int(reps), "seed": seed,
              "ladder": [round(f, 6) for f in ladder]}
    rows = run_jobs(jobs, run_detection_job, key=lambda j: j.id, design=design,
                    workers=workers, executor=executor, progress=progress, out=out)
    limits = {}
    for key in detection_keys(config):
        sub = [r for r in rows if (r["effect"], r["location"]) == key]
        lim = detection_limit([r["factor"] for r in sub], [r["found"] for r in sub], ladder)
        lo = size_range(key)[0]
        lim["size_at_limit"] = None if lim["factor"] is None else lim["factor"] * lo
        lim["errors"] = sum(r["error"] is not None for r in sub)
        limits[key.label] = lim
    return {"config": config, "reps": int(reps), "seed": seed, "ladder": list(ladder),
            "rows": rows, "limits": limits}


def format_detection(result: dict) -> str:
    """The limits as a table: share found per ladder level and the 90 % factor."""
    ladder = result["ladder"]
    head = " ".join(f"{f:>6.3g}" for f in ladder)
    lines = [f"detection power, {result['config']}: {result['reps']} cases per level, "
             f"factor x the lower end of the realistic range (paper's protocol, default sensor)",
             f"  {'effect@location':30s} found share at factor {head}   90 % limit",]
    if result.get("search") == "bisection":
        lines.insert(1, "  (bisection: '-' a level not tried; a level passes when all "
                     f"{result['reps']} of its cases are found)")
    for label, lim in result["limits"].items():
        cells = " ".join(f"{100 * lim['found_share'][float(f)]:5.0f}%"
                         if float(f) in lim["found_share"] else f"{'-':>6s}" for f in ladder)
        fac = ("not reached" if lim["factor"] is None
               else f"x{lim['factor']:.3g} ({lim['method']}; size {lim['size_at_limit']:.3g})")
        err = f", {lim['errors']} errors" if lim["errors"] else ""
        lines.append(f"  {label:30s} {'':21s}{cells}   {fac}{err}")
    return "\n".join(lines)
