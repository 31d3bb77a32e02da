"""Rig parameters of the bench, per configuration, and random draws of a rig.

Names and defaults are docs/parameters.md (SI units; ``theta_s`` in rad). Bounds are the
Min/Max columns of the paper's Table A.1 for the matching model (degrees converted to
rad). A rig is a plain ``dict``: ``config``, every parameter of that configuration, the
rig constants ``N_1``, ``N_2``, ``T_peak``, ``g``, ``omega_c`` and ``out_of_bounds`` (the
names deliberately drawn outside their bounds, normally empty).

In the ``swing`` configuration the swing mass and inertia are ``m_tot``, ``J_tot``.
"""

from __future__ import annotations

import math

import numpy as np

CONFIGS = ("swing", "pendulum", "system")

# rig constants (docs/parameters.md): gearbox 3:1, belt 28:40, spring peak torque N m,
# gravity m/s^2, Coulomb regularisation rad/s
CONSTANTS = {"N_1": 3.0, "N_2": 0.7, "T_peak": 37.0, "g": 9.81, "omega_c": 1e-3}

_DEG = math.pi / 180.0

DEFAULTS = {
    "system": {
        "m_1": 84.12, "J_1": 16.25, "L_y": 0.384, "L_x": 0.0290, "r_y": 0.103,
        "r_x": 0.040, "b_1": 0.087, "mu_1": 0.087, "m_2": 14.022, "J_2": 0.451,
        "r_2": 0.095, "b_rel": 0.162, "mu_2": 0.133, "k_backlash": 7591.8,
        "theta_s": 0.44 * _DEG,
    },
    "swing": {
        "m_tot": 100.34, "J_tot": 17.74, "L_y": 0.359, "L_x": 0.0199, "b_1": 0.0885,
        "mu_1": 0.0402,
    },
    "pendulum": {
        "m_2": 13.46, "J_2": 0.494, "r_2": 0.0878, "b_rel": 0.207, "mu_2": 0.149,
        "k_backlash": 2256.3, "theta_s": 0.0407 * _DEG,
    },
}

# Table A.1 Min/Max bounds (SI, rad). The pendulum's theta_0 row (-2..2 deg, estimate
# 0.0407 deg) is printed under the 2DOF heading in the paper; its estimate is the
# pendulum default, so it is the pendulum's bound.
BOUNDS = {
    "system": {
        "m_1": (78.5, 102.7), "J_1": (13.6, 17.5), "L_y": (0.362, 0.47),
        "L_x": (0.0, 0.052), "r_y": (0.1, 0.133), "r_x": (0.03, 0.059),
        "b_1": (0.01, 1.0), "mu_1": (0.001, 1.0), "m_2": (13.2, 14.75),
        "J_2": (0.425, 0.585), "r_2": (0.08, 0.11), "b_rel": (0.01, 2.0),
        "mu_2": (0.01, 1.0), "k_backlash": (100.0, 1e5),
        "theta_s": (-1.5 * _DEG, 1.5 * _DEG),
    },
    "swing": {
        "m_tot": (75.0, 105.0), "J_tot": (14.0, 18.0), "L_y": (0.32, 0.36),
        "L_x": (0.01, 0.1), "b_1": (0.005, 3.0), "mu_1": (0.005, 2.0),
    },
    "pendulum": {
        "m_2": (13.0, 15.0), "J_2": (0.4, 0.65), "r_2": (0.075, 0.12),
        "b_rel": (0.001, 3.0), "mu_2": (0.001, 3.0), "k_backlash": (100.0, 1e5),
        "theta_s": (-2.0 * _DEG, 2.0 * _DEG),
    },
}

# parameters a draw treats as rig constants (never outside bounds, own spreads)
_CONSTANT_LIKE = ("k_backlash", "theta_s", "L_x", "r_x")
_T_PEAK_SPREAD = 0.10      # T_peak drawn uniformly within +-10 % of nominal
_K_BACKLASH_SPREAD = 0.30  # k_backlash drawn uniformly within +-30 % of nominal
_BOUND_MARGIN = 0.01       # clipped draws stay this fraction of the range inside
_OUTSIDE_BY = 0.15         # an out-of-bounds draw lands this fraction of range outside


def _check_config(config: str) -> None:
    if config not in CONFIGS:
        raise ValueError(f"config {config!r} is not one of {CONFIGS}")


def default_rig(config: str) -> dict:
    """The rig of ``config`` at the defaults (SI units, rad); raises ValueError."""
    _check_config(config)
    rig = {"config": config, **DEFAULTS[config], **CONSTANTS, "out_of_bounds": []}
    return rig


def _clip_inside(name: str, value: float, bounds: tuple[float, float]) -> float:
    lo, hi = bounds
    margin = _BOUND_MARGIN * (hi - lo)
    return float(min(max(value, lo + margin), hi - margin))


def _draw_parameter(name, nominal, bounds, rng, spread):
    if name == "k_backlash":
        return nominal * (1.0 + rng.uniform(-_K_BACKLASH_SPREAD, _K_BACKLASH_SPREAD))
    if name == "theta_s":  # signed, small: additive, a spread of its half-range
        return nominal + spread * 0.5 * (bounds[1] - bounds[0]) * rng.standard_normal()
    return nominal * math.exp(spread * rng.standard_normal())


def _push_outside(name, bounds, rng) -> float:
    lo, hi = bounds
    offset = _OUTSIDE_BY * (hi - lo) * (1.0 + rng.uniform())
    if lo - offset > 0.0 or name == "theta_s":
        return lo - offset if rng.uniform() < 0.5 else hi + offset
    return hi + offset  # a positive quantity cannot go below a zero-ish floor


def draw_rig(config: str, rng: np.random.Generator, *, within_bounds: bool = True,
             spread: float = 0.15) -> dict:
    """A random rig of ``config`` drawn around the defaults.

    Estimated parameters are log-normal with relative ``spread`` (``theta_s``
    additive), clipped inside the Table A.1 bounds; ``k_backlash`` is uniform within
    +-30 %, ``T_peak`` within +-10 %. With ``within_bounds=False`` one estimated
    parameter (not a constant-like one) is put outside its bound; its name is listed in
    ``out_of_bounds``. Raises ValueError for an unknown config.
    """
    _check_config(config)
    rig = default_rig(config)
    for name, nominal in DEFAULTS[config].items():
        bounds = BOUNDS[config][name]
        value = _draw_parameter(name, nominal, bounds, rng, spread)
        rig[name] = _clip_inside(name, value, bounds)
    rig["T_peak"] = CONSTANTS["T_peak"] * (1.0 + rng.uniform(-_T_PEAK_SPREAD,
                                                             _T_PEAK_SPREAD))
    if not within_bounds:
        candidates = [n for n in DEFAULTS[config] if n not in _CONSTANT_LIKE]
        name = candidates[int(rng.integers(len(candidates)))]
        rig[name] = _push_outside(name, BOUNDS[config][name], rng)
        rig["out_of_bounds"] = [name]
    return rig


def outside_bounds(rig: dict) -> list[str]:
    """Names of the rig's parameters outside their Table A.1 bounds."""
    bounds = BOUNDS[rig["config"]]
    return [n for n, (lo, hi) in bounds.items() if not lo <= rig[n] <= hi]
