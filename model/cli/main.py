"""The ``ipwec`` command line: simulate, modes, signal, bench, identify, reproduce, demo, gap,
sweep.

Every command reads and writes SPEC files (trial CSV, parameter JSON); a bad input ends
with ``error: ...`` naming the problem and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from ..core import configs
from ..core.errors import IpwecError

__all__ = ["main", "build_parser"]

#: default RMS torques (N m) of generated signals, per input
DEFAULT_RMS = {"tau_swing": 2.0, "tau_gen": 0.4}


def _load_params(config: str, path: str | None):
    from ..core.params import ParamSet, default_params

    if path is None:
        return default_params(config)
    p = Path(path)
    if not p.exists():
        raise IpwecError(f"--params: file {p} does not exist")
    return ParamSet.from_json(p, config)


def _parse_map(items: list[str] | None) -> dict:
    out = {}
    for item in items or []:
        if "=" not in item:
            raise IpwecError(f"--map {item!r}: expected ROLE=COLUMN or ROLE=COLUMN[unit]")
        role, col = item.split("=", 1)
        out[role.strip()] = col.strip()
    return out


def _cmd_simulate(args) -> int:
    from ..data.evaluate import score, simulate_trial
    from ..data.trials import read_trial, write_trial

    params = _load_params(args.config, args.params)
    trial = read_trial(args.trial, config=args.config, mapping=_parse_map(args.map),
                       require_outputs=False)
    for w in trial.warnings:
        print(f"warning: {w}", file=sys.stderr)
    t0 = time.perf_counter()
    res = simulate_trial(trial, args.config, params, variant=args.variant, x0=args.x0,
                         substeps=args.substeps)
    elapsed = time.perf_counter() - t0
    write_trial(args.out, t=res.t, columns={c: res.channel(c) for c in configs.OUTPUTS},
                metadata={"config": args.config, "variant": args.variant,
                          "x0": res.info["x0_policy"], "source": str(args.trial),
                          "description": "simulated outputs, SI units"})
    print(f"simulated {trial.n} samples ({trial.duration:.1f} s at {trial.rate_hz:.0f} Hz), "
          f"{args.config} {args.variant}, x0 = {res.info['x0_policy']}, in {elapsed:.3f} s "
          f"-> {args.out}")
    for ch, s in score(trial, res).items():
        print(f"  {ch:12s} fit {s['fit_percent']:7.2f} %   RMSE {s['rmse']:.4g} {s['rmse_unit']}")
    return 0


def _cmd_modes(args) -> int:
    from ..sim.equilibrium import equilibrium
    from ..sim.lti import modes

    params = _load_params(args.config, args.params)
    ms = modes(args.config, params)
    eq = equilibrium(args.config, params)
    chans = configs.MEASURED[args.config]
    eq_d = {c: float(eq[configs.OUTPUTS.index(c)]) for c in chans if c.startswith("theta")}
    if args.json:
        print(json.dumps({"config": args.config, "modes": ms, "equilibrium_rad": eq_d,
                          "k_avg_Nm_per_rad": params.k_avg}, indent=2))
        return 0
    print(f"{args.config}: linearised at the zero-input equilibrium (Coulomb terms dropped)")
    for i, m in enumerate(ms, 1):
        kind = "" if m["stable"] else "  UNSTABLE"
        print(f"  mode {i}: natural frequency {m['natural_frequency_hz']:.4f} Hz, "
              f"damping ratio {m['damping_ratio']:.5f}{kind}")
    for c, v in eq_d.items():
        print(f"  equilibrium {c} = {v:.6f} rad ({np.rad2deg(v):.4f} deg)")
    return 0


def _signal_inputs(args) -> list[str]:
    if args.input:
        return [args.input]
    return list(configs.INPUTS[args.config])


def _cmd_signal(args) -> int:
    from ..data.signals import filtered_noise, pink_multisine, sine
    from ..data.trials import write_trial

    inputs = _signal_inputs(args)
    cols, meta = {}, {"config": args.config, "signal": args.kind}
    for i, role in enumerate(inputs):
        rms = args.rms if args.rms is not None else DEFAULT_RMS[role]
        seed = args.seed + i
        if args.kind == "multisine":
            t, u = pink_multisine(rms=rms, seed=seed, period=args.period, periods=args.periods,
                                  f_min=args.fmin, f_max=args.fmax, rate=args.rate)
            desc = f"pink multisine {args.fmin}-{args.fmax} Hz, period {args.period} s"
        elif args.kind == "noise":
            t, u = filtered_noise(rms=rms, seed=seed, duration=args.duration, rate=args.rate)
            desc = "Butterworth band-passed noise 0.1-1.5 Hz"
        else:
            if args.amplitude is None or args.frequency is None:
                raise IpwecError("signal sine needs --amplitude (N m) and --frequency (Hz)")
            t, u = sine(amplitude=args.amplitude, frequency=args.frequency,
                        duration=args.duration, rate=args.rate)
            desc = f"sine {args.amplitude} N m at {args.frequency} Hz"
        cols[role] = u * args.gain
        meta[f"{role}_seed"] = seed
    meta["description"] = desc + (f", gain {args.gain}" if args.gain != 1 else "")
    write_trial(args.out, t=t, columns=cols, metadata=meta)
    summary = ", ".join(f"{r} RMS {np.sqrt(np.mean(v**2)):.3g} N m" for r, v in cols.items())
    print(f"wrote {t.size} samples ({t[-1] + 1 / args.rate:.1f} s) of {args.kind}: {summary} "
          f"-> {args.out}")
    return 0


def _cmd_demo(args) -> int:
    from ..data.evaluate import simulate_trial
    from ..data.metrics import fit_percent
    from ..sim.lti import modes
    from ..core.params import default_params
    from ..data.signals import pink_multisine
    from ..data.trials import trial_from_arrays, write_trial

    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    print("ipwec demo: the three default models, linear against nonlinear")
    print("  (a first run compiles the simulator, some 15-30 s; the code is cached afterwards)")
    for config in configs.CONFIGS:
        params = default_params(config)
        freqs = ", ".join(f"{m['natural_frequency_hz']:.3f} Hz (zeta {m['damping_ratio']:.4f})"
                          for m in modes(config, params))
        cols = {}
        for i, role in enumerate(configs.INPUTS[config]):
            t, u = pink_multisine(rms=DEFAULT_RMS[role], seed=args.seed + i, period=60.0,
                                  periods=1.0)
            cols[role] = u
        trial = trial_from_arrays(t, cols, config=config)
        t0 = time.perf_counter()
        nl = simulate_trial(trial, config, params, variant="nonlinear")
        lin = simulate_trial(trial, config, params, variant="linear")
        dt = time.perf_counter() - t0
        write_trial(out / f"{config}_nonlinear.csv", t=nl.t,
                    columns={c: nl.channel(c) for c in configs.OUTPUTS},
                    metadata={"config": config, "variant": "nonlinear"})
        fits = ", ".join(f"{c} {fit_percent(nl.channel(c), lin.channel(c)):.1f} %"
                         for c in configs.MEASURED[config])
        print(f"  {config:8s} modes: {freqs}")
        print(f"  {'':8s} 60 s multisine, both variants in {dt:.2f} s; linear fit to "
              f"nonlinear: {fits}")
    print(f"trajectories written to {out}/")
    return 0


def _cmd_bench(args) -> int:
    from ..data.bench import write_bench
    from ..core.effects import parse_effect

    params = _load_params(args.config, args.params)
    effects = [parse_effect(e) for e in args.effect or []]
    if effects:
        params = params.replace(effects=list(params.effects) + effects)
    t0 = time.perf_counter()
    paths = write_bench(args.out_dir, args.config, params, seed=args.seed,
                        duration=args.duration)
    print(f"emulated 4 {args.config} trials in {time.perf_counter() - t0:.1f} s"
          + (f" with {', '.join(e.label for e in effects)}" if effects else "")
          + f" -> {args.out_dir}/ ({', '.join(p.name for p in paths.values())})")
    return 0


def _progress_printer(stream=None):
    state = {"last": -1.0}

    def show(frac, msg):
        if frac - state["last"] >= 0.02 or frac >= 1.0:
            state["last"] = frac
            print(f"\r  [{'#' * int(30 * frac):30s}] {100 * frac:5.1f} % {msg:40s}",
                  end="" if frac < 1.0 else "\n", file=stream or sys.stderr, flush=True)
    return show


def _read_trials(paths, config):
    from ..data.trials import read_trial

    out = {}
    for p in paths or []:
        tr = read_trial(p, config=config)
        for w in tr.warnings:
            print(f"warning: {p}: {w}", file=sys.stderr)
        name = Path(p).stem
        while name in out:
            name += "'"
        out[name] = tr
    return out


def executor_from_args(args):
    """The executor the --scheduler option (else $IPWEC_DASK_SCHEDULER) names."""
    from ..runtime.executor import make_executor

    ex = make_executor(getattr(args, "scheduler", None))
    if ex.name != "local":
        print(f"executor: {ex.describe()}", file=sys.stderr)
    return ex


def add_scheduler_arg(p) -> None:
    p.add_argument("--scheduler", help="Dask scheduler to run the work on, tcp://host:8786 "
                   "(default: $IPWEC_DASK_SCHEDULER; unset or 'local': this machine)")


def _cmd_identify(args) -> int:
    from ..identification.batch import identify_many
    from ..core.params import initial_params
    from ..reports.result import dump_json, result_document

    init = (initial_params(args.config) if args.params is None
            else _load_params(args.config, args.params))
    sets = [_read_trials(paths, args.config) for paths in args.train]
    validate = _read_trials(args.validate, args.config)
    free = args.free.split(",") if args.free else None
    fixed = args.fixed.split(",") if args.fixed else None
    ex = executor_from_args(args)
    print(f"identifying {args.config} from {' + '.join(str(len(t)) for t in sets)} "
          f"training trial(s)", file=sys.stderr)
    try:
        results = identify_many(args.config, [list(t.values()) for t in sets], executor=ex,
                                init=init, free=free, fixed=fixed, method=args.method,
                                segment_s=args.segment, regularisation=args.regularisation,
                                progress=_progress_printer())
    finally:
        ex.close()
    docs = [result_document(res, train, validate) for res, train in zip(results, sets)]
    if len(docs) > 1:  # a batch: one document per --train set, in order
        dump_json(args.out, {"batch": docs})
        for k, (res, doc) in enumerate(zip(results, docs)):
            print(f"set {k + 1}: {res.method}: {res.iterations} iterations, "
                  f"{res.elapsed_s:.1f} s; " + ", ".join(
                      f"{r['name']} {r['estimate']:.6g}" for r in doc["table"] if r["free"]))
        print(f"-> {args.out}")
        return 0
    res, doc = results[0], docs[0]
    dump_json(args.out, doc)
    print(f"{res.method}: {res.iterations} iterations, {res.simulations} simulations, "
          f"{res.elapsed_s:.1f} s -> {args.out}")
    for row in doc["table"]:
        if row["free"]:
            flag = "" if row["identifiable"] else "   (not identifiable: see warnings)"
            print(f"  {row['name']:11s} {row['estimate']:12.6g} {row['unit']:10s} +- "
                  f"{row['stderr']:.3g}{flag}")
    for w in res.warnings:
        print(f"warning: {w}")
    for part in ("train", "validation"):
        for r in doc["fit"][part]:
            fits = ", ".join(f"{ch} {v:.2f} %" for ch, v in r.get("nonlinear", {}).items())
            print(f"  {part:10s} {r['trial']:12s} nonlinear fit: {fits}")
    return 0


def _cmd_reproduce(args) -> int:
    from ..reports.reproduce import reproduce

    reproduce(args.out_dir, seed=args.seed, duration=args.duration,
              progress=_progress_printer())
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="ipwec", description=(
        "Models of the inverted-pendulum wave energy converter bench (see SPEC.md). "
        "Units are SI unless a column says otherwise."))
    sub = ap.add_subparsers(dest="command", required=True)

    def config_arg(p, required=True):
        p.add_argument("--config", required=required, choices=configs.CONFIGS,
                       help="rig configuration")

    s = sub.add_parser("simulate", help="simulate a trial's input columns")
    config_arg(s)
    s.add_argument("--variant", default="nonlinear", choices=configs.VARIANTS)
    s.add_argument("--params", help="parameter JSON (default: the paper's estimates)")
    s.add_argument("--trial", required=True, help="trial CSV with the input torques")
    s.add_argument("--out", required=True, help="output CSV: t and the four outputs, SI")
    s.add_argument("--x0", default="first-sample", choices=("first-sample", "equilibrium"),
                   help="initial state (default: the trial's first measured sample)")
    s.add_argument("--substeps", type=int, default=1, help="RK4 steps per sample interval")
    s.add_argument("--map", action="append", metavar="ROLE=COLUMN[unit]",
                   help="column mapping for other headers, e.g. theta_rel=enc2[deg]")
    s.set_defaults(func=_cmd_simulate)

    m = sub.add_parser("modes", help="natural frequencies, damping ratios, equilibrium")
    config_arg(m)
    m.add_argument("--params", help="parameter JSON (default: the paper's estimates)")
    m.add_argument("--json", action="store_true", help="print JSON")
    m.set_defaults(func=_cmd_modes)

    g = sub.add_parser("signal", help="write an input trial (the paper's excitations)")
    g.add_argument("kind", choices=("multisine", "noise", "sine"))
    config_arg(g, required=False)
    g.add_argument("--input", choices=("tau_swing", "tau_gen"),
                   help="one input only (default: the config's inputs)")
    g.add_argument("--rms", type=float, help="RMS torque, N m (default: tau_swing "
                   f"{DEFAULT_RMS['tau_swing']}, tau_gen {DEFAULT_RMS['tau_gen']})")
    g.add_argument("--gain", type=float, default=1.0, help="scale, e.g. 1.25 for 5:4")
    g.add_argument("--seed", type=int, default=1)
    g.add_argument("--period", type=float, default=300.0, help="multisine period, s")
    g.add_argument("--periods", type=float, default=2.5, help="multisine periods")
    g.add_argument("--fmin", type=float, default=0.05, help="lowest line, Hz")
    g.add_argument("--fmax", type=float, default=2.5, help="highest line, Hz")
    g.add_argument("--duration", type=float, default=600.0, help="noise/sine length, s")
    g.add_argument("--amplitude", type=float, help="sine amplitude, N m")
    g.add_argument("--frequency", type=float, help="sine frequency, Hz")
    g.add_argument("--rate", type=float, default=1000.0, help="sample rate, Hz")
    g.add_argument("--out", required=True)
    g.set_defaults(func=_cmd_signal, config="system")

    b = sub.add_parser("bench", help="emulate the paper's four bench trials")
    config_arg(b)
    b.add_argument("--effect", action="append", metavar="NAME:LOCATION:param=value,...",
                   help="an unmodelled effect of the catalogue, e.g. "
                   "quadratic_drag:pendulum:c_q=0.05 (repeatable)")
    b.add_argument("--params", help="true parameters (default: the paper's estimates)")
    b.add_argument("--seed", type=int, default=1)
    b.add_argument("--duration", type=float,
                   help="trial length, s (default 750 multisine, 600 noise)")
    b.add_argument("--out-dir", required=True)
    b.set_defaults(func=_cmd_bench)

    i = sub.add_parser("identify", help="grey-box identification from trials")
    config_arg(i)
    i.add_argument("--train", nargs="+", action="append", required=True,
                   help="training trial CSVs; repeat --train for a batch of identifications "
                   "(one result per set, run as parallel tasks on a Dask scheduler)")
    i.add_argument("--validate", nargs="*", default=[], help="validation trial CSVs")
    grp = i.add_mutually_exclusive_group()
    grp.add_argument("--free", help="comma-separated parameters to estimate")
    grp.add_argument("--fixed", help="comma-separated parameters to hold")
    i.add_argument("--params", help="initial values and bounds (default: the paper's)")
    i.add_argument("--method", default="segmented+full",
                   choices=("segmented+full", "segmented", "full"))
    i.add_argument("--segment", type=float, default=10.0, help="segment length, s")
    i.add_argument("--regularisation", type=float, default=0.0,
                   help="weight of a pull toward the initial values")
    i.add_argument("--out", required=True, help="RESULT.json")
    add_scheduler_arg(i)
    i.set_defaults(func=_cmd_identify)

    r = sub.add_parser("reproduce", help="the paper's workflow on emulated trials")
    r.add_argument("--out-dir", required=True)
    r.add_argument("--seed", type=int, default=1)
    r.add_argument("--duration", type=float, help="shorter trials for a quick look, s")
    r.set_defaults(func=_cmd_reproduce)

    d = sub.add_parser("demo", help="modes and a linear-vs-nonlinear run of all three models")
    d.add_argument("--out-dir", default="out/demo")
    d.add_argument("--seed", type=int, default=1)
    d.set_defaults(func=_cmd_demo)

    from .gap import add_gap_commands
    from .power import add_power_commands
    from .sweep import add_sweep_command
    add_gap_commands(sub)
    add_sweep_command(sub)
    add_power_commands(sub)
    return ap


def main(argv: list[str] | None = None, parser: argparse.ArgumentParser | None = None) -> int:
    """Run the command line; ``parser`` lets another package add commands (``serve``)."""
    ap = parser or build_parser()
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except IpwecError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
