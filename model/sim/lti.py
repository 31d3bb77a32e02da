"""Exact linearisation of the nonlinear model at its zero-input equilibrium (docs/model.md).

    x' = A x + B u,  y = C x + D u

State x = (theta_1, theta_2, omega_1, omega_2) deviations for ``system``, (theta, omega)
for the 1-DOF configurations; inputs u = the configuration's input torques (N m); outputs y
= its measured channels. Coulomb terms are dropped (their regularised slope mu/omega_c is
an artefact of the smoothing, not a physical damper). At rest the velocity-squared terms
and the derivative of M^-1 vanish, so A = [[0, I], [-M^-1 K, -M^-1 D]].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import layout as L
from ..core.configs import INPUTS, MEASURED, check_config
from .equilibrium import equilibrium
from ..core.params import ParamSet
from ..core.spring import spring_stiffness_slope

__all__ = ["LTIModel", "lti", "modes", "frequency_response"]


@dataclass(frozen=True)
class LTIModel:
    """State-space model of one configuration, with its operating point."""

    config: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    equilibrium: np.ndarray


def _spring_slope(p: np.ndarray, params: ParamSet, phi: float) -> float:
    """d tau_s / d theta_rel at theta_rel = phi (N m/rad); cogging included."""
    thm = p[L.N2] * phi - p[L.THS]
    dS = float(spring_stiffness_slope(thm, params.spring, p[L.TPEAK], p[L.KB], p[L.DELTA],
                                      p[L.K3]))
    slope = -p[L.N2] * p[L.N2] * dS
    if p[L.COG_A] != 0.0:
        slope -= p[L.COG_A] * p[L.COG_N] * np.cos(p[L.COG_N] * phi)
    return slope


def lti(config: str, params: ParamSet) -> LTIModel:
    """Jacobian linearisation of ``nonlinear`` at the zero-input equilibrium."""
    check_config(config)
    p = params.vector()
    eq = equilibrium(config, params, "nonlinear")
    g = p[L.G]
    if config == "swing":
        th = eq[0]
        k = p[L.M1] * g * (p[L.LY] * np.cos(th) + p[L.LX] * np.sin(th))
        J = p[L.J1]
        A = np.array([[0.0, 1.0], [-k / J, -p[L.B1] / J]])
        B = np.array([[0.0], [1.0 / J]])
        states: tuple[str, ...] = ("theta_swing", "omega_swing")
    elif config == "pendulum":
        th = eq[1]
        k = -(p[L.M2] * g * p[L.R2] * np.cos(th) + _spring_slope(p, params, th))
        J = p[L.J2]
        A = np.array([[0.0, 1.0], [-k / J, -p[L.BREL] / J]])
        B = np.array([[0.0], [p[L.N1] / J]])
        states = ("theta_rel", "omega_rel")
    else:
        th1 = eq[0]
        phi = eq[1]
        th2 = th1 + phi
        a = p[L.LY] - p[L.RY]
        m2, r2, rx = p[L.M2], p[L.R2], p[L.RX]
        m11 = p[L.J1] + m2 * (a * a + rx * rx)
        m12 = -m2 * r2 * (a * np.cos(phi) + rx * np.sin(phi))
        M = np.array([[m11, m12], [m12, p[L.J2]]])
        dg1 = (-p[L.M1] * g * (p[L.LY] * np.cos(th1) + p[L.LX] * np.sin(th1))
               - m2 * g * (a * np.cos(th1) - rx * np.sin(th1)))
        dg2 = m2 * g * r2 * np.cos(th2)
        ds = _spring_slope(p, params, phi)  # d(tau_s + cog)/d phi
        # dQ/dtheta: Q1 has -tau_s(phi), Q2 has +tau_s(phi), phi = theta_2 - theta_1
        dQ = np.array([[dg1 + ds, -ds], [-ds, dg2 + ds]])
        b1, br = p[L.B1], p[L.BREL]
        dQw = np.array([[-b1 - br, br], [br, -br]])
        Bu = np.array([[1.0, -p[L.N1]], [0.0, p[L.N1]]])
        Minv = np.linalg.inv(M)
        A = np.block([[np.zeros((2, 2)), np.eye(2)], [Minv @ dQ, Minv @ dQw]])
        B = np.vstack([np.zeros((2, 2)), Minv @ Bu])
        states = ("theta_1", "theta_2", "omega_1", "omega_2")
    outputs = MEASURED[config]
    if config == "system":
        C = np.array([[1.0, 0, 0, 0], [-1.0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, -1.0, 1.0]])
    else:
        C = np.eye(2)
    D = np.zeros((C.shape[0], B.shape[1]))
    return LTIModel(config, A, B, C, D, states, INPUTS[config], outputs, eq)


def modes(config: str, params: ParamSet) -> list[dict]:
    """Natural frequencies (Hz), damping ratios and eigenvalues of the LTI model.

    One entry per complex-conjugate pair (or per real eigenvalue), lowest frequency first.
    A real positive eigenvalue marks an unstable rest state (``stable`` False).
    """
    sys = lti(config, params)
    ev = np.linalg.eigvals(sys.A)
    out, used = [], np.zeros(ev.size, bool)
    for i, lam in enumerate(ev):
        if used[i]:
            continue
        used[i] = True
        if abs(lam.imag) > 1e-12:
            j = int(np.argmin(np.abs(ev - np.conj(lam)) + used * 1e300))
            used[j] = True
        wn = abs(lam)
        out.append({
            "natural_frequency_hz": wn / (2 * np.pi),
            "damped_frequency_hz": abs(lam.imag) / (2 * np.pi),
            "damping_ratio": (-lam.real / wn) if wn > 0 else 1.0,
            "eigenvalue": [float(lam.real), float(abs(lam.imag))],
            "oscillatory": bool(abs(lam.imag) > 1e-12),
            "stable": bool(lam.real < 0),
        })
    out.sort(key=lambda m: m["natural_frequency_hz"])
    return out


def frequency_response(config: str, params: ParamSet, frequencies_hz) -> dict:
    """H(j 2 pi f) = C (j w I - A)^-1 B + D from each input to each output.

    Returns {"frequency_hz", "inputs", "outputs", "H": complex (n_f, n_out, n_in)}; units
    rad/(N m) for angles, rad/s/(N m) for velocities.
    """
    sys = lti(config, params)
    f = np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
    n = sys.A.shape[0]
    H = np.empty((f.size, sys.C.shape[0], sys.B.shape[1]), dtype=complex)
    for i, fi in enumerate(f):
        H[i] = sys.C @ np.linalg.solve(2j * np.pi * fi * np.eye(n) - sys.A, sys.B) + sys.D
    return {"frequency_hz": f, "inputs": sys.inputs, "outputs": sys.outputs, "H": H}
