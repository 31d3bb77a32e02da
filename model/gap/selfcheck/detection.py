"""Detection power of the gap diagnosis: the smallest effect it finds 9 times in 10.

For each (effect, location) of :data:`model.gap.selfcheck.benchmark.MAGNITUDES` that exists in a
configuration, a ladder of magnitude factors (:data:`LADDER`, x the lower end of the
effect's realistic range, size parameters only; :func:`model.gap.selfcheck.benchmark.draw_case`
with ``spread=False``) gets ``reps`` hidden single-effect cases each, at the paper's data
budget (the protocol's trials, default sensor: :func:`model.data.bench.bench_trials`). A
case is *found* when the verdict names that effect at that location. The detection limit
is the factor where a logistic fit of found against log factor crosses 90 %, when the fit
exists and the crossing lies on the ladder; otherwise the first ladder level found >= 90 %
of the time (None when no level is).

:func:`detection_limits` reads the best-known limits from :data:`LIMITS_PATH` (written by
:func:`save_limits`, ``ipwec gap-benchmark --detection --save-limits``); the matrix
(:mod:`model.gap.selfcheck.matrix`) counts an effect as above the limit against them, or against the
lower end of the range when there is no file.

The ladder costs hours; :func:`predict_limits` *predicts* each limit from one diagnosis'
worth of work instead. It emulates the protocol without any effect, identifies the baseline
and builds the screen problem as :func:`~model.gap.pipeline.diagnosis.diagnose` does, and screens
every candidate: the screen's size estimate c along a signature has, under no effect, the
robust standard deviation sd = |c| / sqrt(LM). An effect of size m then gives
LM ~ noncentral chi-square(1, (m / sd)^2) (a small effect, linear in its size), and the
predicted limit is the m at which LM exceeds the dBIC threshold screen_dbic + k ln(n_seg)
with probability :data:`FOUND_LEVEL` (:func:`limit_size`). It is the *screen's* limit: the
later stages (re-identification, acceptance) can only lose cases. :func:`verify_limits`
checks it with a few real diagnoses at the predicted factor; :func:`format_predicted`
prints both.
"""

from __future__ import annotations

import json
from importlib import resources
from importlib.resources.abc import Traversable
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import math

import numpy as np
from scipy import optimize, stats

from ...core.configs import MEASURED, check_config
from ...core.effects import CATALOGUE, locations_in
from ...core.errors import ConfigError
from ...data.bench import bench_trials
from ...data.evaluate import simulate_trial
from ...identification.residuals import default_weights, filtered_inputs
from ...runtime.executor import LocalExecutor
from ...core.params import ParamSet, default_params
from .benchmark import _MU, ALL_KEYS, MAGNITUDES, draw_case, size_range
from ..pipeline.diagnosis import (Run, _baseline, _noise_weights, _reporter, _screen_problem,
                        _trial_set, diagnose)
from ..pipeline.floor import noise_floor
from ..pipeline.refit import RefitData, refit_options
from ..pipeline.rules import GapRules
from .runs import run_jobs
from ..pipeline.screen import SCREEN, screen

__all__ = ["LADDER", "LIMITS_PATH", "PREDICTED_PATH", "packaged", "FOUND_LEVEL", "DetectionJob",
           "detection_keys", "ladder_job",
           "detection_jobs", "run_detection_job", "detection_power", "detection_limit",
           "format_detection", "format_limits", "detection_limits", "limit_factor",
           "predicted_factors",
           "save_limits",
           "PREDICTION_NOTE", "ALIASED_SHARE", "noncentrality_at", "limit_size", "predict_limits",
           "verify_limits", "format_predicted"]

#: magnitude factors (x the lower end of the realistic range), log-spaced
LADDER = (0.05, 0.1, 0.2, 0.4, 0.8, 1.6)
#: the share of cases an effect must be found in
FOUND_LEVEL = 0.9
NOT_REACHED = "not reached on the ladder"  # the method of a limit above the ladder
#: the package's data files, read through importlib.resources so that an installed package
#: reads what a clone does: the measured limits and the screen's predicted limits
LIMITS_FILE = "detection_limits.json"
PREDICTED_FILE = "detection_predicted.json"


def packaged(name: str) -> Traversable:
    """A data file shipped with the package (``model/gap/data/<name>``)."""
    return resources.files("model.gap").joinpath("data", name)


#: where ``save_limits`` and benchmarks/detection.py write them by default (in a clone or an
#: editable install, the source tree's files; readers go through :func:`packaged`)
LIMITS_PATH = Path(str(packaged(LIMITS_FILE)))
PREDICTED_PATH = Path(str(packaged(PREDICTED_FILE)))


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


def detection_limits(path=None) -> dict | None:
    """The best-known limits {config: {"effect@location": {"factor", ...}}} from
    :data:`LIMITS_PATH` (or ``path``), None when there is no such file."""
    p = Path(path) if path is not None else packaged(LIMITS_FILE)
    if not p.is_file():
        return None
    try:
        doc = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{p}: not valid JSON ({exc})") from None
    return doc.get("limits", doc)


def limit_factor(limits: dict | None, config: str, key,
                 predicted: dict | None = None) -> tuple[float | None, str]:
    """(limit factor, source) for one effect: the measured limit when ``limits`` has it
    (None when no ladder level was found 90 % of the time: the limit lies above the
    ladder); else the limit measured for the same effect and location in the joint's own
    configuration, carried over by the ratio of the screen's predicted limits
    (``predicted``: {config: {"effect@location": factor}}, default the predictions file,
    :func:`predicted_factors`), the same assumption as :mod:`model.gap.selfcheck.budget`'s
    (the later stages lose a constant share of the screen's power across designs); else 1.0, the
    lower end of the realistic range."""
    label = f"{key[0]}@{key[1]}"
    entry = ((limits or {}).get(config) or {}).get(label)
    if entry and entry.get("factor") is not None:
        return float(entry["factor"]), "measured"
    if entry and entry.get("method") == NOT_REACHED:
        return None, f"measured: not reached on the ladder (up to x{max(LADDER):g})"
    carried = _carried_limit(limits, config, label,
                             predicted_factors() if predicted is None else predicted)
    return carried or (1.0, "lower end of MAGNITUDES")


def _carried_limit(limits, config, label, predicted) -> tuple[float, str] | None:
    """The limit of ``label`` measured in another configuration x predicted(config) /
    predicted(that configuration), None when no such pair exists."""
    here = (predicted.get(config) or {}).get(label)
    if not limits or not here or not math.isfinite(here):
        return None
    for other, entries in limits.items():
        there = (predicted.get(other) or {}).get(label)
        factor = (entries.get(label) or {}).get("factor")
        if other != config and factor is not None and there and math.isfinite(there):
            return (float(factor) * here / there,
                    f"measured in {other} x the screen's predicted {config}/{other} ratio")
    return None


_PREDICTED_CACHE: dict = {}


def predicted_factors(path=None) -> dict:
    """{config: {"effect@location": predicted factor}} from the predictions file
    (``model/gap/data/detection_predicted.json``, written by benchmarks/detection.py),
    without the effects the baseline absorbs (``aliased``); {} when there is none."""
    p = Path(path) if path is not None else packaged(PREDICTED_FILE)
    if not p.is_file():
        return {}
    stamp = (str(p), Path(str(p)).stat().st_mtime_ns if isinstance(p, Path) else 0)
    if stamp not in _PREDICTED_CACHE:
        try:
            doc = json.loads(p.read_text())
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{p}: not valid JSON ({exc})") from None
        _PREDICTED_CACHE[stamp] = {
            cfg: {k: v.get("factor") for k, v in (e.get("limits") or {}).items()
                  if not v.get("aliased") and v.get("factor") is not None}
            for cfg, e in (doc.get("predictions") or {}).items()}
    return _PREDICTED_CACHE[stamp]


def format_limits(limits: dict) -> str:
    """The measured limits of :func:`detection_limits` as a table, one block per config."""
    lines = ["measured 90 % detection limits at the paper's data budget (factor x the lower "
             "end of the realistic range; model/gap/data/detection_limits.json)"]
    for cfg, entries in limits.items():
        lines.append(f"  {cfg}:")
        for label, e in entries.items():
            fac = ("not reached on the ladder" if e.get("factor") is None
                   else f"x{e['factor']:.3g}  size {e['size_at_limit']:.3g}")
            lines.append(f"    {label:30s} {fac:32s} {e.get('method', '')}")
    return "\n".join(lines)


def save_limits(result: dict, path=None) -> Path:
    """Merge one config's limits into the limits file (created if absent)."""
    p = Path(path) if path is not None else LIMITS_PATH
    doc: dict[str, Any] = ({"limits": detection_limits(p) or {}} if p.exists()
                           else {"limits": {}})
    doc["note"] = ("detection limits of the gap diagnosis: magnitude factor x the lower end "
                   "of model.gap.selfcheck.benchmark.MAGNITUDES found in >= 90 % of cases at the "
                   "paper's data budget (ipwec gap-benchmark --detection)")
    doc["limits"][result["config"]] = {
        label: {k: lim[k] for k in ("factor", "method", "size_at_limit", "errors")}
        | {"reps": result["reps"]} for label, lim in result["limits"].items()}
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(doc, indent=1) + "\n")
    return p



# -- predicted limits: the screen's power from one no-effect diagnosis --------------------
#: what a predicted limit is, carried by every prediction
PREDICTION_NOTE = (
    "predicted 90 % detection limit of the screen (the candidate's dBIC above "
    "GapRules.screen_dbic): the later stages (re-identification, acceptance, the verdict) "
    "can only lose cases, so the whole diagnosis' limit is at or above it. It assumes a "
    "small effect whose signature is linear in its size (LM ~ noncentral chi-square(1, "
    "(m / sd)^2) with sd the screen's robust sd of the size estimate on no-effect data) "
    "and, for an effect with a shape, the shape-grid value nearest the middle (log scale) "
    "of the realistic shape range.")


#: a signature the baseline's sensitivities absorb more than this share of is "aliased":
#: the effect shows only through what the baseline cannot absorb (held parameters, a
#: parameter pushed to a bound), which the small-effect prediction does not model
ALIASED_SHARE = 0.999


def noncentrality_at(threshold: float, df: float = 1, power: float = FOUND_LEVEL) -> float:
    """The noncentrality lambda at which noncentral chi-square(``df``, lambda) exceeds
    ``threshold`` with probability ``power`` (0 when the central one already does)."""
    if not (0.0 < power < 1.0) or not df > 0 or not math.isfinite(threshold):
        raise ConfigError(f"need 0 < power < 1, df > 0 and a finite threshold; got "
                          f"power {power!r}, df {df!r}, threshold {threshold!r}")
    if stats.chi2.sf(threshold, df) >= power:
        return 0.0

    def gap(lam):
        return stats.ncx2.sf(threshold, df, lam) - power

    hi = max(1.0, 2.0 * threshold)
    while gap(hi) < 0:
        hi *= 2.0
    return float(optimize.brentq(gap, 0.0, hi, xtol=1e-12, rtol=1e-14, maxiter=500))


def limit_size(sd: float, threshold: float, df: float = 1,
               power: float = FOUND_LEVEL) -> float:
    """The effect size m whose screen statistic LM ~ noncentral chi-square(``df``,
    (m / sd)^2) exceeds ``threshold`` with probability ``power``: proportional to ``sd``
    (inf when sd is not a positive number: the screen cannot see the effect)."""
    if not (math.isfinite(sd) and sd > 0):
        return math.inf
    return sd * math.sqrt(noncentrality_at(threshold, df, power))


def _shape_range(spec) -> tuple[float, float]:
    """(lower, upper) of a shape parameter's realistic range in :data:`MAGNITUDES`
    (a tuple, or a string such as ``"even 6-24"``)."""
    if isinstance(spec, str):
        lo, hi = spec.split()[-1].split("-")
        return float(lo), float(hi)
    return float(spec[0]), float(spec[1])


def _mid_shape(key) -> dict:
    """Per shape parameter of ``key``'s effect, the screen's grid value (:data:`SCREEN`)
    nearest the middle, on a log scale, of its realistic range ({} for a size-only effect)."""
    out = {}
    for g, values in SCREEN[key[0]][2].items():
        lo, hi = _shape_range(MAGNITUDES[tuple(key)][g])
        mid = math.sqrt(lo * hi)
        out[g] = float(min(values, key=lambda v: abs(math.log(v / mid))))
    return out


def _lower_si(key, truth: ParamSet) -> float:
    """The lower end of ``key``'s realistic size range in SI at ``truth`` (what
    :func:`draw_case` with ``spread=False, magnitude=1`` gives: a Stribeck excess in units
    of that joint's Coulomb level)."""
    spec = MAGNITUDES[tuple(key)][SCREEN[key[0]][0]]
    if spec[0] != "mu":
        return float(spec[0])
    mu = _MU[key[1]] if _MU[key[1]] in truth.values else "mu_1"
    return float(spec[1] * truth[mu])


def _null_screen(config: str, truth: ParamSet, seed: int, rules: GapRules, pairs):
    """The screen of a no-effect case, as :func:`diagnose` runs it: the protocol's trials
    of ``truth``, the baseline identified on the training trials, the training floors
    (diagnose's seeds) for the noise weights, the screen problem around the baseline.
    Returns (one candidate per signature, number of segments, timings)."""
    t0 = time.perf_counter()
    trials = bench_trials(config, truth, seed=seed)
    rows, n_seg, timings = screen_of_trials(config, trials, seed, rules, pairs)
    return rows, n_seg, {"emulate_s": time.perf_counter() - t0 - sum(timings.values()),
                         **timings}


def screen_of_trials(config: str, trials: dict, seed: int, rules: GapRules, pairs):
    """:func:`_null_screen` of given trials ({"train_1", "train_2", "train_3",
    "validation"}: a matrix case's own design, :mod:`model.gap.selfcheck.budget`)."""
    timings, t0 = {}, time.perf_counter()
    train = [trials[k] for k in ("train_1", "train_2", "train_3")]
    report = _reporter(None)
    base = _baseline(config, train, None, rules, report, None)
    timings["baseline_s"], t0 = time.perf_counter() - t0, time.perf_counter()
    run = Run(config, rules, seed, _trial_set(config, train, [trials["validation"]]),
              list(pairs), report, None, LocalExecutor())
    floors = {k: noise_floor(t, simulate_trial(t, config, base.params), config, base.params,
                             seed=seed + i)
              for i, (k, t) in enumerate(run.trials.named.items())
              if run.trials.role_of[k] == "train"}
    options = refit_options(rules)
    assert options.input_filter_hz is not None  # refit_options keeps the default filter
    ftrain = [filtered_inputs(t, options.input_filter_hz) for t in train]
    chans = [c for c in MEASURED[config] if any(t.has(c) for t in ftrain)]
    data = RefitData(config, base.params, base.free, ftrain, default_weights(ftrain, chans),
                     options, screen_weights=_noise_weights(run, floors, chans))
    problem = _screen_problem(run, data, base.params, "screen")
    rows = screen(problem, base.params, run.pairs, every_row=True)
    timings["screen_s"] = time.perf_counter() - t0
    return rows, int(problem.segment_index().max()) + 1, timings


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _predicted_entry(key, rows, n_seg: int, rules: GapRules, truth: ParamSet) -> dict:
    """One effect's predicted limit from the no-effect screen ``rows`` (see
    :func:`predict_limits`)."""
    name, loc = key
    amp, _, grids = SCREEN[name]
    spec = CATALOGUE[name]
    k = 1 + len(grids)
    thr = rules.screen_dbic + k * math.log(max(n_seg, 2))
    mine = [c for c in rows if c.key == tuple(key)]
    shape = _mid_shape(key)
    at = next((c for c in mine if all(c.params.get(g) == v for g, v in shape.items())), None)
    lo_si, (lo, hi) = _lower_si(key, truth), size_range(key)
    sd = at.sd if at is not None else math.nan
    size, size_k = limit_size(sd, thr, 1), limit_size(sd, thr, k)
    entry = {"effect": name, "location": loc, "param": amp,
             "unit": spec.units[spec.params.index(amp)], "shape": shape, "k": k,
             "threshold": thr, "sd": _finite(sd), "null_coef": None if at is None else at.coef,
             "null_lm": None if at is None else at.lm,
             "aliased_share": None if at is None else _finite(at.aliased_share),
             "size": _finite(size), "factor": _finite(size / lo_si),
             "size_df_k": _finite(size_k), "factor_df_k": _finite(size_k / lo_si),
             "lower_si": lo_si, "range": [1.0, hi / lo],
             "beyond_search": bool(math.isfinite(size)
                                   and size > spec.search[spec.params.index(amp)][1]),
             "aliased": bool(at is not None and at.aliased_share > ALIASED_SHARE)}
    if shape:
        inside = [c for c in mine if all(_shape_range(MAGNITUDES[tuple(key)][g])[0] <= c.params[g]
                                         <= _shape_range(MAGNITUDES[tuple(key)][g])[1]
                                         for g in grids)]
        entry["factor_by_shape"] = {
            ", ".join(f"{g}={c.params[g]:g}" for g in grids):
                _finite(limit_size(c.sd, thr, 1) / lo_si) for c in inside}
    return entry


def predict_limits(config: str, *, seed: int = 1, rules: GapRules | None = None,
                   jitter: bool = True) -> dict:
    """Predict each effect's 90 % detection limit at the paper's data budget (module
    docstring) from one no-effect case: the protocol's trials of the defaults (``jitter``:
    with the benchmark's per-parameter jitter, the truth of ``draw_case(config, seed,
    "none")``), ``seed`` for the trials and the floors.

    Returns {"config", "seed", "jitter", "note", "power", "screen_dbic", "n_seg",
    "timings", "limits": {"effect@location": {"size" (SI, None when the screen cannot see
    it), "unit", "factor" (x the lower end of the realistic range), "range" ([1,
    upper/lower]), "sd", "threshold", "k", "shape", "factor_df_k" (the same with k degrees
    of freedom), "factor_by_shape" (effects with a shape) ...}}}."""
    rules = rules or GapRules()
    keys = detection_keys(config)
    truth = draw_case(config, seed, "none")["truth"] if jitter else default_params(config)
    t0 = time.perf_counter()
    rows, n_seg, timings = _null_screen(config, truth, seed, rules, keys)
    limits = {f"{n}@{loc}": _predicted_entry((n, loc), rows, n_seg, rules, truth)
              for n, loc in keys}
    timings["total_s"] = time.perf_counter() - t0
    return {"config": config, "seed": seed, "jitter": bool(jitter), "note": PREDICTION_NOTE,
            "power": FOUND_LEVEL, "screen_dbic": rules.screen_dbic, "n_seg": n_seg,
            "timings": {k: round(v, 2) for k, v in timings.items()}, "limits": limits}


def _default_verify_keys(limits: dict, n: int = 2) -> list[str]:
    """The labels to verify by default: the lowest and the highest finite predicted factor
    (the two ends of what the prediction claims), sizes beyond the search range left out."""
    ok = sorted((v["factor"], lab) for lab, v in limits.items()
                if v["factor"] is not None and not v.get("beyond_search"))
    picks = [ok[0][1], ok[-1][1]] if len(ok) >= 2 else [lab for _, lab in ok]
    return list(dict.fromkeys(picks))[:n]


def verify_limits(config: str, predicted: dict, *, keys=None, n_keys: int = 2, reps: int = 5,
                  seed: int = 7, workers: int = 1, executor=None,
                  progress: Callable[[dict], None] | None = None, out=None) -> dict:
    """Check a prediction against the real pipeline: ``reps`` hidden single-effect cases of
    each key (labels "effect@location" or (effect, location); default: the lowest and the
    highest predicted factor, ``n_keys`` of them) at its predicted factor
    (``draw_case(..., magnitude=factor, spread=False)``, shapes drawn as the ladder draws
    them: not the prediction's mid-range grid value), each diagnosed in full
    (:func:`run_detection_job`; on ``executor``, else ``workers`` local processes; rows
    appended to ``out``).

    Returns {"config", "reps", "seed", "rows", "elapsed_s", "verified": {label: {"factor",
    "reps", "found", "share", "errors"}}}."""
    limits = predicted["limits"]
    labels = [k if isinstance(k, str) else f"{k[0]}@{k[1]}" for k in
              (keys if keys is not None else _default_verify_keys(limits, n_keys))]
    for lab in labels:
        if lab not in limits:
            raise ConfigError(f"{lab!r} has no prediction for {config}; predicted: "
                              + ", ".join(limits))
        if limits[lab]["factor"] is None:
            raise ConfigError(f"{lab}: the prediction has no finite limit to verify")
    if int(reps) != reps or reps < 1:
        raise ConfigError(f"reps must be a positive integer, got {reps!r}")
    jobs = [DetectionJob(config, effect, location, 0, float(limits[lab]["factor"]), r,
                         seed * 1_000_000 + i * 10_000 + r)
            for i, lab in enumerate(labels) for effect, location in [lab.split("@")]
            for r in range(int(reps))]
    design = {"design": "detection-verify", "config": config, "reps": int(reps), "seed": seed,
              "factors": {lab: round(float(limits[lab]["factor"]), 6) for lab in labels}}
    t0 = time.perf_counter()
    rows = run_jobs(jobs, run_detection_job, key=lambda j: j.id, design=design,
                    workers=workers, executor=executor, progress=progress, out=out)
    verified = {}
    for lab in labels:
        sub = [r for r in rows if f"{r['effect']}@{r['location']}" == lab]
        found = sum(bool(r["found"]) for r in sub)
        verified[lab] = {"factor": float(limits[lab]["factor"]), "reps": len(sub),
                         "found": found, "share": found / len(sub) if sub else None,
                         "errors": sum(r["error"] is not None for r in sub)}
    return {"config": config, "reps": int(reps), "seed": seed, "rows": rows,
            "elapsed_s": round(time.perf_counter() - t0, 2), "verified": verified}


def _size_cell(lim: dict) -> str:
    if lim["size"] is None:
        return f"{lim['param']} not seen by the screen"
    shape = "".join(f", {g}={v:g}" for g, v in lim["shape"].items())
    unit = "" if lim["unit"] == "1" else " " + lim["unit"]
    return f"{lim['param']} = {lim['size']:.3g}{unit}{shape}"


def _table_row(label: str, lim: dict, v: dict | None) -> str:
    """One row of :func:`format_predicted`: size, factor, range, verification, notes."""
    fac = "-" if lim["factor"] is None else f"x{lim['factor']:.3g}"
    cells = [] if v is None else [
        f"{v['found']}/{v['reps']} found ({100 * (v['share'] or 0):.0f} %) at x{v['factor']:.3g}"
        + (f", {v['errors']} errors" if v["errors"] else "")]
    if lim.get("beyond_search"):
        cells.append("beyond the search range")
    if lim.get("aliased"):
        cells.append(f"aliased: {1 - (lim['aliased_share'] or 0):.1e} of the signature left")
    rng = "x1-" + format(lim["range"][1], ".3g")
    return (f"  {label:30s} {_size_cell(lim):42s} {fac:>11s} {rng:>9s}  "
            + "; ".join(cells)).rstrip()


def format_predicted(predictions, verifications: dict | None = None) -> str:
    """The predicted limits as a table, one block per config (``predictions``: one
    :func:`predict_limits` result or a list): effect@location, the predicted size with
    its unit, the factor of the realistic range's lower end, the range, and the found
    share of the real diagnoses when ``verifications`` ({config: :func:`verify_limits`
    result}) has that effect."""
    preds = [predictions] if isinstance(predictions, dict) else list(predictions)
    if not preds:
        return "no predictions"
    lines = [f"predicted {100 * preds[0]['power']:.0f} % detection limits at the paper's "
             "data budget (the screen's limit: later stages can only lose cases; assumes a "
             "small-effect linear signature)"]
    for p in preds:
        ver = ((verifications or {}).get(p["config"]) or {}).get("verified", {})
        ks = sorted({lim["k"] for lim in p["limits"].values()})
        thr = ", ".join(f"{p['screen_dbic']:g} + {k} ln {p['n_seg']} = "
                        f"{p['screen_dbic'] + k * math.log(max(p['n_seg'], 2)):.1f}" for k in ks)
        lines += [f"{p['config']}: {p['n_seg']} screen segments, LM threshold {thr}",
                  f"  {'effect@location':30s} {'predicted size at the limit':42s} "
                  f"{'x lower end':>11s} {'range':>9s}  verified; notes"]
        lines += [_table_row(label, lim, ver.get(label)) for label, lim in p["limits"].items()]
    return "\n".join(lines)
