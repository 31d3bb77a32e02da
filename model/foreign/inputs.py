"""The DAQ's held command as the rig feels it: a continuous torque signal, N m.

The DAQ issues one command value a_k per tick k (rate ``daq_hz``) and holds it over
[k dt, (k+1) dt). The solver is not given the literal staircase (an adaptive step
controller would stop at every one of its jumps); it is given the impulse-preserving
reconstruction: on tick k the torque is the quadratic whose mean over the tick is a_k
and whose end values are the means of neighbouring ticks ((a_{k-1}+a_k)/2,
(a_k+a_{k+1})/2). It delivers exactly the staircase's impulse over every tick, so the
momentum at every tick boundary is the staircase's; inside a tick the running impulse
differs by at most |a_{k+1} - a_{k-1}| dt / 16 (about 1e-7 N m s for the default
multisines at 5 kHz). Before the first tick the torque is zero and the quadratic of
tick 0 starts from zero; after the last tick the last value is held. ``mode`` 1 gives
the literal staircase (for checking the reconstruction on short windows).

An input delay d evaluates the signal at t - d (zero before the command starts).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

MODE_RECONSTRUCTED = 0
MODE_STAIRCASE = 1


@njit(cache=True)
def input_torque(t, held, dt, delay, mode):
    """Applied torque at time t (s) from the held values ``held`` (N m, one per tick)."""
    n = held.shape[0]
    if n == 0:
        return 0.0
    x = (t - delay) / dt
    if x < 0.0:
        return 0.0
    k = int(math.floor(x))
    if k >= n:
        return held[n - 1]
    if mode == MODE_STAIRCASE:
        return held[k]
    s = x - k
    a_k = held[k]
    start = 0.0 if k == 0 else 0.5 * (held[k - 1] + a_k)
    end = a_k if k == n - 1 else 0.5 * (a_k + held[k + 1])
    bump = 6.0 * (a_k - 0.5 * (start + end))
    return start + (end - start) * s + bump * s * (1.0 - s)


def shape_applied(commands: np.ndarray, saturation: float | None,
                  deadzone: float | None) -> np.ndarray:
    """Held values the rig receives from DAQ commands (N m): dead zone, then clipping.

    ``saturation`` L clips at +-L; ``deadzone`` L removes |u| <= L and shifts the rest
    towards zero by L (a drive that needs L before it moves).
    """
    applied = np.asarray(commands, dtype=float).copy()
    if deadzone is not None:
        applied = np.sign(applied) * np.maximum(np.abs(applied) - deadzone, 0.0)
    if saturation is not None:
        applied = np.clip(applied, -saturation, saturation)
    return applied
