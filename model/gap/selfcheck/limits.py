"""The detection limits the self-checks judge an effect's size against, as package data.

:func:`detection_limits` reads the best-known measured limits (the ladder's,
:mod:`model.gap.selfcheck.detection`) from :data:`LIMITS_PATH`, written by
:func:`save_limits` (``ipwec gap-benchmark --detection --save-limits``); the matrix
(:mod:`model.gap.selfcheck.matrix`) counts an effect as above the limit against them
(:func:`limit_factor`), or against the lower end of the range when there is no file.
:func:`predicted_factors` reads the screen's predicted limits
(:mod:`model.gap.selfcheck.predicted`). Both files are ``model/gap/data``, read through
:mod:`importlib.resources` (:func:`packaged`), so an installed package reads what a clone
does.
"""

from __future__ import annotations

import json
import math
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

from ...core.errors import ConfigError
from ..pipeline.key import Key
from .detection import LADDER, NOT_REACHED

__all__ = ["LIMITS_FILE", "PREDICTED_FILE", "LIMITS_PATH", "PREDICTED_PATH", "packaged",
           "detection_limits", "limit_factor", "predicted_factors", "format_limits",
           "save_limits"]

#: the package's data files, read through importlib.resources so that an installed package
#: reads what a clone does: the measured limits and the screen's predicted limits
LIMITS_FILE = "detection_limits.json"
PREDICTED_FILE = "detection_predicted.json"


def packaged(name: str) -> Traversable:
    """A data file shipped with the package (``model/gap/data/<name>``)."""
    return resources.files("model.gap").joinpath("data", name)


#: where ``save_limits`` and benchmarks/detection.py write them by default (in a clone or an
#: editable install, the source tree's files; readers go through :func:`packaged`)
LIMITS_PATH = Path(str(packaged(LIMITS_FILE)))
PREDICTED_PATH = Path(str(packaged(PREDICTED_FILE)))


def detection_limits(path=None) -> dict | None:
    """The best-known limits {config: {"effect@location": {"factor", ...}}} from
    :data:`LIMITS_PATH` (or ``path``), None when there is no such file."""
    p = Path(path) if path is not None else packaged(LIMITS_FILE)
    if not p.is_file():
        return None
    try:
        doc = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{p}: not valid JSON ({exc})") from None
    return doc.get("limits", doc)


def limit_factor(limits: dict | None, config: str, key,
                 predicted: dict | None = None) -> tuple[float | None, str]:
    """(limit factor, source) for one effect: the measured limit when ``limits`` has it
    (None when no ladder level was found 90 % of the time: the limit lies above the
    ladder); else the limit measured for the same effect and location in the joint's own
    configuration, carried over by the ratio of the screen's predicted limits
    (``predicted``: {config: {"effect@location": factor}}, default the predictions file,
    :func:`predicted_factors`), the same assumption as :mod:`model.gap.selfcheck.budget`'s
    (the later stages lose a constant share of the screen's power across designs); else 1.0, the
    lower end of the realistic range."""
    label = Key(*key).label
    entry = ((limits or {}).get(config) or {}).get(label)
    if entry and entry.get("factor") is not None:
        return float(entry["factor"]), "measured"
    if entry and entry.get("method") == NOT_REACHED:
        return None, f"measured: not reached on the ladder (up to x{max(LADDER):g})"
    carried = _carried_limit(limits, config, label,
                             predicted_factors() if predicted is None else predicted)
    return carried or (1.0, "lower end of MAGNITUDES")


def _carried_limit(limits, config, label, predicted) -> tuple[float, str] | None:
    """The limit of ``label`` measured in another configuration x predicted(config) /
    predicted(that configuration), None when no such pair exists."""
    here = (predicted.get(config) or {}).get(label)
    if not limits or not here or not math.isfinite(here):
        return None
    for other, entries in limits.items():
        there = (predicted.get(other) or {}).get(label)
        factor = (entries.get(label) or {}).get("factor")
        if other != config and factor is not None and there and math.isfinite(there):
            return (float(factor) * here / there,
                    f"measured in {other} x the screen's predicted {config}/{other} ratio")
    return None


_PREDICTED_CACHE: dict = {}


def predicted_factors(path=None) -> dict:
    """{config: {"effect@location": predicted factor}} from the predictions file
    (``model/gap/data/detection_predicted.json``, written by benchmarks/detection.py),
    without the effects the baseline absorbs (``aliased``); {} when there is none."""
    p = Path(path) if path is not None else packaged(PREDICTED_FILE)
    if not p.is_file():
        return {}
    stamp = (str(p), Path(str(p)).stat().st_mtime_ns if isinstance(p, Path) else 0)
    if stamp not in _PREDICTED_CACHE:
        try:
            doc = json.loads(p.read_text())
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{p}: not valid JSON ({exc})") from None
        _PREDICTED_CACHE[stamp] = {
            cfg: {k: v.get("factor") for k, v in (e.get("limits") or {}).items()
                  if not v.get("aliased") and v.get("factor") is not None}
            for cfg, e in (doc.get("predictions") or {}).items()}
    return _PREDICTED_CACHE[stamp]


def format_limits(limits: dict) -> str:
    """The measured limits of :func:`detection_limits` as a table, one block per config."""
    lines = ["measured 90 % detection limits at the paper's data budget (factor x the lower "
             "end of the realistic range; model/gap/data/detection_limits.json)"]
    for cfg, entries in limits.items():
        lines.append(f"  {cfg}:")
        for label, e in entries.items():
            fac = ("not reached on the ladder" if e.get("factor") is None
                   else f"x{e['factor']:.3g}  size {e['size_at_limit']:.3g}")
            lines.append(f"    {label:30s} {fac:32s} {e.get('method', '')}")
    return "\n".join(lines)


def save_limits(result: dict, path=None) -> Path:
    """Merge one config's limits into the limits file (created if absent)."""
    p = Path(path) if path is not None else LIMITS_PATH
    doc: dict[str, Any] = ({"limits": detection_limits(p) or {}} if p.exists()
                           else {"limits": {}})
    doc["note"] = ("detection limits of the gap diagnosis: magnitude factor x the lower end "
                   "of model.gap.selfcheck.cases.MAGNITUDES found in >= 90 % of cases at the "
                   "paper's data budget (ipwec gap-benchmark --detection)")
    doc["limits"][result["config"]] = {
        label: {k: lim[k] for k in ("factor", "method", "size_at_limit", "errors")}
        | {"reps": result["reps"]} for label, lim in result["limits"].items()}
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(doc, indent=1) + "\n")
    return p
