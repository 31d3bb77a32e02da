"""The discovery's self-check: hidden forces outside the catalogue (``gap-benchmark --outside``).

Each case adds to a perturbed truth one extra torque the catalogue does not name
(:data:`FORCES`): kinds from the discovery library and kinds the library does not hold
(``library=False`` in :mod:`model.core.terms`: a friction bump at one angle, a damping that
warms up in time, an angle-modulated damping), on both joints, in every configuration they
exist in, one of them drifting in time. Its size is a torque RMS along the truth's own
validation run, drawn log-uniform in the joint's range (:data:`TORQUE_RMS`), so that a kind's
coefficient means the same on every design. The case is diagnosed blind; a hit is a
discovery on the right joint whose term set closes at least :data:`HIT_CLOSURE` of the
validation gap.

Catalogue cases (:func:`model.gap.selfcheck.cases.draw_case`) are diagnosed twice, with
discovery forced on (``discover="always"``: it runs even where ``auto`` would not) and off
(``"never"``), the baseline in the same run: their verdicts must not change.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ...core.errors import ConfigError
from ...core.terms import KINDS, Term
from ...data.bench import bench_trials
from ...data.evaluate import simulate_trial
from ...sim.term_series import term_series
from ..pipeline.diagnosis import diagnose
from ..pipeline.key import Key
from ..pipeline.rules import GapRules
from .cases import draw_case, perturbed_truth
from .runs import run_jobs

__all__ = ["FORCES", "TORQUE_RMS", "HIT_CLOSURE", "OutsideCase", "draw_outside", "run_outside",
           "summarise_outside", "format_outside"]

#: name -> (term kind, joint, configurations, sign of the coefficient)
FORCES = {
    "load_coulomb": ("abs_tau_s_coulomb", "pendulum", ("pendulum", "system"), -1.0),
    "deflection_damping": ("theta2_omega", "swing", ("swing", "system"), -1.0),
    "friction_drift": ("t_coulomb", "swing", ("swing", "system"), -1.0),
    "coupling": ("other_omega", "pendulum", ("system",), 1.0),
    "friction_bump": ("bump_coulomb", "pendulum", ("pendulum",), -1.0),
    "friction_bump_swing": ("bump_coulomb", "swing", ("swing",), -1.0),
    "damping_warmup": ("warmup_omega", "pendulum", ("pendulum", "system"), -1.0),
    "angle_damping": ("cos_theta_omega", "pendulum", ("pendulum",), -1.0),
}
#: joint -> (low, high) torque RMS of a hidden force (N m) along the validation run
TORQUE_RMS = {"pendulum": (0.02, 0.12), "swing": (0.01, 0.05)}
#: a discovery counts when it closes at least this share of the gap on the right joint
HIT_CLOSURE = 0.7
#: trial length of the cases (s): the paper's protocol at a third of its length
DURATION = 300.0


@dataclass(frozen=True)
class OutsideCase:
    case: int
    seed: int
    config: str
    force: str | None  # None: a catalogue case (diagnosed with and without discovery)
    torque_rms: float = 0.0


def draw_outside(cases: int, seed: int, catalogue: int = 0) -> list[OutsideCase]:
    if cases < 0 or catalogue < 0 or cases + catalogue < 1:
        raise ConfigError(f"an outside run needs cases >= 0 and catalogue >= 0, at least one "
                          f"in all; got {cases} and {catalogue}")
    """``cases`` out-of-catalogue cases cycling over every (force, configuration), sizes
    log-uniform, then ``catalogue`` catalogue cases over the three configurations."""
    rng = np.random.default_rng(seed)
    combos = [(f, c) for f, (_, _, cfgs, _) in FORCES.items() for c in cfgs]
    order = rng.permutation(len(combos))
    out = []
    for i in range(cases):
        force, config = combos[order[i % len(combos)]]
        lo, hi = TORQUE_RMS[FORCES[force][1]]
        size = float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
        out.append(OutsideCase(i, seed * 1000 + i, config, force, size))
    for j in range(catalogue):
        config = ("pendulum", "system", "swing")[j % 3]
        out.append(OutsideCase(cases + j, seed * 1000 + cases + j, config, None))
    return out


def hidden_truth(case: OutsideCase):
    """The case's truth (perturbed defaults plus the hidden force) and its Term."""
    assert case.force is not None  # a case with a hidden force
    kind, joint, _, sign = FORCES[case.force]
    truth = perturbed_truth(np.random.default_rng(case.seed), case.config)
    plain = bench_trials(case.config, truth, seed=case.seed, duration=DURATION)["validation"]
    sim = simulate_trial(plain, case.config, truth)
    basis = term_series(case.config, truth, joint, kind, sim.outputs,
                        tau_swing=plain.get("tau_swing"), tau_gen=plain.get("tau_gen"))
    rms = float(np.sqrt(np.mean(basis ** 2)))
    term = Term(joint, kind, sign * case.torque_rms / rms)
    return truth.replace(terms=[term]), term


def _diagnose(config, trials, seed, rules=None):
    t0 = time.perf_counter()
    rep = diagnose(config, [trials[k] for k in ("train_1", "train_2", "train_3")],
                   [trials["validation"]], seed=seed, rules=rules).document
    return rep, time.perf_counter() - t0


def _verdict(rep) -> list[str]:
    v = rep["verdict"]
    return [Key(e["effect"], e["location"]).label for e in v["effects"]] or [v["effect"]]


def run_case(case: OutsideCase) -> dict:
    """One case's row (see the module docstring); a case that fails is a row with its
    error, not a lost run."""
    try:
        return _case_row(case)
    except Exception as exc:  # noqa: BLE001 - recorded in the row, the run goes on
        return {"case": case.case, "config": case.config, "force": case.force,
                "error": f"{type(exc).__name__}: {exc}"}


def _case_row(case: OutsideCase) -> dict:
    if case.force is None:
        return _catalogue_row(case)
    truth, term = hidden_truth(case)
    trials = bench_trials(case.config, truth, seed=case.seed, duration=DURATION)
    rep, elapsed = _diagnose(case.config, trials, case.case)
    d = rep.get("discovery") or {}
    found = bool(d.get("found"))
    best = d if found else (d.get("best") or {})
    closure = d.get("closure_pct") if found else None
    right = found and d["joint"] == term.joint
    return {"case": case.case, "config": case.config, "force": case.force, "joint": term.joint,
            "kind": term.kind, "library": KINDS[term.kind].library,
            "coefficient": term.coefficient, "torque_rms": case.torque_rms,
            "verdict": _verdict(rep), "catalogue_closure_pct": rep["shrink"]["closure_pct"],
            "gap_significant": rep["shrink"]["gap_significant"],
            "discovery_ran": bool(d), "found": found,
            "found_joint": d.get("joint"),
            "found_terms": [t["kind"] for t in best.get("terms", [])],
            "formula": d.get("formula"), "closure_pct": closure,
            "closest_effect": (d.get("closest_effect") or {}).get("effect"),
            "right_joint": bool(right),
            "hit": bool(right and closure is not None and closure >= 100 * HIT_CLOSURE),
            "elapsed_s": elapsed, "discovery_s": rep["timings"].get("discovery_s")}


def _catalogue_row(case: OutsideCase) -> dict:
    drawn = draw_case(case.config, case.seed)
    trials = bench_trials(case.config, drawn["truth"], seed=case.seed, duration=DURATION)
    on, t_on = _diagnose(case.config, trials, case.case, GapRules(discover="always"))
    off, t_off = _diagnose(case.config, trials, case.case, GapRules(discover="never"))
    return {"case": case.case, "config": case.config, "force": None,
            "truth": [Key.of(e).label for e in drawn["effects"]] or ["none"],
            "verdict": _verdict(on), "verdict_without": _verdict(off),
            "same": _verdict(on) == _verdict(off)
            and on["shrink"]["closure_pct"] == off["shrink"]["closure_pct"],
            "discovery_ran": "discovery" in on,
            "discovery_found": bool((on.get("discovery") or {}).get("found")),
            "elapsed_s": t_on, "elapsed_without_s": t_off}


def run_outside(cases: int, seed: int, *, catalogue: int = 0, workers: int = 1,
                executor=None, progress: Callable[[dict], None] | None = None,
                out=None) -> dict:
    design = draw_outside(cases, seed, catalogue)
    rows = run_jobs(design, run_case, key=lambda c: c.case,
                    design={"design": "outside", "cases": int(cases), "seed": int(seed),
                            "catalogue": int(catalogue)},
                    workers=workers, executor=executor, progress=progress, out=out)
    return {"cases": cases, "seed": seed, "rows": rows, "summary": summarise_outside(rows)}


def _share(rows, key) -> tuple[int, int]:
    return sum(1 for r in rows if r[key]), len(rows)


def summarise_outside(rows) -> dict:
    hidden = [r for r in rows if r.get("force") is not None and "error" not in r]
    cat = [r for r in rows if r.get("force") is None and "error" not in r]
    by: dict[str, list[dict]] = {}
    for key in ("force", "config", "joint", "library"):
        for r in hidden:
            by.setdefault(f"{key}={r[key]}", []).append(r)
    closures = [r["closure_pct"] for r in hidden if r["hit"]]
    two = [r for r in hidden if r["config"] in ("pendulum", "system")]
    return {
        "hidden": len(hidden), "hits": _share(hidden, "hit"),
        "hits_pendulum_system": _share(two, "hit"),
        "hits_significant_gap": _share([r for r in hidden if r["gap_significant"]], "hit"),
        "at_most_3_terms": all(len(r["found_terms"]) <= 3 for r in hidden),
        "catalogue_named": sum(1 for r in hidden if not r["discovery_ran"]
                               and r["verdict"][0] not in ("none", "unexplained")),
        "no_gap": sum(1 for r in hidden if not r["gap_significant"]),
        "right_joint": _share(hidden, "right_joint"),
        "discovery_ran": _share(hidden, "discovery_ran"),
        "median_hit_closure_pct": float(np.median(closures)) if closures else None,
        "strata": {k: _share(v, "hit") for k, v in sorted(by.items())},
        "catalogue": len(cat), "catalogue_same": _share(cat, "same"),
        "catalogue_found": sum(1 for r in cat if r.get("discovery_found")),
        "catalogue_discovery_ran": _share(cat, "discovery_ran"),
        "median_discovery_s": float(np.median([r["discovery_s"] for r in hidden
                                               if r.get("discovery_s")] or [np.nan])),
    }


def format_outside(s: dict) -> str:
    def pct(pair):
        a, b = pair
        return f"{100.0 * a / b:5.1f} % of {b}" if b else "  n/a"

    lines = [] if not s["hidden"] else [f"out-of-catalogue cases: {s['hidden']}",
             f"  right joint and closure >= {100 * HIT_CLOSURE:.0f} %: {pct(s['hits'])}",
             f"    on pendulum and system: {pct(s['hits_pendulum_system'])}",
             f"    where the gap is significant: {pct(s['hits_significant_gap'])}",
             f"  no significant gap (the force below what the data show): {s['no_gap']}; "
             f"a catalogue effect accepted instead: {s['catalogue_named']}; every found "
             f"force at most 3 terms: {s['at_most_3_terms']}",
             f"  right joint: {pct(s['right_joint'])}; discovery ran: "
             f"{pct(s['discovery_ran'])}",
             f"  median closure of the hits: {s['median_hit_closure_pct']}",
             f"  median discovery time: {s['median_discovery_s']:.1f} s", "  by stratum:"]
    lines += [f"    {k:32s} {pct(v)}" for k, v in s["strata"].items()] if s["hidden"] else []
    lines.append(f"catalogue cases: {s['catalogue']}; verdict unchanged with discovery: "
                 f"{pct(s['catalogue_same'])}; discovery ran on "
                 f"{pct(s['catalogue_discovery_ran'])} and found a force on "
                 f"{s['catalogue_found']}")
    return "\n".join(lines)
