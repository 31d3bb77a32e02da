"""The sim-to-real gap diagnosis: the noise floor a residual is judged against (floor), where
the model misses (where), which catalogue effect explains it (screen), the
re-identification of the candidates (refit), the scores and the
verdict (verdict), the thresholds it decides with (rules), the driver that runs the stages
(diagnosis), and the blinded self-check on hidden cases (benchmark)."""

from .diagnosis import GapResult, diagnose
from .rules import GapRules

__all__ = ["diagnose", "GapResult", "GapRules"]
