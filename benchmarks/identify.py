"""Identification benchmark (issue 3). Run: python benchmarks/identify.py [--config C] [--quick]

Emulates the paper's protocol (``pendulum``: 3 x 600 s training noise trials; ``system``:
3 x 750 s multisine trials; ``swing`` likewise 3 x 750 s) at 1 kHz with the default
parameters as the truth, identifies from the paper's initial values, and prints wall time,
iterations, simulations run and the largest relative error of the identifiable parameters
and combinations. The baseline in the same run is the error of the starting point (the
paper's initial values), so the ratio says how much identification improved on it.
"""

from __future__ import annotations

import argparse
import time

import model
from model.data.bench import bench_trials
from model.identification.fit import combination_values, identify


def run(config: str, duration: float | None) -> dict:
    truth = model.default_params(config)
    t0 = time.perf_counter()
    trials = bench_trials(config, truth, seed=7, duration=duration)
    t_bench = time.perf_counter() - t0
    train = [trials[k] for k in ("train_1", "train_2", "train_3")]
    res = identify(config, train)
    errs = {n: abs(res.params[n] / truth[n] - 1) for n in res.free
            if res.identifiable.get(n) and truth[n] != 0}
    true_c = combination_values(config, truth.values)
    errs.update({c: abs(v["estimate"] / true_c[c] - 1) for c, v in res.combinations.items()
                 if v["identifiable"]})
    init_errs = {n: abs(res.initial[n] / truth[n] - 1) for n in errs if n in truth.values}
    init_c = combination_values(config, res.initial.values)
    init_errs.update({c: abs(init_c[c] / true_c[c] - 1) for c in errs if c in true_c})
    worst = max(errs, key=errs.get)
    worst0 = max(init_errs.values())
    inside = all(res.ci95[n][0] <= truth[n] <= res.ci95[n][1] for n in errs if n in res.ci95)
    n = train[0].n
    print(f"{config}: 3 x {n / 1000:.0f} s at 1 kHz: wall {res.elapsed_s:.1f} s "
          f"(emulating the trials {t_bench:.1f} s), iterations {res.iterations}, simulations "
          f"{res.simulations}, method {res.method}")
    print(f"  largest relative error of the identifiable parameters/combinations: "
          f"{100 * errs[worst]:.3f} % ({worst}); starting point {100 * worst0:.1f} % "
          f"(improvement {worst0 / max(errs[worst], 1e-12):.0f}x); truth inside every 95 % "
          f"interval: {inside}")
    not_id = [n for n in res.free if not res.identifiable.get(n)]
    held = [n for n in res.params.names if n not in res.free]
    print(f"  flagged as not identifiable: {', '.join(not_id) or 'none'}; held (not "
          f"estimated): {', '.join(held) or 'none'}")
    return {"config": config, "wall_s": res.elapsed_s, "worst": errs[worst]}


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--config", choices=model.CONFIGS, action="append")
    ap.add_argument("--quick", action="store_true", help="60 s trials")
    args = ap.parse_args()
    for config in args.config or ["pendulum", "system"]:
        run(config, 60.0 if args.quick else None)


if __name__ == "__main__":
    main()
