"""The ``ipwec identify`` and ``ipwec reproduce`` commands: grey-box identification from
trial files, and the paper's workflow on emulated trials."""

from __future__ import annotations

import sys

from .common import (add_bound_arg, add_config_arg, add_scheduler_arg, add_trial_format_args,
                     executor_from_args, load_params, parse_bounds, progress_printer,
                     read_trials, trial_format)

__all__ = ["add_identify_commands"]


def _cmd_identify(args) -> int:
    from ..core.params import check_bounds, initial_params
    from ..identification.batch import identify_many
    from ..identification.options import IdentifyOptions
    from ..reports.identify import result_document
    from ..reports.page import dump_json

    bounds = parse_bounds(args.bound)
    init = (initial_params(args.config).replace(bounds=check_bounds(args.config, bounds))
            if args.params is None else load_params(args.config, args.params, bounds))
    fmt = trial_format(args)
    sets = [read_trials(paths, args.config, fmt) for paths in args.train]
    validate = read_trials(args.validate, args.config, fmt)
    options = IdentifyOptions(free=args.free.split(",") if args.free else None,
                              fixed=args.fixed.split(",") if args.fixed else None,
                              method=args.method, segment_s=args.segment,
                              regularisation=args.regularisation)
    ex = executor_from_args(args)
    print(f"identifying {args.config} from {' + '.join(str(len(t)) for t in sets)} "
          f"training trial(s)", file=sys.stderr)
    try:
        results = identify_many(args.config, [list(t.values()) for t in sets], options,
                                init=init, executor=ex, progress=progress_printer())
    finally:
        ex.close()
    docs = [result_document(res, train, validate) for res, train in zip(results, sets)]
    if len(docs) > 1:  # a batch: one document per --train set, in order
        dump_json(args.out, {"batch": docs})
        _print_batch(results, docs)
        print(f"-> {args.out}")
        return 0
    dump_json(args.out, docs[0])
    _print_result(results[0], docs[0], args.out)
    return 0


def _print_batch(results, docs) -> None:
    for k, (res, doc) in enumerate(zip(results, docs)):
        print(f"set {k + 1}: {res.method}: {res.iterations} iterations, "
              f"{res.elapsed_s:.1f} s; " + ", ".join(
                  f"{r['name']} {r['estimate']:.6g}" for r in doc["table"] if r["free"]))


def _print_result(res, doc, out) -> None:
    print(f"{res.method}: {res.iterations} iterations, {res.simulations} simulations, "
          f"{res.elapsed_s:.1f} s -> {out}")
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


def _cmd_reproduce(args) -> int:
    from ..reports.reproduce import reproduce

    reproduce(args.out_dir, seed=args.seed, duration=args.duration,
              progress=progress_printer(), levels=args.levels,
              effects=[e for e in (args.effects or "").split(",") if e] or None)
    return 0


#: what the paper's discussion suspects (model.reports.effect_match.DEFAULT_EFFECTS)
_DEFAULT_EFFECTS = ("spring_stiffness:pendulum", "backlash:pendulum", "quadratic_drag:pendulum",
                    "quadratic_drag:swing")


def add_identify_commands(sub) -> None:
    """The identify and reproduce sub-commands."""
    i = sub.add_parser("identify", help="grey-box identification from trials")
    add_config_arg(i)
    i.add_argument("--train", nargs="+", action="append", required=True,
                   help="training trial files (CSV, Parquet, MATLAB .mat); repeat --train for "
                   "a batch of identifications (one result per set, run as parallel tasks on "
                   "a Dask scheduler)")
    i.add_argument("--validate", nargs="*", default=[], help="validation trial files")
    grp = i.add_mutually_exclusive_group()
    grp.add_argument("--free", help="comma-separated parameters to estimate")
    grp.add_argument("--fixed", help="comma-separated parameters to hold")
    i.add_argument("--params", help="initial values and bounds (default: the paper's)")
    add_bound_arg(i)
    add_trial_format_args(i)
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
    r.add_argument("--levels", choices=("paper", "default"), default="paper",
                   help="trial levels: calibrated to the output levels the paper's Tables "
                        "A.2 and A.3 imply (default), or the protocol's unscaled signals")
    r.add_argument("--effects", nargs="?", const=",".join(_DEFAULT_EFFECTS),
                   help="comma-separated NAME:LOCATION effects whose magnitudes that give the "
                        "paper's nonlinear fits are searched per configuration (alone: "
                        + ", ".join(_DEFAULT_EFFECTS) + ")")
    r.set_defaults(func=_cmd_reproduce)
