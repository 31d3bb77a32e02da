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
"""

from __future__ import annotations

import numpy as np

__all__ = ["START_HALF_S", "half_width", "line_weights", "velocity_at"]

#: half-width of the window a start velocity is estimated over, s
START_HALF_S = 0.005


def half_width(dt: float) -> int:
    """Samples each side of a start within :data:`START_HALF_S` (0 at rates under 200 Hz)."""
    return max(0, int(round(START_HALF_S / dt))) if np.isfinite(dt) and dt > 0 else 0


def line_weights(before: int, after: int) -> np.ndarray:
    """Weights w (length before + 1 + after) such that w @ x is the value at sample
    ``before`` of the least-squares line through x (a symmetric window: the mean)."""
    m = before + 1 + after
    if m == 1:
        return np.ones(1)
    k = np.arange(m, dtype=float) - before
    kc = k - k.mean()
    return 1.0 / m + (0.0 - k.mean()) * kc / float(kc @ kc)


def velocity_at(column: np.ndarray, s: int, dt: float) -> float:
    """The start velocity at sample ``s`` of a velocity column (module docstring)."""
    h = half_width(dt)
    lo, hi = max(0, s - h), min(column.size, s + h + 1)
    return float(line_weights(s - lo, hi - s - 1) @ np.asarray(column[lo:hi], float))
