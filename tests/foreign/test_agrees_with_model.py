"""The foreign bench agrees with ipwec's simulator on clean data: same physics, other code.

The only test of the foreign package that imports the model. Both simulate the
default rig (no effect) from their own zero-input equilibrium, driven by the same torque
commands: the foreign bench's DAQ holds them at 2 kHz (its continuous reconstruction of a
held output), the model holds the same samples over its 0.5 ms step (RK4, 4 substeps); the
foreign bench reads the motion at 200 Hz through 32-bit encoders and noiseless
tachometers, solve_ivp at rtol 1e-10. What is left is the two integrators' error and the
reconstruction's (the foreign bench's own tests bound it at a few 1e-9 rad).
"""

import numpy as np
import pytest

import model
from model import foreign
from model.foreign.sensors import JointSensor, SensorChain, TorqueSensor

RATE, DAQ, SECONDS = 200.0, 2000.0, 30.0


def _chain():
    joint = JointSensor(bits=32)
    quiet = TorqueSensor(white_sd=0.0)
    return SensorChain(RATE, joint, joint, quiet, quiet, jitter_sd=0.0)


def _commands(config):
    """The DAQ's samples of two pink multisines, one sample past the end (held to it)."""
    _, u = model.pink_multisine(rms=1.0, seed=3, period=SECONDS, periods=1.0, rate=DAQ)
    _, v = model.pink_multisine(rms=1.0, seed=4, period=SECONDS, periods=1.0, rate=DAQ)
    both = {"tau_swing": 2.0 * np.append(u, u[0]), "tau_gen": 0.3 * np.append(v, v[0])}
    return {k: both[k] for k in model.INPUTS[config]}


@pytest.mark.parametrize("config", ["swing", "pendulum", "system"])
def test_clean_trials_agree_with_model_simulate(config):
    commands = _commands(config)
    rec = foreign.record(config, foreign.default_rig(config), [], _chain(), commands,
                         SECONDS, seed=1, daq_hz=DAQ)
    sim = model.simulate(config, model.default_params(config), dt=1.0 / DAQ, substeps=4,
                         **commands)
    step = int(DAQ / RATE)
    for ch in model.MEASURED[config]:
        got = rec.columns[ch]
        want = getattr(sim, ch)[::step][:got.size]
        assert got.size == want.size
        scale = np.max(np.abs(want - want.mean()))
        # the motion is large (tenths of a rad); the two agree to a millionth of it
        assert scale > 0.01, ch
        assert np.max(np.abs(got - want)) < 2e-6 * scale, (ch, np.max(np.abs(got - want)))
