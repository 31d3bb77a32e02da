"""Grids of amplitudes, frequencies or dampings, from the CLI's text or the API's JSON."""

from __future__ import annotations

import math

import numpy as np

from ..core.errors import ConfigError

__all__ = ["parse_grid"]

MAX_POINTS = 1_000_000


def parse_grid(spec, name: str) -> np.ndarray:
    """A grid as a float array from ``lo:hi:n`` or ``a,b,c`` text, a list, or {lo, hi, n}.

    ``lo:hi:n`` and {lo, hi, n} mean numpy.linspace(lo, hi, n). Raises
    :class:`ConfigError` naming ``name`` (an option such as "--dampings" or a field such as
    "frequencies") on anything else: not numbers, non-finite values, n not a positive
    integer, an empty list.
    """
    if isinstance(spec, str):
        return _from_text(spec, name)
    if isinstance(spec, dict):
        try:
            lo, hi, n = float(spec["lo"]), float(spec["hi"]), spec["n"]
        except (KeyError, TypeError, ValueError):
            raise ConfigError(f"{name}: give a list of numbers or {{lo, hi, n}}") from None
        return _linspace(lo, hi, n, name, repr(spec))
    if spec is None:
        raise ConfigError(f"{name}: empty grid; give lo:hi:n or a list of numbers")
    try:
        a = np.asarray(spec, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: give a non-empty list of finite numbers") from None
    if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)):
        raise ConfigError(f"{name}: give a non-empty list of finite numbers")
    return a


def _linspace(lo: float, hi: float, n, name: str, text: str) -> np.ndarray:
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ConfigError(f"{name}: lo and hi in {text} must be finite")
    try:
        n_f = float(n)
    except (TypeError, ValueError):
        n_f = math.nan
    if not math.isfinite(n_f) or n_f != int(n_f) or n_f < 1:
        raise ConfigError(f"{name}: n = {n!r} in {text} must be a positive integer")
    if int(n_f) > MAX_POINTS:
        raise ConfigError(f"{name}: n = {int(n_f)} points is too many")
    return np.linspace(lo, hi, int(n_f))


def _from_text(text: str, name: str) -> np.ndarray:
    s = text.strip()
    if not s:
        raise ConfigError(f"{name}: empty grid; give lo:hi:n or a comma-separated list")

    def num(tok: str, what: str) -> float:
        try:
            v = float(tok)
        except ValueError:
            raise ConfigError(f"{name}: {what} {tok.strip()!r} in {s!r} is not a number; "
                              f"expected lo:hi:n or a comma-separated list") from None
        if not math.isfinite(v):
            raise ConfigError(f"{name}: {what} {tok.strip()!r} in {s!r} is not finite")
        return v

    if ":" in s:
        parts = s.split(":")
        if len(parts) != 3:
            raise ConfigError(f"{name}: {s!r} must be lo:hi:n (three fields), got "
                              f"{len(parts)} fields")
        return _linspace(num(parts[0], "lo"), num(parts[1], "hi"), parts[2].strip(), name,
                         repr(s))
    toks = s.split(",")
    if any(not t.strip() for t in toks):
        raise ConfigError(f"{name}: empty entry in the list {s!r}")
    return np.array([num(t, "value") for t in toks])
