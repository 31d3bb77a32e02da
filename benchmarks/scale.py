"""Scale-out benchmark (issue 8). Run: python benchmarks/scale.py [--n 40]

Times one n x n ``pendulum`` sweep (generator torque 0.05-1 N m, 0.1-1.5 Hz, both models to
steady state) on the local executor (the baseline: this process, numba threads on every
core) and on a ``distributed.LocalCluster`` with 1 and 2 worker processes (one task thread
each; each worker's numba threads get an equal share of the cores). Each cluster is warmed
up first (loading the compiled simulator in its workers) and the warm-up is reported apart.
Prints the times, the speed-ups against the local executor and whether every grid point
agrees exactly.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from distributed import LocalCluster

import model
from model.runtime.executor import DaskExecutor, LocalExecutor
from model.analysis.sweep import sweep


def _same(a, b) -> bool:
    return all(np.array_equal(getattr(a, m)[c], getattr(b, m)[c], equal_nan=True)
               for m in ("rmse", "fit", "thd") for c in a.channels)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=40, help="grid points per axis")
    ap.add_argument("--chunk", type=int, default=1, help="frequencies per task")
    args = ap.parse_args()
    p = model.default_params("pendulum")
    amps, freqs = np.linspace(0.05, 1.0, args.n), np.linspace(0.1, 1.5, args.n)
    cores = os.cpu_count() or 1
    sweep("pendulum", p, amps[:2], freqs[:2])  # compile / load the cache here too
    t0 = time.perf_counter()
    base = sweep("pendulum", p, amps, freqs, executor=LocalExecutor(), chunk=args.chunk)
    t_local = time.perf_counter() - t0
    print(f"pendulum {args.n} x {args.n} sweep ({base.info['simulations']} runs, "
          f"{args.n // args.chunk} tasks of {args.chunk} frequency): local executor "
          f"{t_local:.2f} s ({cores} cores, numba threads {cores})", flush=True)
    for workers in (1, 2):
        threads = max(1, cores // workers)
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=None, env={"NUMBA_NUM_THREADS": str(threads)}
                          ) as cl:
            ex = DaskExecutor(cl.scheduler_address)
            t0 = time.perf_counter()
            sweep("pendulum", p, amps[:2], freqs[:2 * workers], executor=ex)
            warm = time.perf_counter() - t0
            t0 = time.perf_counter()
            res = sweep("pendulum", p, amps, freqs, executor=ex, chunk=args.chunk)
            t = time.perf_counter() - t0
            ex.close()
        print(f"  LocalCluster, {workers} worker(s) x numba threads {threads}: {t:.2f} s "
              f"(warm-up {warm:.1f} s apart); speed-up vs local {t_local / t:.2f}x; "
              f"identical results: {_same(base, res)}", flush=True)


if __name__ == "__main__":
    main()
