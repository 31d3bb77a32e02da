"""The blinded self-checks of the gap diagnosis, on hidden cases from the bench emulator.

The hidden cases (:mod:`~model.gap.selfcheck.cases`) and the benchmark of verdicts on them
(:mod:`~model.gap.selfcheck.benchmark`); the stratified matrix of designs
(:mod:`~model.gap.selfcheck.matrix`); detection limits, measured on a ladder
(:mod:`~model.gap.selfcheck.detection`, :mod:`~model.gap.selfcheck.limit_search`), predicted
from one screen (:mod:`~model.gap.selfcheck.predicted`) and kept as package data
(:mod:`~model.gap.selfcheck.limits`); each design's data budget
(:mod:`~model.gap.selfcheck.budget`); forces outside the catalogue
(:mod:`~model.gap.selfcheck.outside`). Cases run as tasks of the project's executor, their
rows appended to a resumable file (:mod:`~model.gap.selfcheck.runs`).
"""
