"""Effects a configuration's own parameters reproduce exactly: what no data can show.

Two sensor-side entries of the effect catalogue have, in the ``swing`` configuration, an exact
equivalent among the baseline's own parameters (the equations of :mod:`model.core.dynamics`;
``tests/model/gap/test_structural.py`` checks each by simulation):

- ``angle_offset@swing``: the swing's gravity torque -m g (L_y sin th - L_x cos th) of the
  true angle th = phi - theta_0 is, in the measured angle phi, the same torque with the
  centre-of-mass vector (L_y, L_x) rotated by theta_0; nothing else in ``swing`` sees the
  angle itself.
- ``input_gain@tau_swing``: a model driven by column / (1 + g) is, multiplied through by
  1 + g, the model driven by the column with J_tot, b_1, mu_1 and the gravity torque
  (L_y, L_x, m_tot only entering through m_tot L) scaled by 1 + g.

The other two sensor-side entries have no exact equivalent; :data:`CONFOUNDED` says which
baseline parameters each is nearly the same as, per configuration (nearly: the screen
reports the share it finds aliased, ``aliased_share``; the refit of the entry frees those
parameters, :data:`model.gap.pipeline.screen.JOINT_PARAMS`):

- ``input_offset@tau_gen`` (pendulum, system): a constant generator-torque offset drives
  the model with a constant torque -N_1 b_0 on the pendulum joint (in ``system`` with its
  reaction on the swing, as the spring's), which shifts the pendulum's static equilibrium
  as theta_s does: a shift of theta_s changes the spring torque N_2 T_s(N_2 theta_rel -
  theta_s) by N_2 k_s dtheta_s, a constant only where the spring curve is linear. The two
  differ through the spring curve's and the gravity torque's nonlinearity over the motion.
  (``angle_offset@pendulum`` is nearly theta_s too, so the three are nearly one model.)
- ``input_offset@tau_swing`` (swing, system): a constant swing-torque offset -b_0 shifts
  the swing's static equilibrium as the rest angle term m g L_x cos(theta_1) of its
  gravity torque does (dL_x = -b_0 / (m g), m = m_tot in swing, m_1 in system): the same to
  first order in the swing angle, different through 1 - cos(theta_1).
- ``velocity_lag`` (swing, pendulum): the filter acts on the velocity channel of its joint
  only and leaves the angle as it is, while every baseline parameter that changes a
  velocity changes the angle with it (the angle is the integral of the true velocity). So
  no baseline parameter is confounded with it where the angle is measured, which every
  configuration does (:data:`model.core.configs.MEASURED`): it is separable, an empty
  entry. (An input delay lags the velocity too, but it delays the angle with it.)

In ``system`` the two encoder offsets are one (:data:`EQUIVALENT`, :func:`equivalent`): an
offset on the swing angle is an offset on the relative angle with the swing's centre-of-mass
pairs rotated and theta_s moved, so a verdict naming either names both.

:func:`absorbed` gives the baseline values that reproduce such an effect, or None when the
configuration has no exact equivalent or the equivalent lies outside the parameters'
bounds (an identification cannot reach it, so the effect leaves a gap there). The gap
diagnosis reports these as effects its verdict cannot exclude (``verdict.cannot_exclude``);
the benchmark matrix counts a case whose effect is absorbed as one no method could name.
"""

from __future__ import annotations

import math

from ...core.effects import Effect
from ...core.params import ParamSet
from .key import Key

__all__ = ["EXACT", "EQUIVALENT", "CONFOUNDED", "confounded", "absorbed", "cannot_exclude",
           "equivalent", "equivalent_keys", "equivalent_rows"]

#: (config, effect, location) -> the baseline parameters that absorb it exactly
EXACT = {
    ("swing", "angle_offset", "swing"): ("L_y", "L_x"),
    ("swing", "input_gain", "tau_swing"): ("J_tot", "b_1", "mu_1", "L_y", "L_x"),
}


#: (config, effect, location) -> the baseline parameters the entry is nearly the same as,
#: with no exact equivalent (module docstring); () where the entry is separable from all
CONFOUNDED = {
    ("pendulum", "input_offset", "tau_gen"): ("theta_s",),
    ("system", "input_offset", "tau_gen"): ("theta_s",),
    ("swing", "input_offset", "tau_swing"): ("L_x",),
    ("system", "input_offset", "tau_swing"): ("L_x",),
    ("swing", "velocity_lag", "swing"): (),
    ("system", "velocity_lag", "swing"): (),
    ("pendulum", "velocity_lag", "pendulum"): (),
    ("system", "velocity_lag", "pendulum"): (),
}


def confounded(config: str, key) -> tuple[str, ...]:
    """The baseline parameters :data:`CONFOUNDED` names for ``key`` (effect, location) in
    ``config`` (the exactly absorbing ones of :data:`EXACT` where there are such), () for
    none."""
    k = (config, *key)
    return EXACT.get(k) or CONFOUNDED.get(k, ())


#: (config, effect, location) -> the other entry that, with some of the baseline's own
#: parameters changed, gives the same outputs, and those parameters
EQUIVALENT = {
    ("system", "angle_offset", "swing"): (Key("angle_offset", "pendulum"),
                                          ("L_y", "L_x", "r_y", "r_x", "theta_s")),
    ("system", "angle_offset", "pendulum"): (Key("angle_offset", "swing"),
                                             ("L_y", "L_x", "r_y", "r_x", "theta_s")),
}


def _rotated(y, x, t0):
    """(y, x) of a (sin, cos) gravity pair, -(y sin th - x cos th), seen at th - t0."""
    return y * math.cos(t0) - x * math.sin(t0), y * math.sin(t0) + x * math.cos(t0)


def equivalent(params: ParamSet, effect: Effect) -> tuple[Effect, dict] | None:
    """The other entry and the values of ``params``' own parameters with which the model
    with it has the same outputs as ``params`` with ``effect`` (None: no such entry in
    this configuration, or values outside the bounds).

    In ``system`` an encoder offset theta_0 on the swing angle is one on the pendulum's
    relative angle: the pendulum's absolute angle theta_1 + theta_rel is then the same,
    the coupling m_12(theta_rel) and the swing's two gravity pairs (L_y, L_x) and
    (a, r_x), a = L_y - r_y, are the same functions once both pairs are rotated by
    theta_0 (m_11 sees only |(a, r_x)|), and the spring angle N_2 theta_rel - theta_s
    once theta_s is lowered by N_2 theta_0."""
    spec = EQUIVALENT.get((params.config, effect.name, effect.location))
    if spec is None:
        return None
    t0 = float(effect.params["theta_0"])
    sign = 1.0 if effect.location == "swing" else -1.0  # the map and its inverse
    ly, lx = _rotated(params["L_y"], params["L_x"], sign * t0)
    a, rx = params["L_y"] - params["r_y"], params["r_x"]
    # (a, r_x) enters G_1 as -(a sin th + r_x cos th): a (sin, cos) pair of the other sign
    a2, rx2 = _rotated(a, -rx, sign * t0)
    values = {"L_y": ly, "L_x": lx, "r_y": ly - a2, "r_x": -rx2,
              "theta_s": params["theta_s"] - sign * params["N_2"] * t0}
    if not all(params.bound(n)[0] <= v <= params.bound(n)[1] for n, v in values.items()):
        return None
    (name, loc), _ = spec
    return Effect(name, loc, {"theta_0": t0}), values


def equivalent_keys(config: str, key: Key) -> set[Key]:
    """The (effect, location) entries exactly equivalent to ``key`` in ``config``."""
    spec = EQUIVALENT.get((config, *key))
    return {spec[0]} if spec else set()


def equivalent_rows(config: str, key: Key) -> list[dict]:
    """The report's rows for the entries exactly equivalent to ``key`` in ``config``:
    the other entry, which it is equivalent to, and the parameters that move."""
    spec = EQUIVALENT.get((config, *key))
    if spec is None:
        return []
    (name, loc), moved = spec
    return [{"effect": name, "location": loc, "of": key.label, "with": list(moved)}]


def _equivalent(params: ParamSet, effect: Effect) -> dict:
    if effect.name == "angle_offset":
        ly, lx = _rotated(params["L_y"], params["L_x"], float(effect.params["theta_0"]))
        return {"L_y": ly, "L_x": lx}
    scale = 1.0 + float(effect.params["g"])
    return {n: params[n] * scale for n in EXACT[(params.config, effect.name, effect.location)]}


def _with_mass(params: ParamSet, values: dict) -> dict:
    """The swing's data see m_tot only through m_tot L_y and m_tot L_x (identification
    holds m_tot and moves it once a length reaches its bound): keep those products and
    pick the m_tot nearest its value whose lengths are within their bounds, if any (the
    swing's length bounds are positive: a product of the other sign has none)."""
    py, px = params["m_tot"] * values["L_y"], params["m_tot"] * values["L_x"]
    (ly0, ly1), (lx0, lx1), (m0, m1) = (params.bound(n) for n in ("L_y", "L_x", "m_tot"))
    if min(ly0, lx0) <= 0 or py <= 0 or px <= 0:
        return {**values, "m_tot": math.nan}
    lo, hi = max(m0, py / ly1, px / lx1), min(m1, py / ly0, px / lx0)
    if not lo <= hi:
        return {**values, "m_tot": math.nan}
    m = min(max(params["m_tot"], lo), hi)
    return {**values, "m_tot": m, "L_y": py / m, "L_x": px / m}


def absorbed(params: ParamSet, effect: Effect) -> dict | None:
    """The values of ``params``' own parameters with which the model without ``effect``
    has the same outputs as ``params`` with it, or None: no exact equivalent in this
    configuration, or one outside the parameters' bounds."""
    if (params.config, effect.name, effect.location) not in EXACT:
        return None
    values = _with_mass(params, _equivalent(params, effect))
    inside = all(params.bound(n)[0] <= v <= params.bound(n)[1] for n, v in values.items())
    return values if inside else None


def cannot_exclude(config: str, free) -> list[dict]:
    """The catalogue entries a baseline with these free parameters can absorb exactly
    (within the bounds, for effects small enough: :func:`absorbed` says which), each with
    the parameters that absorb it: a verdict ``none`` in ``config`` does not exclude them."""
    free = set(free)
    return [{"effect": eff, "location": loc, "absorbed_by": list(names)}
            for (cfg, eff, loc), names in EXACT.items()
            if cfg == config and set(names) <= free]
