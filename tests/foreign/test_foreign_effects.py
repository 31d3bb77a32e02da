"""Each effect moves the recorded response the way it should."""

import numpy as np
import pytest

from helpers_foreign import free_motion, quiet_sensors, rest
from model.foreign.excitation import BandNoise, Multisine, Sine
from model.foreign.record import record
from model.foreign.rig import default_rig
from test_foreign_physics import energy


def decay_energy(config, effects):
    """Energy of a free decay without the Coulomb terms (which, by stopping the
    joint, make a slower joint lose less), so only viscous friction and the effect act."""
    rig = {**default_rig(config), "mu_1": 0.0, "mu_2": 0.0}
    x0 = rest(config, rig, effects).copy()
    x0[:2] += [0.2, 0.5] if config != "system" else [0.05, 0.2]
    t, y = free_motion(config, rig, x0, 8.0, effects=effects)
    return energy(config, rig, y[:, :2]) if config != "system" else None


@pytest.mark.parametrize("form", [{}, {"p": 1.6}, {"p": 2.4}])
def test_drag_removes_energy_faster(form):
    for config, location in (("swing", "swing"), ("pendulum", "pendulum")):
        drag = [{"effect": "quadratic_drag", "location": location, "params": {"c_q": 0.3},
                 "form": form}]
        plain, dragged = decay_energy(config, []), decay_energy(config, drag)
        early = 400   # 2 s
        assert dragged[early] < plain[early] - 1e-3
        assert np.max(np.diff(dragged)) < 1e-7


@pytest.mark.parametrize("effect", [
    {"effect": "stribeck_friction", "params": {"d_mu": 0.2, "v_s": 0.05}},
    {"effect": "stribeck_friction", "params": {"d_mu": 0.2, "v_s": 0.05}, "form": {"p": 0.7}},
    {"effect": "deflection_damping", "params": {"c": 5.0}},
    {"effect": "localised_friction", "params": {"A": 0.3, "theta0": 0.1, "w": 0.05}},
    {"effect": "load_coulomb", "params": {"c": 0.02}},
    {"effect": "damping_drift", "params": {"db": 1.0}},
    {"effect": "hysteretic_friction", "params": {"F_c": 0.2, "sigma": 50.0}},
])
def test_dissipative_effects_remove_energy(effect):
    effect = {**effect, "location": "pendulum"}
    plain, changed = decay_energy("pendulum", []), decay_energy("pendulum", [effect])
    early = 400
    assert changed[early] < plain[early] - 1e-4


def short_trial(config, effects, sensors=None, inputs=None, duration=30.0, seed=5):
    rig = default_rig(config)
    if inputs is None:
        inputs = {"tau_swing": Multisine(3, 2.0, period_s=30.0)} if config == "swing" else \
            {"tau_gen": Multisine(4, 0.4, period_s=30.0)}
    return record(config, rig, effects, sensors or quiet_sensors(), inputs, duration, seed)


@pytest.mark.parametrize("effect", [
    {"effect": "backlash", "location": "pendulum", "params": {"delta": 0.01}},
    {"effect": "backlash", "location": "pendulum", "params": {"delta": 0.01},
     "form": {"k_contact": 500.0, "c_contact": 0.5}},
    {"effect": "spring_stiffness", "location": "pendulum", "params": {"k_3": -10.0}},
    {"effect": "cogging_torque", "location": "pendulum", "params": {"A": 0.1, "n": 37}},
    {"effect": "input_saturation", "location": "tau_gen", "params": {"L": 0.3}},
    {"effect": "input_deadzone", "location": "tau_gen", "params": {"L": 0.05}},
])
def test_rig_effects_change_the_motion(effect):
    plain, changed = short_trial("pendulum", []), short_trial("pendulum", [effect])
    gap = np.abs(plain.columns["theta_rel"] - changed.columns["theta_rel"]).max()
    assert gap > 1e-4, gap
    assert np.array_equal(plain.columns["tau_gen"], changed.columns["tau_gen"])


def peak_lag(a, b, fs, max_lag):
    """Lag (s) by which b trails a, from the cross-correlation peak (parabolic refine)."""
    lags = np.arange(-max_lag, max_lag + 1)
    c = np.array([np.dot(a[max_lag:-max_lag], np.roll(b, -k)[max_lag:-max_lag])
                  for k in lags])
    i = int(np.argmax(c))
    shift = 0.5 * (c[i - 1] - c[i + 1]) / (c[i - 1] - 2 * c[i] + c[i + 1])
    return (lags[i] + shift) / fs


def test_input_delay_shifts_the_response_by_d():
    d, inputs = 0.037, {"tau_swing": BandNoise(7, 2.0, duration_s=40.0)}
    plain = short_trial("swing", [], inputs=inputs, duration=40.0)
    late = short_trial("swing", [{"effect": "input_delay", "location": "tau_swing",
                                  "params": {"d": d}}], inputs=inputs, duration=40.0)
    lag = peak_lag(plain.columns["theta_swing"] - plain.columns["theta_swing"].mean(),
                   late.columns["theta_swing"] - late.columns["theta_swing"].mean(),
                   1000.0, 80)
    assert abs(lag - d) < 1e-3, lag
    assert np.array_equal(plain.columns["tau_swing"], late.columns["tau_swing"])


def test_input_gain_and_offset_scale_only_the_column():
    effects = [{"effect": "input_gain", "location": "tau_swing", "params": {"g": 0.1}},
               {"effect": "input_offset", "location": "tau_swing", "params": {"b_0": 0.2}}]
    plain, read = short_trial("swing", []), short_trial("swing", effects)
    assert np.allclose(read.columns["tau_swing"], 1.1 * plain.columns["tau_swing"] + 0.2)
    assert np.array_equal(plain.columns["theta_swing"], read.columns["theta_swing"])


def test_angle_offset_shifts_the_angle_column():
    effect = [{"effect": "angle_offset", "location": "pendulum", "params": {"theta_0": 0.01}}]
    plain, read = short_trial("pendulum", []), short_trial("pendulum", effect)
    assert np.allclose(read.columns["theta_rel"] - plain.columns["theta_rel"], 0.01,
                       atol=1e-8)


@pytest.mark.parametrize("velocity", ["tachometer", "derivative"])
def test_velocity_lag_lags_the_velocity_column(velocity):
    from model.foreign.sensors import JointSensor
    tau_v = 0.02
    sensors = quiet_sensors(swing=JointSensor(30, velocity, cutoff_hz=300.0))
    inputs = {"tau_swing": Sine(2.0, 0.5)}
    plain = short_trial("swing", [], sensors, inputs, 20.0)
    lagged = short_trial("swing", [{"effect": "velocity_lag", "location": "swing",
                                    "params": {"tau_v": tau_v}}], sensors, inputs, 20.0)
    w0, w1 = plain.columns["omega_swing"][5000:], lagged.columns["omega_swing"][5000:]
    lag = peak_lag(w0 - w0.mean(), w1 - w1.mean(), 1000.0, 60)
    expected = np.arctan(2 * np.pi * 0.5 * tau_v) / (2 * np.pi * 0.5)
    assert abs(lag - expected) < 1.5e-3, (lag, expected)
    # the motion is the same (the filter state changes only the solver's steps)
    assert np.allclose(plain.columns["theta_swing"], lagged.columns["theta_swing"], atol=1e-7)


def test_effect_at_an_impossible_location_is_refused():
    with pytest.raises(ValueError, match="not possible"):
        short_trial("swing", [{"effect": "cogging_torque", "location": "pendulum",
                               "params": {"A": 0.1, "n": 3}}])
    with pytest.raises(ValueError, match="outside"):
        short_trial("pendulum", [{"effect": "quadratic_drag", "location": "pendulum",
                                  "params": {"c_q": 0.1}, "form": {"p": 3.0}}])
