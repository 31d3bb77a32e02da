"""Record the gap diagnosis' outputs a refactor must not change. Run:
python benchmarks/gap_outputs.py OUT.json  (``--compare A.json B.json`` prints the difference)

Diagnoses a fixed set of hidden cases on short emulated trials (:data:`CASES`: each
configuration without an effect and with one, and one with discovery forced), baseline
identification included, and writes for each the full result document (``GapResult.document``
without its ``timings`` entries, which are wall-clock seconds) and digests of the result's
trajectories and floors; then the self-check's package data as the diagnosis reads it
(detection limits, predicted factors, the limit each matrix effect is judged against), a
drawn matrix and outside design, and the printed limits table. The file is written with
``json.dumps`` (keys in the order the code produced them); ``--compare`` says whether two
files are byte-identical and, if not, lists every entry that differs. Takes a few minutes
on one core.

The script runs itself with ``PYTHONHASHSEED=0``: a diagnosis depends on the process's
string-hash seed (set iteration order somewhere below the aliased candidates' profile: the
two-effect system case's ``profiled_ratio`` of ``angle_offset@swing`` is 0.9602 with seeds
0-2 and 0.8657 with seed 3), so without a fixed seed two runs of the same code differ.

Imports go through the package's public entry points where it has them and fall back to
the layout before issue 37 (model/gap/*.py side by side), so the same script runs on both.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import os
import sys
import time
from pathlib import Path

if os.environ.get("PYTHONHASHSEED") != "0":  # see the module docstring
    os.environ["PYTHONHASHSEED"] = "0"
    os.execv(sys.executable, [sys.executable, *sys.argv])

import numpy as np

from model.data.bench import bench_trials
from model.gap import GapRules, diagnose

from outputs import _flat  # benchmarks/outputs.py: a document as (path, value) pairs

try:  # issue 37: the self-check in its own room
    from model.gap.selfcheck.cases import draw_case
    from model.gap.selfcheck.limits import (detection_limits, format_limits, limit_factor,
                                            predicted_factors)
    from model.gap.selfcheck.matrix import draw_matrix
    from model.gap.selfcheck.outside import draw_outside
except ImportError:
    from model.gap.benchmark import draw_case  # type: ignore[no-redef]
    from model.gap.detection import (detection_limits, format_limits,  # type: ignore
                                     limit_factor, predicted_factors)
    from model.gap.matrix import draw_matrix  # type: ignore[no-redef]
    from model.gap.outside import draw_outside  # type: ignore[no-redef]

#: (config, case seed, kind, (effect, location) or None, GapRules overrides, the catalogue
#: effects to consider or None for all); the last two: two effects, and an effect left out
#: of the catalogue (a refined baseline, blind refits, "unexplained" and discovery)
CASES = [
    ("swing", 370001, "none", None, {}, None),
    ("swing", 370002, "single", ("quadratic_drag", "swing"), {}, None),
    ("pendulum", 370003, "none", None, {}, None),
    ("pendulum", 370004, "single", ("backlash", "pendulum"), {}, None),
    ("system", 370005, "none", None, {}, None),
    ("system", 370006, "single", ("stribeck_friction", "pendulum"), {}, None),
    ("pendulum", 370007, "single", ("quadratic_drag", "pendulum"), {"discover": "always"}, None),
    ("system", 370008, "two", None, {}, None),
    ("pendulum", 370009, "single", ("quadratic_drag", "pendulum"), {},
     ["backlash", "angle_offset"]),
]
DURATION = 120.0


def _without_timings(doc):
    if isinstance(doc, dict):
        return {k: _without_timings(v) for k, v in doc.items() if k != "timings"}
    if isinstance(doc, list):
        return [_without_timings(v) for v in doc]
    return doc


def _digest(arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(np.asarray(a, float)).tobytes())
    return h.hexdigest()


def _sims_digest(sims: dict) -> dict:
    return {name: _digest([sim.t, sim.outputs]) for name, sim in sims.items()}


def _case(config, seed, kind, effect, overrides, effects) -> dict:
    case = draw_case(config, seed, kind, effect=effect)
    trials = bench_trials(config, case["truth"], seed=seed, duration=DURATION)
    t0 = time.perf_counter()
    res = diagnose(config, [trials[k] for k in ("train_1", "train_2", "train_3")],
                   [trials["validation"]], seed=seed % 100,
                   rules=GapRules(**overrides), effects=effects)
    print(f"  {config} {kind} {effect}: verdict {res.document['verdict']['effect']}, "
          f"{time.perf_counter() - t0:.0f} s", flush=True)
    return {"case": [config, seed, kind, effect, overrides, effects],
            "truth": [e.label for e in case["effects"]],
            "document": _without_timings(res.document),
            "baseline_sims": _sims_digest(res.baseline_sims),
            "augmented_sims": _sims_digest(res.augmented_sims),
            "floors": hashlib.sha256(_json(res.floors).encode()).hexdigest()}


def _selfcheck() -> dict:
    limits = detection_limits()
    matrix = draw_matrix(24, 37)
    keys = sorted({c.effect for c in matrix if c.effect is not None})
    return {
        "detection_limits": limits,
        "predicted_factors": predicted_factors(),
        "limit_factor": {f"{cfg}:{a}@{b}": limit_factor(limits, cfg, (a, b))
                         for cfg in ("swing", "pendulum", "system") for a, b in keys},
        "format_limits": format_limits(limits) if limits else None,
        "matrix": [dataclasses.asdict(c) for c in matrix],
        "outside": [dataclasses.asdict(c) for c in draw_outside(6, 37, catalogue=2)],
    }


def _plain(o):
    """numpy arrays and scalars (the floors' spectra) as JSON lists and numbers."""
    if isinstance(o, (np.ndarray, np.generic)):
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def _json(doc) -> str:
    return json.dumps(doc, indent=1, allow_nan=True, default=_plain) + "\n"


def compare(a_path: str, b_path: str) -> bool:
    """Print whether the two files are byte-identical; if not, every differing entry."""
    a, b = Path(a_path).read_bytes(), Path(b_path).read_bytes()
    fa, fb = dict(_flat(json.loads(a))), dict(_flat(json.loads(b)))
    print(f"{a_path}: {len(a)} bytes, sha256 {hashlib.sha256(a).hexdigest()[:16]}")
    print(f"{b_path}: {len(b)} bytes, sha256 {hashlib.sha256(b).hexdigest()[:16]}")
    same = a == b
    for k in sorted(set(fa) | set(fb)):
        va, vb = fa.get(k, "<absent>"), fb.get(k, "<absent>")
        both_nan = all(isinstance(v, float) and math.isnan(v) for v in (va, vb))
        if va != vb and not both_nan:
            print(f"  {k}: {va!r} vs {vb!r}")
    print(f"{len(fa)} entries; " + ("byte-identical" if same else "DIFFERENT"))
    return same


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", nargs="?")
    ap.add_argument("--compare", nargs=2, metavar=("A", "B"))
    args = ap.parse_args()
    if args.compare:
        raise SystemExit(0 if compare(*args.compare) else 1)
    if not args.out:
        ap.error("give OUT.json or --compare A B")
    t0 = time.perf_counter()
    doc = {"cases": [_case(*c) for c in CASES], "selfcheck": _selfcheck()}
    Path(args.out).write_text(_json(doc))
    print(f"{args.out}: {len(doc['cases'])} diagnoses in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
