"""Output-error identification: residuals and their Jacobian, the staged fit, its
uncertainty and identifiability warnings, batches of identifications as tasks."""

from .fit import IdentifyResult, identify
from .options import IdentifyOptions

__all__ = ["identify", "IdentifyOptions", "IdentifyResult"]
