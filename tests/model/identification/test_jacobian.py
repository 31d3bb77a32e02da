"""The residual problem's Jacobian from forward sensitivities against finite differences:
every kind of column (rig parameters, catalogue and sensor-side effects, extra-torque terms,
a parameter left to differences), segmented and full length, with the regularisation rows;
and an identification that ends where the finite-difference one does."""

from __future__ import annotations

import numpy as np
import pytest

import model
from model.core.effects import Effect
from model.core.terms import Term
from model.data.bench import bench_trials
from model.identification.fit import identify
from model.identification.options import IdentifyOptions
from model.identification.residuals import ResidualProblem, default_weights


def _problem(config, ps, free, trials, jac, segment_s):
    w = default_weights(trials, model.MEASURED[config])
    return ResidualProblem(config, ps, free, trials, w, segment_s=segment_s, decimate=20,
                           regularisation=1e-6, jacobian=jac)


@pytest.mark.parametrize("segment_s", [5.0, None])
def test_sensitivity_jacobian_matches_finite_differences_column_by_column(segment_s):
    truth = model.default_params("system").replace(effects=[
        Effect("quadratic_drag", "pendulum", {"c_q": 0.3})])
    tr = bench_trials("system", truth, seed=3, duration=20.0)
    trials = [tr["train_1"], tr["train_2"]]
    ps = model.default_params("system").replace(
        effects=[Effect("quadratic_drag", "pendulum", {"c_q": 0.1}),
                 Effect("input_delay", "tau_gen", {"d": 0.011}),
                 Effect("input_gain", "tau_swing", {"g": 0.02}),
                 Effect("angle_offset", "swing", {"theta_0": 0.002}),
                 Effect("input_offset", "tau_gen", {"b_0": 0.03}),
                 Effect("velocity_lag", "pendulum", {"tau_v": 0.0015})],
        terms=[Term("pendulum", "theta2_omega", 0.05)])
    free = ["J_1", "m_2", "r_2", "b_rel", "mu_1", "k_backlash", "quadratic_drag:pendulum:c_q",
            "input_delay:tau_gen:d", "input_gain:tau_swing:g", "angle_offset:swing:theta_0",
            "input_offset:tau_gen:b_0", "velocity_lag:pendulum:tau_v",
            "term:pendulum:theta2_omega", "omega_c"]
    fd = _problem("system", ps, free, trials, "fd", segment_s)
    se = _problem("system", ps, free, trials, "sensitivity", segment_s)
    z = fd.z_init * (1 + 0.01 * np.arange(len(free)) / len(free))
    Jf, Js = fd.jac(z), se.jac(z)
    assert Jf.shape == Js.shape == (fd.fun(z).size, len(free))
    nd = Jf.shape[0] - len(free)
    for j, name in enumerate(free):
        scale = np.abs(Jf[:nd, j]).max()
        err = np.abs(Js[:nd, j] - Jf[:nd, j]).max() / scale
        # one-sided differences err by about the step; the sensitivities do not
        assert err < 5e-3, f"column {name}: {err:.2e}"
    # the regularisation rows are exact in both
    np.testing.assert_allclose(Js[nd:], Jf[nd:], rtol=1e-6, atol=1e-12)


@pytest.mark.slow
def test_identification_with_sensitivities_ends_where_finite_differences_do():
    """The estimates of both Jacobians agree within a tenth of their standard errors."""
    trials = bench_trials("pendulum", None, seed=11, duration=120.0)
    train = [trials[k] for k in ("train_1", "train_2", "train_3")]
    fd = identify("pendulum", train, IdentifyOptions(jacobian="fd"))
    se = identify("pendulum", train, IdentifyOptions(jacobian="sensitivity"))
    assert fd.free == se.free
    for n in fd.free:
        s = fd.stderr[n]
        assert abs(fd.params[n] - se.params[n]) <= 0.1 * s, (n, fd.params[n], se.params[n], s)
        assert se.stderr[n] == pytest.approx(s, rel=0.05)


def test_a_jacobian_whose_sensitivities_overflow_falls_back_to_differences(monkeypatch):
    """An unstable trajectory's derivative can overflow where the runs stay finite: that
    Jacobian is taken by differences (as before sensitivities), and the problem counts it."""
    import model.identification.residuals as R

    tr = bench_trials("pendulum", None, seed=4, duration=20.0)["train_1"]
    ps = model.default_params("pendulum")
    se = _problem("pendulum", ps, ["J_2", "b_rel"], [tr], "sensitivity", 5.0)
    fd = _problem("pendulum", ps, ["J_2", "b_rel"], [tr], "fd", 5.0)
    real = R.simulate_sens_batch

    def overflowing(*a, **kw):
        out, sens, status = real(*a, **kw)
        sens[0, 3, 1, 0] = np.inf
        return out, sens, status

    monkeypatch.setattr(R, "simulate_sens_batch", overflowing)
    z = se.z_init
    np.testing.assert_array_equal(se.jac(z), fd.jac(z))
    assert se.sens_fallbacks == 1 and fd.sens_fallbacks == 0
