"""A blinded self-check of the gap diagnosis: hidden cases from the bench emulator.

Each case draws true parameters around the defaults (each estimable physical parameter
times U(0.92, 1.08), inside its bounds), then no effect, one effect or two effects of the
catalogue at a random location with a realistic magnitude (:data:`MAGNITUDES`), emulates the
protocol's trials, and runs :func:`model.gap.diagnose` on them without telling it anything.
The case mix is one no-effect case in four, one two-effect case in eight, the rest single.

:func:`run_jobs` (:mod:`model.gap.selfcheck.runs`, re-exported here) runs independent cases, each a
task of the project's executor (this process, local processes or a Dask cluster), appending
each finished row to a JSON-lines file so that a long run survives interruption and
resumes; the matrix and the detection ladder use it.

:func:`draw_case` draws from the rig-side entries of :data:`MAGNITUDES` by default (the
pool the recorded benchmarks used: the same seed gives the same case); ``pool`` widens it
to the sensor-side entries (:data:`ALL_KEYS`), ``effect`` fixes the effect, ``magnitude``
multiplies every size parameter (not the shape parameters, :data:`SHAPE_PARAMS`) and
``spread=False`` puts the size parameters at the lower end of their range (times
``magnitude``) instead of drawing them inside it, for the matrix and the detection ladder
(:mod:`model.gap.selfcheck.matrix`, :mod:`model.gap.selfcheck.detection`). Every signed
catalogue parameter (``positive`` entry None) gets a random sign.
"""

from __future__ import annotations

import time
from collections import Counter
from typing import Any, Callable

import numpy as np

from ...data.bench import bench_trials
from ...core.effects import CATALOGUE, Effect, locations_in
from ...core.errors import ConfigError
from ..pipeline.diagnosis import diagnose
from ...core.params import default_params, param_specs
from .runs import read_rows, run_adaptive, run_jobs

__all__ = ["MAGNITUDES", "RIG_KEYS", "ALL_KEYS", "SHAPE_PARAMS", "draw_case", "size_range",
           "run_benchmark", "format_benchmark", "run_jobs", "run_adaptive", "read_rows"]

#: realistic ranges (SI) of each effect's parameters, drawn log-uniform (a random sign for
#: every signed catalogue parameter); "mu" scales a Stribeck excess by that joint's Coulomb
#: level
MAGNITUDES: dict[tuple[str, str], dict[str, Any]] = {
    ("quadratic_drag", "pendulum"): {"c_q": (0.05, 0.3)},
    ("quadratic_drag", "swing"): {"c_q": (0.15, 0.8)},
    ("stribeck_friction", "pendulum"): {"d_mu": ("mu", 0.6, 1.5), "v_s": (0.02, 0.2)},
    ("stribeck_friction", "swing"): {"d_mu": ("mu", 0.6, 1.5), "v_s": (0.02, 0.2)},
    ("backlash", "pendulum"): {"delta": (0.006, 0.03)},
    ("spring_stiffness", "pendulum"): {"k_3": (2.0, 8.0)},
    ("input_delay", "tau_swing"): {"d": (0.008, 0.04)},
    ("input_delay", "tau_gen"): {"d": (0.008, 0.04)},
    ("cogging_torque", "pendulum"): {"A": (0.03, 0.15), "n": "even 6-24"},
    ("input_gain", "tau_swing"): {"g": (0.02, 0.08)},
    ("input_gain", "tau_gen"): {"g": (0.02, 0.08)},
    ("angle_offset", "swing"): {"theta_0": (0.005, 0.03)},
    ("angle_offset", "pendulum"): {"theta_0": (0.005, 0.03)},
}
#: parameters that set an effect's shape, not its size: ``magnitude`` leaves them alone
SHAPE_PARAMS = frozenset({"v_s", "n"})
_SENSOR_SIDE = frozenset({"input_gain", "angle_offset"})
#: draw_case's default pool: the rig-side entries, the pool of the recorded benchmarks
RIG_KEYS = tuple(k for k in MAGNITUDES if k[0] not in _SENSOR_SIDE)
#: every entry, the sensor-side ones included
ALL_KEYS = tuple(MAGNITUDES)

_MU = {"pendulum": "mu_2", "swing": "mu_1"}
_STRUCTURAL = {"m_1", "m_2", "m_tot", "L_y", "L_x", "r_y", "r_x", "r_2", "theta_s"}


def _signed(name: str, param: str) -> bool:
    """Whether the catalogue leaves this parameter's sign free (``positive`` entry None)."""
    spec = CATALOGUE[name]
    return spec.positive[spec.params.index(param)] is None


def size_range(key) -> tuple[float, float]:
    """(lower, upper) end of the range of the effect's size parameter (its first
    non-shape parameter; a Stribeck excess in units of that joint's Coulomb level)."""
    for p, spec in MAGNITUDES[tuple(key)].items():
        if p not in SHAPE_PARAMS:
            return (spec[1], spec[2]) if spec[0] == "mu" else (spec[0], spec[1])
    raise KeyError(f"{key} has no size parameter")


def _draw_effect(rng, config, key, truth, magnitude=1.0, spread=True):
    name, loc = key
    params = {}
    for p, spec in MAGNITUDES[key].items():
        size = p not in SHAPE_PARAMS
        if spec == "even 6-24":
            params[p] = float(2 * rng.integers(3, 13))
        elif spec[0] == "mu":
            mu_name = _MU[loc] if _MU[loc] in truth.values else "mu_1"
            share = rng.uniform(spec[1], spec[2]) if spread else spec[1]
            params[p] = float(truth[mu_name] * share) * (magnitude if size else 1.0)
        else:
            v = float(np.exp(rng.uniform(np.log(spec[0]), np.log(spec[1]))))
            if size:
                v = (v if spread else float(spec[0])) * magnitude
            if _signed(name, p) and rng.random() < 0.5:
                v = -v
            params[p] = v
    return Effect(name, loc, params)


def _perturbed_truth(rng, config):
    """The defaults with each estimable physical parameter x U(0.92, 1.08), in bounds."""
    base = default_params(config)
    specs = {s.name: s for s in param_specs(config)}
    changes = {}
    for n in base.names:
        if n in _STRUCTURAL or specs[n].constant:
            continue
        lo, hi = base.bounds[n]
        changes[n] = float(min(max(base[n] * rng.uniform(0.92, 1.08), lo), hi))
    return base.replace(**changes)


def draw_case(config: str, seed: int, kind: str | None = None, *, magnitude: float = 1.0,
              spread: bool = True, effect: tuple[str, str] | None = None,
              pool=None) -> dict:
    """One hidden case: {"truth": ParamSet, "effects": [Effect], "kind", "seed",
    "magnitude"}.

    ``kind``: none/single/two (default drawn); ``effect``: the (effect, location) of the
    (first) effect (default drawn from ``pool``, default :data:`RIG_KEYS`); ``magnitude``
    multiplies each size parameter; ``spread=False``: size parameters at the lower end of
    their range (times ``magnitude``) rather than drawn log-uniform inside it.
    """
    if not (np.isfinite(magnitude) and magnitude > 0):
        raise ConfigError(f"magnitude must be a positive factor, got {magnitude!r}")
    if effect is not None and tuple(effect) not in MAGNITUDES:
        raise ConfigError(f"no magnitude range for effect {effect!r}; known: "
                          + ", ".join(f"{a}@{b}" for a, b in MAGNITUDES))
    if effect is not None and kind == "none":
        raise ConfigError("a 'none' case cannot have an effect")
    rng = np.random.default_rng(seed)
    truth = _perturbed_truth(rng, config)
    if kind is None and effect is not None:
        kind = "single"
    if kind is None:
        u = rng.random()
        kind = "none" if u < 0.25 else ("two" if u < 0.375 else "single")
    locs = set(locations_in(config))
    keys = [k for k in (RIG_KEYS if pool is None else pool)
            if k[1] in locs and k[0] in CATALOGUE]
    effects = []
    if kind != "none":
        first = tuple(effect) if effect is not None else keys[rng.integers(len(keys))]
        if first[1] not in locs:
            raise ConfigError(f"{first[0]} at {first[1]} does not exist in config {config!r}")
        effects.append(_draw_effect(rng, config, first, truth, magnitude, spread))
        if kind == "two":
            rest = [k for k in keys if k != first]
            effects.append(_draw_effect(rng, config, rest[rng.integers(len(rest))], truth,
                                        magnitude, spread))
    return {"truth": truth.replace(effects=effects), "effects": effects, "kind": kind,
            "seed": seed, "magnitude": magnitude}


def run_benchmark(config: str, cases: int, seed: int, *, duration: float | None = None,
                  progress: Callable[[str], None] | None = None) -> dict:
    """Run ``cases`` hidden cases; returns per-case rows and the summary numbers."""
    rows = []
    for i in range(cases):
        case = draw_case(config, seed * 1000 + i)
        trials = bench_trials(config, case["truth"], seed=seed * 1000 + i, duration=duration)
        t0 = time.perf_counter()
        rep = diagnose(config, [trials[k] for k in ("train_1", "train_2", "train_3")],
                       [trials["validation"]], seed=i).document
        elapsed = time.perf_counter() - t0
        v = rep["verdict"]
        truth_keys = [(e.name, e.location) for e in case["effects"]]
        found = [(e["effect"], e["location"]) for e in v["effects"]]
        row = {"case": i, "kind": case["kind"],
               "truth": [f"{e.name}@{e.location}" for e in case["effects"]] or ["none"],
               "truth_params": [e.label for e in case["effects"]],
               "verdict": [f"{a}@{b}" for a, b in found] or [v["effect"]],
               "confidence": v["confidence"], "closure_pct": rep["shrink"]["closure_pct"],
               "elapsed_s": elapsed,
               "top1_effect": bool(truth_keys and found and found[0][0] in
                                   {k[0] for k in truth_keys}),
               "top1_location": bool(truth_keys and found and found[0] in truth_keys),
               "all_found": bool(truth_keys) and set(truth_keys) <= set(found),
               "none_ok": (not truth_keys) and v["effect"] == "none"}
        # the baseline method in the same run: the fast screen alone, its best candidate
        scr = [c for c in rep["candidates"] if c["sign_ok"] and
               c["screen_dbic"] > rep["decision"]["screen_dbic"]]
        scr_top = max(scr, key=lambda c: c["screen_explained"]) if scr else None
        row["screen_top1"] = ("none" if scr_top is None
                              else f"{scr_top['effect']}@{scr_top['location']}")
        row["screen_right"] = (scr_top is not None and (scr_top["effect"], scr_top["location"])
                               in truth_keys) if truth_keys else scr_top is None
        row["baseline_s"] = rep["timings"]["baseline_s"]
        rows.append(row)
        if progress is not None:
            progress(_row_line(row))
    return {"config": config, "cases": rows, "summary": _summary(rows)}


def _row_line(r) -> str:
    return (f"case {r['case']:3d} {r['kind']:6s} truth {'+'.join(r['truth']):45s} verdict "
            f"{'+'.join(r['verdict']):45s} conf {r['confidence']:.2f} closure "
            f"{r['closure_pct']:6.1f} % {r['elapsed_s']:6.1f} s")


def _summary(rows) -> dict:
    single = [r for r in rows if r["kind"] == "single"]
    none = [r for r in rows if r["kind"] == "none"]
    two = [r for r in rows if r["kind"] == "two"]
    right = [r for r in single if r["top1_effect"]]
    with_effect = [r for r in rows if r["kind"] != "none"]
    times = [r["elapsed_s"] for r in rows]

    def frac(a, b):
        return float(len(a) / len(b)) if b else None

    return {
        "single_cases": len(single), "none_cases": len(none), "two_cases": len(two),
        "top1_accuracy": frac(right, single),
        "location_right_when_effect_right": frac([r for r in right if r["top1_location"]], right),
        "none_accuracy": frac([r for r in none if r["none_ok"]], none),
        "false_alarms": len([r for r in none if not r["none_ok"]]),
        "two_effects_both_found": frac([r for r in two if r["all_found"]], two),
        "median_closure_pct": float(np.median([r["closure_pct"] for r in with_effect]))
        if with_effect else None,
        "screen_only_top1_accuracy": frac([r for r in single if r["screen_right"]], single),
        "screen_only_none_accuracy": frac([r for r in none if r["screen_right"]], none),
        "median_time_s": float(np.median(times)) if times else None,
        "median_baseline_s": float(np.median([r["baseline_s"] for r in rows])) if rows else None,
        "max_time_s": float(np.max(times)) if times else None,
        "confusion": _confusion(rows),
    }


def _confusion(rows) -> dict:
    """{truth label: {verdict label: count}}, first effects only (two-effect cases by pair)."""
    table: dict[str, Counter] = {}
    for r in rows:
        t = "+".join(sorted(r["truth"]))
        v = "+".join(sorted(r["verdict"]))
        table.setdefault(t, Counter())[v] += 1
    return {t: dict(c) for t, c in sorted(table.items())}


def format_benchmark(result: dict) -> str:
    """The printed form: the confusion table and the summary lines."""
    s = result["summary"]
    lines = [f"gap-benchmark {result['config']}: {len(result['cases'])} hidden cases",
             "confusion (truth -> verdicts):"]
    for t, row in s["confusion"].items():
        cells = ", ".join(f"{v} x{n}" for v, n in sorted(row.items(), key=lambda kv: -kv[1]))
        lines.append(f"  {t:50s} -> {cells}")

    def pct(x):
        return "n/a" if x is None else f"{100 * x:.1f} %"

    lines += [
        f"top-1 accuracy on single-effect cases: {pct(s['top1_accuracy'])} "
        f"({s['single_cases']} cases)",
        f"right location when the effect is right: {pct(s['location_right_when_effect_right'])}",
        f"'none' on no-effect cases: {pct(s['none_accuracy'])} ({s['none_cases']} cases, "
        f"{s['false_alarms']} false alarms)",
        f"both effects found on two-effect cases: {pct(s['two_effects_both_found'])} "
        f"({s['two_cases']} cases)",
        "median gap closure on effect cases: " + (
            "n/a" if s["median_closure_pct"] is None else f"{s['median_closure_pct']:.1f} %"),
        f"baseline method (the screen alone, no re-identification): top-1 "
        f"{pct(s['screen_only_top1_accuracy'])}, 'none' {pct(s['screen_only_none_accuracy'])}",
        f"time per case: median {s['median_time_s']:.1f} s, max {s['max_time_s']:.1f} s "
        f"(of which the baseline identification: median {s['median_baseline_s']:.1f} s)"
        if s["median_time_s"] is not None else "time per case: n/a",
    ]
    return "\n".join(lines)
