"""Sensor-side effects in the simulator (SPEC section 10): input gains divide the input
columns, angle offsets shift the output angles and a given (measured) x0."""

import numpy as np
import pytest

import model
from model import default_params, equilibrium, simulate
from model.core.configs import MEASURED, OUTPUTS
from model.core.effects import Effect
from model.sim.simulate import simulate_batch

DT = 1e-3


def _inputs(config, seconds=8.0):
    _, u = model.pink_multisine(rms=1.0, seed=5, period=seconds, periods=1.0)
    return {"swing": {"tau_swing": 2 * u}, "pendulum": {"tau_gen": 0.4 * u},
            "system": {"tau_swing": 2 * u, "tau_gen": 0.2 * u[::-1].copy()}}[config]


def _sensor_sets(config):
    """Runs with different gains and offsets (and one without), for one batch."""
    p = default_params(config)
    gain = "tau_gen" if config == "pendulum" else "tau_swing"
    joint = "pendulum" if config == "pendulum" else "swing"
    sets = [p,
            p.replace(effects=[Effect("input_gain", gain, {"g": 0.05})]),
            p.replace(effects=[Effect("angle_offset", joint, {"theta_0": 0.01})]),
            p.replace(effects=[Effect("input_gain", gain, {"g": -0.03}),
                               Effect("angle_offset", joint, {"theta_0": -0.02}),
                               Effect("input_delay", gain, {"d": 0.0025})])]
    sets.append(p.replace(effects=[Effect("input_offset", gain, {"b_0": 0.05}),
                                   Effect("velocity_lag", joint, {"tau_v": 0.002})]))
    if config == "system":
        sets.append(p.replace(effects=[Effect("input_gain", "tau_gen", {"g": 0.08}),
                                       Effect("angle_offset", "pendulum", {"theta_0": 0.015}),
                                       Effect("angle_offset", "swing", {"theta_0": 0.005}),
                                       Effect("input_offset", "tau_gen", {"b_0": -0.02}),
                                       Effect("velocity_lag", "pendulum", {"tau_v": 0.001})]))
    return sets


def _kicked(config, p, kick):
    """The rest state of ``p`` with ``kick`` (measured layout) on the channels ``config``
    measures."""
    return equilibrium(config, p) + [k if ch in MEASURED[config] else 0.0
                                     for k, ch in zip(kick, OUTPUTS)]


def test_input_gain_drives_the_model_with_column_over_one_plus_g():
    p = default_params("pendulum")
    u = _inputs("pendulum")["tau_gen"]
    pe = p.replace(effects=[Effect("input_gain", "tau_gen", {"g": 0.06})])
    a = simulate("pendulum", pe, tau_gen=u, dt=DT)
    b = simulate("pendulum", p, tau_gen=u / 1.06, dt=DT)
    np.testing.assert_allclose(a.outputs, b.outputs, rtol=0, atol=1e-14)


def test_input_offset_drives_the_model_with_column_less_b_0():
    p = default_params("pendulum")
    u = _inputs("pendulum")["tau_gen"]
    pe = p.replace(effects=[Effect("input_offset", "tau_gen", {"b_0": 0.04}),
                            Effect("input_gain", "tau_gen", {"g": 0.06})])
    a = simulate("pendulum", pe, tau_gen=u, dt=DT)
    b = simulate("pendulum", p, tau_gen=(u - 0.04) / 1.06, dt=DT)
    np.testing.assert_allclose(a.outputs, b.outputs, rtol=0, atol=1e-14)


@pytest.mark.parametrize("where", ["swing@swing", "pendulum@pendulum", "swing@system",
                                   "pendulum@system"])
def test_velocity_lag_filters_the_output_velocity_from_its_first_sample(where):
    from model.sim.simulate import lag_coefficients, lag_filter

    joint, config = where.split("@")
    col, tau = (2 if joint == "swing" else 3), 0.0017
    p = default_params(config)
    x0 = _kicked(config, p, [0.02, 0.05, 0.3, -0.4])
    a = simulate(config, p.replace(effects=[Effect("velocity_lag", joint, {"tau_v": tau})]),
                 dt=DT, x0=x0, **_inputs(config))
    b = simulate(config, p, dt=DT, x0=x0, **_inputs(config))
    # the filter starts at the first model velocity: no start transient, the first row is x0
    np.testing.assert_array_equal(a.outputs[0], x0)
    others = [j for j in range(4) if j != col]
    np.testing.assert_array_equal(a.outputs[:, others], b.outputs[:, others])
    v, y = b.outputs[:, col], a.outputs[:, col]
    (c, b0, b1), _ = lag_coefficients(tau, DT)
    np.testing.assert_allclose(y[1:], c * y[:-1] + b0 * v[1:] + b1 * v[:-1], rtol=0,
                               atol=1e-12)
    np.testing.assert_allclose(y, lag_filter(v, tau, DT), rtol=0, atol=1e-13)
    assert np.abs(y - v).max() > 1e-3


def test_the_lag_discretisation_is_the_continuous_filter_for_a_velocity_linear_in_time():
    """Exact on a ramp (after the start), the identity at tau_v = 0, DC gain 1, and the
    continuous first-order filter's response to a sine to O(dt^2)."""
    from model.sim.simulate import lag_coefficients, lag_filter

    dt, tau = 1e-3, 0.002
    t = dt * np.arange(4000)
    ramp = 3.0 * t
    y = lag_filter(ramp, tau, dt)
    # the continuous filter of a ramp started at rest at 0: 3 (t - tau (1 - exp(-t/tau)))
    np.testing.assert_allclose(y, 3.0 * (t - tau * (1 - np.exp(-t / tau))), rtol=0, atol=1e-12)
    (a, b0, b1), _ = lag_coefficients(tau, dt)
    assert b0 + b1 == pytest.approx(1 - a, rel=1e-14)
    assert lag_coefficients(0.0, dt)[0] == (0.0, 1.0, 0.0)
    v = np.sin(2 * np.pi * 10 * t)
    assert lag_filter(v, 0.0, dt) is v
    w = 2 * np.pi * 10
    H = 1 / (1 + 1j * w * tau)
    cont = np.abs(H) * np.sin(w * t + np.angle(H))
    assert np.abs(lag_filter(v, tau, dt) - cont)[1000:].max() < 2e-3


@pytest.mark.parametrize("config, joint, col", [("swing", "swing", 0),
                                                ("pendulum", "pendulum", 1),
                                                ("system", "pendulum", 1),
                                                ("system", "swing", 0)])
def test_angle_offset_shifts_the_outputs_and_a_given_x0(config, joint, col):
    p = default_params(config)
    th0 = 0.013
    pe = p.replace(effects=[Effect("angle_offset", joint, {"theta_0": th0})])
    u = _inputs(config)
    shift = np.zeros(4)
    shift[col] = th0
    # x0 None: the model's own rest state (true coordinates), seen through the encoder
    a, b = simulate(config, pe, dt=DT, **u), simulate(config, p, dt=DT, **u)
    np.testing.assert_allclose(a.outputs, b.outputs + shift, rtol=0, atol=1e-13)
    np.testing.assert_allclose(a.x0, equilibrium(config, p) + shift, rtol=0, atol=1e-15)
    # a given x0 is what the encoders read: the true start is x0 - theta_0
    x0 = _kicked(config, p, [0.02, 0.05, 0.0, 0.1])
    a = simulate(config, pe, dt=DT, x0=x0, **u)
    b = simulate(config, p, dt=DT, x0=x0 - shift, **u)
    np.testing.assert_allclose(a.outputs, b.outputs + shift, rtol=0, atol=1e-13)
    assert np.array_equal(a.x0, x0)  # the result keeps x0 as given
    np.testing.assert_allclose(a.outputs[0], x0, rtol=0, atol=1e-15)
    # the velocities are not offset
    np.testing.assert_array_equal(a.outputs[:, 2:], b.outputs[:, 2:])


@pytest.mark.parametrize("config", model.CONFIGS)
def test_batch_agrees_with_single_runs(config):
    sets = _sensor_sets(config)
    u = _inputs(config)
    eq = equilibrium(config, sets[0])
    X0 = np.stack([eq + np.array([0.01 * i, 0.02 * i, 0.0, -0.05 * i])
                   for i in range(len(sets))])
    out, status = simulate_batch(config, sets, dt=DT, x0=X0, **u)
    assert (status == -1).all()
    out0, _ = simulate_batch(config, sets, dt=DT, **u)
    for i, ps in enumerate(sets):
        one = simulate(config, ps, dt=DT, x0=X0[i], **u).outputs
        np.testing.assert_allclose(out[i], one, rtol=0, atol=1e-12)
        np.testing.assert_allclose(out0[i], simulate(config, ps, dt=DT, **u).outputs,
                                   rtol=0, atol=1e-12)
    # the runs really differ: each has its own gain and offset
    assert min(np.max(np.abs(out0[i] - out0[0])) for i in range(1, len(sets))) > 1e-4


def test_batch_with_shared_input_rows_and_an_input_index():
    sets = _sensor_sets("pendulum")
    u = _inputs("pendulum")["tau_gen"]
    U = np.stack([u, 0.5 * u])
    index = [1, 0, 1, 0, 1]
    out, _ = simulate_batch("pendulum", sets, tau_gen=U, dt=DT, input_index=index)
    for i, (ps, j) in enumerate(zip(sets, index)):
        np.testing.assert_allclose(out[i], simulate("pendulum", ps, tau_gen=U[j], dt=DT).outputs,
                                   rtol=0, atol=1e-12)


@pytest.mark.parametrize("config", model.CONFIGS)
def test_linear_variant_ignores_sensor_effects(config):
    sets = _sensor_sets(config)
    u = _inputs(config)
    x0 = equilibrium(config, sets[0], "linear") + np.array([0.01, 0.02, 0.0, 0.0])
    ref = simulate(config, sets[0], dt=DT, x0=x0, variant="linear", **u).outputs
    for ps in sets[1:]:
        r = simulate(config, ps, dt=DT, x0=x0, variant="linear", **u)
        np.testing.assert_array_equal(r.outputs, ref)
    out, _ = simulate_batch(config, sets, dt=DT, x0=np.tile(x0, (len(sets), 1)),
                            variant="linear", **u)
    for o in out:
        np.testing.assert_allclose(o, ref, rtol=0, atol=1e-12)


def test_runs_without_sensor_effects_are_unchanged_bitwise():
    # an effect-free run takes exactly the path it took before the sensor effects existed
    p = default_params("system")
    u = _inputs("system")
    a = simulate("system", p, dt=DT, **u)
    x0 = equilibrium("system", p)
    b = simulate("system", p, dt=DT, x0=x0, **u)
    np.testing.assert_array_equal(a.outputs, b.outputs)
    assert np.array_equal(b.x0, x0)
