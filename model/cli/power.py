"""The ``ipwec bode`` and ``ipwec power`` commands.

    ipwec bode --config C [--params P.json] [--fmin 0.05 --fmax 3 --n 400]
               [--out BODE.html] [--json BODE.json]
    ipwec power --config system [--params P.json]
                (--dampings GRID --frequencies GRID --amplitude A
                 | --waves jonswap|pm --hs H --tp T --duration S [--seed N] --damping C)
                --out POWER.json [--html POWER.html]

GRID is ``lo:hi:n`` (numpy.linspace(lo, hi, n)) or a comma-separated list of numbers
(:func:`model.data.grids.parse_grid`).
"""

from __future__ import annotations

import math
import sys

import numpy as np

from ..core.errors import IpwecError
from ..data.grids import parse_grid
from .common import add_config_arg, load_params, positive, progress_printer

__all__ = ["add_power_commands"]


def _cmd_bode(args) -> int:
    from ..reports.bode import bode_data, bode_figure, write_figures_html
    from ..reports.page import dump_json

    fmin = positive(args.fmin, "--fmin")
    fmax = positive(args.fmax, "--fmax")
    if not fmax > fmin:
        raise IpwecError(f"--fmax ({fmax:g} Hz) must be above --fmin ({fmin:g} Hz)")
    if args.n < 2:
        raise IpwecError(f"--n must be at least 2 frequencies, got {args.n}")
    params = load_params(args.config, args.params)
    freqs = np.logspace(np.log10(fmin), np.log10(fmax), args.n)
    data = bode_data(args.config, params, freqs)
    print(f"{args.config}: LTI model at the zero-input rest state (Coulomb terms dropped)")
    for i, m in enumerate(data["modes"], 1):
        flag = "" if m["stable"] else "  UNSTABLE"
        print(f"  mode {i}: natural frequency {m['natural_frequency_hz']:.4f} Hz, "
              f"damping ratio {m['damping_ratio']:.5f}{flag}")
    if args.json:
        dump_json(args.json, data)
        print(f"frequency response ({args.n} points, {fmin:g}-{fmax:g} Hz) -> {args.json}")
    if args.out:
        fig = bode_figure(args.config, params, freqs)
        write_figures_html(args.out, [fig], f"ipwec: Bode plot of the {args.config} model",
                           ["Magnitude in dB re 1 rad/(N m) (angles) or 1 rad/s/(N m) "
                            "(velocities); phase in deg; dotted lines: natural frequencies."])
        print(f"figure -> {args.out}")
    return 0


_MAP_OPTS: tuple[str, ...] = ("dampings", "frequencies", "amplitude")
_WAVE_OPTS: tuple[str, ...] = ("hs", "tp", "duration", "damping")


def _opt(name: str) -> str:
    return "--" + name.replace("_", "-")


def _check_power_config(config: str) -> None:
    if config == "swing":
        raise IpwecError("power: --config swing has no generator (the pendulum is locked to "
                         "the swing), so nothing absorbs power; use --config system")
    if config == "pendulum":
        raise IpwecError("power: --config pendulum: the swing is locked, so the only input is "
                         "tau_gen, which is the PTO itself; there is no drive to absorb power "
                         "from. Use --config system")


def _check_power_form(args) -> None:
    """The options of one form only: the power map or the --waves record."""
    if args.waves is not None:
        own, other = _WAVE_OPTS, _MAP_OPTS
        foreign = ("the power-map form; the --waves form takes --hs --tp --duration "
                   "--damping")
        missing = f"power --waves {args.waves}: {{}} required"
    else:
        own, other = _MAP_OPTS, _WAVE_OPTS
        foreign = ("the --waves form; a power map takes --dampings --frequencies "
                   "--amplitude")
        missing = "power: {} required for a power map (or use --waves jonswap|pm ...)"
    extra = [_opt(o) for o in other if getattr(args, o) is not None]
    if extra:
        raise IpwecError(f"power: {', '.join(extra)} belong(s) to {foreign}")
    absent = [_opt(o) for o in own if getattr(args, o) is None]
    if absent:
        raise IpwecError(missing.format(", ".join(absent)))


def _cmd_power(args) -> int:
    from ..reports.page import dump_json

    _check_power_config(args.config)
    _check_power_form(args)
    dt = positive(args.dt, "--dt")
    if args.settle is not None and not (math.isfinite(args.settle) and args.settle >= 0):
        raise IpwecError(f"--settle must be >= 0 s, got {args.settle!r}")
    params = load_params(args.config, args.params)
    if args.waves is not None:
        return _power_waves(args, params, dt, dump_json)
    return _power_map(args, params, dt, dump_json)


def _power_map(args, params, dt, dump_json) -> int:
    from ..analysis.power import map_document, power_map

    dampings = parse_grid(args.dampings, "--dampings")
    if np.any(dampings < 0):
        raise IpwecError(f"--dampings must be >= 0 N m s/rad (passive dampers), got "
                         f"{dampings.min():g}")
    freqs = parse_grid(args.frequencies, "--frequencies")
    if np.any(freqs <= 0):
        raise IpwecError(f"--frequencies must be > 0 Hz, got {freqs.min():g}")
    if not math.isfinite(args.amplitude):
        raise IpwecError(f"--amplitude must be finite, got {args.amplitude!r}")
    if args.periods < 1:
        raise IpwecError(f"--periods must be at least 1, got {args.periods}")
    print(f"power map: {dampings.size} dampings x {freqs.size} frequencies, tau_swing sine "
          f"{args.amplitude:g} N m, {args.config} nonlinear", file=sys.stderr)
    res = power_map(args.config, params, dampings, freqs, amplitude=args.amplitude,
                    periods=args.periods, settle_s=args.settle, dt=dt,
                    progress=progress_printer())
    doc = map_document(res)
    dump_json(args.out, doc)
    lo = res["linear_optimum"]
    for j, f in enumerate(freqs):
        print(f"  {f:8.4f} Hz: best on grid c = {res['best_damping'][j]:.4g} N m s/rad "
              f"(P = {res['best_power_w'][j]:.4g} W); linear optimum c = "
              f"{lo['damping'][j]:.4g} N m s/rad (P = {lo['power_w'][j]:.4g} W)")
    if res["diverged"]:
        print(f"warning: {res['diverged']} run(s) diverged (null in the JSON)")
    print(f"power map -> {args.out}")
    if args.html:
        from ..reports.bode import power_figure, write_figures_html

        write_figures_html(args.html, [power_figure(res)], "ipwec: PTO power map",
                           [doc["power_formula"] + "; damping folded into b_rel + N_1 c."])
        print(f"figure -> {args.html}")
    return 0


def _power_waves(args, params, dt, dump_json) -> int:
    from ..analysis.power import absorbed_power
    from ..data.waves import DEFAULT_GAIN, pitch_torque

    if args.damping < 0 or not math.isfinite(args.damping):
        raise IpwecError(f"--damping must be >= 0 N m s/rad, got {args.damping!r}")
    hs = positive(args.hs, "--hs")
    tp = positive(args.tp, "--tp")
    duration = positive(args.duration, "--duration")
    gain = DEFAULT_GAIN if args.gain is None else args.gain
    if not math.isfinite(gain):
        raise IpwecError(f"--gain must be finite, got {gain!r}")
    t, tau = pitch_torque(args.waves, hs=hs, tp=tp, duration=duration, dt=dt, seed=args.seed,
                          gain=gain, gamma=args.gamma)
    if args.settle is not None and args.settle >= duration:
        raise IpwecError(f"--settle ({args.settle:g} s) must be shorter than --duration "
                         f"({duration:g} s)")
    out = absorbed_power(args.config, params, args.damping, tau_swing=tau, dt=dt,
                         settle_s=args.settle)
    res = out["result"]
    i0 = t.size - out["samples"]
    doc = {"config": args.config, "form": "waves", "spectrum": args.waves, "hs_m": hs,
           "tp_s": tp, "gamma": args.gamma if args.waves == "jonswap" else None,
           "gain_Nm_per_m": gain, "duration_s": duration, "dt_s": dt, "seed": args.seed,
           "damping_Nms_per_rad": args.damping, "settle_s": out["settle_s"],
           "mean_power_w": out["mean_power_w"],
           "max_power_w": float(out["power_w"][i0:].max()),
           "tau_swing_rms_Nm": float(np.sqrt(np.mean(tau**2))),
           "omega_rel_rms_rad_s": float(np.sqrt(np.mean(res.omega_rel[i0:] ** 2))),
           "power_formula": "P = N_1 c omega_rel^2, mean from settle_s to the end"}
    dump_json(args.out, doc)
    print(f"{args.waves} waves hs {hs:g} m, tp {tp:g} s, {duration:g} s (seed {args.seed}), "
          f"tau_swing RMS {doc['tau_swing_rms_Nm']:.3g} N m, damping {args.damping:g} "
          f"N m s/rad: mean absorbed power {out['mean_power_w']:.4g} W (after "
          f"{out['settle_s']:g} s) -> {args.out}")
    if args.html:
        from ..reports.bode import power_series_figure, write_figures_html

        fig = power_series_figure(t, tau, res.omega_rel, out["power_w"],
                                  title=f"{args.waves} waves: absorbed power "
                                        f"(mean {out['mean_power_w']:.4g} W)")
        write_figures_html(args.html, [fig], "ipwec: PTO power in irregular waves",
                           [doc["power_formula"] + "; torque = gain x wave elevation "
                            "(an excitation model, not hydrodynamics)."])
        print(f"figure -> {args.html}")
    return 0


def add_power_commands(sub) -> None:
    """The bode and power sub-commands."""
    b = sub.add_parser("bode", help="Bode plot and natural frequencies of the LTI model")
    add_config_arg(b, help=None)
    b.add_argument("--params", help="parameter JSON (default: the paper's estimates)")
    b.add_argument("--fmin", type=float, default=0.05, help="lowest frequency, Hz")
    b.add_argument("--fmax", type=float, default=3.0, help="highest frequency, Hz")
    b.add_argument("--n", type=int, default=400, help="number of log-spaced frequencies")
    b.add_argument("--out", help="BODE.html: the figure (self-contained)")
    b.add_argument("--json", help="BODE.json: frequencies, magnitude and phase per pair")
    b.set_defaults(func=_cmd_bode)

    p = sub.add_parser("power", help="power absorbed by a damper PTO (map or irregular waves)")
    add_config_arg(p, help="rig configuration (only system has a drive and a generator)")
    p.add_argument("--params", help="parameter JSON (default: the paper's estimates)")
    p.add_argument("--dampings", help="map: PTO dampings c, N m s/rad (lo:hi:n or a,b,c)")
    p.add_argument("--frequencies", help="map: drive frequencies, Hz (lo:hi:n or a,b,c)")
    p.add_argument("--amplitude", type=float, help="map: tau_swing sine amplitude, N m")
    p.add_argument("--periods", type=int, default=10,
                   help="map: steady-state periods averaged (default 10)")
    p.add_argument("--waves", choices=("jonswap", "pm"), help="irregular waves: spectrum")
    p.add_argument("--hs", type=float, help="waves: significant wave height, m")
    p.add_argument("--tp", type=float, help="waves: peak period, s")
    p.add_argument("--gamma", type=float, default=3.3, help="waves: JONSWAP peak factor")
    p.add_argument("--gain", type=float,
                   help="waves: pitch torque per m of elevation, N m/m (default 8)")
    p.add_argument("--duration", type=float, help="waves: record length, s")
    p.add_argument("--seed", type=int, default=1, help="waves: random-phase seed")
    p.add_argument("--damping", type=float, help="waves: PTO damping c, N m s/rad")
    p.add_argument("--settle", type=float,
                   help="settling time before averaging, s (default: automatic)")
    p.add_argument("--dt", type=float, default=1e-3, help="sample interval, s")
    p.add_argument("--out", required=True, help="POWER.json")
    p.add_argument("--html", help="also write a figure (self-contained HTML)")
    p.set_defaults(func=_cmd_power)
