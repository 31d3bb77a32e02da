"""The exact equivalents of model.gap.pipeline.structural, checked by simulation: the swing with a
sensor-side effect and the swing without it, with the absorbed values, read the same."""

import numpy as np
import pytest

from model.core.effects import Effect
from model.core.params import default_params
from model.gap.pipeline.structural import EXACT, absorbed, cannot_exclude
from model.sim.simulate import simulate

DT = 0.002


def _torque(n):
    t = np.arange(n) * DT
    return 3.0 * np.sin(2 * np.pi * 0.55 * t) + 1.5 * np.sin(2 * np.pi * 1.3 * t + 0.4)


@pytest.mark.parametrize("effect", [Effect("angle_offset", "swing", {"theta_0": 0.03}),
                                    Effect("angle_offset", "swing", {"theta_0": -0.02}),
                                    Effect("input_gain", "tau_swing", {"g": -0.04}),
                                    Effect("input_gain", "tau_swing", {"g": 0.012})])
def test_absorbed_values_reproduce_the_effect(effect):
    base = default_params("swing")
    values = absorbed(base, effect)
    assert values is not None and set(values) == set(EXACT[("swing", effect.name,
                                                           effect.location)]) | {"m_tot"}
    u = _torque(20000)
    x0 = {"theta_swing": 0.05, "omega_swing": -0.1}  # measured coordinates
    with_effect = simulate("swing", base.replace(effects=[effect]), tau_swing=u, dt=DT, x0=x0)
    equivalent = simulate("swing", base.replace(**values), tau_swing=u, dt=DT, x0=x0)
    for ch in ("theta_swing", "omega_swing"):
        a, b = with_effect.channel(ch), equivalent.channel(ch)
        assert np.max(np.abs(a - b)) < 1e-6 * max(1.0, np.max(np.abs(a))), ch
    # and the baseline without the absorbed values does differ (the effect is not nil)
    plain = simulate("swing", base, tau_swing=u, dt=DT, x0=x0)
    assert np.max(np.abs(plain.channel("theta_swing") - with_effect.channel("theta_swing"))) > 1e-5


def test_outside_the_bounds_or_elsewhere_nothing_is_absorbed():
    base = default_params("swing")
    # J_tot's upper bound (18 kg m^2, default 17.74) stops a gain of +5 %
    assert absorbed(base, Effect("input_gain", "tau_swing", {"g": 0.05})) is None
    # L_y's upper bound (0.36 m, default 0.359 m) alone would stop +1 %; m_tot takes it
    plus = absorbed(base, Effect("input_gain", "tau_swing", {"g": 0.01}))
    assert plus is not None and plus["m_tot"] > base["m_tot"]
    assert plus["m_tot"] * plus["L_y"] == pytest.approx(1.01 * base["m_tot"] * base["L_y"])
    # L_x's upper bound (0.1 m) stops an offset of 0.3 rad
    assert absorbed(base, Effect("angle_offset", "swing", {"theta_0": 0.3})) is None
    # in system the pendulum's gravity sees the swing angle: no exact equivalent
    assert absorbed(default_params("system"),
                    Effect("angle_offset", "swing", {"theta_0": 0.03})) is None
    assert absorbed(default_params("pendulum"),
                    Effect("input_gain", "tau_gen", {"g": 0.03})) is None


def test_cannot_exclude_needs_every_absorbing_parameter_free():
    every = ["m_tot", "J_tot", "L_y", "L_x", "b_1", "mu_1"]
    keys = {(d["effect"], d["location"]) for d in cannot_exclude("swing", every)}
    assert keys == {("angle_offset", "swing"), ("input_gain", "tau_swing")}
    keys = {(d["effect"], d["location"]) for d in cannot_exclude("swing", ["J_tot", "L_y",
                                                                          "b_1", "mu_1"])}
    assert keys == set()  # L_x held: neither is absorbed
    assert cannot_exclude("pendulum", ["J_2", "r_2", "b_rel", "mu_2", "theta_s"]) == []


@pytest.mark.parametrize("location,theta_0", [("swing", 0.02), ("swing", -0.015),
                                               ("pendulum", 0.01)])
def test_in_system_the_two_encoder_offsets_are_one(location, theta_0):
    from model.gap.pipeline.key import Key
    from model.gap.pipeline.structural import equivalent, equivalent_keys
    base = default_params("system")
    effect = Effect("angle_offset", location, {"theta_0": theta_0})
    other, values = equivalent(base, effect)
    assert other.location != location and other.params["theta_0"] == theta_0
    assert equivalent_keys("system", Key("angle_offset", location)) == {Key.of(other)}
    n = 15000
    u_sw, u_gen = _torque(n), 0.3 * _torque(n)[::-1].copy()
    x0 = {"theta_swing": 0.04, "theta_rel": 0.1, "omega_swing": 0.0, "omega_rel": -0.2}
    a = simulate("system", base.replace(effects=[effect]), tau_swing=u_sw, tau_gen=u_gen,
                 dt=DT, x0=x0)
    b = simulate("system", base.replace(effects=[other], **values), tau_swing=u_sw,
                 tau_gen=u_gen, dt=DT, x0=x0)
    plain = simulate("system", base, tau_swing=u_sw, tau_gen=u_gen, dt=DT, x0=x0)
    for ch in ("theta_swing", "theta_rel", "omega_swing", "omega_rel"):
        scale = max(1.0, np.max(np.abs(a.channel(ch))))
        assert np.max(np.abs(a.channel(ch) - b.channel(ch))) < 1e-6 * scale, ch
    assert np.max(np.abs(a.channel("theta_rel") - plain.channel("theta_rel"))) > 1e-4
    assert equivalent(default_params("swing"), Effect("angle_offset", "swing",
                                                      {"theta_0": 0.02})) is None


def test_the_report_says_what_a_verdict_cannot_tell_apart():
    from model.reports.gap import _cannot_exclude_html, _equivalent_html, _matched_html
    v = {"effect": "none", "effects": [],
         "cannot_exclude": cannot_exclude("swing", ["J_tot", "L_y", "L_x", "b_1", "mu_1"]),
         "equivalent": [{"effect": "angle_offset", "location": "pendulum",
                         "of": "angle_offset@swing", "with": ["L_y", "theta_s"]}],
         "matched_test": {"log_odds": 2.6, "short_log_odds": 1550.0, "threshold": 9.6,
                          "significant": True, "by": "short"}}
    text = _cannot_exclude_html(v)
    assert "angle_offset at swing" in text and "reproduced exactly by L_y, L_x" in text
    assert "input_gain at tau_swing" in text
    assert "angle_offset at swing cannot be told apart from angle_offset at pendulum" in (
        _equivalent_html(v))
    m = _matched_html(v)
    assert "short simulations 1550.0" in m and "threshold 9.6" in m and "significant" in m
    assert _cannot_exclude_html({"effect": "none"}) == "" and _equivalent_html({}) == ""


def test_equivalent_rows_name_both_entries_and_what_moves():
    from model.gap.pipeline.key import Key
    from model.gap.pipeline.structural import equivalent_rows
    (row,) = equivalent_rows("system", Key("angle_offset", "swing"))
    assert (row["effect"], row["location"], row["of"]) == ("angle_offset", "pendulum",
                                                           "angle_offset@swing")
    assert set(row["with"]) == {"L_y", "L_x", "r_y", "r_x", "theta_s"}
    assert equivalent_rows("swing", Key("angle_offset", "swing")) == []


def _best_fit_rms(config, with_effect, free_param, inputs, span):
    """RMS over the angles of the model without the effect, with ``free_param`` fitted
    (bounded scalar search), against the model with it; and the RMS before the fit."""
    from scipy.optimize import minimize_scalar

    from model.core.configs import MEASURED

    base = default_params(config)
    ref = simulate(config, with_effect, dt=DT, **inputs)
    chans = [c for c in MEASURED[config] if c.startswith("theta")]

    def rms(v):
        r = simulate(config, base.replace(**{free_param: v}), dt=DT, x0=ref.x0, **inputs)
        return float(np.sqrt(np.mean([(r.channel(c) - ref.channel(c)) ** 2 for c in chans])))

    v0 = base[free_param]
    best = minimize_scalar(rms, bounds=(v0 - span, v0 + span), method="bounded",
                           options={"xatol": 1e-9})
    return best.fun, rms(v0), best.x - v0


@pytest.mark.parametrize("config, role, b_0, param, span, left", [
    ("pendulum", "tau_gen", 0.05, "theta_s", 0.02, 0.2),
    ("system", "tau_gen", 0.05, "theta_s", 0.02, 0.25),
    ("swing", "tau_swing", 0.3, "L_x", 0.009, 0.05),
    ("system", "tau_swing", 0.3, "L_x", 0.02, 0.05),
])
def test_an_input_offset_is_nearly_its_confounded_parameter(config, role, b_0, param, span,
                                                            left):
    """CONFOUNDED: a torque offset is nearly a shift of the rest angle term it names, the one
    parameter alone taking up all but ``left`` of the angles' RMS difference (the rest is the
    spring curve's and gravity's nonlinearity over the motion; 1 - cos on the swing), and,
    being no exact equivalent, it is not in EXACT."""
    from model.gap.pipeline.structural import CONFOUNDED, confounded

    assert CONFOUNDED[(config, "input_offset", role)] == (param,)
    assert confounded(config, ("input_offset", role)) == (param,)
    assert (config, "input_offset", role) not in EXACT
    n = 5000
    inputs = {r: (_torque(n) if r == "tau_swing" else 0.2 * _torque(n)[::-1].copy())
              for r in ({"swing": ["tau_swing"], "pendulum": ["tau_gen"]}.get(
                  config, ["tau_swing", "tau_gen"]))}
    p = default_params(config)
    # the model driven by column - b_0 from the start the offset-free model rests in
    eff = p.replace(effects=[Effect("input_offset", role, {"b_0": b_0})])
    fitted, before, moved = _best_fit_rms(config, eff, param, inputs, span)
    assert before > 1e-3
    assert fitted < left * before, (fitted, before, moved)


def test_a_velocity_lag_is_confounded_with_nothing():
    from model.gap.pipeline.structural import CONFOUNDED, confounded

    for config, loc in (("swing", "swing"), ("pendulum", "pendulum"), ("system", "swing"),
                        ("system", "pendulum")):
        assert CONFOUNDED[(config, "velocity_lag", loc)] == ()
        assert confounded(config, ("velocity_lag", loc)) == ()
    # exact equivalents come first
    assert confounded("swing", ("input_gain", "tau_swing")) == EXACT[
        ("swing", "input_gain", "tau_swing")]
