"""The measured state a simulation starts from: angles at the start sample, velocities
estimated over a few milliseconds around it.

A free run or a segment starts from the measured state at its first sample, and a lightly
damped mode carries that state's error for minutes (the swing's decays over about 400 s).
A velocity column's noise at one sample is all of its noise: a drive's filtered derivative
of a 12-bit encoder has about 0.2 rad/s of it, which a start turns into a swing oscillation
of about 0.04 rad, far above what any effect leaves (on such a bench the swing angle's
free-run floor was that start's response to 99 % and had one degree of freedom).

Velocities are therefore read as the value at the start of the least-squares line through
the column's samples within :data:`START_HALF_S` of it (the window clipped to the record:
at a record's first sample the line's intercept over the samples after it; inside, with
the window centred, simply their mean). The motion's curvature biases that by less than
j h^2 / 6 (j the jerk, h the half-width: 1 mm/s for a pendulum swinging 0.3 rad at 1.5 Hz),
while the noise falls with the window, fastest for a differentiated encoder whose noise
is blue. Angles are read at the start sample: an encoder's noise is its quantisation.
The noise floors take each start's noise as that of this estimate
(:func:`line_weights`, applied to the column's noise spectrum).

The window is a property of a trial, its metadata key ``start_window_s`` (the half-width,
s; absent or 0: the start sample alone, exact on noise-free data): the gap diagnosis sets it
to :data:`START_HALF_S` on the trials it judges (:func:`with_start_window`), and a trial
file may state it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

__all__ = ["START_HALF_S", "START_KEY", "half_width", "line_weights", "velocity_at",
           "window_of", "with_start_window"]

#: half-width of the window the gap diagnosis estimates start velocities over, s
START_HALF_S = 0.005
#: the metadata key of a trial's start window (half-width, s)
START_KEY = "start_window_s"


def window_of(trial) -> float:
    """The trial's start window (half-width, s): its ``start_window_s``, else 0."""
    try:
        return max(0.0, float((trial.metadata or {}).get(START_KEY, 0.0)))
    except (TypeError, ValueError):
        return 0.0


def with_start_window(trial, half_s: float = START_HALF_S):
    """``trial`` with its start window set (metadata ``start_window_s``)."""
    return replace(trial, metadata={**dict(trial.metadata or {}), START_KEY: f"{half_s:g}"})


def half_width(dt: float, half_s: float = START_HALF_S) -> int:
    """Samples each side of a start within ``half_s`` seconds (0 when the rate is too low
    for one)."""
    return max(0, int(round(half_s / dt))) if np.isfinite(dt) and dt > 0 else 0


def line_weights(before: int, after: int) -> np.ndarray:
    """Weights w (length before + 1 + after) such that w @ x is the value at sample
    ``before`` of the least-squares line through x (a symmetric window: the mean)."""
    m = before + 1 + after
    if m == 1:
        return np.ones(1)
    k = np.arange(m, dtype=float) - before
    kc = k - k.mean()
    return 1.0 / m + (0.0 - k.mean()) * kc / float(kc @ kc)


def velocity_at(column: np.ndarray, s: int, dt: float, half_s: float) -> float:
    """The start velocity at sample ``s`` of a velocity column over a window of half-width
    ``half_s`` seconds (module docstring; 0: the sample itself)."""
    h = half_width(dt, half_s)
    lo, hi = max(0, s - h), min(column.size, s + h + 1)
    return float(line_weights(s - lo, hi - s - 1) @ np.asarray(column[lo:hi], float))
