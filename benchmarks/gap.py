"""Gap-diagnosis benchmark (issue 4). Run: python benchmarks/gap.py [--cases N] [--config C]
[--duration S]

Runs ``ipwec gap-benchmark``'s blinded self-check: hidden cases from the bench emulator at
the paper's protocol (pendulum 3 x 600 s + 1 validation, system and swing 3 x 750 s + 1, at
1 kHz), each diagnosed without being told its effect. Prints every case, the confusion
table, top-1 accuracy on single-effect cases, 'none' on no-effect cases, the median gap
closure and the time per case. The baseline method, in the same run, is the fast screen
alone (its best candidate, no re-identification); the time baseline is the plain
identification every case starts with.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from model.gap.selfcheck.benchmark import format_benchmark, run_benchmark


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=40)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--config", action="append", choices=("pendulum", "system", "swing"))
    ap.add_argument("--duration", type=float,
                    help="trial length, s (default: the protocol's; the issue-19 time budget "
                         "is for 3 x 300 s training trials)")
    ap.add_argument("--out", help="JSON with every case")
    args = ap.parse_args()
    results = []
    for cfg in args.config or ["pendulum", "system", "swing"]:
        print(f"{cfg}: {args.cases} hidden cases, seed {args.seed}", flush=True)
        res = run_benchmark(cfg, args.cases, args.seed, duration=args.duration,
                            progress=lambda line: print("  " + line, flush=True))
        print(format_benchmark(res), flush=True)
        results.append(res)
    if args.out:
        Path(args.out).write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
