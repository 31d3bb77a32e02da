"""Cancellation: long computations poll a ``cancel`` callable between units of work."""

from __future__ import annotations

from ..core.errors import IdentificationCancelled

__all__ = ["check_cancel"]


def check_cancel(cancel) -> None:
    """Raise IdentificationCancelled if the cancel callable says so."""
    if cancel is not None and cancel():
        raise IdentificationCancelled("identification cancelled")
