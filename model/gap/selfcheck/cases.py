"""The hidden cases of the self-checks: true parameters and effects drawn at realistic sizes.

Each case draws true parameters around the defaults (each estimable physical parameter
times U(0.92, 1.08), inside its bounds: :func:`perturbed_truth`), then no effect, one effect
or two effects of the catalogue at a random location with a realistic magnitude
(:data:`MAGNITUDES`). The case mix is one no-effect case in four, one two-effect case in
eight, the rest single.

:func:`draw_case` draws from the rig-side entries of :data:`MAGNITUDES` by default (the
pool the recorded benchmarks used: the same seed gives the same case); ``pool`` widens it
to the sensor-side entries (:data:`ALL_KEYS`), ``effect`` fixes the effect, ``magnitude``
multiplies every size parameter (not the shape parameters, :data:`SHAPE_PARAMS`) and
``spread=False`` puts the size parameters at the lower end of their range (times
``magnitude``) instead of drawing them inside it, for the matrix and the detection ladder
(:mod:`model.gap.selfcheck.matrix`, :mod:`model.gap.selfcheck.detection`). Every signed
catalogue parameter (``positive`` entry None) gets a random sign.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ...core.effects import CATALOGUE, Effect, is_sensor, locations_in
from ...core.errors import ConfigError
from ...core.params import default_params, param_specs
from ..pipeline.key import Key

__all__ = ["MAGNITUDES", "RIG_KEYS", "ALL_KEYS", "SHAPE_PARAMS", "COULOMB", "draw_case",
           "size_range", "perturbed_truth"]

#: realistic ranges (SI) of each effect's parameters, drawn log-uniform (a random sign for
#: every signed catalogue parameter); "mu" scales a Stribeck excess by that joint's Coulomb
#: level
MAGNITUDES: dict[Key, dict[str, Any]] = {
    Key("quadratic_drag", "pendulum"): {"c_q": (0.05, 0.3)},
    Key("quadratic_drag", "swing"): {"c_q": (0.15, 0.8)},
    Key("stribeck_friction", "pendulum"): {"d_mu": ("mu", 0.6, 1.5), "v_s": (0.02, 0.2)},
    Key("stribeck_friction", "swing"): {"d_mu": ("mu", 0.6, 1.5), "v_s": (0.02, 0.2)},
    Key("backlash", "pendulum"): {"delta": (0.006, 0.03)},
    Key("spring_stiffness", "pendulum"): {"k_3": (2.0, 8.0)},
    Key("input_delay", "tau_swing"): {"d": (0.008, 0.04)},
    Key("input_delay", "tau_gen"): {"d": (0.008, 0.04)},
    Key("cogging_torque", "pendulum"): {"A": (0.03, 0.15), "n": "even 6-24"},
    Key("input_gain", "tau_swing"): {"g": (0.02, 0.08)},
    Key("input_gain", "tau_gen"): {"g": (0.02, 0.08)},
    Key("angle_offset", "swing"): {"theta_0": (0.005, 0.03)},
    Key("angle_offset", "pendulum"): {"theta_0": (0.005, 0.03)},
    # a transducer's zero drift: a few hundredths of the generator's RMS torque, a tenth of
    # an N m on the swing's
    Key("input_offset", "tau_swing"): {"b_0": (0.05, 0.5)},
    Key("input_offset", "tau_gen"): {"b_0": (0.01, 0.1)},
    # a drive's velocity estimator filtered at 50-300 Hz
    Key("velocity_lag", "swing"): {"tau_v": (0.0005, 0.003)},
    Key("velocity_lag", "pendulum"): {"tau_v": (0.0005, 0.003)},
}
#: parameters that set an effect's shape, not its size: ``magnitude`` leaves them alone
SHAPE_PARAMS = frozenset({"v_s", "n"})
_SENSOR_SIDE = frozenset(n for n in CATALOGUE if is_sensor(n))
#: draw_case's default pool: the rig-side entries, the pool of the recorded benchmarks
RIG_KEYS = tuple(k for k in MAGNITUDES if k.effect not in _SENSOR_SIDE)
#: every entry, the sensor-side ones included
ALL_KEYS = tuple(MAGNITUDES)

#: the Coulomb level parameter of each joint (a Stribeck excess is drawn in its units)
COULOMB = {"pendulum": "mu_2", "swing": "mu_1"}
_STRUCTURAL = {"m_1", "m_2", "m_tot", "L_y", "L_x", "r_y", "r_x", "r_2", "theta_s"}


def _signed(name: str, param: str) -> bool:
    """Whether the catalogue leaves this parameter's sign free (``positive`` entry None)."""
    spec = CATALOGUE[name]
    return spec.positive[spec.params.index(param)] is None


def size_range(key) -> tuple[float, float]:
    """(lower, upper) end of the range of the effect's size parameter (its first
    non-shape parameter; a Stribeck excess in units of that joint's Coulomb level)."""
    for p, spec in MAGNITUDES[Key(*key)].items():
        if p not in SHAPE_PARAMS:
            return (spec[1], spec[2]) if spec[0] == "mu" else (spec[0], spec[1])
    raise KeyError(f"{key} has no size parameter")


def _draw_effect(rng, config, key, truth, magnitude=1.0, spread=True):
    name, loc = key
    params = {}
    for p, spec in MAGNITUDES[key].items():
        size = p not in SHAPE_PARAMS
        if spec == "even 6-24":
            params[p] = float(2 * rng.integers(3, 13))
        elif spec[0] == "mu":
            mu_name = COULOMB[loc] if COULOMB[loc] in truth.values else "mu_1"
            share = rng.uniform(spec[1], spec[2]) if spread else spec[1]
            params[p] = float(truth[mu_name] * share) * (magnitude if size else 1.0)
        else:
            v = float(np.exp(rng.uniform(np.log(spec[0]), np.log(spec[1]))))
            if size:
                v = (v if spread else float(spec[0])) * magnitude
            if _signed(name, p) and rng.random() < 0.5:
                v = -v
            params[p] = v
    return Effect(name, loc, params)


def perturbed_truth(rng, config):
    """The defaults with each estimable physical parameter x U(0.92, 1.08), in bounds."""
    base = default_params(config)
    specs = {s.name: s for s in param_specs(config)}
    changes = {}
    for n in base.names:
        if n in _STRUCTURAL or specs[n].constant:
            continue
        lo, hi = base.bounds[n]
        changes[n] = float(min(max(base[n] * rng.uniform(0.92, 1.08), lo), hi))
    return base.replace(**changes)


def draw_case(config: str, seed: int, kind: str | None = None, *, magnitude: float = 1.0,
              spread: bool = True, effect: tuple[str, str] | Key | None = None,
              pool=None) -> dict:
    """One hidden case: {"truth": ParamSet, "effects": [Effect], "kind", "seed",
    "magnitude"}.

    ``kind``: none/single/two (default drawn); ``effect``: the (effect, location) of the
    (first) effect (default drawn from ``pool``, default :data:`RIG_KEYS`); ``magnitude``
    multiplies each size parameter; ``spread=False``: size parameters at the lower end of
    their range (times ``magnitude``) rather than drawn log-uniform inside it.
    """
    if not (np.isfinite(magnitude) and magnitude > 0):
        raise ConfigError(f"magnitude must be a positive factor, got {magnitude!r}")
    if effect is not None and tuple(effect) not in MAGNITUDES:
        raise ConfigError(f"no magnitude range for effect {effect!r}; known: "
                          + ", ".join(k.label for k in MAGNITUDES))
    if effect is not None and kind == "none":
        raise ConfigError("a 'none' case cannot have an effect")
    rng = np.random.default_rng(seed)
    truth = perturbed_truth(rng, config)
    if kind is None and effect is not None:
        kind = "single"
    if kind is None:
        u = rng.random()
        kind = "none" if u < 0.25 else ("two" if u < 0.375 else "single")
    locs = set(locations_in(config))
    keys = [k for k in (RIG_KEYS if pool is None else pool)
            if k.location in locs and k.effect in CATALOGUE]
    effects = []
    if kind != "none":
        first = Key(*effect) if effect is not None else keys[rng.integers(len(keys))]
        if first[1] not in locs:
            raise ConfigError(f"{first[0]} at {first[1]} does not exist in config {config!r}")
        effects.append(_draw_effect(rng, config, first, truth, magnitude, spread))
        if kind == "two":
            rest = [k for k in keys if k != first]
            effects.append(_draw_effect(rng, config, rest[rng.integers(len(rest))], truth,
                                        magnitude, spread))
    return {"truth": truth.replace(effects=effects), "effects": effects, "kind": kind,
            "seed": seed, "magnitude": magnitude}
