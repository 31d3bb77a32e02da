"""Simulate a trial and score the prediction against its measurements."""

from __future__ import annotations

import numpy as np

from ..core.configs import MEASURED, check_config
from ..sim.equilibrium import equilibrium
from ..core.errors import ConfigError
from .metrics import DISPLAY_UNITS, fit_percent, rmse
from ..core.params import ParamSet
from ..sim.simulate import SimulationResult, sensor_offsets, simulate
from .trials import Trial

__all__ = ["X0_POLICIES", "initial_state", "simulate_trial", "score"]

X0_POLICIES = ("first-sample", "equilibrium")


def initial_state(trial: Trial, config: str, params: ParamSet, policy: str = "first-sample",
                  variant: str = "nonlinear") -> tuple[np.ndarray, str]:
    """(x0 in measured layout, policy actually used).

    ``first-sample``: the trial's first measured angles, velocities where measured else
    zero; a trial without measured angles falls back to the zero-input equilibrium, given
    as the encoders would read it (plus any ``angle_offset``: the simulator takes a given
    x0 as measured).
    """
    if policy not in X0_POLICIES:
        raise ConfigError(f"unknown x0 policy {policy!r}; expected {', '.join(X0_POLICIES)}")
    if policy == "first-sample":
        x0 = Trial(trial.t, trial.columns, trial.metadata, config=config).measured_state0()
        if x0 is not None:
            return x0, "first-sample"
    eq = equilibrium(config, params, variant)
    return eq + sensor_offsets(config, params.vector(), variant), "equilibrium"


def simulate_trial(trial: Trial, config: str, params: ParamSet, *, variant: str = "nonlinear",
                   x0: str = "first-sample", substeps: int = 1) -> SimulationResult:
    """Simulate ``config`` driven by the trial's input columns (absent inputs are zero)."""
    check_config(config)
    state0, used = initial_state(trial, config, params, x0, variant)
    res = simulate(config, params, tau_swing=trial.get("tau_swing"),
                   tau_gen=trial.get("tau_gen"), dt=trial.dt, x0=state0, variant=variant,
                   substeps=substeps, t0=float(trial.t[0]))
    res.info["x0_policy"] = used
    return res


def score(trial: Trial, result: SimulationResult) -> dict:
    """Fit % and RMSE (deg, deg/s) per measured channel of ``result.config``.

    Channels the trial does not measure are left out. All samples are used.
    """
    out = {}
    for ch in MEASURED[result.config]:
        if not trial.has(ch):
            continue
        y, y_hat = trial.get(ch), result.channel(ch)
        unit, factor = DISPLAY_UNITS[ch]
        out[ch] = {"fit_percent": fit_percent(y, y_hat), "rmse": rmse(y, y_hat) * factor,
                   "rmse_unit": unit}
    return out
