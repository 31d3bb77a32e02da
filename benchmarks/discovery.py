"""Discovery time benchmark (issue 20). Run: python benchmarks/discovery.py [--cases N]
[--config pendulum] [--seed S]

Hidden forces outside the catalogue (``model.gap.selfcheck.outside``'s design, the configuration
given), 3 x 300 s training trials and one validation trial. Each case is diagnosed twice in
the same run: with discovery off (``discover="never"``, the baseline) and on (``auto``).
Prints per case both wall times, what discovery added, its own stages (signatures, refits,
refinement, standard errors, closest effect, force check) and what it found; then the
median and largest addition and the ratio of the medians. Timings on this machine are not
asserted anywhere.
"""

from __future__ import annotations

import argparse
import statistics
import time

from model.data.bench import bench_trials
from model.gap.pipeline.diagnosis import diagnose
from model.gap.selfcheck.outside import DURATION, draw_outside, hidden_truth
from model.gap.pipeline.rules import GapRules


def _timed(config, trials, seed, mode):
    t0 = time.perf_counter()
    doc = diagnose(config, [trials[k] for k in ("train_1", "train_2", "train_3")],
                   [trials["validation"]], seed=seed, rules=GapRules(discover=mode)).document
    return doc, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=4)
    ap.add_argument("--seed", type=int, default=71)
    ap.add_argument("--config", default="pendulum", choices=("pendulum", "system", "swing"))
    args = ap.parse_args()
    cases = [c for c in draw_outside(8 * args.cases, args.seed) if c.config == args.config]
    added, off_t, on_t = [], [], []
    for c in cases[:args.cases]:
        truth, term = hidden_truth(c)
        trials = bench_trials(c.config, truth, seed=c.seed, duration=DURATION)
        _timed(c.config, trials, c.case, "never")  # compile and warm the caches
        off, t_off = _timed(c.config, trials, c.case, "never")
        on, t_on = _timed(c.config, trials, c.case, "auto")
        d = on.get("discovery") or {}
        stages = ", ".join(f"{k[:-2]} {v:.1f}" for k, v in d.get("timings", {}).items())
        print(f"case {c.case} {c.force} ({term.kind}, {c.torque_rms:.3f} N m): off "
              f"{t_off:.1f} s, on {t_on:.1f} s, added {t_on - t_off:.1f} s "
              f"[{stages}] -> {d.get('formula') or d.get('reason') or on['verdict']['effect']}"
              + (f" ({d['closure_pct']:.0f} %)" if d.get("found") else ""), flush=True)
        added.append(t_on - t_off)
        off_t.append(t_off)
        on_t.append(t_on)
    if added:
        print(f"{args.config}: discovery added median {statistics.median(added):.1f} s, "
              f"largest {max(added):.1f} s over {len(added)} cases; median time with/without "
              f"{statistics.median(on_t):.1f} / {statistics.median(off_t):.1f} s = "
              f"{statistics.median(on_t) / statistics.median(off_t):.2f}x")


if __name__ == "__main__":
    main()
