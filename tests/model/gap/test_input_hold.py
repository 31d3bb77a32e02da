"""How a trial's torque samples stand for the torque between them (model.gap.pipeline.hold),
and a stated derivative filter's lag chosen within what its discretisation leaves open
(model.gap.pipeline.known).

Two benches, one clean pendulum rig each: the project's own emulator drives its rig with
each logged torque held over its interval (the simulation contract), the independent one
(model.foreign) with a continuous torque that the log samples at its instants.
"""

import math

import numpy as np
import pytest

import model
from model import foreign
from model.data.bench import bench_trials
from model.data.trials import read_trial, trial_from_arrays
from model.gap.pipeline.baseline import identify_baseline
from model.gap.pipeline.floor import input_noise, noise_floor
from model.gap.pipeline.hold import as_sampled, input_hold
from model.gap.pipeline.reading import as_logged, is_sampled, mean_of_pairs
from model.gap.pipeline.known import known_sensors, lag_of, lag_range
from model.gap.pipeline.rules import GapRules

DURATION = 120.0
NAMES = ("train_1", "train_2", "train_3")


def test_sampled_inputs_are_the_means_of_the_interpolated_torque():
    t = np.arange(0.0, 1.0, 0.01)
    tr = trial_from_arrays(t, {"tau_gen": 3.0 * t, "theta_rel": np.sin(t)}, config="pendulum")
    s = as_sampled(tr)
    assert np.allclose(s.get("tau_gen")[:-1], 3.0 * (t[:-1] + 0.005))
    assert s.get("tau_gen")[-1] == pytest.approx(3.0 * t[-1])
    assert np.array_equal(s.get("theta_rel"), tr.get("theta_rel"))
    assert np.array_equal(tr.get("tau_gen"), 3.0 * t)  # the original is not touched


def _ar_torque_trial(n=60_000, dt=0.0025, seed=3):
    """A pendulum trial whose torque column is a slow excitation plus AR(1) noise with its
    knee at 0.6 Hz and white noise (a bench's transducer), the rig at rest."""
    rng = np.random.default_rng(seed)
    c = math.exp(-2 * math.pi * 0.6 * dt)
    e = rng.normal(0.0, 0.01 * math.sqrt(1 - c * c), n)
    ar = np.zeros(n)
    for k in range(1, n):
        ar[k] = c * ar[k - 1] + e[k]
    t = np.arange(n) * dt
    tau = 0.5 * np.sin(2 * np.pi * 0.2 * t) + ar + rng.normal(0.0, 0.008, n)
    return trial_from_arrays(t, {"tau_gen": tau, "theta_rel": np.zeros(n),
                                 "omega_rel": np.zeros(n)}, config="pendulum")


def test_a_column_read_as_samples_has_its_noise_estimated_as_logged():
    """The two-tap mean is a filter (cos^2 at Nyquist) no fitted shape has: the estimate is
    made on the column as logged, recovered exactly, and the floor's draws pass the mean."""
    tr = _ar_torque_trial()
    s = as_sampled(tr)
    assert is_sampled(s) and not is_sampled(tr) and as_sampled(s) is s
    assert np.allclose(as_logged(s, "tau_gen"), tr.get("tau_gen"), rtol=0, atol=1e-12)
    held, sampled = input_noise(tr, "pendulum")["tau_gen"], input_noise(s, "pendulum")["tau_gen"]
    f = np.array([0.1, 0.5, 2.0, 10.0, 100.0])
    assert np.allclose(sampled.broadband(f), held.broadband(f), rtol=1e-6)
    # the means' own spectrum fitted as if logged is another (the fault this guards)
    from model.gap.pipeline.noise import INPUT_SEG_S, estimate, input_band
    m = mean_of_pairs(tr.get("tau_gen"))
    wrong = estimate(m, tr.dt, column="tau_gen", band=input_band(m, tr.dt), seg_s=INPUT_SEG_S)
    assert not np.allclose(wrong.broadband(f), held.broadband(f), rtol=0.1)


def test_the_floor_of_a_trial_read_as_samples_draws_the_means_of_its_noise():
    tr = _ar_torque_trial(n=20_000)
    s = as_sampled(tr)
    params = model.default_params("pendulum")
    floors = {}
    for tag, trial in (("held", tr), ("sampled", s)):
        sim = model.simulate("pendulum", params, tau_gen=trial.get("tau_gen"), dt=trial.dt,
                             x0=np.zeros(2))
        floors[tag] = noise_floor(trial, sim, "pendulum", params, seed=4)["theta_rel"]
    f = np.asarray(floors["held"]["psd_f"])
    low = (f > 0.05) & (f < 5.0)  # the response to the noise, below the pendulum's modes
    ratio = (np.asarray(floors["sampled"]["psd"])[low].sum()
             / np.asarray(floors["held"]["psd"])[low].sum())
    assert 0.8 < ratio < 1.25, ratio


def _decide(trials):
    train = [trials[k] for k in NAMES]
    rules = GapRules()
    base = identify_baseline("pendulum", train, None, rules, lambda f, m: None, None)
    return input_hold("pendulum", train, base, rules)


@pytest.fixture(scope="module")
def foreign_trials(tmp_path_factory):
    folder = tmp_path_factory.mktemp("foreign")
    rig = foreign.default_rig("pendulum")
    sensors = foreign.draw_sensors("spec", np.random.default_rng(5))
    recs = foreign.trial_set("pendulum", rig, [], sensors, 77, duration=DURATION)
    return {k: read_trial(r.to_csv(folder / f"{k}.csv"), config="pendulum")
            for k, r in recs.items()}


def test_a_bench_that_holds_its_torques_is_read_as_held():
    trials = bench_trials("pendulum", model.default_params("pendulum"), seed=61,
                          duration=DURATION, names=NAMES)
    hold = _decide(trials)
    assert hold.row["reading"] == "held", hold.row
    assert hold.row["cost_held"] < hold.row["cost_sampled"]


def test_a_continuous_torque_logged_at_instants_is_read_as_sampled(foreign_trials):
    hold = _decide(foreign_trials)
    assert hold.row["reading"] == "sampled", hold.row
    assert hold.sampled and hold.base.info["source"].startswith("identified")
    moved = hold.trials([foreign_trials["validation"]])[0]
    assert not np.array_equal(moved.get("tau_gen"), foreign_trials["validation"].get("tau_gen"))


def test_a_given_baseline_keeps_the_held_reading_untested(foreign_trials):
    train = [foreign_trials[k] for k in NAMES]
    base = identify_baseline("pendulum", train, model.default_params("pendulum"), GapRules(),
                             lambda f, m: None, None)
    hold = input_hold("pendulum", train, base, GapRules())
    assert hold.row == {"reading": "held", "decided": "not tested"} and not hold.sampled


def test_the_lag_range_spans_the_discretisations_of_a_first_order_filter():
    dt, fc = 1e-3, 100.0
    lo, hi = lag_range(fc, dt)
    a = math.exp(-2 * math.pi * fc * dt)  # pole-matched: delay a / (1 - a) samples
    assert lo == pytest.approx(a / (1 - a) * dt + dt / 2, rel=1e-12)
    assert hi == lag_of(fc, dt) == pytest.approx(1 / (2 * math.pi * fc) + dt / 2)
    x = 2 * math.pi * fc * dt  # about half a sample apart: dt (1/2 - x/12 + ...)
    assert hi - lo == pytest.approx(dt * (0.5 - x / 12), rel=0.01)


@pytest.mark.parametrize("effects", [[], [{"effect": "input_delay", "location": "tau_gen",
                                             "params": {"d": 0.02}}]])
def test_a_pole_matched_drive_filter_gets_the_lag_it_has(effects, tmp_path):
    """A drive's pole-matched filter at 60 Hz on a 500 Hz log: its lag is the range's lower
    end (the stated cutoff alone would have put it at the upper end, 1 ms later), from the
    columns alone, so a 20 ms input delay the model lacks does not lean on it."""
    rig = foreign.default_rig("pendulum")
    spec = foreign.draw_sensors("spec", np.random.default_rng(3))
    joint = foreign.JointSensor(24, "derivative", cutoff_hz=60.0)
    sensors = foreign.SensorChain(500.0, spec.swing, joint, spec.tau_swing, spec.tau_gen)
    recs = foreign.trial_set("pendulum", rig, effects, sensors, 91, duration=60.0)
    trials = [read_trial(recs[k].to_csv(tmp_path / f"{k}.csv"), config="pendulum")
              for k in NAMES]
    known = known_sensors("pendulum", trials)
    assert known.rows and known.rows[0]["cutoff_hz"] == pytest.approx(60.0)
    lo, hi = known.rows[0]["tau_v_range"]
    params, refined = known.refined(trials, known.applied(model.default_params("pendulum")))
    tau = refined.rows[0]["tau_v"]
    assert lo <= tau <= hi
    assert tau - lo < 0.1 * (hi - lo), (lo, tau, hi)
    assert refined.rows[0]["tau_v_chosen"].startswith("by the training")
    assert [e.params["tau_v"] for e in params.effects if e.name == "velocity_lag"] == [tau]


class _Gap:
    """The parts of a Residuals within_upper_floor reads."""

    def __init__(self, significant, upper):
        noise = {"inputs": {"tau_gen": {"method": "white + power law",
                                        **({"upper": {"sd": 1.0}} if upper else {})}}}
        self.significant = significant
        self.floors = {"train_1": {"theta_rel": {"noise": noise}}}
        self.where = {}


@pytest.mark.parametrize("significant_upper", [False, True])
def test_an_unexplained_gap_is_judged_against_the_torques_upper_noise(monkeypatch,
                                                                      significant_upper):
    from model.gap.pipeline import baseline as bl

    seen = []

    def upper_residuals(run, params, upper=False):
        seen.append(upper)
        return _Gap(significant_upper, upper=False)

    monkeypatch.setattr(bl, "residuals_of", upper_residuals)
    gap = _Gap(True, upper=True)
    out = bl.within_upper_floor(None, type("B", (), {"params": None})(), gap, chosen=False)
    assert seen == [True]
    assert (out is gap) == significant_upper
    assert out.where["inputs_noise"]["end"] == ("fitted" if significant_upper else "upper")
    # an effect chosen, no gap, or no torque with an open upper end: not consulted
    for g, chosen in ((_Gap(True, True), True), (_Gap(False, True), False),
                      (_Gap(True, False), False)):
        assert bl.within_upper_floor(None, None, g, chosen=chosen) is g
    assert seen == [True]


def test_a_baseline_is_converged_only_when_every_stage_met_its_tolerances():
    from model.gap.pipeline.baseline import converged
    ok = {"status": "`ftol` termination condition is satisfied."}
    capped = {"status": "The maximum number of function evaluations is exceeded."}
    assert converged([ok, ok])
    assert not converged([ok, capped])
    assert not converged([{**ok, "rejected": True}])
    assert not converged([])
