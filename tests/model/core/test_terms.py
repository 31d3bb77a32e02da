"""Extra-torque terms beyond the catalogue (model.core.terms, SPEC section 11): the compiled
slot mechanism, the parameter set's handling of terms, and t_frac over segments."""

import numpy as np
import pytest

import model
from model.core.effects import Effect
from model.core.errors import ParameterError
from model.core.params import ParamSet
from model.core.terms import KINDS, Term, kinds_for
from model.data.trials import trial_from_arrays
from model.identification.residuals import ResidualProblem
from model.sim.simulate import simulate, simulate_batch
from model.sim.term_series import force_series, term_series

DT = 0.005
N = 6000


def _inputs(config):
    t = np.arange(N) * DT
    kw = {}
    if config != "swing":
        kw["tau_gen"] = 3.0 * np.sin(2 * np.pi * 0.4 * t) + 1.0 * np.sin(2 * np.pi * 1.3 * t)
    if config != "pendulum":
        kw["tau_swing"] = 40.0 * np.sin(2 * np.pi * 0.3 * t)
    return kw


@pytest.mark.parametrize("config,joint", [("pendulum", "pendulum"), ("system", "pendulum"),
                                          ("system", "swing"), ("swing", "swing")])
def test_a_drag_term_is_the_catalogue_drag(config, joint):
    """-c w|w| as a term on a joint moves the rig exactly as quadratic_drag c_q = c there:
    the terms' torques reach the joint they name (the relative joint for the pendulum)."""
    p = model.default_params(config)
    kw = _inputs(config)
    drag = simulate(config, p.replace(effects=[Effect("quadratic_drag", joint, {"c_q": 0.3})]),
                    dt=DT, **kw).outputs
    term = simulate(config, p.replace(terms=[Term(joint, "omega_abs_omega", -0.3)]), dt=DT,
                    **kw).outputs
    plain = simulate(config, p, dt=DT, **kw).outputs
    assert np.abs(drag - plain).max() > 1e-3  # the effect matters
    assert np.allclose(term, drag, atol=1e-10)


def test_a_coulomb_term_raises_the_coulomb_level():
    p = model.default_params("pendulum")
    kw = _inputs("pendulum")
    a = simulate("pendulum", p.replace(mu_2=p["mu_2"] + 0.05), dt=DT, **kw).outputs
    b = simulate("pendulum", p.replace(terms=[Term("pendulum", "coulomb", -0.05)]), dt=DT,
                 **kw).outputs
    assert np.allclose(a, b, atol=1e-10)


def test_terms_act_in_the_nonlinear_variant_only_and_the_batch_agrees():
    s = model.default_params("swing")
    kw = _inputs("swing")
    lin = [simulate("swing", x, dt=DT, variant="linear", **kw).outputs
           for x in (s, s.replace(terms=[Term("swing", "theta2_omega", -40.0)]))]
    assert np.array_equal(lin[0], lin[1])
    p = model.default_params("system")
    kw = _inputs("system")
    q = p.replace(terms=[Term("pendulum", "abs_tau_s_coulomb", -0.02),
                         Term("swing", "theta2_omega", -40.0)])
    one = simulate("system", q, dt=DT, **kw).outputs
    out, status = simulate_batch("system", [p, q], dt=DT, x0=np.tile(one[0], (2, 1)),
                                 tau_swing=kw["tau_swing"], tau_gen=kw["tau_gen"])
    assert (status < 0).all()
    assert np.allclose(out[1], one, atol=1e-12)
    assert np.abs(out[0] - one).max() > 1e-4


def test_t_frac_runs_over_the_whole_trial_in_every_segment():
    """A damping that grows with t_frac, simulated over a trial, is reproduced exactly by
    the segmented residual from the true states: each segment's t_frac starts where the
    segment is in its trial, not at zero."""
    p = model.default_params("pendulum")
    kw = _inputs("pendulum")
    truth = p.replace(terms=[Term("pendulum", "t_omega", -1.5)])
    res = simulate("pendulum", truth, dt=DT, **kw)
    trial = trial_from_arrays(res.t, {"theta_rel": res.theta_rel, "omega_rel": res.omega_rel,
                                      "tau_gen": kw["tau_gen"]}, config="pendulum")
    w = {"theta_rel": 1.0, "omega_rel": 1.0}
    prob = ResidualProblem("pendulum", truth, ["b_rel"], [trial], w, segment_s=5.0,
                           decimate=1)
    r = prob.residuals_for([truth])[0]
    assert np.abs(r).max() < 1e-9
    # the same term with t_frac from zero in each segment is far off
    early = truth.replace(terms=[Term("pendulum", "omega", -1.5 * 0.1)])
    assert np.abs(prob.residuals_for([early])[0]).max() > 1e-3


def test_term_series_evaluates_the_compiled_basis():
    p = model.default_params("pendulum")
    rng = np.random.default_rng(3)
    X = np.column_stack([np.zeros(50), rng.normal(0, 0.3, 50), np.zeros(50),
                         rng.normal(0, 1.0, 50)])
    v = term_series("pendulum", p, "pendulum", "theta2_omega", X)
    assert np.allclose(v, X[:, 1] ** 2 * X[:, 3])
    s = term_series("pendulum", p, "pendulum", "coulomb", X)
    assert np.allclose(s, np.tanh(X[:, 3] / p["omega_c"]))
    q = p.replace(terms=[Term("pendulum", "theta2_omega", 2.0)])
    assert np.allclose(force_series("pendulum", q, X)["pendulum"], 2.0 * v)


def test_a_parameter_set_carries_terms_by_name_and_through_json():
    p = model.default_params("system").replace(terms=[Term("swing", "theta2_omega", -3.0)])
    assert p["term:swing:theta2_omega"] == -3.0
    q = p.replace(**{"term:swing:theta2_omega": -4.0})
    assert q["term:swing:theta2_omega"] == -4.0 and p["term:swing:theta2_omega"] == -3.0
    back = ParamSet.from_dict(q.to_dict())
    assert back.terms == q.terms
    assert np.array_equal(back.vector(), q.vector())
    assert q.to_dict()["terms"][0]["expression"] == "theta_swing**2*omega_swing"


@pytest.mark.parametrize("make,field", [
    (lambda p: p.replace(terms=[Term("pendulum", "tau_s", 1.0)]), "terms"),  # no spring
    (lambda p: p.replace(terms=[Term("swing", "omega", 1.0)] * 2), "terms"),
    (lambda p: p["term:swing:nonsense"], "term:swing:nonsense"),
    (lambda p: p["term:swing:omega"], "term:swing:omega"),
    (lambda p: p.replace(**{"term:swing:omega": 1.0}), "term:swing:omega"),
    (lambda p: Term("elbow", "omega", 1.0), "joint"),
    (lambda p: Term("swing", "omega", float("nan")), "coefficient"),
])
def test_bad_terms_are_refused_naming_the_field(make, field):
    p = model.default_params("swing")
    with pytest.raises(ParameterError) as exc:
        make(p)
    assert exc.value.name == field


def test_the_library_holds_what_the_spec_lists_and_hides_the_emulators_own():
    lib = {k.name for k in kinds_for("system", "pendulum")}
    assert "omega" not in lib and "coulomb" not in lib  # the baseline's own: b and mu
    for need in ("omega_abs_omega", "t_coulomb", "stribeck_0.1", "abs_tau_s_coulomb",
                 "abs_tau_g_coulomb", "theta2_omega", "abs_theta_omega", "sin_2theta",
                 "theta_cubed", "tau_gen_omega", "t_omega", "other_omega"):
        assert need in lib
    hidden = {k for k, v in KINDS.items() if not v.library}
    assert hidden and not hidden & lib
    assert "abs_tau_s_coulomb" not in {k.name for k in kinds_for("swing", "swing")}


def _numpy_value(expr: str, X, params, u_sw, u_gen, tf, ts, tg):
    """A term's expression text evaluated with numpy (sign = tanh(omega/omega_c)): the
    documented formula, independent of the compiled basis."""
    wc = params["omega_c"]
    env = {"theta_swing": X[:, 0], "theta_rel": X[:, 1], "omega_swing": X[:, 2],
           "omega_rel": X[:, 3], "tau_swing": u_sw, "tau_gen": u_gen, "t_frac": tf,
           "tau_s": ts, "tau_g": tg, "abs": np.abs, "sin": np.sin, "cos": np.cos,
           "exp": np.exp, "sign": lambda w: np.tanh(w / wc)}
    return eval(expr, {"__builtins__": {}}, env) * np.ones(len(X))  # noqa: S307 - our text


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_every_compiled_term_is_its_expression(kind):
    """The compiled basis of every kind (the vectorised series and the integrator's) is
    the expression the report prints: evaluated from the text with numpy, and as the
    change of one tiny RK4 step's velocity (coefficient / inertia x basis)."""
    config = "system"
    joint = "pendulum" if KINDS[kind].exists(config, "pendulum") else "swing"
    p = model.default_params(config)
    rng = np.random.default_rng(11)
    n = 40
    X = np.column_stack([rng.normal(0, 0.1, n), rng.normal(0, 0.3, n),
                         rng.normal(0, 0.5, n), rng.normal(0, 1.0, n)])
    u_sw, u_gen = rng.normal(0, 5, n), rng.normal(0, 2, n)
    tf = np.linspace(0, 1, n)
    # the spring and gravity torques from the model's own compiled helpers
    from model.core.dynamics import joint_gravity, spring_tau
    kc, knots, coefs = p.spring.compiled()
    vec = p.vector()
    ts = np.array([spring_tau(x[1], vec, kc, knots, coefs, True) for x in X])
    g = np.array([joint_gravity(2, x[0], x[0] + x[1], vec) for x in X])
    tg = g[:, 1] if joint == "pendulum" else g[:, 0]
    series = term_series(config, p, joint, kind, X, tau_swing=u_sw, tau_gen=u_gen)
    ref = _numpy_value(KINDS[kind].expression(joint), X, p, u_sw, u_gen, tf, ts, tg)
    assert np.allclose(series, ref, rtol=1e-9, atol=1e-12)
    # the integrator adds coefficient x basis as a torque on the joint, at t_frac = 0
    i = 7
    x0, dt, c = X[i], 1e-7, 0.5
    kw = dict(tau_swing=np.full(2, u_sw[i]), tau_gen=np.full(2, u_gen[i]), dt=dt, x0=x0)
    plain = simulate(config, p, **kw).outputs[1]
    with_term = simulate(config, p.replace(terms=[Term(joint, kind, c)]), **kw,
                         t_frac=(tf[i], 0.0)).outputs[1]
    # generalised force c b on the joint: the velocity change is dt M^-1 Q
    from model.core import layout as L
    a = p["L_y"] - p["r_y"]
    phi = x0[1]
    m2, r2 = p["m_2"], p["r_2"]
    m11 = p["J_1"] + m2 * (a * a + p["r_x"] ** 2)
    m12 = -m2 * r2 * (a * np.cos(phi) + p["r_x"] * np.sin(phi))
    M = np.array([[m11, m12], [m12, p["J_2"]]])
    Q = np.array([0.0, c * ref[i]]) if joint == "pendulum" else np.array([c * ref[i], 0.0])
    if joint == "pendulum":
        Q[0] = -c * ref[i]  # the relative joint's torque reacts on the swing
    dw = dt * np.linalg.solve(M, Q)  # global velocities
    got = with_term - plain
    assert got[2] == pytest.approx(dw[0], rel=1e-4, abs=1e-15)
    assert got[3] == pytest.approx(dw[1] - dw[0], rel=1e-4, abs=1e-15)
    assert vec[L.XC] == 0.0
