"""Sim-to-real gap diagnosis: the noise floor a baseline's residual is judged against.

Floors (:func:`noise_floor`): ``periodic`` (multisine trials: the period-to-period variation
of the residual, in which any periodic model error cancels and every non-periodic noise
stays, whatever its colour) or ``stated`` (each measured channel's own noise spectrum over
the whole band, plus the baseline's response to the noise of the measured inputs,
simulated with draws of that noise, and to the noise of the start state). The spectra are
those of :mod:`model.gap.pipeline.noise`: the trial's stated sensors
(:class:`model.data.trials.Sensors`) where it states them, else a shape (white, a power
law with a knee, a filtered derivative) fitted where the rig's motion has no energy and
extrapolated with that shape, never flat unless the data are white; mains hum is kept as
spectral lines, which the band tests count as floor, never as a gap.

Each floor is a dict per channel: ``method`` (``periodic`` or ``stated``), ``source``
(``stated`` when the channel's noise and that of the inputs come from the metadata, else
``estimated``), ``noise_method`` (the shape of the channel's own noise) with ``noise``
(the spectra's parameters, JSON-ready), ``psd_f`` (Hz) and ``psd`` (one-sided PSD,
unit^2/Hz: the spectrum used, for reports to plot), ``variance`` (unit^2), ``lines_hz``
(the mains lines in the residual) and ``dof``, the degrees of freedom of the PSD estimate
per bin, used by the band tests of :mod:`model.gap.pipeline.where`; a stated floor also
carries ``draws`` and ``energy_dof``, the effective degrees of freedom of the residual
energy under the floor (each part's equivalent dof from its spectrum, not one per sample).
"""

from __future__ import annotations

import warnings
from functools import partial

import numpy as np
from scipy import stats

from ...core.configs import INPUTS, MEASURED, OUTPUTS
from ...core.errors import SimulationDiverged
from ...data.evaluate import initial_state
from ...data.starts import half_width, line_weights, window_of
from ...sim.simulate import simulate_batch
from .noise import FIT_SEG_S, INPUT_SEG_S, NoiseSpectrum, estimate, input_band, line_powers, welch
from .reading import as_logged, is_sampled, mean_of_pairs

__all__ = ["FLOOR_DRAWS", "SEGMENT_S", "noise_floor", "welch", "white_level", "white_sd",
           "input_noise"]

SEGMENT_S = 20.0  # Welch segment length, s
WHITE_BAND = (50.0, 400.0)  # Hz, where the floor is read as white
FLOOR_DRAWS = 8  # draws of the transducer noise the stated floor averages over


def white_level(x, dt):
    """Median PSD over 50-400 Hz (clipped below Nyquist), corrected for the median's bias:
    a quick white level (the start runs' nominal one sigma; :mod:`.noise` fits the shape)."""
    f, p, k = welch(x, dt, seg_s=1.0)  # short segments: many averages, a tight median
    nyq = 0.5 / dt
    sel = (f >= min(WHITE_BAND[0], 0.5 * nyq)) & (f <= min(WHITE_BAND[1], 0.95 * nyq))
    if not sel.any():
        sel = f >= 0.5 * nyq
    nu = 1.5 * k  # dof of a 50 %-overlap Hann Welch estimate
    return float(np.median(p[sel]) / (stats.chi2.median(nu) / nu))


def white_sd(x, dt) -> float:
    """The standard deviation of a white sensor noise of :func:`white_level` (its one-sided
    PSD integrated to Nyquist): what a measured channel's own noise is, read off its
    spectrum above 50 Hz where the rig's motion has no energy."""
    return float(np.sqrt(white_level(x, dt) * 0.5 / dt))


def noise_floor(trial, sim, config, params, *, seed=0, method="auto",
                upper: bool = False) -> dict:
    """Noise floor of the residual of each measured channel: see the module docstring.

    ``sim`` is the simulation of ``params`` on ``trial`` (the residual is ``trial - sim``).

    ``method``: ``periodic``, ``stated``, or ``auto`` (default): for a periodic trial the
    lower of the two per channel (the period-to-period variation also carries what is left
    of slowly decaying transients, such as the swing's 400 s mode), otherwise stated.
    ``upper``: each torque column's noise at the upper end of what its spectrum leaves
    open below its fit band (:func:`input_noise`).
    """
    if method not in ("auto", "periodic", "stated"):
        raise ValueError(f"unknown noise floor method {method!r}")
    chans = [c for c in MEASURED[config] if trial.has(c)]
    dt, n = trial.dt, trial.n
    res = {c: trial.get(c) - sim.channel(c) for c in chans}
    period = trial.metadata.get("period_s")
    m = round(float(period) / dt) if period else 0
    is_periodic = m >= 2 and n - (m + 1) // 2 >= 2 * m and method != "stated"
    if method == "periodic" and not is_periodic:
        raise ValueError("the trial is not periodic (no period_s, or under 2.5 periods)")
    stated = (None if method == "periodic" else
              _stated_floor(trial, sim, config, params, res, chans, seed, m if is_periodic else 0,
                            upper))
    if not is_periodic:
        assert stated is not None  # a non-periodic trial's floor is the stated one
        return stated
    periodic = {}
    for c in chans:
        lines = (stated[c]["noise"]["sensor"] if stated else
                 estimate(res[c], dt, column=c, sensors=trial.sensors).to_dict())["lines"]
        periodic[c] = _periodic_floor(res[c], n, m, dt, [ln["f_hz"] for ln in lines])
    if method == "periodic":
        return periodic
    assert stated is not None  # computed for every method but "periodic"
    return {c: min(_with_start(periodic[c], stated[c], n), stated[c],
                   key=lambda fl: fl["variance"]) for c in chans}


def _periodic_floor(r, n: int, m: int, dt: float, lines_hz) -> dict:
    """The last two periods' difference of the residual ``r`` (``m`` samples a period),
    over sqrt 2: every part of the noise that is not periodic, whatever its colour. A
    mains line locked to the period (a whole number of its cycles a period) cancels in the
    difference while the residual keeps it: each line's power in the residual beyond the
    difference's is added back (:func:`model.gap.pipeline.noise.line_powers`)."""
    r = r[n - 2 * m:]
    d = (r[m:] - r[:m]) / np.sqrt(2.0)
    f, p, k = welch(d, dt)
    variance = float(np.mean(d**2))
    p = p.copy()
    if len(lines_hz):
        df = float(f[1] - f[0])
        for fl, pr, pd in zip(lines_hz, line_powers(r, dt, lines_hz), line_powers(d, dt, lines_hz)):
            add = max(pr - pd, 0.0)
            j = int(round(fl / df))
            if add > 0 and j < f.size:
                p[j] += add / df
                variance += add
    return {"method": "periodic", "source": "estimated", "noise_method": "period-to-period",
            "psd_f": f, "psd": p, "variance": variance, "dof": np.full(f.size, 2.0 * k),
            "lines_hz": [float(x) for x in lines_hz]}


def _with_start(per: dict, st: dict, n: int) -> dict:
    """A periodic floor plus the start transient's part of the stated floor ``st``, less
    what the last two periods' difference already holds of it (its expectation), so that
    periodic and stated compare like with like. The start part is computed, not
    estimated: it adds nothing to the floor estimate's own uncertainty (``dof``); the
    residual's energy gets the stated floor's degrees of freedom for its other parts and
    the start part's few."""
    e_add = st["start_variance"] - st["start_periodic_variance"]
    if e_add <= 0:
        return per
    f = per["psd_f"]
    p_add = np.maximum(np.interp(f, st["psd_f"], st["start_psd"])
                       - np.interp(f, st["psd_f"], st["start_periodic_psd"]), 0.0)
    psd = per["psd"] + p_add
    with np.errstate(divide="ignore", invalid="ignore"):
        dof = np.where(per["psd"] > 0, per["dof"] * (psd / per["psd"]) ** 2, 1e9)
    variance = per["variance"] + e_add
    denom = per["variance"] ** 2 / st["rest_dof"] + e_add**2 / st["start_dof"]
    return {**per, "psd": psd, "dof": np.minimum(dof, 1e9), "variance": variance,
            "start_variance": e_add, "energy_dof": float(min(variance**2 / denom, n))}


def input_noise(trial, config, upper: bool = False) -> dict:
    """Input column -> its transducer noise spectrum (:func:`model.gap.pipeline.noise.
    estimate`: stated, or fitted above the excitation, :func:`~model.gap.pipeline.noise.
    input_band`, and extrapolated with its shape); with ``upper``, the highest shape the
    fit band does not reject where there is one (a pure power law for a knee under the
    band). A trial read as samples (:mod:`.reading`) has its noise estimated on the columns
    as logged; the floor passes its draws through the same two-tap mean."""
    out = {}
    for u in INPUTS[config]:
        if trial.has(u):
            x = as_logged(trial, u)  # a trial read as samples: the noise of the column logged
            m = estimate(x, trial.dt, column=u, sensors=trial.sensors,
                         band=input_band(x, trial.dt), seg_s=INPUT_SEG_S)
            out[u] = m.upper if upper and m.upper is not None else m
    return out


def _stated_floor(trial, sim, config, params, res, chans, seed, period: int = 0,
                  upper: bool = False) -> dict:
    """Each channel's own noise spectrum plus the simulated response to the noise of what
    the free run is given: the transducer noise of the measured inputs (drawn with each
    input's estimated spectrum, coloured where it is, mains lines included), and the
    sensor noise of the start state (a free run starts from the first measured sample, so
    a lightly damped mode carries that sample's noise for minutes: the swing's decays over
    about 400 s).

    The inputs' part is averaged over ``FLOOR_DRAWS`` draws of the noise: a lightly damped
    mode turns it into a narrow-band signal whose energy over one trial has only about ten
    degrees of freedom, so a single draw can be off by a factor of two either way. The
    start's part is exact to first order: the response to a one-sigma error of each
    measured start value (central differences, run at a nominal sigma and scaled to the
    channel's fitted noise sd), independent between values. Each channel's own noise is
    fitted on its residual with the draws' mean response as a known part of it, so that
    what the inputs' noise puts there is not read as sensor noise. The equivalent dof of
    each part (:meth:`~model.gap.pipeline.noise.NoiseSpectrum.dof` for the sensor noise, the
    draws' scatter, the start part's few) gives ``energy_dof``, the degrees of freedom of
    the residual energy expected under this floor, which the channel tests use instead of
    assuming one per sample.
    """
    dt = trial.dt
    x0, policy = initial_state(trial, config, params)
    policy = sim.info.get("x0_policy", policy)  # a run from the equilibrium has no start noise
    inputs = input_noise(trial, config, upper)
    nominal = {c: max(white_sd(res[c], dt), 1e-300) for c in chans}
    # a first-sample start: each measured start value is off by one sample's sensor noise
    start_sd = ({OUTPUTS.index(c): nominal[c] for c in chans}
                if policy == "first-sample" else {})
    draws, starts = _floor_runs(trial, sim, config, params, x0, start_sd,
                                np.random.default_rng(seed), inputs)
    sensor = {}
    for c in chans:
        known = None
        if draws is not None:
            f_d, p_d, _ = welch(draws[:, :, OUTPUTS.index(c)], dt, seg_s=FIT_SEG_S)
            p_m = p_d.mean(axis=0)
            known = partial(np.interp, xp=f_d, fp=p_m)
        sensor[c] = estimate(res[c], dt, column=c, sensors=trial.sensors, known=known)
    # a start velocity is estimated over the trial's start window (model.data.starts): its
    # noise is that estimate's, from the edge of the record
    h = half_width(dt, window_of(trial))
    scale = {OUTPUTS.index(c): (sensor[c].weighted_sd(line_weights(0, h)) if c.startswith("omega")
                                else sensor[c].sd()) / nominal[c] for c in chans}
    starts = [s * scale[j] for j, s in starts]
    in_sd = _input_log_sd(inputs)
    return {c: _channel_floor(sensor[c], res[c], draws, starts, OUTPUTS.index(c), dt, period,
                              inputs=inputs, input_log_sd=in_sd)
            for c in chans}


def _input_log_sd(inputs: dict):
    """f -> the largest relative sd of the inputs' noise spectra (their extrapolation's
    uncertainty, which the response to them carries), or None without inputs."""
    if not inputs:
        return None
    return lambda f: np.max([m.log_sd(f) for m in inputs.values()], axis=0)


def _floor_runs(trial, sim, config, params, x0, start_sd: dict, rng, inputs: dict):
    """(input-noise responses (m, n, 4) or None, start responses [(OUTPUTS index, (n, 4)
    response to a one-sigma error)]) from one batch: the noise-free run (``sim`` itself
    when it started at ``x0``), ``FLOOR_DRAWS`` runs on inputs with draws of their noise
    (``inputs``: column -> NoiseSpectrum), two per start value."""
    n = trial.n
    reuse = (sim.t.size == n and np.array_equal(sim.x0, x0)
             and bool(np.all(np.isfinite(sim.outputs))))
    clean = {u: np.asarray(trial.get(u), float) for u in INPUTS[config] if trial.has(u)}
    n_draw = FLOOR_DRAWS if clean else 0
    lead = 0 if reuse else 1
    rows = lead + n_draw + 2 * len(start_sd)
    if rows == lead:
        return None, []
    batch = {u: np.tile(v, (rows, 1)) for u, v in clean.items()}
    for u, v in batch.items():
        d = inputs[u].draws((n_draw, n), rng)
        v[lead:lead + n_draw] += mean_of_pairs(d) if is_sampled(trial) else d
    X0 = np.tile(x0, (rows, 1))
    for i, (j, sd) in enumerate(start_sd.items()):
        X0[lead + n_draw + 2 * i, j] += sd
        X0[lead + n_draw + 2 * i + 1, j] -= sd
    outs, status = simulate_batch(config, [params] * rows, dt=trial.dt, x0=X0, n=n,
                                  variant=sim.variant, substeps=sim.substeps,
                                  tau_swing=batch.get("tau_swing"), tau_gen=batch.get("tau_gen"))
    if not reuse and status[0] >= 0:
        raise SimulationDiverged("the noise-floor simulation of the baseline diverged",
                                 t=float(trial.t[status[0]]), index=int(status[0]))
    base = sim.outputs if reuse else outs[0]
    ok = lead + np.flatnonzero(status[lead:lead + n_draw] < 0)  # a diverged draw is left out
    draws = outs[ok] - base if ok.size >= 2 else None
    first = lead + n_draw
    starts = []
    for i, j in enumerate(start_sd):
        up, down = outs[first + 2 * i], outs[first + 2 * i + 1]
        ok_up, ok_down = status[first + 2 * i] < 0, status[first + 2 * i + 1] < 0
        if ok_up or ok_down:  # central difference, or one-sided when one side diverged
            starts.append((j, 0.5 * (up - down) if ok_up and ok_down
                           else (up - base if ok_up else base - down)))
        else:
            warnings.warn(f"noise floor: both runs from a one-sigma error of start value "
                          f"{OUTPUTS[j]} diverged; the floor leaves out its response",
                          RuntimeWarning, stacklevel=3)
    return draws, starts


def _channel_floor(white, res_c, draws, starts, j: int, dt: float,
                   period: int = 0, *, inputs: dict | None = None,
                   input_log_sd=None) -> dict:
    """One channel's stated floor from the responses of :func:`_floor_runs`; ``white``:
    the channel's own noise (a :class:`~model.gap.pipeline.noise.NoiseSpectrum`, or a
    white one-sided PSD level); with ``period`` (samples), also the start part left in the
    last two periods' difference (what a periodic floor of the same trial holds of it)."""
    n = res_c.size
    f, _, k = welch(res_c, dt)
    p_tr = v_tr = np.zeros(f.size)
    m, e_tr, nu_tr = 1, 0.0, np.inf
    if draws is not None:
        d = draws[:, :, j]
        f, p_draws, k = welch(d, dt)
        m = d.shape[0]
        p_tr = p_draws.mean(axis=0)
        v_tr = p_draws.var(axis=0, ddof=1) / m  # scatter of the mean over the draws
        e_draws = np.mean(d**2, axis=1)
        e_tr = float(e_draws.mean())
        nu_tr = (2.0 * e_tr**2 / float(e_draws.var(ddof=1))
                 if e_draws.var(ddof=1) > 0 else np.inf)
    if isinstance(white, NoiseSpectrum):
        spec = white
        p_s, e_w, nu_w = spec.psd_on(f), spec.variance(), spec.dof(n)
        # the uncertainty of the fitted shapes where they are extrapolated (the sensor
        # noise's own, and the inputs' which their response carries)
        v_model = (p_s * spec.log_sd(f)) ** 2
        if input_log_sd is not None:
            v_model = v_model + (p_tr * input_log_sd(f)) ** 2
    else:
        spec = None
        p_s, e_w, nu_w = np.full(f.size, float(white)), float(white) * float(f[-1]), float(n)
        v_model = np.zeros(f.size)
    start = _start_part(starts, j, dt, f, period)
    # the PSD as Welch sees it (what the band tests compare the residual's Welch PSD
    # with); the variance as the samples have it (Welch's tapered segments under-weigh a
    # transient at the record's start)
    psd = p_s + p_tr + start["psd"]
    with np.errstate(divide="ignore", invalid="ignore"):
        # the floor estimate's own uncertainty: the draws' and the fitted shapes' (the
        # start part is computed)
        dof = np.minimum.reduce([np.where(p_tr > 0, 2.0 * k * m * (psd / p_tr) ** 2, np.inf),
                                 np.where(v_tr > 0, 2.0 * psd**2 / v_tr, np.inf),
                                 np.where(v_model > 0, 2.0 * psd**2 / v_model, np.inf)])
    e_trp = float(np.trapezoid(p_tr, f))
    rest = e_w + e_trp
    # each part's energy over its equivalent dof: the sensor noise's from its spectrum
    # (one per sample only when white), the transmitted part's from the draws' scatter
    d_rest = e_w**2 / max(nu_w, 1.0) + (e_tr**2 / nu_tr if np.isfinite(nu_tr) else 0.0)
    variance = rest + start["variance"]
    d_start = start["variance"] ** 2 / start["dof"] if np.isfinite(start["dof"]) else 0.0
    denom = d_rest + d_start
    stated = (spec is not None and spec.source == "stated"
              and all(mi.source == "stated" for mi in (inputs or {}).values()))
    return {"method": "stated", "source": "stated" if stated else "estimated",
            "noise_method": spec.method if spec is not None else "white",
            "noise": {"sensor": spec.to_dict() if spec is not None else
                      {"source": "estimated", "method": "white", "lines": [],
                       "white_psd": float(white)},
                      "inputs": {u: mi.to_dict() for u, mi in (inputs or {}).items()}},
            "lines_hz": [fl for fl, _ in spec.lines] if spec is not None else [],
            "psd_f": f, "psd": psd, "sensor_psd": p_s, "variance": variance,
            "dof": np.minimum(dof, 1e9), "draws": int(m), "sensor_dof": float(nu_w),
            "start_variance": start["variance"], "start_psd": start["psd"],
            "start_dof": start["dof"], "start_periodic_variance": start["periodic_variance"],
            "start_periodic_psd": start["periodic_psd"],
            "rest_dof": float(min(rest**2 / d_rest, n)) if d_rest > 0 else float(n),
            "energy_dof": float(min(variance**2 / denom, n)) if denom > 0 else float(n)}


def _start_part(starts, j: int, dt: float, f, period: int) -> dict:
    """The start transient's part of channel ``j``'s floor: its Welch PSD, its energy per
    sample and that energy's degrees of freedom (a quadratic form in independent unit
    normals, one per start value: tr(A)^2 / tr(A^2)); with ``period``, the same of the
    last two periods' difference, as a periodic floor takes it."""
    zero = np.zeros(f.size)
    out = {"psd": zero, "variance": 0.0, "dof": np.inf, "periodic_psd": zero,
           "periodic_variance": 0.0}
    if not starts:
        return out
    R = np.stack([s[:, j] for s in starts])  # the response to each one-sigma start error
    n = R.shape[1]
    A = R @ R.T / n
    e = float(np.trace(A))
    if e <= 0:
        return out
    out.update(psd=welch(R, dt)[1].sum(axis=0), variance=e, dof=e**2 / float(np.sum(A * A)))
    if period >= 2 and n >= 2 * period:
        Rd = (R[:, n - period:] - R[:, n - 2 * period:n - period]) / np.sqrt(2.0)
        fd, pd, _ = welch(Rd, dt)
        out.update(periodic_psd=np.interp(f, fd, pd.sum(axis=0)),
                   periodic_variance=float(np.sum(Rd**2) / period))
    return out
