"""Derivatives of the nonlinear right-hand side, for forward sensitivities (issue 36).

The pieces of :mod:`model.core.dynamics` (friction, spring, the extra-torque basis) each
with its partial derivatives, written out by hand so that the sensitivity integrator
(:mod:`model.sim.sensitivity`) differentiates exactly the arithmetic the integrator runs:

- friction: d/d omega and d/d each of b, mu, d_mu, v_s, c_q, omega_c. The tanh that the
  integrator rounds to +-1 beyond |omega/omega_c| = 20 has a zero derivative there too;
- spring: d/d phi and d/d each of N_2, theta_s, k_backlash, T_peak, k_3, delta. The
  backlash dead zone is differentiated piecewise, as the integrator evaluates it: inside
  the dead zone every derivative is zero, outside it d/d delta = -sign(theta_mag). At
  delta = 0 that is the derivative from above (delta >= 0 is the effect's range);
- term basis: d/d each argument (the joint's angle and velocity, the other joint's
  velocity, the spring and gravity torques, the two inputs) of every term kind of
  :data:`model.core.terms.KINDS`; at a kink of ``abs`` the derivative taken is 0.

The assembly into the accelerations' Jacobian lives beside the integrator
(:mod:`model.sim.tangent_rhs`).
"""

from __future__ import annotations

import math

from numba import njit

from .dynamics import spring_curve, table_interval
from .trig import sincos
from .layout import K3, KB, N2, THS, TPEAK, DELTA

__all__ = ["friction_d", "spring_d", "basis_d", "sign_d"]


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def sign_d(w, wc):
    """(tanh(w/wc) as the integrator rounds it, its derivative in w)."""
    r = w * (1.0 / wc)
    if r > 20.0:
        return 1.0, 0.0
    if r < -20.0:
        return -1.0, 0.0
    th = math.tanh(r)
    return th, (1.0 - th * th) * (1.0 / wc)


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def friction_d(w, b, mu, wc, dmu, vs, cq):
    """Nonlinear joint friction (:func:`model.core.dynamics.friction`) and its partials:
    (f, df/dw, df/db, df/dmu, df/dd_mu, df/dv_s, df/dc_q, df/domega_c)."""
    e = 0.0
    de_dw = 0.0
    de_dvs = 0.0
    if vs > 0.0:
        ivs = 1.0 / vs  # loop-invariant
        r = w * ivs
        e = math.exp(-r * r)
        de_dw = -2.0 * r * ivs * e
        de_dvs = 2.0 * r * r * ivs * e
    level = mu + dmu * e
    th, dth = sign_d(w, wc)
    aw = abs(w)
    f = -b * w - level * th - cq * w * aw
    dfdw = -b - dmu * de_dw * th - level * dth - 2.0 * cq * aw
    # d tanh(w/wc)/d wc = -(w/wc) * dth (1/wc: loop-invariant, hoisted)
    dfdwc = level * dth * w * (1.0 / wc)
    return f, dfdw, -w, -th, -e * th, -dmu * de_dvs * th, -w * aw, dfdwc


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def spring_d(phi, p, kind, knots, coefs):
    """Nonlinear spring torque on the pendulum (:func:`model.core.dynamics.spring_tau`) and
    its partials: (tau_s, d/dphi, d/dN_2, d/dtheta_s, d/dk_backlash, d/dT_peak, d/dk_3,
    d/ddelta)."""
    n2 = p[N2]
    thm = n2 * phi - p[THS]
    kb = p[KB]
    delta = p[DELTA]
    ddelta = 0.0  # d theta_mag(after the dead zone) / d delta
    if delta > 0.0 or (delta == 0.0 and thm != 0.0):
        if thm > delta:
            thm = thm - delta
            ddelta = -1.0
        elif thm < -delta:
            thm = thm + delta
            ddelta = 1.0
        else:
            return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    ts, dts, dtp = _curve_d(thm, kind, p[TPEAK], knots, coefs)
    k3 = p[K3]
    ts += k3 * thm * thm * thm
    dts += 3.0 * k3 * thm * thm
    dk3 = thm * thm * thm
    if abs(thm) < 1e-9:
        krel = p[TPEAK] if kind == 0 else coefs[2, 0]
        keq = kb * krel / (kb + krel)
        tau = -n2 * keq * thm
        dkeq_dkb = krel * krel / ((kb + krel) * (kb + krel))
        dkeq_dkr = kb * kb / ((kb + krel) * (kb + krel))
        dthm = -n2 * keq  # d tau / d theta_mag
        dtpk = -n2 * dkeq_dkr * thm if kind == 0 else 0.0
        return (tau, dthm * n2, -keq * thm + dthm * phi, -dthm, -n2 * dkeq_dkb * thm,
                dtpk, 0.0, dthm * ddelta)
    den = kb * thm + ts
    if den == 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    inv = 1.0 / den  # one division: it is on the throughput's critical resource
    big_f = kb * ts * thm * inv  # tau = -N_2 F(theta_mag, T, k_b)
    inv2 = inv * inv
    f_thm = kb * ts * ts * inv2  # F's partial in theta_mag, T held
    f_ts = kb * kb * thm * thm * inv2
    f_kb = ts * ts * thm * inv2
    dthm = -n2 * (f_thm + f_ts * dts)  # d tau / d theta_mag, through T too
    return (-n2 * big_f, dthm * n2, -big_f + dthm * phi, -dthm, -n2 * f_kb,
            -n2 * f_ts * dtp, -n2 * f_ts * dk3, dthm * ddelta)


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _curve_d(th, kind, tpeak, knots, coefs):
    """(T_s(th), dT_s/dth, dT_s/dT_peak) of the spring curve."""
    if kind == 0:
        sn, cs = sincos(th)  # inline: a library call would stall the stage's dependency chain
        return tpeak * sn, tpeak * cs, sn
    a = abs(th)
    if a >= knots[knots.shape[0] - 1]:  # the last tabulated torque holds
        return spring_curve(th, kind, tpeak, knots, coefs), 0.0, 0.0
    i, dx = table_interval(a, knots)
    slope = (3.0 * coefs[0, i] * dx + 2.0 * coefs[1, i]) * dx + coefs[2, i]
    return spring_curve(th, kind, tpeak, knots, coefs), slope, 0.0


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _sgn(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def basis_d(code, th, om, other, ts, tg, us, ug, tf, wc):
    """The term basis (:func:`model.core.dynamics.term_basis`) and its partials:
    (value, d/dth, d/dom, d/dother, d/dts, d/dtg, d/dus, d/dug). A code of 100 or more is
    t_frac x the kind 100 below it: every partial scales with t_frac."""
    if code >= 100:
        v, a, b, c, d, e, f, g = _basis_d(code - 100, th, om, other, ts, tg, us, ug, tf, wc)
        return tf * v, tf * a, tf * b, tf * c, tf * d, tf * e, tf * f, tf * g
    return _basis_d(code, th, om, other, ts, tg, us, ug, tf, wc)


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _gauss_d(x, w):
    r = x / w
    e = math.exp(-r * r)
    return e, -2.0 * r / w * e


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _basis_d(code, th, om, other, ts, tg, us, ug, tf, wc):
    z = 0.0
    if code == 0:
        return om, z, 1.0, z, z, z, z, z
    if code == 1:
        return om * abs(om), z, 2.0 * abs(om), z, z, z, z, z
    if code == 2:
        return om * om * om, z, 3.0 * om * om, z, z, z, z, z
    if code == 3:
        s, ds = sign_d(om, wc)
        return s, z, ds, z, z, z, z, z
    if code == 4 or code == 5 or code == 6:
        s, ds = sign_d(om, wc)
        e, de = _gauss_d(om, 0.03 if code == 4 else (0.1 if code == 5 else 0.3))
        return s * e, z, ds * e + s * de, z, z, z, z, z
    if code == 7 or code == 8:
        s, ds = sign_d(om, wc)
        x = ts if code == 7 else tg
        dx = _sgn(x) * s
        return (abs(x) * s, z, abs(x) * ds, z, dx if code == 7 else z,
                dx if code == 8 else z, z, z)
    if code == 9:
        return th * th * om, 2.0 * th * om, th * th, z, z, z, z, z
    if code == 10:
        return abs(th) * om, _sgn(th) * om, abs(th), z, z, z, z, z
    if code >= 11 and code <= 13:
        k = float(code - 10)
        return math.sin(k * th), k * math.cos(k * th), z, z, z, z, z, z
    if code == 14:
        return math.cos(th), -math.sin(th), z, z, z, z, z, z
    if code == 15:
        return th, 1.0, z, z, z, z, z, z
    if code == 16:
        return th * th * th, 3.0 * th * th, z, z, z, z, z, z
    if code == 17:
        t2 = th * th
        return t2 * t2 * th, 5.0 * t2 * t2, z, z, z, z, z, z
    return _basis_d_inputs(code, th, om, other, ts, tg, us, ug, tf, wc)


@njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _basis_d_inputs(code, th, om, other, ts, tg, us, ug, tf, wc):
    """:func:`_basis_d` for the codes from 18 on (inputs, the other joint, shapes in the
    angle)."""
    z = 0.0
    if code == 18:
        return ug, z, z, z, z, z, z, 1.0
    if code == 19:
        return us, z, z, z, z, z, 1.0, z
    if code == 20:
        return ug * th, ug, z, z, z, z, z, th
    if code == 21:
        return ug * om, z, ug, z, z, z, z, om
    if code == 22:
        return us * th, us, z, z, z, z, th, z
    if code == 23:
        return us * om, z, us, z, z, z, om, z
    if code == 27:
        return other, z, z, 1.0, z, z, z, z
    if code == 28:
        s, ds = sign_d(other, wc)
        return s, z, z, ds, z, z, z, z
    if code == 29:
        return ts, z, z, z, 1.0, z, z, z
    if code == 30:
        return tg, z, z, z, z, 1.0, z, z
    if code == 31:
        return 1.0, z, z, z, z, z, z, z
    if code == 32 or code == 33:
        s, ds = sign_d(om, wc)
        a = th * th if code == 32 else abs(th)
        da = 2.0 * th if code == 32 else _sgn(th)
        return a * s, da * s, a * ds, z, z, z, z, z
    if (code >= 34 and code <= 36) or code == 40:
        s, ds = sign_d(om, wc)
        w = 0.05 if code == 40 else (0.03 if code == 34 else (0.1 if code == 35 else 0.3))
        e, de = _gauss_d(th, w)
        return e * s, de * s, e * ds, z, z, z, z, z
    if code == 41:
        a = 1.0 - math.exp(-3.0 * tf)
        return a * om, z, a, z, z, z, z, z
    if code == 42:
        c = math.cos(4.0 * th)
        return c * om, -4.0 * math.sin(4.0 * th) * om, c, z, z, z, z, z
    return z, z, z, z, z, z, z, z
