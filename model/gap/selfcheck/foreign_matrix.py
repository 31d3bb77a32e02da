"""The gap matrix on the foreign bench: the self-check whose truth is not ipwec's code.

Each case is emulated by :mod:`model.foreign` (an emulator written from the model contract
alone: its own equations, ``solve_ivp`` on the DAQ's held output, its own effect forms and
a sensor chain as benches have it), written as trial files (CSV with their sensor metadata)
and read back through :func:`model.data.trials.read_trial`, as a user's files would be,
then diagnosed from scratch (baseline identified on the three training trials). The
rig's constants are drawn off nominal by the foreign bench (the spring's peak torque
+-10 %, the belt's stiffness +-30 %): the peak torque is given to the diagnosis as a user
gives the measured curve of their spring; the rest it must identify or live with.

:func:`draw_foreign` lays out the strata, each configuration's cases in equal shares:

- ``kind``: ``none`` (a rig with no effect), ``single`` (one rig-side catalogue effect),
  ``sensor`` (one sensor-side entry: ``input_offset``, ``velocity_lag``, ``input_gain``,
  ``angle_offset``), ``two`` (two effects at once, at different keys), ``offgrid`` (one
  effect in a form off the catalogue's grid: Stribeck exponent 0.5-2, drag exponent
  1.5-2.5, cogging of odd order up to 47, backlash with a compliant damped contact) and
  ``outside`` (no effect, one baseline parameter drawn outside the prior's bounds);
- ``sensors``: ``spec`` (white noise, tachometers, fine encoders, 1 kHz) or ``bench``
  (:func:`model.foreign.draw_sensors`: 12-25 bit encoders, filtered-derivative or
  tachometer velocities, coloured torque noise with mains hum and a zero offset, clock
  jitter, 100-2000 Hz), alternating;
- the effect's size: log-uniform over its realistic range
  (:data:`model.gap.selfcheck.cases.MAGNITUDES`), and whether that is above the measured
  detection limit (:func:`model.gap.selfcheck.limits.limit_factor`);
- trial length: 120, 200 or 300 s.

Seeds: :data:`DEVELOPMENT_SEEDS` are the seeds rules may be tuned on; a report is run on
one seed drawn once and never tuned on (:data:`REPORT_SEED`), on the final code, from
scratch, by the command the docs print.
"""

from __future__ import annotations

import tempfile
import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ...core.configs import CONFIGS
from ...core.configs import MEASURED
from ...core.effects import CATALOGUE, Effect
from ...core.errors import ParameterError
from ...core.params import ParamSet, initial_params
from ...data.trials import read_trial
from ... import foreign
from ..pipeline.diagnosis import diagnose
from ..pipeline.held_out import held_out
from ...data.starts import with_start_window
from ..pipeline.hold import as_sampled
from ..pipeline.rules import GapRules
from ..pipeline.split import split_validation
from ..pipeline.key import Key
from ..pipeline.structural import EXACT, equivalent_keys
from .cases import MAGNITUDES, SHAPE_PARAMS, size_range
from .foreign_budget import foreign_budget
from .limits import detection_limits, limit_factor
from .runs import run_jobs

__all__ = ["ForeignCase", "draw_foreign", "run_foreign_case", "run_foreign_matrix",
           "summarise_foreign", "format_foreign", "KINDS", "DEVELOPMENT_SEEDS", "REPORT_SEED"]

#: seeds the rules may be tuned on (and were: development runs)
DEVELOPMENT_SEEDS = (101, 102, 103, 104, 105)
#: the report seed, drawn once (``numpy.random.default_rng(20261224).integers(10**6)``, the
#: date it was drawn) and never run while the rules changed
REPORT_SEED = 94030
#: the kinds and their shares of each configuration's cases
KINDS = {"none": 0.25, "single": 0.25, "sensor": 0.15, "two": 0.15, "offgrid": 0.12,
         "outside": 0.08}
DURATIONS = (120.0, 200.0, 300.0)
_SENSOR_KEYS = ("input_offset", "velocity_lag", "input_gain", "angle_offset")
_OFFGRID = ("quadratic_drag", "stribeck_friction", "cogging_torque", "backlash")


@dataclass(frozen=True)
class ForeignCase:
    """One cell: its truth's effects as the foreign emulator's dicts (see
    :mod:`model.foreign.effects`), its sensors' kind, its trial length."""

    case: int
    seed: int
    config: str
    kind: str
    sensors: str  # "spec" | "bench"
    duration_s: float
    effects: tuple = field(default=())  # foreign effect dicts
    magnitudes: tuple = field(default=())  # x the lower end of each effect's range

    def keys(self) -> list[Key]:
        return [Key(e["effect"], e["location"]) for e in self.effects]


def _keys_of(config: str, kinds) -> list[Key]:
    locs = {"swing": ("swing", "tau_swing"), "pendulum": ("pendulum", "tau_gen"),
            "system": ("swing", "pendulum", "tau_swing", "tau_gen")}[config]
    return [k for k in MAGNITUDES if k.location in locs and k.effect in kinds
            and k.effect in CATALOGUE]


def _effect(rng, key: Key, rig: dict, offgrid: bool) -> tuple[dict, float]:
    """A foreign effect dict at ``key``, sized log-uniform over its range, and its size as
    x the lower end of that range."""
    lo, hi = size_range(key)
    size = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
    params = {}
    for p, spec in MAGNITUDES[key].items():
        if spec == "even 6-24":
            params[p] = float(2 * rng.integers(3, 13))
        elif p in SHAPE_PARAMS:
            params[p] = float(np.exp(rng.uniform(np.log(spec[0]), np.log(spec[1]))))
        elif spec[0] == "mu":  # a Stribeck excess in units of the joint's Coulomb level
            mu = rig["mu_2"] if key.location == "pendulum" else rig["mu_1"]
            params[p] = size * mu
        else:
            params[p] = size
    form = {}
    if offgrid:
        if key.effect == "quadratic_drag":
            form["p"] = float(rng.uniform(1.5, 2.5))
        elif key.effect == "stribeck_friction":
            form["p"] = float(rng.uniform(0.5, 2.0))
        elif key.effect == "cogging_torque":
            params["n"] = float(2 * rng.integers(2, 24) + 1)
        elif key.effect == "backlash":
            form["k_contact"] = float(np.exp(rng.uniform(np.log(300.0), np.log(3000.0))))
            form["c_contact"] = float(rng.uniform(0.5, 5.0))
    out = {"effect": key.effect, "location": key.location, "params": params}
    if form:
        out["form"] = form
    return out, round(size / lo, 5)


def _kind_list(rng, n: int) -> list[str]:
    counts = {k: int(round(share * n)) for k, share in KINDS.items()}
    counts["none"] += n - sum(counts.values())
    kinds = [k for k, c in counts.items() for _ in range(max(c, 0))][:n]
    return [kinds[i] for i in rng.permutation(len(kinds))]


def draw_foreign(cases: int, seed: int) -> list[ForeignCase]:
    """The stratified design of ``cases`` cases (the module docstring); the same seed gives
    the same design."""
    rng = np.random.default_rng(seed)
    configs = [CONFIGS[i % len(CONFIGS)] for i in range(cases)]
    out = []
    for config in CONFIGS:
        idx = [i for i, c in enumerate(configs) if c == config]
        for j, (i, kind) in enumerate(zip(idx, _kind_list(rng, len(idx)))):
            case_seed = int(seed) * 100_000 + i
            crng = np.random.default_rng(case_seed)
            rig = foreign.draw_rig(config, crng, within_bounds=kind != "outside")
            rig_side = {k.effect for k in MAGNITUDES if k.effect not in _SENSOR_KEYS}
            pool: set[str] | None = {"single": rig_side, "two": rig_side,
                                     "offgrid": set(_OFFGRID),
                                     "sensor": set(_SENSOR_KEYS)}.get(kind)
            effects, mags = [], []
            if pool:
                keys = _keys_of(config, pool)
                chosen = [keys[int(crng.integers(len(keys)))]] if keys else []
                if kind == "two" and len(keys) > 1:
                    rest = [k for k in keys if k != chosen[0]]
                    chosen.append(rest[int(crng.integers(len(rest)))])
                for key in chosen:
                    e, m = _effect(crng, key, rig, kind == "offgrid")
                    effects.append(e)
                    mags.append(m)
            out.append(ForeignCase(i, case_seed, config, kind, "spec" if j % 2 == 0 else "bench",
                                   DURATIONS[j % len(DURATIONS)], tuple(effects), tuple(mags)))
    return sorted(out, key=lambda c: c.case)


def _small_zero_drift(sensors):
    """The sensor chain with each torque column's zero offset kept under a tenth of the
    lower end of ``input_offset``'s realistic range there: a transducer's zero offset is
    that catalogue entry, which a case has only when its truth says so (a bench's sensors
    drew offsets of up to 3 x the white noise's sd, squarely inside the range, and every
    no-effect case with them had an input offset to find)."""
    cols = {}
    for col in ("tau_swing", "tau_gen"):
        cap = 0.1 * size_range(Key("input_offset", col))[0]
        ts = getattr(sensors, col)
        cols[col] = replace(ts, offset=float(np.clip(ts.offset, -cap, cap)))
    return replace(sensors, **cols)


def _trials(case: ForeignCase, folder: Path) -> tuple[dict, dict]:
    """The case's four trials, written as files and read back; and the truth (rig, sensors)."""
    rng = np.random.default_rng(case.seed + 1)
    rig = foreign.draw_rig(case.config, np.random.default_rng(case.seed),
                           within_bounds=case.kind != "outside")
    sensors = _small_zero_drift(foreign.draw_sensors(case.sensors, rng))
    kind = "band_noise" if case.config == "pendulum" and case.case % 2 else "multisine"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        recs = foreign.trial_set(case.config, rig, [dict(e) for e in case.effects], sensors,
                                 case.seed, duration=case.duration_s, kind=kind)
    trials = {}
    for name, rec in recs.items():
        path = rec.to_csv(folder / f"{name}.csv", state_sensors=True)
        trials[name] = read_trial(path, config=case.config)
    return trials, {"rig": rig, "sensors": sensors.to_dict(), "excitation": kind}


def run_foreign_case(case: ForeignCase, limits: dict | None = None,
                     budget: bool = False) -> dict:
    """Emulate, write, read and diagnose one case; its row (an error is recorded, not
    raised). ``budget``: also each effect's own limit, the measured one scaled by the
    case's design (:func:`~model.gap.selfcheck.foreign_budget.foreign_budget`)."""
    keys = case.keys()
    lims = [limit_factor(limits, case.config, k)[0] for k in keys]
    row = {"case": case.case, "seed": case.seed, "config": case.config, "kind": case.kind,
           "sensors": case.sensors, "duration_s": case.duration_s,
           "truth": [k.label for k in keys], "magnitudes": list(case.magnitudes),
           "above_limit": [None if lim is None else bool(m >= lim)
                           for m, lim in zip(case.magnitudes, lims)],
           "forms": [e.get("form") for e in case.effects]}
    t0 = time.perf_counter()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            trials, truth = _trials(case, Path(tmp))
        row["out_of_bounds"] = truth["rig"].get("out_of_bounds", [])
        t1 = time.perf_counter()
        # the rig's spring is measured on its own test stand: its peak torque is the
        # user's to set (a constant of the model, never estimated), as the rig has it
        initial = initial_params(case.config).replace(T_peak=truth["rig"]["T_peak"])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            doc = diagnose(case.config, [trials[k] for k in ("train_1", "train_2", "train_3")],
                           [trials["validation"]], seed=case.case, initial=initial).document
        row.update(_scored(doc, keys, case.config), diagnose_s=time.perf_counter() - t1,
                   error=None)
        row.update(_true_closure(case, trials["validation"], truth["rig"], doc))
        if budget:
            ratios = foreign_budget(case, _trials)
            own = [None if lim is None or r is None else lim * r for lim, r in zip(lims, ratios)]
            row.update(budget_ratio=ratios, own_limit=own,
                       above_own_limit=[None if o is None else bool(m >= o)
                                        for m, o in zip(case.magnitudes, own)])
    except Exception as exc:  # a long run records a failed case and goes on
        row.update(verdict=["error"], correct=False, error=f"{type(exc).__name__}: {exc}")
    row["elapsed_s"] = time.perf_counter() - t0
    return row


def _true_closure(case: ForeignCase, validation, rig: dict, doc: dict) -> dict:
    """The closure the truth itself makes on the case's report part, and whether the
    reported interval covers it: the rig's own parameters with its effects in the
    catalogue's forms (and the diagnosis's known sensor lags), scored by the same held-out
    figure (same split, reading of the torques, floor seed) against the same baseline.
    Only for rigs inside the prior whose effects all have the catalogue's form and were
    all named; else ``{}``."""
    held = doc.get("held_out") or {}
    interval = held.get("closure_interval_pct")
    if (case.kind not in ("single", "two", "sensor") or not case.effects or not interval
            or any(e.get("form") for e in case.effects)):
        return {}
    names = {(e["effect"], e["location"]) for e in doc["verdict"]["effects"]}
    if not all((e["effect"], e["location"]) in names for e in case.effects):
        return {}
    base = ParamSet.from_dict(doc["baseline"]["params"], config=case.config)
    lags = [e for e in base.effects if e.name == "velocity_lag"]
    true_effects = [Effect(e["effect"], e["location"], dict(e["params"])) for e in case.effects]
    values: dict[str, Any] = {n: float(rig[n]) for n in base.values if n in rig}
    try:
        truth = initial_params(case.config).replace(effects=lags + true_effects, **values)
    except ParameterError:  # a rig value the prior's bounds refuse
        return {}
    validation = with_start_window(validation)  # as the diagnosis reads its starts
    if (doc["baseline"].get("input_hold") or {}).get("reading") == "sampled":
        validation = as_sampled(validation)
    split = split_validation([validation], GapRules().report_share)
    channels = [c for c in MEASURED[case.config] if validation.has(c)]
    fig = held_out(case.config, split.report, channels, base, [("truth", truth)], case.case)
    if not fig or "closure_pct" not in fig:
        return {}
    lo, hi = interval
    return {"true_closure_pct": fig["closure_pct"],
            "interval_covers_truth": bool(lo <= fig["closure_pct"] <= hi)}


def _same(config: str, found: Key, truth: Key) -> bool:
    """The entry named is the truth or one exactly equivalent to it in this configuration
    (:func:`model.gap.pipeline.structural.equivalent_keys`)."""
    return found == truth or found in equivalent_keys(config, truth)


def _scored(doc: dict, keys: list[Key], config: str) -> dict:
    v = doc["verdict"]
    found = [Key(e["effect"], e["location"]) for e in v["effects"]]
    held = doc.get("held_out") or {}
    label = [k.label for k in found] or [v["effect"]]
    # a found force that beat the catalogue on the report part names its closest entry
    closest = [Key.parse(x) for x in v.get("closest") or []]
    # an entry the baseline's own parameters reproduce exactly: no data can show it
    absorbed = [k for k in keys if (config, k.effect, k.location) in EXACT]
    shown = [k for k in keys if k not in absorbed]
    if not shown:
        correct = v["effect"] == "none" or any(_same(config, f, k) for f in found for k in keys)
    elif len(shown) == 1:
        first = found[:1] or closest[:1]
        correct = bool(first) and _same(config, first[0], shown[0])
    else:
        correct = all(any(_same(config, f, k) for f in found) for k in shown)
    return {"verdict": label, "confidence": v.get("confidence"), "correct": bool(correct),
            "absorbed": [k.label for k in absorbed],
            "closest": [k.label for k in closest],
            "found_force": (v.get("discovery") or {}).get("formula"),
            "first_right": bool(keys and found and found[0] in keys),
            "named": sum(k in found for k in keys),
            "closure_pct": held.get("closure_pct", doc["shrink"]["closure_pct"]),
            "closure_interval_pct": held.get("closure_interval_pct"),
            "selection_closure_pct": doc["shrink"]["closure_pct"],
            "bounds_widened": [r["parameter"] for r in doc["baseline"].get("bounds_widened", [])],
            "floor_methods": held.get("floor_methods"),
            "residual_to_floor": doc["shrink"]["residual_to_floor"],
            "discovery": bool(doc.get("discovery")),
            "timings": doc.get("timings"),
            "trail": [t.get("step") for t in doc.get("trail", [])]}


def run_foreign_matrix(cases: int, seed: int, *, workers: int = 1, executor=None,
                       progress=None, out=None, budget: bool = False) -> dict:
    """Run the design of ``draw_foreign(cases, seed)``: {"cases", "seed", "rows",
    "summary"}; resumable through ``out`` (JSON lines), each case a task of ``executor``
    (or of ``workers`` local processes), as :func:`model.gap.selfcheck.matrix.run_matrix`;
    ``budget``: each effect case judged against its own limit too (:func:`run_foreign_case`)."""
    from functools import partial
    design = draw_foreign(cases, seed)
    runner = partial(run_foreign_case, limits=detection_limits(), budget=budget)
    rows = run_jobs(design, runner, key=lambda c: c.case,
                    design={"design": "foreign", "cases": int(cases), "seed": int(seed),
                            **({"budget": True} if budget else {})},
                    workers=workers, executor=executor, progress=progress, out=out)
    return {"cases": int(cases), "seed": int(seed), "rows": rows,
            "summary": summarise_foreign(rows)}


def _share(rows, pred) -> tuple[int, int]:
    return sum(1 for r in rows if pred(r)), len(rows)


def summarise_foreign(rows: list[dict]) -> dict:
    """The Done-when figures: top-1 with location on single effects above their limit,
    false alarms on no-effect rigs (by sensor kind), both named in two-effect cases,
    sensor entries, off-grid forms, rigs outside the prior, closure coverage; times."""
    ok = [r for r in rows if not r.get("error")]
    above = [r for r in ok if r["kind"] in ("single", "offgrid", "sensor")
             and all(a is not False for a in r["above_limit"]) and not r.get("absorbed")]
    none = [r for r in ok if r["kind"] in ("none", "outside")]
    own = [r for r in ok if r["kind"] in ("single", "offgrid", "sensor")
           and r.get("above_own_limit") and all(a is True for a in r["above_own_limit"])
           and not r.get("absorbed")]
    out: dict[str, object] = {
        "top1_above_limit": _share(above, lambda r: r["correct"]),
        "top1_above_own_limit": _share(own, lambda r: r["correct"]),
        "top1_single": _share([r for r in above if r["kind"] == "single"], lambda r: r["correct"]),
        "top1_offgrid": _share([r for r in above if r["kind"] == "offgrid"],
                               lambda r: r["correct"]),
        "top1_new_sensor_entries": _share(
            [r for r in above if r["truth"] and r["truth"][0].split("@")[0]
             in ("input_offset", "velocity_lag")], lambda r: r["correct"]),
        "false_alarms": _share(none, lambda r: not r["correct"]),
        "false_alarms_bench_sensors": _share([r for r in none if r["sensors"] == "bench"],
                                             lambda r: not r["correct"]),
        "false_alarms_outside_prior": _share([r for r in none if r["kind"] == "outside"],
                                             lambda r: not r["correct"]),
        "both_named_two_effects": _share([r for r in ok if r["kind"] == "two"],
                                         lambda r: r["correct"]),
        "absorbed_named_or_none": _share([r for r in ok if r.get("absorbed")],
                                         lambda r: r["correct"]),
        "interval_covers_true_closure": _share(
            [r for r in ok if r.get("interval_covers_truth") is not None],
            lambda r: r["interval_covers_truth"]),
        "errors": _share(rows, lambda r: bool(r.get("error"))),
    }
    for config in CONFIGS:
        t = sorted(r["diagnose_s"] for r in ok if r["config"] == config and r.get("diagnose_s"))
        out[f"median_s_{config}"] = float(np.median(t)) if t else None
        out[f"max_s_{config}"] = float(max(t)) if t else None
        out[f"max_over_median_{config}"] = float(max(t) / np.median(t)) if t else None
    return out


def format_foreign(summary: dict) -> str:
    """The summary as the table the docs and closing notes print."""
    lines = [f"{'figure':34s} {'hits':>6s} {'of':>5s} {'share':>7s}"]
    for k, v in summary.items():
        if isinstance(v, tuple) or isinstance(v, list):
            hits, n = v
            share = f"{100.0 * hits / n:6.1f}%" if n else "     -"
            lines.append(f"{k:34s} {hits:6d} {n:5d} {share:>7s}")
    for k, v in summary.items():
        if not isinstance(v, (tuple, list)):
            unit = "x" if k.startswith("max_over") else "s"
            lines.append(f"{k:34s} {'-' if v is None else f'{v:.1f} {unit}':>20s}")
    return "\n".join(lines)
