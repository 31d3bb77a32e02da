"""The restart of a baseline from a chosen model with its effect dropped
(model.gap.pipeline.baseline._without): an effect the configuration's own parameters reproduce
exactly is moved into them, so the restarted baseline reads as the chosen model did
(seed-83 matrix case 111: a swing gain named on a rig without one, because dropping the
gain alone left the refit's joint 10^4 floors off)."""

import numpy as np
import pytest

from model.core.effects import Effect
from model.core.params import default_params
from model.gap.pipeline.baseline import _without
from model.sim.simulate import simulate

DT = 0.002


def _run(params, n=15000):
    t = np.arange(n) * DT
    u = 3.0 * np.sin(2 * np.pi * 0.55 * t) + 1.2 * np.sin(2 * np.pi * 1.7 * t)
    out = simulate(params.config, params, tau_swing=u, dt=DT,
                   x0={"theta_swing": 0.04, "omega_swing": 0.0})
    return out.channel("theta_swing")


def test_an_absorbed_gain_is_moved_into_the_joint_when_dropped():
    base = default_params("swing").replace(J_tot=15.0)
    gain = Effect("input_gain", "tau_swing", {"g": 0.03})
    drag = Effect("quadratic_drag", "swing", {"c_q": 0.3})
    chosen = base.replace(effects=[gain, drag])
    out = _without(chosen, {("input_gain", "tau_swing")})
    assert [e.name for e in out.effects] == ["quadratic_drag"]
    assert out["J_tot"] == pytest.approx(15.0 * 1.03)
    assert out["b_1"] == pytest.approx(base["b_1"] * 1.03)
    # the restarted model reads as the chosen one (the gain alone: the drag's torque is
    # not multiplied by 1 + g, so with it the two differ by the drag's share)
    a = _run(base.replace(effects=[gain]))
    b = _run(_without(base.replace(effects=[gain]), {("input_gain", "tau_swing")}))
    assert np.max(np.abs(a - b)) < 1e-6 * np.max(np.abs(a))
    # dropping it without the move does not (the case-111 failure)
    plain = _run(base)
    assert np.max(np.abs(a - plain)) > 1e-3 * np.max(np.abs(a))


def test_an_effect_with_no_exact_equivalent_is_only_dropped():
    base = default_params("swing")
    # beyond J_tot's bound (18): not absorbed, the joint's values are kept
    big = base.replace(effects=[Effect("input_gain", "tau_swing", {"g": 0.3})])
    out = _without(big, {("input_gain", "tau_swing")})
    assert not out.effects and out.values == base.values
    drag = base.replace(effects=[Effect("quadratic_drag", "swing", {"c_q": 0.3})])
    assert _without(drag, {("quadratic_drag", "swing")}).values == base.values
    # in pendulum a generator-torque gain has no exact equivalent
    pend = default_params("pendulum")
    g = pend.replace(effects=[Effect("input_gain", "tau_gen", {"g": 0.05})])
    assert _without(g, {("input_gain", "tau_gen")}).values == pend.values
