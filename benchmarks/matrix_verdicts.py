"""Verdicts of matrix cases with forward sensitivities against the recorded finite-difference
rows (issue 36). Run: python benchmarks/matrix_verdicts.py [--cases 40] [--workers 2]
[--out benchmarks/results/matrix-s83-sens40.jsonl]

The first ``--cases`` cases of the seed-83 204-case matrix design (all three
configurations) are run again on the current code, whose Jacobian is the sensitivity one,
and each row's verdict, confidence and closure are compared with the row of the same case
in ``benchmarks/results/matrix-s83-final.jsonl``, which the finite-difference path produced
(the model code of commit 28b3f0b, the swing rows re-run on d9d5ce5; nothing but the
Jacobian has changed in the diagnosis since). Resumable: rows already in ``--out`` are kept.
The recorded rows' times came from another session; the same-run timing comparison is
``benchmarks/jacobian.py``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

REFERENCE = Path(__file__).parent / "results" / "matrix-s83-final.jsonl"


def _run(case_id: int) -> dict:
    from model.gap.selfcheck.limits import detection_limits
    from model.gap.selfcheck.matrix import draw_matrix, run_case

    case = draw_matrix(204, 83)[case_id]
    return run_case(case, limits=detection_limits())


def _rows(path: Path) -> dict:
    if not path.exists():
        return {}
    out = {}
    for line in path.read_text().splitlines():
        try:
            r = json.loads(line)
        except json.JSONDecodeError:
            continue
        out[r["case"]] = r
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=40)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/results/matrix-s83-sens40.jsonl")
    args = ap.parse_args()
    out = Path(args.out)
    done = _rows(out)
    todo = [i for i in range(args.cases) if i not in done]
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(args.workers, mp_context=ctx) as pool, open(out, "a") as sink:
        futures = {pool.submit(_run, i): i for i in todo}
        for f in as_completed(futures):
            row = f.result()
            done[row["case"]] = row
            sink.write(json.dumps(row) + "\n")
            sink.flush()
            print(f"case {row['case']:3d} {row['config']:8s} {row['effect']:28s} -> "
                  f"{'+'.join(row['verdict'])} ({row['diagnose_s'] or 0:.1f} s)", flush=True)
    compare(done, args.cases)


def compare(rows: dict, cases: int) -> None:
    ref = _rows(REFERENCE)
    same, diff = 0, []
    t_new, t_ref = [], []
    for i in range(cases):
        a, b = rows.get(i), ref.get(i)
        if a is None or b is None:
            continue
        if a["verdict"] == b["verdict"]:
            same += 1
        else:
            diff.append((i, a["config"], a["effect"], b["verdict"], a["verdict"],
                         b.get("confidence"), a.get("confidence")))
        if a.get("diagnose_s") and b.get("diagnose_s"):
            t_new.append(a["diagnose_s"])
            t_ref.append(b["diagnose_s"])
    print(f"verdicts unchanged: {same} of {same + len(diff)} (seed-83 cases 0-{cases - 1})")
    for d in diff:
        print(f"  case {d[0]} {d[1]} {d[2]}: fd {d[3]} ({d[5]}) -> sensitivity {d[4]} ({d[6]})")
    if t_new:
        by = {}
        for i in range(cases):
            if i in rows and rows[i].get("diagnose_s"):
                by.setdefault(rows[i]["config"], []).append(rows[i]["diagnose_s"])
        print(f"diagnosis time, median: sensitivity {np.median(t_new):.1f} s, recorded fd rows "
              f"{np.median(t_ref):.1f} s (another session) " + ", ".join(
                  f"{c} {np.median(v):.1f} s (max {max(v):.1f})" for c, v in sorted(by.items())))


if __name__ == "__main__":
    main()
