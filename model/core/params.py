"""Parameter sets of the three configurations (docs/parameters.md): names, defaults, bounds, units.

Defaults are the paper's Table A.1 "Estimated Value" column, bounds its Min/Max columns and
``initial`` its "Initial Value" column (the identification starting point). Angles are
stored in rad (``theta_s``: the paper's theta_0, given there in deg).

A :class:`ParamSet` is immutable; ``replace`` returns a new, validated set.

The paper's bounds are only the default: a user widens (or narrows) them with a mapping
``{name: [lower, upper]}`` (:func:`check_bounds`; CLI ``--bound m_2=0.5:30``, API
``"bounds": {"m_2": [0.5, 30]}``), which every value is then checked against and which an
identification searches within. A bound beyond physical sense (a mass <= 0, a friction
< 0, lower >= upper, not a finite number) is refused naming the parameter.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np

from . import layout
from .configs import check_config
from .effects import CATALOGUE, Effect, split_qualified
from .errors import ParameterError
from .spring import SpringCurve, k_avg
from .terms import JOINTS, KINDS, MAX_TERMS, Term, is_term_name, split_term

__all__ = [
    "ParamSpec", "ParamSet", "param_specs", "default_params", "initial_params", "CONSTANTS",
    "check_bounds",
]

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: default and bounds (SI), unit, meaning, physical limit.

    ``limit`` is ``"positive"`` (> 0), ``"nonneg"`` (>= 0) or ``"any"``; a value or bound that
    violates it is physically impossible and always refused. ``constant`` parameters are rig
    constants, never estimated by default.
    """

    name: str
    default: float
    lower: float
    upper: float
    unit: str
    description: str
    initial: float
    limit: str = "any"
    constant: bool = False

    def to_dict(self) -> dict:
        return {
            "name": self.name, "default": self.default, "lower": self.lower,
            "upper": self.upper, "initial": self.initial, "unit": self.unit,
            "description": self.description, "limit": self.limit, "constant": self.constant,
        }


def _p(name, initial, lower, upper, default, unit, description, limit="any"):
    return ParamSpec(name, default, lower, upper, unit, description, initial, limit)


def _deg(name, initial, lower, upper, default, description):
    return ParamSpec(name, default * _DEG, lower * _DEG, upper * _DEG, "rad", description,
                     initial * _DEG, "any")


_SPECS: dict[str, tuple[ParamSpec, ...]] = {
    "swing": (
        _p("m_tot", 92.91, 75, 105, 100.34, "kg", "total swing and pendulum mass", "positive"),
        _p("J_tot", 14.488, 14, 18, 17.74, "kg m^2", "total moment of inertia about the swing pivot", "positive"),
        _p("L_y", 0.333, 0.32, 0.36, 0.359, "m", "pivot to centre of mass, y direction", "positive"),
        _p("L_x", 0.0178, 0.01, 0.1, 0.0199, "m", "pivot to centre of mass, x direction"),
        _p("b_1", 0.08, 0.005, 3, 0.0885, "N m s/rad", "swing viscous friction", "nonneg"),
        _p("mu_1", 0.04, 0.005, 2, 0.0402, "N m", "swing Coulomb friction", "nonneg"),
    ),
    "pendulum": (
        _p("m_2", 13.91, 13, 15, 13.46, "kg", "pendulum mass", "positive"),
        _p("J_2", 0.437, 0.4, 0.65, 0.494, "kg m^2", "pendulum moment of inertia about its pin", "positive"),
        _p("r_2", 0.09, 0.075, 0.12, 0.0878, "m", "pin joint to pendulum centre of mass", "positive"),
        _p("b_rel", 0.2, 0.001, 3, 0.207, "N m s/rad", "pendulum joint viscous friction", "nonneg"),
        _p("mu_2", 0.1, 0.001, 3, 0.149, "N m", "pendulum joint Coulomb friction", "nonneg"),
        _p("k_backlash", 2000, 100, 1e5, 2256.3, "N m/rad", "belt backlash/compliance stiffness", "positive"),
        _deg("theta_s", 0.1, -2, 2, 0.0407, "neutral-angle offset of the spring (paper's theta_0)"),
    ),
    "system": (
        _p("m_1", 84.5, 78.5, 102.7, 84.12, "kg", "swing mass", "positive"),
        _p("J_1", 16.2, 13.6, 17.5, 16.25, "kg m^2", "swing moment of inertia about its pivot", "positive"),
        _p("L_y", 0.382, 0.362, 0.47, 0.384, "m", "pivot to swing centre of mass, y direction", "positive"),
        _p("L_x", 0.0289, 0.0, 0.052, 0.0290, "m", "pivot to swing centre of mass, x direction"),
        _p("r_y", 0.102, 0.1, 0.133, 0.103, "m", "pivot to pendulum pin joint, y direction"),
        _p("r_x", 0.045, 0.03, 0.059, 0.040, "m", "pivot to pendulum pin joint, x direction"),
        _p("b_1", 0.1, 0.01, 1, 0.087, "N m s/rad", "swing viscous friction", "nonneg"),
        _p("mu_1", 0.09, 0.001, 1, 0.087, "N m", "swing Coulomb friction", "nonneg"),
        _p("m_2", 13.85, 13.2, 14.75, 14.022, "kg", "pendulum mass", "positive"),
        _p("J_2", 0.465, 0.425, 0.585, 0.451, "kg m^2", "pendulum moment of inertia about its pin", "positive"),
        _p("r_2", 0.095, 0.08, 0.11, 0.095, "m", "pin joint to pendulum centre of mass", "positive"),
        _p("b_rel", 0.1, 0.01, 2, 0.162, "N m s/rad", "pendulum joint viscous friction", "nonneg"),
        _p("mu_2", 0.2, 0.01, 1, 0.133, "N m", "pendulum joint Coulomb friction", "nonneg"),
        _p("k_backlash", 8000, 100, 1e5, 7591.8, "N m/rad", "belt backlash/compliance stiffness", "positive"),
        _deg("theta_s", 0.46, -1.5, 1.5, 0.44, "neutral-angle offset of the spring (paper's theta_0)"),
    ),
}


def _c(name, value, unit, description, limit):
    return ParamSpec(name, value, 0.0 if limit != "any" else -math.inf, math.inf, unit,
                     description, value, limit, constant=True)


#: Rig constants, present in every configuration (settable, never estimated by default).
CONSTANTS: tuple[ParamSpec, ...] = (
    _c("N_1", 3.0, "-", "generator gearbox ratio (3:1)", "positive"),
    _c("N_2", 0.7, "-", "belt ratio 28:40, torque reducer from spring to pendulum", "positive"),
    _c("T_peak", 37.0, "N m", "peak torque of the magnetic spring", "nonneg"),
    _c("g", 9.81, "m/s^2", "gravitational acceleration", "nonneg"),
    _c("omega_c", 1e-3, "rad/s", "Coulomb regularisation velocity, mu tanh(omega/omega_c)", "positive"),
)


def param_specs(config: str) -> tuple[ParamSpec, ...]:
    """All parameter specs of a configuration: its own parameters, then the rig constants."""
    return _SPECS[check_config(config)] + CONSTANTS


def _check_limit(spec: ParamSpec, value: float, what: str) -> None:
    if spec.limit == "positive" and not value > 0:
        raise ParameterError(f"{what} of {spec.name} must be > 0 ({spec.unit}), got {value:g}",
                             spec.name)
    if spec.limit == "nonneg" and not value >= 0:
        raise ParameterError(f"{what} of {spec.name} must be >= 0 ({spec.unit}), got {value:g}",
                             spec.name)


def _as_float(name: str, value, what: str = "value") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(f"{what} of {name} must be a number, got {value!r}", name)
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"{what} of {name} must be finite, got {v}", name)
    return v


@dataclass(frozen=True)
class ParamSet:
    """A validated, immutable parameter set of one configuration (SI units).

    Build with :func:`default_params`, :meth:`from_dict` or :meth:`replace`; index by name.
    """

    config: str
    values: Mapping[str, float]
    bounds: Mapping[str, tuple[float, float]]
    spring: SpringCurve = field(default_factory=SpringCurve.sine)
    #: unmodelled effects (docs/effects.md); they act in the nonlinear variant only
    effects: tuple[Effect, ...] = ()
    #: extra-torque terms beyond the catalogue (docs/effects.md); nonlinear variant only
    terms: tuple[Term, ...] = ()

    def __post_init__(self):
        check_config(self.config)
        specs = {s.name: s for s in param_specs(self.config)}
        values = dict(self.values)
        bounds = dict(self.bounds)
        for name in list(values) + list(bounds):
            if name not in specs:
                raise ParameterError(
                    f"unknown parameter {name!r} for config {self.config!r}; known: "
                    f"{', '.join(specs)}", name)
        clean_v, clean_b = {}, {}
        for name, spec in specs.items():
            lo, hi = bounds.get(name, (spec.lower, spec.upper))
            lo = _as_float(name, lo, "lower bound") if lo is not None and not (
                isinstance(lo, float) and math.isinf(lo)) else -math.inf
            hi = _as_float(name, hi, "upper bound") if hi is not None and not (
                isinstance(hi, float) and math.isinf(hi)) else math.inf
            if not lo < hi:
                raise ParameterError(
                    f"bounds of {name}: lower {lo:g} must be below upper {hi:g}", name)
            if spec.limit != "any" and math.isfinite(lo):
                if spec.limit == "positive" and lo < 0 or spec.limit == "nonneg" and lo < 0:
                    raise ParameterError(
                        f"bounds of {name}: lower bound {lo:g} {spec.unit} is physically "
                        f"impossible (must be {'> 0' if spec.limit == 'positive' else '>= 0'})",
                        name)
            v = _as_float(name, values.get(name, spec.default))
            _check_limit(spec, v, "value")
            if not lo <= v <= hi:
                raise ParameterError(
                    f"{name} = {v:g} {spec.unit} is outside its bounds [{lo:g}, {hi:g}]; "
                    f"widen the bounds of {name} if this value is intended (CLI --bound "
                    f"{name}=LO:HI, API \"bounds\": {{\"{name}\": [LO, HI]}})", name)
            clean_v[name] = v
            clean_b[name] = (lo, hi)
        if not isinstance(self.spring, SpringCurve):
            raise ParameterError("spring must be a SpringCurve", "spring")
        effects = tuple(self.effects)
        seen = set()
        for e in effects:
            if not isinstance(e, Effect):
                raise ParameterError("effects must be Effect objects", "effects")
            e.check_config(self.config)
            if (e.name, e.location) in seen:
                raise ParameterError(f"effect {e.name} at {e.location} is given twice",
                                     "effects")
            seen.add((e.name, e.location))
        object.__setattr__(self, "effects", effects)
        object.__setattr__(self, "terms", _checked_terms(self.config, self.terms))
        object.__setattr__(self, "values", MappingProxyType(clean_v))
        object.__setattr__(self, "bounds", MappingProxyType(clean_b))

    # ---- access ----------------------------------------------------------------------
    def __getitem__(self, name: str) -> float:
        if is_term_name(name):
            joint, kind = split_term(name)
            for t in self.terms:
                if t.joint == joint and t.kind == kind:
                    return t.coefficient
            raise ParameterError(f"term {kind} on the {joint} joint is not in this parameter "
                                 f"set", name)
        if ":" in name:  # an effect parameter, NAME:LOCATION:param
            eff, loc, par = split_qualified(name)
            for e in self.effects:
                if e.name == eff and e.location == loc:
                    return e.params[par]
            raise ParameterError(f"effect {eff} at {loc} is not in this parameter set", name)
        try:
            return self.values[name]
        except KeyError:
            raise ParameterError(
                f"unknown parameter {name!r} for config {self.config!r}", name) from None

    def bound(self, name: str) -> tuple[float, float]:
        """Bounds of a parameter; an effect parameter's are the catalogue's search range, a
        term coefficient's unbounded."""
        if is_term_name(name):
            split_term(name)
            return (-math.inf, math.inf)
        if ":" in name:
            eff, _, par = split_qualified(name)
            spec = CATALOGUE[eff]
            return spec.search[spec.params.index(par)]
        return self.bounds[name]

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the configuration's own (estimable) parameters, without rig constants."""
        return tuple(s.name for s in _SPECS[self.config])

    def replace(self, spring: SpringCurve | None = None, bounds: Mapping | None = None,
                effects=None, terms=None, **values: float) -> "ParamSet":
        """A new set with some values (and optionally bounds, spring curve, effects or
        terms) changed."""
        b = dict(self.bounds)
        b.update(bounds or {})
        v = dict(self.values)
        effects = list(self.effects if effects is None else effects)
        terms = list(self.terms if terms is None else terms)
        for name, val in values.items():
            if is_term_name(name):  # term:JOINT:KIND of a term already in the set
                joint, kind = split_term(name)
                for i, t in enumerate(terms):
                    if t.joint == joint and t.kind == kind:
                        terms[i] = Term(joint, kind, val)
                        break
                else:
                    raise ParameterError(f"term {kind} on the {joint} joint is not in this "
                                         f"parameter set; add it with terms=[...]", name)
            elif ":" in name:  # NAME:LOCATION:param of an effect already in the set
                eff, loc, par = split_qualified(name)
                for i, e in enumerate(effects):
                    if e.name == eff and e.location == loc:
                        effects[i] = Effect(eff, loc, {**e.params, par: val})
                        break
                else:
                    raise ParameterError(f"effect {eff} at {loc} is not in this parameter "
                                         f"set; add it with effects=[...]", name)
            elif name not in v:
                raise ParameterError(
                    f"unknown parameter {name!r} for config {self.config!r}", name)
            else:
                v[name] = val
        return ParamSet(self.config, v, b, spring or self.spring, tuple(effects),
                        tuple(terms))

    @property
    def k_avg(self) -> float:
        """Average spring stiffness of the linear model, N m/rad."""
        return k_avg(self.spring, self.values["T_peak"])

    def vector(self) -> np.ndarray:
        """Flat parameter vector in the compiled core's layout (:mod:`model.core.layout`)."""
        p = np.zeros(layout.NP)
        for name, slot in layout.SLOTS[self.config].items():
            p[slot] = self.values[name]
        for name, slot in layout.CONSTANT_SLOTS.items():
            p[slot] = self.values[name]
        p[layout.KAVG] = self.k_avg
        for e in self.effects:
            e.apply(p)
        for i, t in enumerate(self.terms):
            p[layout.XJ + i] = JOINTS[t.joint]
            p[layout.XT + i] = KINDS[t.kind].code
            p[layout.XC + i] = t.coefficient
        return p

    # ---- JSON ------------------------------------------------------------------------
    def to_dict(self) -> dict:
        specs = {s.name: s for s in param_specs(self.config)}
        return {
            "config": self.config,
            "values": dict(self.values),
            "units": {n: specs[n].unit for n in self.values},
            "bounds": {n: [_json_num(lo), _json_num(hi)] for n, (lo, hi) in self.bounds.items()},
            "spring": self.spring.to_dict(),
            "effects": [e.to_dict() for e in self.effects],
            "terms": [t.to_dict() for t in self.terms],
        }

    def to_json(self, path: str | Path | None = None) -> str:
        text = json.dumps(self.to_dict(), indent=2)
        if path is not None:
            Path(path).write_text(text + "\n")
        return text

    @classmethod
    def from_dict(cls, data: Mapping, config: str | None = None,
                  bounds: Mapping | None = None) -> "ParamSet":
        """Build from :meth:`to_dict` output or from a flat ``{name: value}`` mapping.

        ``config`` is required for a flat mapping; when both are given they must agree.
        ``bounds`` (checked by :func:`check_bounds`) override the data's, before the
        values are checked against them.
        """
        if bounds:
            cfg = data.get("config") if isinstance(data, Mapping) else None
            extra = check_bounds(cfg or config or "", bounds)
            if isinstance(data, Mapping) and ("values" in data or "config" in data):
                data = {**data, "bounds": {**(data.get("bounds") or {}),
                                           **{k: list(v) for k, v in extra.items()}}}
            elif isinstance(data, Mapping):
                if config is None:
                    raise ParameterError("a flat parameter mapping needs a config")
                data = {"config": config, "values": dict(data),
                        "bounds": {k: list(v) for k, v in extra.items()}}
        if not isinstance(data, Mapping):
            raise ParameterError("parameter data must be a JSON object")
        if "values" in data or "config" in data:
            file_config = data.get("config")
            if config is not None and file_config is not None and file_config != config:
                raise ParameterError(
                    f"parameter file is for config {file_config!r}, but {config!r} was asked",
                    "config")
            cfg = check_config(file_config or config)
            values = data.get("values", {})
            if not isinstance(values, Mapping):
                raise ParameterError("'values' must be an object of name: number", "values")
            raw_bounds = data.get("bounds", {}) or {}
            bounds = {}
            for name, b in raw_bounds.items():
                if not isinstance(b, (list, tuple)) or len(b) != 2:
                    raise ParameterError(f"bounds of {name} must be [lower, upper]", name)
                bounds[name] = (_from_json_num(b[0]), _from_json_num(b[1]))
            effects = tuple(Effect.from_dict(e) for e in data.get("effects", []) or [])
            terms = tuple(Term.from_dict(t) for t in data.get("terms", []) or [])
            return cls(cfg, values, bounds, SpringCurve.from_dict(data.get("spring")), effects,
                       terms)
        if config is None:
            raise ParameterError("a flat parameter mapping needs a config")
        return cls(check_config(config), dict(data), {})

    @classmethod
    def from_json(cls, path: str | Path, config: str | None = None,
                  bounds: Mapping | None = None) -> "ParamSet":
        try:
            data = json.loads(Path(path).read_text())
        except json.JSONDecodeError as exc:
            raise ParameterError(f"{path}: not valid JSON ({exc})") from None
        return cls.from_dict(data, config, bounds)


#: what a physical limit requires of a lower bound, in words
_LIMIT_WORDS = {"positive": "> 0", "nonneg": ">= 0"}


def check_bounds(config: str, bounds: Mapping | None) -> dict[str, tuple[float, float]]:
    """User bounds ``{name: [lower, upper]}`` of ``config``'s parameters as floats, each
    refused (ParameterError naming the parameter) when the name is unknown, a bound is not
    a finite number, lower >= upper, or the lower bound is physically impossible (a mass,
    inertia, length or stiffness must stay > 0, a friction >= 0). Values are not checked
    here: the set they are applied to checks its values against them."""
    specs = {s.name: s for s in param_specs(check_config(config))}
    if not bounds:
        return {}
    if not isinstance(bounds, Mapping):
        raise ParameterError("bounds must be an object of name: [lower, upper]", "bounds")
    out = {}
    for name, pair in bounds.items():
        if name not in specs:
            raise ParameterError(f"bounds: unknown parameter {name!r} for config {config!r}; "
                                 f"known: {', '.join(specs)}", str(name))
        spec = specs[name]
        if isinstance(pair, (str, bytes)) or not isinstance(pair, (list, tuple)) \
                or len(pair) != 2:
            raise ParameterError(f"bounds of {name} must be [lower, upper], got {pair!r}",
                                 name)
        lo = _as_float(name, pair[0], "lower bound")
        hi = _as_float(name, pair[1], "upper bound")
        if not lo < hi:
            raise ParameterError(f"bounds of {name}: lower {lo:g} must be below upper "
                                 f"{hi:g} {spec.unit}", name)
        if spec.limit == "positive" and not lo > 0 or spec.limit == "nonneg" and not lo >= 0:
            raise ParameterError(
                f"bounds of {name}: lower bound {lo:g} {spec.unit} is physically impossible "
                f"({spec.description} must be {_LIMIT_WORDS[spec.limit]})", name)
        out[name] = (lo, hi)
    return out


def _checked_terms(config: str, terms) -> tuple[Term, ...]:
    """The terms as a tuple, each existing in ``config``, none twice, at most MAX_TERMS."""
    terms = tuple(terms)
    if len(terms) > MAX_TERMS:
        raise ParameterError(f"at most {MAX_TERMS} extra-torque terms, got {len(terms)}",
                             "terms")
    seen = set()
    for t in terms:
        if not isinstance(t, Term):
            raise ParameterError("terms must be Term objects", "terms")
        t.check_config(config)
        if (t.joint, t.kind) in seen:
            raise ParameterError(f"term {t.kind} on the {t.joint} joint is given twice",
                                 "terms")
        seen.add((t.joint, t.kind))
    return terms


def _json_num(x: float):
    return None if math.isinf(x) else x


def _from_json_num(x):
    return math.inf if x is None else x


def default_params(config: str) -> ParamSet:
    """The paper's identified parameters (Table A.1 estimates) for ``config``."""
    check_config(config)
    return ParamSet(config, {}, {})


def initial_params(config: str) -> ParamSet:
    """The paper's initial values (Table A.1 "Initial Value"), the identification start."""
    specs = _SPECS[check_config(config)]
    return ParamSet(config, {s.name: s.initial for s in specs}, {})
