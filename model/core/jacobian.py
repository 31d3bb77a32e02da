"""The Jacobian of the nonlinear right-hand side in the state, the parameters and the inputs.

:func:`rhs_jacobian` evaluates, at one state, the accelerations of
:func:`model.core.dynamics.rhs` (nonlinear variant, extra-torque terms included) with

- ``A[2, 4]``: d(a_1, a_2)/d(theta_1, theta_2, omega_1, omega_2) (global state);
- ``Fu[2, 2]``: d(a_1, a_2)/d(tau_swing, tau_gen), the held inputs as the model sees them;
- ``G1``, ``G2``, ``GM`` (one entry per parameter slot): dQ_1, dQ_2 and dm_12 per slot,
  written for every slot they can be non-zero for (the others stay as the caller zeroed
  them); m_11 and m_22 do not depend on the state, so their partials are written once per
  run by :func:`mass_partials`.

The accelerations come from the mass matrix M and the generalised torques Q, a = M^-1 Q,
so every parameter derivative is d a = M^-1 (dQ - dM a): :func:`param_column` forms it
for one slot from the dense partials, without a branch per parameter (sensor-side slots,
read around the integrator, are never written and give zero: they enter through the inputs
or the start state). The pieces' partials are in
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

__all__ = ["rhs_jacobian", "mass_partials", "param_column"]

SWING, PENDULUM, SYSTEM = 0, 1, 2


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _terms_d(nterms, y1, y2, v1, v2, us, ug, tf, p, ts, g1, g2, bvals, E):
    """Sum the first ``nterms`` extra-torque terms' torques and partials per joint into
    ``E[2, 7]``: for each joint, (d/dth, d/dom, d/dother, d/dts, d/dtg, d/dus, d/dug) of its
    torque; writes each term's basis value into ``bvals``; returns (e1, e2)."""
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
def param_column(s, G1, G2, GM, GM11, GM22, mass, a1, a2):
    """d(a_1, a_2)/d slot ``s`` from the dense partials; ``mass`` = (m11, m12, m22, 1/det)
    as :func:`rhs_jacobian` returns it."""
    m11, m12, m22, inv_det = mass
    r1 = G1[s] - GM11[s] * a1 - GM[s] * a2
    r2 = G2[s] - GM[s] * a1 - GM22[s] * a2
    return (m22 * r1 - m12 * r2) * inv_det, (m11 * r2 - m12 * r1) * inv_det


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def mass_partials(model, q, GM11, GM22):
    """The partials of m_11 and m_22 per slot (they do not depend on the state)."""
    if model == SWING:
        GM11[J1] = 1.0
        return
    GM22[J2] = 1.0
    if model == SYSTEM:
        a = q[LY] - q[RY]
        GM11[J1] = 1.0
        GM11[LY] = 2.0 * q[M2] * a
        GM11[RY] = -2.0 * q[M2] * a
        GM11[RX] = 2.0 * q[M2] * q[RX]
        GM11[M2] = a * a + q[RX] * q[RX]


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _friction_slots(G, sign, f, sw):
    """Add sign x the partials of one joint's friction tuple ``f`` (swing's if ``sw``)."""
    if sw:
        G[B1] += sign * f[2]
        G[MU1] += sign * f[3]
        G[DMU_SW] += sign * f[4]
        G[VS_SW] += sign * f[5]
        G[CQ_SW] += sign * f[6]
    else:
        G[BREL] += sign * f[2]
        G[MU2] += sign * f[3]
        G[DMU_PD] += sign * f[4]
        G[VS_PD] += sign * f[5]
        G[CQ_PD] += sign * f[6]
    G[WC] += sign * f[7]


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _spring_slots(G, k, t):
    """Add k x the partials of the spring tuple ``t`` of :func:`spring_d`."""
    G[N2] += k * t[2]
    G[THS] += k * t[3]
    G[KB] += k * t[4]
    G[TPEAK] += k * t[5]
    G[K3] += k * t[6]
    G[DELTA] += k * t[7]


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _term_slots(p, nterms, bvals, G1, G2, model):
    """The term coefficients' partials: each term's basis on its joint (the pendulum joint's
    with its reaction on the swing in ``system``)."""
    for i in range(nterms):
        if p[XJ + i] == 0.0:
            G1[XC + i] = bvals[i]
            G2[XC + i] = 0.0
        else:
            G1[XC + i] = -bvals[i] if model == SYSTEM else 0.0
            G2[XC + i] = bvals[i]


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _cogging(q, phi):
    """(cog, d/dphi, d/dA, d/dn) of the cogging torque -A sin(n phi)."""
    if q[COG_A] == 0.0 and q[COG_N] == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    sn, cn = math.sin(q[COG_N] * phi), math.cos(q[COG_N] * phi)
    return -q[COG_A] * sn, -q[COG_A] * q[COG_N] * cn, -sn, -q[COG_A] * phi * cn


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _system_slots(q, ug, v1, v2, gm, f1, fr, tst, cg, E, G1, G2, GM):
    """The dense slot partials of Q and m_12 in ``system``."""
    s1, c1, s2, sp, cp, a, m12, h, g1, g2 = gm
    g = q[G]
    m2, r2, rx = q[M2], q[R2], q[RX]
    k1, kt1 = 1.0 + E[0, 4], E[1, 4]  # d Q_1 per d g1 (terms' tau_g too), per d g2
    kt2 = 1.0 + E[1, 4]
    w22, w11 = v2 * v2, v1 * v1
    G1[M1] = -g * (q[LY] * s1 - q[LX] * c1) * k1
    G1[LX] = q[M1] * g * c1 * k1
    # the lengths and the masses through g1, g2 and h (Coriolis: -h w2^2 in Q_1, +h w1^2)
    dh_ly, dh_rx, dh_m2, dh_r2 = m2 * r2 * sp, -m2 * r2 * cp, h / m2, h / r2
    G1[LY] = -(q[M1] + m2) * g * s1 * k1 - dh_ly * w22
    G2[LY] = dh_ly * w11
    G1[RY] = m2 * g * s1 * k1 + dh_ly * w22
    G2[RY] = -dh_ly * w11
    G1[RX] = -m2 * g * c1 * k1 - dh_rx * w22
    G2[RX] = dh_rx * w11
    dg2_m2 = g * r2 * s2
    G1[M2] = -g * (a * s1 + rx * c1) * k1 - kt1 * dg2_m2 - dh_m2 * w22
    G2[M2] = dg2_m2 * kt2 + dh_m2 * w11
    G1[R2] = -kt1 * m2 * g * s2 - dh_r2 * w22
    G2[R2] = m2 * g * s2 * kt2 + dh_r2 * w11
    G1[G] = g1 / g * k1 - kt1 * g2 / g
    G2[G] = g2 / g * kt2
    GM[LY] = -m2 * r2 * cp
    GM[RY] = m2 * r2 * cp
    GM[RX] = -m2 * r2 * sp
    GM[M2] = m12 / m2
    GM[R2] = m12 / r2
    G1[WC] = 0.0
    G2[WC] = 0.0
    G1[B1] = G1[MU1] = G1[DMU_SW] = G1[VS_SW] = G1[CQ_SW] = 0.0
    _friction_slots(G1, 1.0, f1, True)
    G1[BREL] = G1[MU2] = G1[DMU_PD] = G1[VS_PD] = G1[CQ_PD] = 0.0
    G2[BREL] = G2[MU2] = G2[DMU_PD] = G2[VS_PD] = G2[CQ_PD] = 0.0
    _friction_slots(G1, -1.0, fr, False)
    _friction_slots(G2, 1.0, fr, False)
    for k in (N2, THS, KB, TPEAK, K3, DELTA):
        G1[k] = 0.0
        G2[k] = 0.0
    _spring_slots(G1, -1.0 + E[0, 3] - E[1, 3], tst)
    _spring_slots(G2, 1.0 + E[1, 3], tst)
    G1[N1], G2[N1] = -ug, ug
    G1[COG_A], G2[COG_A] = -cg[2], cg[2]
    G1[COG_N], G2[COG_N] = -cg[3], cg[3]


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _system_d(y1, y2, v1, v2, us, ug, tf, q, p, kind, knots, coefs, nterms, A, Fu, G1, G2,
              GM, bvals, E):
    g = q[G]
    phi = y2 - y1
    wr = v2 - v1
    a = q[LY] - q[RY]
    m2, r2, rx = q[M2], q[R2], q[RX]
    m11 = q[J1] + m2 * (a * a + rx * rx)
    m22 = q[J2]
    s1, c1 = sincos(y1)
    sp, cp = sincos(phi)
    s2 = s1 * cp + c1 * sp
    c2 = c1 * cp - s1 * sp
    m12 = -m2 * r2 * (a * cp + rx * sp)
    h = m2 * r2 * (a * sp - rx * cp)
    g1 = -q[M1] * g * (q[LY] * s1 - q[LX] * c1) - m2 * g * (a * s1 + rx * c1)
    g2 = m2 * g * r2 * s2
    dg1 = -q[M1] * g * (q[LY] * c1 + q[LX] * s1) - m2 * g * (a * c1 - rx * s1)
    dg2 = m2 * g * r2 * c2
    cg = _cogging(q, phi)
    f1 = friction_d(v1, q[B1], q[MU1], q[WC], q[DMU_SW], q[VS_SW], q[CQ_SW])
    fr = friction_d(wr, q[BREL], q[MU2], q[WC], q[DMU_PD], q[VS_PD], q[CQ_PD])
    tst = spring_d(phi, q, kind, knots, coefs)
    ts, dts = tst[0], tst[1]
    e1 = e2 = 0.0
    if nterms > 0:
        tg1, tg2 = joint_gravity(SYSTEM, y1, y2, q)
        e1, e2 = _terms_d(nterms, y1, y2, v1, v2, us, ug, tf, p, ts, tg1, tg2, bvals, E)
        _term_slots(p, nterms, bvals, G1, G2, SYSTEM)
    gen = q[N1] * ug
    q1 = (us + e1 - gen - e2 + g1 + f1[0] - fr[0] - cg[0] - h * v2 * v2) - ts
    q2 = (gen + e2 + g2 + fr[0] + cg[0] + h * v1 * v1) + ts
    inv_det = 1.0 / (m11 * m22 - m12 * m12)
    a1, a2 = _solve2(m11, m12, m22, inv_det, q1, q2)
    # the terms' torques through their arguments, per state (y1, y2, v1, v2)
    de1 = (E[0, 0] - E[0, 3] * dts + E[0, 4] * dg1, E[0, 3] * dts, E[0, 1] - E[0, 2], E[0, 2])
    de2 = (-E[1, 0] - E[1, 3] * dts, E[1, 0] + E[1, 3] * dts + E[1, 4] * dg2,
           E[1, 2] - E[1, 1], E[1, 1])
    pd = cg[1] - m12 * v2 * v2 + dts  # d(cog + h v2^2 + ts)/d phi, with dh/dphi = -m12
    pd2 = cg[1] - m12 * v1 * v1 + dts
    dq1 = (dg1 + pd, -pd, f1[1] + fr[1], -fr[1] - 2.0 * h * v2)
    dq2 = (-pd2, dg2 + pd2, -fr[1] + 2.0 * h * v1, fr[1])
    dm12 = (-h, h, 0.0, 0.0)
    for k in range(4):
        r1 = dq1[k] + de1[k] - de2[k] - dm12[k] * a2
        r2 = dq2[k] + de2[k] - dm12[k] * a1
        A[0, k], A[1, k] = _solve2(m11, m12, m22, inv_det, r1, r2)
    Fu[0, 0], Fu[1, 0] = _solve2(m11, m12, m22, inv_det, 1.0 + E[0, 5] - E[1, 5], E[1, 5])
    Fu[0, 1], Fu[1, 1] = _solve2(m11, m12, m22, inv_det, -q[N1] + E[0, 6] - E[1, 6],
                                 q[N1] + E[1, 6])
    gm = (s1, c1, s2, sp, cp, a, m12, h, g1, g2)
    _system_slots(q, ug, v1, v2, gm, f1, fr, tst, cg, E, G1, G2, GM)
    return v1, v2, a1, a2, (m11, m12, m22, inv_det)


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _pendulum_d(y2, v2, us, ug, tf, q, p, kind, knots, coefs, nterms, A, Fu, G1, G2, bvals,
                E):
    g = q[G]
    m2, r2, j2 = q[M2], q[R2], q[J2]
    s2, c2 = sincos(y2)
    grav = m2 * g * r2 * s2
    dgrav = m2 * g * r2 * c2
    cg = _cogging(q, y2)
    fr = friction_d(v2, q[BREL], q[MU2], q[WC], q[DMU_PD], q[VS_PD], q[CQ_PD])
    tst = spring_d(y2, q, kind, knots, coefs)
    e2 = 0.0
    if nterms > 0:
        _, tg2 = joint_gravity(PENDULUM, 0.0, y2, q)
        _, e2 = _terms_d(nterms, 0.0, y2, 0.0, v2, us, ug, tf, p, tst[0], 0.0, tg2, bvals,
                         E)
        _term_slots(p, nterms, bvals, G1, G2, PENDULUM)
    inv = 1.0 / j2  # loop-invariant: hoisted out of the integrator's loop
    a2 = (q[N1] * ug + e2 + grav + tst[0] + fr[0] + cg[0]) * inv
    k_tg = 1.0 + E[1, 4]
    A[1, 1] = (dgrav + tst[1] + cg[1] + E[1, 0] + E[1, 3] * tst[1] + E[1, 4] * dgrav) * inv
    A[1, 3] = (fr[1] + E[1, 1]) * inv
    Fu[1, 0] = E[1, 5] * inv
    Fu[1, 1] = (q[N1] + E[1, 6]) * inv
    G2[M2] = g * r2 * s2 * k_tg
    G2[R2] = m2 * g * s2 * k_tg
    G2[G] = grav / g * k_tg
    G2[N1] = ug
    G2[COG_A] = cg[2]
    G2[COG_N] = cg[3]
    G2[WC] = 0.0
    G2[BREL] = G2[MU2] = G2[DMU_PD] = G2[VS_PD] = G2[CQ_PD] = 0.0
    _friction_slots(G2, 1.0, fr, False)
    for k in (N2, THS, KB, TPEAK, K3, DELTA):
        G2[k] = 0.0
    _spring_slots(G2, 1.0 + E[1, 3], tst)
    return 0.0, v2, 0.0, a2, (1.0, 0.0, j2, inv)


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _swing_d(y1, v1, us, ug, tf, q, p, nterms, A, Fu, G1, G2, bvals, E):
    g = q[G]
    s1, c1 = sincos(y1)
    grav = -q[M1] * g * (q[LY] * s1 - q[LX] * c1)
    dgrav = -q[M1] * g * (q[LY] * c1 + q[LX] * s1)
    f1 = friction_d(v1, q[B1], q[MU1], q[WC], q[DMU_SW], q[VS_SW], q[CQ_SW])
    e1 = 0.0
    if nterms > 0:
        tg1, _ = joint_gravity(SWING, y1, y1, q)
        e1, _ = _terms_d(nterms, y1, y1, v1, v1, us, ug, tf, p, 0.0, tg1, 0.0, bvals, E)
        _term_slots(p, nterms, bvals, G1, G2, SWING)
    inv = 1.0 / q[J1]
    a1 = (us + e1 + grav + f1[0]) * inv
    k_tg = 1.0 + E[0, 4]
    A[0, 0] = (dgrav + E[0, 0] + E[0, 4] * dgrav) * inv
    A[0, 2] = (f1[1] + E[0, 1]) * inv
    Fu[0, 0] = (1.0 + E[0, 5]) * inv
    Fu[0, 1] = E[0, 6] * inv
    G1[M1] = -g * (q[LY] * s1 - q[LX] * c1) * k_tg
    G1[LY] = -q[M1] * g * s1 * k_tg
    G1[LX] = q[M1] * g * c1 * k_tg
    G1[G] = grav / g * k_tg
    G1[WC] = 0.0
    G1[B1] = G1[MU1] = G1[DMU_SW] = G1[VS_SW] = G1[CQ_SW] = 0.0
    _friction_slots(G1, 1.0, f1, True)
    return v1, v1, a1, a1, (q[J1], 0.0, 1.0, inv)


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def rhs_jacobian(model, y1, y2, v1, v2, us, ug, tf, q, p, kind, knots, coefs, nterms, A, Fu,
                 G1, G2, GM, bvals, E):
    """The state derivative (d theta_1, d theta_2, d omega_1, d omega_2) of the nonlinear
    model at a state and the mass matrix (m11, m12, m22, 1/det), with the Jacobians written
    into ``A``, ``Fu``, ``G1``, ``G2`` and ``GM`` (module docstring). ``q``: the core's
    parameters (a tuple), ``p``: the whole vector (the term slots). In ``swing`` only the
    first rows of A and Fu are written (the locked pendulum moves with the swing), in
    ``pendulum`` only the second; the caller zeroes A and Fu once. ``nterms`` > 0: the
    first ``nterms`` extra-torque terms of ``p``'s slots are included (their torques as
    input torques, as the integrator's extra-torque copy adds them); ``bvals`` (4) and ``E``
    (2, 7) are scratch."""
    if model == SWING:
        return _swing_d(y1, v1, us, ug, tf, q, p, nterms, A, Fu, G1, G2, bvals, E)
    if model == PENDULUM:
        return _pendulum_d(y2, v2, us, ug, tf, q, p, kind, knots, coefs, nterms, A, Fu, G1,
                           G2, bvals, E)
    return _system_d(y1, y2, v1, v2, us, ug, tf, q, p, kind, knots, coefs, nterms, A, Fu, G1,
                     G2, GM, bvals, E)
