"""The sensor chain: quantisation, velocity filters, hum, jitter, metadata, CSV."""

import math

import numpy as np
import pandas as pd
import pytest

from helpers_foreign import quiet_sensors
from model.foreign.excitation import Multisine
from model.foreign.record import record, trial_set
from model.foreign.rig import default_rig
from model.foreign.sensors import (JointSensor, SensorChain, TorqueSensor, draw_sensors,
                                   read_angle, read_velocity, torque_noise)


@pytest.mark.parametrize("bits", [12, 18, 25])
def test_quantisation_step_is_one_count(bits):
    sensor = JointSensor(bits)
    q = 2 * math.pi / 2 ** bits
    angle = np.linspace(-0.1, -0.1 + 3000 * q, 21001)   # q / 7 apart
    column = read_angle(sensor, angle, np.random.default_rng(0))
    assert sensor.quantum == q
    steps = np.diff(column)
    assert np.allclose(steps[steps != 0], q, rtol=1e-6)
    assert np.allclose(column / q, np.round(column / q), atol=1e-6)
    assert np.max(np.abs(column - angle)) <= 0.5 * q * (1 + 1e-9)


def test_derivative_velocity_has_the_first_order_roll_off():
    fs, cutoff = 1000.0, 40.0
    sensor = JointSensor(30, "derivative", cutoff_hz=cutoff)
    t = np.arange(20000) / fs
    for f in (2.0, 40.0, 150.0):
        angle = np.sin(2 * np.pi * f * t) / (2 * np.pi * f)
        column = read_velocity(sensor, np.cos(2 * np.pi * f * t), read_angle(sensor, angle,
                               None), fs, None)
        steady = column[5000:]
        basis = np.exp(2j * np.pi * f * t[5000:])
        gain = 2 * abs(np.dot(steady, basis.conj())) / steady.size
        # backward difference (sin(pi f/fs)/(pi f/fs)) and the pole-matched low-pass
        a = math.exp(-2 * math.pi * cutoff / fs)
        z = np.exp(2j * np.pi * f / fs)
        expected = abs((1 - a) / (1 - a / z)) * math.sin(math.pi * f / fs) / (math.pi * f / fs)
        assert abs(gain / expected - 1) < 2e-3, (f, gain, expected)
        assert abs(gain / (1 / math.sqrt(1 + (f / cutoff) ** 2)) - 1) < 0.12


def test_mains_hum_is_a_spectral_line():
    fs, n = 1000.0, 20000
    sensor = TorqueSensor(0.01, hum_amplitude=0.02, harmonic_amplitude=0.005, harmonic=3)
    t = np.arange(n) / fs
    noise = torque_noise(sensor, t, fs, 50.0, np.random.default_rng(1))
    spectrum = np.abs(np.fft.rfft(noise)) * 2 / n
    f = np.fft.rfftfreq(n, 1 / fs)
    assert f[np.argmax(spectrum[1:]) + 1] == 50.0
    assert abs(spectrum[f == 50.0][0] - 0.02) < 2e-3
    assert abs(spectrum[f == 150.0][0] - 0.005) < 2e-3


def test_pink_noise_follows_one_over_f_below_the_corner():
    fs, n = 1000.0, 2 ** 18
    sensor = TorqueSensor(0.01, colour="pink", corner_hz=1.0)
    noise = torque_noise(sensor, np.arange(n) / fs, fs, 50.0, np.random.default_rng(2))
    psd = np.abs(np.fft.rfft(noise)) ** 2
    f = np.fft.rfftfreq(n, 1 / fs)
    low = psd[(f > 0.05) & (f < 0.1)].mean()
    high = psd[(f > 100) & (f < 400)].mean()
    # white floor S, pink S fc/f: (1 + 1/0.075) / 1 at 0.075 Hz
    assert 10 < low / high < 20


def test_jitter_moves_the_instants_but_not_the_stamps():
    chain = quiet_sensors(jitter_sd=2e-5)
    nominal, actual = chain.sample_times(2.0, np.random.default_rng(3))
    assert np.allclose(nominal, np.arange(nominal.size) / 1000.0)
    assert 1e-5 < np.std(actual - nominal) < 3e-5
    assert np.all(np.diff(actual) > 0)


def test_metadata_uses_the_spec_keys():
    chain = SensorChain(500.0, JointSensor(25, velocity_noise_sd=1e-3),
                        JointSensor(18, "derivative", cutoff_hz=120.0),
                        TorqueSensor(0.02, colour="pink", corner_hz=0.3, hum_amplitude=0.01),
                        TorqueSensor(0.005), mains_hz=60.0)
    meta = chain.metadata("system")
    assert meta["encoder_counts_swing"] == str(2 ** 25)
    assert meta["encoder_counts_rel"] == "262144"
    assert meta["velocity_swing"] == "tachometer"
    assert meta["velocity_rel"] == "derivative 120"
    assert meta["noise_tau_swing"] == "0.02" and meta["noise_tau_swing_corner_hz"] == "0.3"
    assert meta["noise_omega_swing"] == "0.001" and "noise_omega_rel" not in meta
    assert meta["mains_hz"] == "60"
    assert set(chain.metadata("swing")) <= {"encoder_counts_swing", "velocity_swing",
                                            "noise_omega_swing", "noise_tau_swing",
                                            "noise_tau_swing_corner_hz", "mains_hz"}


@pytest.mark.parametrize("kind", ["spec", "bench"])
def test_drawn_chains_are_in_their_ranges(kind):
    for seed in range(20):
        chain = draw_sensors(kind, np.random.default_rng(seed))
        assert 100 <= chain.sample_hz <= 2000
        for joint in (chain.swing, chain.rel):
            assert 12 <= joint.bits <= 25
        if kind == "spec":
            assert chain.sample_hz == 1000 and (chain.swing.bits, chain.rel.bits) == (25, 18)
            assert chain.tau_swing.colour == "none" and chain.tau_swing.hum_amplitude == 0


def test_csv_round_trips_with_pandas_and_carries_metadata(tmp_path):
    chain = draw_sensors("bench", np.random.default_rng(4))
    rec = record("system", default_rig("system"), [], chain,
                 {"tau_swing": Multisine(1, 2.0, 20.0), "tau_gen": Multisine(2, 0.4, 20.0)},
                 5.0, 9, name="short", description="round trip")
    path = rec.to_csv(tmp_path / "trial.csv")
    lines = path.read_text().splitlines()
    meta = dict(line[2:].split(": ", 1) for line in lines if line.startswith("#"))
    assert meta["config"] == "system" and meta["description"] == "round trip"
    for key, value in chain.metadata("system").items():
        assert meta[key] == value
    frame = pd.read_csv(path, comment="#")
    assert list(frame.columns) == ["t", "tau_swing", "tau_gen", "theta_swing", "theta_rel",
                                   "omega_swing", "omega_rel"]
    for name, values in rec.columns.items():
        assert np.allclose(frame[name].to_numpy(), values, rtol=1e-11, atol=1e-13)
    bare = rec.to_csv(tmp_path / "bare.csv", state_sensors=False).read_text()
    assert "encoder_counts" not in bare and "# config: system" in bare


def test_trial_set_gives_the_papers_four_trials():
    chain = quiet_sensors()
    trials = trial_set("swing", default_rig("swing"), [], chain, 11, duration=20.0)
    assert list(trials) == ["train_1", "train_2", "train_3", "validation"]
    one, two = trials["train_1"].columns["tau_swing"], trials["train_2"].columns["tau_swing"]
    assert np.allclose(trials["train_3"].columns["tau_swing"], 1.25 * one)
    assert np.allclose(trials["validation"].columns["tau_swing"], 0.75 * two)
    assert abs(np.sqrt(np.mean(one[:-1] ** 2)) - 2.0) < 0.01
    seeds = {str(t.truth["seed"]) for t in trials.values()}
    assert len(seeds) == 4
