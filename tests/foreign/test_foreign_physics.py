"""Mathematical properties of the foreign emulator's equations of motion."""

import math

import numpy as np
from scipy.integrate import cumulative_simpson, solve_ivp

from helpers_foreign import free_motion, rest
from model.foreign.effects import plan_effects
from model.foreign.equations import RHS, parameter_vector
from model.foreign.excitation import Multisine
from model.foreign.integrate import integrate
from model.foreign.rig import default_rig


def spring_torque_spec(rig, theta_rel):
    """The spring torque (docs/model.md) written out again (no backlash effect): tau_s on the pendulum, N m."""
    m = rig["N_2"] * np.asarray(theta_rel) - rig["theta_s"]
    curve = rig["T_peak"] * np.sin(m)
    k_rel = np.where(m == 0, rig["T_peak"], curve / np.where(m == 0, 1, m))
    k_eq = 1 / (1 / rig["k_backlash"] + 1 / k_rel)
    return -rig["N_2"] * k_eq * m


def spring_energy(rig, theta_rel):
    grid = np.linspace(-1.6, 1.6, 64001)   # one grid: one additive constant for all runs
    v = cumulative_simpson(-spring_torque_spec(rig, grid), x=grid, initial=0.0)
    return np.interp(theta_rel, grid, v)


def energy(config, rig, y):
    g = rig["g"]
    if config == "swing":
        th, w = y[:, 0], y[:, 1]
        return (0.5 * rig["J_tot"] * w ** 2
                - rig["m_tot"] * g * (rig["L_y"] * np.cos(th) + rig["L_x"] * np.sin(th)))
    if config == "pendulum":
        th, w = y[:, 0], y[:, 1]
        return (0.5 * rig["J_2"] * w ** 2 + rig["m_2"] * g * rig["r_2"] * np.cos(th)
                + spring_energy(rig, th))
    th1, th2, w1, w2 = y.T
    a, m2, r2, rx = rig["L_y"] - rig["r_y"], rig["m_2"], rig["r_2"], rig["r_x"]
    phi = th2 - th1
    m11 = rig["J_1"] + m2 * (a * a + rx * rx)
    m12 = -m2 * r2 * (a * np.cos(phi) + rx * np.sin(phi))
    kinetic = 0.5 * m11 * w1 ** 2 + m12 * w1 * w2 + 0.5 * rig["J_2"] * w2 ** 2
    gravity = (-rig["m_1"] * g * (rig["L_y"] * np.cos(th1) + rig["L_x"] * np.sin(th1))
               + m2 * g * (-a * np.cos(th1) + rx * np.sin(th1)) + m2 * g * r2 * np.cos(th2))
    return kinetic + gravity + spring_energy(rig, phi)


def displaced(config, rig):
    x0 = rest(config, rig).copy()
    if config == "system":
        x0[:4] += [0.08, 0.25, 0.0, 0.0]
    else:
        x0[:2] += [0.15, 0.3]
    return x0


def test_energy_never_increases_with_zero_input():
    for config in ("swing", "pendulum", "system"):
        rig = default_rig(config)
        t, y = free_motion(config, rig, displaced(config, rig), 20.0)
        e = energy(config, rig, y)
        assert np.max(np.diff(e)) < 1e-7, (config, np.max(np.diff(e)))
        assert e[-1] < e[0] - 1e-3, config


def test_energy_is_conserved_without_friction():
    for config in ("pendulum", "system"):
        rig = {**default_rig(config), "b_rel": 0.0, "mu_2": 0.0, "b_1": 0.0, "mu_1": 0.0}
        t, y = free_motion(config, rig, displaced(config, rig), 10.0)
        e = energy(config, rig, y)
        assert np.ptp(e) < 1e-6 * max(1.0, np.abs(e).max()), (config, np.ptp(e))


def test_equilibrium_is_a_fixed_point():
    for config in ("swing", "pendulum", "system"):
        rig = default_rig(config)
        x0 = rest(config, rig)
        P = parameter_vector(rig, 1.0)
        dy = RHS[config](0.0, x0, P, np.zeros((0, 8)), np.zeros((2, 0)), 1.0,
                         np.zeros(2), 0)
        assert np.max(np.abs(dy)) < 1e-10, (config, dy)
        t, y = free_motion(config, rig, x0, 5.0)
        assert np.max(np.abs(y - x0)) < 1e-10, config


def jacobian_frequency_hz(config, rig):
    """Oscillation frequency from the finite-difference Jacobian at rest (mu = 0)."""
    rig = {**rig, "mu_1": 0.0, "mu_2": 0.0}
    x0, P, n = rest(config, rig), parameter_vector(rig, 1.0), 2
    f = lambda y: RHS[config](0.0, y, P, np.zeros((0, 8)), np.zeros((2, 0)), 1.0,  # noqa
                              np.zeros(2), 0)
    J = np.empty((n, n))
    for j in range(n):
        step = np.zeros(n)
        step[j] = 1e-6
        J[:, j] = (f(x0 + step) - f(x0 - step)) / 2e-6
    return np.abs(np.linalg.eigvals(J).imag).max() / (2 * math.pi), J


def test_swing_small_oscillation_frequency_matches_hand_value():
    rig = default_rig("swing")
    th = math.atan2(rig["L_x"], rig["L_y"])       # rest: L_y sin = L_x cos
    k = rig["m_tot"] * rig["g"] * (rig["L_y"] * math.cos(th) + rig["L_x"] * math.sin(th))
    zeta_w = rig["b_1"] / (2 * rig["J_tot"])
    hand = math.sqrt(k / rig["J_tot"] - zeta_w ** 2) / (2 * math.pi)
    jac, _ = jacobian_frequency_hz("swing", rig)
    assert abs(jac / hand - 1) < 1e-6
    assert abs(rest("swing", rig)[0] - th) < 1e-12
    assert abs(simulated_frequency("swing", rig, 0.01) / hand - 1) < 1e-3


def test_pendulum_small_oscillation_frequency_matches_hand_value():
    rig = default_rig("pendulum")
    th = rest("pendulum", rig)[0]
    h = 1e-6
    stiffness = -(spring_torque_spec(rig, th + h) - spring_torque_spec(rig, th - h)) / (2 * h)
    k = stiffness - rig["m_2"] * rig["g"] * rig["r_2"] * math.cos(th)
    zeta_w = rig["b_rel"] / (2 * rig["J_2"])
    hand = math.sqrt(k / rig["J_2"] - zeta_w ** 2) / (2 * math.pi)
    jac, _ = jacobian_frequency_hz("pendulum", rig)
    assert abs(jac / hand - 1) < 1e-5
    assert abs(simulated_frequency("pendulum", rig, 0.01) / hand - 1) < 2e-3


def simulated_frequency(config, rig, amplitude):
    rig = {**rig, "mu_1": 0.0, "mu_2": 0.0}
    x0 = rest(config, rig).copy()
    x0[0] += amplitude
    t, y = free_motion(config, rig, x0, 20.0, sample_hz=1000.0)
    d = y[:, 0] - rest(config, rig)[0]
    up = np.where((d[:-1] < 0) & (d[1:] >= 0))[0]
    crossings = t[up] - d[up] * (t[up + 1] - t[up]) / (d[up + 1] - d[up])
    return (len(crossings) - 1) / (crossings[-1] - crossings[0])


def test_reconstructed_input_matches_the_literal_staircase():
    """Tick-by-tick integration of the held staircase against the reconstruction."""
    rig, daq, duration = default_rig("system"), 5000.0, 0.1
    P, plan = parameter_vector(rig, duration), plan_effects("system", [], 4)
    y0 = rest("system", rig)
    n = int(duration * daq) + 2
    held = np.vstack([Multisine(1, 2.0).sample(daq, n), Multisine(2, 0.4).sample(daq, n)])
    t = np.arange(int(duration * daq) + 1) / daq
    fast = integrate("system", P, plan, held, daq, t, y0).y
    y, exact = y0.copy(), [y0.copy()]
    for k in range(t.size - 1):
        tick = np.ascontiguousarray(held[:, k:k + 1])
        fun = lambda s, x: RHS["system"](s, x, P, plan.table, tick, 1e9, np.zeros(2), 1)  # noqa
        y = solve_ivp(fun, (t[k], t[k + 1]), y, method="DOP853", rtol=1e-12,
                      atol=1e-14).y[:, -1]
        exact.append(y)
    error = np.abs(fast - np.array(exact)).max(axis=0)
    assert error[:2].max() < 1e-8 and error[2:].max() < 1e-7, error


def test_default_tolerance_against_a_tight_reference():
    """RK45 at the package tolerances against DOP853 at rtol 1e-12 over 2 s."""
    import sys
    solver = sys.modules["model.foreign.integrate"]
    rig, daq, duration = default_rig("system"), 5000.0, 2.0
    P, plan = parameter_vector(rig, duration), plan_effects("system", [], 4)
    n = int(duration * daq) + 2
    held = np.vstack([Multisine(1, 2.0).sample(daq, n), Multisine(2, 0.4).sample(daq, n)])
    t = np.arange(int(duration * 1000) + 1) / 1000.0
    y0 = rest("system", rig)
    fast = integrate("system", P, plan, held, daq, t, y0).y
    fun = lambda s, x: RHS["system"](s, x, P, plan.table, held, 1 / daq, np.zeros(2), 0)  # noqa
    tight = solve_ivp(fun, (0, duration), y0, method="DOP853", rtol=1e-12,
                      atol=1e-14, t_eval=t).y.T
    error = np.abs(fast - tight).max(axis=0)
    assert solver.RTOL == 1e-10
    assert error[:2].max() < 1e-8 and error[2:].max() < 1e-7, error
