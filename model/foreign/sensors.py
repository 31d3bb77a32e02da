"""The sensor chain between the rig's true motion and the logged columns.

Angles: the encoder count nearest to the true angle (step 2 pi / 2^bits rad), plus
optional white noise. Velocities: a ``tachometer`` (true velocity plus white noise) or a
``derivative`` (backward difference of the quantised angle over the nominal interval,
then a first-order low-pass at ``cutoff_hz`` discretised by pole matching:
y_k = a y_(k-1) + (1 - a) x_k with a = exp(-2 pi f_c / f_s)). Torques: white noise, an
optional coloured part (``pink``: PSD equal to the white PSD at ``corner_hz`` and
falling as 1/f, made by FFT shaping; ``ar1``: x_k = c x_(k-1) + e_k with stationary sd
``ar1_sd``), mains hum at ``mains_hz`` with an optional harmonic, and a zero offset.
Clock jitter: the instants are t_k = k / f_s + N(0, jitter_sd) (clipped to a quarter
interval) while the log stamps k / f_s.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.signal import lfilter

VELOCITY_SOURCES = ("tachometer", "derivative")
COLOURS = ("none", "pink", "ar1")
_JITTER_CLIP = 0.25      # jitter clipped to this fraction of the sample interval


@dataclass(frozen=True)
class JointSensor:
    """Encoder and velocity source of one joint (``bits`` per rev; noise sd rad, rad/s)."""

    bits: int
    velocity: str = "tachometer"
    cutoff_hz: float = 0.0
    velocity_noise_sd: float = 0.0
    angle_noise_sd: float = 0.0

    def __post_init__(self):
        if not 8 <= self.bits <= 32:
            raise ValueError(f"encoder bits {self.bits} outside 8..32")
        if self.velocity not in VELOCITY_SOURCES:
            raise ValueError(f"velocity source {self.velocity!r} not in {VELOCITY_SOURCES}")
        if self.velocity == "derivative" and self.cutoff_hz <= 0:
            raise ValueError("a derivative velocity needs cutoff_hz > 0")

    @property
    def quantum(self) -> float:
        """Encoder step, rad."""
        return 2 * math.pi / 2 ** self.bits


@dataclass(frozen=True)
class TorqueSensor:
    """Noise of one torque column (all N m; corner Hz; phases rad)."""

    white_sd: float
    colour: str = "none"
    corner_hz: float = 0.0
    ar1_coeff: float = 0.0
    ar1_sd: float = 0.0
    hum_amplitude: float = 0.0
    hum_phase: float = 0.0
    harmonic: int = 3
    harmonic_amplitude: float = 0.0
    harmonic_phase: float = 0.0
    offset: float = 0.0

    def __post_init__(self):
        if self.colour not in COLOURS:
            raise ValueError(f"torque noise colour {self.colour!r} not in {COLOURS}")


@dataclass(frozen=True)
class SensorChain:
    """All sensors of a bench: sample rate Hz, joints, torque columns, mains Hz, jitter s."""

    sample_hz: float
    swing: JointSensor
    rel: JointSensor
    tau_swing: TorqueSensor
    tau_gen: TorqueSensor
    mains_hz: float = 50.0
    jitter_sd: float = 0.0

    def __post_init__(self):
        for joint in (self.swing, self.rel):
            if joint.velocity == "derivative" and joint.cutoff_hz >= 0.5 * self.sample_hz:
                raise ValueError(f"derivative cutoff {joint.cutoff_hz} Hz is not below "
                                 f"Nyquist ({0.5 * self.sample_hz} Hz)")

    def to_dict(self) -> dict:
        """The chain as a JSON-ready dict."""
        return asdict(self)

    def metadata(self, config: str = "system") -> dict:
        """the trial file format (docs/trials.md) sensor metadata (key -> value string) for
        ``config``'s columns."""
        joints = {"swing": ("swing",), "pendulum": ("rel",), "system": ("swing", "rel")}
        torques = {"swing": ("tau_swing",), "pendulum": ("tau_gen",),
                   "system": ("tau_swing", "tau_gen")}
        meta = {}
        for joint in joints[config]:
            sensor = getattr(self, joint)
            meta[f"encoder_counts_{joint}"] = str(2 ** sensor.bits)
            meta[f"velocity_{joint}"] = ("tachometer" if sensor.velocity == "tachometer"
                                         else f"derivative {sensor.cutoff_hz:g}")
            if sensor.angle_noise_sd > 0:
                meta[f"noise_theta_{joint}"] = f"{sensor.angle_noise_sd:g}"
            if sensor.velocity == "tachometer":
                meta[f"noise_omega_{joint}"] = f"{sensor.velocity_noise_sd:g}"
        for column in torques[config]:
            sensor = getattr(self, column)
            # the metadata describe white noise with an optional 1/f corner; an AR(1)
            # colour is neither, and stating its white part alone would understate the
            # column's in-band noise: such a column's noise is left to be estimated
            if sensor.colour == "ar1":
                continue
            meta[f"noise_{column}"] = f"{sensor.white_sd:g}"
            if sensor.colour == "pink":
                meta[f"noise_{column}_corner_hz"] = f"{sensor.corner_hz:g}"
        if any(getattr(self, c).hum_amplitude > 0 for c in torques[config]):
            meta["mains_hz"] = f"{self.mains_hz:g}"
        return meta

    def sample_times(self, duration: float, rng: np.random.Generator):
        """Nominal and actual (jittered) sample instants over [0, duration], s."""
        n = int(math.floor(duration * self.sample_hz + 1e-9)) + 1
        nominal = np.arange(n) / self.sample_hz
        limit = _JITTER_CLIP / self.sample_hz
        jitter = np.clip(self.jitter_sd * rng.standard_normal(n), -limit, limit)
        actual = np.clip(nominal + jitter, 0.0, nominal[-1])
        actual[0] = 0.0
        return nominal, actual


def read_angle(sensor: JointSensor, angle: np.ndarray, rng) -> np.ndarray:
    """Angle column, rad: nearest encoder count, then white noise."""
    column = np.round(angle / sensor.quantum) * sensor.quantum
    if sensor.angle_noise_sd > 0:
        column += sensor.angle_noise_sd * rng.standard_normal(angle.size)
    return column


def read_velocity(sensor: JointSensor, velocity: np.ndarray, angle_column: np.ndarray,
                  sample_hz: float, rng) -> np.ndarray:
    """Velocity column, rad/s, from the true velocity or the quantised angle column."""
    if sensor.velocity == "tachometer":
        if sensor.velocity_noise_sd == 0:
            return velocity.copy()
        return velocity + sensor.velocity_noise_sd * rng.standard_normal(velocity.size)
    raw = np.empty_like(angle_column)
    raw[1:] = np.diff(angle_column) * sample_hz
    raw[0] = velocity[0]
    return first_order_lowpass(raw, sensor.cutoff_hz, sample_hz)


def first_order_lowpass(x: np.ndarray, cutoff_hz: float, sample_hz: float) -> np.ndarray:
    """Pole-matched first-order low-pass of x (any unit), started at rest on x[0]."""
    a = math.exp(-2 * math.pi * cutoff_hz / sample_hz)
    y, _ = lfilter([1.0 - a], [1.0, -a], x, zi=[a * x[0]])
    return y


def torque_noise(sensor: TorqueSensor, t: np.ndarray, sample_hz: float, mains_hz: float,
                 rng) -> np.ndarray:
    """Additive torque-column error at the instants t (s), N m."""
    n = t.size
    noise = sensor.white_sd * rng.standard_normal(n) + sensor.offset
    if sensor.colour == "pink":
        noise += pink_noise(n, sensor.white_sd, sensor.corner_hz, sample_hz, rng)
    elif sensor.colour == "ar1":
        c = sensor.ar1_coeff
        drive = sensor.ar1_sd * math.sqrt(1 - c * c) * rng.standard_normal(n)
        noise += lfilter([1.0], [1.0, -c], drive, zi=[c * sensor.ar1_sd
                                                       * rng.standard_normal()])[0]
    noise += sensor.hum_amplitude * np.sin(2 * np.pi * mains_hz * t + sensor.hum_phase)
    noise += sensor.harmonic_amplitude * np.sin(2 * np.pi * sensor.harmonic * mains_hz * t
                                                + sensor.harmonic_phase)
    return noise


def pink_noise(n: int, white_sd: float, corner_hz: float, sample_hz: float, rng):
    """Noise whose PSD is white_sd's white PSD times corner_hz / f (DC removed)."""
    spectrum = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1.0 / sample_hz)
    shape = np.zeros_like(f)
    shape[1:] = np.sqrt(corner_hz / f[1:])
    return white_sd * np.fft.irfft(spectrum * shape, n)


def _log_uniform(rng, lo, hi):
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _draw_joint(rng, bits_range, sample_hz):
    if rng.uniform() < 0.5:
        return JointSensor(int(rng.integers(*bits_range)), "tachometer",
                           velocity_noise_sd=_log_uniform(rng, 2e-4, 5e-3))
    cutoff = min(rng.uniform(50.0, 300.0), 0.4 * sample_hz)
    return JointSensor(int(rng.integers(*bits_range)), "derivative", cutoff_hz=cutoff)


def _draw_torque(rng, sd_range):
    white = _log_uniform(rng, *sd_range)
    hum = white * rng.uniform(0.2, 2.0)
    common = dict(white_sd=white, hum_amplitude=hum, hum_phase=rng.uniform(0, 2 * np.pi),
                  harmonic=int(rng.choice([2, 3])), harmonic_amplitude=hum * rng.uniform(0, .5),
                  harmonic_phase=rng.uniform(0, 2 * np.pi),
                  offset=rng.uniform(-3.0, 3.0) * white)
    if rng.uniform() < 0.5:
        return TorqueSensor(colour="pink", corner_hz=_log_uniform(rng, 0.05, 2.0), **common)
    return TorqueSensor(colour="ar1", ar1_coeff=rng.uniform(0.9, 0.999),
                        ar1_sd=white * rng.uniform(0.5, 2.0), **common)


def draw_sensors(kind: str, rng: np.random.Generator) -> SensorChain:
    """A sensor chain: ``spec`` (1 kHz, 25/18-bit, tachometers, white noise only) or
    ``bench`` (100-2000 Hz, 12-25 bit, derivative or tachometer, coloured noise, hum,
    offsets, jitter). Raises ValueError for another kind."""
    if kind == "spec":
        return SensorChain(
            1000.0,
            JointSensor(25, velocity_noise_sd=_log_uniform(rng, 5e-4, 2e-3)),
            JointSensor(18, velocity_noise_sd=_log_uniform(rng, 5e-4, 2e-3)),
            TorqueSensor(_log_uniform(rng, 0.01, 0.03)),
            TorqueSensor(_log_uniform(rng, 0.003, 0.01)))
    if kind != "bench":
        raise ValueError(f"sensor kind {kind!r} is not 'spec' or 'bench'")
    sample_hz = float(round(_log_uniform(rng, 100.0, 2000.0)))
    return SensorChain(sample_hz, _draw_joint(rng, (12, 26), sample_hz),
                       _draw_joint(rng, (12, 26), sample_hz),
                       _draw_torque(rng, (0.005, 0.05)), _draw_torque(rng, (0.002, 0.02)),
                       mains_hz=float(rng.choice([50.0, 60.0])),
                       jitter_sd=rng.uniform(0.0, 0.02) / sample_hz)
