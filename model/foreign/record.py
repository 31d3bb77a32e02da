"""Recordings: a simulated trial read through a sensor chain, and the paper's trial sets.

``record`` drives the rig with DAQ commands (held at ``daq_hz``), integrates from the
zero-input equilibrium (or x0, in the configuration's state order (docs/model.md)), samples the
states at the chain's jittered instants and writes the columns of the trial file format
(docs/trials.md):
``t`` (nominal stamps), torque columns (what the transducers read: the held command at
the sample instant, times 1 + g of ``input_gain``, plus b_0 of ``input_offset`` and the
transducer's noise; they stand before any input delay, saturation or dead zone), angle
columns (``angle_offset`` added before the encoder) and velocity columns
(``velocity_lag``: a tachometer reads the exactly filtered velocity; a derivative
source is filtered once more, digitally).
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .effects import plan_effects
from .equations import I_N_2, I_THETA_S, N_MECHANICAL, parameter_vector
from .equilibrium import equilibrium
from .excitation import (BAND_NOISE_S, MULTISINE_PERIOD_S, MULTISINE_PERIODS, RMS_DEFAULT,
                         BandNoise, Multisine, sample_command)
from .inputs import shape_applied
from .integrate import ATOL_ANGLE, ATOL_VELOCITY, METHOD, RTOL, integrate
from .sensors import (SensorChain, first_order_lowpass, read_angle, read_velocity,
                      torque_noise)

DAQ_HZ = 5000.0
SPRING_QUASI_LINEAR_DEG = 45.0   # the paper's quasi-linear range of the spring
INPUTS = {"swing": ("tau_swing",), "pendulum": ("tau_gen",),
          "system": ("tau_swing", "tau_gen")}
JOINTS = {"swing": ("swing",), "pendulum": ("rel",), "system": ("swing", "rel")}
_EFFECT_JOINT = {"swing": "swing", "rel": "pendulum"}


@dataclass(frozen=True)
class Recording:
    """One trial: ``columns`` (name -> array, SI), ``truth`` (JSON-ready), ``metadata``."""

    name: str
    columns: dict
    truth: dict
    metadata: dict
    sensor_metadata: dict = field(default_factory=dict)

    def frame(self) -> pd.DataFrame:
        """The columns as a DataFrame in the trial file format (docs/trials.md) order."""
        return pd.DataFrame(self.columns)

    def to_csv(self, path, state_sensors: bool = True) -> Path:
        """Write the trial file format (docs/trials.md) CSV (``# key: value`` lines, header, rows);
        the
        sensor metadata lines only when ``state_sensors``. Returns the path."""
        path = Path(path)
        meta = {k: v for k, v in self.metadata.items() if k not in self.sensor_metadata}
        if state_sensors:
            meta.update(self.sensor_metadata)
        with path.open("w", newline="") as handle:
            for key, value in meta.items():
                handle.write(f"# {key}: {str(value).replace(chr(10), ' ')}\n")
            self.frame().to_csv(handle, index=False, float_format="%.12g")
        return path


def _held_commands(config, inputs, n_ticks, daq_hz):
    unknown = set(inputs) - set(INPUTS[config])
    if unknown:
        raise ValueError(f"inputs {sorted(unknown)} do not drive the {config} rig "
                         f"(it takes {INPUTS[config]})")
    commands = np.zeros((2, n_ticks))
    for row, name in enumerate(("tau_swing", "tau_gen")):
        if name in inputs:
            commands[row] = sample_command(inputs[name], daq_hz, n_ticks)
    return commands


def _true_outputs(config, y):
    if config == "swing":
        return {"theta_swing": y[:, 0], "omega_swing": y[:, 1]}
    if config == "pendulum":
        return {"theta_rel": y[:, 0], "omega_rel": y[:, 1]}
    return {"theta_swing": y[:, 0], "theta_rel": y[:, 1] - y[:, 0],
            "omega_swing": y[:, 2], "omega_rel": y[:, 3] - y[:, 2]}


def _read_columns(config, sensors, plan, commands, t_actual, y, daq_hz, rngs):
    true = _true_outputs(config, y)
    columns = {}
    ticks = np.minimum((t_actual * daq_hz).astype(np.int64), commands.shape[1] - 1)
    for row, name in enumerate(("tau_swing", "tau_gen")):
        if name in INPUTS[config]:
            reading = commands[row, ticks] * (1.0 + plan.gain.get(name, 0.0))
            reading += plan.offset.get(name, 0.0)
            columns[name] = reading + torque_noise(getattr(sensors, name), t_actual,
                                                   sensors.sample_hz, sensors.mains_hz,
                                                   next(rngs))
    for joint in JOINTS[config]:
        sensor, location = getattr(sensors, joint), _EFFECT_JOINT[joint]
        angle = true[f"theta_{joint}"] + plan.angle_offset.get(location, 0.0)
        columns[f"theta_{joint}"] = read_angle(sensor, angle, next(rngs))
        velocity = true[f"omega_{joint}"]
        lag = plan.velocity_lag.get(location)
        if lag is not None and sensor.velocity == "tachometer":
            velocity = y[:, lag]
        omega = read_velocity(sensor, velocity, columns[f"theta_{joint}"],
                              sensors.sample_hz, next(rngs))
        if lag is not None and sensor.velocity == "derivative":
            tau_v = float(plan.table[plan.table[:, 7] == lag][0, 2])
            omega = first_order_lowpass(omega, 1.0 / (2 * math.pi * tau_v),
                                        sensors.sample_hz)
        columns[f"omega_{joint}"] = omega
    order = ["tau_swing", "tau_gen", "theta_swing", "theta_rel", "omega_swing", "omega_rel"]
    return {k: columns[k] for k in order if k in columns}


def _initial_state(config, P, plan, x0):
    if x0 is None:
        return equilibrium(config, P, plan.table, plan.n_states)
    x0 = np.asarray(x0, dtype=float)
    if x0.size != N_MECHANICAL[config]:
        raise ValueError(f"x0 of the {config} rig has {N_MECHANICAL[config]} entries "
                         f"(the state order of docs/model.md), got {x0.size}")
    return np.concatenate([x0, np.zeros(plan.n_states)])


def record(config, rig, effects, sensors: SensorChain, inputs, duration, seed, x0=None, *,
           daq_hz=DAQ_HZ, name="trial", description=None, state_sensors=True,
           input_mode="reconstructed") -> Recording:
    """Simulate ``duration`` s of the ``config`` rig and read it through ``sensors``.

    ``inputs``: {"tau_swing"/"tau_gen": excitation, callable of t (s) or array of DAQ
    samples}, N m; ``seed`` seeds the sensor noise and jitter. Raises ValueError for
    inputs or effects the configuration cannot take.
    """
    if rig["config"] != config:
        raise ValueError(f"rig is for {rig['config']!r}, not {config!r}")
    plan = plan_effects(config, effects, N_MECHANICAL[config])
    P = parameter_vector(rig, duration)
    n_ticks = int(math.ceil(duration * daq_hz)) + 2
    commands = _held_commands(config, inputs, n_ticks, daq_hz)
    held = np.vstack([shape_applied(commands[i], plan.saturation.get(key),
                                    plan.deadzone.get(key))
                      for i, key in enumerate(("tau_swing", "tau_gen"))])
    rngs = iter(np.random.default_rng(s) for s in _seed_sequence(seed).spawn(16))
    t_nominal, t_actual = sensors.sample_times(duration, next(rngs))
    y0 = _initial_state(config, P, plan, x0)
    trajectory = integrate(config, P, plan, held, daq_hz, t_actual, y0,
                           input_mode=input_mode)
    columns = {"t": t_nominal, **_read_columns(config, sensors, plan, commands, t_actual,
                                               trajectory.y, daq_hz, rngs)}
    theta_rel = _true_outputs(config, trajectory.y).get("theta_rel")
    spring_max = (None if theta_rel is None else
                  float(np.degrees(np.max(np.abs(P[I_N_2] * theta_rel - P[I_THETA_S])))))
    truth = {"config": config, "rig": _jsonable(rig), "effects": _jsonable(effects or []),
             "sensors": sensors.to_dict(), "daq_hz": daq_hz, "duration": duration,
             "seed": _seed_record(seed), "x0": y0.tolist(), "input_mode": input_mode,
             "integrator": {"method": METHOD, "rtol": RTOL, "atol_angle": ATOL_ANGLE,
                            "atol_velocity": ATOL_VELOCITY},
             "nfev": trajectory.nfev, "wall_s": trajectory.wall_s,
             "spring_max_deg": spring_max}
    if spring_max is not None and spring_max > SPRING_QUASI_LINEAR_DEG:
        warnings.warn(f"trial {name}: the magnetic spring reaches {spring_max:.1f} deg, "
                      f"beyond its quasi-linear +-{SPRING_QUASI_LINEAR_DEG:g} deg; lower "
                      "the tau_gen RMS to stay inside it", stacklevel=2)
    sensor_meta = sensors.metadata(config)
    metadata = {"config": config,
                "description": description or f"foreign emulator trial {name}"}
    if state_sensors:
        metadata.update(sensor_meta)
    return Recording(name, columns, truth, metadata, sensor_meta)


def _seed_sequence(seed) -> np.random.SeedSequence:
    return seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)


def _seed_record(seed):
    sequence = _seed_sequence(seed)
    return {"entropy": str(sequence.entropy), "spawn_key": list(sequence.spawn_key)}


def _jsonable(value):
    return json.loads(json.dumps(value, default=lambda o: o.tolist()
                                 if isinstance(o, np.ndarray) else float(o)))


def _trial_signals(config, seed, kind, duration, period_s):
    seeds = _seed_sequence(seed).generate_state(8)
    signals = {}
    for j, name in enumerate(INPUTS[config]):
        rms = RMS_DEFAULT[name]
        if kind == "multisine":
            first = Multisine(int(seeds[2 * j]), rms, period_s)
            second = Multisine(int(seeds[2 * j + 1]), rms, period_s)
            signals[name] = [first, second, first.scaled(5 / 4), second.scaled(3 / 4)]
        elif kind == "band_noise":
            signals[name] = [BandNoise(int(seeds[4 * j + i]) + i, rms, duration)
                             for i in range(4)]
        else:
            raise ValueError(f"trial kind {kind!r} is not 'multisine' or 'band_noise'")
    return signals


def trial_set(config, rig, effects, sensors, seed, duration=None, kind="multisine", *,
              period_s=None, **record_options) -> dict:
    """The paper's four trials (the paper's protocol, docs/trials.md): train_1..3 and validation
    Recordings.

    multisine: two pink multisines and copies of them scaled 5:4 and 3:4 (period 300 s
    or the duration if shorter; 2.5 periods by default); band_noise: four independent
    filtered-noise trials (600 s by default). Each trial has its own noise seed.
    """
    if duration is None:
        duration = (MULTISINE_PERIODS * MULTISINE_PERIOD_S if kind == "multisine"
                    else BAND_NOISE_S)
    period_s = period_s or min(MULTISINE_PERIOD_S, duration)
    signals = _trial_signals(config, seed, kind, duration, period_s)
    noise_seeds = _seed_sequence(seed).spawn(5)[1:]
    names = ("train_1", "train_2", "train_3", "validation")
    return {name: record(config, rig, effects, sensors,
                         {k: v[i] for k, v in signals.items()}, duration, noise_seeds[i],
                         name=name, description=f"{kind} trial {name}", **record_options)
            for i, name in enumerate(names)}
