"""The bench's geometry for the 3D view, from the model's parameters (no viser here).

Everything is in the x-z plane of the swing's motion (z up, angles about y), the swing's
pivot at the origin (docs/model.md, docs/parameters.md):

- a fixed A-frame carries the pivot axle and the swing drive motor (tau_swing);
- the swing hangs from the pivot: its centre of mass at (-L_x, -L_y) in the swing frame,
  a platform at the pin's height a = L_y - r_y, the pin at (r_x, -a);
- the inverted pendulum stands on the pin: an arm to its steel mass, a cube of m_2 of steel
  centred r_2 above the pin, turned by theta_rel relative to the swing;
- the pendulum's pulley drives the magnetic spring's through the belt, so that the spring
  turns N_2 times the pendulum (pulley radii R and R / N_2); its deflection is
  theta_mag = N_2 theta_rel - theta_s (its quasi-linear range is +-45 deg);
- the generator and its 3:1 gearbox sit on the pendulum's shaft, behind the pin.

:func:`rig_geometry` gives sizes and places, proportioned from the active parameters (a
heavier pendulum mass is a bigger cube, a longer r_2 a longer arm, another L_y another
pivot height); :func:`bob_position` and :func:`divergence` are what each frame needs.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["DEFAULTS", "QUASI_LINEAR_RAD", "bob_position", "deflection_color", "divergence",
           "rig_geometry", "rotate", "torque_color"]

#: Table A.1's system values, used for what the active configuration does not set
DEFAULTS = {"L_y": 0.384, "L_x": 0.029, "r_y": 0.103, "r_x": 0.04, "r_2": 0.095,
            "N_2": 0.7, "theta_s": math.radians(0.44), "m_1": 84.12, "m_2": 14.022}
QUASI_LINEAR_RAD = math.radians(45.0)  # the magnetic spring's quasi-linear range
STEEL_KG_M3 = 7850.0
PULLEY_M = 0.035  # the pendulum pulley's radius (the spring's is this / N_2)
HALF_DEPTH = 0.2  # half the A-frame's depth (y), m


def rotate(angle: float, x: float, z: float) -> tuple[float, float]:
    """(x, z) turned by ``angle`` about y, in the sense the view draws positive angles
    (``viser.transforms.SO3.from_y_radians(-angle)``)."""
    c, s = math.cos(angle), math.sin(angle)
    return x * c - z * s, x * s + z * c


def rig_geometry(config: str, params: dict | None = None) -> dict:
    """Sizes (m) and places of the rig's parts for ``config`` from ``params`` (names of
    docs/parameters.md; what is missing comes from :data:`DEFAULTS`)."""
    p = {**DEFAULTS, **{k: float(v) for k, v in (params or {}).items()
                        if isinstance(v, (int, float)) and math.isfinite(v)}}
    if config == "swing" and "m_tot" in p:
        p["m_1"] = p["m_tot"]
    a = p["L_y"] - p["r_y"]
    cube = (max(p["m_2"], 0.1) / STEEL_KG_M3) ** (1.0 / 3.0)
    n2 = min(max(p["N_2"], 0.2), 5.0)
    spring_x = p["r_x"] - (PULLEY_M + PULLEY_M / n2 + 0.06)
    ground = -(max(p["L_y"], a) + 0.3)
    return {
        "config": config,
        "a": a, "L_x": p["L_x"], "L_y": p["L_y"], "r_x": p["r_x"], "r_2": p["r_2"],
        "N_2": n2, "theta_s": p["theta_s"],
        "ground_z": ground, "frame_half_width": 0.45 * (-ground),
        "half_depth": HALF_DEPTH,
        "swing_com": (-p["L_x"], -p["L_y"]),
        "swing_com_radius": 0.011 * max(p["m_1"], 1.0) ** (1.0 / 3.0),
        "platform": (max(0.3, 2 * abs(p["r_x"]) + 2 * abs(spring_x) + 0.1), 0.02),
        "pin": (p["r_x"], -a),
        "mass_cube": cube,
        "arm_length": max(p["r_2"] - cube / 2, 0.02),
        "pulley": PULLEY_M, "spring_pulley": PULLEY_M / n2,
        "spring_center": (spring_x, -a),
        "spring_radius": max(0.06, PULLEY_M / n2 + 0.015),
        "belt": _belt(p["r_x"], -a, PULLEY_M, spring_x, -a, PULLEY_M / n2),
    }


def _belt(x1, z1, r1, x2, z2, r2) -> np.ndarray:
    """The belt's two straight runs between pulleys (x1, z1, r1) and (x2, z2, r2): the
    outer tangents, as 2 x 2 points (x, z)."""
    dx, dz = x2 - x1, z2 - z1
    d = math.hypot(dx, dz)
    ux, uz = dx / d, dz / d
    c = (r1 - r2) / d  # cosine of the angle between the centre line and the normals
    s = math.sqrt(max(1.0 - c * c, 0.0))
    runs = []
    for sign in (1.0, -1.0):
        nx, nz = c * ux - sign * s * uz, c * uz + sign * s * ux
        runs.append([(x1 + r1 * nx, z1 + r1 * nz), (x2 + r2 * nx, z2 + r2 * nz)])
    return np.asarray(runs)


def bob_position(geom: dict, th_swing: float, th_rel: float) -> tuple[float, float]:
    """World (x, z) of the pendulum mass's centre for these angles (rad)."""
    px, pz = geom["pin"]
    bx, bz = rotate(th_rel, 0.0, geom["r_2"])
    return rotate(th_swing, px + bx, pz + bz)


def divergence(sim: np.ndarray, meas: np.ndarray, floor: dict[str, float] | None,
               names=("theta_swing", "theta_rel")) -> np.ndarray:
    """|measured - simulated| of each angle in units of its noise floor (standard
    deviation, rad), per sample: ``(n, 2)``; NaN where no floor is known."""
    out = np.full(sim.shape, np.nan)
    for j, name in enumerate(names):
        sd = (floor or {}).get(name)
        if sd is not None and sd > 0:
            out[:, j] = np.abs(meas[:, j] - sim[:, j]) / sd
    return out


def deflection_color(theta_mag: float) -> tuple[int, int, int]:
    """Green at rest, amber at the end of the spring's quasi-linear range (45 deg), red
    at 90 deg (where it weakens towards its unstable point)."""
    u = min(abs(theta_mag) / (2 * QUASI_LINEAR_RAD), 1.0)
    stops = ((0.0, (60, 170, 90)), (0.5, (240, 170, 40)), (1.0, (210, 40, 40)))
    for (u0, c0), (u1, c1) in zip(stops, stops[1:]):
        if u <= u1:
            w = (u - u0) / (u1 - u0)
            return tuple(int(round(a + w * (b - a))) for a, b in zip(c0, c1))  # type: ignore
    return stops[-1][1]


def torque_color(tau: float, peak: float) -> tuple[int, int, int]:
    """Grey at no torque, towards red (positive) or blue (negative) at ``peak``."""
    u = 0.0 if peak <= 0 else max(-1.0, min(tau / peak, 1.0))
    grey, end = (150, 150, 150), ((200, 50, 40) if u > 0 else (40, 90, 210))
    return tuple(int(round(g + abs(u) * (e - g))) for g, e in zip(grey, end))  # type: ignore
