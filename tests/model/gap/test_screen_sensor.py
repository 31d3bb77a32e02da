"""The screen's identifiability numbers (aliased_share, aliased_with) and the sensor-side
candidates, on a pendulum trial set whose generator torque column reads 6 % high."""

import json
import math

import numpy as np
import pytest

from model.core.configs import MEASURED
from model.core.effects import CATALOGUE, Effect, is_sensor
from model.core.params import default_params
from model.data.bench import bench_trials
from model.gap.pipeline.candidates import refit_options
from model.gap.pipeline.rules import GapRules
from model.gap.pipeline.screen import ALIAS_NOTES, JOINT_PARAMS, SCREEN, candidate_list, screen
from model.identification.residuals import ResidualProblem, default_weights, filtered_inputs

DURATION = 60.0


@pytest.fixture(scope="module")
def gain_screen():
    """The screen of the given (effect-free) baseline against trials with a 6 % input gain
    on tau_gen, with the residual problem the diagnosis screens with
    (model.gap.pipeline.candidates.screen_problem)."""
    base = default_params("pendulum")
    truth = base.replace(effects=[Effect("input_gain", "tau_gen", {"g": 0.06})])
    trials = bench_trials("pendulum", truth, seed=4242, duration=DURATION)
    options = refit_options(GapRules())
    train = [filtered_inputs(trials[k], options.input_filter_hz)
             for k in ("train_1", "train_2", "train_3")]
    w = default_weights(train, list(MEASURED["pendulum"]))
    free = list(dict.fromkeys(n for loc in JOINT_PARAMS.values() for n in loc
                              if n in base.names))
    prob = ResidualProblem.from_options("pendulum", base, free, train, w, options,
                                        regularised=False, label="screen")
    return prob, screen(prob, base, candidate_list("pendulum"))


def test_every_candidate_reports_its_aliasing(gain_screen):
    prob, ranked = gain_screen
    assert {c.key for c in ranked} >= {("input_gain", "tau_gen"), ("angle_offset", "pendulum")}
    for c in ranked:
        assert math.isfinite(c.aliased_share) and 0.0 <= c.aliased_share <= 1.0, c.key
        assert c.aliased_with in prob.free, c.key
        d = c.to_dict()
        assert d["aliased_share"] == c.aliased_share and d["aliased_with"] == c.aliased_with
        json.dumps(d)
    # the gain is mostly a common scale of the joint's own parameters (ALIAS_NOTES)
    gain = next(c for c in ranked if c.key == ("input_gain", "tau_gen"))
    assert gain.aliased_share > 0.5
    # the data point to it, with about the true size
    assert ranked[0].key == ("input_gain", "tau_gen")
    assert gain.sign_ok and 0.03 < gain.params["g"] < 0.1
    # an encoder offset on the pendulum angle is nearly theta_s (ALIAS_NOTES)
    offset = next(c for c in ranked if c.key == ("angle_offset", "pendulum"))
    assert offset.aliased_with == "theta_s" and offset.aliased_share > 0.9


def test_sensor_entries_are_screened_with_notes():
    assert SCREEN["input_gain"] == ("g", 0.02, {})
    assert SCREEN["angle_offset"] == ("theta_0", 0.002, {})
    sensor_pairs = {(n, loc) for n, spec in CATALOGUE.items() if is_sensor(n)
                    for loc in spec.locations}
    assert set(ALIAS_NOTES) == sensor_pairs
    assert all(isinstance(s, str) and s.endswith(".") for s in ALIAS_NOTES.values())
    assert "theta_s" in ALIAS_NOTES[("angle_offset", "pendulum")]
    assert "L_x" in ALIAS_NOTES[("angle_offset", "swing")]


def _screen_of(config, effect, seed, duration):
    """The screen of the given (effect-free) baseline of ``config`` against trials with
    ``effect`` (the fixture's problem, for any configuration)."""
    base = default_params(config)
    trials = bench_trials(config, base.replace(effects=[effect]), seed=seed,
                          duration=duration)
    options = refit_options(GapRules())
    train = [filtered_inputs(trials[k], options.input_filter_hz)
             for k in ("train_1", "train_2", "train_3")]
    w = default_weights(train, list(MEASURED[config]))
    free = list(dict.fromkeys(n for loc in JOINT_PARAMS.values() for n in loc
                              if n in base.names))
    prob = ResidualProblem.from_options(config, base, free, train, w, options,
                                        regularised=False, label="screen")
    return screen(prob, base, candidate_list(config))


def test_the_screen_names_a_generator_torque_offset():
    """A 0.05 N m zero offset of the generator-torque transducer (the middle of its range):
    among the leaders, signed as it is, nearly theta_s (ALIAS_NOTES)."""
    ranked = _screen_of("pendulum", Effect("input_offset", "tau_gen", {"b_0": 0.05}), 4243,
                        DURATION)
    keys = [c.key for c in ranked]
    assert ("input_offset", "tau_gen") in keys[:3], [(c.key.label, c.dbic) for c in ranked[:5]]
    off = ranked[keys.index(("input_offset", "tau_gen"))]
    assert off.sign_ok and off.coef > 0 and off.dbic > 0
    assert off.aliased_with == "theta_s"


def test_the_screen_names_a_pendulum_velocity_lag_in_system():
    """A 2 ms lag of the pendulum's velocity column, on short system trials: among the
    leaders, and not aliased with the baseline (the angles are measured)."""
    ranked = _screen_of("system", Effect("velocity_lag", "pendulum", {"tau_v": 0.002}), 4244,
                        30.0)
    keys = [c.key for c in ranked]
    assert ("velocity_lag", "pendulum") in keys[:3], [(c.key.label, c.dbic) for c in ranked[:5]]
    lag = ranked[keys.index(("velocity_lag", "pendulum"))]
    assert lag.sign_ok and lag.dbic > 0 and 0.001 < lag.params["tau_v"] < 0.004
    assert lag.aliased_share < 0.5


def test_new_sensor_entries_have_screen_steps_and_notes():
    assert SCREEN["input_offset"] == ("b_0", 0.01, {})
    assert SCREEN["velocity_lag"] == ("tau_v", 0.001, {})
    assert "theta_s" in ALIAS_NOTES[("input_offset", "tau_gen")]
    assert "L_x" in ALIAS_NOTES[("input_offset", "tau_swing")]
    assert "separable" in ALIAS_NOTES[("velocity_lag", "pendulum")]
