"""The sim-to-real gap diagnosis: where the model misses (where), which catalogue effect
explains it (screen), the verdict and how far the gap shrinks (diagnosis), and the blinded
self-check on hidden cases (benchmark)."""

from .diagnosis import GapResult, diagnose

__all__ = ["diagnose", "GapResult"]
