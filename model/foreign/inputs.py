"""The DAQ's held command as the rig feels it: a continuous torque signal, N m.

The DAQ issues one command value a_k per tick k (rate ``daq_hz``) and holds it over
[k dt, (k+1) dt). The solver is not given the literal staircase (an adaptive step
controller would stop at every one of its jumps); it is given the impulse-preserving
reconstruction: on tick k the torque is the quadratic whose mean over the tick is a_k
and whose end values are the means of neighbouring ticks ((a_{k-1}+a_k)/2,
(a_k+a_{k+1})/2). It delivers exactly the staircase's impulse over every tick, so the
momentum at every tick boundary is the staircase's; inside a tick the running impulse
differs by at most |a_{k+1} - a_{k-1}| dt / 16 (about 1e-7 N m s for the default
multisines at 5 kHz). Before the first tick the torque is zero; tick 0 starts at its
held value, as the staircase does (the jump at the command's start is kept, since
from rest the steep Coulomb tanh makes the response sensitive to how it is shaped);
after the last tick the last value is held. ``mode`` 1 gives
the literal staircase (for checking the reconstruction on short windows).

An input delay d evaluates the signal at t - d (zero before the command starts).
The compiled evaluation is ``equations.input_torque`` (beside the right-hand sides, so
numba's cache sees its edits).
"""

from __future__ import annotations

import numpy as np

MODE_RECONSTRUCTED = 0
MODE_STAIRCASE = 1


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
