"""Rig parameters and bounds, random rigs, excitation signals."""

import math

import numpy as np
import pytest
from scipy.signal import sosfreqz

from model.foreign.excitation import BandNoise, Multisine, band_filter
from model.foreign.rig import BOUNDS, CONSTANTS, DEFAULTS, draw_rig, outside_bounds


def test_defaults_are_spec_section_2_and_inside_bounds():
    assert CONSTANTS == {"N_1": 3.0, "N_2": 0.7, "T_peak": 37.0, "g": 9.81, "omega_c": 1e-3}
    assert DEFAULTS["system"]["theta_s"] == pytest.approx(math.radians(0.44))
    assert DEFAULTS["pendulum"]["theta_s"] == pytest.approx(math.radians(0.0407))
    assert BOUNDS["system"]["theta_s"] == pytest.approx((math.radians(-1.5),
                                                         math.radians(1.5)))
    for config, params in DEFAULTS.items():
        assert set(params) == set(BOUNDS[config])
        for name, value in params.items():
            lo, hi = BOUNDS[config][name]
            assert lo <= value <= hi, (config, name)


@pytest.mark.parametrize("config", ["swing", "pendulum", "system"])
def test_draws_stay_inside_or_leave_by_one_parameter(config):
    for seed in range(30):
        rng = np.random.default_rng(seed)
        rig = draw_rig(config, rng)
        assert outside_bounds(rig) == [] and rig["out_of_bounds"] == []
        assert abs(rig["T_peak"] / 37.0 - 1) <= 0.1
        nominal = DEFAULTS[config].get("k_backlash")
        if nominal:
            assert abs(rig["k_backlash"] / nominal - 1) <= 0.3
        wild = draw_rig(config, rng, within_bounds=False)
        assert outside_bounds(wild) == wild["out_of_bounds"] and len(wild["out_of_bounds"]) == 1


def test_pink_multisine_lines_rms_and_period():
    signal = Multisine(3, 2.0)
    k, amplitude, _ = signal.lines()
    assert k[0] / 300.0 == pytest.approx(0.05) and k[-1] / 300.0 == pytest.approx(2.5)
    assert np.allclose(amplitude * k, amplitude[0] * k[0])
    x = signal.sample(1000.0, 750_000)
    assert np.sqrt(np.mean(x[:300_000] ** 2)) == pytest.approx(2.0, rel=1e-9)
    assert np.allclose(x[:300_000], x[300_000:600_000])
    t = np.array([0.0, 1.234, 77.7])
    assert np.allclose(signal(t), signal.sample(1000.0, 77_701)[[0, 1234, 77_700]])
    assert np.allclose(signal.scaled(1.25).sample(100.0, 500), 1.25 * signal.sample(100.0, 500))


def test_band_filter_meets_the_attenuation_spec():
    sos = band_filter(100.0)
    f = np.array([0.02, 0.05, 0.1, 0.5, 1.0, 1.5, 2.0, 5.0])
    _, h = sosfreqz(sos, worN=f, fs=100.0)
    db = 20 * np.log10(np.abs(h))
    assert np.all(db[2:6] > -1.0 - 1e-6)
    assert np.all(db[:2] < -60.0) and np.all(db[6:] < -80.0)


def test_band_noise_is_zero_mean_at_the_requested_rms():
    x = BandNoise(5, 0.4, duration_s=120.0).sample(1000.0, 120_000)
    assert abs(np.mean(x)) < 1e-3 and np.sqrt(np.mean(x ** 2)) == pytest.approx(0.4, rel=0.01)
