"""Slots of the flat parameter vector the compiled core reads.

One layout serves all configurations: the 1-DOF swing puts ``m_tot``/``J_tot`` in the
``m_1``/``J_1`` slots; slots a configuration does not use stay zero. Effect slots (the
catalogue) are zero when the effect is absent, which makes the effect vanish exactly.
The power take-off slots (:mod:`model.analysis.power`) are likewise zero unless a PTO law
is closed around the model: the integrator then evaluates the generator torque
tau_gen = u_gen - c omega_rel - k_pto (theta_rel - theta_rel,eq) at every RK stage.
The sensor-side slots (``G_*``, ``TH0_*``, ``B0_*``, ``TV_*``) are read only by the Python
around the integrator: the measured torque has b_0 taken off and is divided by 1 + g, the
output angle is shifted by theta_0, the output velocity passes a first-order low-pass of
time constant tau_v. The term slots (``TF0``, ``TFR``, ``XJ``, ``XT``, ``XC``) follow the
first sensor slots; only the integrator's extra-torque copy reads them. The input offsets
and velocity lags came later and are appended after the term slots (slots are never
renumbered).
"""

from __future__ import annotations

# rigid-body and joint parameters
J1, M1, LY, LX, RY, RX, B1, MU1, M2, J2, R2, BREL, MU2, KB, THS = range(15)
# rig constants and derived quantities
N1, N2, TPEAK, G, WC, KAVG = range(15, 21)
# unmodelled effects (docs/effects.md), zero = absent
CQ_SW, CQ_PD, DMU_SW, VS_SW, DMU_PD, VS_PD, DELTA, K3, D_SW, D_GEN, COG_A, COG_N = range(21, 33)
# power take-off feedback, zero = open loop: damping c (N m s/rad), stiffness k_pto (N m/rad),
# the rest angle theta_rel,eq (rad) the stiffness acts about
PTO_C, PTO_K, PTO_TH = range(33, 36)
# sensor-side effects (docs/effects.md), zero = absent: input gains g of the torque columns
# (tau_swing, tau_gen) and encoder zero offsets theta_0 (swing, pendulum angle). They are
# applied in Python around the integrator (model.sim.simulate), never read by the compiled
# core, which knows the slots below NP_CORE only (numba freezes these constants into its
# cache, keyed on the source of the file that compiles them: never renumber a slot).
G_SW, G_GEN, TH0_SW, TH0_PD = range(36, 40)
# extra-torque terms beyond the catalogue (docs/effects.md, model.core.terms), coefficient
# zero = absent; read only by the integrator's extra-torque copy (model.sim.integrate):
# t_frac at the run's first sample and its increment per sample, then per term slot the
# joint code, the term code and the coefficient
TF0, TFR = 40, 41
XJ, XT, XC = 42, 46, 50  # each the first of MAX_TERMS (4) slots
# sensor-side effects appended later (docs/effects.md), zero = absent, read only around the
# integrator like G_* and TH0_*: torque-transducer zero offsets b_0 (tau_swing, tau_gen) and
# the time constants tau_v of the drives' velocity low-pass (swing, pendulum velocity)
B0_SW, B0_GEN, TV_SW, TV_PD = range(54, 58)

NP = 58
#: the slots the compiled core (model.core.dynamics, model.sim.integrate) reads
NP_CORE = 36

#: parameter name -> slot, per configuration
SLOTS = {
    "swing": {
        "m_tot": M1, "J_tot": J1, "L_y": LY, "L_x": LX, "b_1": B1, "mu_1": MU1,
    },
    "pendulum": {
        "m_2": M2, "J_2": J2, "r_2": R2, "b_rel": BREL, "mu_2": MU2,
        "k_backlash": KB, "theta_s": THS,
    },
    "system": {
        "m_1": M1, "J_1": J1, "L_y": LY, "L_x": LX, "r_y": RY, "r_x": RX, "b_1": B1,
        "mu_1": MU1, "m_2": M2, "J_2": J2, "r_2": R2, "b_rel": BREL, "mu_2": MU2,
        "k_backlash": KB, "theta_s": THS,
    },
}
CONSTANT_SLOTS = {"N_1": N1, "N_2": N2, "T_peak": TPEAK, "g": G, "omega_c": WC}
