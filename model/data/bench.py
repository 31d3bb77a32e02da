"""Bench emulator: synthetic trials that behave like the rig (issue 3).

Truth = the ``nonlinear`` model with any rig-side catalogue effects
(:mod:`model.core.effects`), driven by the actuators' true torques; a sensor model turns it
into what the bench records at 1 kHz:

- angles: encoder quantisation, 18 bit per revolution on the pendulum angle, 25 bit on the
  swing;
- velocities as the drives report them: the true velocity plus the white noise of one-sample
  differencing of the drive encoder (generator: 19 bit behind the 3:1 gearbox; swing motor:
  25 bit), sigma = q / (dt sqrt 12), plus a small electronic floor;
- torques: the input columns are what the transducers measured (true torque plus
  transducer noise: 0.02 N m RMS on the +-200 N m swing transducer, 0.005 N m on the
  +-50 N m generator one), not the true torque.

Each noise can be scaled per channel (``SensorModel.noise_scale``, :meth:`SensorModel.scaled`):
the encoder quantum of an angle, the velocity sigma of a velocity, the transducer noise of a
torque (0 turns it off).

Sensor-side effects of the truth (the catalogue's ``input_gain``, ``input_offset``,
``angle_offset``, ``velocity_lag``) are not simulated as model corrections: the rig is
simulated as modelled (those effects removed) and they act on the columns, as on the bench: a
torque column reads (1 + g) x the true torque + b_0 plus its noise, an angle column reads
quantise(true angle + theta_0), a velocity column the true velocity through the drive's
first-order low-pass of time constant tau_v (:func:`model.sim.simulate.lag_filter`, the
model's own discretisation, started at the first sample) plus the velocity noise, which is
added after the filter so that the column's noise stays the sensor model's.

Trials follow the paper's protocol (docs/model.md): ``swing`` four pink multisines (two
signals plus copies scaled 5:4 and 3:4), ``pendulum`` four filtered-noise records of zero
mean scaled so the spring stays within +-45 deg, ``system`` four multisines on both inputs.
The first three are for training, the fourth (the 3:4 copy, or the fourth noise record)
for validation.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Mapping

import numpy as np

from ..core.configs import INPUTS, MEASURED, OUTPUTS, check_config
from ..core.effects import is_sensor
from ..core.errors import ConfigError
from ..core.params import ParamSet, default_params
from .signals import filtered_noise, pink_multisine
from ..sim.simulate import (lag_filter, sensor_biases, sensor_gains, sensor_lags,
                            sensor_offsets, simulate)
from .trials import Trial, trial_from_arrays, write_trial

__all__ = ["SensorModel", "emulate", "rig_truth", "protocol_inputs", "bench_trials",
           "write_bench", "TRIAL_NAMES", "DEFAULT_RMS", "NOISE_CHANNELS"]

TRIAL_NAMES = ("train_1", "train_2", "train_3", "validation")
#: RMS of the input torques (N m) of the protocol's unscaled signals
DEFAULT_RMS = {"tau_swing": 2.0, "tau_gen": 0.4}
_SPRING_LIMIT = np.deg2rad(45.0)
#: the channels and input columns whose noise a SensorModel can scale
NOISE_CHANNELS = OUTPUTS + ("tau_swing", "tau_gen")


@dataclass(frozen=True)
class SensorModel:
    """The bench's sensors. Angles quantised, velocities and torques noisy (SI).

    ``noise_scale``: (channel or input column, factor) pairs (a mapping is accepted and
    stored sorted, so the model stays hashable); the factor multiplies that channel's
    noise: the encoder quantum of theta_swing/theta_rel, the velocity sigma of
    omega_swing/omega_rel, the transducer noise of tau_swing/tau_gen. Unlisted: 1.
    """

    rate_hz: float = 1000.0
    bits_rel: int = 18
    bits_swing: int = 25
    drive_bits_rel: int = 19  # generator encoder, behind the N_1 gearbox
    drive_bits_swing: int = 25
    velocity_floor: float = 2e-4  # rad/s RMS, drive electronics
    torque_noise_swing: float = 0.02  # N m RMS
    torque_noise_gen: float = 0.005  # N m RMS
    noise_scale: tuple[tuple[str, float], ...] = ()

    def __post_init__(self):
        items = self.noise_scale.items() if isinstance(self.noise_scale, Mapping) else \
            self.noise_scale
        clean = {}
        for name, factor in items:
            if name not in NOISE_CHANNELS:
                raise ConfigError(f"noise_scale: unknown channel {name!r}; expected one of "
                                  f"{', '.join(NOISE_CHANNELS)}")
            if isinstance(factor, bool) or not isinstance(factor, (int, float, np.number)) \
                    or not (math.isfinite(factor) and factor >= 0):
                raise ConfigError(f"noise_scale of {name} must be a finite number >= 0, "
                                  f"got {factor!r}")
            clean[name] = float(factor)
        object.__setattr__(self, "noise_scale", tuple(sorted(clean.items())))

    def scale(self, channel: str) -> float:
        """The factor on ``channel``'s noise (1 unless ``noise_scale`` sets it)."""
        return dict(self.noise_scale).get(channel, 1.0)

    def scaled(self, **factors: float) -> "SensorModel":
        """A new model with these channels' noise multiplied by the factors (on top of any
        factor already set), e.g. ``scaled(theta_rel=0.5, tau_gen=0.0)``."""
        merged = dict(self.noise_scale)
        for name, factor in factors.items():
            if name not in NOISE_CHANNELS:
                raise ConfigError(f"scaled: unknown channel {name!r}; expected one of "
                                  f"{', '.join(NOISE_CHANNELS)}")
            merged[name] = merged.get(name, 1.0) * factor
        return replace(self, noise_scale=tuple(merged.items()))

    def velocity_sigma(self, channel: str, n_1: float = 3.0) -> float:
        """RMS noise (rad/s) of velocity ``channel`` (one-sample differencing of the drive
        encoder, with the electronic floor), times its noise scale."""
        dt = 1.0 / self.rate_hz
        if channel == "omega_rel":
            q = 2 * np.pi / 2**self.drive_bits_rel / n_1
        else:
            q = 2 * np.pi / 2**self.drive_bits_swing
        sigma = float(np.hypot(q / (dt * np.sqrt(12.0)), self.velocity_floor))
        return sigma * self.scale(channel)

    def quantum(self, channel: str) -> float:
        """Encoder count (rad) of angle ``channel``, times its noise scale (0: unquantised)."""
        bits = self.bits_rel if channel == "theta_rel" else self.bits_swing
        return 2 * np.pi / 2**bits * self.scale(channel)

    def torque_sigma(self, role: str) -> float:
        """RMS transducer noise (N m) of input column ``role``, times its noise scale."""
        base = self.torque_noise_swing if role == "tau_swing" else self.torque_noise_gen
        return base * self.scale(role)

    def to_dict(self) -> dict:
        """JSON form (truth.json): the fields, ``noise_scale`` as {channel: factor}."""
        return {**asdict(self), "noise_scale": dict(self.noise_scale)}


def rig_truth(truth: ParamSet) -> ParamSet:
    """The truth as the rig is: its sensor-side effects (input gains and offsets, angle
    offsets, velocity lags) removed, since they act on the data, not on the motion."""
    rig = [e for e in truth.effects if not is_sensor(e.name)]
    return truth if len(rig) == len(truth.effects) else truth.replace(effects=rig)


def emulate(config: str, truth: ParamSet, *, tau_swing=None, tau_gen=None, seed: int = 0,
            sensor: SensorModel = SensorModel(), x0=None, metadata=None) -> Trial:
    """One bench trial: simulate the truth and pass it through the sensors.

    ``tau_swing``/``tau_gen`` are the actuators' true torques (N m) at the sensor rate.
    Starts from the zero-input equilibrium unless ``x0`` (the true state, measured layout)
    is given. Sensor-side effects of ``truth`` act on the columns only (module docstring).
    """
    check_config(config)
    dt = 1.0 / sensor.rate_hz
    res = simulate(config, rig_truth(truth), tau_swing=tau_swing, tau_gen=tau_gen, dt=dt,
                   x0=x0, variant="nonlinear")
    vec = truth.vector()
    gains = dict(zip(("tau_swing", "tau_gen"), sensor_gains(vec, "nonlinear")))
    biases = dict(zip(("tau_swing", "tau_gen"), sensor_biases(vec, "nonlinear")))
    offsets = sensor_offsets(config, vec, "nonlinear")
    lags = dict(zip(("omega_swing", "omega_rel"), sensor_lags(config, vec, "nonlinear")))
    rng = np.random.default_rng(seed)
    cols = {}
    for role, u in (("tau_swing", tau_swing), ("tau_gen", tau_gen)):
        if role in INPUTS[config]:
            u = np.zeros(res.t.size) if u is None else np.asarray(u, float)
            noise = rng.normal(0.0, sensor.torque_sigma(role), u.size)
            cols[role] = (1.0 + gains[role]) * u + biases[role] + noise
    for j, ch in enumerate(OUTPUTS):
        if ch in MEASURED[config]:
            seen = lag_filter(res.channel(ch), lags[ch], dt) if ch in lags else res.channel(ch)
            cols[ch] = _read(ch, seen + offsets[j], sensor, rng, truth["N_1"])
    meta = {"config": config, "source": "ipwec bench emulator", **(metadata or {})}
    return trial_from_arrays(res.t, cols, config=config, metadata=meta)


def _read(ch: str, y: np.ndarray, sensor: SensorModel, rng, n_1: float) -> np.ndarray:
    """What the sensor of output channel ``ch`` records of the signal ``y`` it sees."""
    if ch.startswith("theta"):
        q = sensor.quantum(ch)
        return y.copy() if q == 0 else np.round(y / q) * q
    return y + rng.normal(0.0, sensor.velocity_sigma(ch, n_1), y.size)


def _spring_scale(config, truth, tau_gen, tau_swing=None, target=np.deg2rad(40.0)):
    """Gain that keeps |theta_mag| below ``target`` for this generator torque (true
    torque, true angle: the rig without the truth's sensor-side effects)."""
    truth = rig_truth(truth)
    gain = 1.0
    for _ in range(3):
        r = simulate(config, truth, tau_gen=gain * tau_gen, tau_swing=tau_swing, dt=1e-3)
        thm = np.max(np.abs(truth["N_2"] * r.theta_rel - truth["theta_s"]))
        if thm <= target:
            break
        gain *= 0.97 * target / thm
    return gain


def protocol_inputs(config: str, *, seed: int = 1, duration: float | None = None,
                    truth: ParamSet | None = None, rms: dict | None = None,
                    levels: dict | None = None):
    """The four command-torque sets of the paper's protocol: list of (name, inputs dict).

    Multisine trials last 2.5 periods (period 300 s, or ``duration``/2.5 when shorter);
    noise trials last ``duration`` (600 s by default). ``levels``: role -> (gain of the
    first signal, gain of the second): multisine A (train_1, and x 1.25 train_3) and B
    (train_2, and x 0.75 the validation trial), or for noise trials the training trials and
    the validation trial; the 5:4 and 3:4 gains between trials are kept.
    """
    check_config(config)
    rms = {**DEFAULT_RMS, **(rms or {})}
    levels = levels or {}
    truth = truth or default_params(config)
    sets = []
    if config in ("swing", "system"):
        dur = 750.0 if duration is None else float(duration)
        period = min(300.0, dur / 2.5)
        sig = {}
        for j, role in enumerate(INPUTS[config]):
            for k in range(2):
                _, u = pink_multisine(rms=rms[role], seed=seed + 10 * j + k, period=period,
                                      periods=dur / period)
                sig[(role, k)] = levels.get(role, (1.0, 1.0))[k] * u
        recipe = [(0, 1.0), (1, 1.0), (0, 1.25), (1, 0.75)]
        for name, (k, gain) in zip(TRIAL_NAMES, recipe):
            sets.append((name, {role: gain * sig[(role, k)] for role in INPUTS[config]},
                         {"signal": f"pink multisine {chr(65 + k)} x {gain:g}",
                          "period_s": f"{period:g}"}))
        if config == "system":
            g = min(_spring_scale(config, truth, s[1]["tau_gen"], s[1]["tau_swing"])
                    for s in sets)
            for _, inputs, meta in sets:
                inputs["tau_gen"] = g * inputs["tau_gen"]
                meta["gen_gain"] = f"{g:.4g}"
        return sets
    dur = 600.0 if duration is None else float(duration)
    for k, name in enumerate(TRIAL_NAMES):
        _, u = filtered_noise(rms=rms["tau_gen"], seed=seed + k, duration=dur)
        u = levels.get("tau_gen", (1.0, 1.0))[int(name == "validation")] * u
        g = _spring_scale(config, truth, u)
        sets.append((name, {"tau_gen": g * u},
                     {"signal": f"filtered noise seed {seed + k}", "gain": f"{g:.4g}"}))
    return sets


def bench_trials(config: str, truth: ParamSet | None = None, *, seed: int = 1,
                 duration: float | None = None, sensor: SensorModel = SensorModel(),
                 levels: dict | None = None, names=None):
    """The protocol's four emulated trials as {name: Trial} (``levels``: of
    :func:`protocol_inputs`; ``names``: only these trials, each the same as in the whole
    set)."""
    truth = truth or default_params(config)
    if truth.config != config:
        raise ConfigError(f"truth parameters are for {truth.config!r}, not {config!r}")
    unknown = sorted(set(names or ()) - set(TRIAL_NAMES))
    if unknown:
        raise ConfigError(f"unknown trial names {unknown}; the protocol's are {TRIAL_NAMES}")
    out = {}
    for i, (name, inputs, meta) in enumerate(protocol_inputs(
            config, seed=seed, duration=duration, truth=truth, levels=levels)):
        if names is not None and name not in names:
            continue
        out[name] = emulate(config, truth, seed=seed * 1000 + i, sensor=sensor,
                            metadata={"trial": name, **meta}, **inputs)
    return out


def write_bench(out_dir, config: str, truth: ParamSet | None = None, *, seed: int = 1,
                duration: float | None = None, sensor: SensorModel = SensorModel()) -> dict:
    """Write train_1..3.csv, validation.csv and truth.json; returns the paths."""
    truth = truth or default_params(config)
    trials = bench_trials(config, truth, seed=seed, duration=duration, sensor=sensor)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {name: write_trial(out / f"{name}.csv", tr) for name, tr in trials.items()}
    truth_doc = {"config": config, "seed": seed, "params": truth.to_dict(),
                 "effects": [e.to_dict() for e in truth.effects], "sensor": sensor.to_dict()}
    (out / "truth.json").write_text(json.dumps(truth_doc, indent=2) + "\n")
    paths["truth"] = out / "truth.json"
    return paths
