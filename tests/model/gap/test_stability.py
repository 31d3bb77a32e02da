"""Stability test of the dissipative parameters (model.gap.pipeline.stability, SPEC section 11).

A pendulum trial is simulated in four pieces with b_rel stepping up linearly from 0.7x to
1.3x its default (each piece started from the last state of the one before); the test must
call b_rel drifting, with a positive slope. On emulated bench trials with constant
parameters (seed 20240611, chosen once) no parameter may be called drifting.
"""

import json

import numpy as np
import pytest

from model.core.errors import ConfigError, IdentificationCancelled
from model.core.params import default_params
from model.data.bench import protocol_inputs
from model.data.trials import trial_from_arrays
from model.gap.pipeline.stability import stability_test
from model.sim.simulate import simulate

NULL_SEED = 20240611
DT = 1e-3


def _drifting_trial(pieces=4, lo=0.7, hi=1.3):
    """A 600 s pendulum trial whose b_rel rises piecewise from lo to hi x its default."""
    p0 = default_params("pendulum")
    u = protocol_inputs("pendulum", seed=5)[0][1]["tau_gen"]
    n = u.size
    edges = np.linspace(0, n, pieces + 1).astype(int)
    theta, omega, x0 = [], [], None
    for k, factor in enumerate(np.linspace(lo, hi, pieces)):
        s, e = edges[k], edges[k + 1]
        # one input sample more than kept: its last state is the next piece's first
        res = simulate("pendulum", p0.replace(b_rel=p0["b_rel"] * factor),
                       tau_gen=u[s:min(e + 1, n)], dt=DT, x0=x0)
        theta.append(res.theta_rel[:e - s])
        omega.append(res.omega_rel[:e - s])
        x0 = [0.0, res.theta_rel[-1], 0.0, res.omega_rel[-1]]
    rng = np.random.default_rng(0)
    cols = {"tau_gen": u,
            "theta_rel": np.concatenate(theta) + rng.normal(0.0, 1e-5, n),
            "omega_rel": np.concatenate(omega) + rng.normal(0.0, 1e-3, n)}
    return trial_from_arrays(np.arange(n) * DT, cols, config="pendulum")


@pytest.fixture(scope="module")
def drift_result():
    return stability_test("pendulum", {"drifting": _drifting_trial()},
                          default_params("pendulum"), role_of={"drifting": "validation"})


@pytest.fixture(scope="module")
def null_result(bench):
    trials = bench("pendulum", seed=NULL_SEED)
    roles = {k: "validation" if k == "validation" else "train" for k in trials}
    return stability_test("pendulum", trials, default_params("pendulum"), role_of=roles)


def _row(result, param, trial):
    return next(r for r in result["rows"] if r["param"] == param and r["trial"] == trial)


def test_drifting_damping_is_found(drift_result):
    row = _row(drift_result, "b_rel", "drifting")
    assert row["drifts"] and row["slope_per_trial"] > 0
    assert row["role"] == "validation" and row["joint"] == "pendulum"
    # the window estimates rise with the truth (0.7x .. 1.3x of 0.207)
    assert np.all(np.diff(row["estimate"]) > 0)
    assert 30 < row["change_pct"] < 120
    assert drift_result["drifting"] == ["b_rel on drifting"]
    assert not _row(drift_result, "mu_2", "drifting")["drifts"]


def test_constant_parameters_do_not_drift(null_result):
    assert len(null_result["rows"]) == 8  # 4 trials x (b_rel, mu_2)
    assert not any(r["drifts"] for r in null_result["rows"])
    assert null_result["drifting"] == [] and null_result["skipped"] == []
    assert null_result["level"] == pytest.approx(0.01 / 8)


def test_output_is_json_ready(drift_result, null_result):
    for result in (drift_result, null_result):
        json.dumps(result, allow_nan=False)
        assert result["windows"] == 4 and isinstance(result["method"], str)
        assert isinstance(result["summary"], str) and result["summary"]
        for r in result["rows"]:
            assert 0.0 <= r["p_value"] <= 1.0
            assert len(r["t_frac"]) == len(r["estimate"]) == len(r["stderr"]) == 4
            assert all(0.0 <= t <= 1.0 for t in r["t_frac"])
            assert r["unit"] and isinstance(r["drifts"], bool)


def test_system_rows_for_both_joints(bench):
    trials = bench("system", seed=1, duration=200)  # 20 segments: 3 windows of 6 (4 params)
    out = stability_test("system", {"train_1": trials["train_1"]}, default_params("system"))
    assert {r["joint"] for r in out["rows"]} == {"swing", "pendulum"}
    assert {r["param"] for r in out["rows"]} == {"b_1", "mu_1", "b_rel", "mu_2"}
    json.dumps(out, allow_nan=False)


def test_short_trials_use_fewer_windows_or_are_skipped(bench):
    p = default_params("pendulum")
    # a window needs more segments than parameters (2): 12 segments give 3 windows of 4
    twelve = bench("pendulum", seed=1, duration=120)["train_1"]
    out = stability_test("pendulum", {"twelve": twelve}, p)
    assert [len(r["t_frac"]) for r in out["rows"]] == [3, 3]
    three = bench("pendulum", seed=1, duration=60)["train_1"]  # 6 segments: none
    out = stability_test("pendulum", {"three": three}, p)
    assert out["rows"] == [] and out["drifting"] == []
    assert {s["param"] for s in out["skipped"]} == {"b_rel", "mu_2"}
    assert all("too short" in s["reason"] for s in out["skipped"])
    json.dumps(out, allow_nan=False)


def test_bad_requests_fail(bench):
    p = default_params("pendulum")
    trial = bench("pendulum", seed=1, duration=60)["train_1"]
    with pytest.raises(IdentificationCancelled):
        stability_test("pendulum", {"t": trial}, p, cancel=lambda: True)
    with pytest.raises(ConfigError, match="windows"):
        stability_test("pendulum", {}, p, windows=2)
    with pytest.raises(ConfigError, match="parameters are for"):
        stability_test("swing", {}, p)
