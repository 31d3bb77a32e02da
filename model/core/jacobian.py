"""The Jacobian of the nonlinear right-hand side in the state, the parameters and the inputs.

:func:`rhs_jacobian` evaluates, at one state, the accelerations of
:func:`model.core.dynamics.rhs` (nonlinear variant, extra-torque terms included) with

- ``A[2, 4]``: d(a_1, a_2)/d(theta_1, theta_2, omega_1, omega_2) (global state);
- ``B[2, nc]``: d(a_1, a_2)/d p[cols[c]] for each sensitivity column ``c`` whose slot the
  compiled core reads (the other columns, sensor-side slots read around the integrator,
  get zero here and enter through the inputs or the start state);
- ``Fu[2, 2]``: d(a_1, a_2)/d(tau_swing, tau_gen), the held inputs as the model sees them.

The accelerations come from the mass matrix M and the generalised torques Q, a = M^-1 Q,
so every derivative is d a = M^-1 (dQ - dM a). The pieces' partials are in
:mod:`model.core.tangent`. Slots of the parameter vector whose derivative is not written
here (the linear variant's k_avg, the PTO law) are not supported as columns:
:mod:`model.sim.sensitivity` leaves such parameters to finite differences.
"""

from __future__ import annotations

import math

from numba import njit

from .dynamics import joint_gravity
from .layout import (B1, BREL, CQ_PD, CQ_SW, COG_A, COG_N, DELTA, DMU_PD, DMU_SW, G, J1, J2,
                     K3, KB, LX, LY, M1, M2, MU1, MU2, N1, N2, R2, RX, RY, THS, TPEAK, VS_PD,
                     VS_SW, WC, XC, XJ, XT)
from .tangent import basis_d, friction_d, spring_d
from .trig import sincos

__all__ = ["rhs_jacobian"]

SWING, PENDULUM, SYSTEM = 0, 1, 2


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _terms_d(nterms, y1, y2, v1, v2, us, ug, tf, p, ts, g1, g2, bvals, E):
    """Sum the first ``nterms`` extra-torque terms' torques and partials per joint into ``E[2, 7]``: for each
    joint, (d/dth, d/dom, d/dother, d/dts, d/dtg, d/dus, d/dug) of its torque; writes each
    term's basis value into ``bvals``; returns (e1, e2)."""
    e1 = 0.0
    e2 = 0.0
    for j in range(2):
        for k in range(7):
            E[j, k] = 0.0
    wc = p[WC]
    for i in range(nterms):
        c = p[XC + i]
        code = int(p[XT + i])
        if p[XJ + i] == 0.0:
            j = 0
            v, a, b, o, s, g, u1, u2 = basis_d(code, y1, v1, v2 - v1, ts, g1, us, ug, tf, wc)
            e1 += c * v
        else:
            j = 1
            v, a, b, o, s, g, u1, u2 = basis_d(code, y2 - y1, v2 - v1, v1, ts, g2, us, ug, tf,
                                              wc)
            e2 += c * v
        bvals[i] = v
        E[j, 0] += c * a
        E[j, 1] += c * b
        E[j, 2] += c * o
        E[j, 3] += c * s
        E[j, 4] += c * g
        E[j, 5] += c * u1
        E[j, 6] += c * u2
    return e1, e2


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _solve2(m11, m12, m22, inv_det, r1, r2):
    return (m22 * r1 - m12 * r2) * inv_det, (m11 * r2 - m12 * r1) * inv_det


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _friction_col(s, f, sw):
    """d friction / d slot ``s`` of one joint's friction tuple ``f`` (sw: the swing's)."""
    if s == (B1 if sw else BREL):
        return f[2]
    if s == (MU1 if sw else MU2):
        return f[3]
    if s == (DMU_SW if sw else DMU_PD):
        return f[4]
    if s == (VS_SW if sw else VS_PD):
        return f[5]
    if s == (CQ_SW if sw else CQ_PD):
        return f[6]
    if s == WC:
        return f[7]
    return 0.0


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _spring_col(s, t):
    """d tau_s / d slot ``s`` from the spring tuple ``t`` of :func:`spring_d`."""
    if s == N2:
        return t[2]
    if s == THS:
        return t[3]
    if s == KB:
        return t[4]
    if s == TPEAK:
        return t[5]
    if s == K3:
        return t[6]
    if s == DELTA:
        return t[7]
    return 0.0


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _geometry_col(s, p, gm, g1, g2):
    """(dg1, dg2, dm11, dm12, dh) / d slot ``s`` in ``system``; ``gm`` = (s1, c1, s2, sp, cp,
    a, m12, h)."""
    s1, c1, s2, sp, cp, a, m12, h = gm
    g = p[G]
    m2 = p[M2]
    r2 = p[R2]
    rx = p[RX]
    if s == M1:
        return -g * (p[LY] * s1 - p[LX] * c1), 0.0, 0.0, 0.0, 0.0
    if s == LY:
        return -(p[M1] + m2) * g * s1, 0.0, 2.0 * m2 * a, -m2 * r2 * cp, m2 * r2 * sp
    if s == LX:
        return p[M1] * g * c1, 0.0, 0.0, 0.0, 0.0
    if s == RY:
        return m2 * g * s1, 0.0, -2.0 * m2 * a, m2 * r2 * cp, -m2 * r2 * sp
    if s == RX:
        return -m2 * g * c1, 0.0, 2.0 * m2 * rx, -m2 * r2 * sp, -m2 * r2 * cp
    if s == M2:
        return (-g * (a * s1 + rx * c1), g * r2 * s2, a * a + rx * rx, m12 / m2, h / m2)
    if s == R2:
        return 0.0, m2 * g * s2, 0.0, m12 / r2, h / r2
    if s == G:
        return g1 / g, g2 / g, 0.0, 0.0, 0.0
    return 0.0, 0.0, 0.0, 0.0, 0.0


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _system_cols(p, cols, B, ug, v1, v2, gm, f1, fr, tst, cog_d, bvals, E, M, acc):
    """B's columns in ``system`` (see :func:`rhs_jacobian`)."""
    m11, m12, m22, inv_det, g1, g2 = M
    a1, a2 = acc
    e1ts, e1tg, e2ts, e2tg = E[0, 3], E[0, 4], E[1, 3], E[1, 4]
    for c in range(cols.shape[0]):
        s = cols[c]
        dg1, dg2, dm11, dm12, dh = _geometry_col(s, p, gm, g1, g2)
        dm22 = 1.0 if s == J2 else 0.0
        if s == J1:
            dm11 = 1.0
        df1 = _friction_col(s, f1, True)
        dfr = _friction_col(s, fr, False)
        dts = _spring_col(s, tst)
        dcog = 0.0
        if s == COG_A or s == COG_N:
            dcog = cog_d[1] if s == COG_A else cog_d[2]
        dgen = ug if s == N1 else 0.0
        dq1 = (dg1 * (1.0 + e1tg) - e2tg * dg2 + df1 - dfr - dcog - dh * v2 * v2 - dgen
               - dts + (e1ts - e2ts) * dts)
        dq2 = dg2 * (1.0 + e2tg) + dfr + dcog + dh * v1 * v1 + dgen + dts * (1.0 + e2ts)
        if s >= XC and s < XC + 4:
            i = s - XC
            if p[XJ + i] == 0.0:
                dq1 += bvals[i]
            else:
                dq1 -= bvals[i]
                dq2 += bvals[i]
        r1 = dq1 - dm11 * a1 - dm12 * a2
        r2 = dq2 - dm12 * a1 - dm22 * a2
        B[0, c], B[1, c] = _solve2(m11, m12, m22, inv_det, r1, r2)


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _system_d(y1, y2, v1, v2, us, ug, tf, p, kind, knots, coefs, cols, nterms, A, B, Fu,
              bvals, E):
    g = p[G]
    phi = y2 - y1
    wr = v2 - v1
    a = p[LY] - p[RY]
    m2, r2, rx = p[M2], p[R2], p[RX]
    m11 = p[J1] + m2 * (a * a + rx * rx)
    m22 = p[J2]
    s1, c1 = sincos(y1)
    sp, cp = sincos(phi)
    s2 = s1 * cp + c1 * sp
    c2 = c1 * cp - s1 * sp
    m12 = -m2 * r2 * (a * cp + rx * sp)
    h = m2 * r2 * (a * sp - rx * cp)
    g1 = -p[M1] * g * (p[LY] * s1 - p[LX] * c1) - m2 * g * (a * s1 + rx * c1)
    g2 = m2 * g * r2 * s2
    dg1 = -p[M1] * g * (p[LY] * c1 + p[LX] * s1) - m2 * g * (a * c1 - rx * s1)
    dg2 = m2 * g * r2 * c2
    cog, cogd, cog_a, cog_n = 0.0, 0.0, 0.0, 0.0
    if p[COG_A] != 0.0 or p[COG_N] != 0.0:
        sn, cn = math.sin(p[COG_N] * phi), math.cos(p[COG_N] * phi)
        cog = -p[COG_A] * sn
        cogd = -p[COG_A] * p[COG_N] * cn
        cog_a, cog_n = -sn, -p[COG_A] * phi * cn
    f1 = friction_d(v1, p[B1], p[MU1], p[WC], p[DMU_SW], p[VS_SW], p[CQ_SW])
    fr = friction_d(wr, p[BREL], p[MU2], p[WC], p[DMU_PD], p[VS_PD], p[CQ_PD])
    tst = spring_d(phi, p, kind, knots, coefs)
    ts, dts = tst[0], tst[1]
    e1 = e2 = 0.0
    if nterms > 0:
        tg1, tg2 = joint_gravity(SYSTEM, y1, y2, p)
        e1, e2 = _terms_d(nterms, y1, y2, v1, v2, us, ug, tf, p, ts, tg1, tg2, bvals, E)
    gen = p[N1] * ug
    q1 = (us + e1 - gen - e2 + g1 + f1[0] - fr[0] - cog - h * v2 * v2) - ts
    q2 = (gen + e2 + g2 + fr[0] + cog + h * v1 * v1) + ts
    inv_det = 1.0 / (m11 * m22 - m12 * m12)
    a1, a2 = _solve2(m11, m12, m22, inv_det, q1, q2)
    # the terms' torques through their arguments, per state (y1, y2, v1, v2)
    de1 = (E[0, 0] - E[0, 3] * dts + E[0, 4] * dg1, E[0, 3] * dts, E[0, 1] - E[0, 2], E[0, 2])
    de2 = (-E[1, 0] - E[1, 3] * dts, E[1, 0] + E[1, 3] * dts + E[1, 4] * dg2,
           E[1, 2] - E[1, 1], E[1, 1])
    pd = cogd - m12 * v2 * v2 + dts  # d(cog + h v2^2 + ts)/d phi, with dh/dphi = -m12
    pd2 = cogd - m12 * v1 * v1 + dts
    dq1 = (dg1 + pd, -pd, f1[1] + fr[1], -fr[1] - 2.0 * h * v2)
    dq2 = (-pd2, dg2 + pd2, -fr[1] + 2.0 * h * v1, fr[1])
    dm12 = (-h, h, 0.0, 0.0)
    for k in range(4):
        r1 = dq1[k] + de1[k] - de2[k] - dm12[k] * a2
        r2 = dq2[k] + de2[k] - dm12[k] * a1
        A[0, k], A[1, k] = _solve2(m11, m12, m22, inv_det, r1, r2)
    Fu[0, 0], Fu[1, 0] = _solve2(m11, m12, m22, inv_det, 1.0 + E[0, 5] - E[1, 5], E[1, 5])
    Fu[0, 1], Fu[1, 1] = _solve2(m11, m12, m22, inv_det, -p[N1] + E[0, 6] - E[1, 6],
                                 p[N1] + E[1, 6])
    gm = (s1, c1, s2, sp, cp, a, m12, h)
    _system_cols(p, cols, B, ug, v1, v2, gm, f1, fr, tst, (cog, cog_a, cog_n), bvals, E,
                 (m11, m12, m22, inv_det, g1, g2), (a1, a2))
    return v1, v2, a1, a2


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _pendulum_d(y2, v2, us, ug, tf, p, kind, knots, coefs, cols, nterms, A, B, Fu, bvals,
                E):
    g = p[G]
    m2, r2, j2 = p[M2], p[R2], p[J2]
    s2, c2 = sincos(y2)
    grav = m2 * g * r2 * s2
    dgrav = m2 * g * r2 * c2
    cog, cogd, cog_a, cog_n = 0.0, 0.0, 0.0, 0.0
    if p[COG_A] != 0.0 or p[COG_N] != 0.0:
        sn, cn = math.sin(p[COG_N] * y2), math.cos(p[COG_N] * y2)
        cog = -p[COG_A] * sn
        cogd = -p[COG_A] * p[COG_N] * cn
        cog_a, cog_n = -sn, -p[COG_A] * y2 * cn
    fr = friction_d(v2, p[BREL], p[MU2], p[WC], p[DMU_PD], p[VS_PD], p[CQ_PD])
    tst = spring_d(y2, p, kind, knots, coefs)
    e2 = 0.0
    if nterms > 0:
        _, tg2 = joint_gravity(PENDULUM, 0.0, y2, p)
        _, e2 = _terms_d(nterms, 0.0, y2, 0.0, v2, us, ug, tf, p, tst[0], 0.0, tg2, bvals,
                         E)
    q2 = p[N1] * ug + e2 + grav + tst[0] + fr[0] + cog
    inv = 1.0 / j2
    a2 = q2 * inv
    e_ts, e_tg = E[1, 3], E[1, 4]
    A[0, 0] = A[0, 1] = A[0, 2] = A[0, 3] = 0.0
    A[1, 0] = A[1, 2] = 0.0
    A[1, 1] = (dgrav + tst[1] + cogd + E[1, 0] + e_ts * tst[1] + e_tg * dgrav) * inv
    A[1, 3] = (fr[1] + E[1, 1]) * inv
    Fu[0, 0] = Fu[0, 1] = 0.0
    Fu[1, 0] = E[1, 5] * inv
    Fu[1, 1] = (p[N1] + E[1, 6]) * inv
    for c in range(cols.shape[0]):
        s = cols[c]
        dq = _friction_col(s, fr, False) + _spring_col(s, tst) * (1.0 + e_ts)
        if s == M2:
            dq += g * r2 * s2 * (1.0 + e_tg)
        elif s == R2:
            dq += m2 * g * s2 * (1.0 + e_tg)
        elif s == G:
            dq += grav / g * (1.0 + e_tg)
        elif s == N1:
            dq += ug
        elif s == COG_A:
            dq += cog_a
        elif s == COG_N:
            dq += cog_n
        elif s >= XC and s < XC + 4:
            dq += bvals[s - XC]
        B[0, c] = 0.0
        B[1, c] = (dq - (a2 if s == J2 else 0.0)) * inv
    return 0.0, v2, 0.0, a2


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _swing_d(y1, v1, us, ug, tf, p, cols, nterms, A, B, Fu, bvals, E):
    g = p[G]
    s1, c1 = sincos(y1)
    grav = -p[M1] * g * (p[LY] * s1 - p[LX] * c1)
    dgrav = -p[M1] * g * (p[LY] * c1 + p[LX] * s1)
    f1 = friction_d(v1, p[B1], p[MU1], p[WC], p[DMU_SW], p[VS_SW], p[CQ_SW])
    e1 = 0.0
    if nterms > 0:
        tg1, _ = joint_gravity(SWING, y1, y1, p)
        e1, _ = _terms_d(nterms, y1, y1, v1, v1, us, ug, tf, p, 0.0, tg1, 0.0, bvals, E)
    inv = 1.0 / p[J1]
    a1 = (us + e1 + grav + f1[0]) * inv
    e_tg = E[0, 4]
    A[0, 1] = A[0, 3] = 0.0
    A[0, 0] = (dgrav + E[0, 0] + e_tg * dgrav) * inv
    A[0, 2] = (f1[1] + E[0, 1]) * inv
    Fu[0, 0] = (1.0 + E[0, 5]) * inv
    Fu[0, 1] = E[0, 6] * inv
    for k in range(4):
        A[1, k] = A[0, k]
    Fu[1, 0], Fu[1, 1] = Fu[0, 0], Fu[0, 1]
    for c in range(cols.shape[0]):
        s = cols[c]
        dq = _friction_col(s, f1, True)
        if s == M1:
            dq += -g * (p[LY] * s1 - p[LX] * c1) * (1.0 + e_tg)
        elif s == LY:
            dq += -p[M1] * g * s1 * (1.0 + e_tg)
        elif s == LX:
            dq += p[M1] * g * c1 * (1.0 + e_tg)
        elif s == G:
            dq += grav / g * (1.0 + e_tg)
        elif s >= XC and s < XC + 4:
            dq += bvals[s - XC]
        B[0, c] = (dq - (a1 if s == J1 else 0.0)) * inv
        B[1, c] = B[0, c]
    return v1, v1, a1, a1


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def rhs_jacobian(model, y1, y2, v1, v2, us, ug, tf, p, kind, knots, coefs, cols, nterms, A,
                 B, Fu, bvals, E):
    """The state derivative (d theta_1, d theta_2, d omega_1, d omega_2) of the nonlinear
    model at a state, with its Jacobians written into ``A``, ``B`` and ``Fu`` (module
    docstring). ``nterms`` > 0: the extra-torque terms of ``p``'s slots are included (their
    torques as input torques, as the integrator's extra-torque copy adds them); ``bvals``
    (4) and ``E`` (2, 7) are scratch."""
    if model == SWING:
        return _swing_d(y1, v1, us, ug, tf, p, cols, nterms, A, B, Fu, bvals, E)
    if model == PENDULUM:
        return _pendulum_d(y2, v2, us, ug, tf, p, kind, knots, coefs, cols, nterms, A, B, Fu,
                           bvals, E)
    return _system_d(y1, y2, v1, v2, us, ug, tf, p, kind, knots, coefs, cols, nterms, A, B,
                     Fu, bvals, E)
