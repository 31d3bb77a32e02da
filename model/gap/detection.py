"""Detection power of the gap diagnosis: the smallest effect it finds 9 times in 10.

For each (effect, location) of :data:`model.gap.benchmark.MAGNITUDES` that exists in a
configuration, a ladder of magnitude factors (:data:`LADDER`, x the lower end of the
effect's realistic range, size parameters only; :func:`model.gap.benchmark.draw_case`
with ``spread=False``) gets ``reps`` hidden single-effect cases each, at the paper's data
budget (the protocol's trials, default sensor: :func:`model.data.bench.bench_trials`). A
case is *found* when the verdict names that effect at that location. The detection limit
is the factor where a logistic fit of found against log factor crosses 90 %, when the fit
exists and the crossing lies on the ladder; otherwise the first ladder level found >= 90 %
of the time (None when no level is).

:func:`detection_limits` reads the best-known limits from :data:`LIMITS_PATH` (written by
:func:`save_limits`, ``ipwec gap-benchmark --detection --save-limits``); the matrix
(:mod:`model.gap.matrix`) counts an effect as above the limit against them, or against the
lower end of the range when there is no file.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..core.configs import check_config
from ..core.effects import CATALOGUE, locations_in
from ..core.errors import ConfigError
from ..data.bench import bench_trials
from .benchmark import ALL_KEYS, draw_case, run_jobs, size_range
from .diagnosis import diagnose

__all__ = ["LADDER", "LIMITS_PATH", "FOUND_LEVEL", "DetectionJob", "detection_keys",
           "detection_jobs", "run_detection_job", "detection_power", "detection_limit",
           "format_detection", "detection_limits", "limit_factor", "save_limits"]

#: magnitude factors (x the lower end of the realistic range), log-spaced
LADDER = (0.05, 0.1, 0.2, 0.4, 0.8, 1.6)
#: the share of cases an effect must be found in
FOUND_LEVEL = 0.9
#: where the best-known limits live (the repository's benchmarks folder)
LIMITS_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "detection_limits.json"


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
        return f"{self.config}:{self.effect}@{self.location}:{self.level}:{self.rep}"


def detection_keys(config: str) -> list[tuple[str, str]]:
    """The (effect, location) pairs with a magnitude range that exist in ``config``."""
    locs = set(locations_in(check_config(config)))
    return [k for k in ALL_KEYS if k[1] in locs and k[0] in CATALOGUE]


def detection_jobs(config: str, reps: int, seed: int = 1, ladder=LADDER) -> list[DetectionJob]:
    """Every case of the ladder for ``config``, each with its own seed."""
    if int(reps) != reps or reps < 1:
        raise ConfigError(f"reps must be a positive integer, got {reps!r}")
    jobs = []
    for i, (name, loc) in enumerate(detection_keys(config)):
        for li, f in enumerate(ladder):
            for r in range(int(reps)):
                s = seed * 1_000_000 + i * 10_000 + li * 1000 + r
                jobs.append(DetectionJob(config, name, loc, li, float(f), r, s))
    return jobs


def run_detection_job(job: DetectionJob) -> dict:
    """Draw, emulate (protocol trials, default sensor) and diagnose one ladder case."""
    key = (job.effect, job.location)
    row = {"config": job.config, "effect": job.effect, "location": job.location,
           "level": job.level, "factor": job.factor, "rep": job.rep, "seed": job.seed}
    t0 = time.perf_counter()
    try:
        case = draw_case(job.config, job.seed, "single", magnitude=job.factor, spread=False,
                         effect=key, pool=ALL_KEYS)
        trials = bench_trials(job.config, case["truth"], seed=job.seed)
        v = diagnose(job.config, [trials[k] for k in ("train_1", "train_2", "train_3")],
                     [trials["validation"]], seed=job.rep).document["verdict"]
        found = [(e["effect"], e["location"]) for e in v["effects"]]
        row.update(truth=[e.label for e in case["effects"]],
                   verdict=[f"{a}@{b}" for a, b in found] or [v["effect"]],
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
            "not reached on the ladder", "found_share": share}


def detection_power(config: str, *, reps: int = 10, seed: int = 1, ladder=LADDER,
                    workers: int = 1, progress: Callable[[dict], None] | None = None,
                    out=None) -> dict:
    """Run the ladder for ``config``; {"config", "reps", "rows", "limits": {label: ...}}.

    ``out``: a JSON-lines file every finished case is appended to (a rerun with the same
    options skips the cases it holds)."""
    jobs = detection_jobs(config, reps, seed, ladder)
    design = {"design": "detection", "config": config, "reps": int(reps), "seed": seed,
              "ladder": [round(f, 6) for f in ladder]}
    rows = run_jobs(jobs, run_detection_job, key=lambda j: j.id, design=design,
                    workers=workers, progress=progress, out=out)
    limits = {}
    for name, loc in detection_keys(config):
        sub = [r for r in rows if (r["effect"], r["location"]) == (name, loc)]
        lim = detection_limit([r["factor"] for r in sub], [r["found"] for r in sub], ladder)
        lo = size_range((name, loc))[0]
        lim["size_at_limit"] = None if lim["factor"] is None else lim["factor"] * lo
        lim["errors"] = sum(r["error"] is not None for r in sub)
        limits[f"{name}@{loc}"] = lim
    return {"config": config, "reps": int(reps), "seed": seed, "ladder": list(ladder),
            "rows": rows, "limits": limits}


def format_detection(result: dict) -> str:
    """The limits as a table: share found per ladder level and the 90 % factor."""
    ladder = result["ladder"]
    head = " ".join(f"{f:>6.3g}" for f in ladder)
    lines = [f"detection power, {result['config']}: {result['reps']} cases per level, "
             f"factor x the lower end of the realistic range (paper's protocol, default sensor)",
             f"  {'effect@location':30s} found share at factor {head}   90 % limit",]
    for label, lim in result["limits"].items():
        cells = " ".join(f"{100 * lim['found_share'].get(float(f), np.nan):5.0f}%"
                         for f in ladder)
        fac = ("not reached" if lim["factor"] is None
               else f"x{lim['factor']:.3g} ({lim['method']}; size {lim['size_at_limit']:.3g})")
        err = f", {lim['errors']} errors" if lim["errors"] else ""
        lines.append(f"  {label:30s} {'':21s}{cells}   {fac}{err}")
    return "\n".join(lines)


def detection_limits(path=None) -> dict | None:
    """The best-known limits {config: {"effect@location": {"factor", ...}}} from
    :data:`LIMITS_PATH` (or ``path``), None when there is no such file."""
    p = Path(path) if path is not None else LIMITS_PATH
    if not p.exists():
        return None
    try:
        doc = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{p}: not valid JSON ({exc})") from None
    return doc.get("limits", doc)


def limit_factor(limits: dict | None, config: str, key) -> tuple[float, str]:
    """(limit factor, source) for one effect: the measured limit when ``limits`` has it,
    else 1.0, the lower end of the realistic range."""
    entry = ((limits or {}).get(config) or {}).get(f"{key[0]}@{key[1]}")
    if entry and entry.get("factor") is not None:
        return float(entry["factor"]), "measured"
    return 1.0, "lower end of MAGNITUDES"


def save_limits(result: dict, path=None) -> Path:
    """Merge one config's limits into the limits file (created if absent)."""
    p = Path(path) if path is not None else LIMITS_PATH
    doc = {"limits": detection_limits(p) or {}} if p.exists() else {"limits": {}}
    doc["note"] = ("detection limits of the gap diagnosis: magnitude factor x the lower end "
                   "of model.gap.benchmark.MAGNITUDES found in >= 90 % of cases at the "
                   "paper's data budget (ipwec gap-benchmark --detection)")
    doc["limits"][result["config"]] = {
        label: {k: lim[k] for k in ("factor", "method", "size_at_limit", "errors")}
        | {"reps": result["reps"]} for label, lim in result["limits"].items()}
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(doc, indent=1) + "\n")
    return p

