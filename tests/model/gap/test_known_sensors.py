"""Known sensor dynamics (model.gap.pipeline.known): a velocity filter the trial files state
is carried by every model of the diagnosis, held fixed, and never a candidate.

The rig is a pendulum with no unmodelled effect whose velocity column comes from a drive's
filtered derivative at 100 Hz: emulated with the catalogue's velocity_lag of the drive's
lag, 1/(2 pi 100) + dt/2, in the truth (the emulator applies it to the column only), then
judged against a model without it.
"""

import dataclasses
import math

import pytest

import model
from model.core.effects import Effect, qualified
from model.data.bench import bench_trials
from model.gap.pipeline.diagnosis import diagnose
from model.gap.pipeline.known import known_sensors, lag_of

DT = 1e-3
TAU = 1.0 / (2.0 * math.pi * 100.0) + DT / 2.0
DURATION = 120.0
LAG = qualified("velocity_lag", "pendulum", "tau_v")


def _stated(trial, value="derivative 100"):
    return dataclasses.replace(trial, metadata={**trial.metadata, "velocity_rel": value})


def _split(trials):
    return [trials[k] for k in ("train_1", "train_2", "train_3")], [trials["validation"]]


@pytest.fixture(scope="module")
def lagged():
    """The bench's trials of a rig without effects, velocity through the drive's filter."""
    truth = model.default_params("pendulum").replace(
        effects=[Effect("velocity_lag", "pendulum", {"tau_v": TAU})])
    return bench_trials("pendulum", truth, seed=43, duration=DURATION)


def _lags(params_dict):
    return [e for e in params_dict["effects"] if e["effect"] == "velocity_lag"]


def test_the_lag_of_a_filtered_derivative_and_which_statements_count(lagged):
    assert lag_of(100.0, DT) == pytest.approx(TAU)
    trials = list(lagged.values())
    # every trial states one filter (within 1 %): known, at the mean cutoff
    k = known_sensors("pendulum", [_stated(t, f"derivative {fc}")
                                   for t, fc in zip(trials, (100, 100.5, 100, 100))])
    assert [(e.name, e.location) for e in k.effects] == [("velocity_lag", "pendulum")]
    assert k.effects[0].params["tau_v"] == pytest.approx(lag_of(100.125, DT))
    assert k.rows[0]["joint"] == "pendulum" and k.rows[0]["cutoff_hz"] == pytest.approx(100.125)
    assert not k.warnings
    # nothing stated, or a tachometer: nothing known, nothing to warn about
    for ts in (trials, [_stated(t, "tachometer") for t in trials]):
        k = known_sensors("pendulum", ts)
        assert not k.effects and not k.rows and not k.warnings
    # different filters, or some trials silent: nothing applied, a warning
    for ts in ([_stated(t, f"derivative {fc}") for t, fc in zip(trials, (100, 100, 100, 200))],
               [_stated(t) for t in trials[:3]] + trials[3:]):
        k = known_sensors("pendulum", ts)
        assert not k.effects and not k.rows and len(k.warnings) == 1
        entry = {"warnings": ["w"]}
        k.report(entry)
        assert "known_sensors" not in entry and entry["warnings"] == ["w", *k.warnings]


def test_a_stated_filter_is_known_sensor_dynamics_not_an_effect(lagged):
    """The identified baseline carries the stated lag (chosen from the columns within what
    the cutoff leaves open, then fixed: here the truth is the range's upper end), the screen
    does not offer it, and the verdict is none."""
    train, val = _split({k: _stated(t) for k, t in lagged.items()})
    doc = diagnose("pendulum", train, val).document
    assert doc["verdict"]["effect"] == "none", doc["verdict"]
    assert not doc["shrink"]["gap_significant"]
    [row] = doc["baseline"]["known_sensors"]
    assert row["joint"] == "pendulum" and row["cutoff_hz"] == 100.0
    assert row["tau_v"] == pytest.approx(TAU, rel=1e-3)
    assert row["tau_v_range"][0] < row["tau_v"] <= row["tau_v_range"][1] == pytest.approx(TAU)
    [lag] = _lags(doc["baseline"]["params"])
    assert lag["location"] == "pendulum" and lag["params"]["tau_v"] == row["tau_v"]
    assert ("velocity_lag", "pendulum") not in {(c["effect"], c["location"])
                                                for c in doc["candidates"]}
    for c in doc["candidates"]:
        assert LAG not in ((c.get("refit") or {}).get("free") or [])


@pytest.mark.slow
def test_the_same_trials_without_the_statement_have_no_known_sensors(lagged):
    """Unstated, the lag is the data's to name (a gap here, whatever the verdict says of it):
    no known sensor dynamics in the report or on the baseline."""
    train, val = _split(lagged)
    base = model.default_params("pendulum")
    doc = diagnose("pendulum", train, val, baseline=base).document
    assert "known_sensors" not in doc["baseline"]
    assert not _lags(doc["baseline"]["params"])


@pytest.mark.slow
def test_a_known_lag_stays_fixed_on_the_candidates_of_a_real_effect():
    """With a real effect besides the stated filter: the effect is named, every refit
    starts from the given baseline with the known lag and never frees it."""
    base = model.default_params("pendulum")
    truth = base.replace(effects=[Effect("velocity_lag", "pendulum", {"tau_v": TAU}),
                                  Effect("quadratic_drag", "pendulum", {"c_q": 0.12})])
    trials = {k: _stated(t) for k, t in
              bench_trials("pendulum", truth, seed=41, duration=DURATION).items()}
    train, val = _split(trials)
    doc = diagnose("pendulum", train, val, baseline=base).document
    assert doc["verdict"]["effect"] == "quadratic_drag", doc["verdict"]
    tau = doc["baseline"]["known_sensors"][0]["tau_v"]
    assert tau == pytest.approx(TAU, rel=1e-3)
    assert _lags(doc["baseline"]["params"])[0]["params"]["tau_v"] == tau
    assert _lags(doc["augmented"])[0]["params"]["tau_v"] == tau
    refits = [c["refit"] for c in doc["candidates"] if c.get("refit")]
    assert refits and all(LAG not in r["free"] for r in refits)
