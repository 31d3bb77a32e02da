"""The ``ipwec simulate``, ``modes``, ``signal``, ``bench`` and ``demo`` commands: the model
run forward on given or generated inputs."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from ..core import configs
from ..core.errors import IpwecError
from .common import (add_bound_arg, add_config_arg, add_trial_format_args, load_params,
                     parse_bounds, parse_map, trial_format)

__all__ = ["add_simulate_commands", "add_demo_command", "DEFAULT_RMS"]

#: default RMS torques (N m) of generated signals, per input
DEFAULT_RMS = {"tau_swing": 2.0, "tau_gen": 0.4}


def _cmd_simulate(args) -> int:
    from ..data.evaluate import score, simulate_trial
    from ..data.trials import read_trial, write_trial

    params = load_params(args.config, args.params, parse_bounds(args.bound))
    trial = read_trial(args.trial, config=args.config, mapping=parse_map(args.map),
                       require_outputs=False, **trial_format(args))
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

    params = load_params(args.config, args.params, parse_bounds(args.bound))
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

    params = load_params(args.config, args.params, parse_bounds(args.bound))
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


def add_simulate_commands(sub) -> None:
    """The simulate, modes, signal and bench sub-commands."""
    s = sub.add_parser("simulate", help="simulate a trial's input columns")
    add_config_arg(s)
    s.add_argument("--variant", default="nonlinear", choices=configs.VARIANTS)
    s.add_argument("--params", help="parameter JSON (default: the paper's estimates)")
    s.add_argument("--trial", required=True,
                   help="trial file with the input torques (CSV, Parquet, MATLAB .mat)")
    s.add_argument("--out", required=True, help="output CSV: t and the four outputs, SI")
    s.add_argument("--x0", default="first-sample", choices=("first-sample", "equilibrium"),
                   help="initial state (default: the trial's first measured sample)")
    s.add_argument("--substeps", type=int, default=1, help="RK4 steps per sample interval")
    s.add_argument("--map", action="append", metavar="ROLE=COLUMN[unit]",
                   help="column mapping for other headers, e.g. theta_rel=enc2[deg]")
    add_bound_arg(s)
    add_trial_format_args(s)
    s.set_defaults(func=_cmd_simulate)

    m = sub.add_parser("modes", help="natural frequencies, damping ratios, equilibrium")
    add_config_arg(m)
    m.add_argument("--params", help="parameter JSON (default: the paper's estimates)")
    m.add_argument("--json", action="store_true", help="print JSON")
    add_bound_arg(m)
    m.set_defaults(func=_cmd_modes)

    _add_signal_command(sub)

    b = sub.add_parser("bench", help="emulate the paper's four bench trials")
    add_config_arg(b)
    b.add_argument("--effect", action="append", metavar="NAME:LOCATION:param=value,...",
                   help="an unmodelled effect of the catalogue, e.g. "
                   "quadratic_drag:pendulum:c_q=0.05 (repeatable)")
    b.add_argument("--params", help="true parameters (default: the paper's estimates)")
    add_bound_arg(b)
    b.add_argument("--seed", type=int, default=1)
    b.add_argument("--duration", type=float,
                   help="trial length, s (default 750 multisine, 600 noise)")
    b.add_argument("--out-dir", required=True)
    b.set_defaults(func=_cmd_bench)


def _add_signal_command(sub) -> None:
    g = sub.add_parser("signal", help="write an input trial (the paper's excitations)")
    g.add_argument("kind", choices=("multisine", "noise", "sine"))
    add_config_arg(g, required=False)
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


def add_demo_command(sub) -> None:
    """The demo sub-command (listed after identify and reproduce in the help)."""
    d = sub.add_parser("demo", help="modes and a linear-vs-nonlinear run of all three models")
    d.add_argument("--out-dir", default="out/demo")
    d.add_argument("--seed", type=int, default=1)
    d.set_defaults(func=_cmd_demo)
