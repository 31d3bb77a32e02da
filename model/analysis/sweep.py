"""Metric sweeps: where the linear model can stand in for the nonlinear one (issue 5).

For a grid of sine amplitudes (N m) and frequencies (Hz) on one input, :func:`sweep` runs
the ``nonlinear`` and ``linear`` models to steady state and reports, per output channel,
the RMSE between them (deg, deg/s), the fit % of the linear response against the
nonlinear one, and the THD of the nonlinear response (docs/model.md), over an integer
number of steady-state periods.

Steady state is detected, not assumed (the swing's damping ratio is below 0.001, so a
fixed duration is either wasteful or wrong):

- every run starts on the steady-state orbit of the linearisation (the equilibrium plus the
  frequency response to the sine at t = 0), refined by Newton shooting on the period map
  (``shoot``: find x0 with x(T) = x0), which removes the transient instead of waiting for
  it to decay; by default only when a mode decays slower than 20 s (swing, system);
- the runs advance in blocks of whole periods, all amplitudes of one frequency and both
  models in two parallel batches; after each block the last period is compared with the one
  before it, and a run is steady when the largest difference, relative to its peak-to-peak
  response, is below ``tol`` on every channel;
- runs stop at ``max_time`` seconds; those that never settle are reported as not steady.

The step is a whole fraction of the period (at most ``dt_max``, and half the RK4 stability
limit of the regularised Coulomb term), so every period has the same integer number of
samples and the DFT bins of the THD fall exactly on the harmonics.

Flags per point: ``spring`` when |theta_mag| passes 90 deg (beyond the peak of the default
spring curve, where the spring stops restoring), ``fell`` when |theta_rel| passes 90 deg
(the inverted pendulum fell over), ``diverged`` when a simulation was not finite. A point
that fell or diverged has no steady orbit: it is reported not steady, its metrics NaN
(``null`` in JSON).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..core.configs import INPUTS, MEASURED, OUTPUTS, check_config
from ..core.errors import ConfigError
from ..sim.lti import lti, modes
from ..data.metrics import DISPLAY_UNITS, thd_percent
from ..core.params import ParamSet
from ..runtime.executor import LocalExecutor
from ..runtime.cancel import check_cancel
from ..sim.simulate import simulate_batch, stability_step
from ..sim.equilibrium import equilibrium

__all__ = ["sweep", "SweepResult", "DEFAULT_INPUT", "DEFAULT_GRID"]

DEFAULT_INPUT = {"swing": "tau_swing", "pendulum": "tau_gen", "system": "tau_swing"}
#: default grids (amplitudes N m, frequencies Hz) per configuration and input
DEFAULT_GRID = {
    "tau_swing": ((0.25, 5.0), (0.1, 1.5)),
    "tau_gen": ((0.05, 1.0), (0.1, 1.5)),
}
_FLAG_ANGLE = math.pi / 2


@dataclass
class SweepResult:
    config: str
    input: str
    amplitudes: np.ndarray
    frequencies: np.ndarray
    channels: tuple[str, ...]
    rmse: dict  # channel -> (n_a, n_f) in deg or deg/s
    fit: dict  # channel -> (n_a, n_f) fit % of linear against nonlinear
    thd: dict  # channel -> (n_a, n_f) THD % of the nonlinear response
    steady: np.ndarray  # (n_a, n_f) bool
    settle_time: np.ndarray  # (n_a, n_f) s simulated before the measured periods
    flags: list = field(default_factory=list)  # [{amplitude, frequency, flags: [...]}]
    elapsed_s: float = 0.0
    info: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        def clean(a):
            a = np.asarray(a, dtype=float)
            return [[None if not np.isfinite(v) else float(v) for v in row] for row in a]

        return {
            "config": self.config, "input": self.input,
            "amplitudes": [float(a) for a in self.amplitudes],
            "frequencies": [float(f) for f in self.frequencies],
            "units": {"amplitudes": "N m", "frequencies": "Hz",
                      **{f"rmse.{c}": DISPLAY_UNITS[c][0] for c in self.channels},
                      "fit": "%", "thd": "%"},
            "rmse": {c: clean(v) for c, v in self.rmse.items()},
            "fit": {c: clean(v) for c, v in self.fit.items()},
            "thd": {c: clean(v) for c, v in self.thd.items()},
            "steady": [[bool(v) for v in row] for row in self.steady],
            "settle_time_s": clean(self.settle_time),
            "flags": self.flags, "elapsed_s": self.elapsed_s, "info": self.info,
        }


def _initial_states(config, params, freq, amps, inp):
    """States on the linearisation's steady-state orbit at t = 0 (measured layout)."""
    sys = lti(config, params)
    j = sys.inputs.index(inp)
    w = 2 * math.pi * freq
    n = sys.A.shape[0]
    Hx = np.linalg.solve(1j * w * np.eye(n) - sys.A, sys.B[:, j])
    y = sys.C @ Hx  # per unit amplitude, outputs in MEASURED order
    # u = a sin(w t) = Im(a e^{jwt}): the response at t = 0 is a Im(H)
    out = {}
    for variant in ("nonlinear", "linear"):
        eq = equilibrium(config, params, variant)
        x0 = np.tile(eq, (amps.size, 1))
        for k, ch in enumerate(MEASURED[config]):
            x0[:, OUTPUTS.index(ch)] += amps * y[k].imag
        out[variant] = x0
    return out


_ACTIVE = {"swing": (0, 2), "pendulum": (1, 3), "system": (0, 1, 2, 3)}


def _shoot(config, params, variant, x0, u_period, amps, h, inp, iterations=4):
    """Newton shooting on the period map: states with x(T) = x(0) on the sine's orbit.

    One batch per iteration runs every amplitude from its state and from the state nudged
    along each active coordinate, for one period. Returns improved states and the number
    of simulations; a run whose Newton step is not finite keeps its state.
    """
    act = _ACTIVE[config]
    na, ns = x0.shape[0], len(act)
    sims = 0
    x = x0.copy()
    for _ in range(iterations):
        eps = 1e-6 * np.maximum(np.abs(x[:, act]), 1e-3)
        starts = [x]
        for k, i in enumerate(act):
            xk = x.copy()
            xk[:, i] += eps[:, k]
            starts.append(xk)
        X = np.concatenate(starts)
        U = np.tile(amps[:, None] * u_period[None, :], (ns + 1, 1))
        out, status = simulate_batch(config, params, dt=h, x0=X, variant=variant, **{inp: U})
        sims += X.shape[0]
        end = out[:, -1, :].reshape(ns + 1, na, 4)
        R = end[0][:, act] - x[:, act]
        worst = 0.0
        for a in range(na):
            J = np.stack([(end[k + 1][a, act] - end[0][a, act]) / eps[a, k]
                          for k in range(ns)], axis=1)
            try:
                dx = np.linalg.solve(J - np.eye(ns), -R[a])
            except np.linalg.LinAlgError:
                continue
            if np.all(np.isfinite(dx)) and not np.any(status[a::na] >= 0):
                x[a, act] += dx
                worst = max(worst, float(np.max(np.abs(dx))))
        if worst < 1e-9:
            break
    return x, sims


def _step(freq, dt_max, limit):
    h = min(dt_max, 0.5 * limit)
    m = max(int(math.ceil(1.0 / (freq * h))), 8)
    return 1.0 / (freq * m), m


@dataclass
class _SteadyRuns:
    """Every amplitude of one frequency run to steady state (both models)."""

    h: float  # step, s
    m: int  # samples per period
    period: float  # s
    block_p: int  # periods per block
    meas_p: int  # periods measured
    last: dict  # variant -> (n_a, block samples, 4): the last block of each run
    bad: np.ndarray  # (n_a,) a simulation was not finite
    steady: np.ndarray  # (n_a,) bool
    settle: np.ndarray  # (n_a,) s simulated before the measured periods (NaN: not stopped)
    max_abs_rel: np.ndarray  # (n_a,) largest |theta_rel|, rad
    max_abs_mag: np.ndarray  # (n_a,) largest |theta_mag|, rad
    simulations: int = 0


def _sweep_columns(cols, shared, cancel):
    """One task of a sweep: the frequencies ``freqs[cols]``, every amplitude (steady state
    of both models, then the metrics). Returns the columns' arrays, flags and run count."""
    chans = MEASURED[shared["config"]]
    freqs = shared["freqs"][cols]
    na, nf = shared["amps"].size, freqs.size
    part = {"rmse": {c: np.full((na, nf), np.nan) for c in chans},
            "fit": {c: np.full((na, nf), np.nan) for c in chans},
            "thd": {c: np.full((na, nf), np.nan) for c in chans},
            "steady": np.zeros((na, nf), bool), "settle": np.full((na, nf), np.nan),
            "flags": [], "simulations": 0}
    for jf, f in enumerate(freqs):
        check_cancel(cancel)
        run = _steady_runs(shared, f)
        part["simulations"] += run.simulations
        part["steady"][:, jf] = run.steady
        part["settle"][:, jf] = run.settle
        _column_metrics(shared, f, run, part, jf)
    return part


def _steady_runs(shared, f) -> _SteadyRuns:
    """Run every amplitude at frequency ``f`` (Hz) in blocks of whole periods until it is
    periodic (or diverged, or ``max_time`` passed); see the module docstring."""
    config, params, amps, inp = (shared[k] for k in ("config", "params", "amps", "inp"))
    tol, max_time, dt_max, measure_s, shoot, limit = (
        shared[k] for k in ("tol", "max_time", "dt_max", "measure_s", "shoot", "limit"))
    idx = [OUTPUTS.index(c) for c in MEASURED[config]]
    na = amps.size
    h, m = _step(f, dt_max, limit)
    period = 1.0 / f
    block_p = max(4, int(math.ceil(20.0 / period)))  # periods per block
    meas_p = max(1, int(round(measure_s / period)))
    x0 = _initial_states(config, params, f, amps, inp)
    t_one = np.arange(block_p * m + 1) * h
    u = np.sin(2 * math.pi * f * t_one)
    run = _SteadyRuns(h, m, period, block_p, meas_p,
                      {v: np.zeros((na, (block_p) * m, 4)) for v in ("nonlinear", "linear")},
                      np.zeros(na, bool), np.zeros(na, bool), np.full(na, np.nan),
                      np.zeros(na), np.zeros(na))
    if shoot:
        for variant in ("nonlinear", "linear"):
            x0[variant], k = _shoot(config, params, variant, x0[variant], u[:m + 1], amps, h,
                                    inp)
            run.simulations += k
    active = np.arange(na)
    elapsed = 0.0
    while active.size:
        outs = _run_block(shared, u, h, x0, active, run)
        elapsed += block_p * period
        done = []
        for k, a in enumerate(active):
            if run.bad[a]:
                done.append(k)
            elif _is_periodic(outs, k, idx, m, tol):
                run.steady[a] = True
                done.append(k)
            elif elapsed >= max_time:
                done.append(k)
        for k in done:
            run.settle[active[k]] = elapsed - meas_p * period
        active = np.delete(active, done)
    return run


def _run_block(shared, u, h, x0, active, run: _SteadyRuns) -> dict:
    """Advance the ``active`` runs of both models by one block (in place: ``x0`` becomes
    the block's last state, ``run`` records the block, divergence and extreme angles).
    Returns variant -> the block's outputs (n_active, block samples + 1, 4)."""
    config, params, amps, inp = (shared[k] for k in ("config", "params", "amps", "inp"))
    U = amps[active, None] * u[None, :]
    outs = {}
    for variant in ("nonlinear", "linear"):
        kw = {inp: U}
        out, status = simulate_batch(config, params, dt=h, x0=x0[variant][active],
                                     variant=variant, **kw)
        run.simulations += active.size
        outs[variant] = out
        run.bad[active] |= status >= 0
        x0[variant][active] = np.nan_to_num(out[:, -1, :])
        run.last[variant][active] = out[:, :-1, :]
    if config != "swing":
        th = outs["nonlinear"][:, :, OUTPUTS.index("theta_rel")]
        run.max_abs_rel[active] = np.maximum(run.max_abs_rel[active], np.nanmax(np.abs(th), 1))
        mag = params["N_2"] * th - params["theta_s"]
        run.max_abs_mag[active] = np.maximum(run.max_abs_mag[active], np.nanmax(np.abs(mag), 1))
    return outs


def _is_periodic(outs, k, idx, m, tol) -> bool:
    """Run k's last period equals the one before it to ``tol`` (relative to its peak-to-peak
    response) on every channel, in both models."""
    for variant in ("nonlinear", "linear"):
        y = outs[variant][k, :-1, :][:, idx]
        p1, p2 = y[-2 * m:-m], y[-m:]
        span = np.ptp(p2, axis=0)
        rel = np.max(np.abs(p2 - p1), axis=0) / np.maximum(span, 1e-12)
        if np.any(rel > tol):
            return False
    return True


def _column_metrics(shared, f, run: _SteadyRuns, part: dict, jf: int) -> None:
    """Flags, RMSE, fit and THD of column ``jf`` (frequency ``f``) over the last whole
    measured periods of each run's last block, written into ``part``."""
    config, amps = shared["config"], shared["amps"]
    chans = MEASURED[config]
    idx = [OUTPUTS.index(c) for c in chans]
    m = run.m
    n_meas = min(run.meas_p, run.block_p) * m
    for a in range(amps.size):
        fl = []
        if run.bad[a]:
            fl.append("diverged")
        if run.max_abs_rel[a] > _FLAG_ANGLE:
            fl.append("fell")
        if run.max_abs_mag[a] > _FLAG_ANGLE:
            fl.append("spring")
        if fl:
            part["flags"].append({"amplitude": float(amps[a]), "frequency": float(f),
                                  "flags": fl})
        if run.bad[a] or "fell" in fl:  # no steady orbit to measure: metrics stay NaN
            part["steady"][a, jf] = False
            continue
        ynl = run.last["nonlinear"][a, -n_meas:, :]
        ylin = run.last["linear"][a, -n_meas:, :]
        p_meas = n_meas // m
        for c, i in zip(chans, idx):
            factor = DISPLAY_UNITS[c][1]
            d = ynl[:, i] - ylin[:, i]
            part["rmse"][c][a, jf] = float(np.sqrt(np.mean(d**2))) * factor
            den = np.linalg.norm(ynl[:, i] - ynl[:, i].mean())
            part["fit"][c][a, jf] = (100.0 * (1.0 - np.linalg.norm(d) / den) if den > 0
                                     else np.nan)
            part["thd"][c][a, jf] = thd_percent(ynl[:, i], p_meas)


def sweep(config: str, params: ParamSet, amplitudes, frequencies, *, input: str | None = None,
          tol: float = 1e-3, max_time: float = 1500.0, dt_max: float = 0.005,
          measure_s: float = 10.0, shoot: bool | str = "auto",
          progress: Callable[[float, str], None] | None = None,
          cancel: Callable[[], bool] | None = None, executor=None,
          chunk: int = 1) -> SweepResult:
    """Sweep sine amplitude x frequency on ``input``; see the module docstring.

    The frequencies are independent: they run as tasks of ``chunk`` frequencies (all
    amplitudes of each) on ``executor`` (:mod:`model.runtime.executor`; default local, in this
    process). Every grid point's result is the same whatever the chunking or executor.
    """
    t_start = time.perf_counter()
    check_config(config)
    if params.config != config:
        raise ConfigError(f"parameters are for {params.config!r}, not {config!r}")
    inp = input or DEFAULT_INPUT[config]
    if inp not in INPUTS[config]:
        raise ConfigError(f"input {inp!r} does not drive config {config!r}; it has "
                          f"{', '.join(INPUTS[config])}")
    amps = np.atleast_1d(np.asarray(amplitudes, dtype=float))
    freqs = np.atleast_1d(np.asarray(frequencies, dtype=float))
    if amps.size == 0 or freqs.size == 0:
        raise ConfigError("the sweep needs at least one amplitude and one frequency")
    if not np.all(np.isfinite(amps)) or np.any(amps <= 0):
        raise ConfigError("amplitudes must be finite and > 0 (N m)")
    nyq_limit = 0.05 / dt_max
    if not np.all(np.isfinite(freqs)) or np.any(freqs <= 0) or np.any(freqs > nyq_limit):
        raise ConfigError(f"frequencies must be in (0, {nyq_limit:g}] Hz")
    if not 0 < tol < 1:
        raise ConfigError("tol must be in (0, 1)")
    chans = MEASURED[config]
    na, nf = amps.size, freqs.size
    limit = stability_step(config, params)
    if shoot == "auto":  # worth it when a mode takes long to decay (the swing's: ~400 s)
        decay = [1.0 / max(md["damping_ratio"] * 2 * math.pi * md["natural_frequency_hz"], 1e-12)
                 for md in modes(config, params)]
        shoot = max(decay) > 20.0
    shared = {"config": config, "params": params, "amps": amps, "freqs": freqs, "inp": inp,
              "tol": tol, "max_time": max_time, "dt_max": dt_max, "measure_s": measure_s,
              "shoot": bool(shoot), "limit": limit}
    chunk = max(1, int(chunk))
    items = [list(range(j, min(j + chunk, nf))) for j in range(0, nf, chunk)]
    parts = (executor or LocalExecutor()).map(_sweep_columns, items, shared=shared,
                                              label="sweep frequencies", progress=progress,
                                              cancel=cancel)
    rmse = {c: np.full((na, nf), np.nan) for c in chans}
    fit = {c: np.full((na, nf), np.nan) for c in chans}
    thd = {c: np.full((na, nf), np.nan) for c in chans}
    steady = np.zeros((na, nf), bool)
    settle = np.full((na, nf), np.nan)
    flags, n_sims = [], 0
    for cols, part in zip(items, parts):
        for c in chans:
            rmse[c][:, cols], fit[c][:, cols], thd[c][:, cols] = (
                part["rmse"][c], part["fit"][c], part["thd"][c])
        steady[:, cols], settle[:, cols] = part["steady"], part["settle"]
        flags += part["flags"]
        n_sims += part["simulations"]
    return SweepResult(config, inp, amps, freqs, chans, rmse, fit, thd, steady, settle, flags,
                       time.perf_counter() - t_start,
                       {"tol": tol, "max_time_s": max_time, "dt_max_s": dt_max,
                        "measure_s": measure_s, "simulations": n_sims,
                        "x0": "periodic orbit by Newton shooting" if shoot else
                        "steady-state orbit of the linearisation",
                        "channels": list(chans)})
