"""Simulated outputs with their derivatives in named parameters (forward sensitivities).

:func:`simulate_sens_batch` is :func:`model.sim.simulate.simulate_batch` for one parameter
set and many runs (input rows and start states), returning besides the outputs
d(outputs)/d(parameter) for the parameters asked for, from the compiled sensitivity
integrator (:mod:`model.sim.sens_integrate`). Sensor-side entries are differentiated as
:mod:`model.sim.simulate` applies them around the integrator: an input gain and an input
delay through the inputs the model is driven by ((column - b_0) / (1 + g), the delay's
linear interpolation; an input offset b_0 is a shift of the input, d u/d b_0 = -1/(1 + g)),
an angle offset through the start state (the measured start less theta_0) and the output
(+ theta_0), a velocity lag through the output: the filter is linear, so the velocity's
columns are the integrator's columns through the same filter
(:func:`model.sim.simulate.lag_filter`, started at the first sample as the outputs are),
and tau_v has a column of its own, the filter's recursion differentiated in tau_v
(:func:`model.sim.simulate.lag_filter_d`). The filter needs every sample, so with a lag
(or a tau_v column) the integrator returns every sample and ``stride`` is applied after it.

:func:`sensitivity_columns` says which parameters this covers; the rest (the Coulomb
regularisation omega_c with extra-torque terms) are left to finite differences by the
caller, and the linear variant has no sensitivities here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from ..core import layout as L
from ..core.configs import MEASURED, config_code
from ..core.effects import CATALOGUE, split_qualified
from ..core.errors import ConfigError
from ..core.params import ParamSet
from ..core.terms import MAX_TERMS, is_term_name, split_term
from .equilibrium import to_global
from .sens_integrate import integrate_sens_batch
from .simulate import (_batch_inputs, _t_frac, delayed_input, lag_filter, lag_filter_d,
                       sensor_lags, sensor_offsets)

__all__ = ["SensColumns", "sensitivity_columns", "simulate_sens_batch", "parameter_slot"]

#: slots a column may differentiate: read by the compiled core, or applied around it
_CORE = frozenset(range(0, 15)) | {L.N1, L.N2, L.TPEAK, L.G, L.WC} | frozenset(range(21, 33))
_AROUND = frozenset({L.D_SW, L.D_GEN, L.G_SW, L.G_GEN, L.TH0_SW, L.TH0_PD, L.B0_SW, L.B0_GEN,
                     L.TV_SW, L.TV_PD})
#: the slots that act on the inputs the model is driven by
_INPUT_SIDE = frozenset({L.D_SW, L.D_GEN, L.G_SW, L.G_GEN, L.B0_SW, L.B0_GEN})


def parameter_slot(params: ParamSet, name: str) -> int:
    """The parameter vector slot of a named parameter (plain, rig constant, effect
    ``NAME:LOCATION:param`` or term ``term:JOINT:KIND``)."""
    if is_term_name(name):
        joint, kind = split_term(name)
        for i, t in enumerate(params.terms):
            if t.joint == joint and t.kind == kind:
                return L.XC + i
        raise ConfigError(f"term {name!r} is not in the parameter set")
    if ":" in name:
        eff, loc, par = split_qualified(name)
        spec = CATALOGUE[eff]
        return spec.slots[loc][spec.params.index(par)]
    slots = L.SLOTS[params.config]
    if name in slots:
        return slots[name]
    if name in L.CONSTANT_SLOTS:
        return L.CONSTANT_SLOTS[name]
    raise ConfigError(f"unknown parameter {name!r} for config {params.config!r}")


@dataclass(frozen=True)
class SensColumns:
    """Which of the asked parameters have sensitivities (``names``, their ``slots``) and
    which are left to finite differences (``fd``)."""

    names: tuple[str, ...]
    slots: tuple[int, ...]
    fd: tuple[str, ...]


def sensitivity_columns(params: ParamSet, names, variant: str = "nonlinear") -> SensColumns:
    """Split ``names`` into the parameters :func:`simulate_sens_batch` differentiates and the
    rest (all of them in the linear variant)."""
    names = list(names)
    if variant != "nonlinear":
        return SensColumns((), (), tuple(names))
    terms = bool(params.terms)
    ok: list[str] = []
    slots: list[int] = []
    fd: list[str] = []
    for n in names:
        s = parameter_slot(params, n)
        supported = (s in _CORE or s in _AROUND or L.XC <= s < L.XC + MAX_TERMS) and not (
            s == L.WC and terms)
        (ok if supported else fd).append(n)
        if supported:
            slots.append(s)
    return SensColumns(tuple(ok), tuple(slots), tuple(fd))


def _model_inputs_d(u_sw, u_gen, vec, dt, slots):
    """The inputs the model is driven by (as :func:`model.sim.simulate._model_inputs`) and
    their derivatives in the input-side columns: (u_sw, u_gen, du_sw (n, ni), du_gen,
    in_map)."""
    n = u_sw.shape[0]
    in_map = np.full(len(slots), -1, dtype=np.int64)
    side = [(c, s) for c, s in enumerate(slots) if s in _INPUT_SIDE]
    du_sw = np.zeros((n, max(1, len(side))))
    du_gen = np.zeros((n, max(1, len(side))))
    out = []
    for u, d_slot, g_slot, b_slot, du in ((u_sw, L.D_SW, L.G_SW, L.B0_SW, du_sw),
                                          (u_gen, L.D_GEN, L.G_GEN, L.B0_GEN, du_gen)):
        d, g, b = vec[d_slot], vec[g_slot], vec[b_slot]
        ud = delayed_input(u, d, dt)
        for i, (c, s) in enumerate(side):
            in_map[c] = i
            if s == d_slot:
                du[:, i] = _delay_d(u, d, dt) / (1.0 + g)
            elif s == g_slot:
                du[:, i] = -(ud - b) / (1.0 + g) ** 2
            elif s == b_slot:
                du[:, i] = -1.0 / (1.0 + g)
        out.append(np.ascontiguousarray((ud - b) / (1.0 + g)) if (g != 0 or b != 0)
                   else np.ascontiguousarray(ud))
    return out[0], out[1], du_sw, du_gen, in_map


def _delay_d(u: np.ndarray, d: float, dt: float) -> np.ndarray:
    """d/dd of :func:`delayed_input` (piecewise linear in d: the derivative from above)."""
    m = int(np.floor(d / dt + 1e-12))
    idx = np.arange(u.size)
    return (u[np.clip(idx - m - 1, 0, None)] - u[np.clip(idx - m, 0, None)]) / dt


def _jobs(runs: int, nc: int) -> np.ndarray:
    """(run, first column, end column) per job: one job per run, unless there are fewer runs
    than cores, whose columns are then split over them. (Splitting more does not pay: the
    state and the right-hand side's Jacobian, which every job of a run repeats, cost more
    than a few columns.)"""
    cores = max(1, int(numba.get_num_threads()))
    groups = max(1, min(nc, cores // max(runs, 1))) if runs < cores else 1
    edges = np.linspace(0, nc, groups + 1).round().astype(int)
    return np.array([(r, edges[g], edges[g + 1]) for r in range(runs) for g in range(groups)
                     if edges[g + 1] > edges[g]], dtype=np.int64).reshape(-1, 3)


def simulate_sens_batch(config: str, params: ParamSet, names, *, tau_swing=None, tau_gen=None,
                        dt: float, x0, input_index=None, t_frac=None, stride: int = 1):
    """Outputs and sensitivities of m runs of one parameter set (nonlinear variant).

    ``names``: parameters to differentiate (each must be in :func:`sensitivity_columns`'s
    ``names``); ``tau_swing``/``tau_gen``: (r, n) input rows; ``input_index``: the row of
    each run (default: run i uses row i); ``x0``: (m, 4) measured starts (measured
    coordinates, as :func:`simulate_batch`'s); ``t_frac``: (start, step) per run or None;
    every ``stride``-th sample is returned. Returns (outputs (m, n', 4), sens (m, n', 4,
    nc), status (m,)): as simulate_batch's, the outputs in measured coordinates, sens[..., c]
    their derivative in ``names[c]``.
    """
    names = list(names)
    cols = sensitivity_columns(params, names)
    if cols.fd:
        raise ConfigError(f"no sensitivities for {', '.join(cols.fd)}: use finite differences")
    U_sw, U_gen, r, n = _batch_inputs(tau_swing, tau_gen, None)
    X0m = np.asarray(x0, dtype=float).reshape(-1, 4)
    m = X0m.shape[0]
    row_of = np.arange(m) if input_index is None else np.asarray(input_index, dtype=np.int64)
    vec = params.vector()
    slots = list(cols.slots)
    rows = [_model_inputs_d(U_sw[i], U_gen[i], vec, dt, slots) for i in range(r)]
    ins = [np.ascontiguousarray(np.stack([row[k] for row in rows])) for k in range(4)]
    in_map = rows[0][4]
    off = sensor_offsets(config, vec, "nonlinear")
    X0 = np.ascontiguousarray(to_global(config, X0m - off))
    S0 = _start_sens(config, slots, m)
    P = vec[None, :].copy()
    _t_frac(P, n, None)
    TF = np.empty((m, 2))
    if t_frac is None:
        TF[:, 0], TF[:, 1] = P[0, L.TF0], P[0, L.TFR]
    else:
        TF[:, 0], TF[:, 1] = t_frac
    nc = len(slots)
    lags = sensor_lags(config, vec, "nonlinear")
    lagged = any(lags) or any(s in (L.TV_SW, L.TV_PD) for s in slots)
    final_stride, stride = stride, (1 if lagged else stride)  # the filter sees every sample
    nout = (n - 1) // stride + 1
    out = np.empty((m, nout, 4))
    sens = np.empty((m, nout, 4, nc))
    jobs = _jobs(m, nc) if nc else np.array([(i, 0, 0) for i in range(m)], dtype=np.int64)
    status = np.empty(jobs.shape[0], dtype=np.int64)
    kind, knots, coefs = params.spring.compiled()
    nterms = len(params.terms)
    integrate_sens_batch(config_code(config), vec, kind, knots, coefs, ins[0], ins[1], ins[2],
                         ins[3], in_map, row_of, float(dt), 1, X0, S0,
                         np.array(slots, dtype=np.int64), jobs, nterms, TF, int(stride), out,
                         sens, status)
    run_status = np.full(m, -1, dtype=np.int64)
    for (run, _, _), st in zip(jobs, status):
        if st >= 0:
            run_status[run] = st if run_status[run] < 0 else min(run_status[run], st)
    if lagged:
        _lag_outputs_d(config, slots, lags, float(dt), out, sens)
        if final_stride != 1:
            out = np.ascontiguousarray(out[:, ::final_stride])
            sens = np.ascontiguousarray(sens[:, ::final_stride])
    _sensor_outputs(config, slots, off, out, sens)
    return out, sens, run_status


def _lag_outputs_d(config: str, slots, lags, dt: float, out, sens) -> None:
    """The velocity lags on the outputs (m, n, 4) and their sensitivities (m, n, 4, nc), in
    place: every column of a lagged velocity filtered as the velocity is, and the tau_v
    columns (zero from the integrator, which never reads the slot) the filter's
    derivative in tau_v of the unfiltered velocity."""
    chans = MEASURED[config]
    for j, tv_slot, ch, tau in ((2, L.TV_SW, "omega_swing", lags[0]),
                                (3, L.TV_PD, "omega_rel", lags[1])):
        if ch not in chans:
            continue
        v = out[:, :, j].copy()
        for c, s in enumerate(slots):
            if s == tv_slot:
                sens[:, :, j, c] = lag_filter_d(v, tau, dt, axis=1)
        if tau != 0:
            others = [c for c, s in enumerate(slots) if s != tv_slot]
            if others:
                sens[:, :, j, others] = lag_filter(sens[:, :, j, others], tau, dt, axis=1)
            out[:, :, j] = lag_filter(v, tau, dt, axis=1)


def _start_sens(config: str, slots, m: int) -> np.ndarray:
    """dx0/dp (m, 4, nc), global state: an angle offset moves the true start by -theta_0."""
    S0 = np.zeros((4, len(slots)))
    for c, s in enumerate(slots):
        if s in (L.TH0_SW, L.TH0_PD):
            e = np.zeros(4)
            e[0 if s == L.TH0_SW else 1] = 1.0
            S0[:, c] = -to_global(config, e)
    return np.ascontiguousarray(np.broadcast_to(S0, (m, 4, len(slots))))


def _sensor_outputs(config: str, slots, off, out, sens) -> None:
    """The angle offsets on the outputs and their sensitivities (in place)."""
    if off.any():
        out += off
    chans = MEASURED[config]
    for c, s in enumerate(slots):
        if s == L.TH0_SW and "theta_swing" in chans:
            sens[:, :, 0, c] += 1.0
        elif s == L.TH0_PD and "theta_rel" in chans:
            sens[:, :, 1, c] += 1.0
