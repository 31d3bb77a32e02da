import json
import math

import pytest

import model
from model import ParameterError, ParamSet, default_params, initial_params


def test_defaults_are_the_spec_values():
    s = default_params("system")
    assert s["m_1"] == 84.12 and s["J_2"] == 0.451 and s["k_backlash"] == 7591.8
    assert s["theta_s"] == pytest.approx(math.radians(0.44))
    assert s["N_1"] == 3.0 and s["N_2"] == 0.7 and s["T_peak"] == 37.0
    sw = default_params("swing")
    assert (sw["m_tot"], sw["J_tot"], sw["L_y"], sw["L_x"]) == (100.34, 17.74, 0.359, 0.0199)
    pd = default_params("pendulum")
    assert pd["theta_s"] == pytest.approx(math.radians(0.0407))
    assert pd.bounds["k_backlash"] == (100.0, 1e5)
    assert set(pd.names) == {"m_2", "J_2", "r_2", "b_rel", "mu_2", "k_backlash", "theta_s"}


def test_initial_values_are_table_a1():
    assert initial_params("swing")["m_tot"] == 92.91
    assert initial_params("system")["theta_s"] == pytest.approx(math.radians(0.46))


@pytest.mark.parametrize("config", model.CONFIGS)
def test_json_round_trip(config, tmp_path):
    p = default_params(config).replace(bounds={next(iter(default_params(config).names)): (1e-3, 1e3)})
    path = tmp_path / "p.json"
    p.to_json(path)
    q = ParamSet.from_json(path)
    assert q == p
    assert dict(q.values) == dict(p.values)


def test_flat_mapping_and_config_check():
    p = ParamSet.from_dict({"m_2": 14.0}, config="pendulum")
    assert p["m_2"] == 14.0
    with pytest.raises(ParameterError, match="needs a config"):
        ParamSet.from_dict({"m_2": 14.0})
    data = default_params("swing").to_dict()
    with pytest.raises(ParameterError, match="'swing'.*'system'"):
        ParamSet.from_dict(data, config="system")


@pytest.mark.parametrize("change, name, text", [
    ({"m_2": -1.0}, "m_2", "must be > 0"),
    ({"J_2": 0.0}, "J_2", "must be > 0"),
    ({"mu_2": -0.1}, "mu_2", ">= 0"),
    ({"r_2": 0.5}, "r_2", "outside its bounds"),
    ({"r_2": float("nan")}, "r_2", "finite"),
    ({"r_2": "abc"}, "r_2", "number"),
])
def test_bad_values_name_the_parameter(change, name, text):
    with pytest.raises(ParameterError, match=text) as info:
        default_params("pendulum").replace(**change)
    assert info.value.name == name
    assert name in str(info.value)


def test_unknown_name_and_bad_bounds():
    with pytest.raises(ParameterError, match="unknown parameter 'm_3'") as info:
        default_params("system").replace(m_3=1.0)
    assert info.value.name == "m_3"
    with pytest.raises(ParameterError, match="bounds of J_2: lower 2 must be below upper 1"):
        default_params("pendulum").replace(bounds={"J_2": (2.0, 1.0)})
    with pytest.raises(ParameterError, match="bounds of m_2.*physically impossible"):
        default_params("pendulum").replace(bounds={"m_2": (-5.0, 20.0)})
    with pytest.raises(ParameterError, match="outside its bounds"):
        default_params("pendulum").replace(bounds={"m_2": (1.0, 2.0)})


def test_widened_bounds_admit_a_value():
    with pytest.raises(ParameterError, match="outside its bounds"):
        default_params("pendulum").replace(m_2=20.0)  # the default bounds refuse it
    p = default_params("pendulum").replace(m_2=20.0, bounds={"m_2": (1.0, 30.0)})
    assert p["m_2"] == 20.0 and p.bounds["m_2"] == (1.0, 30.0)
    assert ParamSet.from_dict(p.to_dict()) == p  # and the widened set round-trips


def test_param_json_is_valid_json_with_units():
    d = json.loads(default_params("system").to_json())
    assert d["units"]["theta_s"] == "rad"
    assert d["units"]["k_backlash"] == "N m/rad"
    assert d["bounds"]["N_1"][1] is None  # unbounded constants serialise as null


def test_effects_validate_round_trip_and_reach_the_vector(tmp_path):
    from model.core import layout
    from model.core.effects import Effect, parse_effect

    e = parse_effect("quadratic_drag:pendulum:c_q=0.05")
    p = default_params("system").replace(effects=[e, Effect("input_delay", "tau_gen", {"d": 0.01})])
    v = p.vector()
    assert v[layout.CQ_PD] == 0.05 and v[layout.D_GEN] == 0.01 and v[layout.CQ_SW] == 0.0
    p.to_json(tmp_path / "e.json")
    assert ParamSet.from_json(tmp_path / "e.json") == p
    with pytest.raises(ParameterError, match="does not exist in config 'swing'"):
        default_params("swing").replace(effects=[e])
    with pytest.raises(ParameterError, match="applies at pendulum, not 'swing'"):
        Effect("backlash", "swing", {"delta": 0.01})
    with pytest.raises(ParameterError, match="unknown effect 'magic'"):
        parse_effect("magic:swing:x=1")
    with pytest.raises(ParameterError, match="v_s must be > 0"):
        Effect("stribeck_friction", "swing", {"d_mu": 0.1, "v_s": 0.0})
    with pytest.raises(ParameterError, match="needs v_s"):
        Effect("stribeck_friction", "swing", {"d_mu": 0.1})
