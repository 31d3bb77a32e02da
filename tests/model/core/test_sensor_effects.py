"""The sensor-side entries of the effect catalogue (SPEC section 10): input_gain, angle_offset,
input_offset, velocity_lag."""

import math

import pytest

from model import ParameterError, default_params
from model.core import layout as L
from model.core.effects import CATALOGUE, Effect, is_sensor, parse_effect


def test_sensor_slots_are_appended_after_the_core_ones():
    assert (L.G_SW, L.G_GEN, L.TH0_SW, L.TH0_PD) == (36, 37, 38, 39)
    assert L.NP_CORE == 36 == L.PTO_TH + 1
    # the extra-torque term slots (SPEC section 11) come after the sensor ones, the input
    # offsets and velocity lags after those (no slot renumbered)
    assert L.TF0 == L.TH0_PD + 1 and L.B0_SW == L.XC + 4
    assert (L.B0_SW, L.B0_GEN, L.TV_SW, L.TV_PD) == (54, 55, 56, 57) and L.NP == 58
    p = default_params("system").replace(effects=[
        Effect("input_gain", "tau_swing", {"g": 0.01}), Effect("input_gain", "tau_gen", {"g": -0.02}),
        Effect("angle_offset", "swing", {"theta_0": 0.03}),
        Effect("angle_offset", "pendulum", {"theta_0": -0.04})])
    v = p.vector()
    assert v.size == L.NP
    assert (v[L.G_SW], v[L.G_GEN], v[L.TH0_SW], v[L.TH0_PD]) == (0.01, -0.02, 0.03, -0.04)
    # the core's slots are untouched by sensor effects
    assert (v[:L.NP_CORE] == default_params("system").vector()[:L.NP_CORE]).all()


def test_catalogue_entries_and_sensor_flag():
    g, off = CATALOGUE["input_gain"], CATALOGUE["angle_offset"]
    assert g.locations == ("tau_swing", "tau_gen") and g.params == ("g",) and g.units == ("1",)
    assert off.locations == ("swing", "pendulum") and off.params == ("theta_0",)
    assert off.units == ("rad",)
    assert g.positive == (None,) and off.positive == (None,)  # signed
    assert g.search == ((-0.5, 0.5),) and off.search == ((-0.2, 0.2),)
    b, lag = CATALOGUE["input_offset"], CATALOGUE["velocity_lag"]
    assert b.locations == ("tau_swing", "tau_gen") and b.params == ("b_0",)
    assert b.units == ("N m",) and b.positive == (None,)  # signed
    assert lag.locations == ("swing", "pendulum") and lag.params == ("tau_v",)
    assert lag.units == ("s",) and lag.positive == (False,)  # >= 0, 0 = absent
    assert b.search == ((-2.0, 2.0),) and lag.search == ((0.0, 0.02),)
    sensor = ("input_gain", "angle_offset", "input_offset", "velocity_lag")
    assert all(is_sensor(n) for n in sensor)
    assert not any(is_sensor(n) for n in CATALOGUE if n not in sensor)
    with pytest.raises(ParameterError, match="unknown effect"):
        is_sensor("gain")


def test_signed_values_are_accepted():
    assert Effect("input_gain", "tau_gen", {"g": -0.3}).params["g"] == -0.3
    assert Effect("angle_offset", "pendulum", {"theta_0": -0.1}).params["theta_0"] == -0.1
    assert parse_effect("angle_offset:swing:theta_0=-0.01").params == {"theta_0": -0.01}
    assert Effect("input_offset", "tau_swing", {"b_0": -0.2}).params["b_0"] == -0.2
    assert parse_effect("velocity_lag:pendulum:tau_v=0.002").params == {"tau_v": 0.002}


def test_offset_and_lag_slots():
    p = default_params("system").replace(effects=[
        Effect("input_offset", "tau_swing", {"b_0": 0.2}),
        Effect("input_offset", "tau_gen", {"b_0": -0.03}),
        Effect("velocity_lag", "swing", {"tau_v": 0.001}),
        Effect("velocity_lag", "pendulum", {"tau_v": 0.0025})])
    v = p.vector()
    assert (v[L.B0_SW], v[L.B0_GEN], v[L.TV_SW], v[L.TV_PD]) == (0.2, -0.03, 0.001, 0.0025)
    assert (v[:L.NP_CORE] == default_params("system").vector()[:L.NP_CORE]).all()


@pytest.mark.parametrize("name, loc, params, field, match", [
    ("input_gain", "tau_gen", {"g": -1.0}, "g", "g must be > -1"),
    ("input_gain", "tau_swing", {"g": -1.5}, "g", "g must be > -1"),
    ("input_gain", "tau_gen", {"g": math.inf}, "g", "g must be a finite number"),
    ("input_gain", "tau_gen", {"g": True}, "g", "g must be a finite number"),
    ("angle_offset", "swing", {"theta_0": math.nan}, "theta_0", "theta_0 must be a finite"),
    ("angle_offset", "swing", {"theta": 0.1}, "theta", "no parameter 'theta'"),
    ("angle_offset", "swing", {}, "theta_0", "needs theta_0"),
    ("angle_offset", "tau_gen", {"theta_0": 0.1}, "location", "applies at swing, pendulum"),
    ("input_gain", "pendulum", {"g": 0.1}, "location", "applies at tau_swing, tau_gen"),
    ("velocity_lag", "pendulum", {"tau_v": -0.001}, "tau_v", "tau_v must be >= 0"),
    ("input_offset", "tau_gen", {"b_0": math.nan}, "b_0", "b_0 must be a finite"),
    ("input_offset", "swing", {"b_0": 0.1}, "location", "applies at tau_swing, tau_gen"),
    ("velocity_lag", "tau_gen", {"tau_v": 0.001}, "location", "applies at swing, pendulum"),
])
def test_validation_errors_name_the_field(name, loc, params, field, match):
    with pytest.raises(ParameterError, match=match) as err:
        Effect(name, loc, params)
    assert err.value.name == field


def test_a_location_the_config_lacks_is_refused():
    with pytest.raises(ParameterError, match="does not exist in config 'pendulum'") as err:
        default_params("pendulum").replace(
            effects=[Effect("angle_offset", "swing", {"theta_0": 0.01})])
    assert err.value.name == "location"
