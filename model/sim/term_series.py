"""Extra-torque terms (:mod:`model.core.terms`) evaluated along a trajectory, vectorised.

The same compiled basis the integrator adds (:func:`model.core.dynamics.term_basis`), run
over the samples of a trajectory in measured layout: what a found force was along a trial
(for a report or a plot) and how large a term is on the data (the discovery's signature
steps). :func:`joint_responses` evaluates the model's own accelerations along a trajectory
and their response to a unit torque on each joint (the inverse dynamics of a residual).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..core.configs import config_code
from ..core.dynamics import extra_torques, joint_gravity, rhs, spring_tau, term_basis
from ..core.layout import N1, WC
from ..core.params import ParamSet
from ..core.terms import JOINTS, KINDS

__all__ = ["term_series", "force_series", "joint_responses"]


@njit(cache=True, error_model="numpy")
def _series(model, code, joint, X, u_sw, u_gen, tf, p, kind, knots, coefs, out):
    wc = p[WC]
    for i in range(X.shape[0]):
        x1 = X[i, 0]
        x2 = X[i, 0] + X[i, 1]
        w1 = X[i, 2]
        w2 = X[i, 2] + X[i, 3]
        g1, g2 = joint_gravity(model, x1, x2, p)
        ts = 0.0 if model == 0 else spring_tau(x2 - x1, p, kind, knots, coefs, True)
        if joint == 0:
            out[i] = term_basis(code, x1, w1, w2 - w1, ts, g1, u_sw[i], u_gen[i], tf[i], wc)
        else:
            out[i] = term_basis(code, x2 - x1, w2 - w1, w1, ts, g2, u_sw[i], u_gen[i], tf[i],
                                wc)


def _prepared(config: str, states, tau_swing, tau_gen):
    """(states, tau_swing, tau_gen, t_frac) as contiguous arrays: the locked joint's rows
    zeroed (the pendulum locked to the swing in ``swing``, the swing at zero in
    ``pendulum``), absent inputs zero, t_frac from 0 to 1 over the rows."""
    X = np.array(states, dtype=float, order="C")
    n = X.shape[0]
    if config == "swing":
        X[:, 1] = 0.0
        X[:, 3] = 0.0
    elif config == "pendulum":
        X[:, 0] = 0.0
        X[:, 2] = 0.0
    u_sw = np.zeros(n) if tau_swing is None else np.ascontiguousarray(tau_swing, dtype=float)
    u_gen = np.zeros(n) if tau_gen is None else np.ascontiguousarray(tau_gen, dtype=float)
    tf = np.linspace(0.0, 1.0, n) if n > 1 else np.zeros(n)
    return X, u_sw, u_gen, tf


def term_series(config: str, params: ParamSet, joint: str, kind: str, states, *,
                tau_swing=None, tau_gen=None) -> np.ndarray:
    """The basis of term ``kind`` on ``joint`` (coefficient 1) at each row of ``states``
    ((n, 4), measured layout, true coordinates), with the inputs the model saw (zeros if
    absent) and t_frac running from 0 to 1 over the rows."""
    X, u_sw, u_gen, tf = _prepared(config, states, tau_swing, tau_gen)
    kind_c, knots, coefs = params.spring.compiled()
    out = np.empty(X.shape[0])
    _series(config_code(config), KINDS[kind].code, JOINTS[joint], X, u_sw, u_gen, tf,
            params.vector(), kind_c, knots, coefs, out)
    return out


def force_series(config: str, params: ParamSet, states, *, tau_swing=None,
                 tau_gen=None) -> dict[str, np.ndarray]:
    """Joint -> the summed extra torque of ``params``' terms along ``states`` (N m)."""
    out: dict[str, np.ndarray] = {}
    for t in params.terms:
        s = t.coefficient * term_series(config, params, t.joint, t.kind, states,
                                        tau_swing=tau_swing, tau_gen=tau_gen)
        out[t.joint] = out.get(t.joint, 0.0) + s
    return out


@njit(cache=True, error_model="numpy")
def _responses(model, X, u_sw, u_gen, tf, p, kind, knots, coefs, out):
    n1 = p[N1]
    for i in range(X.shape[0]):
        x1 = X[i, 0]
        x2 = X[i, 0] + X[i, 1]
        w1 = X[i, 2]
        w2 = X[i, 2] + X[i, 3]
        # the terms' torques enter as the integrator adds them (model.sim.integrate)
        e1, e2 = extra_torques(model, x1, x2, w1, w2, u_sw[i], u_gen[i], tf[i], p, kind,
                               knots, coefs)
        us = u_sw[i] + e1
        ug = u_gen[i] + e2 / n1
        a = rhs(model, 0, x1, x2, w1, w2, us, ug, p, kind, knots, coefs)
        b = rhs(model, 0, x1, x2, w1, w2, us + 1.0, ug, p, kind, knots, coefs)
        c = rhs(model, 0, x1, x2, w1, w2, us, ug + 1.0 / n1, p, kind, knots, coefs)
        out[i, 0] = a[2]
        out[i, 1] = a[3]
        out[i, 2] = b[2] - a[2]
        out[i, 3] = b[3] - a[3]
        out[i, 4] = c[2] - a[2]
        out[i, 5] = c[3] - a[3]


def joint_responses(config: str, params: ParamSet, states, *, tau_swing=None,
                    tau_gen=None) -> np.ndarray:
    """(n, 6) along ``states`` (measured layout): the nonlinear model's global accelerations
    (swing, pendulum; rad/s^2; its terms included, t_frac 0 to 1 over the rows) and their
    changes for a unit torque on the swing joint and on the pendulum joint (the model is
    linear in its torques, so these are the columns of the inverse mass matrix in the
    joints' directions)."""
    X, u_sw, u_gen, tf = _prepared(config, states, tau_swing, tau_gen)
    kind_c, knots, coefs = params.spring.compiled()
    out = np.empty((X.shape[0], 6))
    _responses(config_code(config), X, u_sw, u_gen, tf, params.vector(), kind_c, knots, coefs,
               out)
    return out
