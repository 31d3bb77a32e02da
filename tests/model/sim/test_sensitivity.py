"""Forward sensitivities against central differences of the simulator itself.

Every column (each configuration's parameters, the rig constants, every catalogue effect and
sensor-side entry, every term kind of the library and the emulator's own) is compared with
(sim(p + h) - sim(p - h)) / 2h of :func:`model.sim.simulate.simulate_batch`, at two points
per configuration, from measured starts of several runs.
"""

from __future__ import annotations

import numpy as np
import pytest

from model.core.effects import CATALOGUE, Effect, qualified
from model.core.params import default_params
from model.core.terms import Term, kinds_for, term_name
from model.sim.sensitivity import sensitivity_columns, simulate_sens_batch
from model.sim.simulate import simulate_batch

DT = 1e-3
N = 1500

_EFFECTS = {
    "quadratic_drag": {"c_q": 0.4}, "stribeck_friction": {"d_mu": 0.06, "v_s": 0.08},
    "backlash": {"delta": 0.003}, "spring_stiffness": {"k_3": 8.0},
    "input_delay": {"d": 0.0123}, "cogging_torque": {"A": 0.05, "n": 20.0},
    "input_gain": {"g": 0.05}, "angle_offset": {"theta_0": 0.015},
    "input_offset": {"b_0": -0.08}, "velocity_lag": {"tau_v": 0.002},
}


def _effects(config: str) -> list[Effect]:
    from model.core.effects import locations_in

    locs = locations_in(config)
    return [Effect(name, loc, _EFFECTS[name]) for name, spec in CATALOGUE.items()
            for loc in spec.locations if loc in locs]


def _inputs(config: str, runs: int, seed: int):
    rng = np.random.default_rng(seed)
    t = DT * np.arange(N)
    rows_sw, rows_gen = [], []
    for _ in range(runs):
        f = rng.uniform(0.2, 1.5, 3)
        ph = rng.uniform(0, 2 * np.pi, 3)
        sig = sum(np.sin(2 * np.pi * fi * t + p) for fi, p in zip(f, ph))
        rows_sw.append(30.0 * sig if config != "pendulum" else 0.0 * t)
        rows_gen.append(1.2 * sig[::-1] if config != "swing" else 0.0 * t)
    return np.array(rows_sw), np.array(rows_gen)


def _x0(config: str, runs: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed + 100)
    x = np.column_stack([rng.normal(0.05, 0.03, runs), rng.normal(0.0, 0.08, runs),
                         rng.normal(0.0, 0.2, runs), rng.normal(0.0, 0.5, runs)])
    if config == "swing":
        x[:, [1, 3]] = 0.0
    if config == "pendulum":
        x[:, [0, 2]] = 0.0
    return x


def _names(ps, with_constants=True) -> list[str]:
    names = list(ps.names)
    if with_constants:
        names += ["N_1", "N_2", "T_peak", "g"] + ([] if ps.terms else ["omega_c"])
    names = [n for n in names if not (n == "N_2" and ps.config == "swing")]
    names = [n for n in names if not (n in ("N_1", "N_2", "T_peak") and ps.config == "swing")]
    for e in ps.effects:
        names += [qualified(e.name, e.location, p) for p in e.params]
    names += [t.name for t in ps.terms]
    return names


def _central(ps, name, U_sw, U_gen, X0, stride, rel):
    v = ps[name]
    h = rel * max(abs(v), 1e-2)
    plus = simulate_batch(ps.config, ps.replace(**{name: v + h}), tau_swing=U_sw,
                          tau_gen=U_gen, dt=DT, x0=X0)[0]
    minus = simulate_batch(ps.config, ps.replace(**{name: v - h}), tau_swing=U_sw,
                           tau_gen=U_gen, dt=DT, x0=X0)[0]
    return ((plus - minus) / (2 * h))[:, ::stride]


def _error(sens, ps, name, U_sw, U_gen, X0, stride) -> float:
    """The smallest relative error against central differences over three steps: a large
    step errs where the trajectory nears a kink (the backlash's edge), a small one in
    round-off (omega_c's derivative is 1e-4 of the outputs). A wrong column agrees at none."""
    errs = []
    for rel in (1e-4, 1e-6, 1e-8):
        b = _central(ps, name, U_sw, U_gen, X0, stride, rel)
        errs.append(np.abs(sens - b).max() / max(np.abs(b).max(), 1e-8))
    return min(errs)


def _check(ps, names, seed, stride=7):
    U_sw, U_gen = _inputs(ps.config, 3, seed)
    X0 = _x0(ps.config, 3, seed)
    out, sens, status = simulate_sens_batch(ps.config, ps, names, tau_swing=U_sw,
                                            tau_gen=U_gen, dt=DT, x0=X0, stride=stride)
    ref, st = simulate_batch(ps.config, ps, tau_swing=U_sw, tau_gen=U_gen, dt=DT, x0=X0)
    assert (status < 0).all() and (st < 0).all()
    np.testing.assert_allclose(out, ref[:, ::stride], rtol=0, atol=1e-9)
    for c, name in enumerate(names):
        err = _error(sens[..., c], ps, name, U_sw, U_gen, X0, stride)
        assert err < 2e-4, f"{ps.config}: column {name}: relative error {err:.2e}"


@pytest.mark.parametrize("config", ["swing", "pendulum", "system"])
def test_every_parameter_and_effect_column_matches_central_differences(config):
    ps = default_params(config).replace(effects=_effects(config))
    _check(ps, _names(ps), seed=1)
    # a second point: the parameters moved off the defaults, the effects larger
    moved = {}
    for i, n in enumerate(ps.names):
        lo, hi = ps.bound(n)
        if np.isfinite(lo) and np.isfinite(hi):
            moved[n] = lo + (0.3 if i % 2 else 0.7) * (hi - lo)
    ps2 = ps.replace(**moved)
    _check(ps2, _names(ps2), seed=2)


def _term_sets(config: str):
    """Every term kind of ``config`` (library and emulator's own), four at a time."""
    joints = {"swing": ["swing"], "pendulum": ["pendulum"],
              "system": ["swing", "pendulum"]}[config]
    kinds = [(j, k.name) for j in joints for k in kinds_for(config, j, library=False)]
    rng = np.random.default_rng(3)
    for i in range(0, len(kinds), 4):
        yield [Term(j, k, float(rng.uniform(0.002, 0.01))) for j, k in kinds[i:i + 4]]


@pytest.mark.parametrize("config", ["swing", "pendulum", "system"])
def test_every_term_kind_column_matches_central_differences(config):
    base = default_params(config)
    if config != "swing":
        base = base.replace(effects=[Effect("backlash", "pendulum", {"delta": 0.002})])
    for terms in _term_sets(config):
        ps = base.replace(terms=terms)
        names = [t.name for t in terms] + [n for n in ps.names if n in ("b_rel", "k_backlash",
                                                                         "m_2", "b_1", "m_tot",
                                                                         "L_y", "r_2")]
        _check(ps, names, seed=4, stride=11)


def test_columns_left_to_finite_differences_are_named():
    ps = default_params("pendulum").replace(terms=[Term("pendulum", "theta2_omega", 0.1)])
    cols = sensitivity_columns(ps, ["b_rel", "omega_c", term_name("pendulum",
                                                                  "theta2_omega")])
    assert cols.names == ("b_rel", "term:pendulum:theta2_omega")
    assert cols.fd == ("omega_c",)
    assert sensitivity_columns(ps, ["b_rel"], variant="linear").fd == ("b_rel",)


def test_every_term_kind_partial_matches_central_differences_of_the_basis():
    """basis_d's seven partials of every term kind, at random points, against the compiled
    basis the integrator adds (errors in them would be scaled down by the coefficient in an
    integration test)."""
    from model.core.dynamics import term_basis
    from model.core.tangent import basis_d
    from model.core.terms import KINDS

    rng = np.random.default_rng(5)
    wc = 1e-3
    for kind in KINDS.values():
        for _ in range(6):
            args = np.array([rng.uniform(-0.6, 0.6), rng.choice([rng.uniform(-0.5, 0.5),
                                                                   rng.uniform(-3e-3, 3e-3)]),
                             rng.uniform(-1, 1), rng.uniform(-8, 8), rng.uniform(-30, 30),
                             rng.uniform(-40, 40), rng.uniform(-2, 2)])
            tf = rng.uniform(0, 1)
            got = basis_d(kind.code, *args, tf, wc)
            assert got[0] == pytest.approx(term_basis(kind.code, *args, tf, wc), rel=1e-12,
                                           abs=1e-15)
            for i in range(7):
                h = 1e-7 * max(abs(args[i]), 1e-3)
                up, dn = args.copy(), args.copy()
                up[i] += h
                dn[i] -= h
                fd = (term_basis(kind.code, *up, tf, wc) - term_basis(kind.code, *dn, tf, wc)) / (
                    2 * h)
                assert got[1 + i] == pytest.approx(fd, rel=1e-5, abs=1e-6), (
                    f"{kind.name}: partial {i} is {got[1 + i]}, central differences {fd}")


@pytest.mark.parametrize("config", ["pendulum", "system"])
def test_a_measured_spring_table_is_differentiated_through_its_interpolant(config):
    """The spring as a measured table (PCHIP): the columns the spring moves, with a cubic
    term and a backlash on it."""
    from model.core.spring import SpringCurve

    ang = np.radians([0.0, 5.0, 12.0, 20.0, 30.0, 45.0])
    table = SpringCurve("table", tuple(ang), tuple(37.0 * np.sin(ang) * (1 + 0.1 * ang)))
    ps = default_params(config).replace(spring=table, effects=[
        Effect("spring_stiffness", "pendulum", {"k_3": 8.0}),
        Effect("backlash", "pendulum", {"delta": 0.002})])
    names = ["k_backlash", "theta_s", "N_2", "spring_stiffness:pendulum:k_3",
             "backlash:pendulum:delta", "b_rel"]
    _check(ps, names, seed=6)


@pytest.mark.parametrize("config", ["swing", "pendulum", "system"])
def test_sensor_offset_and_lag_columns_match_central_differences(config):
    """The input offsets and velocity lags alone (with an input gain beside the offset, whose
    derivative sees it), and the stride applied after the lag's filter (stride 1 and 13)."""
    from model.core.effects import locations_in

    locs = locations_in(config)
    effects = [Effect("input_offset", loc, {"b_0": 0.05 if loc == "tau_gen" else 0.3})
               for loc in ("tau_swing", "tau_gen") if loc in locs]
    effects += [Effect("velocity_lag", loc, {"tau_v": 0.0015 if loc == "swing" else 0.0025})
                for loc in ("swing", "pendulum") if loc in locs]
    gain = "tau_gen" if config == "pendulum" else "tau_swing"
    ps = default_params(config).replace(effects=[*effects, Effect("input_gain", gain,
                                                                  {"g": -0.04})])
    names = [qualified(e.name, e.location, p) for e in ps.effects for p in e.params]
    names += [n for n in ("b_1", "b_rel", "J_2", "J_tot", "mu_1") if n in ps.names]
    _check(ps, names, seed=7, stride=1)
    _check(ps, names, seed=8, stride=13)


def test_a_velocity_lag_column_at_zero_is_the_derivative_from_above():
    """tau_v = 0 (the effect absent) has a non-zero derivative, -(v[k] - v[k-1])/dt: the
    screen's step from zero sees a lag shorter than a sample to first order."""
    ps = default_params("pendulum").replace(
        effects=[Effect("velocity_lag", "pendulum", {"tau_v": 0.0})])
    name = "velocity_lag:pendulum:tau_v"
    U_sw, U_gen = _inputs("pendulum", 2, 9)
    X0 = _x0("pendulum", 2, 9)
    out, sens, status = simulate_sens_batch("pendulum", ps, [name], tau_swing=U_sw,
                                            tau_gen=U_gen, dt=DT, x0=X0)
    assert (status < 0).all()
    col = sens[..., 0]
    assert not col[:, :, :3].any()  # only the lagged velocity moves
    np.testing.assert_allclose(col[:, 1:, 3], -np.diff(out[:, :, 3], axis=1) / DT, rtol=1e-12,
                               atol=1e-9)
    h = 1e-7
    up = simulate_batch("pendulum", ps.replace(**{name: h}), tau_swing=U_sw, tau_gen=U_gen,
                        dt=DT, x0=X0)[0]
    fwd = (up - out) / h
    assert np.abs(fwd - col).max() < 1e-3 * np.abs(col).max()
