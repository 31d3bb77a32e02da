"""The unmodelled-effect catalogue (docs/effects.md).

The same names serve the bench emulator (to put an effect into synthetic data) and the gap
diagnosis (to name the effect behind a residual). Each effect acts only in the
``nonlinear`` variant, through slots of the parameter vector that are zero when absent.

| effect              | location           | parameters                | side   |
|---------------------|--------------------|---------------------------|--------|
| quadratic_drag      | swing, pendulum    | c_q  N m s^2/rad^2        | rig    |
| stribeck_friction   | swing, pendulum    | d_mu N m, v_s rad/s       | rig    |
| backlash            | pendulum           | delta rad                 | rig    |
| spring_stiffness    | pendulum           | k_3  N m/rad^3            | rig    |
| input_delay         | tau_swing, tau_gen | d s                       | rig    |
| cogging_torque      | pendulum           | A N m, n per rev          | rig    |
| input_gain          | tau_swing, tau_gen | g (dimensionless, > -1)   | sensor |
| angle_offset        | swing, pendulum    | theta_0 rad               | sensor |
| input_offset        | tau_swing, tau_gen | b_0 N m                   | sensor |
| velocity_lag        | swing, pendulum    | tau_v s (>= 0)            | sensor |

Rig-side effects change the equations of motion (the compiled core reads their slots).
Sensor-side effects (:func:`is_sensor`) leave the rig as modelled and change what the data
say about it: the torque column reads (1 + g) x the applied torque + b_0, so the model is
driven by (column - b_0) / (1 + g); the joint's angle column reads the true angle + theta_0,
so the model's output angle is shifted by theta_0; the joint's velocity column is the true
velocity through a first-order low-pass of time constant tau_v (a drive's velocity
estimator), so the model's output velocity passes the same filter. They are applied around
the integrator by :mod:`model.sim.simulate`; the compiled core never reads their slots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

from . import layout as L
from .errors import ParameterError

__all__ = ["Effect", "EffectSpec", "CATALOGUE", "parse_effect", "effect_slots", "locations_in",
           "qualified", "split_qualified", "is_sensor"]


@dataclass(frozen=True)
class EffectSpec:
    name: str
    locations: tuple[str, ...]
    params: tuple[str, ...]
    units: tuple[str, ...]
    description: str
    #: per location, the vector slot of each parameter
    slots: Mapping[str, tuple[int, ...]]
    #: physical limits per parameter: True > 0, False >= 0, None signed (any finite value,
    #: unless ``above`` sets a limit)
    positive: tuple[bool | None, ...]
    #: the range a diagnosis searches for each parameter (SI)
    search: tuple[tuple[float, float], ...] = ()
    #: sensor-side (docs/effects.md, second table): the rig is as modelled, the data are not
    sensor: bool = False
    #: per parameter, a strict lower limit (value must be > it) or None; () for none
    above: tuple[float | None, ...] = ()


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
    "input_gain": EffectSpec(
        "input_gain", ("tau_swing", "tau_gen"), ("g",), ("1",),
        "that torque column reads (1 + g) x the applied torque",
        {"tau_swing": (L.G_SW,), "tau_gen": (L.G_GEN,)}, (None,), ((-0.5, 0.5),),
        sensor=True, above=(-1.0,)),
    "angle_offset": EffectSpec(
        "angle_offset", ("swing", "pendulum"), ("theta_0",), ("rad",),
        "that joint's angle column reads the true angle + theta_0",
        {"swing": (L.TH0_SW,), "pendulum": (L.TH0_PD,)}, (None,), ((-0.2, 0.2),),
        sensor=True),
    "input_offset": EffectSpec(
        "input_offset", ("tau_swing", "tau_gen"), ("b_0",), ("N m",),
        "that torque column reads the applied torque + b_0",
        {"tau_swing": (L.B0_SW,), "tau_gen": (L.B0_GEN,)}, (None,), ((-2.0, 2.0),),
        sensor=True),
    "velocity_lag": EffectSpec(
        "velocity_lag", ("swing", "pendulum"), ("tau_v",), ("s",),
        "that joint's velocity column is the true velocity through a first-order low-pass "
        "of time constant tau_v", {"swing": (L.TV_SW,), "pendulum": (L.TV_PD,)}, (False,),
        ((0.0, 0.02),), sensor=True),
}

#: which locations exist in which configuration
_CONFIG_LOCATIONS = {
    "swing": ("swing", "tau_swing"),
    "pendulum": ("pendulum", "tau_gen"),
    "system": ("swing", "pendulum", "tau_swing", "tau_gen"),
}


def _checked_value(spec: EffectSpec, i: int, v) -> float:
    """Parameter ``i`` of effect ``spec`` as a float, or :class:`ParameterError` naming it."""
    p, pos = spec.params[i], spec.positive[i]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ParameterError(f"effect {spec.name}: {p} must be a finite number", p)
    v = float(v)
    if pos is True and not v > 0:
        raise ParameterError(f"effect {spec.name}: {p} must be > 0, got {v:g}", p)
    if pos is False and v < 0:
        raise ParameterError(f"effect {spec.name}: {p} must be >= 0, got {v:g}", p)
    floor = spec.above[i] if spec.above else None
    if floor is not None and not v > floor:
        raise ParameterError(f"effect {spec.name}: {p} must be > {floor:g}, got {v:g}", p)
    return v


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
        clean = {p: _checked_value(spec, i, vals[p]) for i, p in enumerate(spec.params)}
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


def is_sensor(name: str) -> bool:
    """Whether catalogue effect ``name`` is sensor-side (changes the data, not the rig)."""
    spec = CATALOGUE.get(name)
    if spec is None:
        raise ParameterError(f"unknown effect {name!r}; the catalogue has "
                             f"{', '.join(CATALOGUE)}", "effect")
    return spec.sensor
