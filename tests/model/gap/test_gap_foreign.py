"""The four ways the gap diagnosis failed on data it was not made with (issue 19).

Each case is emulated with a sensor unlike the default bench's (its own noise levels per
channel), 300 s trials and the paper's excitations, and diagnosed from scratch (baseline
identified on the training trials). The seeds (9190001...) were fixed before the diagnosis
was ever run on them and were not changed after.
"""

import pytest

import model
from model.core.effects import Effect
from model.data.bench import SensorModel, bench_trials
from model.gap.pipeline.diagnosis import diagnose

pytestmark = pytest.mark.slow

DURATION = 300.0


def _diagnose(config, effects, seed, sensor):
    truth = model.default_params(config).replace(effects=effects)
    trials = bench_trials(config, truth, seed=seed, duration=DURATION, sensor=sensor)
    train = [trials[k] for k in ("train_1", "train_2", "train_3")]
    return diagnose(config, train, [trials["validation"]], seed=seed).document


def _found(doc):
    return [(e["effect"], e["location"]) for e in doc["verdict"]["effects"]]


def test_drag_in_the_angles_is_not_hidden_by_noisy_velocities():
    """System, quadratic drag on the pendulum joint, velocity channels four times noisier
    than the bench's: the angle channels carry the evidence and the verdict names it."""
    sensor = SensorModel().scaled(omega_swing=4.0, omega_rel=4.0)
    doc = _diagnose("system", [Effect("quadratic_drag", "pendulum", {"c_q": 0.12})],
                    9190001, sensor)
    assert _found(doc)[:1] == [("quadratic_drag", "pendulum")], doc["verdict"]
    assert doc["shrink"]["evidence_channel"] in ("theta_swing", "theta_rel")
    assert doc["shrink"]["closure_pct"] > 80


def test_a_wide_backlash_is_found_and_sized():
    """A backlash at the top of the realistic range, the pendulum resting on either side of
    the dead zone: found, and its width re-identified near the truth."""
    doc = _diagnose("pendulum", [Effect("backlash", "pendulum", {"delta": 0.03})], 9190002,
                    SensorModel().scaled(omega_rel=2.0, tau_gen=0.5))
    assert _found(doc)[:1] == [("backlash", "pendulum")], doc["verdict"]
    delta = doc["verdict"]["effects"][0]["params"]["delta"]
    assert delta == pytest.approx(0.03, rel=0.25)


def test_a_backlash_beyond_the_range_is_found_by_the_profile():
    """A dead zone of 0.05 rad (beyond the realistic range; the baseline's own joint
    parameters, fitted without it, are far from the truth): only a profile that re-fits
    the joint at each width finds the narrow valley of the cost (matrix seed 23, case 147,
    was unexplained with a first-order profile)."""
    doc = _diagnose("pendulum", [Effect("backlash", "pendulum", {"delta": 0.05})], 7730041,
                    SensorModel().scaled(theta_rel=0.5, tau_gen=2.0))
    assert _found(doc)[:1] == [("backlash", "pendulum")], doc["verdict"]
    assert doc["verdict"]["effects"][0]["params"]["delta"] == pytest.approx(0.05, rel=0.15)
    # a dead zone this wide makes the free run hang on which side the pendulum rests: the
    # found width closes most of the short simulations' gap (the held-out test's basis on
    # the selection part is no longer always the short one since the choose/report split)
    leader = doc["candidates"][0]
    assert (leader["effect"], leader["location"]) == ("backlash", "pendulum")
    assert leader["short_score"] > 0.5, leader


def test_stribeck_on_the_swing_closes_most_of_the_gap():
    """Stribeck friction on the swing: named, and most of the gap closed on the score that
    decided (the report says which)."""
    mu = model.default_params("swing")["mu_1"]
    doc = _diagnose("swing", [Effect("stribeck_friction", "swing",
                                     {"d_mu": 1.2 * mu, "v_s": 0.05})], 9190003,
                    SensorModel().scaled(omega_swing=0.5, tau_swing=2.0))
    assert _found(doc)[:1] == [("stribeck_friction", "swing")], doc["verdict"]
    lead = doc["candidates"][0]
    decided = doc["verdict"]["decided_by"]
    score = lead["score"] if decided.startswith("free-run") else lead["short_score"]
    assert score > 0.8, (decided, lead["score"], lead["short_score"])


def test_a_torque_calibration_error_is_a_sensor_effect_not_a_spring():
    """A 6 % calibration error of the generator-torque transducer: named input_gain at
    tau_gen with about the right gain, not a stiffer spring."""
    doc = _diagnose("pendulum", [Effect("input_gain", "tau_gen", {"g": 0.06})], 9190004,
                    SensorModel().scaled(theta_rel=2.0, omega_rel=0.5))
    assert _found(doc)[:1] == [("input_gain", "tau_gen")], doc["verdict"]
    assert doc["verdict"]["effects"][0]["params"]["g"] == pytest.approx(0.06, abs=0.02)


def test_a_swing_drag_refit_undoes_a_baseline_rest_angle_the_offset_would_mimic():
    """A swing quadratic drag diagnosed from a baseline whose rest-angle term m_tot L_x is
    1 % off and whose damping absorbed the drag (an identified one's was 2.7 % off on matrix
    seed 41, case 56): every refit of a swing effect frees L_x, so the drag's refit undoes
    the error and is named, not the encoder offset (which in swing is exactly that rest
    angle; with L_x held its refit won, confidence 0.99)."""
    truth = model.default_params("swing").replace(
        effects=[Effect("quadratic_drag", "swing", {"c_q": 0.3})])
    trials = bench_trials("swing", truth, seed=9190011, duration=DURATION,
                          sensor=SensorModel().scaled(theta_swing=2.0, tau_swing=0.5))
    start = truth.replace(effects=[], L_x=1.01 * truth["L_x"], b_1=2.0 * truth["b_1"])
    doc = diagnose("swing", [trials[k] for k in ("train_1", "train_2", "train_3")],
                   [trials["validation"]], seed=9190011, baseline=start).document
    assert _found(doc) == [("quadratic_drag", "swing")], doc["verdict"]
    assert doc["verdict"]["effects"][0]["params"]["c_q"] == pytest.approx(0.3, rel=0.15)
    assert doc["augmented"]["values"]["L_x"] == pytest.approx(truth["L_x"], rel=0.003)
    assert doc["shrink"]["closure_pct"] > 90
