"""Sweep benchmark (issue 5). Run: python benchmarks/sweep.py [--n 20] [--config C]

Times an n x n sweep (both models to steady state) of each configuration with the default
parameters and grids (sine on tau_swing for swing and system, tau_gen for pendulum), using
all cores. The baseline in the same run is the same sweep without Newton shooting, i.e.
steady state reached by simulating until two successive periods agree (tol 1e-3), the
plain way. Prints both times, the ratio, the largest map difference between the two, and
where each map's RMSE and THD peak.
"""

from __future__ import annotations

import argparse

import numpy as np

import model
from model.analysis.sweep import DEFAULT_GRID, DEFAULT_INPUT, sweep


def run(config: str, n: int) -> None:
    p = model.default_params(config)
    inp = DEFAULT_INPUT[config]
    (a0, a1), (f0, f1) = DEFAULT_GRID[inp]
    amps, freqs = np.linspace(a0, a1, n), np.linspace(f0, f1, n)
    sweep(config, p, amps[:1], freqs[:1])  # compile outside the timing
    fast = sweep(config, p, amps, freqs)
    base = sweep(config, p, amps, freqs, shoot=False)
    ch0 = model.MEASURED[config][0]
    diff = np.nanmax(np.abs(fast.rmse[ch0] - base.rmse[ch0]) /
                     np.maximum(np.abs(fast.rmse[ch0]), 1e-12))
    print(f"{config}: {n} x {n} sweep on {inp} ({a0:g}-{a1:g} N m, {f0:g}-{f1:g} Hz), both "
          f"models to steady state: {fast.elapsed_s:.2f} s ({fast.info['simulations']} runs, "
          f"steady at {int(fast.steady.sum())}/{n * n}); baseline without shooting "
          f"{base.elapsed_s:.2f} s (steady at {int(base.steady.sum())}/{n * n}); ratio "
          f"{base.elapsed_s / fast.elapsed_s:.1f}x; largest relative RMSE difference "
          f"{diff:.2g} ({ch0})")
    for ch in fast.channels:
        unit = "deg" if ch.startswith("theta") else "deg/s"
        i, j = np.unravel_index(np.nanargmax(fast.rmse[ch]), fast.rmse[ch].shape)
        k, m = np.unravel_index(np.nanargmax(fast.thd[ch]), fast.thd[ch].shape)
        print(f"  {ch:12s} RMSE peaks at {fast.rmse[ch][i, j]:.3g} {unit} "
              f"(A {amps[i]:.3g} N m, f {freqs[j]:.3g} Hz); THD peaks at "
              f"{fast.thd[ch][k, m]:.3g} % (A {amps[k]:.3g} N m, f {freqs[m]:.3g} Hz)")
    if fast.flags:
        print(f"  {len(fast.flags)} flagged points, e.g. {fast.flags[0]}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--config", action="append", choices=model.CONFIGS)
    args = ap.parse_args()
    for cfg in args.config or ["pendulum", "swing", "system"]:
        run(cfg, args.n)


if __name__ == "__main__":
    main()
