"""Compiled right-hand sides of the equations of motion (docs/model.md).

State, for every configuration: (theta_1, theta_2, omega_1, omega_2), global angles.
- ``swing``: pendulum locked, theta_2 = theta_1, omega_2 = omega_1 (only theta_1 evolves).
- ``pendulum``: swing locked at theta_1 = 0, so theta_2 = theta_rel.
- ``system``: both free.

``p`` is the flat parameter vector of :mod:`model.core.layout`; ``kind, knots, coefs`` the
spring curve (0 = T_peak sin, 1 = PCHIP table as PPoly coefficients). Effect slots of the
catalogue (docs/effects.md) act only in the ``nonlinear`` variant and vanish when zero.
Every function returns (d theta_1, d theta_2, d omega_1, d omega_2), except
:func:`pto_torque`, the generator torque of a power take-off law closed around the model
(slots ``PTO_*``; the integrator calls it only when they are not zero), and
:func:`extra_torques`, the extra-torque terms beyond the catalogue (docs/effects.md,
:mod:`model.core.terms`; the integrator's extra-torque copy adds them to the joints).
"""

from __future__ import annotations

import math

from numba import njit

from .trig import fsin, sincos

from .layout import (B1, BREL, CQ_PD, CQ_SW, COG_A, COG_N, DELTA, DMU_PD, DMU_SW, G, J1, J2,
                     K3, KAVG, KB, LX, LY, M1, M2, MU1, MU2, N1, N2, PTO_C, PTO_K, PTO_TH, R2,
                     RX, RY, THS, TPEAK, VS_PD, VS_SW, WC, XC, XJ, XT)

__all__ = ["rhs", "spring_curve", "table_interval", "spring_tau", "friction", "pto_torque",
           "extra_torques", "term_basis", "joint_gravity"]

SWING, PENDULUM, SYSTEM = 0, 1, 2
NONLINEAR, LINEAR = 0, 1


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def spring_curve(th, kind, tpeak, knots, coefs):
    """T_s(th), N m: T_peak sin(th) or the odd extension of the PCHIP table."""
    if kind == 0:
        return tpeak * fsin(th)
    i, dx = table_interval(abs(th), knots)
    v = ((coefs[0, i] * dx + coefs[1, i]) * dx + coefs[2, i]) * dx + coefs[3, i]
    return v if th >= 0.0 else -v


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def table_interval(a, knots):
    """(interval i, offset in it) of angle ``a`` >= 0 in the spring table; beyond the last
    knot the last tabulated torque holds (i = n - 2 at its right end)."""
    n = knots.shape[0]
    if a >= knots[n - 1]:
        return n - 2, knots[n - 1] - knots[n - 2]
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if knots[mid] <= a:
            lo = mid
        else:
            hi = mid
    return lo, a - knots[lo]


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def spring_tau(phi, p, kind, knots, coefs, nonlinear):
    """Spring torque on the pendulum, tau_s = -N_2 k_eq theta_mag (N m)."""
    thm = p[N2] * phi - p[THS]
    kb = p[KB]
    if not nonlinear:
        kav = p[KAVG]
        keq = kb * kav / (kb + kav)
        return -p[N2] * keq * thm
    delta = p[DELTA]
    if delta > 0.0:
        if thm > delta:
            thm = thm - delta
        elif thm < -delta:
            thm = thm + delta
        else:
            return 0.0
    ts = spring_curve(thm, kind, p[TPEAK], knots, coefs) + p[K3] * thm * thm * thm
    # k_eq thm = kb k_rel thm / (kb + k_rel) with k_rel = ts / thm, in one division
    if abs(thm) < 1e-9:
        krel = p[TPEAK] if kind == 0 else coefs[2, 0]
        return -p[N2] * (kb * krel / (kb + krel)) * thm
    den = kb * thm + ts
    if den == 0.0:
        return 0.0
    return -p[N2] * kb * ts * thm / den


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def friction(w, b, mu, wc, dmu, vs, cq, nonlinear):
    """Joint friction torque (N m) opposing the joint velocity w (rad/s)."""
    f = -b * w
    if nonlinear:
        level = mu
        if dmu != 0.0 and vs > 0.0:
            r = w / vs
            level += dmu * math.exp(-r * r)
        r = w * (1.0 / wc)  # the reciprocal does not depend on the state
        # tanh(r) rounds to +-1 in double precision beyond |r| = 19.1: skip the call
        if r > 20.0:
            th = 1.0
        elif r < -20.0:
            th = -1.0
        else:
            th = math.tanh(r)
        f -= level * th + cq * w * abs(w)
    return f


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _swing(nl, x1, w1, tau_sw, p):
    g = p[G]
    if nl:
        s1, c1 = sincos(x1)
        grav = -p[M1] * g * (p[LY] * s1 - p[LX] * c1)
    else:
        grav = -p[M1] * g * (p[LY] * x1 - p[LX])
    f = friction(w1, p[B1], p[MU1], p[WC], p[DMU_SW], p[VS_SW], p[CQ_SW], nl)
    a1 = (tau_sw + grav + f) * (1.0 / p[J1])
    return w1, w1, a1, a1


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _pendulum(nl, x2, w2, tau_gen, p, kind, knots, coefs):
    if nl:
        grav = p[M2] * p[G] * p[R2] * fsin(x2)
        cog = 0.0
        if p[COG_A] != 0.0:
            cog = -p[COG_A] * math.sin(p[COG_N] * x2)
    else:
        grav = p[M2] * p[G] * p[R2] * x2
        cog = 0.0
    ts = spring_tau(x2, p, kind, knots, coefs, nl)
    f = friction(w2, p[BREL], p[MU2], p[WC], p[DMU_PD], p[VS_PD], p[CQ_PD], nl)
    a2 = (p[N1] * tau_gen + grav + ts + f + cog) * (1.0 / p[J2])
    return 0.0, w2, 0.0, a2


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _system(nl, x1, x2, w1, w2, tau_sw, tau_gen, p, kind, knots, coefs):
    g = p[G]
    phi = x2 - x1
    wr = w2 - w1
    a = p[LY] - p[RY]
    m2 = p[M2]
    r2 = p[R2]
    rx = p[RX]
    m11 = p[J1] + m2 * (a * a + rx * rx)
    m22 = p[J2]
    cog = 0.0
    if nl:
        s1, c1 = sincos(x1)
        sp, cp = sincos(phi)
        s2 = s1 * cp + c1 * sp
        m12 = -m2 * r2 * (a * cp + rx * sp)
        h = m2 * r2 * (a * sp - rx * cp)
        g1 = -p[M1] * g * (p[LY] * s1 - p[LX] * c1) - m2 * g * (a * s1 + rx * c1)
        g2 = m2 * g * r2 * s2
        if p[COG_A] != 0.0:
            cog = -p[COG_A] * math.sin(p[COG_N] * phi)
    else:
        m12 = -m2 * r2 * (a + rx * phi)
        h = m2 * r2 * (a * phi - rx)
        g1 = -p[M1] * g * (p[LY] * x1 - p[LX]) - m2 * g * (a * x1 + rx)
        g2 = m2 * g * r2 * x2
    f1 = friction(w1, p[B1], p[MU1], p[WC], p[DMU_SW], p[VS_SW], p[CQ_SW], nl)
    fr = friction(wr, p[BREL], p[MU2], p[WC], p[DMU_PD], p[VS_PD], p[CQ_PD], nl)
    ts = spring_tau(phi, p, kind, knots, coefs, nl)
    gen = p[N1] * tau_gen
    # the spring torque arrives last on the dependency chain: add it last
    q1 = (tau_sw - gen + g1 + f1 - fr - cog - h * w2 * w2) - ts
    q2 = (gen + g2 + fr + cog + h * w1 * w1) + ts
    inv_det = 1.0 / (m11 * m22 - m12 * m12)
    a1 = (m22 * q1 - m12 * q2) * inv_det
    a2 = (m11 * q2 - m12 * q1) * inv_det
    return w1, w2, a1, a2


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def pto_torque(u_gen, x1, x2, w1, w2, p):
    """Generator torque (N m) of the PTO law closed around the model at state (x1, x2, w1, w2):

        tau_gen = u_gen - c omega_rel - k_pto (theta_rel - theta_rel,eq)

    with omega_rel = w2 - w1, theta_rel = x2 - x1 and ``u_gen`` the external (held) input.
    """
    return u_gen - p[PTO_C] * (w2 - w1) - p[PTO_K] * (x2 - x1 - p[PTO_TH])


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def rhs(model, variant, x1, x2, w1, w2, tau_sw, tau_gen, p, kind, knots, coefs):
    """Time derivative of the state for configuration code ``model`` and ``variant``.

    Everything here is inlined into the integrator's single call site: a call with array
    arguments costs reference counting on every evaluation.
    """
    nl = variant == NONLINEAR
    if model == SWING:
        return _swing(nl, x1, w1, tau_sw, p)
    if model == PENDULUM:
        return _pendulum(nl, x2, w2, tau_gen, p, kind, knots, coefs)
    return _system(nl, x1, x2, w1, w2, tau_sw, tau_gen, p, kind, knots, coefs)


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _sign(w, wc):
    r = w * (1.0 / wc)
    if r > 20.0:
        return 1.0
    if r < -20.0:
        return -1.0
    return math.tanh(r)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def term_basis(code, th, om, other, ts, tg, us, ug, tf, wc):
    """The value of term kind ``code`` (:data:`model.core.terms.KINDS`) for a joint at angle
    ``th`` and velocity ``om`` (``other``: the other joint's velocity; ``ts`` the spring
    torque, ``tg`` the joint's gravity torque, ``us``/``ug`` the inputs, ``tf`` t_frac).
    A code of 100 or more is t_frac x the kind 100 below it (model.core.terms.DRIFT)."""
    if code >= 100:
        return tf * _basis(code - 100, th, om, other, ts, tg, us, ug, tf, wc)
    return _basis(code, th, om, other, ts, tg, us, ug, tf, wc)


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _basis(code, th, om, other, ts, tg, us, ug, tf, wc):
    if code == 0:
        return om
    if code == 1:
        return om * abs(om)
    if code == 2:
        return om * om * om
    if code == 3:
        return _sign(om, wc)
    if code == 4 or code == 5 or code == 6:
        v = 0.03 if code == 4 else (0.1 if code == 5 else 0.3)
        r = om / v
        return _sign(om, wc) * math.exp(-r * r)
    if code == 7:
        return abs(ts) * _sign(om, wc)
    if code == 8:
        return abs(tg) * _sign(om, wc)
    if code == 9:
        return th * th * om
    if code == 10:
        return abs(th) * om
    if code == 11:
        return math.sin(th)
    if code == 12:
        return math.sin(2.0 * th)
    if code == 13:
        return math.sin(3.0 * th)
    if code == 14:
        return math.cos(th)
    if code == 15:
        return th
    if code == 16:
        return th * th * th
    if code == 17:
        return th * th * th * th * th
    if code == 18:
        return ug
    if code == 19:
        return us
    if code == 20:
        return ug * th
    if code == 21:
        return ug * om
    if code == 22:
        return us * th
    if code == 23:
        return us * om
    if code == 27:
        return other
    if code == 28:
        return _sign(other, wc)
    if code == 29:
        return ts
    if code == 30:
        return tg
    if code == 31:
        return 1.0
    if code == 32:
        return th * th * _sign(om, wc)
    if code == 33:
        return abs(th) * _sign(om, wc)
    if code == 34 or code == 35 or code == 36:
        w = 0.03 if code == 34 else (0.1 if code == 35 else 0.3)
        r = th / w
        return math.exp(-r * r) * _sign(om, wc)
    if code == 40:
        r = th / 0.05
        return math.exp(-r * r) * _sign(om, wc)
    if code == 41:
        return (1.0 - math.exp(-3.0 * tf)) * om
    if code == 42:
        return math.cos(4.0 * th) * om
    return 0.0


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def joint_gravity(model, x1, x2, p):
    """(swing, pendulum) gravity torques of the nonlinear model (N m), as in :func:`rhs`."""
    g = p[G]
    m2 = p[M2]
    s2 = math.sin(x2)
    g2 = m2 * g * p[R2] * s2
    if model == PENDULUM:
        return 0.0, g2
    s1, c1 = math.sin(x1), math.cos(x1)
    g1 = -p[M1] * g * (p[LY] * s1 - p[LX] * c1)
    if model == SYSTEM:
        a = p[LY] - p[RY]
        g1 -= m2 * g * (a * s1 + p[RX] * c1)
    return g1, g2


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def extra_torques(model, x1, x2, w1, w2, us, ug, tf, p, kind, knots, coefs):
    """(swing, pendulum-joint) torques of the term slots of ``p`` at a state (N m): the sum
    of coefficient x basis per joint. The pendulum joint's torque acts on the relative
    angle (+ on the pendulum, - on the swing in ``system``)."""
    e1 = 0.0
    e2 = 0.0
    if p[XC] == 0.0 and p[XC + 1] == 0.0 and p[XC + 2] == 0.0 and p[XC + 3] == 0.0:
        return e1, e2
    g1, g2 = joint_gravity(model, x1, x2, p)
    ts = 0.0
    if model != SWING:
        ts = spring_tau(x2 - x1, p, kind, knots, coefs, True)
    wc = p[WC]
    for i in range(4):
        c = p[XC + i]
        if c == 0.0:
            continue
        code = int(p[XT + i])
        if p[XJ + i] == 0.0:
            e1 += c * term_basis(code, x1, w1, w2 - w1, ts, g1, us, ug, tf, wc)
        else:
            e2 += c * term_basis(code, x2 - x1, w2 - w1, w1, ts, g2, us, ug, tf, wc)
    return e1, e2
