"""The gap matrix: the blinded self-check over the conditions a bench run can meet.

:func:`draw_matrix` lays out a stratified design (Latin-hypercube-like: every stratum's
levels or quantile bins get an equal share of the cases, the strata permuted
independently, the categorical ones picked for even cross tables) over:

- configuration (swing, pendulum, system);
- the sensor noise of each channel and input column, each independently x0.25-x4
  log-uniform (:meth:`model.data.bench.SensorModel.scaled`);
- trial length 120-900 s; excitation kind (multisine, band_noise, sines;
  :func:`model.data.excitation.protocol_set`) and level x0.5-x2 log-uniform;
- sample rate (:data:`RATES`);
- case kind (no effect one case in four, else one effect, the effects of the configuration
  cycled) and the effect's magnitude factor x the lower end of its realistic range
  (:data:`model.gap.selfcheck.cases.MAGNITUDES`), log-uniform from x0.2 of the lower end (about
  the detection limit) to x3 of the upper end.

:func:`run_matrix` emulates each case's four trials and diagnoses them (3 train + 1
validation), one JSON line per finished case (resumable), whole cases per worker process.
An effect counts as above the detection limit against
:func:`model.gap.selfcheck.limits.detection_limits` when measured, else against the
lower end of its range (the output says which).
:func:`summarise_matrix` gives top-1 (effect and location right) on effects above the
limit, the false-alarm rate on no-effect cases and the median gap closure, overall and per
stratum bin; :func:`format_matrix` prints them.

At low sample rates the regularised Coulomb term limits the RK4 step
(:func:`model.sim.simulate.stability_step`, about 9 ms at the default pendulum and system
parameters, less with a Stribeck excess); a case whose emulation or diagnosis fails is
kept as a row with its ``error``, counted in its strata, never dropped.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from functools import partial
from typing import Callable

import numpy as np

from ...core.configs import CONFIGS, INPUTS, MEASURED
from ...core.errors import ConfigError, SimulationDiverged
from ...data.bench import NOISE_CHANNELS, SensorModel, emulate
from ...data.excitation import protocol_set
from ..pipeline.diagnosis import diagnose
from ..pipeline.key import Key
from ..pipeline.structural import absorbed, equivalent
from .cases import ALL_KEYS, draw_case, size_range
from .detection import detection_keys
from .limits import detection_limits, limit_factor
from .runs import run_jobs

__all__ = ["MatrixCase", "draw_matrix", "run_case", "run_matrix", "summarise_matrix",
           "format_matrix", "RATES", "EXCITATIONS", "STRATA"]

EXCITATIONS = ("multisine", "band_noise", "sines")
RATES = (200.0, 500.0, 1000.0, 2000.0)
NOISE_RANGE, DURATION_RANGE, LEVEL_RANGE = (0.25, 4.0), (120.0, 900.0), (0.5, 2.0)
#: magnitude from x0.2 of the lower end to x3 of the upper end of the realistic range
LOW_FACTOR, HIGH_FACTOR = 0.2, 3.0
NONE_SHARE = 0.25
_TRIES = 64  # candidate layouts of the categorical strata; the most even is kept


@dataclass(frozen=True)
class MatrixCase:
    """One cell of the matrix; ``magnitude`` is x the lower end of the effect's range."""

    case: int
    seed: int
    config: str
    kind: str  # "none" | "single"
    effect: Key | None
    magnitude: float | None
    noise: tuple[tuple[str, float], ...]  # (channel, factor) of the channels it records
    duration_s: float
    excitation: str
    level: float
    rate_hz: float

    def channels(self) -> tuple[str, ...]:
        """The channels and input columns this configuration records."""
        return MEASURED[self.config] + INPUTS[self.config]

    def sensor(self) -> SensorModel:
        return SensorModel(rate_hz=self.rate_hz).scaled(**dict(self.noise))

    def strata(self) -> dict:
        """The stratum values as row fields (noise of absent channels: None)."""
        noise = dict(self.noise)
        return {"config": self.config, "kind": self.kind,
                "effect": "none" if self.effect is None else self.effect.label,
                "magnitude": self.magnitude, "duration_s": self.duration_s,
                "excitation": self.excitation, "level": self.level, "rate_hz": self.rate_hz,
                **{f"noise_{c}": noise.get(c) for c in NOISE_CHANNELS}}


def _balanced(rng, levels, n) -> list:
    """``n`` draws of ``levels``, each level n/len(levels) times (+-1), in random order."""
    return [levels[i] for i in rng.permutation(np.resize(np.arange(len(levels)), n))]


def _lhs(rng, n) -> np.ndarray:
    """Stratified quantiles in (0, 1): one in each of n equal bins, in random order."""
    return (rng.permutation(n) + rng.random(n)) / n


def _log_between(q, lo, hi) -> float:
    return float(np.exp(np.log(lo) + q * (np.log(hi) - np.log(lo))))


def _imbalance(cols) -> int:
    """Spread (max - min) of the pairwise cross tables of the categorical strata."""
    total = 0
    for a, b in (("config", "excitation"), ("config", "rate"), ("excitation", "rate")):
        counts: dict[tuple, int] = {}
        for x, y in zip(cols[a], cols[b]):
            counts[(x, y)] = counts.get((x, y), 0) + 1
        cells = [counts.get((x, y), 0) for x in set(cols[a]) for y in set(cols[b])]
        total += max(cells) - min(cells)
    return total


def _effects_by_config(rng, configs) -> tuple[list, list]:
    """Per case: kind (a quarter of each configuration's cases 'none') and effect (each
    configuration's effects cycled in a random order)."""
    kinds, effects = ["single"] * len(configs), [None] * len(configs)
    for c in CONFIGS:
        idx = [i for i, x in enumerate(configs) if x == c]
        idx = [idx[j] for j in rng.permutation(len(idx))]
        n_none = int(round(NONE_SHARE * len(idx)))
        keys = detection_keys(c)
        order = [keys[j] for j in rng.permutation(len(keys))]
        for j, i in enumerate(idx):
            if j < n_none:
                kinds[i] = "none"
            else:
                effects[i] = order[(j - n_none) % len(order)]
    return kinds, effects


def draw_matrix(cases: int, seed: int) -> list[MatrixCase]:
    """The stratified design of ``cases`` cases (see the module docstring); the same seed
    gives the same design."""
    if isinstance(cases, bool) or int(cases) != cases or cases < 1:
        raise ConfigError(f"cases must be a positive integer, got {cases!r}")
    n, rng = int(cases), np.random.default_rng(seed)
    layouts = [{"config": _balanced(rng, CONFIGS, n), "excitation": _balanced(rng, EXCITATIONS, n),
                "rate": _balanced(rng, RATES, n)} for _ in range(_TRIES)]
    cat = min(layouts, key=_imbalance)
    kinds, effects = _effects_by_config(rng, cat["config"])
    noise: list[dict] = [{} for _ in range(n)]
    for c in NOISE_CHANNELS:  # stratified over the cases that record the channel
        idx = [i for i in range(n) if c in MEASURED[cat["config"][i]] + INPUTS[cat["config"][i]]]
        for i, q in zip(idx, _lhs(rng, len(idx))):
            noise[i][c] = round(_log_between(q, *NOISE_RANGE), 4)
    dur, lev = _lhs(rng, n), _lhs(rng, n)
    singles = [i for i in range(n) if effects[i] is not None]
    mag_q = dict(zip(singles, _lhs(rng, len(singles))))
    out = []
    for i in range(n):
        mag = None
        if effects[i] is not None:
            lo, hi = size_range(effects[i])
            mag = round(_log_between(mag_q[i], LOW_FACTOR, HIGH_FACTOR * hi / lo), 5)
        out.append(MatrixCase(
            case=i, seed=int(seed) * 100_000 + i, config=cat["config"][i], kind=kinds[i],
            effect=effects[i], magnitude=mag,
            noise=tuple(noise[i].items()),
            duration_s=float(round(DURATION_RANGE[0] + dur[i] * np.diff(DURATION_RANGE)[0])),
            excitation=cat["excitation"][i], level=round(_log_between(lev[i], *LEVEL_RANGE), 4),
            rate_hz=float(cat["rate"][i])))
    return out


def emulated(case: MatrixCase, truth) -> tuple[dict, dict]:
    """The case's four trials at its rate through its sensor, and the mean level each
    input actually got (the spring limit can lower the generator's)."""
    sets = protocol_set(case.config, kind=case.excitation, level=case.level,
                        duration=case.duration_s, rate_hz=case.rate_hz, seed=case.seed,
                        truth=truth)
    sensor = case.sensor()
    trials = {name: emulate(case.config, truth, seed=case.seed * 10 + i, sensor=sensor,
                            metadata={"trial": name, **meta}, **inputs)
              for i, (name, inputs, meta) in enumerate(sets)}
    levels = {f"level_{r}": float(np.mean([float(m[f"level_{r}"]) for _, _, m in sets]))
              for r in INPUTS[case.config]}
    return trials, levels


def run_case(case: MatrixCase, limits: dict | None = None) -> dict:
    """Draw, emulate and diagnose one case; the row (see :func:`run_matrix`). A failure is
    recorded in ``error`` (verdict ``error``), not raised."""
    lim, source = (limit_factor(limits, case.config, case.effect) if case.effect
                   else (None, None))
    row = {**case.strata(), "case": case.case, "seed": case.seed, "limit_factor": lim,
           "limit_source": source, "above_limit": _above(case.magnitude, lim)}
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        stage = "emulation"
        try:
            drawn = draw_case(case.config, case.seed, case.kind, magnitude=case.magnitude or 1.0,
                              spread=False, effect=case.effect, pool=ALL_KEYS)
            # an effect the baseline's own parameters reproduce exactly, within their
            # bounds (model.gap.pipeline.structural): no data can show it
            row["absorbed"] = any(absorbed(drawn["truth"], e) is not None
                                  for e in drawn["effects"])
            trials, levels = emulated(case, drawn["truth"])
            stage, t1 = "diagnosis", time.perf_counter()
            rep = diagnose(case.config, [trials[k] for k in ("train_1", "train_2", "train_3")],
                           [trials["validation"]], seed=case.case).document
            row.update(levels, **_scored(rep, case, drawn),
                       truth=[e.label for e in drawn["effects"]],
                       diagnose_s=time.perf_counter() - t1, error=None)
        except Exception as exc:  # a long run records a failed case and goes on
            row.update(truth=None, verdict=["error"], confidence=None, top1_location=False,
                       none_ok=False, closure_pct=None, diagnose_s=None,
                       error=f"{type(exc).__name__}: {exc}", failed_in=stage,
                       # a truth that diverges is a rig that falls over: no trial to diagnose
                       invalid=stage == "emulation" and isinstance(exc, SimulationDiverged))
    row["warnings"] = sorted({str(w.message)[:160] for w in caught})[:5]
    row["elapsed_s"] = time.perf_counter() - t0
    return row


def _above(magnitude, limit) -> bool | None:
    """Whether an effect's magnitude is at or above its detection limit (None: no effect,
    or a limit above the detection ladder)."""
    return None if magnitude is None or limit is None else bool(magnitude >= limit)


def with_limits(row: dict, limits: dict | None) -> dict:
    """The row judged against these detection limits (:func:`limit_factor`): a summary
    of rows run before the limits were measured uses the limits known now."""
    if row.get("effect") in (None, "none"):
        return row
    lim, source = limit_factor(limits, row["config"], Key.parse(row["effect"]))
    return {**row, "limit_factor": lim, "limit_source": source,
            "above_limit": _above(row.get("magnitude"), lim)}


def _twin(case: MatrixCase, drawn: dict, found) -> bool:
    """Whether the first effect named is one exactly equivalent to the truth, within the
    bounds of the truth's parameters (:func:`model.gap.pipeline.structural.equivalent`)."""
    if not case.effect or not found or found[0] == case.effect:
        return False
    twin = next((equivalent(drawn["truth"], e) for e in drawn["effects"]
                 if Key.of(e) == case.effect), None)
    return twin is not None and Key.of(twin[0]) == found[0]


def _scored(rep: dict, case: MatrixCase, drawn: dict) -> dict:
    v = rep["verdict"]
    found = [Key(e["effect"], e["location"]) for e in v["effects"]]
    s = rep["shrink"]
    twin = _twin(case, drawn, found)
    return {"verdict": [k.label for k in found] or [v["effect"]],
            "confidence": v["confidence"], "closure_pct": s["closure_pct"],
            # an entry exactly equivalent to the truth (model.gap.pipeline.structural) is the truth
            "top1_location": bool(case.effect and found and found[0] == case.effect
                                  or twin),
            "top1_equivalent": twin,
            "none_ok": case.effect is None and v["effect"] == "none",
            # whether the data demanded an effect at all: a baseline without it fitting
            # within the noise (train and validation) means no method could name it
            "gap_significant": bool(s["gap_significant"]),
            "residual_to_floor": s["residual_to_floor"],
            "evidence_channel": s.get("evidence_channel"), "decided_by": v.get("decided_by"),
            "rival": v.get("rival"),
            "matched_log_odds": (v.get("matched_test") or {}).get("log_odds"),
            "matched_significant": bool((v.get("matched_test") or {}).get("significant")),
            "short_log_odds": (v.get("matched_test") or {}).get("short_log_odds"),
            "matched_by": (v.get("matched_test") or {}).get("by"),
            "gap_in_training": bool(rep["where"].get("gap_in_training")),
            # whether the blind refits ran (candidates ranked by their profile)
            "blind": any("profiled_ratio" in step for step in rep.get("trail", [])),
            "leader": next((Key(c["effect"], c["location"]).label for c in rep["candidates"]
                            if c.get("score") is not None), None)}


def run_matrix(cases: int, seed: int, *, workers: int = 1, executor=None,
               progress: Callable[[dict], None] | None = None, out=None,
               runner: Callable | None = None) -> dict:
    """Run the design of ``draw_matrix(cases, seed)``: {"cases", "seed", "limits", "rows",
    "summary"}.

    Each row: case id, every stratum value, the detection limit and whether the magnitude
    is above it, truth, verdict, confidence, top1_location, none_ok, closure_pct,
    elapsed_s (emulation and diagnosis), diagnose_s, error, warnings. ``out``: a JSON-lines
    file each finished row is appended to; a rerun with the same ``cases`` and ``seed``
    skips the cases it holds. Each case is a task of ``executor`` (a Dask cluster, say;
    :mod:`model.runtime.executor`), else of ``workers`` local processes (this process for
    1). ``runner(case)`` replaces :func:`run_case` (tests; picklable for processes or a
    cluster)."""
    design = draw_matrix(cases, seed)
    limits = detection_limits()
    runner = runner or partial(run_case, limits=limits)
    rows = run_jobs(design, runner, key=lambda c: c.case,
                    design={"design": "matrix", "cases": int(cases), "seed": int(seed)},
                    workers=workers, executor=executor, progress=progress, out=out)
    limits = detection_limits()  # those measured meanwhile count too
    return {"cases": int(cases), "seed": int(seed), "limits": limits, "rows": rows,
            "summary": summarise_matrix(rows, limits)}


# -- the summary -----------------------------------------------------------------------------

#: the strata a summary splits by: categorical (None) or bin edges (continuous)
STRATA = {
    "config": None, "effect": None, "excitation": None, "rate_hz": None,
    "duration_s": (120.0, 315.0, 510.0, 705.0, 900.0),
    "level": tuple(float(x) for x in np.geomspace(*LEVEL_RANGE, 4)),
    "magnitude": (0.0, 0.6, 1.7, 5.0, np.inf),  # about log-quarters of x0.2 .. x3 the top
    **{f"noise_{c}": (0.25, 0.5, 1.0, 2.0, 4.0) for c in NOISE_CHANNELS},
}


def _frac(hits, of) -> float | None:
    return float(sum(hits) / len(of)) if of else None


def _demanded(row) -> bool | None:
    """Whether the case's data demanded an effect: the energy test of the gap or the
    held-out likelihood-ratio test found one (None: not recorded)."""
    if row.get("gap_significant") is None:
        return None
    return bool(row["gap_significant"] or row.get("matched_significant"))


def _stats(rows) -> dict:
    """The headline numbers of a group of rows (cases whose truth diverged, ``invalid``,
    are counted apart and left out of the rest)."""
    invalid = [r for r in rows if r.get("invalid")]
    rows = [r for r in rows if not r.get("invalid")]
    eff = [r for r in rows if r["effect"] != "none"]
    # effects the baseline absorbs exactly have no detection limit: counted apart, right
    # when the verdict is none (which lists them under cannot_exclude) or names them
    absorbed_rows = [r for r in eff if r.get("absorbed")]
    judged = [r for r in eff if not r.get("absorbed")]
    above = [r for r in judged if r["above_limit"]]
    below = [r for r in judged if r["above_limit"] is False]
    # a limit above the ladder: whether the case is above it is not known
    unknown = [r for r in judged if r["above_limit"] is None]
    none = [r for r in rows if r["effect"] == "none"]
    # a closure above 100 % is a model below the floor's estimate: it counts as 100 %
    closures = [min(r["closure_pct"], 100.0) for r in eff if r.get("closure_pct") is not None]
    demanded = [r for r in above if _demanded(r)]
    missed = [r for r in above if not r["top1_location"]]
    return {"cases": len(rows), "effects_above": len(above),
            "top1_above": _frac([r["top1_location"] for r in above], above),
            # of the effects above the limit, those whose data demanded an effect (the
            # baseline without it left a significant gap), and how the misses went
            "demanded_above": len(demanded),
            "top1_demanded": _frac([r["top1_location"] for r in demanded], demanded),
            "missed_within_noise": sum(_demanded(r) is False for r in missed),
            "missed_unexplained": sum(r.get("verdict") == ["unexplained"] for r in missed),
            "missed_other_effect": sum(_demanded(r) is True
                                       and r.get("verdict") not in (["unexplained"], ["none"])
                                       for r in missed),
            "limit_unknown": len(unknown),
            "top1_limit_unknown": _frac([r["top1_location"] for r in unknown], unknown),
            "absorbed": len(absorbed_rows),
            "absorbed_ok": _frac([r["top1_location"] or r.get("verdict") == ["none"]
                                  for r in absorbed_rows], absorbed_rows),
            "effects_below": len(below),
            "top1_below": _frac([r["top1_location"] for r in below], below),
            "none_cases": len(none),
            "false_alarm_rate": _frac([not r["none_ok"] for r in none], none),
            "median_closure_pct": float(np.median(closures)) if closures else None,
            "errors": sum(r.get("error") is not None for r in rows),
            "invalid_truth": len(invalid)}


def _bin_labels(edges) -> list[str]:
    return [f">= {lo:.3g}" if np.isinf(hi) else f"{lo:.3g}-{hi:.3g}"
            for lo, hi in zip(edges[:-1], edges[1:])]


def _bin_label(value, edges) -> str | None:
    """The bin of ``value`` (half-open bins, the last closed; outside values clamp)."""
    if value is None:
        return None
    return _bin_labels(edges)[int(np.searchsorted(np.asarray(edges[1:-1]), value,
                                                  side="right"))]


def with_budget(row: dict, ratios: dict) -> dict:
    """The row judged against its case's own limit (:mod:`model.gap.selfcheck.budget`): the
    paper-budget limit times the case's budget ratio (unknown without a ratio)."""
    if row.get("effect") in (None, "none") or row.get("limit_factor") is None:
        return row
    ratio = ratios.get(int(row["case"]))
    lim = None if ratio is None else row["limit_factor"] * ratio
    return {**row, "paper_limit_factor": row["limit_factor"], "limit_factor": lim,
            "limit_source": f"{row['limit_source']} x the case's budget",
            "above_limit": _above(row.get("magnitude"), lim)}


def summarise_matrix(rows, limits: dict | None = None, ratios: dict | None = None) -> dict:
    """{"overall": numbers, "strata": {stratum: [{"bin", numbers...}]}, "limit_sources"}:
    numbers as :func:`_stats` (top-1 with the right location on effects above the limit,
    false alarms on no-effect cases, median closure, counts, errors). ``limits``: judge
    every row against these detection limits (default: as each row was run); ``ratios``
    ({case: budget ratio}, :func:`model.gap.selfcheck.budget.budget_ratios`): against each case's
    own limit, those limits times its ratio."""
    if limits is not None:
        rows = [with_limits(r, limits) for r in rows]
    if ratios is not None:
        rows = [with_budget(r, ratios) for r in rows]
    strata = {}
    for name, edges in STRATA.items():
        groups: dict = {}
        for r in rows:
            label = r.get(name) if edges is None else _bin_label(r.get(name), edges)
            if label is not None:
                groups.setdefault(label, []).append(r)
        order = sorted(groups) if edges is None else [
            b for b in _bin_labels(edges) if b in groups]
        strata[name] = [{"bin": g, **_stats(groups[g])} for g in order]
    sources = sorted({r["limit_source"] for r in rows if r.get("limit_source")})
    return {"overall": _stats(rows), "strata": strata, "limit_sources": sources}


def _pct(x) -> str:
    return "  n/a" if x is None else f"{100 * x:4.0f}%"


def format_matrix(summary: dict) -> str:
    """The printed form: the overall numbers, then one table per stratum."""
    o = summary["overall"]
    src = summary["limit_sources"]
    lines = [f"gap matrix: {o['cases']} cases, {o['errors']} failed, {o['invalid_truth']} left "
             f"out (the emulated truth diverged: a rig that falls over)",
             "detection limit: " + (
                 "measured (model/gap/data/detection_limits.json)" if all(
                     x.startswith("measured") for x in src) and src else
                 "the lower end of MAGNITUDES (no measured limit; run gap-benchmark "
                 "--detection --save-limits)" if src == ["lower end of MAGNITUDES"] else
                 ", ".join(src) or "n/a"),
             f"top-1 (effect and location) on effects above the limit: {_pct(o['top1_above'])}"
             f" of {o['effects_above']}; below it: {_pct(o['top1_below'])} of "
             f"{o['effects_below']}",
             f"  of those whose data demanded an effect (significant gap without it): "
             f"{_pct(o['top1_demanded'])} of {o['demanded_above']}; misses: "
             f"{o['missed_within_noise']} within the noise, {o['missed_unexplained']} "
             f"unexplained, {o['missed_other_effect']} another effect named",
             f"effects whose limit is not known (above the detection ladder, or no budget): "
             f"{o['limit_unknown']}, "
             f"top-1 {_pct(o['top1_limit_unknown'])}",
             "effects the baseline's own parameters reproduce exactly "
             f"(model.gap.pipeline.structural; no limit): {o['absorbed']}, verdict none or "
             f"the effect: {_pct(o['absorbed_ok'])}",
             f"false alarms on no-effect cases: {_pct(o['false_alarm_rate'])} of "
             f"{o['none_cases']}; median closure on effect cases: "
             + ("n/a" if o["median_closure_pct"] is None else f"{o['median_closure_pct']:.1f} %")]
    head = (f"  {'bin':32s} {'cases':>5s} {'>lim':>5s} {'top-1':>6s} {'<lim':>5s} {'top-1':>6s}"
            f" {'none':>5s} {'false':>6s} {'closure':>8s} {'failed':>6s}")
    for name, bins in summary["strata"].items():
        lines += ["", f"by {name}:", head]
        for b in bins:
            clo = "n/a" if b["median_closure_pct"] is None else f"{b['median_closure_pct']:.1f}"
            lines.append(f"  {str(b['bin']):32s} {b['cases']:5d} {b['effects_above']:5d} "
                         f"{_pct(b['top1_above']):>6s} {b['effects_below']:5d} "
                         f"{_pct(b['top1_below']):>6s} {b['none_cases']:5d} "
                         f"{_pct(b['false_alarm_rate']):>6s} {clo:>8s} {b['errors']:6d}")
    return "\n".join(lines)
