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

from ..core.dynamics import rhs
from ..core.jacobian import mass_partials, param_column, rhs_jacobian
from .integrate import _as_tuple

__all__ = ["integrate_sens", "integrate_sens_batch"]

SWING, PENDULUM = 0, 1
NONLINEAR = 0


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
def _stage_sens(model, A, Fu, dq, mass, acc, sub, Sy, S, Ss, Bs, Du, wgt, cnext, nc):
    """One stage's sensitivity increment K (4 x nc): K = f_x Sy + f_p + f_u du, added to the
    weighted sum ``Ss``; ``Sy`` becomes the next stage's S + c_next h K. ``dq`` = (G1, G2,
    GM, GM11, GM22), the dense slot partials of :func:`model.core.jacobian.rhs_jacobian`;
    ``Du`` (2, nc) the inputs' derivatives, ``Bs`` (2, nc) scratch."""
    G1, G2, GM, GM11, GM22 = dq
    a1, a2 = acc
    for c in range(nc):  # the parameter partials, gathered by slot
        Bs[0, c], Bs[1, c] = param_column(sub[c], G1, G2, GM, GM11, GM22, mass, a1, a2)
    if model == SWING:
        _rows_swing(A, Fu, Sy, S, Ss, Bs, Du, wgt, cnext, nc)
    elif model == PENDULUM:
        _rows_pendulum(A, Fu, Sy, S, Ss, Bs, Du, wgt, cnext, nc)
    else:
        _rows_system(A, Fu, Sy, S, Ss, Bs, Du, wgt, cnext, nc)


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _rows_system(A, Fu, Sy, S, Ss, Bs, Du, wgt, cnext, nc):
    a00, a01, a02, a03 = A[0, 0], A[0, 1], A[0, 2], A[0, 3]
    a10, a11, a12, a13 = A[1, 0], A[1, 1], A[1, 2], A[1, 3]
    f00, f01, f10, f11 = Fu[0, 0], Fu[0, 1], Fu[1, 0], Fu[1, 1]
    for c in range(nc):
        s0, s1, s2, s3 = Sy[0, c], Sy[1, c], Sy[2, c], Sy[3, c]
        du, dg = Du[0, c], Du[1, c]
        k2 = (a00 * s0 + a01 * s1) + (a02 * s2 + a03 * s3) + Bs[0, c] + (f00 * du + f01 * dg)
        k3 = (a10 * s0 + a11 * s1) + (a12 * s2 + a13 * s3) + Bs[1, c] + (f10 * du + f11 * dg)
        Ss[0, c] += wgt * s2
        Ss[1, c] += wgt * s3
        Ss[2, c] += wgt * k2
        Ss[3, c] += wgt * k3
        Sy[0, c] = S[0, c] + cnext * s2
        Sy[1, c] = S[1, c] + cnext * s3
        Sy[2, c] = S[2, c] + cnext * k2
        Sy[3, c] = S[3, c] + cnext * k3


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _rows_swing(A, Fu, Sy, S, Ss, Bs, Du, wgt, cnext, nc):
    a00, a02, f00, f01 = A[0, 0], A[0, 2], Fu[0, 0], Fu[0, 1]
    for c in range(nc):
        s0, s2 = Sy[0, c], Sy[2, c]
        k2 = a00 * s0 + a02 * s2 + Bs[0, c] + (f00 * Du[0, c] + f01 * Du[1, c])
        Ss[0, c] += wgt * s2
        Ss[2, c] += wgt * k2
        Sy[0, c] = S[0, c] + cnext * s2
        Sy[2, c] = S[2, c] + cnext * k2
        # the locked pendulum: theta_2, omega_2 move as theta_1, omega_1
        Ss[1, c], Ss[3, c], Sy[1, c], Sy[3, c] = Ss[0, c], Ss[2, c], Sy[0, c], Sy[2, c]


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _rows_pendulum(A, Fu, Sy, S, Ss, Bs, Du, wgt, cnext, nc):
    a11, a13, f10, f11 = A[1, 1], A[1, 3], Fu[1, 0], Fu[1, 1]
    for c in range(nc):
        s1, s3 = Sy[1, c], Sy[3, c]
        k3 = a11 * s1 + a13 * s3 + Bs[1, c] + (f10 * Du[0, c] + f11 * Du[1, c])
        Ss[1, c] += wgt * s3
        Ss[3, c] += wgt * k3
        Sy[1, c] = S[1, c] + cnext * s3
        Sy[3, c] = S[3, c] + cnext * k3


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _input_d(du_sw, du_gen, k, in_map, c0, nc, Du):
    for c in range(nc):
        m = in_map[c0 + c]
        if m >= 0:
            Du[0, c] = du_sw[k, m]
            Du[1, c] = du_gen[k, m]


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _step_sens(S, Sy, Ss, h6, nc):
    """S += h/6 x the weighted stage sum; the next step's first stage starts from S."""
    for r in range(4):
        for c in range(nc):
            S[r, c] += h6 * Ss[r, c]
            Sy[r, c] = S[r, c]
            Ss[r, c] = 0.0


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def integrate_sens(model, p, kind, knots, coefs, u_sw, u_gen, du_sw, du_gen, in_map, dt,
                   substeps, x0, S0, cols, c0, c1, nterms, tf0, tfr, stride, states, out,
                   sens):
    """Integrate one run with the sensitivities of columns ``c0:c1`` of ``cols``.

    ``cols[c]``: the parameter slot column c differentiates (a slot the core does not read,
    a sensor-side one, moves only through ``S0`` and the inputs). ``S0[4, nc]``: dx0/dp
    (global). ``du_sw``/``du_gen`` (n, ni): input derivatives, column c's in ``in_map[c]``
    (-1: none). Every ``stride``-th sample is written to ``out`` (measured layout; only if
    ``states``) and ``sens[:, :, c0:c1]``. ``nterms`` > 0: with the first ``nterms``
    extra-torque terms, t_frac = tf0 + tfr x sample. Returns -1, or the first non-finite
    sample.
    """
    q = _as_tuple(p)
    n = u_sw.shape[0]
    nc = c1 - c0
    h = dt / substeps
    sub = cols[c0:c1]
    S = np.empty((4, nc))
    for r in range(4):
        for c in range(nc):
            S[r, c] = S0[r, c0 + c]
    Sy = S.copy()
    Ss = np.zeros((4, nc))
    A = np.zeros((2, 4))
    Fu = np.zeros((2, 2))
    npar = p.shape[0]
    dq = (np.zeros(npar), np.zeros(npar), np.zeros(npar), np.zeros(npar), np.zeros(npar))
    mass_partials(model, q, dq[3], dq[4])
    bvals = np.zeros(4)
    E = np.zeros((2, 7))
    Du = np.zeros((2, nc))
    Bs = np.zeros((2, nc))
    has_in = False
    for c in range(nc):
        has_in = has_in or in_map[c0 + c] >= 0
    x1, x2, w1, w2 = x0[0], x0[1], x0[2], x0[3]
    _write(out, sens, 0, x1, x2, w1, w2, S, c0, nc, states)
    for k in range(n - 1):
        us = u_sw[k]
        ug = u_gen[k]
        if has_in:
            _input_d(du_sw, du_gen, k, in_map, c0, nc, Du)
        for s in range(substeps):
            da = db = dc = dd = 0.0
            sa = sb = sc = sd = 0.0
            for stage in range(4):
                if stage == 0:
                    c, wgt, cnext = 0.0, 1.0, 0.5
                elif stage == 3:
                    c, wgt, cnext = 1.0, 1.0, 0.0
                else:
                    c, wgt = 0.5, 2.0
                    cnext = 0.5 if stage == 1 else 1.0
                ch = c * h
                tf = tf0 + (k + (s + c) / substeps) * tfr
                y1, y2, v1, v2 = x1 + ch * da, x2 + ch * db, w1 + ch * dc, w2 + ch * dd
                ja, jb, jc, jd, mass = rhs_jacobian(
                    model, y1, y2, v1, v2, us, ug, tf, q, p, kind, knots, coefs, nterms, A, Fu,
                    dq[0], dq[1], dq[2], bvals, E)
                if nterms > 0:
                    da, db, dc, dd = ja, jb, jc, jd
                else:
                    # the state's own chain through the integrator's right-hand side: the
                    # stages' latency is that of the plain simulation, the derivatives
                    # are work beside it
                    da, db, dc, dd = rhs(model, NONLINEAR, y1, y2, v1, v2, us, ug, q, kind,
                                         knots, coefs)
                _stage_sens(model, A, Fu, dq, mass, (jc, jd), sub, Sy, S, Ss, Bs, Du, wgt,
                            cnext * h, nc)
                sa += wgt * da
                sb += wgt * db
                sc += wgt * dc
                sd += wgt * dd
            h6 = h / 6.0
            x1 += h6 * sa
            x2 += h6 * sb
            w1 += h6 * sc
            w2 += h6 * sd
            _step_sens(S, Sy, Ss, h6, nc)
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
