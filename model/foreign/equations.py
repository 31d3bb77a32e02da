"""Right-hand sides of the equations of docs/model.md, compiled with numba.

State layouts (docs/model.md), then the effect states in table order:
    swing     y = [theta_1, omega_1, ...]
    pendulum  y = [theta_rel, omega_rel, ...]
    system    y = [theta_1, theta_2, omega_1, omega_2, ...]     (global angles)
The parameter vector ``P`` is indexed by the ``I_*`` constants (SI units; the swing
configuration stores m_tot, J_tot in the m_1, J_1 slots). The force hook is the effect
table ``E`` (codes.py): ``spring_torque`` reads spring and backlash rows, ``joint_torque``
adds friction and joint-torque rows to the model's friction of a joint, ``effect_rates``
gives the derivatives of the effect states. The applied inputs come from
``input_torque``, the reconstruction of the held command that inputs.py describes.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .codes import (BACKLASH, COGGING, CONTACT_RAMP_RAD, DAMPING_DRIFT, DEFLECTION_DAMPING,
                    DRAG, HYSTERETIC, LOAD_COULOMB, LOC_PENDULUM, LOC_SWING,
                    LOCALISED_FRICTION, SPRING_STIFFNESS, STRIBECK, VELOCITY_LAG)
from .inputs import MODE_STAIRCASE

(I_N_1, I_N_2, I_T_PEAK, I_G, I_OMEGA_C, I_M_1, I_J_1, I_L_Y, I_L_X, I_R_Y, I_R_X,
 I_B_1, I_MU_1, I_M_2, I_J_2, I_R_2, I_B_REL, I_MU_2, I_K_BACKLASH, I_THETA_S,
 I_DURATION) = range(21)
N_PARAMS = 21


@njit(cache=True)
def input_torque(t, held, dt, delay, mode):
    """Applied torque (N m) at time t (s) from the held values ``held`` (one per tick).

    The impulse-preserving reconstruction described in inputs.py (``mode`` 0), or the
    literal staircase (``mode`` 1).
    """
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
    start = a_k if k == 0 else 0.5 * (held[k - 1] + a_k)
    end = a_k if k == n - 1 else 0.5 * (a_k + held[k + 1])
    bump = 6.0 * (a_k - 0.5 * (start + end))
    return start + (end - start) * s + bump * s * (1.0 - s)


@njit(cache=True)
def spring_torque(theta_rel, omega_rel, P, E):
    """tau_s on the pendulum joint, N m (docs/model.md, 3.1 with backlash/spring effects)."""
    n2 = P[I_N_2]
    theta_mag = n2 * theta_rel - P[I_THETA_S]
    k_series = P[I_K_BACKLASH]
    k_3 = 0.0
    delta = 0.0
    c_contact = 0.0
    for i in range(E.shape[0]):
        if E[i, 0] == SPRING_STIFFNESS:
            k_3 += E[i, 2]
        elif E[i, 0] == BACKLASH:
            delta = E[i, 2]
            if E[i, 3] > 0.0:
                k_series = E[i, 3]
                c_contact = E[i, 4]
    engaged = theta_mag
    if delta > 0.0:
        engaged = math.copysign(max(abs(theta_mag) - delta, 0.0), theta_mag)
    if engaged == 0.0:
        return 0.0
    curve = P[I_T_PEAK] * math.sin(engaged) + k_3 * engaged ** 3
    # k_eq * theta = k_b * T_s / (k_b + T_s / theta): springs in series, no 1/0 at T_s = 0
    transmitted = k_series * curve / (k_series + curve / engaged)
    if c_contact > 0.0:
        weight = math.tanh(abs(engaged) / CONTACT_RAMP_RAD)
        transmitted += c_contact * weight * n2 * omega_rel
        if transmitted * engaged < 0.0:   # a contact pushes, never pulls
            transmitted = 0.0
    return -n2 * transmitted


@njit(cache=True)
def joint_torque(location, theta, omega, t_frac, load, P, E, y):
    """Friction plus effect torques on one joint, N m (opposing that joint's motion).

    ``theta``, ``omega``: the joint's own angle and velocity (swing: theta_1; pendulum:
    theta_rel); ``load``: the magnitude of the load torque for ``load_coulomb``.
    """
    w_c = P[I_OMEGA_C]
    if location == LOC_SWING:
        b, level = P[I_B_1], P[I_MU_1]
    else:
        b, level = P[I_B_REL], P[I_MU_2]
    sgn = math.tanh(omega / w_c)
    extra = 0.0
    for i in range(E.shape[0]):
        if E[i, 1] != location:
            continue
        code = E[i, 0]
        p0, p1, p2 = E[i, 2], E[i, 3], E[i, 4]
        if code == STRIBECK:
            level += p0 * math.exp(-abs(omega / p1) ** p2)
        elif code == DRAG:
            extra -= p0 * math.copysign(abs(omega) ** p1, omega)
        elif code == COGGING:
            extra -= p0 * math.sin(p1 * theta)
        elif code == DEFLECTION_DAMPING:
            extra -= p0 * theta * theta * omega
        elif code == LOCALISED_FRICTION:
            extra -= p0 * math.exp(-((theta - p1) / p2) ** 2) * sgn
        elif code == LOAD_COULOMB:
            extra -= p0 * load * sgn
        elif code == DAMPING_DRIFT:
            extra -= p0 * t_frac * omega
        elif code == HYSTERETIC:
            extra -= y[int(E[i, 7])]
    return -b * omega - level * sgn + extra


@njit(cache=True)
def effect_rates(dy, y, omega_swing, omega_rel, E):
    """Derivatives of the effect states (Dahl friction N m/s, lagged velocity rad/s^2)."""
    for i in range(E.shape[0]):
        code = E[i, 0]
        if code != HYSTERETIC and code != VELOCITY_LAG:
            continue
        k = int(E[i, 7])
        omega = omega_swing if E[i, 1] == LOC_SWING else omega_rel
        if code == HYSTERETIC:   # Dahl: dF/dt = sigma (omega - |omega| F / F_c)
            dy[k] = E[i, 3] * (omega - abs(omega) * y[k] / E[i, 2])
        else:
            dy[k] = (omega - y[k]) / E[i, 2]


@njit(cache=True)
def rhs_swing(t, y, P, E, held, dt, delay, mode):
    """dy/dt of the swing with the pendulum locked (docs/model.md, 3.4)."""
    theta, omega = y[0], y[1]
    tau_swing = input_torque(t, held[0], dt, delay[0], mode)
    gravity = -P[I_M_1] * P[I_G] * (P[I_L_Y] * math.sin(theta) - P[I_L_X] * math.cos(theta))
    friction = joint_torque(LOC_SWING, theta, omega, t / P[I_DURATION], abs(gravity),
                            P, E, y)
    dy = np.empty_like(y)
    dy[0] = omega
    dy[1] = (tau_swing + gravity + friction) / P[I_J_1]
    effect_rates(dy, y, omega, 0.0, E)
    return dy


@njit(cache=True)
def rhs_pendulum(t, y, P, E, held, dt, delay, mode):
    """dy/dt of the pendulum with the swing locked at theta_1 = 0 (docs/model.md, 3.5)."""
    theta, omega = y[0], y[1]
    tau_gen = input_torque(t, held[1], dt, delay[1], mode)
    tau_s = spring_torque(theta, omega, P, E)
    gravity = P[I_M_2] * P[I_G] * P[I_R_2] * math.sin(theta)
    friction = joint_torque(LOC_PENDULUM, theta, omega, t / P[I_DURATION], abs(tau_s),
                            P, E, y)
    dy = np.empty_like(y)
    dy[0] = omega
    dy[1] = (P[I_N_1] * tau_gen + gravity + tau_s + friction) / P[I_J_2]
    effect_rates(dy, y, 0.0, omega, E)
    return dy


@njit(cache=True)
def rhs_system(t, y, P, E, held, dt, delay, mode):
    """dy/dt of the 2-DOF system (docs/model.md, 3.2); the 2x2 mass matrix solved by Cramer's
    rule."""
    th1, th2, w1, w2 = y[0], y[1], y[2], y[3]
    phi, w_rel = th2 - th1, w2 - w1
    tau_swing = input_torque(t, held[0], dt, delay[0], mode)
    tau_gen = input_torque(t, held[1], dt, delay[1], mode)
    m2, r2, g, rx = P[I_M_2], P[I_R_2], P[I_G], P[I_R_X]
    a = P[I_L_Y] - P[I_R_Y]
    m11 = P[I_J_1] + m2 * (a * a + rx * rx)
    m12 = -m2 * r2 * (a * math.cos(phi) + rx * math.sin(phi))
    m22 = P[I_J_2]
    h = m2 * r2 * (a * math.sin(phi) - rx * math.cos(phi))
    g1 = (-P[I_M_1] * g * (P[I_L_Y] * math.sin(th1) - P[I_L_X] * math.cos(th1))
          - m2 * g * (a * math.sin(th1) + rx * math.cos(th1)))
    g2 = m2 * g * r2 * math.sin(th2)
    tau_s = spring_torque(phi, w_rel, P, E)
    t_frac = t / P[I_DURATION]
    f1 = joint_torque(LOC_SWING, th1, w1, t_frac, abs(g1), P, E, y)
    fr = joint_torque(LOC_PENDULUM, phi, w_rel, t_frac, abs(tau_s), P, E, y)
    n1 = P[I_N_1]
    q1 = tau_swing - n1 * tau_gen + g1 + f1 - fr - tau_s - h * w2 * w2
    q2 = n1 * tau_gen + g2 + fr + tau_s + h * w1 * w1
    det = m11 * m22 - m12 * m12
    dy = np.empty_like(y)
    dy[0] = w1
    dy[1] = w2
    dy[2] = (m22 * q1 - m12 * q2) / det
    dy[3] = (m11 * q2 - m12 * q1) / det
    effect_rates(dy, y, w1, w_rel, E)
    return dy


RHS = {"swing": rhs_swing, "pendulum": rhs_pendulum, "system": rhs_system}
N_MECHANICAL = {"swing": 2, "pendulum": 2, "system": 4}


def parameter_vector(rig: dict, duration: float) -> np.ndarray:
    """The rig dict as the float64 vector the right-hand sides index (SI units)."""
    P = np.zeros(N_PARAMS)
    names = {I_N_1: "N_1", I_N_2: "N_2", I_T_PEAK: "T_peak", I_G: "g",
             I_OMEGA_C: "omega_c", I_L_Y: "L_y", I_L_X: "L_x", I_R_Y: "r_y",
             I_R_X: "r_x", I_B_1: "b_1", I_MU_1: "mu_1", I_M_2: "m_2", I_J_2: "J_2",
             I_R_2: "r_2", I_B_REL: "b_rel", I_MU_2: "mu_2",
             I_K_BACKLASH: "k_backlash", I_THETA_S: "theta_s"}
    for index, name in names.items():
        P[index] = float(rig.get(name, 0.0))
    swing = rig["config"] == "swing"
    P[I_M_1] = float(rig["m_tot"] if swing else rig.get("m_1", 0.0))
    P[I_J_1] = float(rig["J_tot"] if swing else rig.get("J_1", 0.0))
    P[I_DURATION] = max(float(duration), 1e-9)
    return P
