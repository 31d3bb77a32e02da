"""Zero-input equilibrium and total energy of a state (docs/model.md).

Energy (J) of the nonlinear model:
    kinetic   T = 1/2 m11 w1^2 + m12 w1 w2 + 1/2 m22 w2^2   (1-DOF: 1/2 J w^2)
    gravity   V_g = -m_1 g (L_y cos th1 + L_x sin th1) - m_2 g (a cos th1 - r_x sin th1)
                    + m_2 g r_2 cos th2
    spring    V_s = int_0^theta_mag k_eq(s) s ds      (plus the cogging potential, if any)
Its time derivative is the power of the inputs and of friction, so with zero input it never
increases, and without friction it is conserved.
"""

from __future__ import annotations

import math

import numpy as np

from ..core import layout as L
from ..core.configs import check_variant, config_code, variant_code
from ..core.dynamics import rhs
from ..core.errors import SimulationDiverged
from ..core.params import ParamSet
from ..core.spring import spring_force

__all__ = ["equilibrium", "total_energy", "to_global", "to_measured"]


def to_global(config: str, x) -> np.ndarray:
    """Measured-layout state (theta_swing, theta_rel, omega_swing, omega_rel) -> core state."""
    x = np.asarray(x, dtype=float)
    th1, thr, w1, wr = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
    if config == "swing":
        thr = np.zeros_like(thr)
        wr = np.zeros_like(wr)
    elif config == "pendulum":
        th1 = np.zeros_like(th1)
        w1 = np.zeros_like(w1)
    return np.stack([th1, th1 + thr, w1, w1 + wr], axis=-1)


def to_measured(x) -> np.ndarray:
    """Core state (theta_1, theta_2, omega_1, omega_2) -> measured layout."""
    x = np.asarray(x, dtype=float)
    return np.stack([x[..., 0], x[..., 1] - x[..., 0], x[..., 2], x[..., 3] - x[..., 2]], axis=-1)


def equilibrium(config: str, params: ParamSet, variant: str = "nonlinear") -> np.ndarray:
    """Zero-input, zero-velocity rest state nearest the upright, in measured layout (SI).

    Returns (theta_swing, theta_rel, 0, 0). Raises :class:`SimulationDiverged` when no
    rest state near the upright exists (e.g. gravity beats the spring).
    """
    check_variant(variant)
    p = params.vector()
    if config == "swing":
        th = math.atan2(p[L.LX], p[L.LY]) if variant == "nonlinear" else p[L.LX] / p[L.LY]
        return np.array([th, 0.0, 0.0, 0.0])
    from scipy.optimize import root  # imported here: slow to import, rarely needed

    model, var = config_code(config), variant_code(variant)
    kind, knots, coefs = params.spring.compiled()

    def accel(q):
        if config == "pendulum":
            x1, x2 = 0.0, q[0]
        else:
            x1, x2 = q[0], q[1]
        _, _, a1, a2 = rhs(model, var, x1, x2, 0.0, 0.0, 0.0, 0.0, p, kind, knots, coefs)
        return [a2] if config == "pendulum" else [a1, a2]

    if config == "pendulum":
        guess = [p[L.THS] / p[L.N2]]
    else:
        th1 = math.atan2(p[L.LX], p[L.LY])
        guess = [th1, th1]
    sol = root(accel, guess, method="hybr", tol=1e-14)
    res = np.max(np.abs(accel(sol.x)))
    if not sol.success and res > 1e-9:
        # a flat or kinked potential (a backlash dead zone): let a heavily damped copy of
        # the rig settle, then polish the rest state from there
        guess = _settle(config, params, variant, guess)
        sol = root(accel, guess, method="hybr", tol=1e-14)
        res = np.max(np.abs(accel(sol.x)))
    if not sol.success and res > 1e-9:
        raise SimulationDiverged(
            f"no zero-input rest state found for config {config!r} ({variant}): {sol.message}",
            t=0.0, index=0)
    if config == "pendulum":
        return np.array([0.0, float(sol.x[0]), 0.0, 0.0])
    return np.array([float(sol.x[0]), float(sol.x[1] - sol.x[0]), 0.0, 0.0])


def _settle(config, params, variant, guess):
    """Where a heavily damped copy of the rig comes to rest from ``guess`` after 30 s.

    Integrates directly (not through simulate(), whose default start is this module's
    equilibrium): zero inputs, 1 ms steps, measured layout out.
    """
    from .integrate import integrate

    damped = params.replace(
        bounds={n: (0.0, 1e3) for n in params.names if n.startswith("b_")},
        **{n: max(params[n], 1.0) * 20.0 for n in params.names if n.startswith("b_")})
    x0 = [0.0, guess[0], 0.0, 0.0] if config == "pendulum" else [guess[0], guess[1] - guess[0],
                                                                  0.0, 0.0]
    n = 30_000
    kind, knots, coefs = damped.spring.compiled()
    out = np.empty((n, 4))
    zeros = np.zeros(n)
    status = integrate(config_code(config), variant_code(variant), damped.vector(), kind, knots,
                       coefs, zeros, zeros, 1e-3, 1, np.ascontiguousarray(to_global(config, x0)),
                       out)
    if status >= 0:
        raise SimulationDiverged(f"{config} ({variant}): the damped settling run diverged",
                                 t=1e-3 * status, index=int(status))
    if config == "pendulum":
        return [out[-1, 1]]
    return [out[-1, 0], out[-1, 0] + out[-1, 1]]


def _spring_potential(theta_mag, params: ParamSet) -> np.ndarray:
    """V_s = int_0^theta_mag S(s) ds by 48-point Gauss-Legendre per state."""
    v = params.vector()
    thm = np.asarray(theta_mag, dtype=float)
    xg, wg = np.polynomial.legendre.leggauss(48)
    s = 0.5 * (xg + 1.0)  # nodes on [0, 1]
    pts = thm[..., None] * s
    f = spring_force(pts, params.spring, v[L.TPEAK], v[L.KB], v[L.DELTA], v[L.K3])
    return 0.5 * thm * np.sum(wg * f, axis=-1)


def total_energy(config: str, params: ParamSet, state) -> np.ndarray:
    """Total energy (J) of nonlinear-model states given in measured layout (..., 4)."""
    p = params.vector()
    x = to_global(config, state)
    th1, th2, w1, w2 = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
    g = p[L.G]
    if config == "swing":
        kin = 0.5 * p[L.J1] * w1**2
        return kin - p[L.M1] * g * (p[L.LY] * np.cos(th1) + p[L.LX] * np.sin(th1))
    phi = th2 - th1
    thm = p[L.N2] * phi - p[L.THS]
    vs = _spring_potential(thm, params)
    if p[L.COG_A] != 0.0:
        vs = vs - p[L.COG_A] / p[L.COG_N] * np.cos(p[L.COG_N] * phi)
    m2, r2 = p[L.M2], p[L.R2]
    if config == "pendulum":
        return 0.5 * p[L.J2] * w2**2 + m2 * g * r2 * np.cos(th2) + vs
    a = p[L.LY] - p[L.RY]
    rx = p[L.RX]
    m11 = p[L.J1] + m2 * (a * a + rx * rx)
    m12 = -m2 * r2 * (a * np.cos(phi) + rx * np.sin(phi))
    kin = 0.5 * m11 * w1**2 + m12 * w1 * w2 + 0.5 * p[L.J2] * w2**2
    vg = (-p[L.M1] * g * (p[L.LY] * np.cos(th1) + p[L.LX] * np.sin(th1))
          - m2 * g * (a * np.cos(th1) - rx * np.sin(th1)) + m2 * g * r2 * np.cos(th2))
    return kin + vg + vs
