import json

import numpy as np
import pytest

import model
from model.data.bench import SensorModel, emulate, protocol_inputs, write_bench
from model.core.effects import Effect


def test_sensor_model_quantises_angles_and_adds_noise():
    p = model.default_params("system")
    t, u = model.pink_multisine(rms=2.0, seed=1, period=20.0, periods=1.0)
    tr = emulate("system", p, tau_swing=u, tau_gen=0.2 * u, seed=3)
    s = SensorModel()
    for ch, bits in (("theta_rel", 18), ("theta_swing", 25)):
        q = 2 * np.pi / 2**bits
        k = tr.get(ch) / q
        assert np.max(np.abs(k - np.round(k))) < 1e-6  # whole encoder counts
    truth = model.simulate("system", p, tau_swing=u, tau_gen=0.2 * u, dt=1e-3,
                           x0=model.equilibrium("system", p))
    dv = tr.get("omega_rel") - truth.omega_rel
    assert np.std(dv) == pytest.approx(s.velocity_sigma("omega_rel"), rel=0.05)
    dtau = tr.get("tau_swing") - u  # the column is what the transducer measured
    assert np.std(dtau) == pytest.approx(s.torque_noise_swing, rel=0.05)


def test_protocol_trials(bench):
    sets = protocol_inputs("swing", seed=2, duration=50.0)
    (n1, a, _), (n2, b, _), (n3, a5, _), (n4, b3, _) = sets
    assert (n1, n4) == ("train_1", "validation")
    np.testing.assert_allclose(a5["tau_swing"], 1.25 * a["tau_swing"])
    np.testing.assert_allclose(b3["tau_swing"], 0.75 * b["tau_swing"])
    assert np.corrcoef(a["tau_swing"], b["tau_swing"])[0, 1] < 0.5
    trials = bench("pendulum", duration=40.0)
    for tr in trials.values():
        assert abs(tr.get("tau_gen").mean()) < 0.01  # zero-mean generator torque
        thm = 0.7 * tr.get("theta_rel") - model.default_params("pendulum")["theta_s"]
        assert np.max(np.abs(thm)) < np.deg2rad(45.0)  # spring kept in its linear range


def test_write_bench_files_and_truth(tmp_path, drag_params):
    p = drag_params
    paths = write_bench(tmp_path, "pendulum", p, seed=4, duration=20.0)
    assert sorted(x.name for x in paths.values()) == [
        "train_1.csv", "train_2.csv", "train_3.csv", "truth.json", "validation.csv"]
    truth = json.loads((tmp_path / "truth.json").read_text())
    assert truth["effects"] == [{"effect": "quadratic_drag", "location": "pendulum",
                                 "params": {"c_q": 0.05}}]
    assert model.ParamSet.from_dict(truth["params"]) == p
    tr = model.read_trial(tmp_path / "validation.csv", config="pendulum")
    assert tr.n == 20_000 and tr.metadata["trial"] == "validation"


def test_effects_change_the_truth():
    base = model.default_params("pendulum")
    _, u = model.filtered_noise(rms=0.4, seed=1, duration=30.0)
    y0 = model.simulate("pendulum", base, tau_gen=u, dt=1e-3).theta_rel
    for e in (Effect("quadratic_drag", "pendulum", {"c_q": 0.2}),
              Effect("stribeck_friction", "pendulum", {"d_mu": 0.1, "v_s": 0.05}),
              Effect("backlash", "pendulum", {"delta": 0.01}),
              Effect("spring_stiffness", "pendulum", {"k_3": -10.0}),
              Effect("input_delay", "tau_gen", {"d": 0.02}),
              Effect("cogging_torque", "pendulum", {"A": 0.1, "n": 12})):
        y = model.simulate("pendulum", base.replace(effects=[e]), tau_gen=u, dt=1e-3).theta_rel
        assert np.max(np.abs(y - y0)) > 1e-3, e.name


def test_energy_with_conservative_and_dissipative_effects():
    eff = [Effect("backlash", "pendulum", {"delta": 0.02}),
           Effect("spring_stiffness", "pendulum", {"k_3": 5.0}),
           Effect("cogging_torque", "pendulum", {"A": 0.05, "n": 8})]
    p = model.default_params("system")
    free = p.replace(b_1=0.0, b_rel=0.0, mu_1=0.0, mu_2=0.0, effects=eff,
                     bounds={n: (0.0, 1.0) for n in ("b_1", "b_rel", "mu_1", "mu_2")})
    x0 = model.equilibrium("system", free) + np.array([0.1, 0.3, 0.0, 0.0])
    r = model.simulate("system", free, dt=1e-3, n=20_000, x0=x0)
    e = model.total_energy("system", free, r.outputs)
    # the dead zone's kinks cost RK4 its order at each crossing: conserved to 1e-4, not 1e-8
    assert np.max(np.abs(e - e[0])) < 1e-4 * np.ptp(model.total_energy(
        "system", free, np.column_stack([r.theta_swing, r.theta_rel, 0 * r.t, 0 * r.t])))
    lossy = p.replace(effects=eff + [Effect("quadratic_drag", "pendulum", {"c_q": 0.1}),
                                     Effect("stribeck_friction", "swing", {"d_mu": 0.05, "v_s": 0.02})])
    r = model.simulate("system", lossy, dt=1e-3, n=20_000, x0=x0)
    e = model.total_energy("system", lossy, r.outputs)
    assert np.max(np.diff(e)) <= 1e-9 and e[-1] < e[0]
