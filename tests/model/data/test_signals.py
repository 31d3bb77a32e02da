import numpy as np
import pytest

from model import ConfigError, filtered_noise, pink_multisine, sine
from model.data.signals import noise_filter
from scipy import signal as sps


def test_pink_multisine_lines_amplitudes_and_period():
    t, u = pink_multisine(rms=3.0, seed=4, period=20.0, periods=2.5, rate=100.0)
    assert t.size == 5000 and t[1] - t[0] == pytest.approx(0.01)
    n_per = 2000
    np.testing.assert_allclose(u[:n_per], u[n_per:2 * n_per], atol=1e-12)  # periodic
    assert np.sqrt(np.mean(u[:n_per] ** 2)) == pytest.approx(3.0)
    Y = np.abs(np.fft.rfft(u[:n_per])) / n_per
    f = np.fft.rfftfreq(n_per, 0.01)
    lines = np.flatnonzero(Y > 1e-9 * Y.max())
    # every line k/T inside [0.05, 2.5] Hz, none outside
    assert f[lines].min() == pytest.approx(0.05) and f[lines].max() == pytest.approx(2.5)
    assert lines.size == round((2.5 - 0.05) * 20) + 1
    # pink: amplitude x frequency is constant
    prod = Y[lines] * f[lines]
    assert np.ptp(prod) < 1e-9 * prod.mean()


def test_pink_multisine_seeds():
    _, a = pink_multisine(rms=1.0, seed=1, period=10.0, rate=50.0)
    _, b = pink_multisine(rms=1.0, seed=1, period=10.0, rate=50.0)
    _, c = pink_multisine(rms=1.0, seed=2, period=10.0, rate=50.0)
    np.testing.assert_array_equal(a, b)
    assert np.corrcoef(a, c)[0, 1] < 0.5


def test_filter_meets_the_spec_bands():
    z, p, k = noise_filter()
    w = 2 * np.pi * np.array([0.1, 0.5, 1.0, 1.5, 0.05, 0.02, 2.0, 5.0])
    _, h = sps.freqs_zpk(z, p, k, worN=w)
    db = 20 * np.log10(np.abs(h))
    assert np.all(db[:4] > -1.0 - 1e-9)  # pass band within 1 dB
    assert np.all(db[4:6] < -60.0)
    assert np.all(db[6:] < -80.0)


def test_filtered_noise_rms_mean_and_spectrum():
    t, u = filtered_noise(rms=0.5, seed=3, duration=200.0, rate=100.0)
    assert u.size == 20_000
    assert np.sqrt(np.mean(u**2)) == pytest.approx(0.5)
    assert abs(u.mean()) < 1e-12
    P = np.abs(np.fft.rfft(u)) ** 2
    f = np.fft.rfftfreq(u.size, 0.01)
    pass_level = P[(f > 0.2) & (f < 1.4)].mean()
    assert P[(f > 2.0)].max() < pass_level * 1e-8 * 50  # >= 80 dB down (noise spread)
    assert P[(f > 0) & (f < 0.05)].max() < pass_level * 1e-6 * 50


def test_sine_and_errors():
    t, u = sine(amplitude=2.0, frequency=0.5, duration=4.0, rate=100.0)
    assert u.max() == pytest.approx(2.0, rel=1e-3) and t.size == 400
    with pytest.raises(ConfigError, match="frequency"):
        sine(amplitude=1.0, frequency=0.0, duration=1.0)
    with pytest.raises(ConfigError, match="rms"):
        filtered_noise(rms=-1.0, seed=0)
