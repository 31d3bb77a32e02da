"""Seeded irregular-wave excitation of the swing (a stand-in for the sea).

Spectral densities S(f) of the wave elevation, one-sided, in m^2/Hz (f in Hz, hs the
significant wave height in m, tp the peak period in s, fp = 1/tp):

- Pierson-Moskowitz (the two-parameter Bretschneider/ITTC form)::

      S_PM(f) = 5/16 hs^2 fp^4 f^-5 exp(-5/4 (fp/f)^4)

  Its integral over 0 < f < inf is exactly hs^2/16 (hs = 4 sqrt(m0)).

- JONSWAP (DNV-RP-C205 form, peak-enhancement factor gamma)::

      S_J(f) = A_gamma S_PM(f) gamma^r,   r = exp(-(f - fp)^2 / (2 sigma^2 fp^2))
      sigma  = 0.07 for f <= fp, 0.09 for f > fp,   A_gamma = 1 - 0.287 ln(gamma)

  A_gamma is the usual closed-form normalisation; the integral is hs^2/16 within about
  1 % for 1 <= gamma <= 7 (gamma = 1 gives S_PM exactly).

:func:`pitch_torque` turns a spectrum into a sampled swing torque. It is an *excitation
model*, not hydrodynamics: the wave elevation eta(t) is a random-phase superposition of
the spectrum's components and the torque is ``gain * eta(t)``, one constant gain in N m per
m of elevation standing in for the (frequency-dependent) wave-to-pitch-moment transfer
function of a real hull. The default gain, 8 N m/m, makes the RMS torque about
8 * hs / 4 = 2 N m for hs = 1 m, the range of the bench's tau_swing signals.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import ConfigError

__all__ = ["jonswap", "pierson_moskowitz", "pitch_torque", "SPECTRA", "DEFAULT_GAIN"]

#: default wave-elevation-to-pitch-torque gain, N m per m
DEFAULT_GAIN = 8.0


def _check_pos(name: str, v) -> float:
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a positive number, got {v!r}") from None
    if not (np.isfinite(v) and v > 0):
        raise ConfigError(f"{name} must be a positive number, got {v!r}")
    return v


def pierson_moskowitz(f, hs: float, tp: float) -> np.ndarray:
    """Pierson-Moskowitz spectral density S(f), m^2/Hz (see the module docstring).

    ``f`` in Hz (array or scalar; S = 0 for f <= 0), ``hs`` in m, ``tp`` in s.
    """
    hs = _check_pos("hs", hs)
    tp = _check_pos("tp", tp)
    f = np.asarray(f, dtype=float)
    fp = 1.0 / tp
    out = np.zeros(f.shape)
    pos = f > 0
    fpos = f[pos]
    out[pos] = 5.0 / 16.0 * hs**2 * fp**4 * fpos**-5.0 * np.exp(-1.25 * (fp / fpos) ** 4)
    return out


def jonswap(f, hs: float, tp: float, gamma: float = 3.3) -> np.ndarray:
    """JONSWAP spectral density S(f), m^2/Hz (see the module docstring).

    ``gamma`` is the peak-enhancement factor (3.3 the JONSWAP mean; 1 gives
    Pierson-Moskowitz).
    """
    gamma = _check_pos("gamma", gamma)
    f = np.asarray(f, dtype=float)
    fp = 1.0 / _check_pos("tp", tp)
    sigma = np.where(f <= fp, 0.07, 0.09)
    r = np.exp(-((f - fp) ** 2) / (2.0 * sigma**2 * fp**2))
    return (1.0 - 0.287 * np.log(gamma)) * pierson_moskowitz(f, hs, tp) * gamma**r


SPECTRA = {"jonswap": jonswap, "pm": pierson_moskowitz, "pierson_moskowitz": pierson_moskowitz}


def pitch_torque(spectrum: str = "jonswap", *, hs: float, tp: float, duration: float,
                 dt: float = 1e-3, seed: int = 1, gain: float = DEFAULT_GAIN,
                 gamma: float = 3.3, f_max: float = 3.0):
    """(t, tau_swing): a seeded irregular-wave pitch torque, N m, sampled every ``dt`` s.

    The elevation is eta(t) = sum_k a_k cos(2 pi f_k t + phi_k) with f_k = k / T (T the
    record length ``n dt``, so the resolution is 1/duration), 0 < f_k <= ``f_max`` Hz,
    a_k = sqrt(2 S(f_k) df) and phases phi_k uniform on [0, 2 pi) from
    ``numpy.random.default_rng(seed)``; the torque is ``gain * eta`` (``gain`` in N m/m,
    see the module docstring: an excitation model, not a hydrodynamic transfer function).
    The record is one period of the superposition (it repeats after T) and the same seed
    always gives the same record. ``spectrum``: "jonswap" (with ``gamma``) or "pm".
    """
    key = str(spectrum).lower()
    if key not in SPECTRA:
        raise ConfigError(f"unknown wave spectrum {spectrum!r}: expected jonswap or pm")
    hs = _check_pos("hs", hs)
    tp = _check_pos("tp", tp)
    duration = _check_pos("duration", duration)
    dt = _check_pos("dt", dt)
    f_max = _check_pos("f_max", f_max)
    if not np.isfinite(gain):
        raise ConfigError(f"gain must be finite, got {gain!r}")
    n = int(round(duration / dt))
    if n < 4:
        raise ConfigError(f"duration {duration:g} s is too short for dt {dt:g} s")
    T = n * dt
    df = 1.0 / T
    k_max = min(int(np.floor(f_max * T + 1e-9)), (n - 1) // 2)
    if k_max < 1:
        raise ConfigError(f"no wave component between 1/duration = {df:g} Hz and "
                          f"f_max = {f_max:g} Hz: lengthen the duration")
    k = np.arange(1, k_max + 1)
    fk = k * df
    S = jonswap(fk, hs, tp, gamma) if key == "jonswap" else pierson_moskowitz(fk, hs, tp)
    amp = np.sqrt(2.0 * S * df)
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0.0, 2.0 * np.pi, k.size)
    # an inverse real FFT sums the cosines exactly on the sample grid: bin k of an n-point
    # irfft contributes (2 / n) |X_k| cos(2 pi k j / n + arg X_k)
    X = np.zeros(n // 2 + 1, dtype=complex)
    X[k] = 0.5 * n * amp * np.exp(1j * phase)
    eta = np.fft.irfft(X, n=n)
    return np.arange(n) * dt, gain * eta
