"""Residual-evaluation benchmark. Run: python benchmarks/residuals.py [--config C] [--quick]

What one optimiser step of a full-length stage costs: the residuals of the 3 training trials
(600 s at 1 kHz, as the gap diagnosis gets them) for one parameter set (a function
evaluation) and for 13 sets (a Jacobian of 13 free parameters, the size of a ``system``
baseline), through ``ResidualProblem.residuals_for``, which batches the runs of all trials of
one length together in calls balanced over the cores.

The baseline in the same run is the previous scheme: each trial its own batch, about a
second of runs per call whatever the core count (a full-length ``system`` run is ~0.3 s, so
3 runs per call, which 2 cores take in two rounds). Both produce the same residuals; the
script checks that they are equal and prints the times and the ratio.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

import model
from model.data.bench import bench_trials
from model.core.configs import MEASURED
from model.core.params import initial_params
from model.identification.residuals import ResidualProblem, default_weights
from model.sim.simulate import simulate_batch

CHANNELS = ("theta_swing", "theta_rel", "omega_swing", "omega_rel")


def per_trial(prob: ResidualProblem, psets) -> list[np.ndarray]:
    """The baseline: one batch per trial, ~1 s of runs per call, no core balancing."""
    res = [[] for _ in psets]
    for g in prob.groups:
        m = g["X0"].shape[0]
        per_run = g["seg_n"] * 2.5e-7 * (2.0 if prob.config == "system" else 1.0)
        chunk = max(1, int(1.0 / per_run))
        jobs = [(k, r) for k in range(len(psets)) for r in range(m)]
        outs = {}
        for c0 in range(0, len(jobs), chunk):
            part = jobs[c0:c0 + chunk]
            out, status = simulate_batch(prob.config, [psets[k] for k, _ in part],
                                         tau_swing=g["U_sw"], tau_gen=g["U_gen"], dt=prob.dt,
                                         x0=g["X0"][[r for _, r in part]],
                                         input_index=[r for _, r in part])
            for (k, r), o, st in zip(part, out, status):
                outs[(k, r)] = (o[::prob.decim].copy(), st)
        for k in range(len(psets)):
            for (ch, y), w in zip(g["ys"], g["ws"]):
                j = CHANNELS.index(ch)
                sim = np.stack([outs[(k, r)][0][:, j] for r in range(m)])
                r_ = (sim - y) * w
                r_[np.array([outs[(k, r)][1] >= 0 for r in range(m)])] = 1e3
                res[k].append(r_.ravel())
    return [np.concatenate(rk) for rk in res]


def best_of(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def run(config: str, duration: float, repeat: int) -> None:
    truth = model.default_params(config)
    trials = bench_trials(config, truth, seed=7, duration=duration)
    train = [trials[k] for k in ("train_1", "train_2", "train_3")]
    w = default_weights(train, list(MEASURED[config]))
    p0 = initial_params(config)
    prob = ResidualProblem(config, p0, ["J_2" if "J_2" in p0.names else "J_tot"], train, w,
                           segment_s=None, decimate=20, label="bench")
    names = [n for n in p0.names if p0[n] != 0][:13]
    print(f"{config}: 3 trials x {duration:g} s, {numba.get_num_threads()} cores")
    for n_sets in (1, len(names)):
        psets = [p0.replace(**{names[i]: p0[names[i]] * 1.001}) if n_sets > 1 else p0
                 for i in range(n_sets)]
        per_trial(prob, psets[:1])  # compile / warm up
        t_new, new = best_of(lambda: prob.residuals_for(psets), repeat)
        t_old, old = best_of(lambda: per_trial(prob, psets), repeat)
        same = all(np.array_equal(a, b) for a, b in zip(new, old))
        what = "function evaluation" if n_sets == 1 else f"Jacobian ({n_sets} sets)"
        print(f"  {what:24s} batched across trials {t_new:6.2f} s   per-trial baseline "
              f"{t_old:6.2f} s   ratio {t_old / t_new:4.2f}x   same residuals: {same}")


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--config", choices=model.CONFIGS, action="append")
    ap.add_argument("--quick", action="store_true", help="60 s trials")
    a = ap.parse_args()
    for config in a.config or ["system", "pendulum"]:
        run(config, 60.0 if a.quick else 600.0, 3)


if __name__ == "__main__":
    main()
