"""Predicted detection limits: the screen's power from one no-effect diagnosis' worth of work.

The ladder (:mod:`model.gap.selfcheck.detection`) costs hours; :func:`predict_limits`
*predicts* each limit instead. It emulates the protocol without any effect, identifies the
baseline and builds the screen problem as :func:`~model.gap.pipeline.diagnosis.diagnose`
does (:func:`screen_of_trials`), and screens every candidate: the screen's size estimate c
along a signature has, under no effect, the robust standard deviation sd = |c| / sqrt(LM).
An effect of size m then gives LM ~ noncentral chi-square(1, (m / sd)^2) (a small effect,
linear in its size), and the predicted limit is the m at which LM exceeds the dBIC
threshold screen_dbic + k ln(n_seg) with probability
:data:`~model.gap.selfcheck.detection.FOUND_LEVEL` (:func:`limit_size`). It is the
*screen's* limit: the later stages (re-identification, acceptance) can only lose cases.
:func:`verify_limits` checks it with a few real diagnoses at the predicted factor;
:func:`format_predicted` prints both.
"""

from __future__ import annotations

import math
import time
from typing import Callable

from scipy import optimize, stats

from ...core.configs import MEASURED
from ...core.effects import CATALOGUE
from ...core.errors import ConfigError
from ...core.params import ParamSet, default_params
from ...data.bench import bench_trials
from ...data.evaluate import simulate_trial
from ...identification.residuals import default_weights, filtered_inputs
from ...runtime.executor import LocalExecutor
from ..pipeline.baseline import identify_baseline
from ..pipeline.candidates import noise_weights, refit_options, screen_problem
from ..pipeline.floor import noise_floor
from ..pipeline.key import Key
from ..pipeline.refit import RefitData
from ..pipeline.request import Run, reporter, trial_set
from ..pipeline.rules import GapRules
from ..pipeline.screen import SCREEN, screen
from .cases import COULOMB, MAGNITUDES, draw_case, size_range
from .detection import FOUND_LEVEL, DetectionJob, detection_keys, run_detection_job
from .runs import run_jobs

__all__ = ["PREDICTION_NOTE", "ALIASED_SHARE", "noncentrality_at", "limit_size",
           "screen_of_trials", "predict_limits", "verify_limits", "format_predicted"]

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
        lo, hi = _shape_range(MAGNITUDES[Key(*key)][g])
        mid = math.sqrt(lo * hi)
        out[g] = float(min(values, key=lambda v: abs(math.log(v / mid))))
    return out


def _lower_si(key, truth: ParamSet) -> float:
    """The lower end of ``key``'s realistic size range in SI at ``truth`` (what
    :func:`draw_case` with ``spread=False, magnitude=1`` gives: a Stribeck excess in units
    of that joint's Coulomb level)."""
    spec = MAGNITUDES[Key(*key)][SCREEN[key[0]][0]]
    if spec[0] != "mu":
        return float(spec[0])
    mu = COULOMB[key[1]] if COULOMB[key[1]] in truth.values else "mu_1"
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
    report = reporter(None)
    base = identify_baseline(config, train, None, rules, report, None)
    timings["baseline_s"], t0 = time.perf_counter() - t0, time.perf_counter()
    run = Run(config, rules, seed, trial_set(config, train, [trials["validation"]]),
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
                     options, screen_weights=noise_weights(run, floors, chans))
    problem = screen_problem(run, data, base.params, "screen")
    rows = screen(problem, base.params, run.pairs, every_row=True)
    timings["screen_s"] = time.perf_counter() - t0
    return rows, int(problem.segment_index().max()) + 1, timings


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def predicted_entry(key: Key, rows, n_seg: int, rules: GapRules, truth: ParamSet) -> dict:
    """One effect's predicted limit from the no-effect screen ``rows`` (see
    :func:`predict_limits`)."""
    name, loc = key
    amp, _, grids = SCREEN[name]
    spec = CATALOGUE[name]
    k = 1 + len(grids)
    thr = rules.screen_dbic + k * math.log(max(n_seg, 2))
    mine = [c for c in rows if c.key == key]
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
        inside = [c for c in mine if all(_shape_range(MAGNITUDES[Key(*key)][g])[0] <= c.params[g]
                                         <= _shape_range(MAGNITUDES[Key(*key)][g])[1]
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
    limits = {key.label: predicted_entry(key, rows, n_seg, rules, truth) for key in keys}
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
    labels = [k if isinstance(k, str) else Key(*k).label for k in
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
            for i, lab in enumerate(labels) for effect, location in [Key.parse(lab)]
            for r in range(int(reps))]
    design = {"design": "detection-verify", "config": config, "reps": int(reps), "seed": seed,
              "factors": {lab: round(float(limits[lab]["factor"]), 6) for lab in labels}}
    t0 = time.perf_counter()
    rows = run_jobs(jobs, run_detection_job, key=lambda j: j.id, design=design,
                    workers=workers, executor=executor, progress=progress, out=out)
    verified = {}
    for lab in labels:
        sub = [r for r in rows if Key(r["effect"], r["location"]).label == lab]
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
