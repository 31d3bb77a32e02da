"""Effects a configuration's own parameters reproduce exactly: what no data can show.

Two sensor-side entries of SPEC section 10 have, in the ``swing`` configuration, an exact
equivalent among the baseline's own parameters (the equations of :mod:`model.core.dynamics`;
``tests/model/gap/test_structural.py`` checks each by simulation):

- ``angle_offset@swing``: the swing's gravity torque -m g (L_y sin th - L_x cos th) of the
  true angle th = phi - theta_0 is, in the measured angle phi, the same torque with the
  centre-of-mass vector (L_y, L_x) rotated by theta_0; nothing else in ``swing`` sees the
  angle itself.
- ``input_gain@tau_swing``: a model driven by column / (1 + g) is, multiplied through by
  1 + g, the model driven by the column with J_tot, b_1, mu_1 and the gravity torque
  (L_y, L_x, m_tot only entering through m_tot L) scaled by 1 + g.

:func:`absorbed` gives the baseline values that reproduce such an effect, or None when the
configuration has no exact equivalent or the equivalent lies outside the parameters'
bounds (an identification cannot reach it, so the effect leaves a gap there). The gap
diagnosis reports these as effects its verdict cannot exclude (``verdict.cannot_exclude``);
the benchmark matrix counts a case whose effect is absorbed as one no method could name.
"""

from __future__ import annotations

import math

from ..core.effects import Effect
from ..core.params import ParamSet

__all__ = ["EXACT", "absorbed", "cannot_exclude"]

#: (config, effect, location) -> the baseline parameters that absorb it exactly
EXACT = {
    ("swing", "angle_offset", "swing"): ("L_y", "L_x"),
    ("swing", "input_gain", "tau_swing"): ("J_tot", "b_1", "mu_1", "L_y", "L_x"),
}


def _equivalent(params: ParamSet, effect: Effect) -> dict:
    if effect.name == "angle_offset":
        t0 = float(effect.params["theta_0"])
        ly, lx = params["L_y"], params["L_x"]
        return {"L_y": ly * math.cos(t0) - lx * math.sin(t0),
                "L_x": ly * math.sin(t0) + lx * math.cos(t0)}
    scale = 1.0 + float(effect.params["g"])
    return {n: params[n] * scale for n in EXACT[(params.config, effect.name, effect.location)]}


def absorbed(params: ParamSet, effect: Effect) -> dict | None:
    """The values of ``params``' own parameters with which the model without ``effect``
    has the same outputs as ``params`` with it, or None: no exact equivalent in this
    configuration, or one outside the parameters' bounds."""
    if (params.config, effect.name, effect.location) not in EXACT:
        return None
    values = _equivalent(params, effect)
    inside = all(params.bound(n)[0] <= v <= params.bound(n)[1] for n, v in values.items())
    return values if inside else None


def cannot_exclude(config: str, free) -> list[dict]:
    """The catalogue entries a baseline with these free parameters absorbs exactly
    (within bounds), each with the parameters that absorb it: a verdict ``none`` in
    ``config`` does not exclude them."""
    free = set(free)
    return [{"effect": eff, "location": loc, "absorbed_by": list(names)}
            for (cfg, eff, loc), names in EXACT.items()
            if cfg == config and set(names) <= free]
