"""The ``ipwec gap`` and ``ipwec gap-benchmark`` commands."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..core.errors import IpwecError
from .common import (add_config_arg, add_scheduler_arg, executor_from_args, load_params,
                     progress_printer, read_trials)

__all__ = ["add_gap_commands"]


def _cmd_gap(args) -> int:
    from ..gap.diagnosis import diagnose
    from ..reports.gap import write_gap_html
    from ..reports.page import dump_json

    train = read_trials(args.train, args.config)
    validate = read_trials(args.validate, args.config)
    baseline = load_params(args.config, args.params) if args.params else None
    effects = [e.strip() for e in args.effects.split(",")] if args.effects else None
    print(f"diagnosing the {args.config} model on {len(train)} training and "
          f"{len(validate)} validation trial(s)", file=sys.stderr)
    ex = executor_from_args(args)
    try:
        res = diagnose(args.config, list(train.values()), list(validate.values()),
                       baseline=baseline, effects=effects, progress=progress_printer(),
                       executor=ex)
    finally:
        ex.close()
    doc = res.document
    dump_json(args.out, doc)
    v, s = doc["verdict"], doc["shrink"]
    label = " + ".join(f"{e['effect']} at {e['location']}" for e in v["effects"]) or v["effect"]
    print(f"verdict: {label} (confidence {v['confidence']:.2f})")
    print(f"where: {doc['where'].get('summary', '')}")
    for c in doc["candidates"][:5]:
        sc = ("screened only" if c["score"] is None
              else f"closes {100 * c['score']:.1f} % of the gap")
        pars = ", ".join(f"{k}={val:.4g}" for k, val in c["params"].items())
        print(f"  {c['effect']:18s} {c['location']:9s} dBIC {c['screen_dbic']:9.1f}  {sc}"
              f"  ({pars})")
    for ch in s["fit_before"]:
        print(f"  validation {ch:12s} fit {s['fit_before'][ch]:7.3f} % -> "
              f"{s['fit_after'][ch]:7.3f} % (ceiling {s['fit_ceiling'][ch]:7.3f} %)")
    print(f"gap closed: {s['closure_pct']:.1f} %; {doc['timings']['total_s']:.1f} s -> {args.out}")
    if args.html:
        write_gap_html(args.html, res)
        print(f"report: {args.html}")
    return 0


def _cmd_gap_benchmark(args) -> int:
    from ..gap.benchmark import format_benchmark, run_benchmark

    if args.cases < 1:
        raise IpwecError("--cases must be at least 1")
    configs = [args.config] if args.config else ["pendulum", "system", "swing"]
    results = []
    for cfg in configs:
        print(f"gap-benchmark {cfg}: {args.cases} hidden cases, seed {args.seed}", flush=True)
        res = run_benchmark(cfg, args.cases, args.seed, duration=args.duration,
                            progress=lambda line: print("  " + line, flush=True))
        print(format_benchmark(res), flush=True)
        results.append(res)
    if args.out:
        Path(args.out).write_text(json.dumps(results, indent=1) + "\n")
    return 0


def add_gap_commands(sub) -> None:
    from ..core.effects import CATALOGUE

    g = sub.add_parser("gap", help="diagnose the sim-to-real gap of a model on trials",
                       description="Where the model misses, which catalogue effect explains "
                       "it and how much of the gap it closes on the validation trials. Takes "
                       "about a minute for 3 x 600 s pendulum trials, a few for system.")
    add_config_arg(g, help=None)
    g.add_argument("--train", nargs="+", required=True, help="training trial CSVs")
    g.add_argument("--validate", nargs="+", required=True,
                   help="validation trial CSVs (scored, never fitted)")
    g.add_argument("--params", help="baseline parameter JSON (default: identify it on --train)")
    g.add_argument("--effects", help="comma-separated catalogue effects to consider (default "
                   "all): " + ", ".join(CATALOGUE))
    g.add_argument("--out", required=True, help="REPORT.json")
    g.add_argument("--html", help="also write an HTML report with plots")
    add_scheduler_arg(g)
    g.set_defaults(func=_cmd_gap)

    b = sub.add_parser("gap-benchmark", help="blinded self-check of the gap diagnosis")
    b.add_argument("--cases", type=int, default=40)
    b.add_argument("--seed", type=int, default=1)
    add_config_arg(b, required=False, help="default: pendulum, system, swing")
    b.add_argument("--duration", type=float, help="shorter trials for a quick look, s")
    b.add_argument("--out", help="write every case and the summary as JSON")
    b.set_defaults(func=_cmd_gap_benchmark)
