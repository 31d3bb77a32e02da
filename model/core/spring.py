"""The magnetic spring behind the belt drive (docs/model.md).

    theta_mag = N_2 theta_rel - theta_s
    T_s(theta)  spring torque curve: T_peak sin(theta) by default, or a measured table
    k_rel = T_s(theta_mag) / theta_mag          secant stiffness (T_s'(0) at theta_mag = 0)
    k_eq  = 1 / (1/k_backlash + 1/k_rel)        springs in series
    tau_s = -N_2 k_eq theta_mag                 torque on the pendulum

A measured table (angle >= 0, torque) is interpolated with a monotone-preserving cubic
(PCHIP) and extended as an odd function; past the last tabulated angle the torque is held
at its last value. ``k_avg`` is the least-squares slope through the origin of T_s over
[0 deg, 45 deg] (34.77 N m/rad for the default curve).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import PchipInterpolator

from .errors import ParameterError

__all__ = ["SpringCurve", "k_eq", "k_avg", "spring_force", "spring_stiffness_slope"]

_KAVG_RANGE = np.deg2rad(45.0)
_GL_X, _GL_W = np.polynomial.legendre.leggauss(64)


@dataclass(frozen=True)
class SpringCurve:
    """Restoring-torque curve T_s(theta) of the magnetic spring (theta in rad, torque N m).

    ``kind`` is ``"sine"`` (T_peak sin theta, T_peak taken from the parameter set) or
    ``"table"`` (``angle`` rad, ``torque`` N m, angle >= 0 and strictly increasing).
    """

    kind: str = "sine"
    angle: tuple[float, ...] = ()
    torque: tuple[float, ...] = ()
    _pp: PchipInterpolator | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        if self.kind == "sine":
            if self.angle or self.torque:
                raise ParameterError("spring: a 'sine' curve takes no angle/torque table", "spring")
            return
        if self.kind != "table":
            raise ParameterError(
                f"spring: unknown kind {self.kind!r}: expected 'sine' or 'table'", "spring"
            )
        ang = np.asarray(self.angle, dtype=float)
        tq = np.asarray(self.torque, dtype=float)
        if ang.ndim != 1 or ang.shape != tq.shape or ang.size < 3:
            raise ParameterError(
                "spring: the table needs matching angle and torque lists of at least 3 points",
                "spring",
            )
        if not (np.all(np.isfinite(ang)) and np.all(np.isfinite(tq))):
            raise ParameterError("spring: the table has a non-finite angle or torque", "spring")
        if ang[0] < 0 or np.any(np.diff(ang) <= 0):
            bad = int(np.argmax(np.diff(ang) <= 0)) + 1 if ang[0] >= 0 else 0
            raise ParameterError(
                f"spring: table angles must start at >= 0 and increase strictly (entry {bad})",
                "spring",
            )
        if ang[0] > 0:  # an odd curve passes through the origin
            ang = np.concatenate([[0.0], ang])
            tq = np.concatenate([[0.0], tq])
        elif abs(tq[0]) > 1e-9 * max(1.0, np.max(np.abs(tq))):
            raise ParameterError(
                f"spring: an odd curve has zero torque at angle 0, the table has {tq[0]:g} N m",
                "spring",
            )
        else:
            tq = tq.copy()
            tq[0] = 0.0
        object.__setattr__(self, "angle", tuple(float(a) for a in ang))
        object.__setattr__(self, "torque", tuple(float(v) for v in tq))
        object.__setattr__(self, "_pp", PchipInterpolator(ang, tq, extrapolate=False))

    # ---- constructors and JSON -------------------------------------------------------
    @classmethod
    def sine(cls) -> "SpringCurve":
        """The default curve T_peak sin(theta)."""
        return cls("sine")

    @classmethod
    def table(cls, angle, torque, *, angle_unit: str = "rad") -> "SpringCurve":
        """A measured curve; ``angle_unit`` is ``"rad"`` or ``"deg"``."""
        ang = np.asarray(angle, dtype=float)
        if angle_unit == "deg":
            ang = np.deg2rad(ang)
        elif angle_unit != "rad":
            raise ParameterError(f"spring: unknown angle unit {angle_unit!r}", "spring")
        return cls("table", tuple(ang.tolist()), tuple(np.asarray(torque, float).tolist()))

    def to_dict(self) -> dict:
        if self.kind == "sine":
            return {"kind": "sine"}
        return {"kind": "table", "angle_rad": list(self.angle), "torque_Nm": list(self.torque)}

    @classmethod
    def from_dict(cls, data: dict | None) -> "SpringCurve":
        if not data:
            return cls.sine()
        kind = data.get("kind", "sine")
        if kind == "sine":
            return cls.sine()
        if "angle_deg" in data:
            return cls.table(data["angle_deg"], data.get("torque_Nm", []), angle_unit="deg")
        return cls.table(data.get("angle_rad", []), data.get("torque_Nm", []))

    # ---- evaluation ------------------------------------------------------------------
    def torque_at(self, theta, t_peak: float):
        """T_s(theta) in N m for angles in rad (array or scalar)."""
        th = np.asarray(theta, dtype=float)
        if self.kind == "sine":
            return t_peak * np.sin(th)
        assert self._pp is not None  # a table curve has its interpolant (__post_init__)
        a = np.abs(th)
        amax = self.angle[-1]
        val = self._pp(np.minimum(a, amax))
        return np.sign(th) * val

    def slope_at(self, theta, t_peak: float):
        """dT_s/dtheta in N m/rad."""
        th = np.asarray(theta, dtype=float)
        if self.kind == "sine":
            return t_peak * np.cos(th)
        assert self._pp is not None
        a = np.abs(th)
        d = self._pp.derivative()(np.minimum(a, self.angle[-1]))
        return np.where(a > self.angle[-1], 0.0, d)

    def slope_at_zero(self, t_peak: float) -> float:
        """T_s'(0), the secant stiffness k_rel at theta_mag = 0."""
        return float(self.slope_at(0.0, t_peak))

    def compiled(self):
        """(kind code, knots, PPoly coefficients) for the compiled core."""
        if self.kind == "sine":
            return 0, np.zeros(2), np.zeros((4, 1))
        pp = self._pp
        return 1, np.ascontiguousarray(pp.x, dtype=float), np.ascontiguousarray(pp.c, dtype=float)


def k_avg(curve: SpringCurve, t_peak: float) -> float:
    """Least-squares slope through the origin of T_s over [0, 45 deg], N m/rad.

    k = int_0^a theta T_s(theta) dtheta / int_0^a theta^2 dtheta, a = 45 deg, by
    64-point Gauss-Legendre quadrature. Memoised per (curve, T_peak): every parameter
    vector needs it, and an identification builds tens of thousands of them.
    """
    return _k_avg(curve, float(t_peak))


@functools.lru_cache(maxsize=256)
def _k_avg(curve: SpringCurve, t_peak: float) -> float:
    x, w = _GL_X, _GL_W
    a = _KAVG_RANGE
    th = 0.5 * a * (x + 1.0)
    num = 0.5 * a * np.sum(w * th * curve.torque_at(th, t_peak))
    return float(num / (a**3 / 3.0))


def k_eq(k_backlash: float, k_rel):
    """Series stiffness 1/(1/k_backlash + 1/k_rel); zero where k_rel is zero."""
    k_rel = np.asarray(k_rel, dtype=float)
    return k_backlash * k_rel / (k_backlash + k_rel)


def spring_force(theta_mag, curve: SpringCurve, t_peak: float, k_backlash: float, delta=0.0,
                 k_3=0.0):
    """S(theta_mag) = k_eq(theta_mag) * theta_mag in N m (tau_s = -N_2 S).

    ``delta`` (rad) is the backlash dead zone and ``k_3`` (N m/rad^3) the cubic spring term
    of the effect catalogue; both zero by default.
    """
    th = np.asarray(theta_mag, dtype=float)
    if delta > 0:
        th = np.sign(th) * np.maximum(np.abs(th) - delta, 0.0)
    ts = curve.torque_at(th, t_peak) + k_3 * th**3
    small = np.abs(th) < 1e-9
    safe = np.where(small, 1.0, th)
    k_rel = np.where(small, curve.slope_at_zero(t_peak), ts / safe)
    return k_eq(k_backlash, k_rel) * th


def spring_stiffness_slope(theta_mag, curve: SpringCurve, t_peak: float, k_backlash: float,
                           delta=0.0, k_3=0.0):
    """dS/dtheta_mag in N m/rad: kb (kb T' theta^2 + T^2) / (kb theta + T)^2."""
    th = np.asarray(theta_mag, dtype=float)
    inside = np.zeros_like(th, dtype=bool)
    if delta > 0:
        inside = np.abs(th) <= delta
        th = np.sign(th) * np.maximum(np.abs(th) - delta, 0.0)
    ts = curve.torque_at(th, t_peak) + k_3 * th**3
    dts = curve.slope_at(th, t_peak) + 3.0 * k_3 * th**2
    kb = k_backlash
    small = np.abs(th) < 1e-6
    k0 = curve.slope_at_zero(t_peak)
    den = kb * th + ts
    safe = np.where(small, 1.0, den)
    val = np.where(small, kb * k0 / (kb + k0), kb * (kb * dts * th**2 + ts**2) / safe**2)
    return np.where(inside, 0.0, val)
