"""The bench emulator's sensor side: configurable noise (SensorModel.noise_scale) and the
sensor-side effects of SPEC section 10 acting on the columns, not on the rig."""

import json

import numpy as np
import pytest

import model
from model import default_params, simulate
from model.core.configs import MEASURED
from model.core.effects import Effect
from model.core.errors import ConfigError
from model.data.bench import SensorModel, emulate, rig_truth, write_bench
from model.data.evaluate import simulate_trial

#: no noise at all, and encoders a thousand times finer than the bench's
CLEAN = SensorModel().scaled(theta_swing=1e-3, theta_rel=1e-3, omega_swing=0.0, omega_rel=0.0,
                             tau_swing=0.0, tau_gen=0.0)
FINE_Q = 2 * np.pi / 2**18 * 1e-3  # the coarser of the two fine quanta (rad)


def _inputs(config, seconds=20.0):
    _, u = model.pink_multisine(rms=1.0, seed=7, period=seconds, periods=1.0)
    _, v = model.pink_multisine(rms=1.0, seed=8, period=seconds, periods=1.0)
    return {"swing": {"tau_swing": 2.0 * u}, "pendulum": {"tau_gen": 0.4 * u},
            "system": {"tau_swing": 2.0 * u, "tau_gen": 0.2 * v}}[config]


def _round_trip(config, effect):
    """(largest |model - data| over the angles with the effect in the model, without it)."""
    base = default_params(config)
    truth = base.replace(effects=[effect])
    trial = emulate(config, truth, sensor=CLEAN, seed=2, **_inputs(config))
    errs = []
    for params in (truth, base):
        res = simulate_trial(trial, config, params)  # x0: the trial's first (measured) sample
        errs.append(max(np.max(np.abs(res.channel(ch) - trial.get(ch)))
                        for ch in ("theta_swing", "theta_rel") if trial.has(ch)))
    return trial, errs


def test_input_gain_round_trip():
    trial, (with_it, without) = _round_trip(
        "pendulum", Effect("input_gain", "tau_gen", {"g": 0.06}))
    u = _inputs("pendulum")["tau_gen"]
    np.testing.assert_allclose(trial.get("tau_gen"), 1.06 * u, rtol=1e-15)  # what it reads
    assert with_it < 5 * FINE_Q
    assert without > 1e-2  # a 6 % stronger drive is a clearly different response


@pytest.mark.parametrize("config, joint", [("swing", "swing"), ("system", "pendulum"),
                                           ("system", "swing")])
def test_angle_offset_round_trip(config, joint):
    th0 = 0.02
    trial, (with_it, without) = _round_trip(
        config, Effect("angle_offset", joint, {"theta_0": th0}))
    assert with_it < 5 * FINE_Q
    assert without > 0.2 * th0
    # the column is the true angle + theta_0 (the rig itself moves as modelled)
    rig = simulate(config, default_params(config), dt=trial.dt, **_inputs(config))
    ch = "theta_rel" if joint == "pendulum" else "theta_swing"
    np.testing.assert_allclose(trial.get(ch) - rig.channel(ch), th0, rtol=0, atol=FINE_Q)


def test_sensor_effects_are_not_simulated_as_model_corrections():
    truth = default_params("pendulum").replace(effects=[
        Effect("input_gain", "tau_gen", {"g": 0.1}), Effect("angle_offset", "pendulum",
                                                            {"theta_0": 0.05}),
        Effect("quadratic_drag", "pendulum", {"c_q": 0.05})])
    rig = rig_truth(truth)
    assert [e.name for e in rig.effects] == ["quadratic_drag"]
    assert rig_truth(rig) is rig
    u = _inputs("pendulum")["tau_gen"]
    tr = emulate("pendulum", truth, tau_gen=u, sensor=CLEAN)
    true = simulate("pendulum", rig, tau_gen=u, dt=1e-3)
    np.testing.assert_allclose(tr.get("theta_rel"), true.theta_rel + 0.05, rtol=0, atol=FINE_Q)
    np.testing.assert_array_equal(tr.get("omega_rel"), true.omega_rel)


def _noise(trial, rig, u):
    """Per channel: the column minus what the sensor saw (true signal, true torque)."""
    out = {"tau_gen": trial.get("tau_gen") - u}
    for ch in ("theta_rel", "omega_rel"):
        out[ch] = trial.get(ch) - rig.channel(ch)
    return out


def test_scaled_changes_the_noise_of_exactly_that_channel():
    p = default_params("pendulum")
    u = _inputs("pendulum", seconds=20.0)["tau_gen"]
    rig = simulate("pendulum", p, tau_gen=u, dt=1e-3)
    base = SensorModel()
    ref = _noise(emulate("pendulum", p, tau_gen=u, seed=9, sensor=base), rig, u)
    q = base.quantum("theta_rel")
    sigma = {"omega_rel": base.velocity_sigma("omega_rel"), "tau_gen": base.torque_sigma("tau_gen"),
             "theta_rel": q / np.sqrt(12.0)}  # encoder rounding: uniform over one count
    for ch in ("omega_rel", "tau_gen", "theta_rel"):
        assert np.std(ref[ch]) == pytest.approx(sigma[ch], rel=0.05), ch
    for ch, factor in (("omega_rel", 3.0), ("tau_gen", 0.25), ("theta_rel", 8.0)):
        s = base.scaled(**{ch: factor})
        got = _noise(emulate("pendulum", p, tau_gen=u, seed=9, sensor=s), rig, u)
        assert np.std(got[ch]) == pytest.approx(factor * sigma[ch], rel=0.05), ch
        for other in set(ref) - {ch}:  # the others are bitwise what they were
            np.testing.assert_array_equal(got[other], ref[other])
    off = _noise(emulate("pendulum", p, tau_gen=u, seed=9, sensor=base.scaled(tau_gen=0.0)),
                 rig, u)
    assert not off["tau_gen"].any()  # scale 0: the column is the true torque


def test_sensor_model_accessors_and_scaled():
    s = SensorModel()
    assert s.noise_scale == () and s.scale("omega_rel") == 1.0
    t = s.scaled(omega_rel=2.0, tau_swing=0.5).scaled(omega_rel=1.5)
    assert t.noise_scale == (("omega_rel", 3.0), ("tau_swing", 0.5))  # sorted, compounded
    assert t.velocity_sigma("omega_rel") == pytest.approx(3.0 * s.velocity_sigma("omega_rel"))
    assert t.velocity_sigma("omega_swing") == s.velocity_sigma("omega_swing")
    assert t.torque_sigma("tau_swing") == pytest.approx(0.01)
    assert t.torque_sigma("tau_gen") == s.torque_noise_gen
    assert s.scaled(theta_swing=0.5).quantum("theta_swing") == 0.5 * s.quantum("theta_swing")
    assert hash(t) == hash(SensorModel(noise_scale={"tau_swing": 0.5, "omega_rel": 3.0}))
    assert s == SensorModel()  # scaled() returned new models
    with pytest.raises(ConfigError, match="unknown channel 'omega'"):
        s.scaled(omega=2.0)
    with pytest.raises(ConfigError, match="must be a finite number >= 0"):
        s.scaled(tau_gen=-1.0)
    with pytest.raises(ConfigError, match="unknown channel"):
        SensorModel(noise_scale=(("t", 1.0),))


def test_write_bench_records_sensor_and_sensor_effects(tmp_path):
    truth = default_params("pendulum").replace(effects=[
        Effect("input_gain", "tau_gen", {"g": 0.06}),
        Effect("angle_offset", "pendulum", {"theta_0": -0.01})])
    sensor = SensorModel().scaled(omega_rel=2.0)
    write_bench(tmp_path, "pendulum", truth, seed=4, duration=10.0, sensor=sensor)
    doc = json.loads((tmp_path / "truth.json").read_text())
    assert doc["sensor"]["noise_scale"] == {"omega_rel": 2.0}
    assert doc["sensor"]["bits_rel"] == 18
    assert SensorModel(**doc["sensor"]) == sensor
    assert doc["effects"] == [
        {"effect": "input_gain", "location": "tau_gen", "params": {"g": 0.06}},
        {"effect": "angle_offset", "location": "pendulum", "params": {"theta_0": -0.01}}]
    assert model.ParamSet.from_dict(doc["params"]) == truth
    tr = model.read_trial(tmp_path / "validation.csv", config="pendulum")
    assert tr.n == 10_000


def _velocity_round_trip(config, effect):
    """(largest |model - data| over the velocities with the effect in the model, without)."""
    base = default_params(config)
    trial = emulate(config, base.replace(effects=[effect]), sensor=CLEAN, seed=2,
                    **_inputs(config))
    errs = []
    for params in (base.replace(effects=[effect]), base):
        res = simulate_trial(trial, config, params)
        errs.append(max(np.max(np.abs(res.channel(ch) - trial.get(ch)))
                        for ch in ("omega_swing", "omega_rel") if trial.has(ch)))
    return trial, errs


@pytest.mark.parametrize("config, role, b_0", [("pendulum", "tau_gen", 0.05),
                                               ("swing", "tau_swing", 0.3),
                                               ("system", "tau_gen", -0.04),
                                               ("system", "tau_swing", -0.2)])
def test_input_offset_round_trip(config, role, b_0):
    trial, (with_it, without) = _round_trip(config, Effect("input_offset", role, {"b_0": b_0}))
    np.testing.assert_allclose(trial.get(role), _inputs(config)[role] + b_0, rtol=0,
                               atol=1e-14)  # what it reads
    assert with_it < 5 * FINE_Q
    assert without > 1e3 * FINE_Q  # a constant torque moves the rest angle


@pytest.mark.parametrize("config, joint", [("swing", "swing"), ("pendulum", "pendulum"),
                                           ("system", "swing"), ("system", "pendulum")])
def test_velocity_lag_round_trip(config, joint):
    effect = Effect("velocity_lag", joint, {"tau_v": 0.002})
    trial, (with_it, without) = _velocity_round_trip(config, effect)
    lagged = "omega_swing" if joint == "swing" else "omega_rel"
    assert with_it < 1e-6  # the start's angle quantum (1e-3 of the bench's) and no more
    assert without > 2 * SensorModel().velocity_sigma(lagged)  # above the bench's noise
    # the angles are the rig's own, the other joint's velocity too
    plain = emulate(config, default_params(config), sensor=CLEAN, seed=2, **_inputs(config))
    for ch in MEASURED[config]:
        if ch != lagged:
            np.testing.assert_array_equal(trial.get(ch), plain.get(ch))


def test_velocity_lag_residual_is_the_velocity_noise_only_with_the_lag():
    """With the drive's noise on: the model with the lag leaves the velocity noise (its
    sigma, as SensorModel states it: the noise is added after the filter), without it a
    residual more than twice that (a 2 ms lag of the pendulum's velocity is about twice the
    drive's noise on this excitation)."""
    base = default_params("pendulum")
    truth = base.replace(effects=[Effect("velocity_lag", "pendulum", {"tau_v": 0.002})])
    sensor = SensorModel(noise_scale={**dict(CLEAN.noise_scale), "omega_rel": 1.0})
    u = _inputs("pendulum")["tau_gen"]
    trial = emulate("pendulum", truth, tau_gen=u, sensor=sensor, seed=5)
    sigma = sensor.velocity_sigma("omega_rel")
    rms = {}
    for name, params in (("with", truth), ("without", base)):
        res = simulate("pendulum", params, tau_gen=trial.get("tau_gen"), dt=trial.dt)
        rms[name] = float(np.sqrt(np.mean((trial.get("omega_rel") - res.omega_rel) ** 2)))
    assert rms["with"] == pytest.approx(sigma, rel=0.03)
    assert rms["without"] > 2 * sigma


def test_rig_truth_removes_the_offset_and_the_lag():
    truth = default_params("system").replace(effects=[
        Effect("input_offset", "tau_gen", {"b_0": 0.05}),
        Effect("velocity_lag", "swing", {"tau_v": 0.001}),
        Effect("quadratic_drag", "swing", {"c_q": 0.2})])
    assert [e.name for e in rig_truth(truth).effects] == ["quadratic_drag"]
