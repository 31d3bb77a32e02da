"""The measured detection limit by bisection on the ladder: a few levels per effect.

The full ladder (:func:`model.gap.selfcheck.detection.detection_power`) diagnoses ``reps`` cases at
every level of :data:`~model.gap.selfcheck.detection.LADDER`; at the paper's data budget that costs
about an hour per configuration. Found-or-not is (nearly) monotone in the effect's size,
so the limit, the lowest level found in >= :data:`~model.gap.selfcheck.detection.FOUND_LEVEL` of its
cases, can be found by bisection over the ladder's levels instead:

- the first level probed is the lowest one at or above the screen's *predicted* limit
  (``model/gap/data/detection_predicted.json``, a lower bound of the whole
  diagnosis' limit), the middle one when there is no prediction;
- a level *fails* as soon as it has more misses than ``reps`` x (1 - FOUND_LEVEL) allows
  (with 3 reps: the first miss), and *passes* when all its ``reps`` cases are in;
- the next level is the middle of the levels between the highest failed and the lowest
  passed one, until they are neighbours.

The limit is the lowest passed level (``None`` when the top level fails: not reached on
the ladder); the rows are the ladder's own cases (the same seeds), so they can be pooled
with a full ladder run's.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Callable

from ...core.errors import ConfigError
from ..pipeline.key import Key
from .cases import size_range
from .detection import (FOUND_LEVEL, LADDER, NOT_REACHED, DetectionJob, detection_keys,
                        ladder_job, run_detection_job)
from .limits import PREDICTED_PATH
from .runs import run_adaptive

__all__ = ["BISECTION", "UNDECIDED", "Bisection", "start_level",
           "limit_from_found", "limits_from_rows", "detection_bisection"]

#: the screen's predicted limits (benchmarks/detection.py)
BISECTION = "bisection on the ladder"
UNDECIDED = "undecided (the run stopped before a level passed)"


def start_level(predicted: float | None, ladder=LADDER) -> int:
    """The first level to probe: the lowest at or above the predicted factor (the top one
    when the prediction is above the ladder or infinite), the middle without one."""
    if predicted is None or math.isnan(predicted):
        return (len(ladder) - 1) // 2
    return next((i for i, f in enumerate(ladder) if f >= predicted * (1 - 1e-9)),
                len(ladder) - 1)


class Bisection:
    """The search for one (effect, location): jobs per level, pass/fail, the next level."""

    def __init__(self, config: str, key, index: int, *, reps: int, seed: int, start: int,
                 ladder=LADDER):
        self.config, self.key, self.index, self.reps, self.seed = config, Key(*key), index, \
            int(reps), seed
        self.ladder = tuple(ladder)
        self.lo, self.hi = -1, len(self.ladder)  # highest failed, lowest passed level
        self.level = min(max(int(start), 0), len(self.ladder) - 1)
        self.found: dict[int, list[bool]] = {}
        self.started: set[tuple[int, int]] = set()

    def job(self, level: int, rep: int) -> DetectionJob:
        return ladder_job(self.config, self.key, self.index, level, rep, self.seed,
                          self.ladder)

    @property
    def finished(self) -> bool:
        return self.hi - self.lo <= 1

    def pending(self) -> list[DetectionJob]:
        if self.finished:
            return []
        return [self.job(self.level, r) for r in range(self.reps)
                if (self.level, r) not in self.started]

    def start(self, job: DetectionJob) -> None:
        self.started.add((job.level, job.rep))

    def outcome(self, level: int) -> str | None:
        """"pass", "fail" or None (not decided yet) for one level."""
        return _outcome(self.found.get(level, []), self.reps)

    def record(self, job: DetectionJob, row: dict) -> None:
        self.found.setdefault(job.level, []).append(bool(row["found"]))
        if job.level != self.level or self.finished:
            return  # a case of a level already decided (it still counts in the shares)
        verdict = self.outcome(job.level)
        if verdict is None:
            return
        if verdict == "pass":
            self.hi = min(self.hi, job.level)
        else:
            self.lo = max(self.lo, job.level)
        if not self.finished:
            self.level = (self.lo + self.hi) // 2

    def limit(self) -> dict:
        return limit_from_found(self.key, self.found, self.reps, self.ladder)


def _outcome(got: list[bool], reps: int) -> str | None:
    """A level with ``reps`` cases or more passes when >= FOUND_LEVEL of them were found
    (rows pooled from several runs count as they are); before that it fails as soon as
    its misses already exceed what ``reps`` cases allow."""
    if len(got) >= reps:
        return "pass" if sum(got) >= FOUND_LEVEL * len(got) - 1e-9 else "fail"
    return "fail" if len(got) - sum(got) > math.floor(reps * (1 - FOUND_LEVEL) + 1e-9) \
        else None


def limit_from_found(key, found: dict[int, list[bool]], reps: int, ladder=LADDER) -> dict:
    """The limit from found-or-not per ladder level index: the lowest passed level above
    the highest failed one ({"factor", "method", "found_share", "size_at_limit"})."""
    share = {float(ladder[i]): sum(v) / len(v) for i, v in sorted(found.items()) if v}
    out = {lv: _outcome(v, reps) for lv, v in found.items()}
    failed = max((lv for lv, o in out.items() if o == "fail"), default=-1)
    passed = sorted(lv for lv, o in out.items() if o == "pass" and lv > failed)
    if passed:
        f = float(ladder[passed[0]])
        if passed[0] == 0:
            method = BISECTION + " (the lowest level: at or below it)"
        elif passed[0] - failed > 1:  # a level between them was never decided
            method = BISECTION + f" (stopped early: at most this, above x{ladder[failed]:g})" \
                if failed >= 0 else BISECTION + " (stopped early: at most this)"
        else:
            method = BISECTION
        return {"factor": f, "method": method, "found_share": share,
                "size_at_limit": f * size_range(key)[0]}
    return {"factor": None, "method": NOT_REACHED if failed >= 0 else UNDECIDED,
            "found_share": share, "size_at_limit": None}


def limits_from_rows(rows, reps: int, ladder=LADDER) -> dict:
    """{"effect@location": limit} from the rows of a bisection (or full ladder) run."""
    found: dict[Key, dict[int, list[bool]]] = {}
    for r in rows:
        found.setdefault(Key(r["effect"], r["location"]), {}).setdefault(
            int(r["level"]), []).append(bool(r["found"]))
    out = {}
    for key, by_level in found.items():
        lim = limit_from_found(key, by_level, reps, ladder)
        lim["errors"] = sum(r.get("error") is not None for r in rows
                            if (r["effect"], r["location"]) == key)
        out[key.label] = lim
    return out


def _predicted(config: str, path=None) -> dict:
    p = Path(path) if path is not None else PREDICTED_PATH
    if not p.exists():
        return {}
    try:
        doc = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{p}: not valid JSON ({exc})") from None
    return ((doc.get("predictions") or {}).get(config) or {}).get("limits") or {}


def detection_bisection(config: str, *, reps: int = 3, seed: int = 1, ladder=LADDER,
                        workers: int = 1, executor=None,
                        progress: Callable[[dict], None] | None = None,
                        out=None, predicted_path=None, keys=None) -> dict:
    """The limits of ``config`` (every key of :func:`detection_keys`, or ``keys``) by
    bisection, on ``executor`` or ``workers`` local processes as many cases at a time as
    it runs at once; the same result shape as
    :func:`~model.gap.selfcheck.detection.detection_power`."""
    if int(reps) != reps or reps < 1:
        raise ConfigError(f"reps must be a positive integer, got {reps!r}")
    pred = _predicted(config, predicted_path)
    all_keys = detection_keys(config)
    chosen = all_keys if keys is None else [Key(*k) for k in keys]
    for k in chosen:
        if k not in all_keys:
            raise ConfigError(f"{k.label} has no ladder in {config}; it has "
                              + ", ".join(a.label for a in all_keys))
    searches = [Bisection(config, k, all_keys.index(k), reps=reps, seed=seed, ladder=ladder,
                          start=start_level((pred.get(k.label) or {}).get("factor"), ladder))
                for k in chosen]
    # the first levels are part of the design: another prediction takes another path
    design = {"design": "detection", "search": "bisection", "config": config,
              "reps": int(reps), "seed": seed, "ladder": [round(f, 6) for f in ladder],
              "start": {s.key.label: s.level for s in searches}}
    rows = run_adaptive(searches, run_detection_job, key=lambda j: j.id, design=design,
                        workers=workers, executor=executor, progress=progress, out=out)
    limits = {}
    for s in searches:
        lim = s.limit()
        lim["errors"] = sum(r["error"] is not None for r in rows
                            if (r["effect"], r["location"]) == s.key)
        limits[s.key.label] = lim
    return {"config": config, "reps": int(reps), "seed": seed, "ladder": list(ladder),
            "search": "bisection", "rows": rows, "limits": limits}
