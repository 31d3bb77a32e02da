"""The residual force from measured states (model.gap.discovery.force_check): the torque a model
misses, recovered by inverse dynamics, lies on the diagonal against the true missing term."""

import json

import numpy as np
import pytest

import model
from model.core.terms import Term
from model.data.trials import trial_from_arrays
from model.gap.discovery.force_check import OMEGA_MIN, force_check, residual_torques
from model.sim.simulate import simulate


def _trial(config, truth, seconds=60.0, dt=0.005):
    t = np.arange(int(seconds / dt)) * dt
    kw = {}
    if config != "swing":
        kw["tau_gen"] = 3.0 * np.sin(2 * np.pi * 0.4 * t) + np.sin(2 * np.pi * 1.1 * t)
    if config != "pendulum":
        kw["tau_swing"] = 40.0 * np.sin(2 * np.pi * 0.3 * t)
    res = simulate(config, truth, dt=dt, **kw)
    cols = {c: getattr(res, c) for c in model.MEASURED[config]}
    return trial_from_arrays(t, {**cols, **kw}, config=config)


@pytest.mark.parametrize("config,joint,kind,coef", [
    ("pendulum", "pendulum", "abs_tau_s_coulomb", -0.02),
    ("system", "pendulum", "theta2_omega", -2.0),
    ("system", "swing", "theta2_omega", -200.0),  # well above the floor the pendulum leaves
    ("swing", "swing", "omega_abs_omega", -0.5),
])
def test_the_missing_torque_is_recovered_on_its_joint(config, joint, kind, coef):
    base = model.default_params(config)
    truth = base.replace(terms=[Term(joint, kind, coef)])
    tr = _trial(config, truth)
    check = force_check(config, truth, tr, joint, "t")
    assert check["correlation"] > 0.9
    assert check["slope"] == pytest.approx(1.0, abs=0.1)
    # the model that has the force misses (almost) nothing there, where the joints move
    rest = residual_torques(config, truth, tr)[joint]
    moving = np.ones(tr.n, dtype=bool)
    for ch in ("omega_swing", "omega_rel"):
        if tr.has(ch):
            moving &= np.abs(tr.get(ch)) > OMEGA_MIN
    moving[:100] = moving[-100:] = False
    missing = np.asarray(check["residual"])
    assert np.median(np.abs(rest[moving])) < 0.15 * np.median(np.abs(missing))


def test_an_angle_only_trial_and_a_constant_force_give_no_nan():
    """A trial without velocity columns (the velocity from the angle) and a found force
    without spread: the check is still finite JSON (None where a number cannot be had),
    which the server's store writes with allow_nan=False."""
    truth = model.default_params("pendulum").replace(
        terms=[Term("pendulum", "abs_tau_s_coulomb", -0.02)])
    full = _trial("pendulum", truth)
    bare = trial_from_arrays(full.t, {"theta_rel": full.get("theta_rel"),
                                      "tau_gen": full.get("tau_gen")}, config="pendulum")
    check = force_check("pendulum", truth, bare, "pendulum", "t")
    assert check["correlation"] > 0.8  # the velocity came from the angle
    const = truth.replace(terms=[Term("pendulum", "constant", 0.01)])
    flat = force_check("pendulum", const, full, "pendulum", "t")
    assert flat["correlation"] is None
    json.dumps(check, allow_nan=False)
    json.dumps(flat, allow_nan=False)
