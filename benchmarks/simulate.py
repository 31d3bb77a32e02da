"""Simulator benchmarks (issue 2). Run: python benchmarks/simulate.py [--quick]

1. A 750 s ``system`` trial at 1 kHz (the paper's trial length), default integrator
   (RK4, one step per sample), timed after compilation, against the baseline
   ``scipy.integrate.solve_ivp`` (LSODA, rtol 1e-6, atol 1e-9) on the same zero-order-hold
   inputs and the same compiled right-hand side, in the same run.
2. The batch entry: 400 independent 60 s ``pendulum`` simulations, against the same runs
   one after another through ``model.simulate``.
3. ``ipwec simulate`` on a 60 s trial as a fresh process (compiled code from the cache),
   against a bare interpreter start in the same run.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np
from scipy.integrate import solve_ivp

import model
from model.core.configs import config_code
from model.core.dynamics import rhs
from model.sim.equilibrium import to_global


def best_of(fn, repeat=3):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def system_trial(duration):
    t, u_sw = model.pink_multisine(rms=2.0, seed=11, periods=duration / 300.0)
    _, u_gen = model.pink_multisine(rms=0.4, seed=12, periods=duration / 300.0)
    return t, u_sw, u_gen


def bench_system(duration):
    p = model.default_params("system")
    t, u_sw, u_gen = system_trial(duration)
    dt = 1e-3
    model.simulate("system", p, tau_swing=u_sw[:100], tau_gen=u_gen[:100], dt=dt)  # compile
    t_rk4, res = best_of(lambda: model.simulate("system", p, tau_swing=u_sw, tau_gen=u_gen,
                                                dt=dt))

    v = p.vector()
    kind, knots, coefs = p.spring.compiled()
    code = config_code("system")
    n = t.size

    def f(tt, x):
        k = min(int(tt / dt + 1e-9), n - 1)  # zero-order hold, as the RK4 core
        return rhs(code, 0, x[0], x[1], x[2], x[3], u_sw[k], u_gen[k], v, kind, knots, coefs)

    x0 = to_global("system", res.x0)
    t0 = time.perf_counter()
    sol = solve_ivp(f, (0.0, t[-1]), x0, method="LSODA", t_eval=t, rtol=1e-6, atol=1e-9)
    t_ivp = time.perf_counter() - t0
    ys = sol.y.T
    ang_ivp = np.column_stack([ys[:, 0], ys[:, 1] - ys[:, 0]])
    ang_rk4 = np.column_stack([res.theta_swing, res.theta_rel])
    diff = np.max(np.abs(ang_ivp - ang_rk4))
    print(f"system {duration:.0f} s at 1 kHz ({n} samples): ipwec RK4 {t_rk4:.3f} s, "
          f"solve_ivp LSODA {t_ivp:.2f} s ({sol.nfev} rhs calls), ratio {t_ivp / t_rk4:.0f}x, "
          f"largest angle difference {diff:.2e} rad")
    print(f"  motion: theta_swing peak {np.rad2deg(np.abs(res.theta_swing).max()):.1f} deg, "
          f"theta_rel peak {np.rad2deg(np.abs(res.theta_rel).max()):.1f} deg")


def bench_batch(runs):
    p = model.default_params("pendulum")
    n = 60_000
    U = np.stack([model.filtered_noise(rms=0.4, seed=s, duration=60.0)[1] for s in range(runs)])
    model.simulate_batch("pendulum", p, tau_gen=U[:2, :100], dt=1e-3)  # compile
    t_batch, (out, status) = best_of(lambda: model.simulate_batch("pendulum", p, tau_gen=U,
                                                                   dt=1e-3), repeat=2)
    t0 = time.perf_counter()
    for i in range(runs):
        model.simulate("pendulum", p, tau_gen=U[i], dt=1e-3)
    t_seq = time.perf_counter() - t0
    assert (status == -1).all()
    print(f"batch: {runs} pendulum runs of 60 s ({runs * n} samples): simulate_batch "
          f"{t_batch:.2f} s, one by one {t_seq:.2f} s, speed-up {t_seq / t_batch:.2f}x on "
          f"{numba.config.NUMBA_NUM_THREADS} threads")


def bench_cli():
    with tempfile.TemporaryDirectory() as d:
        trial = Path(d) / "t.csv"
        out = Path(d) / "o.csv"
        exe = [sys.executable, "-m", "model.cli.main"]
        subprocess.run(exe + ["signal", "multisine", "--config", "system", "--period", "60",
                              "--periods", "1", "--out", str(trial)], check=True,
                       capture_output=True)
        cmd = exe + ["simulate", "--config", "system", "--trial", str(trial), "--out", str(out)]
        subprocess.run(cmd, check=True, capture_output=True)  # fills the cache if needed
        t_cli, _ = best_of(lambda: subprocess.run(cmd, check=True, capture_output=True))
        t_py, _ = best_of(lambda: subprocess.run([sys.executable, "-c", "pass"], check=True))
    print(f"cli: ipwec simulate on a 60 s system trial, fresh process: {t_cli:.2f} s wall "
          f"(bare interpreter start {t_py:.3f} s, ratio {t_cli / t_py:.0f}x)")


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="short trial, few runs")
    args = ap.parse_args()
    bench_system(75.0 if args.quick else 750.0)
    bench_batch(40 if args.quick else 400)
    bench_cli()


if __name__ == "__main__":
    main()
