"""Fit %, RMSE and THD (docs/model.md; the original study's fit %).

- fit % = 100 (1 - ||y - y_hat|| / ||y - mean(y)||), per channel; 100 is perfect, 0 is no
  better than the mean, negative is worse.
- RMSE per channel; :func:`rmse_report` converts angles to deg and velocities to deg/s.
- THD % = 100 sqrt(sum_{k=2..K} |Y(k f0)|^2) / |Y(f0)|, from the DFT of an integer number
  of periods (K = 10 or the highest harmonic below Nyquist).
"""

from __future__ import annotations

import numpy as np

from ..core.errors import IpwecError

__all__ = ["fit_percent", "rmse", "thd_percent", "rmse_report", "DISPLAY_UNITS"]

#: channel -> (display unit, factor from SI)
DISPLAY_UNITS = {
    "theta_swing": ("deg", 180.0 / np.pi),
    "theta_rel": ("deg", 180.0 / np.pi),
    "omega_swing": ("deg/s", 180.0 / np.pi),
    "omega_rel": ("deg/s", 180.0 / np.pi),
}


def _pair(y, y_hat):
    y = np.asarray(y, dtype=float)
    y_hat = np.asarray(y_hat, dtype=float)
    if y.shape != y_hat.shape:
        raise IpwecError(f"measured and predicted differ in shape: {y.shape} vs {y_hat.shape}")
    if y.size == 0:
        raise IpwecError("no samples to compare")
    return y, y_hat


def fit_percent(y, y_hat) -> float:
    """Normalised fit (%) of a prediction ``y_hat`` to the measurement ``y``.

    NaN when ``y`` is constant (the fit is undefined).
    """
    y, y_hat = _pair(y, y_hat)
    den = np.linalg.norm(y - y.mean())
    if den == 0:
        return float("nan")
    return float(100.0 * (1.0 - np.linalg.norm(y - y_hat) / den))


def rmse(y, y_hat) -> float:
    """Root-mean-square error, in the units of ``y``."""
    y, y_hat = _pair(y, y_hat)
    return float(np.sqrt(np.mean((y - y_hat) ** 2)))


def rmse_report(channel: str, y, y_hat) -> tuple[float, str]:
    """(RMSE in display units, unit) for an output channel given in SI."""
    unit, factor = DISPLAY_UNITS[channel]
    return rmse(y, y_hat) * factor, unit


def thd_percent(y, periods: int, max_harmonic: int = 10) -> float:
    """Total harmonic distortion (%) of ``y``, which spans exactly ``periods`` periods of f0.

    The fundamental is DFT bin ``periods``; harmonics are bins k * periods, k = 2..K.
    """
    y = np.asarray(y, dtype=float)
    if int(periods) != periods or periods < 1:
        raise IpwecError(f"periods must be a positive integer, got {periods!r}")
    Y = np.fft.rfft(y - y.mean())
    nyq = Y.size - 1
    k_max = min(max_harmonic, nyq // periods)
    if nyq // periods < 1:
        raise IpwecError("the record is too short for its number of periods")
    fund = abs(Y[periods])
    if fund == 0:
        return float("nan")
    harm = np.array([abs(Y[k * periods]) for k in range(2, k_max + 1) if k * periods < nyq])
    return float(100.0 * np.sqrt(np.sum(harm**2)) / fund)
