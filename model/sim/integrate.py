"""Compiled fixed-step RK4 integration with zero-order-hold inputs (docs/model.md).

Sample k's input is held over [t_k, t_k+1); each interval is split into ``substeps`` RK4
steps; states are written at the sample times. Outputs are the measured channels
(theta_swing, theta_rel, omega_swing, omega_rel). Input delays (effect catalogue) are
applied to the input arrays before integration (:func:`model.sim.simulate.delayed_input`).

A power take-off law closed around the model is part of the parameter vector, like the
effects (slots ``PTO_C``, ``PTO_K``, ``PTO_TH`` of :mod:`model.core.layout`):
:func:`integrate_closed_loop` evaluates the generator torque as
:func:`model.core.dynamics.pto_torque` of the stage state at every RK stage, the held
``u_gen`` being the external part. :func:`integrate` (every ordinary simulation) never reads
the slots and uses the held input as it is. Both run the one stage loop, :func:`_stage_loop`.

Performance note: the right-hand side is inlined at one call site (the stage loop). A
non-inlined call that passes arrays pays reference counting on every evaluation, which made
the first version five times slower.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..core.dynamics import extra_torques, pto_torque, rhs
from ..core.layout import N1, NP_CORE, TF0, TFR

__all__ = ["integrate", "integrate_closed_loop", "integrate_batch", "integrate_extra",
           "integrate_batch_extra"]


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _as_tuple(p):
    # the compiled core reads the first NP_CORE slots; slots after them (sensor-side
    # effects) are applied around the integrator. numba caches this constant with the
    # code and refreshes the cache only when this file changes, so the check is on the
    # core slots, which never move, not on the vector's full length.
    assert p.shape[0] >= NP_CORE
    return (
        p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7],
        p[8], p[9], p[10], p[11], p[12], p[13], p[14], p[15],
        p[16], p[17], p[18], p[19], p[20], p[21], p[22], p[23],
        p[24], p[25], p[26], p[27], p[28], p[29], p[30], p[31],
        p[32], p[33], p[34], p[35],
    )


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def integrate(model, variant, p, kind, knots, coefs, u_sw, u_gen, dt, substeps, x0, out):
    """Integrate one run of configuration code ``model`` and variant code ``variant``.

    Writes ``out[n, 4]`` (measured layout); returns -1, or the first non-finite sample
    (rows from there are NaN). The PTO slots of ``p`` are not read: see
    :func:`integrate_closed_loop`.
    """
    # the parameters as a tuple of scalars: they stay in registers, whereas array loads
    # are repeated after every store to ``out`` (the compiler cannot rule out aliasing)
    q = _as_tuple(p)
    return _march_open(model, variant, p, q, kind, knots, coefs, u_sw, u_gen, dt, substeps, x0,
                       out)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def integrate_closed_loop(model, variant, p, kind, knots, coefs, u_sw, u_gen, dt, substeps, x0,
                          out):
    """:func:`integrate` with the PTO law of ``p``'s slots closed around the model.

    A separate entry (the same stage loop) so that ordinary simulations never compile the
    closed-loop copy: each copy inlines the whole right-hand side, and compiling both into
    one entry made the first run's compilation four times longer.
    """
    q = _as_tuple(p)
    return _march_closed(model, variant, p, q, kind, knots, coefs, u_sw, u_gen, dt, substeps,
                         x0, out)


def _stage_loop(closed: bool, extra: bool = False):
    """The one RK4 stage loop, built open-loop (``closed`` False) or with the PTO law closed,
    and with the extra-torque terms (``extra``; beyond the catalogue) or without.

    ``closed`` and ``extra`` are closure constants, which the compiler freezes and prunes on:
    the open-loop copy compiles only the open branch (as a loop argument, both branches were
    compiled into every entry, which doubled the first run's compilation).
    """

    @njit(inline="always", error_model="numpy", fastmath={"contract"})
    def march(model, variant, p, q, kind, knots, coefs, u_sw, u_gen, dt, substeps, x0, out):
        """The RK4 stage loop of :func:`integrate` (``p`` the parameter array, ``q`` the same as
        a tuple).

        The open-loop copy compiles exactly as if the PTO did not exist (the held generator
        input stays loop-invariant: every ordinary simulation is bitwise what it was). The
        closed-loop copy reads the parameters from the array, as the separate PTO integrator
        this replaces did: the compiler then contracts the same multiply-adds, and PTO runs
        keep their last bits too.
        """
        n = out.shape[0]
        h = dt / substeps
        x1, x2, w1, w2 = x0[0], x0[1], x0[2], x0[3]
        tf0 = p[TF0] if extra else 0.0
        tfr = p[TFR] if extra else 0.0
        out[0, 0] = x1
        out[0, 1] = x2 - x1
        out[0, 2] = w1
        out[0, 3] = w2 - w1
        for k in range(n - 1):
            us = u_sw[k]
            ug = u_gen[k]
            for s in range(substeps):
                da = db = dc = dd = 0.0
                sa = sb = sc = sd = 0.0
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
                    y1 = x1 + ch * da
                    y2 = x2 + ch * db
                    v1 = w1 + ch * dc
                    v2 = w2 + ch * dd
                    if closed:
                        tg = pto_torque(ug, y1, y2, v1, v2, q)
                        da, db, dc, dd = rhs(model, variant, y1, y2, v1, v2, us, tg, p, kind,
                                             knots, coefs)
                    elif extra:
                        # the terms' torques enter as input torques: the swing input acts on
                        # the swing joint, N_1 x the generator input on the relative joint
                        tf = tf0 + (k + (s + c) / substeps) * tfr
                        e1, e2 = extra_torques(model, y1, y2, v1, v2, us, ug, tf, p, kind,
                                               knots, coefs)
                        da, db, dc, dd = rhs(model, variant, y1, y2, v1, v2, us + e1,
                                             ug + e2 / q[N1], q, kind, knots, coefs)
                    else:
                        da, db, dc, dd = rhs(model, variant, y1, y2, v1, v2, us, ug, q, kind,
                                             knots, coefs)
                    sa += wgt * da
                    sb += wgt * db
                    sc += wgt * dc
                    sd += wgt * dd
                h6 = h / 6.0
                x1 += h6 * sa
                x2 += h6 * sb
                w1 += h6 * sc
                w2 += h6 * sd
            if not math.isfinite(x1 + x2 + w1 + w2):  # NaN and inf propagate through the sum
                for j in range(k + 1, n):
                    for c in range(4):
                        out[j, c] = np.nan
                return k + 1
            out[k + 1, 0] = x1
            out[k + 1, 1] = x2 - x1
            out[k + 1, 2] = w1
            out[k + 1, 3] = w2 - w1
        return -1

    return march


_march_open = _stage_loop(False)
_march_closed = _stage_loop(True)
_march_extra = _stage_loop(False, True)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def integrate_extra(model, variant, p, kind, knots, coefs, u_sw, u_gen, dt, substeps, x0, out):
    """:func:`integrate` with the extra-torque terms of ``p``'s term slots added (t_frac from
    slots ``TF0`` and ``TFR``). A separate entry, as :func:`integrate_closed_loop`, so that
    ordinary simulations never compile it."""
    q = _as_tuple(p)
    return _march_extra(model, variant, p, q, kind, knots, coefs, u_sw, u_gen, dt, substeps,
                        x0, out)


@njit(cache=True, parallel=True, error_model="numpy", fastmath={"contract"})
def integrate_batch_extra(model, variant, P, kind, knots, coefs, U_sw, U_gen, in_idx, dt,
                          substeps, X0, out, status):
    """:func:`integrate_batch` with each run's extra-torque terms."""
    m = P.shape[0]
    for i in prange(m):
        r = in_idx[i]
        status[i] = integrate_extra(model, variant, P[i], kind, knots, coefs, U_sw[r],
                                    U_gen[r], dt, substeps, X0[i], out[i])


@njit(cache=True, parallel=True, error_model="numpy", fastmath={"contract"})
def integrate_batch(model, variant, P, kind, knots, coefs, U_sw, U_gen, in_idx, dt, substeps,
                    X0, out, status):
    """Run ``P.shape[0]`` independent integrations in parallel over all cores.

    Run i uses parameters ``P[i]``, inputs ``U_sw[in_idx[i]]``, ``U_gen[in_idx[i]]`` and
    initial state ``X0[i]``; writes ``out[i]`` and ``status[i]`` (see :func:`integrate`).
    """
    m = P.shape[0]
    for i in prange(m):
        r = in_idx[i]
        status[i] = integrate(model, variant, P[i], kind, knots, coefs, U_sw[r], U_gen[r],
                              dt, substeps, X0[i], out[i])
