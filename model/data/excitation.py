"""Excitation sets for the gap matrix: the protocol's four trials in other forms (docs/model.md).

:func:`protocol_set` returns four command-torque sets (``train_1..3``, ``validation``) like
:func:`model.data.bench.protocol_inputs`, for one of four kinds of excitation, at any
sample rate, torque level and trial length:

- ``protocol``: the paper's protocol (:func:`~model.data.bench.protocol_inputs` itself at
  1 kHz; the same signals and seeds generated at the requested rate otherwise): multisine
  for ``swing`` and ``system``, band-limited noise for ``pendulum``;
- ``multisine``: two pink multisines plus copies scaled 5:4 and 3:4 (period 300 s, or
  ``duration``/2.5 when shorter; metadata ``period_s`` whenever a trial holds >= 2.5
  periods, which the periodic noise floor needs);
- ``band_noise``: four independent filtered-noise records (pass band 0.1-1.5 Hz);
- ``sines``: each trial a sum of 2-3 sines at distinct frequencies in 0.1-1.5 Hz with random
  phases (a single sine identifies little).

Every input's RMS is ``level`` times :data:`model.data.bench.DEFAULT_RMS`. The generator
torque (pendulum, system) is then scaled down where needed so the magnetic spring stays
within +-45 deg, as the protocol does; the metadata ``level_<input>`` states the level the
trial actually got.
"""

from __future__ import annotations

import numpy as np

from ..core.configs import INPUTS, check_config
from ..core.errors import ConfigError
from ..core.params import ParamSet, default_params
from .bench import DEFAULT_RMS, TRIAL_NAMES, _spring_scale, protocol_inputs
from .signals import filtered_noise, pink_multisine, sine

__all__ = ["KINDS", "protocol_set", "SINE_BAND"]

KINDS = ("protocol", "multisine", "band_noise", "sines")
#: the band (Hz) the sines of a "sines" trial are drawn from
SINE_BAND = (0.1, 1.5)
_DEFAULT_DURATION = {"multisine": 750.0, "band_noise": 600.0, "sines": 600.0}
_MULTISINE_RECIPE = [(0, 1.0), (1, 1.0), (0, 1.25), (1, 0.75)]


def protocol_set(config: str, *, kind: str = "protocol", level: float = 1.0,
                 duration: float | None = None, rate_hz: float = 1000.0, seed: int = 1,
                 truth: ParamSet | None = None) -> list[tuple[str, dict, dict]]:
    """The four trials' command torques: list of (name, {input: array (N m)}, metadata).

    ``level`` scales every input's RMS (typically 0.5-2 x the protocol's); ``duration``
    in s (default: the kind's protocol length, 750 s multisine, 600 s otherwise);
    ``rate_hz`` the sample rate the arrays are at; ``truth`` the parameters the spring
    limit is checked with (default: the configuration's defaults).
    """
    check_config(config)
    _check_args(kind, level, duration, rate_hz)
    truth = truth or default_params(config)
    rms = {role: level * DEFAULT_RMS[role] for role in INPUTS[config]}
    if kind == "protocol":
        if rate_hz == 1000.0:
            sets = protocol_inputs(config, seed=seed, duration=duration, truth=truth, rms=rms)
            return _with_levels(sets, rms, "protocol")
        kind = "band_noise" if config == "pendulum" else "multisine"
    dur = _DEFAULT_DURATION[kind] if duration is None else float(duration)
    if kind == "multisine":
        sets = _multisine_sets(config, rms, dur, rate_hz, seed)
        _limit_spring(config, truth, sets, rate_hz, common=True)
    elif kind == "band_noise":
        sets = _noise_sets(config, rms, dur, rate_hz, seed)
        _limit_spring(config, truth, sets, rate_hz, common=False)
    else:
        sets = _sine_sets(config, rms, dur, rate_hz, seed)
        _limit_spring(config, truth, sets, rate_hz, common=False)
    return _with_levels(sets, rms, kind)


def _check_args(kind, level, duration, rate_hz) -> None:
    if kind not in KINDS:
        raise ConfigError(f"unknown excitation kind {kind!r}; expected one of {', '.join(KINDS)}")
    for name, v in (("level", level), ("rate_hz", rate_hz), ("duration", duration)):
        if name == "duration" and v is None:
            continue
        try:
            ok = bool(np.isfinite(float(v)) and float(v) > 0)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ConfigError(f"{name} must be a positive number, got {v!r}")
    if rate_hz <= 5.0:
        raise ConfigError(f"rate_hz must be above 5 Hz (twice the multisine's 2.5 Hz top "
                          f"line), got {rate_hz:g}")


def _multisine_sets(config, rms, dur, rate, seed):
    """Two pink multisines per input plus copies 5:4 and 3:4 (the protocol's recipe)."""
    period = min(300.0, dur / 2.5)
    sig = {}
    for j, role in enumerate(INPUTS[config]):
        for k in range(2):
            _, u = pink_multisine(rms=rms[role], seed=seed + 10 * j + k, period=period,
                                  periods=dur / period, rate=rate)
            sig[(role, k)] = u
    meta = {"period_s": f"{period:g}"} if dur / period >= 2.5 - 1e-9 else {}
    return [(name, {role: gain * sig[(role, k)] for role in INPUTS[config]},
             {"signal": f"pink multisine {chr(65 + k)} x {gain:g}", **meta})
            for name, (k, gain) in zip(TRIAL_NAMES, _MULTISINE_RECIPE)]


def _noise_sets(config, rms, dur, rate, seed):
    """Four independent band-limited noise records per input (zero mean)."""
    sets = []
    for k, name in enumerate(TRIAL_NAMES):
        inputs = {}
        for j, role in enumerate(INPUTS[config]):
            s = seed + k + 100 * j
            inputs[role] = filtered_noise(rms=rms[role], seed=s, duration=dur, rate=rate)[1]
        sets.append((name, inputs, {"signal": f"filtered noise seed {seed + k}"}))
    return sets


def _sine_sets(config, rms, dur, rate, seed):
    """Each trial, each input: 2-3 sines at distinct frequencies in :data:`SINE_BAND`."""
    rng = np.random.default_rng(seed)
    sets = []
    for name in TRIAL_NAMES:
        inputs, labels = {}, []
        for role in INPUTS[config]:
            freqs = _sine_freqs(rng, int(rng.integers(2, 4)))
            u = sum(sine(amplitude=1.0, frequency=f, duration=dur, rate=rate,
                         phase=float(rng.uniform(0, 2 * np.pi)))[1] for f in freqs)
            inputs[role] = u * (rms[role] / np.sqrt(np.mean(u**2)))
            labels.append(f"{role} " + " + ".join(f"{f:.3f}" for f in freqs) + " Hz")
        sets.append((name, inputs, {"signal": "sines " + "; ".join(labels)}))
    return sets


def _sine_freqs(rng, n, min_ratio=1.15) -> list[float]:
    """``n`` frequencies log-uniform in the band, each pair at least ``min_ratio`` apart."""
    lo, hi = np.log(SINE_BAND[0]), np.log(SINE_BAND[1])
    while True:
        f = np.sort(np.exp(rng.uniform(lo, hi, n)))
        if np.all(f[1:] / f[:-1] >= min_ratio):
            return [float(x) for x in f]


def _at_1khz(u, rate):
    """A held input resampled to 1 kHz (the rate the spring check simulates at)."""
    if u is None or rate == 1000.0:
        return u
    n = int(round(u.size * 1000.0 / rate))
    idx = np.minimum((np.arange(n) * rate / 1000.0 + 1e-9).astype(int), u.size - 1)
    return u[idx]


def _limit_spring(config, truth, sets, rate, *, common):
    """Scale the generator torque down so the spring stays within +-45 deg: one gain for
    all four trials (``common``, keeps the multisine copies' ratios) or one per trial."""
    if "tau_gen" not in INPUTS[config]:
        return
    gains = [_spring_scale(config, truth, _at_1khz(inp["tau_gen"], rate),
                           _at_1khz(inp.get("tau_swing"), rate)) for _, inp, _ in sets]
    if common:
        gains = [min(gains)] * len(gains)
    for g, (_, inputs, meta) in zip(gains, sets):
        inputs["tau_gen"] = g * inputs["tau_gen"]
        meta["gen_gain"] = f"{g:.4g}"


def _with_levels(sets, rms, kind):
    """Add the kind and the level each input actually got (RMS / protocol RMS)."""
    for _, inputs, meta in sets:
        meta["excitation"] = kind
        for role, u in inputs.items():
            level = np.sqrt(np.mean(np.asarray(u) ** 2)) / DEFAULT_RMS[role]
            meta[f"level_{role}"] = f"{level:.4g}"
    return sets
