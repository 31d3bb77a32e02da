"""The ``ipwec gap`` and ``ipwec gap-benchmark`` commands."""

from __future__ import annotations

import json
import sys
from contextlib import contextmanager
from pathlib import Path

from ..core.errors import ConfigError, IpwecError
from .common import (add_bound_arg, add_config_arg, add_scheduler_arg, add_trial_format_args,
                     executor_from_args, load_params, parse_bounds, progress_printer,
                     read_trials, trial_format)

__all__ = ["add_gap_commands"]


def _cmd_gap(args) -> int:
    from ..gap import GapRules, diagnose
    from ..reports.gap import effect_shares, held_out_sentence, write_gap_html
    from ..reports.page import dump_json

    from ..core.params import check_bounds, initial_params

    fmt = trial_format(args)
    train = read_trials(args.train, args.config, fmt)
    validate = read_trials(args.validate, args.config, fmt)
    bounds = parse_bounds(args.bound)
    baseline = load_params(args.config, args.params, bounds) if args.params else None
    # without a baseline it is identified: from the paper's initial values, in these bounds
    initial = (initial_params(args.config).replace(bounds=check_bounds(args.config, bounds))
               if bounds and baseline is None else None)
    effects = [e.strip() for e in args.effects.split(",")] if args.effects else None
    print(f"diagnosing the {args.config} model on {len(train)} training and "
          f"{len(validate)} validation trial(s)", file=sys.stderr)
    ex = executor_from_args(args)
    try:
        res = diagnose(args.config, list(train.values()), list(validate.values()),
                       baseline=baseline, initial=initial, effects=effects,
                       progress=progress_printer(),
                       executor=ex, rules=GapRules(discover=args.discover))
    finally:
        ex.close()
    doc = res.document
    dump_json(args.out, doc)
    v, s = doc["verdict"], doc["shrink"]
    label = " + ".join(f"{e['effect']} at {e['location']}" for e in v["effects"]) or v["effect"]
    print(f"verdict: {label} (confidence {v['confidence']:.2f}; decided by "
          f"{v.get('decided_by', 'free-run simulation')})")
    if v.get("note"):
        print(f"note: {v['note']}")
    for r in v.get("equivalent") or []:
        print(f"cannot be told apart: {r['of']} and {r['effect']} at {r['location']} (the "
              f"same outputs once {', '.join(r['with'])} change)")
    for r in v.get("cannot_exclude") or []:
        print(f"cannot exclude: {r['effect']} at {r['location']} (the baseline's "
              f"{', '.join(r['absorbed_by'])} reproduce it exactly)")
    if doc.get("discovery"):
        from ..reports.discovery import discovery_sentence
        print(f"beyond the catalogue: {discovery_sentence(doc['discovery'])}")
    print(f"where: {doc['where'].get('summary', '')}")
    print(f"evidence carried by: {s.get('evidence_channel') or 'no channel'}; stability: "
          f"{doc['where'].get('stability', {}).get('summary', 'n/a')}")
    for c in doc["candidates"][:5]:
        sc = ("screened only" if c["score"] is None
              else f"closes {100 * c['score']:.1f} % of the gap")
        pars = ", ".join(f"{k}={val:.4g}" for k, val in c["params"].items())
        print(f"  {c['effect']:18s} {c['location']:9s} dBIC {c['screen_dbic']:9.1f}  {sc}"
              f"  ({pars})")
    ratio = s.get("residual_to_floor_per_channel", {})
    for ch in s["fit_before"]:
        r = ratio.get(ch)
        print(f"  validation {ch:12s} fit {s['fit_before'][ch]:7.3f} % -> "
              f"{s['fit_after'][ch]:7.3f} % (ceiling {s['fit_ceiling'][ch]:7.3f} %)"
              + ("" if r is None else f"; residual {r:.3g} x its floor"))
    part = " on the selection part" if s.get("part") == "selection" else ""
    print(f"gap closed: {s['closure_pct']:.1f} %{part}; {doc['timings']['total_s']:.1f} s -> "
          f"{args.out}")
    print(held_out_sentence(doc))
    for r in effect_shares(doc):
        print(f"  {r['effect']}: adds {r['share_pct']:.1f} % (held-out closure "
              f"{r['closure_pct']:.1f} % [{r['closure_interval_pct'][0]:.1f}, "
              f"{r['closure_interval_pct'][1]:.1f}], residual {r['residual_to_floor']:.3g} x "
              f"its floor)")
    for r in doc["baseline"].get("bounds_widened") or []:
        (a, b), (c, d) = r["bounds_before"], r["bounds_after"]
        after = r.get("value_after")
        print(f"  baseline bound widened: {r['parameter']} on its {r['at']} bound "
              f"{r['value_before']:.4g}; range [{a:g}, {b:g}] -> [{c:g}, {d:g}]"
              + ("" if after is None else f", identified again at {after:.4g}"))
    if doc["baseline"].get("at_bound"):
        print(f"  still on a bound: {', '.join(doc['baseline']['at_bound'])}")
    if args.html:
        write_gap_html(args.html, res)
        print(f"report: {args.html}")
    return 0


def _cmd_gap_benchmark(args) -> int:
    from ..gap.selfcheck.benchmark import format_benchmark, run_benchmark

    if sum(map(bool, (args.matrix, args.detection, args.outside))) > 1:
        raise IpwecError("--matrix, --detection and --outside are separate runs; give one "
                         "of them")
    if args.catalogue is not None and not args.outside:
        raise IpwecError("--catalogue is an option of --outside")
    if args.workers < 1:
        raise IpwecError(f"--workers must be at least 1, got {args.workers}")
    if args.reps is not None and not args.detection:
        raise IpwecError("--reps is an option of --detection")
    if args.json and not (args.matrix or args.outside):
        raise IpwecError("--json is an option of --matrix and --outside")
    if args.budget and not args.matrix:
        raise IpwecError("--budget is an option of --matrix")
    if args.bench != "own" and not args.matrix:
        raise IpwecError("--bench is an option of --matrix")
    if args.save_limits and not args.detection:
        raise IpwecError("--save-limits is an option of --detection")
    if args.search and not args.detection:
        raise IpwecError("--search is an option of --detection")
    if args.predict and not args.detection:
        raise IpwecError("--predict is an option of --detection")
    for opt, val in (("--workers", args.workers != 1), ("--scheduler", args.scheduler)):
        if val and not (args.matrix or args.detection or args.outside):
            raise IpwecError(f"{opt} is an option of --matrix, --detection and --outside")
    if args.outside:
        return _outside(args)
    if args.matrix:
        return _matrix(args)
    if args.detection:
        return _detection(args)
    cases = 40 if args.cases is None else args.cases
    if cases < 1:
        raise IpwecError("--cases must be at least 1")
    configs = [args.config] if args.config else ["pendulum", "system", "swing"]
    results = []
    for cfg in configs:
        print(f"gap-benchmark {cfg}: {cases} hidden cases, seed {args.seed}", flush=True)
        res = run_benchmark(cfg, cases, args.seed, duration=args.duration,
                            progress=lambda line: print("  " + line, flush=True))
        print(format_benchmark(res), flush=True)
        results.append(res)
    if args.out:
        Path(args.out).write_text(json.dumps(results, indent=1) + "\n")
    return 0


def _check_out(path: str | None) -> None:
    if path and not Path(path).resolve().parent.is_dir():
        raise IpwecError(f"--out: folder {Path(path).parent} does not exist")


@contextmanager
def _engine(args):
    """The executor the cases run on: the Dask cluster of --scheduler (else
    $IPWEC_DASK_SCHEDULER), else --workers local processes; closed on leaving."""
    ex = executor_from_args(args, workers=args.workers)
    try:
        yield ex
    finally:
        ex.close()


@contextmanager
def _out_named():
    """A resumed --out file of another design is refused as an --out error."""
    try:
        yield
    except ConfigError as exc:
        if "another design" in str(exc):
            raise IpwecError(f"--out: {exc}") from None
        raise


def _detection_line(r) -> None:
    print(f"  {r['effect']}@{r['location']} x{r['factor']:g} rep {r['rep']}: "
          f"{'found' if r['found'] else 'missed'} ({'+'.join(r['verdict'])}, "
          f"{r['elapsed_s']:.1f} s)" + (f" error: {r['error']}" if r.get("error") else ""),
          file=sys.stderr, flush=True)


def _foreign_matrix(args) -> int:
    """The matrix on the foreign bench (model.gap.selfcheck.foreign_matrix)."""
    from ..gap.selfcheck.foreign_matrix import format_foreign, run_foreign_matrix

    cases = 240 if args.cases is None else args.cases
    if cases < 1:
        raise IpwecError(f"--cases must be at least 1, got {cases}")
    _check_out(args.out)

    def show(r):
        print(f"  case {r['case']:4d} {r['config']:8s} {r['kind']:8s} {r['sensors']:5s} "
              f"{'+'.join(r['truth']) or 'none':40s} -> {'+'.join(r['verdict']):40s} "
              f"{r['elapsed_s']:6.1f} s" + (f"  error: {r['error']}" if r.get("error") else ""),
              file=sys.stderr, flush=True)

    with _engine(args) as ex, _out_named():
        print(f"gap matrix on the foreign bench: {cases} cases, seed {args.seed}, on "
              f"{ex.describe()}" + (f", rows -> {args.out} (resumes)" if args.out else ""),
              file=sys.stderr, flush=True)
        res = run_foreign_matrix(cases, args.seed, executor=ex, progress=show, out=args.out,
                                 budget=args.budget)
    if args.json:
        print(json.dumps(res["summary"], indent=1))
    else:
        print(format_foreign(res["summary"]))
    return 0


def _matrix(args) -> int:
    from ..gap.selfcheck.matrix import format_matrix, run_matrix

    if args.bench == "foreign":
        return _foreign_matrix(args)
    cases = 60 if args.cases is None else args.cases
    if cases < 1:
        raise IpwecError(f"--cases must be at least 1, got {cases}")
    for opt, val in (("--config", args.config), ("--duration", args.duration)):
        if val is not None:
            raise IpwecError(f"{opt} is not an option of --matrix (the matrix varies it)")
    _check_out(args.out)

    def show(r):
        print(f"  case {r['case']:4d} {r['config']:8s} {r['effect']:28s} -> "
              f"{'+'.join(r['verdict']):28s} {r['elapsed_s']:6.1f} s"
              + (f"  error: {r['error']}" if r.get("error") else ""), file=sys.stderr,
              flush=True)

    with _engine(args) as ex, _out_named():
        print(f"gap matrix: {cases} cases, seed {args.seed}, on {ex.describe()}"
              + (f", rows -> {args.out} (resumes)" if args.out else ""), file=sys.stderr,
              flush=True)
        res = run_matrix(cases, args.seed, executor=ex, progress=show, out=args.out)
        summaries = {"paper_budget": res["summary"]}
        if args.budget:
            summaries["case_budget"] = _case_budget_summary(args, cases, res, ex)
    if args.json:
        print(json.dumps(summaries if args.budget else res["summary"], indent=1))
        return 0
    print(format_matrix(res["summary"]))
    if args.budget:
        print("\njudged against each case's own limit (the paper-budget limit x the case's "
              "budget ratio, model.gap.selfcheck.budget):")
        print(format_matrix(summaries["case_budget"]))
    _print_detection_table()
    return 0


def _outside(args) -> int:
    """``--outside``: the discovery's self-check on forces outside the catalogue."""
    from ..gap.selfcheck.outside import format_outside, run_outside

    cases = 24 if args.cases is None else args.cases
    catalogue = 6 if args.catalogue is None else args.catalogue
    if cases < 0 or catalogue < 0 or cases + catalogue < 1:
        raise IpwecError("--cases and --catalogue must be at least 0, and one of them at "
                         "least 1")
    for opt, val in (("--config", args.config), ("--duration", args.duration)):
        if val is not None:
            raise IpwecError(f"{opt} is not an option of --outside (the design sets it)")
    _check_out(args.out)

    def show(r):
        what = r["force"] or "catalogue " + "+".join(r.get("truth", []))
        got = r.get("formula") or "+".join(r.get("verdict", []))
        print(f"  case {r['case']:4d} {r['config']:8s} {what:28s} -> {got} "
              + (f"({r['closure_pct']:.0f} %)" if r.get("closure_pct") is not None else "")
              + (f" error: {r['error']}" if r.get("error") else ""), file=sys.stderr,
              flush=True)

    with _engine(args) as ex, _out_named():
        print(f"gap outside: {cases} hidden forces, {catalogue} catalogue cases, seed "
              f"{args.seed}, on {ex.describe()}", file=sys.stderr, flush=True)
        res = run_outside(cases, args.seed, catalogue=catalogue, executor=ex, progress=show,
                          out=args.out)
    if args.json:
        print(json.dumps(res["summary"], indent=1))
    else:
        print(format_outside(res["summary"]))
    return 0


def _case_budget_summary(args, cases: int, res: dict, ex) -> dict:
    """``--budget``: each effect case's budget ratio (rows -> OUT-budget.jsonl beside
    ``--out``), and the matrix judged against each case's own limit."""
    from ..gap.selfcheck.budget import budget_ratios, run_budgets
    from ..gap.selfcheck.matrix import summarise_matrix

    out = None if args.out is None else str(Path(args.out).with_suffix("")) + "-budget.jsonl"
    print("budget of each effect case's design" + (f" -> {out} (resumes)" if out else ""),
          file=sys.stderr, flush=True)

    def show(r):
        print(f"  case {r['case']:4d} {r['effect']:28s} ratio "
              f"{'n/a' if r['ratio'] is None else format(r['ratio'], '.3g')}"
              + (f"  error: {r['error']}" if r.get("error") else ""), file=sys.stderr,
              flush=True)

    with _out_named():
        rows = run_budgets(cases, args.seed, executor=ex, out=out, progress=show)
    return summarise_matrix(res["rows"], res["limits"], budget_ratios(rows))


def _print_detection_table() -> None:
    """The measured detection limits beside the matrix (when ``--detection --save-limits``
    has written them), and the predicted ones (when benchmarks/detection.py has: the
    screen's limits, lower bounds of the diagnosis')."""
    from ..gap.selfcheck.limits import PREDICTED_FILE, detection_limits, format_limits, packaged
    from ..gap.selfcheck.predicted import format_predicted

    measured = detection_limits()
    if measured:
        print("\n" + format_limits(measured))
    path = packaged(PREDICTED_FILE)
    if path.is_file():
        doc = json.loads(path.read_text())
        print("\n" + format_predicted(list(doc["predictions"].values()),
                                      doc.get("verifications")))
    else:
        print(f"\n(no predicted detection limits: run python benchmarks/detection.py -> {path})")


def _predict(args) -> int:
    """``--detection --predict``: the predicted limits, verified with --reps cases of two
    effects per configuration when --reps is given."""
    from ..gap.selfcheck.predicted import format_predicted, predict_limits, verify_limits

    for opt, val in (("--out", args.out), ("--save-limits", args.save_limits)):
        if val:
            raise IpwecError(f"{opt} is not an option of --predict (a prediction is not a "
                             "measured limit)")
    if args.reps is not None and args.reps < 1:
        raise IpwecError(f"--reps must be at least 1, got {args.reps}")
    configs = [args.config] if args.config else ["pendulum", "system", "swing"]
    preds, vers = [], {}
    for cfg in configs:
        print(f"predicting the detection limits of {cfg} (one no-effect case)",
              file=sys.stderr, flush=True)
        preds.append(predict_limits(cfg, seed=args.seed))
    if args.reps:
        with _engine(args) as ex:
            for cfg, pred in zip(configs, preds):
                vers[cfg] = verify_limits(cfg, pred, reps=args.reps, executor=ex,
                                          progress=_detection_line)
    print(format_predicted(preds, vers), flush=True)
    return 0


def _detection(args) -> int:
    from ..gap.selfcheck.detection import detection_power, format_detection
    from ..gap.selfcheck.limits import save_limits
    from ..gap.selfcheck.limit_search import detection_bisection

    if args.cases is not None or args.duration is not None:
        raise IpwecError("--cases and --duration are not options of --detection (it runs "
                         "--reps cases per ladder level at the paper's protocol)")
    if args.predict:
        return _predict(args)
    search = args.search or "bisection"
    reps = (3 if search == "bisection" else 10) if args.reps is None else args.reps
    if reps < 1:
        raise IpwecError(f"--reps must be at least 1, got {reps}")
    _check_out(args.out)
    configs = [args.config] if args.config else ["pendulum", "system", "swing"]
    with _engine(args) as ex:
        for cfg in configs:
            out = args.out if len(configs) == 1 or not args.out else \
                str(Path(args.out).with_suffix("")) + f".{cfg}.jsonl"
            print(f"detection power {cfg} ({search}): {reps} case(s) per level, on "
                  f"{ex.describe()}" + (f", rows -> {out} (resumes)" if out else ""),
                  file=sys.stderr, flush=True)
            with _out_named():
                run = detection_bisection if search == "bisection" else detection_power
                res = run(cfg, reps=reps, seed=args.seed, executor=ex, out=out,
                          progress=_detection_line)
            print(format_detection(res), flush=True)
            if args.save_limits:
                print(f"limits -> {save_limits(res)}", file=sys.stderr)
    return 0


def add_gap_commands(sub) -> None:
    from ..core.effects import CATALOGUE

    g = sub.add_parser("gap", help="diagnose the sim-to-real gap of a model on trials",
                       description="Where the model misses, which catalogue effect explains "
                       "it and how much of the gap it closes on the validation trials. Takes "
                       "about a minute for 3 x 600 s pendulum trials, a few for system.")
    add_config_arg(g, help=None)
    g.add_argument("--train", nargs="+", required=True,
                   help="training trial files (CSV, Parquet, MATLAB .mat)")
    g.add_argument("--validate", nargs="+", required=True,
                   help="validation trial files (scored, never fitted)")
    g.add_argument("--params", help="baseline parameter JSON (default: identify it on --train)")
    add_bound_arg(g)
    add_trial_format_args(g)
    g.add_argument("--effects", help="comma-separated catalogue effects to consider (default "
                   "all): " + ", ".join(CATALOGUE))
    g.add_argument("--out", required=True, help="REPORT.json")
    g.add_argument("--html", help="also write an HTML report with plots")
    g.add_argument("--discover", choices=("auto", "always", "never"), default="auto",
                   help="look for a force beyond the catalogue: auto (when no catalogue "
                   "effect closes two thirds of a significant gap; default), always, never")
    add_scheduler_arg(g)
    g.set_defaults(func=_cmd_gap)

    b = sub.add_parser(
        "gap-benchmark", help="blinded self-check of the gap diagnosis",
        description="Hidden cases from the bench emulator, diagnosed blind. Default: the "
        "paper's protocol per configuration. --matrix: a stratified design over "
        "configuration, sensor noise, trial length, excitation, level, sample rate and "
        "effect magnitude. --detection: the smallest magnitude of each effect found 9 "
        "times in 10. --out of --matrix/--detection is a JSON-lines file that a rerun "
        "with the same options resumes. Their cases run whole, on --workers local "
        "processes or on the Dask cluster of --scheduler.")
    b.add_argument("--cases", type=int, help="hidden cases (default 40; --matrix: 60)")
    b.add_argument("--seed", type=int, default=1)
    add_config_arg(b, required=False, help="default: pendulum, system, swing")
    b.add_argument("--duration", type=float, help="shorter trials for a quick look, s")
    b.add_argument("--out", help="write every case and the summary as JSON (--matrix, "
                   "--detection: one JSON line per finished case; resumes)")
    b.add_argument("--matrix", action="store_true", help="run the stratified matrix")
    b.add_argument("--bench", choices=("own", "foreign"), default="own",
                   help="--matrix: the bench emulator the cases come from: ipwec's own, or "
                   "the foreign one written apart from the model (model.foreign: its own "
                   "integrator, effect forms and a bench's sensor chain; default own)")
    b.add_argument("--detection", action="store_true",
                   help="measure the detection limit of every effect")
    b.add_argument("--reps", type=int, help="--detection: cases per ladder level (default 3 "
                   "with --search bisection, 10 with ladder; "
                   "with --predict: cases per verified effect, default none)")
    b.add_argument("--search", choices=("bisection", "ladder"),
                   help="--detection: bisection over the ladder's levels from the predicted "
                   "limit (default; a few levels per effect, 3 cases each) or every level "
                   "(10 cases each; hours)")
    b.add_argument("--predict", action="store_true",
                   help="--detection: predict each limit from the screen of one no-effect "
                   "case (minutes, not hours); --reps N verifies two effects per "
                   "configuration with N real diagnoses at the predicted limit")
    b.add_argument("--workers", type=int, default=1,
                   help="--matrix/--detection/--outside: local worker processes, whole cases "
                   "each (without a Dask scheduler)")
    add_scheduler_arg(b)
    b.add_argument("--json", action="store_true",
                   help="--matrix, --outside: print the summary as JSON")
    b.add_argument("--outside", action="store_true",
                   help="the discovery's self-check: hidden forces outside the catalogue "
                   "(default 24 cases), and catalogue cases diagnosed with and without "
                   "discovery (--catalogue, default 6)")
    b.add_argument("--catalogue", type=int,
                   help="--outside: catalogue cases whose verdicts must not change")
    b.add_argument("--budget", action="store_true",
                   help="--matrix: also judge each case against its own detection limit "
                        "(the paper-budget limit scaled by the screen's predicted limit of "
                        "the case's design over the paper's; one no-effect screen per case)")
    b.add_argument("--save-limits", action="store_true",
                   help="--detection: merge the limits into model/gap/data/detection_limits.json, "
                   "which --matrix reads")
    b.set_defaults(func=_cmd_gap_benchmark)
