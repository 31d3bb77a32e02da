"""Forward sensitivities against finite differences, in the same run (issue 36).

Run: python benchmarks/jacobian.py [--duration 300] [--seed 1] [--out FILE.json] [--kernel]

Gap cases (each configuration, with and without an effect, on the bench emulator's sensors
and on sensors as benches usually have them: velocity from a drive's first-order filtered
derivative of the encoder at 100 Hz, torque noise with most of its power below a few Hz and
50 Hz mains hum) are diagnosed twice, once with each Jacobian (``IPWEC_JACOBIAN`` /
:func:`model.identification.residuals.set_default_jacobian`), and the identification of
``system`` on 3 training trials likewise. Printed: the time of each and their ratio, the
verdicts side by side, the per-stage timings of the diagnosis (the profile), and the
largest difference in the estimates in units of their standard errors. The named baseline
is the finite-difference path (``--jacobian fd``), the method before this change, against
the default (``auto``: sensitivities where the cost model of
:data:`model.identification.residuals.SENS_COST` says they pay). ``--kernel`` prints, for
each configuration's identification problem (segmented and full length), one Jacobian by
differences and one by forced sensitivities in units of one evaluation of the residuals:
the numbers the cost model is made of.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from model.data.bench import bench_trials
from model.data.trials import Trial
from model.gap.selfcheck.cases import draw_case
from model.gap.pipeline.diagnosis import diagnose
from model.identification.fit import identify
from model.identification.options import IdentifyOptions
from model.identification.residuals import set_default_jacobian

#: the baseline (differences) and what users get by default ("auto": sensitivities where the
#: cost model says they pay); --kernel compares forced sensitivities on every configuration
JACOBIANS = ("fd", "auto")
CONFIGS = ("pendulum", "system", "swing")


def drive_sensors(trial: Trial, seed: int) -> Trial:
    """The trial as a bench's usual sensors see it: each velocity column the drive's
    derivative of the encoder angle through a first-order low-pass (100 Hz), each torque
    column with 1/f-like drift (a random walk through a 0.5 Hz low-pass) and 50 Hz hum."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    cols = dict(trial.columns)
    dt = trial.dt
    alpha = dt / (dt + 1.0 / (2 * np.pi * 100.0))
    for ang, vel in (("theta_swing", "omega_swing"), ("theta_rel", "omega_rel")):
        if ang in cols and vel in cols:
            d = np.gradient(cols[ang], dt)
            cols[vel] = lfilter([alpha], [1.0, alpha - 1.0], d, zi=[(1 - alpha) * d[0]])[0]
    t = trial.t
    for tau, sd in (("tau_swing", 0.02), ("tau_gen", 0.005)):
        if tau in cols and np.any(cols[tau] != 0):
            a = dt / (dt + 1.0 / (2 * np.pi * 0.5))
            drift = lfilter([a], [1.0, a - 1.0], rng.normal(0.0, 1.0, t.size))
            drift *= sd / max(drift.std(), 1e-12)
            hum = 0.5 * sd * np.sin(2 * np.pi * 50.0 * t + rng.uniform(0, 2 * np.pi))
            cols[tau] = cols[tau] + drift + hum
    return Trial(trial.t, cols, trial.metadata, trial.warnings, trial.config, trial.source)


def _cases(duration: float, seed: int) -> list[dict]:
    """(config, effect or none, sensors) cases with their trials."""
    out = []
    for ci, config in enumerate(CONFIGS):
        for kind in ("none", "single"):
            case_seed = seed * 1000 + 10 * ci + (0 if kind == "none" else 1)
            case = draw_case(config, case_seed, kind=kind)
            trials = bench_trials(config, case["truth"], seed=case_seed, duration=duration)
            for sensors in ("bench", "drive"):
                tr = trials if sensors == "bench" else {
                    k: drive_sensors(v, case_seed + j) for j, (k, v) in enumerate(trials.items())}
                truth = "+".join(f"{e.name}@{e.location}" for e in case["effects"]) or "none"
                out.append({"config": config, "truth": truth, "sensors": sensors,
                            "trials": tr})
    return out


def _diagnose(case: dict, jac: str) -> dict:
    set_default_jacobian(jac)
    tr = case["trials"]
    t0 = time.perf_counter()
    rep = diagnose(case["config"], [tr[k] for k in ("train_1", "train_2", "train_3")],
                   [tr["validation"]], seed=0).document
    v = rep["verdict"]
    found = [f"{e['effect']}@{e['location']}" for e in v["effects"]] or [v["effect"]]
    return {"elapsed_s": time.perf_counter() - t0, "verdict": "+".join(found),
            "confidence": v["confidence"], "closure_pct": rep["shrink"]["closure_pct"],
            "timings": rep["timings"]}


def _identify(config: str, duration: float, seed: int) -> dict:
    trials = bench_trials(config, None, seed=seed, duration=duration)
    train = [trials[k] for k in ("train_1", "train_2", "train_3")]
    res = {}
    for jac in JACOBIANS:
        t0 = time.perf_counter()
        r = identify(config, train, IdentifyOptions(jacobian=jac))
        res[jac] = {"elapsed_s": time.perf_counter() - t0, "estimates": dict(r.estimates),
                    "stderr": dict(r.stderr), "free": list(r.free)}
    fd, se = res["fd"], res["auto"]
    worst, name = 0.0, None
    for n in fd["free"]:
        s = fd["stderr"].get(n)
        if s and np.isfinite(s) and s > 0:
            d = abs(fd["estimates"][n] - se["estimates"][n]) / s
            if d > worst:
                worst, name = d, n
    return {"config": config, "fd_s": fd["elapsed_s"], "sens_s": se["elapsed_s"],
            "max_diff_in_stderr": worst, "worst_param": name, "runs": res}


def _warm_up() -> None:
    """Compile both paths before anything is timed (the cache keeps them after)."""
    case = {"config": "pendulum", "trials": bench_trials("pendulum", None, seed=99,
                                                        duration=40.0)}
    for jac in JACOBIANS:
        _diagnose(case, jac)
    case = {"config": "system", "trials": bench_trials("system", None, seed=99, duration=40.0)}
    for jac in JACOBIANS:
        _diagnose(case, jac)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", help="JSON with every run")
    ap.add_argument("--kernel", action="store_true", help="only the Jacobians' cost ratios")
    args = ap.parse_args()
    if args.kernel:
        for config in CONFIGS:
            kernel(config, args.duration, args.seed)
        return
    _warm_up()
    rows = []
    print(f"{'case':48s} {'fd s':>7s} {'auto s':>7s} {'ratio':>6s}  verdict fd | auto",
          flush=True)
    for case in _cases(args.duration, args.seed):
        r = {jac: _diagnose(case, jac) for jac in JACOBIANS}
        label = f"{case['config']} {case['truth']} ({case['sensors']})"
        fd, se = r["fd"], r["auto"]
        print(f"{label:48s} {fd['elapsed_s']:7.1f} {se['elapsed_s']:7.1f} "
              f"{fd['elapsed_s'] / se['elapsed_s']:6.2f}  {fd['verdict']} ({fd['confidence']:.2f})"
              f" | {se['verdict']} ({se['confidence']:.2f})", flush=True)
        for jac in JACOBIANS:
            stages = sorted(((k, v) for k, v in r[jac]["timings"].items() if k != "total_s"),
                            key=lambda kv: -kv[1])
            print(f"    {jac:11s} " + ", ".join(f"{k[:-2]} {v:.1f}" for k, v in stages[:6]),
                  flush=True)
        rows.append({"case": label, **r})
    _summary(rows)
    idents = []
    for config in ("pendulum", "system"):
        ident = _identify(config, args.duration, args.seed)
        idents.append(ident)
        print(f"identification {config} 3 x {args.duration:g} s: fd {ident['fd_s']:.1f} s, "
              f"auto {ident['sens_s']:.1f} s, ratio {ident['fd_s'] / ident['sens_s']:.2f};"
              f" largest estimate difference {ident['max_diff_in_stderr']:.3f} stderr "
              f"({ident['worst_param']})", flush=True)
    if args.out:
        Path(args.out).write_text(json.dumps({"gap": rows, "identify": idents}, indent=1,
                                             default=float) + "\n")


def kernel(config: str, duration: float, seed: int) -> None:
    """One Jacobian by differences and by sensitivities, in evaluations of the residuals,
    on ``config``'s identification problem (the masses held, as identification does)."""
    from model.core.configs import MEASURED
    from model.core.params import initial_params
    from model.identification.residuals import ResidualProblem, default_weights, filtered_inputs

    tr = bench_trials(config, None, seed=seed, duration=duration)
    trials = [filtered_inputs(tr[k], 20.0) for k in ("train_1", "train_2", "train_3")]
    ps = initial_params(config)
    free = [n for n in ps.names if n not in ("m_1", "m_2", "m_tot")]
    w = default_weights(trials, MEASURED[config])
    for seg in (10.0, None):
        t = {}
        for jac in ("fd", "sensitivity"):
            pr = ResidualProblem(config, ps, free, trials, w, segment_s=seg, decimate=20,
                                 regularisation=1e-8, jacobian=jac)
            z = pr.z_init
            pr.jac(z)  # compiled, and fun cached
            best, fun = np.inf, np.inf
            for _ in range(3):
                pr._last = None
                t0 = time.perf_counter()
                pr.fun(z)
                t1 = time.perf_counter()
                pr.jac(z)
                fun, best = min(fun, t1 - t0), min(best, time.perf_counter() - t1)
            t[jac] = best / fun
        print(f"{config:9s} {'segmented' if seg else 'full length':12s} {len(free):2d} columns, "
              f"{pr.n_runs:3d} runs: one Jacobian = {t['fd']:.1f} evaluations by differences, "
              f"{t['sensitivity']:.1f} by sensitivities (ratio {t['fd'] / t['sensitivity']:.2f})",
              flush=True)


def _summary(rows) -> None:
    for cfg in CONFIGS:
        sub = [r for r in rows if r["case"].startswith(cfg)]
        fd = np.median([r["fd"]["elapsed_s"] for r in sub])
        se = np.median([r["auto"]["elapsed_s"] for r in sub])
        mx = max(r["auto"]["elapsed_s"] for r in sub)
        print(f"{cfg}: median fd {fd:.1f} s, auto {se:.1f} s (ratio {fd / se:.2f}); "
              f"largest auto case {mx:.1f} s ({mx / se:.1f}x its median)")
    fd = np.median([r["fd"]["elapsed_s"] for r in rows])
    se = np.median([r["auto"]["elapsed_s"] for r in rows])
    same = sum(r["fd"]["verdict"] == r["auto"]["verdict"] for r in rows)
    print(f"all: median fd {fd:.1f} s, auto {se:.1f} s (ratio {fd / se:.2f}); "
          f"verdicts unchanged {same} of {len(rows)}")


if __name__ == "__main__":
    main()
