"""Physics of the simulator: energy, convergence order, linearisation, variants."""

import numpy as np
import pytest

import model
from model import SpringCurve, default_params, equilibrium, simulate, total_energy
from model.sim.equilibrium import to_global
from model.core.configs import config_code
from model.core.dynamics import rhs
from model.sim.lti import frequency_response, lti

CONFIGS = model.CONFIGS


def _displaced(config):
    eq = equilibrium(config, default_params(config))
    return eq + np.array([0.15, 0.3, 0.2, -0.4])


def _frictionless(config):
    p = default_params(config)
    zero = {n: 0.0 for n in p.names if n.startswith(("b_", "mu_"))}
    bounds = {n: (0.0, 10.0) for n in zero}
    return p.replace(bounds=bounds, **zero)


@pytest.mark.parametrize("config", CONFIGS)
def test_energy_never_increases_without_input(config):
    p = default_params(config)
    r = simulate(config, p, dt=1e-3, n=20_000, x0=_displaced(config))
    e = total_energy(config, p, r.outputs)
    assert e[-1] < e[0]  # friction took energy out
    assert np.max(np.diff(e)) <= 1e-9 * abs(e[0] - e[-1]) + 1e-12


@pytest.mark.parametrize("config", CONFIGS)
def test_energy_conserved_without_friction(config):
    p = _frictionless(config)
    r = simulate(config, p, dt=1e-3, n=30_000, x0=_displaced(config))
    e = total_energy(config, p, r.outputs)
    kinetic_scale = np.ptp(e) + abs(e[0] - total_energy(config, p, equilibrium(config, p)))
    assert np.max(np.abs(e - e[0])) < 1e-8 * kinetic_scale


@pytest.mark.parametrize("config", CONFIGS)
def test_fourth_order_convergence(config):
    """Halving the step divides the error by 2^4 (log-log slope of 4)."""
    p = _frictionless(config)
    rng = np.random.default_rng(3)
    n = 200
    dt = 0.02
    u = np.repeat(rng.normal(0, 2.0, n // 20), 20)
    kw = dict(tau_swing=u, tau_gen=0.2 * u, dt=dt, x0=_displaced(config))
    ref = simulate(config, p, substeps=64, **kw).outputs
    errs = [np.max(np.abs(simulate(config, p, substeps=s, **kw).outputs - ref)) for s in (1, 2, 4)]
    slopes = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((slopes > 3.7) & (slopes < 4.4)), (errs, slopes)


@pytest.mark.parametrize("config", ["pendulum", "system"])
def test_fourth_order_convergence_with_the_pto_in_the_loop(config):
    """The PTO law tau_gen = u - c omega_rel - k_pto (theta_rel - theta_rel,eq), evaluated at
    every stage by the same integrator (its parameter slots), keeps the order of 4."""
    from model.analysis.power import simulate_pto

    p = _frictionless(config)
    rng = np.random.default_rng(3)
    n = 200
    dt = 0.02
    u = np.repeat(rng.normal(0, 2.0, n // 20), 20)
    kw = dict(tau_gen=0.2 * u, dt=dt, x0=_displaced(config), k_pto=1.5)
    if config == "system":
        kw["tau_swing"] = u

    def outputs(substeps):
        return simulate_pto(config, p, 0.4, substeps=substeps, **kw).outputs

    ref = outputs(64)
    errs = [np.max(np.abs(outputs(s) - ref)) for s in (1, 2, 4)]
    slopes = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((slopes > 3.7) & (slopes < 4.4)), (errs, slopes)
    # the loop is closed: the run without the PTO is another trajectory
    open_loop = simulate(config, p, substeps=64, tau_gen=kw["tau_gen"], dt=dt, x0=kw["x0"],
                         **({"tau_swing": u} if config == "system" else {})).outputs
    assert np.max(np.abs(open_loop - ref)) > 100 * errs[0]


@pytest.mark.parametrize("config", CONFIGS)
def test_rest_state_stays_at_rest(config):
    p = default_params(config)
    eq = equilibrium(config, p)
    r = simulate(config, p, dt=1e-3, n=5000)
    assert np.max(np.abs(r.outputs - eq)) < 1e-10
    code = config_code(config)
    x = to_global(config, eq)
    kind, knots, coefs = p.spring.compiled()
    acc = rhs(code, 0, x[0], x[1], 0.0, 0.0, 0.0, 0.0, p.vector(), kind, knots, coefs)
    assert abs(acc[2]) < 1e-10 and abs(acc[3]) < 1e-10


def _fd_jacobian(config, params):
    """Central-difference Jacobian of the nonlinear rhs (no Coulomb) at equilibrium."""
    p = params.replace(**{n: 0.0 for n in params.names if n.startswith("mu_")},
                       bounds={n: (0.0, 10.0) for n in params.names if n.startswith("mu_")})
    v = p.vector()
    kind, knots, coefs = p.spring.compiled()
    eq = to_global(config, equilibrium(config, p))
    code = config_code(config)
    ins = model.INPUTS[config]

    def f(x, u):
        us = u[ins.index("tau_swing")] if "tau_swing" in ins else 0.0
        ug = u[ins.index("tau_gen")] if "tau_gen" in ins else 0.0
        return np.array(rhs(code, 0, *x, us, ug, v, kind, knots, coefs))

    if config == "swing":
        sel = [0, 2]
    elif config == "pendulum":
        sel = [1, 3]
    else:
        sel = [0, 1, 2, 3]
    h = 1e-6
    A = np.zeros((len(sel), len(sel)))
    for j, s in enumerate(sel):
        dx = np.zeros(4)
        dx[s] = h
        if config == "swing":  # locked: theta_2 moves with theta_1
            dx[s + 1] = h
        A[:, j] = ((f(eq + dx, np.zeros(len(ins))) - f(eq - dx, np.zeros(len(ins)))) / (2 * h))[sel]
    B = np.zeros((len(sel), len(ins)))
    for j in range(len(ins)):
        du = np.zeros(len(ins))
        du[j] = h
        B[:, j] = ((f(eq, du) - f(eq, -du)) / (2 * h))[sel]
    return A, B


@pytest.mark.parametrize("config", CONFIGS)
def test_lti_matches_finite_difference_jacobian(config):
    p = default_params(config)
    sys = lti(config, p)
    A_fd, B_fd = _fd_jacobian(config, p)
    assert np.allclose(sys.A, A_fd, rtol=1e-6, atol=1e-6 * np.abs(A_fd).max())
    assert np.allclose(sys.B, B_fd, rtol=1e-6, atol=1e-9)


def test_lti_matches_frequency_response_of_nonlinear_model():
    """A small sine through the frictionless nonlinear pendulum has the LTI gain."""
    p = _frictionless("pendulum").replace(b_rel=0.3)
    f0, amp, dt = 0.4, 0.01, 1e-3
    n = int(60 / dt)
    t = np.arange(n) * dt
    r = simulate("pendulum", p, tau_gen=amp * np.sin(2 * np.pi * f0 * t), dt=dt)
    last = slice(n - int(10 / f0 / dt), n)  # last 10 periods: transient gone
    y = r.theta_rel[last] - equilibrium("pendulum", p)[1]
    gain = np.ptp(y) / 2 / amp
    H = frequency_response("pendulum", p, [f0])["H"][0, 0, 0]
    assert gain == pytest.approx(abs(H), rel=2e-3)


def _ramped_sine(amp, f, t, ramp_s=20.0):
    """A sine faded in smoothly, so the lightly damped swing is not set ringing."""
    r = np.clip(t / ramp_s, 0, 1)
    return amp * np.sin(2 * np.pi * f * t) * r * r * (3 - 2 * r)


def test_linear_and_nonlinear_agree_small_and_part_large_swing():
    """The paper's three regimes: Coulomb-dominated at tiny torque, agreement at small
    angles, parting at large angles."""
    p = default_params("swing")
    dt = 1e-3
    t = np.arange(int(60 / dt)) * dt
    fits = {}
    for amp in (1.0, 20.0, 80.0):
        u = _ramped_sine(amp, 0.5, t)
        nl = simulate("swing", p, tau_swing=u, dt=dt, variant="nonlinear")
        li = simulate("swing", p, tau_swing=u, dt=dt, variant="linear")
        fits[amp] = model.fit_percent(nl.theta_swing, li.theta_swing)
    assert fits[20.0] > 99.0
    assert fits[80.0] < 97.0  # ~27 deg: small-angle terms fail
    assert fits[1.0] < fits[20.0] - 3  # Coulomb friction dominates the smallest input


@pytest.mark.parametrize("config", ["pendulum", "system"])
def test_linear_and_nonlinear_agree_small_and_part_large_with_spring(config):
    """With a spring whose curve is linear over 0-45 deg (so k_avg = k_rel(0)) and no
    Coulomb friction, the variants differ only by the small-angle approximations. The
    system's default offsets (L_x, r_x, theta_s) put its rest state 11 deg off upright,
    where those approximations already fail, so the rig is made symmetric here."""
    ang = np.linspace(0, np.pi / 2, 50)
    curve = SpringCurve.table(ang, 37.0 * ang)
    p = _frictionless(config).replace(spring=curve, b_rel=0.2, theta_s=0.0)
    if config == "system":
        p = p.replace(b_1=0.5, L_x=0.0, r_x=0.0, bounds={"r_x": (-0.1, 0.1)})
    dt = 1e-3
    t = np.arange(int(30 / dt)) * dt
    fits = {}
    for amp in (0.02, 1.5):
        u = _ramped_sine(amp, 0.25, t, 5.0)
        kw = dict(tau_gen=u, dt=dt)
        if config == "system":
            kw["tau_swing"] = 5 * u
        nl = simulate(config, p, variant="nonlinear", **kw)
        li = simulate(config, p, variant="linear", **kw)
        fits[amp] = model.fit_percent(nl.theta_rel, li.theta_rel)
    assert fits[0.02] > 97.0
    assert fits[1.5] < fits[0.02] - 10


def test_batch_matches_single_runs():
    rng = np.random.default_rng(0)
    n = 3000
    U = rng.normal(0, 0.3, (5, n))
    base = default_params("pendulum")
    plist = [base.replace(b_rel=0.1 + 0.05 * i) for i in range(5)]
    out, status = model.simulate_batch("pendulum", plist, tau_gen=U, dt=1e-3)
    assert (status == -1).all()
    for i in range(5):
        r = simulate("pendulum", plist[i], tau_gen=U[i], dt=1e-3)
        np.testing.assert_array_equal(out[i], r.outputs)
    # shared inputs, one parameter set per run
    out2, _ = model.simulate_batch("pendulum", plist, tau_gen=U[0], dt=1e-3)
    np.testing.assert_array_equal(out2[3], simulate("pendulum", plist[3], tau_gen=U[0], dt=1e-3).outputs)


def test_divergence_raises_a_clear_error():
    p = default_params("pendulum").replace(T_peak=0.0)  # no spring: the upright is unstable
    with pytest.raises(model.SimulationDiverged) as info:  # and the linear model grows forever
        simulate("pendulum", p, tau_gen=np.full(200_000, 1.0), dt=0.01, variant="linear")
    assert info.value.t > 0 and "diverged" in str(info.value)


def test_unused_channels_are_zero():
    r = simulate("swing", default_params("swing"), tau_swing=np.ones(100), dt=1e-3)
    assert not r.theta_rel.any() and not r.omega_rel.any()
    r = simulate("pendulum", default_params("pendulum"), tau_gen=np.ones(100), dt=1e-3)
    assert not r.theta_swing.any() and not r.omega_swing.any()


def test_simulate_argument_errors():
    p = default_params("swing")
    with pytest.raises(model.ConfigError, match="unknown config"):
        simulate("boat", p, dt=1e-3, n=10)
    with pytest.raises(model.ConfigError, match="unknown variant"):
        simulate("swing", p, dt=1e-3, n=10, variant="quadratic")
    with pytest.raises(model.ConfigError, match="params are for config 'swing'"):
        simulate("pendulum", p, dt=1e-3, n=10)
    with pytest.raises(model.TrialError, match="tau_swing is not finite at sample 3"):
        simulate("swing", p, tau_swing=[0, 0, 0, np.nan], dt=1e-3)
    with pytest.raises(model.ConfigError, match="dt must be"):
        simulate("swing", p, dt=0.0, n=10)


def test_delayed_input_shifts_and_preserves_the_impulse():
    from model.sim.simulate import delayed_input

    u = np.array([0.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0])
    np.testing.assert_array_equal(delayed_input(u, 2e-3, 1e-3), [0, 0, 0, 1, 0, 0, 2])
    half = delayed_input(u, 0.5e-3, 1e-3)
    np.testing.assert_allclose(half, [0, 0.5, 0.5, 0, 1, 1, 0])
    assert half.sum() == pytest.approx(u.sum())
    with pytest.raises(model.ConfigError, match=">= 0"):
        delayed_input(u, -1e-3, 1e-3)
