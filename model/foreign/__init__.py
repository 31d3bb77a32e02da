"""An independent bench emulator of the inverted-pendulum WEC, written from the contract.

This package is the ground truth the project's gap diagnosis is tested against. It was
written from the model contract (its equations, file format and effect catalogue, docs/model.md,
docs/trials.md, docs/effects.md) and the original study alone and shares no code with the project's
own
simulator (it imports nothing from ``model`` outside ``model.foreign``). What it does
differently, on purpose:

- integrator: scipy's adaptive RK45 (rtol 1e-10, atol 1e-11 rad / 1e-10 rad/s) with
  dense output at the sample instants, not a fixed-step RK4 on the log's grid;
- input: a continuous torque, the DAQ command held at the DAQ's own rate (5 kHz by
  default, independent of the log rate), reconstructed so that every tick delivers the
  held impulse exactly; input delays shift that continuous signal;
- effects: the effect catalogue (docs/effects.md) plus off-grid shapes (Stribeck exponent, drag
exponent,
  cogging order, damped finite-stiffness backlash contact) and forces outside the
  catalogue (deflection damping, localised friction, load-dependent Coulomb, damping
  drift, input saturation and dead zone, Dahl hysteretic friction);
- sensors: encoders quantised to counts, tachometer or filtered-derivative velocities,
  white + pink/AR(1) torque noise, mains hum, zero offsets and clock jitter.

Modules: rig (parameters, bounds, random rigs), equations (right-hand sides, numba),
inputs (held-command reconstruction), effects (effect dicts to the force hook),
equilibrium (zero-input rest), integrate (solve_ivp driver), excitation (the paper's protocol,
docs/trials.md
signals), sensors (sensor chain), record (recordings, CSV, trial sets).
"""

from .effects import KNOWN as EFFECTS, plan_effects
from .equilibrium import equilibrium
from .excitation import BandNoise, Multisine, Sine, band_filter
from .integrate import RTOL, Trajectory
from .record import Recording, record, trial_set
from .rig import BOUNDS, CONSTANTS, DEFAULTS, default_rig, draw_rig, outside_bounds
from .sensors import JointSensor, SensorChain, TorqueSensor, draw_sensors

__all__ = [
    "BOUNDS", "CONSTANTS", "DEFAULTS", "EFFECTS", "RTOL", "BandNoise", "JointSensor",
    "Multisine", "Recording", "SensorChain", "Sine", "TorqueSensor", "Trajectory",
    "band_filter", "default_rig", "draw_rig", "draw_sensors", "equilibrium",
    "outside_bounds", "plan_effects", "record", "trial_set",
]
