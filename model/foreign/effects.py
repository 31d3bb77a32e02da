"""Effect specifications: plain dicts turned into the numeric hook of the equations.

An effect is ``{"effect": name, "location": loc, "params": {...}, "form": {...}}``
(``form`` optional, for off-grid shapes). Dynamic effects become rows of the effect
table (codes.py); input effects shape or delay the applied torque; sensor effects change
only the recorded columns. Forms beyond the effect catalogue (docs/effects.md):

    quadratic_drag      form p (1.5..2.5): torque -c_q |omega|^p sign(omega); catalogue p = 2
    stribeck_friction   form p (0.5..2): mu -> mu + d_mu exp(-|omega/v_s|^p); catalogue p = 2
    cogging_torque      any integer n 1..48 (odd orders are off the usual grid)
    backlash            form k_contact N m/rad, c_contact N m s/rad: the dead zone with a
                        finite-stiffness damped contact (k_contact replaces k_backlash in
                        series with the spring; damping only in contact, never pulling)

Outside the catalogue: deflection_damping (c), localised_friction (A, theta0, w),
load_coulomb (c; load |tau_s| on the pendulum, |gravity torque| on the swing),
damping_drift (db: b grows linearly from b to b + db over the trial),
hysteretic_friction (Dahl: F_c N m, sigma N m/rad), input_saturation (L N m),
input_deadzone (L N m).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import codes

_JOINT = {"swing": codes.LOC_SWING, "pendulum": codes.LOC_PENDULUM}
_INPUTS = ("tau_swing", "tau_gen")

# name -> (code, allowed locations, parameter names, form names with defaults)
_DYNAMIC = {
    "quadratic_drag": (codes.DRAG, ("swing", "pendulum"), ("c_q",), {"p": 2.0}),
    "stribeck_friction": (codes.STRIBECK, ("swing", "pendulum"), ("d_mu", "v_s"),
                          {"p": 2.0}),
    "backlash": (codes.BACKLASH, ("pendulum",), ("delta",),
                 {"k_contact": 0.0, "c_contact": 0.0}),
    "spring_stiffness": (codes.SPRING_STIFFNESS, ("pendulum",), ("k_3",), {}),
    "cogging_torque": (codes.COGGING, ("pendulum",), ("A", "n"), {}),
    "deflection_damping": (codes.DEFLECTION_DAMPING, ("swing", "pendulum"), ("c",), {}),
    "localised_friction": (codes.LOCALISED_FRICTION, ("swing", "pendulum"),
                           ("A", "theta0", "w"), {}),
    "load_coulomb": (codes.LOAD_COULOMB, ("swing", "pendulum"), ("c",), {}),
    "damping_drift": (codes.DAMPING_DRIFT, ("swing", "pendulum"), ("db",), {}),
    "hysteretic_friction": (codes.HYSTERETIC, ("swing", "pendulum"), ("F_c", "sigma"),
                            {}),
    "velocity_lag": (codes.VELOCITY_LAG, ("swing", "pendulum"), ("tau_v",), {}),
}
_INPUT_EFFECTS = {"input_delay": "d", "input_saturation": "L", "input_deadzone": "L"}
_SENSOR_EFFECTS = {"input_gain": (_INPUTS, "g"), "input_offset": (_INPUTS, "b_0"),
                   "angle_offset": (("swing", "pendulum"), "theta_0")}
_FORM_RANGES = {("quadratic_drag", "p"): (1.5, 2.5), ("stribeck_friction", "p"): (0.5, 2.0)}
_CONFIG_LOCATIONS = {"swing": ("swing", "tau_swing"), "pendulum": ("pendulum", "tau_gen"),
                     "system": ("swing", "pendulum", "tau_swing", "tau_gen")}
KNOWN = tuple(_DYNAMIC) + tuple(_INPUT_EFFECTS) + tuple(_SENSOR_EFFECTS)


@dataclass(frozen=True)
class EffectPlan:
    """Effects sorted by where they act.

    table: dynamic rows (codes.py layout); n_states: effect states after the mechanical
    ones; delay/saturation/deadzone: per input name (s, N m, N m); gain/offset: per
    torque column; angle_offset: per joint (rad); velocity_lag: joint -> state index.
    """

    table: np.ndarray
    n_states: int
    delay: dict = field(default_factory=dict)
    saturation: dict = field(default_factory=dict)
    deadzone: dict = field(default_factory=dict)
    gain: dict = field(default_factory=dict)
    offset: dict = field(default_factory=dict)
    angle_offset: dict = field(default_factory=dict)
    velocity_lag: dict = field(default_factory=dict)


def _check(effect: dict, config: str) -> tuple[str, str, dict, dict]:
    name, location = effect.get("effect"), effect.get("location")
    if name not in KNOWN:
        raise ValueError(f"unknown effect {name!r}; known effects: {', '.join(KNOWN)}")
    if location not in _CONFIG_LOCATIONS[config]:
        raise ValueError(f"effect {name} at location {location!r} is not possible in the "
                         f"{config} configuration (use one of "
                         f"{_CONFIG_LOCATIONS[config]})")
    return name, location, dict(effect.get("params", {})), dict(effect.get("form") or {})


def _dynamic_row(name, location, params, form, state_index):
    code, locations, names, form_defaults = _DYNAMIC[name]
    if location not in locations:
        raise ValueError(f"effect {name} acts at {locations}, not at {location!r}")
    missing = [n for n in names if n not in params]
    if missing:
        raise ValueError(f"effect {name} needs params {missing}")
    shape = {**form_defaults, **form}
    for key, value in shape.items():
        lo, hi = _FORM_RANGES.get((name, key), (-np.inf, np.inf))
        if not lo <= value <= hi:
            raise ValueError(f"effect {name}: form {key}={value} is outside [{lo}, {hi}]")
    if name == "cogging_torque" and not (1 <= params["n"] <= 48
                                          and float(params["n"]).is_integer()):
        raise ValueError(f"cogging_torque: n={params['n']} must be an integer 1..48")
    values = [float(params[n]) for n in names] + [float(v) for v in shape.values()]
    row = np.zeros(codes.TABLE_WIDTH)
    row[codes.COL_CODE], row[codes.COL_LOC] = code, _JOINT[location]
    row[codes.COL_P0:codes.COL_P0 + len(values)] = values
    row[codes.COL_STATE] = state_index
    return row


def plan_effects(config: str, effects: list[dict] | None, n_mechanical: int) -> EffectPlan:
    """Sort ``effects`` (list of effect dicts) for ``config``; raises ValueError."""
    rows: list = []
    plan_parts: dict[str, dict] = {k: {} for k in ("delay", "saturation", "deadzone", "gain",
                                             "offset", "angle_offset", "velocity_lag")}
    n_states = 0
    input_keys = {"input_delay": "delay", "input_saturation": "saturation",
                  "input_deadzone": "deadzone"}
    for effect in effects or []:
        name, location, params, form = _check(effect, config)
        if name in _INPUT_EFFECTS:
            if location not in _INPUTS:
                raise ValueError(f"effect {name} acts on an input (tau_swing/tau_gen)")
            plan_parts[input_keys[name]][location] = float(params[_INPUT_EFFECTS[name]])
        elif name in _SENSOR_EFFECTS:
            locations, key = _SENSOR_EFFECTS[name]
            if location not in locations:
                raise ValueError(f"effect {name} acts at {locations}, not {location!r}")
            part = {"input_gain": "gain", "input_offset": "offset",
                    "angle_offset": "angle_offset"}[name]
            plan_parts[part][location] = float(params[key])
        else:
            has_state = name in ("hysteretic_friction", "velocity_lag")
            index = n_mechanical + n_states if has_state else -1
            rows.append(_dynamic_row(name, location, params, form, index))
            if name == "velocity_lag":
                plan_parts["velocity_lag"][location] = index
            n_states += int(has_state)
    table = np.array(rows) if rows else np.zeros((0, codes.TABLE_WIDTH))
    return EffectPlan(table=table, n_states=n_states, **plan_parts)
