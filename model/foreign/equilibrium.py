"""The zero-input equilibrium: angles where the static generalised forces vanish.

Found by a root solve of the right-hand side's accelerations at zero velocity and zero
input, from a few starting guesses; a root counts only if it is stable (the static
stiffness matrix, by central differences, is positive definite). With a backlash dead
zone the centre is unstable and the rest is at one edge of the zone; with gravity
stronger than the spring's small-angle stiffness the rest is off to one side. Guesses
go outwards from the spring's neutral angle, and the first stable root is taken.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import root

from .codes import BACKLASH
from .equations import I_L_X, I_L_Y, I_N_2, I_THETA_S, N_MECHANICAL, RHS

_NO_INPUT = np.zeros((2, 0))
_STEP = 1e-6          # rad, finite-difference step of the stiffness check
_TOLERANCE = 1e-13    # root solve tolerance on the angles, rad


def _accelerations(config, angles, P, table, n_states):
    n_dof = N_MECHANICAL[config] // 2
    y = np.concatenate([angles, np.zeros(n_dof + n_states)])
    dy = RHS[config](0.0, y, P, table, _NO_INPUT, 1.0, np.zeros(2), 0)
    return dy[n_dof:2 * n_dof]


def _is_stable(config, angles, P, table, n_states) -> bool:
    n = angles.size
    stiffness = np.empty((n, n))
    for j in range(n):
        step = np.zeros(n)
        step[j] = _STEP
        plus = _accelerations(config, angles + step, P, table, n_states)
        minus = _accelerations(config, angles - step, P, table, n_states)
        stiffness[:, j] = -(plus - minus) / (2 * _STEP)
    # M^-1 K has positive real eigenvalues iff K is positive definite (M is)
    return bool(np.all(np.linalg.eigvals(stiffness).real > 0.0))


def _guesses(config, P, table):
    swing = math.atan2(P[I_L_X], P[I_L_Y])
    rel = P[I_THETA_S] / P[I_N_2] if P[I_N_2] else 0.0
    offsets = [0.0] + [s * (table[i, 2] + 1e-3) / max(P[I_N_2], 1e-9)
                       for i in range(table.shape[0]) if table[i, 0] == BACKLASH for s in (1, -1)]
    offsets += [s * o for o in (0.01, 0.05, 0.2, 0.4, 0.7, 1.0) for s in (1, -1)]
    if config == "swing":
        return [np.array([swing + o]) for o in (0.0, 0.01, -0.01)]
    if config == "pendulum":
        return [np.array([rel + o]) for o in offsets]
    return [np.array([swing, swing + rel + o]) for o in offsets]


def equilibrium(config: str, P: np.ndarray, table: np.ndarray, n_states: int) -> np.ndarray:
    """Full state vector at the stable zero-input rest (angles rad, velocities 0).

    Raises RuntimeError when no stable root is found from the guesses.
    """
    for guess in _guesses(config, P, table):
        sol = root(lambda a: _accelerations(config, a, P, table, n_states), guess,
                   method="hybr", tol=_TOLERANCE)
        if sol.success and _is_stable(config, sol.x, P, table, n_states):
            n_dof = sol.x.size
            return np.concatenate([sol.x, np.zeros(n_dof + n_states)])
    raise RuntimeError(f"no stable zero-input equilibrium of the {config} rig was found; "
                       "check the spring (T_peak, k_backlash) against gravity (m_2 g r_2)")
