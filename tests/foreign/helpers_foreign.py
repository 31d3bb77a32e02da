"""Shared helpers of the foreign-emulator tests (plain module, no conftest)."""

import numpy as np

from model.foreign.effects import plan_effects
from model.foreign.equations import N_MECHANICAL, parameter_vector
from model.foreign.equilibrium import equilibrium
from model.foreign.integrate import integrate
from model.foreign.sensors import JointSensor, SensorChain, TorqueSensor


def quiet_sensors(sample_hz=1000.0, **changes):
    """A chain with fine encoders, noiseless tachometers and noiseless transducers."""
    chain = dict(sample_hz=sample_hz, swing=JointSensor(30), rel=JointSensor(30),
                 tau_swing=TorqueSensor(0.0), tau_gen=TorqueSensor(0.0))
    chain.update(changes)
    return SensorChain(**chain)


def free_motion(config, rig, x0, duration, sample_hz=200.0, effects=()):
    """True states of an unforced run from x0 (mechanical part), at sample_hz."""
    plan = plan_effects(config, list(effects), N_MECHANICAL[config])
    P = parameter_vector(rig, duration)
    x0 = np.asarray(x0, float)[:N_MECHANICAL[config]]
    y0 = np.concatenate([x0, np.zeros(plan.n_states)])
    t = np.arange(int(duration * sample_hz) + 1) / sample_hz
    held = np.zeros((2, 1))
    return t, integrate(config, P, plan, held, 5000.0, t, y0).y


def rest(config, rig, effects=()):
    plan = plan_effects(config, list(effects), N_MECHANICAL[config])
    return equilibrium(config, parameter_vector(rig, 1.0), plan.table, plan.n_states)
