"""The unmodelled-effect catalogue (SPEC section 10).

The same names serve the bench emulator (to put an effect into synthetic data) and the gap
diagnosis (to name the effect behind a residual). Each effect acts only in the
``nonlinear`` variant, through slots of the parameter vector that are zero when absent.

| effect              | location           | parameters                |
|---------------------|--------------------|---------------------------|
| quadratic_drag      | swing, pendulum    | c_q  N m s^2/rad^2        |
| stribeck_friction   | swing, pendulum    | d_mu N m, v_s rad/s       |
| backlash            | pendulum           | delta rad                 |
| spring_stiffness    | pendulum           | k_3  N m/rad^3            |
| input_delay         | tau_swing, tau_gen | d s                       |
| cogging_torque      | pendulum           | A N m, n per rev          |
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

from . import layout as L
from .errors import ParameterError

__all__ = ["Effect", "CATALOGUE", "parse_effect", "effect_slots", "locations_in",
           "qualified", "split_qualified"]


@dataclass(frozen=True)
class EffectSpec:
    name: str
    locations: tuple[str, ...]
    params: tuple[str, ...]
    units: tuple[str, ...]
    description: str
    #: per location, the vector slot of each parameter
    slots: Mapping[str, tuple[int, ...]]
    #: physical limits: lower bound of each parameter (inclusive unless "positive")
    positive: tuple[bool, ...]
    #: the range a diagnosis searches for each parameter (SI)
    search: tuple[tuple[float, float], ...] = ()


CATALOGUE: dict[str, EffectSpec] = {
    "quadratic_drag": EffectSpec(
        "quadratic_drag", ("swing", "pendulum"), ("c_q",), ("N m s^2/rad^2",),
        "joint torque -c_q w|w|", {"swing": (L.CQ_SW,), "pendulum": (L.CQ_PD,)}, (False,),
        ((0.0, 20.0),)),
    "stribeck_friction": EffectSpec(
        "stribeck_friction", ("swing", "pendulum"), ("d_mu", "v_s"), ("N m", "rad/s"),
        "Coulomb level mu -> mu + d_mu exp(-(w/v_s)^2)",
        {"swing": (L.DMU_SW, L.VS_SW), "pendulum": (L.DMU_PD, L.VS_PD)}, (False, True),
        ((0.0, 5.0), (1e-3, 2.0))),
    "backlash": EffectSpec(
        "backlash", ("pendulum",), ("delta",), ("rad",),
        "dead zone on the spring shaft of half-width delta", {"pendulum": (L.DELTA,)},
        (False,), ((0.0, 0.2),)),
    "spring_stiffness": EffectSpec(
        "spring_stiffness", ("pendulum",), ("k_3",), ("N m/rad^3",),
        "spring curve T_s -> T_s + k_3 theta^3", {"pendulum": (L.K3,)}, (None,),
        ((-100.0, 100.0),)),
    "input_delay": EffectSpec(
        "input_delay", ("tau_swing", "tau_gen"), ("d",), ("s",),
        "that input is applied d seconds late", {"tau_swing": (L.D_SW,), "tau_gen": (L.D_GEN,)},
        (False,), ((0.0, 0.2),)),
    "cogging_torque": EffectSpec(
        "cogging_torque", ("pendulum",), ("A", "n"), ("N m", "per rev"),
        "joint torque -A sin(n theta_rel)", {"pendulum": (L.COG_A, L.COG_N)}, (False, True),
        ((0.0, 5.0), (5.0, 60.0))),
}

#: which locations exist in which configuration
_CONFIG_LOCATIONS = {
    "swing": ("swing", "tau_swing"),
    "pendulum": ("pendulum", "tau_gen"),
    "system": ("swing", "pendulum", "tau_swing", "tau_gen"),
}


@dataclass(frozen=True)
class Effect:
    """One catalogue effect at one location with its parameter values (SI)."""

    name: str
    location: str
    params: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self):
        spec = CATALOGUE.get(self.name)
        if spec is None:
            raise ParameterError(f"unknown effect {self.name!r}; the catalogue has "
                                 f"{', '.join(CATALOGUE)}", "effect")
        if self.location not in spec.locations:
            raise ParameterError(f"effect {self.name} applies at {', '.join(spec.locations)},"
                                 f" not {self.location!r}", "location")
        vals = dict(self.params)
        unknown = set(vals) - set(spec.params)
        if unknown:
            raise ParameterError(f"effect {self.name} has no parameter "
                                 f"{sorted(unknown)[0]!r}; its parameters are "
                                 f"{', '.join(spec.params)}", sorted(unknown)[0])
        missing = [p for p in spec.params if p not in vals]
        if missing:
            raise ParameterError(f"effect {self.name} needs {', '.join(missing)}", missing[0])
        clean = {}
        for p, pos in zip(spec.params, spec.positive):
            v = vals[p]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(f"effect {self.name}: {p} must be a finite number", p)
            v = float(v)
            if pos is True and not v > 0:
                raise ParameterError(f"effect {self.name}: {p} must be > 0, got {v:g}", p)
            if pos is False and v < 0:
                raise ParameterError(f"effect {self.name}: {p} must be >= 0, got {v:g}", p)
            clean[p] = v
        object.__setattr__(self, "params", MappingProxyType(clean))

    def check_config(self, config: str) -> None:
        if self.location not in _CONFIG_LOCATIONS[config]:
            raise ParameterError(f"effect {self.name} at {self.location} does not exist in "
                                 f"config {config!r}", "location")

    def apply(self, vector) -> None:
        """Write this effect's parameters into a parameter vector (in place)."""
        spec = CATALOGUE[self.name]
        for p, slot in zip(spec.params, spec.slots[self.location]):
            vector[slot] = self.params[p]

    def to_dict(self) -> dict:
        return {"effect": self.name, "location": self.location, "params": dict(self.params)}

    @classmethod
    def from_dict(cls, d: Mapping) -> "Effect":
        try:
            return cls(d["effect"], d["location"], dict(d.get("params", {})))
        except KeyError as exc:
            raise ParameterError(f"an effect needs 'effect' and 'location' ({exc} missing)",
                                 "effect") from None

    @property
    def label(self) -> str:
        vals = ",".join(f"{k}={v:g}" for k, v in self.params.items())
        return f"{self.name}:{self.location}:{vals}"


def parse_effect(text: str) -> Effect:
    """Parse ``NAME:LOCATION:param=value,...`` (the CLI form)."""
    parts = text.split(":")
    if len(parts) != 3:
        raise ParameterError(f"--effect {text!r}: expected NAME:LOCATION:param=value,...",
                             "effect")
    name, loc, body = parts
    params = {}
    for item in filter(None, body.split(",")):
        if "=" not in item:
            raise ParameterError(f"--effect {text!r}: {item!r} is not param=value", "effect")
        k, v = item.split("=", 1)
        try:
            params[k.strip()] = float(v)
        except ValueError:
            raise ParameterError(f"--effect {text!r}: {v!r} is not a number", k.strip()) from None
    return Effect(name.strip(), loc.strip(), params)


def locations_in(config: str) -> tuple[str, ...]:
    """The effect locations that exist in ``config``."""
    return _CONFIG_LOCATIONS[config]


def qualified(name: str, location: str, param: str) -> str:
    """The name an estimable effect parameter goes by: ``NAME:LOCATION:param``."""
    return f"{name}:{location}:{param}"


def split_qualified(text: str) -> tuple[str, str, str]:
    """(effect, location, param) of a qualified effect parameter name."""
    parts = text.split(":")
    if len(parts) != 3 or parts[0] not in CATALOGUE or parts[2] not in CATALOGUE[parts[0]].params:
        raise ParameterError(f"{text!r} is not an effect parameter (NAME:LOCATION:param, e.g. "
                             f"quadratic_drag:pendulum:c_q)", text)
    if parts[1] not in CATALOGUE[parts[0]].locations:
        raise ParameterError(f"effect {parts[0]} applies at "
                             f"{', '.join(CATALOGUE[parts[0]].locations)}, not {parts[1]!r}", text)
    return parts[0], parts[1], parts[2]


def effect_slots(effect: Effect) -> dict[str, int]:
    """Parameter name -> vector slot, for effect parameters to be estimated."""
    spec = CATALOGUE[effect.name]
    return dict(zip(spec.params, spec.slots[effect.location]))
