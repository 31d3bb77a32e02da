"""Choose on one part, report on another: the validation trials split in time.

Every decision of the diagnosis (which effect, whether it is accepted, a near tie, a
second effect) is made on the *selection* part of the validation trials; the closure the
report calls held-out is measured on the *report* part, which no decision touched
(:mod:`model.gap.pipeline.held_out`). Each validation trial is cut in two at
``1 - rules.report_share`` of its length: the first part selects, the last reports. The
selection part is a trial of its own, the start of the validation trial, so a free run on
it is the first part of the free run on the whole trial. The report part is scored on the
free run of the whole trial from its start (:attr:`Split.report` holds the whole trial and
the first sample of its report part): started at the cut instead, a model would inherit
the measured state there, and a velocity read through a drive's filter or a swing that
takes minutes to forget its start would make the report part's figure the start's.

A trial too short to cut (either part under :data:`MIN_PART_S`) is kept whole for the
selection and gives no report part; with no report part at all the report says so and
shows the selection's closure only, marked as such.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Sequence

import numpy as np

from ...data.trials import Trial

__all__ = ["MIN_PART_S", "Split", "split_validation", "cut"]

#: the shortest part (s) a validation trial is cut into: a part must hold several periods of
#: the slowest modes (the pendulum's is about 3 s) and several bootstrap blocks
MIN_PART_S = 40.0


class Split:
    """The validation trials' selection parts, their report parts ((whole trial, first
    sample of the report part) pairs), and how they were cut."""

    def __init__(self, selection: list[Trial], report: list[tuple[Trial, int]], info: dict):
        self.selection = selection
        self.report = report
        self.info = info


def cut(trial: Trial, start: int, stop: int, part: str) -> Trial:
    """Samples ``start:stop`` of a trial as a trial of its own (time kept, metadata noted)."""
    sl = slice(start, stop)
    meta = {**dict(trial.metadata), "part": f"{part} (samples {start}-{stop - 1} of "
            f"{trial.source or 'the validation trial'})"}
    return replace(trial, t=np.asarray(trial.t[sl]),
                   columns={k: np.asarray(v[sl]) for k, v in trial.columns.items()},
                   metadata=meta)


def split_validation(validation: Sequence[Trial], report_share: float) -> Split:
    """Cut each validation trial into a selection part (first ``1 - report_share``) and a
    report part (the rest); ``report_share`` 0 keeps them whole (no report part)."""
    selection, report, parts = [], [], []
    for i, tr in enumerate(validation):
        n_rep = int(round(report_share * tr.n))
        n_sel = tr.n - n_rep
        if n_rep == 0 or min(n_rep, n_sel) * tr.dt < MIN_PART_S:
            selection.append(tr)
            parts.append({"trial": f"validation_{i + 1}", "selection_s": round(tr.duration, 3),
                          "report_s": 0.0})
            continue
        selection.append(cut(tr, 0, n_sel, "selection"))
        report.append((tr, n_sel))
        parts.append({"trial": f"validation_{i + 1}",
                      "selection_s": round(n_sel * tr.dt, 3), "report_s": round(n_rep * tr.dt, 3)})
    info = {"report_share": report_share, "parts": parts,
            "rule": "each validation trial cut in time: the first part decides everything "
                    "(effect, acceptance, ties, further effects), the last part only reports",
            "has_report_part": bool(report)}
    return Split(selection, report, info)
