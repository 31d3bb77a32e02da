"""The sim-to-real gap diagnosis, in three rooms:

- :mod:`model.gap.pipeline`: the diagnosis itself, :func:`diagnose` and its stages (the
  noise floor, where the model misses, the screen of the effect catalogue, the
  re-identification of the candidates, the scores and the verdict) and the thresholds it
  decides with (:class:`GapRules`);
- :mod:`model.gap.discovery`: beyond the catalogue, the missing force found from a library of
  terms (a stage the diagnosis runs when no catalogue effect closes the gap);
- :mod:`model.gap.selfcheck`: the blinded self-checks on hidden cases from the bench emulator
  (the benchmark, the matrix, detection limits, data budgets, forces outside the catalogue).

``model/gap/data`` holds the package data the self-check's limits are read from.
"""

from .pipeline.diagnosis import diagnose
from .pipeline.rules import GapRules
from .pipeline.stages import GapResult

__all__ = ["diagnose", "GapResult", "GapRules"]
