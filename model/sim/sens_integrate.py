"""Compiled forward sensitivities of the RK4 integrator (issue 36).

Alongside the state, :func:`integrate_sens` carries S = dx/dp (4 x nc, global state) for nc
sensitivity columns, propagated through the same discretisation: each RK4 stage evaluates
the right-hand side f and its Jacobians (:func:`model.core.jacobian.rhs_jacobian`) at the
stage state y = x + c h k, and the stage's sensitivity increment is
K = f_x (S + c h K_prev) + f_p + f_u du/dp, summed with the RK4 weights. For an explicit
Runge-Kutta method this is exactly the derivative of the discrete map (differentiating the
stages gives the same recursion), so the Jacobian is that of the very numbers the
integrator produces, not of the continuous ODE. Inputs are held over each sample interval as
in :mod:`model.sim.integrate`; an input's derivative with respect to a column (an input
delay, an input gain) is a held series too (``du_sw``, ``du_gen``, columns given by
``in_map``).

The non-smooth parts are differentiated as the integrator evaluates them: the backlash dead
zone piecewise (zero inside it), tanh rounded to +-1 beyond |omega/omega_c| = 20 with a zero
derivative, and an input delay through the linear interpolation
:func:`model.sim.simulate.delayed_input` applies (the derivative from above at a whole
number of samples). Nonlinear variant only; no PTO law.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..core.jacobian import rhs_jacobian

__all__ = ["integrate_sens", "integrate_sens_batch"]

SWING, PENDULUM = 0, 1


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _write(out, sens, j, x1, x2, w1, w2, S, c0, nc, states):
    """Row ``j`` of the outputs (measured layout) and of columns c0.. of the sensitivities."""
    if states:
        out[j, 0] = x1
        out[j, 1] = x2 - x1
        out[j, 2] = w1
        out[j, 3] = w2 - w1
    for c in range(nc):
        sens[j, 0, c0 + c] = S[0, c]
        sens[j, 1, c0 + c] = S[1, c] - S[0, c]
        sens[j, 2, c0 + c] = S[2, c]
        sens[j, 3, c0 + c] = S[3, c] - S[2, c]


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _stage_sens(model, A, B, Fu, Sy, K, Ss, wgt, dus, dug, nc):
    """One stage's sensitivity increment K (4 x nc) from the Jacobians, added to the
    weighted sum ``Ss``; ``dus``/``dug`` the inputs' derivatives per column."""
    for c in range(nc):
        s0, s1, s2, s3 = Sy[0, c], Sy[1, c], Sy[2, c], Sy[3, c]
        ku = dus[c]
        kg = dug[c]
        k2 = A[0, 0] * s0 + A[0, 1] * s1 + A[0, 2] * s2 + A[0, 3] * s3 + B[0, c] + (
            Fu[0, 0] * ku + Fu[0, 1] * kg)
        k3 = A[1, 0] * s0 + A[1, 1] * s1 + A[1, 2] * s2 + A[1, 3] * s3 + B[1, c] + (
            Fu[1, 0] * ku + Fu[1, 1] * kg)
        if model == SWING:
            k0, k1 = s2, s2
        elif model == PENDULUM:
            k0, k1, k2 = 0.0, s3, 0.0
        else:
            k0, k1 = s2, s3
        K[0, c], K[1, c], K[2, c], K[3, c] = k0, k1, k2, k3
        Ss[0, c] += wgt * k0
        Ss[1, c] += wgt * k1
        Ss[2, c] += wgt * k2
        Ss[3, c] += wgt * k3


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _input_d(du, k, in_map, c0, nc, row):
    for c in range(nc):
        m = in_map[c0 + c]
        row[c] = du[k, m] if m >= 0 else 0.0


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def integrate_sens(model, p, kind, knots, coefs, u_sw, u_gen, du_sw, du_gen, in_map, dt,
                   substeps, x0, S0, cols, c0, c1, nterms, tf0, tfr, stride, states, out,
                   sens):
    """Integrate one run with the sensitivities of columns ``c0:c1`` of ``cols``.

    ``cols[c]``: the parameter slot column c differentiates (-1: none the core reads; the
    column then moves only through ``S0`` and the inputs). ``S0[4, nc]``: dx0/dp (global).
    ``du_sw``/``du_gen`` (n, ni): input derivatives, column c's in ``in_map[c]`` (-1: none).
    Every ``stride``-th sample is written to ``out`` (measured layout; only if ``states``)
    and ``sens[:, :, c0:c1]``. ``nterms`` > 0: with the extra-torque terms, t_frac = tf0 +
    tfr x sample. Returns -1, or the first non-finite sample.
    """
    n = u_sw.shape[0]
    nc = c1 - c0
    h = dt / substeps
    sub = cols[c0:c1]
    S = np.empty((4, nc))
    for r in range(4):
        for c in range(nc):
            S[r, c] = S0[r, c0 + c]
    Sy = np.empty((4, nc))
    K = np.zeros((4, nc))
    Ss = np.empty((4, nc))
    A = np.zeros((2, 4))
    B = np.zeros((2, nc))
    Fu = np.zeros((2, 2))
    bvals = np.zeros(4)
    E = np.zeros((2, 7))
    dus = np.zeros(nc)
    dug = np.zeros(nc)
    x1, x2, w1, w2 = x0[0], x0[1], x0[2], x0[3]
    _write(out, sens, 0, x1, x2, w1, w2, S, c0, nc, states)
    for k in range(n - 1):
        us = u_sw[k]
        ug = u_gen[k]
        _input_d(du_sw, k, in_map, c0, nc, dus)
        _input_d(du_gen, k, in_map, c0, nc, dug)
        for s in range(substeps):
            da = db = dc = dd = 0.0
            sa = sb = sc = sd = 0.0
            Ss[:, :] = 0.0
            for stage in range(4):
                if stage == 0:
                    c = 0.0
                    wgt = 1.0
                elif stage == 3:
                    c = 1.0
                    wgt = 1.0
                else:
                    c = 0.5
                    wgt = 2.0
                ch = c * h
                for r in range(4):
                    for j in range(nc):
                        Sy[r, j] = S[r, j] + ch * K[r, j]
                tf = tf0 + (k + (s + c) / substeps) * tfr
                da, db, dc, dd = rhs_jacobian(model, x1 + ch * da, x2 + ch * db,
                                              w1 + ch * dc, w2 + ch * dd, us, ug, tf, p,
                                              kind, knots, coefs, sub, nterms, A, B, Fu,
                                              bvals, E)
                _stage_sens(model, A, B, Fu, Sy, K, Ss, wgt, dus, dug, nc)
                sa += wgt * da
                sb += wgt * db
                sc += wgt * dc
                sd += wgt * dd
            h6 = h / 6.0
            x1 += h6 * sa
            x2 += h6 * sb
            w1 += h6 * sc
            w2 += h6 * sd
            for r in range(4):
                for j in range(nc):
                    S[r, j] += h6 * Ss[r, j]
        if not math.isfinite(x1 + x2 + w1 + w2):
            return k + 1
        if (k + 1) % stride == 0:
            _write(out, sens, (k + 1) // stride, x1, x2, w1, w2, S, c0, nc, states)
    return -1


@njit(cache=True, parallel=True, error_model="numpy", fastmath={"contract"})
def integrate_sens_batch(model, p, kind, knots, coefs, U_sw, U_gen, dU_sw, dU_gen, in_map,
                         row_of, dt, substeps, X0, S0, cols, jobs, nterms, TF, stride, out,
                         sens, status):
    """Many runs of :func:`integrate_sens` with one parameter vector, in parallel.

    Job i integrates run ``jobs[i, 0]`` (input row ``row_of[run]``, start ``X0[run]``,
    ``S0[run]``, t_frac ``TF[run]``) for columns ``jobs[i, 1]:jobs[i, 2]``, so that the
    columns of a few long runs spread over the cores; the job of a run's first columns
    writes its states. ``status[i]``: as :func:`integrate_sens`'s.
    """
    m = jobs.shape[0]
    for i in prange(m):
        r = jobs[i, 0]
        row = row_of[r]
        status[i] = integrate_sens(model, p, kind, knots, coefs, U_sw[row], U_gen[row],
                                   dU_sw[row], dU_gen[row], in_map, dt, substeps, X0[r],
                                   S0[r], cols, jobs[i, 1], jobs[i, 2], nterms, TF[r, 0],
                                   TF[r, 1], stride, jobs[i, 1] == 0, out[r], sens[r])
