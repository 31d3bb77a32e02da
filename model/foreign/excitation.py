"""Excitation commands of the paper's protocol (docs/trials.md), as objects the DAQ samples at its
own rate.

Every excitation has ``sample(fs, n) -> ndarray`` (the command, N m, at t = k / fs for
k < n) and ``__call__(t)`` (the command at arbitrary times, N m).

- ``Multisine``: lines k/T with f in [f_lo, f_hi] (default 0.05-2.5 Hz), amplitude 1/f,
  phases uniform from a seed, period T (default 300 s), scaled to an RMS over one period.
  ``sample`` builds one period by inverse FFT when T fs is an integer and tiles it.
- ``BandNoise``: seeded Gaussian noise through a Butterworth band-pass designed with
  ``buttord`` for 0.1-1.5 Hz pass band (<= 1 dB), >= 60 dB below 0.05 Hz and >= 80 dB
  above 2 Hz, at a design rate ``fs_design`` (100 Hz), a 120 s lead-in discarded, made
  zero-mean, scaled to an RMS, read between design samples by a cubic spline.
- ``Sine``: A sin(2 pi f t + phase).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import buttord, butter, sosfilt

MULTISINE_PERIOD_S = 300.0
MULTISINE_PERIODS = 2.5
BAND_NOISE_S = 600.0
RMS_DEFAULT = {"tau_swing": 2.0, "tau_gen": 0.4}   # N m
BAND_EDGES_HZ = (0.1, 1.5)
STOP_EDGES_HZ = (0.05, 2.0)
PASS_RIPPLE_DB = 1.0
STOP_ATTENUATION_DB = 80.0   # the stricter of 60 dB (low side) and 80 dB (high side)
_LEAD_IN_S = 120.0           # filter transient discarded before the noise starts


@dataclass(frozen=True)
class Multisine:
    """Pink multisine command (N m): RMS ``rms`` over one period ``period_s``."""

    seed: int
    rms: float
    period_s: float = MULTISINE_PERIOD_S
    f_lo: float = 0.05
    f_hi: float = 2.5
    scale: float = 1.0

    def lines(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Harmonic numbers k, amplitudes (N m) and phases (rad) of the lines."""
        k = np.arange(math.ceil(self.f_lo * self.period_s - 1e-9),
                      math.floor(self.f_hi * self.period_s + 1e-9) + 1)
        if k[0] == 0:
            k = k[1:]
        phases = np.random.default_rng(self.seed).uniform(0.0, 2 * np.pi, k.size)
        amplitude = 1.0 / (k / self.period_s)
        amplitude *= self.rms * self.scale / math.sqrt(0.5 * np.sum(amplitude ** 2))
        return k, amplitude, phases

    def scaled(self, factor: float) -> "Multisine":
        """The same signal times ``factor`` (the paper's 5:4 and 3:4 copies)."""
        return Multisine(self.seed, self.rms, self.period_s, self.f_lo, self.f_hi,
                         self.scale * factor)

    def __call__(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k, amplitude, phases = self.lines()
        out = np.zeros_like(t)
        for i in range(0, k.size, 64):   # blocks bound the memory of the outer product
            arg = np.outer(t, 2 * np.pi * k[i:i + 64] / self.period_s) + phases[i:i + 64]
            out += np.cos(arg) @ amplitude[i:i + 64]
        return out

    def sample(self, fs: float, n: int) -> np.ndarray:
        points = self.period_s * fs
        if abs(points - round(points)) > 1e-9:
            return self(np.arange(n) / fs)
        points = int(round(points))
        k, amplitude, phases = self.lines()
        spectrum = np.zeros(points // 2 + 1, dtype=complex)
        spectrum[k] = 0.5 * points * amplitude * np.exp(1j * phases)
        period = np.fft.irfft(spectrum, points)
        return np.resize(period, n)


def band_filter(fs: float) -> np.ndarray:
    """Butterworth band-pass meeting the paper's protocol (docs/trials.md) attenuation (sos, at
    ``fs``)."""
    order, edges = buttord(BAND_EDGES_HZ, STOP_EDGES_HZ, PASS_RIPPLE_DB,
                           STOP_ATTENUATION_DB, fs=fs)
    return butter(order, edges, btype="bandpass", output="sos", fs=fs)


@dataclass(frozen=True)
class BandNoise:
    """Band-limited Gaussian noise command (N m), zero mean, RMS ``rms``."""

    seed: int
    rms: float
    duration_s: float = BAND_NOISE_S
    fs_design: float = 100.0
    scale: float = 1.0

    def _spline(self) -> CubicSpline:
        n_lead = int(_LEAD_IN_S * self.fs_design)
        n = int(math.ceil(self.duration_s * self.fs_design)) + 4
        white = np.random.default_rng(self.seed).standard_normal(n_lead + n)
        x = sosfilt(band_filter(self.fs_design), white)[n_lead:]
        x -= x.mean()
        x *= self.rms * self.scale / np.sqrt(np.mean(x ** 2))
        return CubicSpline(np.arange(n) / self.fs_design, x)

    def scaled(self, factor: float) -> "BandNoise":
        return BandNoise(self.seed, self.rms, self.duration_s, self.fs_design,
                         self.scale * factor)

    def __call__(self, t) -> np.ndarray:
        return self._spline()(np.atleast_1d(np.asarray(t, dtype=float)))

    def sample(self, fs: float, n: int) -> np.ndarray:
        return self(np.arange(n) / fs)


@dataclass(frozen=True)
class Sine:
    """Single sine command A sin(2 pi f t + phase): A N m, f Hz, phase rad."""

    amplitude: float
    frequency_hz: float
    phase: float = 0.0

    def __call__(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return self.amplitude * np.sin(2 * np.pi * self.frequency_hz * t + self.phase)

    def sample(self, fs: float, n: int) -> np.ndarray:
        return self(np.arange(n) / fs)


def sample_command(source, fs: float, n: int) -> np.ndarray:
    """DAQ command samples (N m) at k / fs, k < n, from an excitation, callable or array.

    An array is taken as the DAQ's own samples (padded with its last value, or cut).
    Raises ValueError for an empty array or a callable returning the wrong shape.
    """
    if hasattr(source, "sample"):
        return np.asarray(source.sample(fs, n), dtype=float)
    if callable(source):
        values = np.asarray(source(np.arange(n) / fs), dtype=float)
        if values.shape != (n,):
            raise ValueError(f"an input callable must map {n} times to {n} values, "
                             f"got shape {values.shape}")
        return values
    values = np.asarray(source, dtype=float).ravel()
    if values.size == 0:
        raise ValueError("an input array is empty")
    if values.size >= n:
        return values[:n]
    return np.concatenate([values, np.full(n - values.size, values[-1])])
