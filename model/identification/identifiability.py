"""What identification data can and cannot tell apart.

- Structural: the equations of a configuration depend on some parameters only through
  combinations (``swing``: m_tot*L_y, m_tot*L_x), whatever the data.
- Practical: parameters almost collinear in the Jacobian at the starting point (in
  ``pendulum``, k_backlash >> k_rel barely changes k_eq and trades against m_2*r_2).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

__all__ = ["COMBINATIONS", "REFERENCE", "HIDDEN", "Holds", "combination_values",
           "correlation_matrix", "degenerate_pairs", "ridge_masses"]

#: Structural parameter combinations: what the equations of each configuration depend on
#: when the listed parameters are all free. name -> (function of values, members).
COMBINATIONS: dict[str, dict[str, tuple[Callable[[Any], float], tuple[str, ...]]]] = {
    "swing": {
        "m_tot*L_y": (lambda v: v["m_tot"] * v["L_y"], ("m_tot", "L_y")),
        "m_tot*L_x": (lambda v: v["m_tot"] * v["L_x"], ("m_tot", "L_x")),
    },
    "pendulum": {
        "m_2*r_2": (lambda v: v["m_2"] * v["r_2"], ("m_2", "r_2")),
    },
    "system": {
        "m_2*r_2": (lambda v: v["m_2"] * v["r_2"], ("m_2", "r_2")),
        "m_2*r_2*(L_y-r_y)": (lambda v: v["m_2"] * v["r_2"] * (v["L_y"] - v["r_y"]),
                              ("m_2", "r_2", "L_y", "r_y")),
        "m_2*r_2*r_x": (lambda v: v["m_2"] * v["r_2"] * v["r_x"], ("m_2", "r_2", "r_x")),
        "J_1+m_2*((L_y-r_y)^2+r_x^2)": (
            lambda v: v["J_1"] + v["m_2"] * ((v["L_y"] - v["r_y"]) ** 2 + v["r_x"] ** 2),
            ("J_1", "m_2", "L_y", "r_y", "r_x")),
        "m_1*L_y+m_2*(L_y-r_y)": (lambda v: v["m_1"] * v["L_y"] + v["m_2"] * (v["L_y"] - v["r_y"]),
                                  ("m_1", "m_2", "L_y", "r_y")),
        "m_1*L_x-m_2*r_x": (lambda v: v["m_1"] * v["L_x"] - v["m_2"] * v["r_x"],
                            ("m_1", "m_2", "L_x", "r_x")),
    },
}
#: parameters that only enter through the combinations above when all members are free
#: one member of each structural ridge, taken out when looking for other degeneracies
REFERENCE = {"swing": ("m_tot",), "pendulum": ("m_2",), "system": ("m_1", "m_2")}
HIDDEN = {
    "swing": ("m_tot", "L_y", "L_x"),
    "pendulum": ("m_2", "r_2"),
    "system": ("m_1", "J_1", "L_y", "L_x", "r_y", "r_x", "m_2", "r_2"),
}


def combination_values(config: str, values) -> dict[str, float]:
    """Values of the structural combinations of a configuration."""
    return {k: float(f(values)) for k, (f, _) in COMBINATIONS[config].items()}


def correlation_matrix(J: np.ndarray) -> np.ndarray:
    """Correlation matrix of the parameters from a Jacobian (pseudo-inverse)."""
    col = np.linalg.norm(J, axis=0)
    col[col == 0] = 1.0
    _, sv, Vt = np.linalg.svd(J / col, full_matrices=False)
    inv = (Vt.T / np.where(sv > 1e-10 * sv[0], sv**2, np.inf)) @ Vt
    d = np.sqrt(np.maximum(np.diag(inv), 1e-300))
    return inv / np.outer(d, d)


def degenerate_pairs(J: np.ndarray, names: list[str], limit: float = 0.99995):
    """[(held, partner, r)]: greedily drop the weaker of each almost collinear pair."""
    names = list(names)
    keep = list(range(len(names)))
    out = []
    while len(keep) > 1:
        C = correlation_matrix(J[:, keep])
        np.fill_diagonal(C, 0.0)
        i, j = np.unravel_index(np.argmax(np.abs(C)), C.shape)
        if abs(C[i, j]) < limit:
            break
        ni, nj = keep[i], keep[j]
        # hold the one the outputs are less sensitive to (scaled parameters)
        weak, strong = (ni, nj) if np.linalg.norm(J[:, ni]) < np.linalg.norm(J[:, nj]) else (nj, ni)
        out.append((names[weak], names[strong], float(C[i, j])))
        keep.remove(weak)
    return out


def ridge_masses(config: str, free) -> list[str]:
    """The reference masses of ``config`` that are free together with a partner of their
    structural ridge (a length that only appears multiplied by the mass)."""
    held = []
    for m in REFERENCE[config]:
        partners = {n for _, mem in COMBINATIONS[config].values() if m in mem for n in mem}
        if m in free and (partners - {m}) & set(free):
            held.append(m)
    return held


@dataclass(frozen=True)
class Holds:
    """What an identification holds because the data cannot separate it.

    ``free``: the parameters asked for, less ``auto`` (the weaker of each collinear pair
    at the start: (held, partner, correlation)); ``ridge``: masses held while optimising
    (they may be released for a last stage); ``optimised``: ``free`` less ``ridge``;
    ``probe_simulations``: the runs the collinearity probe took."""

    free: list[str]
    auto: list[tuple[str, str, float]]
    ridge: list[str]
    probe_simulations: int

    @property
    def optimised(self) -> list[str]:
        return [n for n in self.free if n not in self.ridge]
