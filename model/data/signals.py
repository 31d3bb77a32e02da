"""Excitation signals of the paper's protocol (docs/model.md). Torques in N m, time in s.

- :func:`pink_multisine`: lines k/T over [0.05, 2.5] Hz, amplitude ~ 1/f, seeded random
  phases, period T = 300 s, 2.5 periods, scaled to an RMS. Built one period at a time by an
  inverse FFT, so every line sits exactly on its frequency.
- :func:`filtered_noise`: seeded Gaussian noise through a Butterworth band-pass (pass band
  0.1-1.5 Hz within 1 dB; >= 60 dB down below 0.05 Hz, >= 80 dB above 2 Hz), applied as
  the filter's magnitude response in the frequency domain (zero phase, no start-up
  transient), scaled to an RMS; zero mean by construction.
- :func:`sine`: A sin(2 pi f t + phase).
"""

from __future__ import annotations

import numpy as np

from ..core.errors import ConfigError

__all__ = ["pink_multisine", "filtered_noise", "sine", "noise_filter", "RATE_HZ"]

RATE_HZ = 1000.0


def _check_pos(name, v):
    if not (np.isfinite(v) and v > 0):
        raise ConfigError(f"{name} must be a positive number, got {v!r}")


def pink_multisine(*, rms: float, seed: int, period: float = 300.0, periods: float = 2.5,
                   f_min: float = 0.05, f_max: float = 2.5, rate: float = RATE_HZ):
    """(t, u): a pink multisine of the given RMS (N m) over ``periods`` periods."""
    for name, v in (("rms", rms), ("period", period), ("periods", periods), ("rate", rate)):
        _check_pos(name, v)
    if not 0 < f_min < f_max < rate / 2:
        raise ConfigError(f"need 0 < f_min < f_max < rate/2, got {f_min}, {f_max}, {rate}")
    n_per = int(round(period * rate))
    k = np.arange(int(np.ceil(f_min * period - 1e-9)), int(np.floor(f_max * period + 1e-9)) + 1)
    k = k[k > 0]
    if k.size == 0:
        raise ConfigError("no multisine line falls in [f_min, f_max] for this period")
    rng = np.random.default_rng(seed)
    phases = rng.uniform(0.0, 2 * np.pi, k.size)
    spec = np.zeros(n_per // 2 + 1, dtype=complex)
    spec[k] = (1.0 / (k / period)) * np.exp(1j * phases)
    one = np.fft.irfft(spec, n=n_per)
    n = int(round(periods * n_per))
    u = np.resize(one, n)  # np.resize repeats the period
    u *= rms / np.sqrt(np.mean(one**2))
    return np.arange(n) / rate, u


def noise_filter(rate: float = RATE_HZ):
    """Analog Butterworth band-pass (zpk) meeting the protocol's pass/stop bands."""
    from scipy import signal as sps  # imported here: it costs half a second at start-up

    order, wn = sps.buttord([2 * np.pi * 0.1, 2 * np.pi * 1.5], [2 * np.pi * 0.05, 2 * np.pi * 2.0],
                            gpass=1.0, gstop=80.0, analog=True)
    return sps.butter(order, wn, btype="bandpass", analog=True, output="zpk")


def filtered_noise(*, rms: float, seed: int, duration: float = 600.0, rate: float = RATE_HZ):
    """(t, u): band-limited Gaussian noise of the given RMS (N m) and zero mean."""
    for name, v in (("rms", rms), ("duration", duration), ("rate", rate)):
        _check_pos(name, v)
    n = int(round(duration * rate))
    rng = np.random.default_rng(seed)
    white = rng.standard_normal(n)
    from scipy import signal as sps

    z, p, k = noise_filter(rate)
    f = np.fft.rfftfreq(n, 1.0 / rate)
    _, h = sps.freqs_zpk(z, p, k, worN=2 * np.pi * f)
    u = np.fft.irfft(np.fft.rfft(white) * np.abs(h), n=n)
    u -= u.mean()
    u *= rms / np.sqrt(np.mean(u**2))
    return np.arange(n) / rate, u


def sine(*, amplitude: float, frequency: float, duration: float, rate: float = RATE_HZ,
         phase: float = 0.0):
    """(t, u): A sin(2 pi f t + phase), A in N m, f in Hz."""
    for name, v in (("frequency", frequency), ("duration", duration), ("rate", rate)):
        _check_pos(name, v)
    if not np.isfinite(amplitude):
        raise ConfigError(f"amplitude must be finite, got {amplitude!r}")
    n = int(round(duration * rate))
    t = np.arange(n) / rate
    return t, amplitude * np.sin(2 * np.pi * frequency * t + phase)
