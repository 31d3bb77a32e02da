"""Integration of the right-hand sides with scipy's adaptive RK45 (Dormand-Prince 5(4)).

Tolerances: rtol 1e-10; atol 1e-11 rad on angles, 1e-10 rad/s on velocities, 1e-10 on
effect states (N m or rad/s). Measured on a 30 s default system trial against DOP853 at
rtol 1e-13: global deviation about 1e-9 rad (swing), 1e-8 rad (pendulum), 4e-8 rad/s.
RK45 is chosen over DOP853 by measurement: on this right-hand side (tanh Coulomb
transitions, a C0 input) DOP853 at rtol 1e-9 took 8x the evaluations for a larger error.
The input is the continuous reconstruction of the held DAQ command (inputs.py); states
are read at arbitrary, possibly jittered, times from the solver's dense output
(``t_eval``). A trial is integrated in chunks of
``CHUNK_S`` seconds so the solver's per-step history stays small.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from .effects import EffectPlan
from .equations import N_MECHANICAL, RHS
from .inputs import MODE_RECONSTRUCTED, MODE_STAIRCASE

RTOL = 1e-10
ATOL_ANGLE = 1e-11       # rad
ATOL_VELOCITY = 1e-10    # rad/s
ATOL_EFFECT_STATE = 1e-10
METHOD = "RK45"
CHUNK_S = 60.0
_MODES = {"reconstructed": MODE_RECONSTRUCTED, "staircase": MODE_STAIRCASE}


@dataclass(frozen=True)
class Trajectory:
    """States at the requested times: ``t`` (s), ``y`` (n_times x n_states, the
    configuration's state layout then effect states), function evaluations and wall time (s)."""

    t: np.ndarray
    y: np.ndarray
    nfev: int
    wall_s: float


def _atol(config: str, n_states: int) -> np.ndarray:
    n_dof = N_MECHANICAL[config] // 2
    return np.array([ATOL_ANGLE] * n_dof + [ATOL_VELOCITY] * n_dof
                    + [ATOL_EFFECT_STATE] * n_states)


def integrate(config: str, P: np.ndarray, plan: EffectPlan, held: np.ndarray,
              daq_hz: float, t_eval: np.ndarray, y0: np.ndarray, *,
              input_mode: str = "reconstructed") -> Trajectory:
    """Integrate from y0 at t = 0 and return the states at the sorted times ``t_eval``.

    ``held``: 2 x n_ticks applied held values (row 0 tau_swing, row 1 tau_gen, N m).
    Raises RuntimeError when the solver fails.
    """
    t_eval = np.asarray(t_eval, dtype=float)
    if np.any(np.diff(t_eval) <= 0) or t_eval[0] < 0:
        raise ValueError("t_eval must be increasing and start at or after 0 s")
    rhs = RHS[config]
    dt = 1.0 / daq_hz
    delay = np.array([plan.delay.get("tau_swing", 0.0), plan.delay.get("tau_gen", 0.0)])
    mode = _MODES[input_mode]
    table = plan.table
    fun = lambda t, y: rhs(t, y, P, table, held, dt, delay, mode)  # noqa: E731
    atol = _atol(config, plan.n_states)
    out = np.empty((t_eval.size, y0.size))
    start, y, nfev, t_now = time.perf_counter(), np.asarray(y0, float), 0, 0.0
    t_end = t_eval[-1]
    while t_now < t_end:
        t_next = min(t_now + CHUNK_S, t_end)
        inside = (t_eval >= t_now) & (t_eval <= t_next) if t_now == 0.0 else \
            (t_eval > t_now) & (t_eval <= t_next)
        t_chunk = t_eval[inside]
        with_end = t_chunk.size == 0 or t_chunk[-1] != t_next
        if with_end:
            t_chunk = np.append(t_chunk, t_next)
        sol = solve_ivp(fun, (t_now, t_next), y, method=METHOD, rtol=RTOL, atol=atol,
                        t_eval=t_chunk)
        if sol.status != 0:
            raise RuntimeError(f"{METHOD} failed at t = {sol.t[-1]:.4f} s: {sol.message}")
        out[inside] = (sol.y[:, :-1] if with_end else sol.y).T
        nfev += sol.nfev
        y = sol.y[:, -1].copy()
        t_now = t_next
    return Trajectory(t=t_eval, y=out, nfev=nfev,
                      wall_s=time.perf_counter() - start)
