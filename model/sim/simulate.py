"""Simulation entry points: one run (:func:`simulate`) and many in parallel
(:func:`simulate_batch`).

Inputs are sampled torques (N m) held over each sample interval; outputs are the measured
channels in SI. Integration is fixed-step RK4 with ``substeps`` steps per sample interval
(docs/model.md); the compiled core lives in :mod:`model.sim.integrate`.

Effects that act on the data rather than the rig (the effect catalogue's sensor-side entries,
``nonlinear`` variant only, as input delays) are applied here, around the integrator:
- ``input_gain`` (g) and ``input_offset`` (b_0): the input column reads (1 + g) x the
  applied torque + b_0, so the model is driven by (column - b_0) / (1 + g) (after any input
  delay; a constant offset is the same delayed or not). An absent input is a column of
  zeros, so with an offset the model is driven by -b_0 / (1 + g) there;
- ``angle_offset`` (theta_0): the joint's angle column reads the true angle + theta_0, so a
  given x0 (measured layout: measured coordinates, e.g. a trial's first sample) has theta_0
  subtracted before integration and the output angles have it added. x0 = None starts from
  the model's own equilibrium, which is in true coordinates already;
- ``velocity_lag`` (tau_v): the joint's velocity column is the true velocity through a
  first-order low-pass tau_v y' = v - y (a drive's velocity estimator), so the model's output
  velocity passes the same filter (:func:`lag_filter`). Its discretisation is exact for a
  velocity that is linear between samples (the first-order hold): with a = exp(-dt/tau_v)
  and r = tau_v/dt, y[k] = a y[k-1] + b_0 v[k] + b_1 v[k-1], b_0 = 1 - r (1 - a),
  b_1 = r (1 - a) - a (DC gain 1). The velocity is a state of the model, continuous between
  the samples, not a held signal; this form reproduces the continuous filter's lag tau_v at
  any sample rate, and tau_v -> 0 is the identity with d y/d tau_v = -(v[k] - v[k-1])/dt,
  so a lag much shorter than a sample is seen to first order and the absent slot (0) is
  exactly no filter. (The exact discretisation for a held input, y[k] = a y[k-1] +
  (1 - a) v[k-1], would delay by a whole sample as tau_v -> 0 and make the lag it models
  depend on the sample rate.) The filter's initial state is the first model velocity,
  y[0] = v[0]: a model started from the measured state has no start transient, and a given
  x0's velocities are taken as the true ones.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..core import layout as L
from ..core.configs import MEASURED, OUTPUTS, check_config, check_variant, config_code, variant_code
from .equilibrium import equilibrium, to_global
from ..core.errors import ConfigError, SimulationDiverged, TrialError
from .integrate import (integrate, integrate_batch, integrate_batch_extra, integrate_closed_loop,
                        integrate_extra)
from ..core.params import ParamSet

__all__ = ["SimulationResult", "PTOLaw", "simulate", "simulate_batch", "stability_step",
           "delayed_input", "sensor_offsets", "sensor_gains", "sensor_biases", "sensor_lags",
           "lag_coefficients", "lag_filter", "lag_filter_d"]


@dataclass(frozen=True)
class SimulationResult:
    """Trajectories of one run; all arrays have the length of ``t`` (SI units).

    Channels a configuration does not have are identically zero. ``x0`` is the start in
    measured layout, as given (or the equilibrium, seen through any angle offsets), so it
    equals the first row of :attr:`outputs`.
    """

    config: str
    variant: str
    t: np.ndarray
    theta_swing: np.ndarray
    theta_rel: np.ndarray
    omega_swing: np.ndarray
    omega_rel: np.ndarray
    x0: np.ndarray
    dt: float
    substeps: int
    info: dict = field(default_factory=dict)

    @property
    def outputs(self) -> np.ndarray:
        """(n, 4) array of the four output channels in :data:`model.core.configs.OUTPUTS` order."""
        return np.column_stack([getattr(self, c) for c in OUTPUTS])

    def channel(self, name: str) -> np.ndarray:
        if name not in OUTPUTS:
            raise ConfigError(f"unknown output channel {name!r}; expected one of {OUTPUTS}")
        return getattr(self, name)


def _as_input(name: str, u, n: int | None) -> np.ndarray | None:
    if u is None:
        return None
    arr = np.ascontiguousarray(np.asarray(u, dtype=float).ravel())
    if n is not None and arr.shape[0] != n:
        raise TrialError(f"{name} has {arr.shape[0]} samples, expected {n}", column=name)
    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.argmax(bad))
        raise TrialError(f"{name} is not finite at sample {i}", column=name, row=i)
    return arr


def _resolve_x0(config: str, params: ParamSet, variant: str, x0) -> np.ndarray:
    if x0 is None:
        return equilibrium(config, params, variant)
    if isinstance(x0, dict):
        unknown = set(x0) - set(OUTPUTS)
        if unknown:
            raise ConfigError(f"x0: unknown channel(s) {sorted(unknown)}; expected {OUTPUTS}")
        return np.array([float(x0.get(c, 0.0)) for c in OUTPUTS])
    arr = np.asarray(x0, dtype=float).ravel()
    chans = MEASURED[config]
    if arr.size == 4:
        return arr
    if arr.size == len(chans):
        full = np.zeros(4)
        for v, c in zip(arr, chans):
            full[OUTPUTS.index(c)] = v
        return full
    raise ConfigError(f"x0 needs 4 values {OUTPUTS} or {len(chans)} values {chans}")


def delayed_input(u: np.ndarray, d: float, dt: float) -> np.ndarray:
    """Held input applied ``d`` seconds late, as the mean over each sample interval (N m).

    With d = (m + f) dt, interval k sees (1 - f) u[k - m] + f u[k - m - 1]; the input
    impulse over every interval is exact. Before the record starts the first sample holds.
    """
    if d == 0:
        return u
    if d < 0:
        raise ConfigError(f"an input delay must be >= 0 s, got {d!r}")
    m = int(np.floor(d / dt + 1e-12))
    f = d / dt - m
    idx = np.arange(u.size)
    a = u[np.clip(idx - m, 0, None)]
    b = u[np.clip(idx - m - 1, 0, None)]
    return np.ascontiguousarray((1.0 - f) * a + f * b)


def sensor_gains(vec: np.ndarray, variant: str) -> tuple[float, float]:
    """(g_swing, g_gen): the input gains of a parameter vector (0 in the linear variant)."""
    if variant != "nonlinear":
        return 0.0, 0.0
    return float(vec[L.G_SW]), float(vec[L.G_GEN])


def sensor_biases(vec: np.ndarray, variant: str) -> tuple[float, float]:
    """(b_0 swing, b_0 gen): the input offsets (N m) of a parameter vector (0 in the linear
    variant)."""
    if variant != "nonlinear":
        return 0.0, 0.0
    return float(vec[L.B0_SW]), float(vec[L.B0_GEN])


def sensor_lags(config: str, vec: np.ndarray, variant: str) -> tuple[float, float]:
    """(tau_v swing, tau_v pendulum): the velocity lags (s) of the omega_swing and omega_rel
    outputs; 0 in the linear variant and for channels ``config`` does not measure."""
    if variant != "nonlinear":
        return 0.0, 0.0
    chans = MEASURED[config]
    return (float(vec[L.TV_SW]) if "omega_swing" in chans else 0.0,
            float(vec[L.TV_PD]) if "omega_rel" in chans else 0.0)


def lag_coefficients(tau: float, dt: float):
    """((a, b_0, b_1), (da, db_0, db_1)): the velocity low-pass y[k] = a y[k-1] + b_0 v[k] +
    b_1 v[k-1] of time constant ``tau`` at sample interval ``dt`` (module docstring) and
    the coefficients' derivatives in tau. tau = 0 is the identity (its derivative the
    limit from above)."""
    if tau < 0:
        raise ConfigError(f"a velocity lag must be >= 0 s, got {tau!r}")
    if tau == 0:
        return (0.0, 1.0, 0.0), (0.0, -1.0 / dt, 1.0 / dt)
    x = dt / tau
    a = math.exp(-x)
    e = -math.expm1(-x)  # 1 - a
    r = tau / dt
    da = a * x / tau
    dre = e / dt - a / tau  # d(r (1 - a))/d tau
    return (a, 1.0 - r * e, r * e - a), (da, -dre, dre - da)


def lag_filter(v: np.ndarray, tau: float, dt: float, axis: int = 0) -> np.ndarray:
    """``v`` (samples along ``axis``) through the velocity low-pass of time constant ``tau``
    (module docstring), started in its steady state at the first sample (y[0] = v[0]).
    tau = 0 returns ``v`` itself."""
    if tau == 0:
        return v
    from scipy.signal import lfilter

    (a, b0, b1), _ = lag_coefficients(tau, dt)
    zi = (b1 + a) * np.take(v, [0], axis=axis)  # the state of a constant input v[0]
    y, _ = lfilter([b0, b1], [1.0, -a], v, axis=axis, zi=zi)
    return y


def lag_filter_d(v: np.ndarray, tau: float, dt: float, axis: int = 0) -> np.ndarray:
    """d/d tau of :func:`lag_filter` (``v`` held): the recursion differentiated,
    dy[k] = a dy[k-1] + da y[k-1] + db_0 v[k] + db_1 v[k-1], dy[0] = 0."""
    from scipy.signal import lfilter

    (a, _, _), (da, db0, db1) = lag_coefficients(tau, dt)
    y = lag_filter(v, tau, dt, axis)
    v = np.moveaxis(v, axis, 0)
    y = np.moveaxis(y, axis, 0)
    w = np.zeros_like(v)
    w[1:] = da * y[:-1] + db0 * v[1:] + db1 * v[:-1]
    d = lfilter([1.0], [1.0, -a], w, axis=0) if a != 0 else w
    return np.moveaxis(d, 0, axis)


def _lag_outputs(config: str, vec: np.ndarray, variant: str, out: np.ndarray, dt: float,
                 axis: int = 0) -> None:
    """The velocity lags on the outputs (..., 4) with time along ``axis``, in place."""
    for j, tau in zip((2, 3), sensor_lags(config, vec, variant)):
        if tau != 0:
            out[..., j] = lag_filter(out[..., j], tau, dt, axis)


def sensor_offsets(config: str, vec: np.ndarray, variant: str) -> np.ndarray:
    """The angle offsets theta_0 as a measured-layout row (rad): what the columns read minus
    the true state. Zero in the linear variant and for joints ``config`` does not have."""
    off = np.zeros(4)
    if variant == "nonlinear":
        chans = MEASURED[config]
        if "theta_swing" in chans:
            off[0] = vec[L.TH0_SW]
        if "theta_rel" in chans:
            off[1] = vec[L.TH0_PD]
    return off


def _model_inputs(u_sw, u_gen, vec, dt, variant):
    """The torques the model is driven by: the columns delayed, less the offset b_0, divided
    by 1 + g (nonlinear variant only; the linear one takes the columns as they are)."""
    if variant != "nonlinear":
        return u_sw, u_gen
    g_sw, g_gen = sensor_gains(vec, variant)
    b_sw, b_gen = sensor_biases(vec, variant)
    u_sw = delayed_input(u_sw, vec[L.D_SW], dt)
    u_gen = delayed_input(u_gen, vec[L.D_GEN], dt)
    if g_sw != 0 or b_sw != 0:
        u_sw = np.ascontiguousarray((u_sw - b_sw) / (1.0 + g_sw))
    if g_gen != 0 or b_gen != 0:
        u_gen = np.ascontiguousarray((u_gen - b_gen) / (1.0 + g_gen))
    return u_sw, u_gen


def stability_step(config: str, params: ParamSet) -> float:
    """Largest RK4 step (s) that keeps the regularised Coulomb term stable.

    Near zero velocity mu tanh(w/omega_c) acts as a damper mu/omega_c; RK4 is stable for
    h * (mu/omega_c)/J < 2.78.
    """
    p = params.vector()
    rates = []
    if config in ("swing", "system"):
        rates.append(p[L.MU1] / p[L.WC] / p[L.J1])
    if config in ("pendulum", "system"):
        rates.append(p[L.MU2] / p[L.WC] / p[L.J2])
    rate = max(rates) if rates else 0.0
    return np.inf if rate == 0 else 2.78 / rate


@dataclass(frozen=True)
class PTOLaw:
    """A generator torque law closed around the model (a PTO as damper and spring).

    tau_gen = u_gen - damping * omega_rel - stiffness * (theta_rel - theta_rel_eq), with
    ``damping`` in N m s/rad, ``stiffness`` in N m/rad and ``theta_rel_eq`` in rad; ``u_gen``
    is the external generator torque of the run.
    """

    damping: float
    stiffness: float = 0.0
    theta_rel_eq: float = 0.0

    def info(self) -> dict:
        return {"pto": {"damping": self.damping, "k_pto": self.stiffness,
                        "theta_rel_eq": self.theta_rel_eq}}


def _t_frac(P: np.ndarray, n: int, t_frac) -> None:
    """Write t_frac's start and per-sample increment into the rows of ``P`` (in place):
    ``t_frac`` None (each run is a whole trial: 0 to 1 over its n samples) or (start, step),
    scalars or one per run."""
    if t_frac is None:
        start, step = 0.0, 1.0 / max(n - 1, 1)
    else:
        start, step = t_frac
    P[..., L.TF0] = start
    P[..., L.TFR] = step


def _has_terms(P: np.ndarray, variant: str) -> bool:
    return variant == "nonlinear" and bool(np.any(P[..., L.XC:L.XC + 4] != 0))


def simulate(config: str, params: ParamSet, *, tau_swing=None, tau_gen=None, dt: float,
             x0=None, variant: str = "nonlinear", substeps: int = 1, n: int | None = None,
             t0: float = 0.0, pto: PTOLaw | None = None, t_frac=None) -> SimulationResult:
    """Simulate ``config`` driven by sampled input torques (N m), sample interval ``dt`` (s).

    ``x0``: None (the variant's zero-input equilibrium), 4 values in measured layout
    (theta_swing, theta_rel, omega_swing, omega_rel; rad, rad/s), the configuration's own
    channels, or a dict by channel name; a given x0 is in measured coordinates (what the
    columns read: any ``angle_offset`` is taken off it; its velocities start any
    ``velocity_lag`` filter, y[0] = v[0]). Absent inputs are zero; ``n`` sets
    the length when no input is given. ``pto``: a :class:`PTOLaw` evaluated at every RK
    stage (the closed loop of :func:`model.sim.integrate.integrate_closed_loop`).
    ``t_frac``: (value at the first sample, increment per sample) of the time fraction the
    extra-torque terms may use (default: the run is a whole trial, 0 to 1). Raises
    :class:`SimulationDiverged` on a non-finite state, :class:`ConfigError`,
    :class:`ParameterError` or :class:`TrialError` on bad arguments.
    """
    n, u_sw, u_gen = _check_run(config, params, variant, dt, substeps, n, tau_swing, tau_gen)
    _warn_step(config, params, variant, dt / substeps, dt)
    vec = params.vector()
    off = sensor_offsets(config, vec, variant)
    x0m = _resolve_x0(config, params, variant, x0)
    # the equilibrium is in true coordinates; a given x0 is what the encoders read
    x_true, x_read = (x0m, x0m + off) if x0 is None else (x0m - off, x0m)
    xg = np.ascontiguousarray(to_global(config, x_true))
    kind, knots, coefs = params.spring.compiled()
    if pto is not None:
        vec[L.PTO_C], vec[L.PTO_K], vec[L.PTO_TH] = pto.damping, pto.stiffness, pto.theta_rel_eq
    u_sw, u_gen = _model_inputs(u_sw, u_gen, vec, dt, variant)
    out = np.empty((n, 4))
    _t_frac(vec, n, t_frac)
    run = integrate if pto is None else integrate_closed_loop
    if _has_terms(vec, variant):
        if pto is not None:
            raise ConfigError("a PTO law cannot be closed around a model with extra-torque "
                              "terms")
        run = integrate_extra
    status = run(config_code(config), variant_code(variant), vec, kind,
                 knots, coefs, u_sw, u_gen, float(dt), int(substeps), xg, out)
    t = t0 + dt * np.arange(n)
    if status >= 0:
        raise SimulationDiverged(
            f"{config} ({variant}) simulation{'' if pto is None else ' with the PTO'} diverged "
            f"at t = {t[status]:.4g} s (sample {status}): the state became non-finite; check "
            f"parameters, input scale, or use more substeps", t=float(t[status]),
            index=int(status))
    _lag_outputs(config, vec, variant, out, dt)  # what the drives report
    if off.any():
        out += off  # what the encoders read
    return SimulationResult(config, variant, t, out[:, 0], out[:, 1], out[:, 2], out[:, 3],
                            x_read, float(dt), int(substeps), {} if pto is None else pto.info())


def _warn_step(config: str, params: ParamSet, variant: str, h: float, dt: float) -> None:
    """Warn when the RK4 step ``h`` exceeds the Coulomb-term stability limit (nonlinear)."""
    h_max = stability_step(config, params)
    if variant == "nonlinear" and h > h_max:
        warnings.warn(
            f"step {h:g} s exceeds the Coulomb-term stability limit {h_max:.3g} s; "
            f"use substeps >= {int(np.ceil(dt / h_max))}", RuntimeWarning, stacklevel=3)


def _check_run(config, params, variant, dt, substeps, n, tau_swing, tau_gen):
    """simulate()'s arguments checked: (n, tau_swing, tau_gen) as arrays, zeros if absent."""
    check_config(config)
    check_variant(variant)
    if not isinstance(params, ParamSet):
        raise ConfigError("params must be a ParamSet (see model.default_params)")
    if params.config != config:
        raise ConfigError(f"params are for config {params.config!r}, not {config!r}")
    if not (np.isfinite(dt) and dt > 0):
        raise ConfigError(f"dt must be a positive number of seconds, got {dt!r}")
    if int(substeps) != substeps or substeps < 1:
        raise ConfigError(f"substeps must be a positive integer, got {substeps!r}")
    lengths = [len(np.ravel(u)) for u in (tau_swing, tau_gen) if u is not None]
    if lengths:
        n_in = lengths[0]
        if any(m != n_in for m in lengths):
            raise TrialError(f"tau_swing and tau_gen differ in length ({lengths})")
        if n is not None and n != n_in:
            raise TrialError(f"n = {n} does not match the inputs' {n_in} samples")
        n = n_in
    if n is None or n < 1:
        raise ConfigError("give at least one input or the number of samples n")
    u_sw = _as_input("tau_swing", tau_swing, n)
    u_gen = _as_input("tau_gen", tau_gen, n)
    zeros = np.zeros(n)
    return n, zeros if u_sw is None else u_sw, zeros if u_gen is None else u_gen


def simulate_batch(config: str, params, *, tau_swing=None, tau_gen=None, dt: float, x0=None,
                   variant: str = "nonlinear", substeps: int = 1, n: int | None = None,
                   input_index=None, raise_on_diverge: bool = False, t_frac=None):
    """Run many independent simulations in parallel on all cores.

    ``params``: one ParamSet or a sequence of m. ``tau_swing``/``tau_gen``: (r, n) arrays
    of r input sets (or (n,) for one). ``input_index``: length-m row of input set per run
    (default: run i uses set i, or set 0 when r == 1). ``x0``: None (equilibrium of each
    run's parameters) or an (m, 4) measured-layout array (measured coordinates, as in
    :func:`simulate`; each run's sensor-side effects are its own). Returns
    ``(outputs, status)``: outputs (m, n, 4) in OUTPUTS order and status (m,) with -1 for a
    finite run, else the first non-finite sample (that run's rows are NaN from there).
    ``t_frac``: as :func:`simulate`'s, (start, step) scalars or length-m arrays.
    """
    check_config(config)
    check_variant(variant)
    plist = _batch_params(config, params)
    U_sw, U_gen, r, n = _batch_inputs(tau_swing, tau_gen, n)
    plist, m, idx = _batch_runs(plist, r, input_index)
    P = np.ascontiguousarray(np.stack([ps.vector() for ps in plist]))
    _t_frac(P, n, t_frac)
    U_sw, U_gen, idx = _batch_model_inputs(U_sw, U_gen, P, idx, dt, variant)
    off = np.stack([sensor_offsets(config, row, variant) for row in P])
    X0 = np.ascontiguousarray(to_global(config, _batch_x0(config, plist, variant, x0, off)))
    kind, knots, coefs = plist[0].spring.compiled()
    out = np.empty((m, n, 4))
    status = np.empty(m, dtype=np.int64)
    run = integrate_batch_extra if _has_terms(P, variant) else integrate_batch
    run(config_code(config), variant_code(variant), P, kind, knots, coefs, U_sw, U_gen,
        np.ascontiguousarray(idx), float(dt), int(substeps), X0, out, status)
    for k, row in enumerate(P):  # what the drives report, each run's own lags
        _lag_outputs(config, row, variant, out[k], dt)
    if off.any():
        out += off[:, None, :]  # what the encoders read
    if raise_on_diverge and (status >= 0).any():
        i = int(np.argmax(status >= 0))
        raise SimulationDiverged(f"run {i} of the batch diverged at sample {status[i]}",
                                 t=float(status[i] * dt), index=int(status[i]))
    return out, status


def _batch_x0(config: str, plist: list, variant: str, x0, off: np.ndarray) -> np.ndarray:
    """simulate_batch's start states (m, 4), measured layout in true coordinates: each run's
    equilibrium (x0 None), or the given measured x0 with each run's angle offsets off."""
    m = len(plist)
    if x0 is None:
        return np.stack([equilibrium(config, ps, variant) for ps in plist])
    X0m = np.asarray(x0, dtype=float)
    if X0m.shape == (4,):
        X0m = np.tile(X0m, (m, 1))
    if X0m.shape != (m, 4):
        raise ConfigError(f"x0 must be (m, 4) = ({m}, 4), got {X0m.shape}")
    return X0m - off


def _batch_model_inputs(U_sw, U_gen, P, idx, dt, variant):
    """simulate_batch's input rows as the model sees them, with the input row per run: the
    shared rows when no run has an input delay, gain or offset, else one row per run (each
    run's own, nonlinear variant only)."""
    sens = P[:, [L.D_SW, L.D_GEN, L.G_SW, L.G_GEN, L.B0_SW, L.B0_GEN]]
    if variant != "nonlinear" or not np.any(sens != 0):
        return U_sw, U_gen, idx
    rows = [_model_inputs(U_sw[j], U_gen[j], p, dt, variant) for j, p in zip(idx, P)]
    return (np.ascontiguousarray(np.stack([a for a, _ in rows])),
            np.ascontiguousarray(np.stack([b for _, b in rows])), np.arange(len(rows)))


def _batch_params(config: str, params) -> list:
    """simulate_batch's parameter sets: a list of ParamSets of ``config``, one spring."""
    plist = [params] if isinstance(params, ParamSet) else list(params)
    if not plist:
        raise ConfigError("simulate_batch needs at least one parameter set")
    for ps in plist:
        if not isinstance(ps, ParamSet) or ps.config != config:
            raise ConfigError(f"every parameter set must be a ParamSet for {config!r}")
    if any(ps.spring != plist[0].spring for ps in plist):
        raise ConfigError("all runs of one batch must share the spring curve")
    return plist


def _as_input_rows(name: str, u) -> np.ndarray | None:
    if u is None:
        return None
    a = np.asarray(u, dtype=float)
    a = a[None, :] if a.ndim == 1 else a
    if a.ndim != 2:
        raise TrialError(f"{name} must be (r, n) or (n,)", column=name)
    if not np.all(np.isfinite(a)):
        raise TrialError(f"{name} has non-finite values", column=name)
    return np.ascontiguousarray(a)


def _batch_inputs(tau_swing, tau_gen, n):
    """simulate_batch's inputs as (r, n) arrays (zeros if absent), with r and n."""
    U_sw, U_gen = _as_input_rows("tau_swing", tau_swing), _as_input_rows("tau_gen", tau_gen)
    shapes = [u.shape for u in (U_sw, U_gen) if u is not None]
    if shapes:
        if any(s != shapes[0] for s in shapes):
            raise TrialError(f"tau_swing and tau_gen shapes differ: {shapes}")
        r, n = shapes[0]
    elif n is None:
        raise ConfigError("give at least one input or the number of samples n")
    else:
        r = 1
    U_sw = np.zeros((r, n)) if U_sw is None else U_sw
    U_gen = np.zeros((r, n)) if U_gen is None else U_gen
    return U_sw, U_gen, r, n


def _batch_runs(plist: list, r: int, input_index):
    """(parameter set per run, number of runs m, input row per run) of simulate_batch."""
    m = len(plist) if len(plist) > 1 else (r if input_index is None else len(input_index))
    if len(plist) == 1 and m > 1:
        plist = plist * m
    if input_index is None:
        idx = np.arange(m) if r == m else np.zeros(m, dtype=np.int64)
        if r not in (1, m):
            raise ConfigError(f"{r} input sets for {m} runs: give input_index")
    else:
        idx = np.asarray(input_index, dtype=np.int64)
        if idx.shape != (m,) or idx.min() < 0 or idx.max() >= r:
            raise ConfigError(f"input_index must be {m} indices in [0, {r})")
    return plist, m, idx
