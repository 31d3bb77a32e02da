"""The ``ipwec sweep`` command: RMSE, fit and THD maps over amplitude x frequency."""

from __future__ import annotations

import sys

import numpy as np

from ..core.errors import IpwecError
from ..data.grids import parse_grid
from .common import (add_config_arg, add_scheduler_arg, executor_from_args, load_params,
                     progress_printer)

__all__ = ["add_sweep_commands"]

#: largest grid the command accepts (amplitudes x frequencies)
MAX_POINTS = 10_000


def _cmd_sweep(args) -> int:
    from ..reports.page import dump_json
    from ..analysis.sweep import DEFAULT_GRID, DEFAULT_INPUT, sweep
    from ..reports.sweep import write_sweep_html

    params = load_params(args.config, args.params)
    inp = args.input or DEFAULT_INPUT[args.config]
    (a0, a1), (f0, f1) = DEFAULT_GRID.get(inp, DEFAULT_GRID["tau_swing"])
    amps = parse_grid(args.amplitudes or f"{a0}:{a1}:20", "--amplitudes")
    freqs = parse_grid(args.frequencies or f"{f0}:{f1}:20", "--frequencies")
    if amps.size * freqs.size > MAX_POINTS:
        raise IpwecError(f"--amplitudes x --frequencies: {amps.size} x {freqs.size} points, "
                         f"more than the {MAX_POINTS} this command runs")
    print(f"sweeping {args.config}: sine on {inp}, {amps.size} amplitudes x {freqs.size} "
          f"frequencies, nonlinear and linear to steady state", file=sys.stderr)
    ex = executor_from_args(args)
    try:
        res = sweep(args.config, params, amps, freqs, input=inp, tol=args.tol,
                    max_time=args.max_time, progress=progress_printer(), executor=ex)
    finally:
        ex.close()
    doc = res.to_dict()
    dump_json(args.out, doc)
    print(f"{res.elapsed_s:.1f} s, {res.info['simulations']} runs, steady state at "
          f"{int(res.steady.sum())}/{res.steady.size} points, {len(res.flags)} flagged "
          f"-> {args.out}")
    for ch in res.channels:
        unit = "deg" if ch.startswith("theta") else "deg/s"
        r = res.rmse[ch]
        if np.all(np.isnan(r)):
            continue
        i, j = np.unravel_index(np.nanargmax(r), r.shape)
        k, m = np.unravel_index(np.nanargmax(res.thd[ch]), r.shape)
        print(f"  {ch:12s} RMSE max {r[i, j]:.4g} {unit} at {amps[i]:.3g} N m, "
              f"{freqs[j]:.3g} Hz; THD max {res.thd[ch][k, m]:.3g} % at {amps[k]:.3g} N m, "
              f"{freqs[m]:.3g} Hz")
    if args.html:
        write_sweep_html(args.html, [doc])
        print(f"maps: {args.html}")
    return 0


def add_sweep_commands(sub) -> None:
    """The sweep sub-command."""
    s = sub.add_parser("sweep", help="RMSE / fit / THD maps of linear vs nonlinear")
    add_config_arg(s, help=None)
    s.add_argument("--input", choices=("tau_swing", "tau_gen"),
                   help="driven input (default: tau_swing, or tau_gen for pendulum)")
    s.add_argument("--amplitudes", help="N m: lo:hi:n or a,b,c (default: 20 over the "
                   "configuration's default range)")
    s.add_argument("--frequencies", help="Hz: lo:hi:n or a,b,c (default 0.1:1.5:20)")
    s.add_argument("--params", help="parameter JSON (default: the paper's estimates)")
    s.add_argument("--tol", type=float, default=1e-3,
                   help="steady when successive periods differ by less than this share")
    s.add_argument("--max-time", type=float, default=1500.0,
                   help="give up on steady state after this many seconds simulated")
    s.add_argument("--out", required=True, help="SWEEP.json")
    s.add_argument("--html", help="also write the heatmaps as HTML")
    add_scheduler_arg(s)
    s.set_defaults(func=_cmd_sweep)
