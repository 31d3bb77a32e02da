"""A torque column read as samples of a continuous torque, and back.

Read as samples, a torque column drives the model by the means of its linear interpolation
over each sample interval, m_k = (u_k + u_k+1) / 2, the last sample kept
(:func:`as_sampled`; :mod:`.hold` decides when). That two-tap mean is a filter: it passes
the column's transducer noise with the gain cos^2(pi f dt), which falls to zero at Nyquist.
No shape the noise estimate fits (white, a power law with a knee, lines) has that factor,
so a spectrum fitted on the means is a wrong one (on a clean pendulum with AR-coloured
torque noise the fit put its knee at 11 Hz instead of 0.6 Hz, and the floor fell 50x short
below 1 Hz). The noise is therefore estimated on the column as logged (:func:`as_logged`
undoes the means exactly) and its draws are passed through the same mean
(:func:`mean_of_pairs`) before they are added to the means.

A trial read this way says so in its metadata (``torque_reading: sampled``), which cutting
it in time keeps.
"""

from __future__ import annotations

import numpy as np

from ...data.trials import Trial

__all__ = ["INPUTS", "READING_KEY", "as_sampled", "as_logged", "is_sampled", "mean_of_pairs"]

#: the torque columns a reading applies to
INPUTS = ("tau_swing", "tau_gen")
#: the metadata key that marks a trial whose torque columns are the interval means
READING_KEY = "torque_reading"


def mean_of_pairs(u: np.ndarray) -> np.ndarray:
    """(u_k + u_k+1) / 2 along the last axis, the last sample kept."""
    u = np.asarray(u, dtype=float)
    m = u.copy()
    m[..., :-1] = 0.5 * (u[..., :-1] + u[..., 1:])
    return m


def is_sampled(trial: Trial) -> bool:
    """Whether the trial's torque columns are the interval means of :func:`as_sampled`."""
    return (trial.metadata or {}).get(READING_KEY) == "sampled"


def as_sampled(trial: Trial) -> Trial:
    """``trial`` with each torque column replaced by the means of its linear interpolation
    over the sample intervals, :func:`mean_of_pairs`, and marked so in its metadata (a trial
    already read so is returned as it is)."""
    if is_sampled(trial):
        return trial
    cols = dict(trial.columns)
    for c in INPUTS:
        if c in cols:
            cols[c] = mean_of_pairs(cols[c])
    meta = {**dict(trial.metadata or {}), READING_KEY: "sampled"}
    return Trial(trial.t, cols, meta, trial.warnings, trial.config, trial.source)


def as_logged(trial: Trial, column: str) -> np.ndarray:
    """The column as logged: for a trial read as samples, the means undone from the last
    sample back (u_k = 2 m_k - u_k+1, exact up to rounding); otherwise the column itself.
    A part cut from a trial read whole ends on a mean, which leaves an alternating error of
    half its last difference: a line at Nyquist only."""
    m = np.asarray(trial.get(column), dtype=float)
    if not is_sampled(trial) or column not in INPUTS or m.size < 2:
        return m
    # v_k = (-1)^k u_k obeys v_k = v_k+1 + 2 (-1)^k m_k: a reversed cumulative sum
    sign = np.where(np.arange(m.size) % 2 == 0, 1.0, -1.0)
    s = 2.0 * sign[:-1] * m[:-1]
    v = np.empty_like(m)
    v[-1] = sign[-1] * m[-1]
    v[:-1] = v[-1] + np.cumsum(s[::-1])[::-1]
    return sign * v
