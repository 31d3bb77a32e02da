"""Forward sensitivities against finite differences, in the same run (issue 36).

Run: python benchmarks/jacobian.py [--duration 300] [--seed 1] [--out FILE.json]

Gap cases (each configuration, with and without an effect, on the bench emulator's sensors
and on sensors as benches usually have them: velocity from a drive's first-order filtered
derivative of the encoder at 100 Hz, torque noise with most of its power below a few Hz and
50 Hz mains hum) are diagnosed twice, once with each Jacobian (``IPWEC_JACOBIAN`` /
:func:`model.identification.residuals.set_default_jacobian`), and the identification of
``system`` on 3 training trials likewise. Printed: the time of each and their ratio, the
verdicts side by side, the per-stage timings of the diagnosis (the profile), and the
largest difference in the estimates in units of their standard errors. The named baseline
is the finite-difference path (``--jacobian fd``), the method before this change.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from model.data.bench import bench_trials
from model.data.trials import Trial
from model.gap.benchmark import draw_case
from model.gap.diagnosis import diagnose
from model.identification.fit import identify
from model.identification.options import IdentifyOptions
from model.identification.residuals import set_default_jacobian

JACOBIANS = ("fd", "sensitivity")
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
    fd, se = res["fd"], res["sensitivity"]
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
    args = ap.parse_args()
    _warm_up()
    rows = []
    print(f"{'case':48s} {'fd s':>7s} {'sens s':>7s} {'ratio':>6s}  verdict fd | sensitivity",
          flush=True)
    for case in _cases(args.duration, args.seed):
        r = {jac: _diagnose(case, jac) for jac in JACOBIANS}
        label = f"{case['config']} {case['truth']} ({case['sensors']})"
        fd, se = r["fd"], r["sensitivity"]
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
              f"sensitivity {ident['sens_s']:.1f} s, ratio {ident['fd_s'] / ident['sens_s']:.2f};"
              f" largest estimate difference {ident['max_diff_in_stderr']:.3f} stderr "
              f"({ident['worst_param']})", flush=True)
    if args.out:
        Path(args.out).write_text(json.dumps({"gap": rows, "identify": idents}, indent=1,
                                             default=float) + "\n")


def _summary(rows) -> None:
    for cfg in CONFIGS:
        sub = [r for r in rows if r["case"].startswith(cfg)]
        fd = np.median([r["fd"]["elapsed_s"] for r in sub])
        se = np.median([r["sensitivity"]["elapsed_s"] for r in sub])
        mx = max(r["sensitivity"]["elapsed_s"] for r in sub)
        print(f"{cfg}: median fd {fd:.1f} s, sensitivity {se:.1f} s (ratio {fd / se:.2f}); "
              f"largest sensitivity case {mx:.1f} s ({mx / se:.1f}x its median)")
    fd = np.median([r["fd"]["elapsed_s"] for r in rows])
    se = np.median([r["sensitivity"]["elapsed_s"] for r in rows])
    same = sum(r["fd"]["verdict"] == r["sensitivity"]["verdict"] for r in rows)
    print(f"all: median fd {fd:.1f} s, sensitivity {se:.1f} s (ratio {fd / se:.2f}); "
          f"verdicts unchanged {same} of {len(rows)}")


if __name__ == "__main__":
    main()
