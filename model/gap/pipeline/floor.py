"""Sim-to-real gap diagnosis: the noise floor a baseline's residual is judged against.

Floors (:func:`noise_floor`): ``periodic`` (multisine trials: the period-to-period variation
of the residual, in which any periodic model error cancels) or ``stated`` (a white sensor
floor read off the residual above 50 Hz, plus the baseline's response to the transducer
noise of the measured inputs, simulated). Each floor is a dict per channel: ``method``,
``psd_f`` (Hz) and ``psd`` (one-sided PSD, unit^2/Hz), ``variance`` (unit^2, the PSD's
integral) and ``dof``, the degrees of freedom of the PSD estimate per bin, used by the band
tests of :mod:`model.gap.pipeline.where`; a stated floor also carries ``draws`` and ``energy_dof``.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy import signal, stats

from ...core.configs import INPUTS, MEASURED, OUTPUTS
from ...core.errors import SimulationDiverged
from ...data.evaluate import initial_state
from ...sim.simulate import simulate_batch

__all__ = ["FLOOR_DRAWS", "SEGMENT_S", "noise_floor", "welch", "white_level", "white_sd"]

SEGMENT_S = 20.0  # Welch segment length, s
WHITE_BAND = (50.0, 400.0)  # Hz, where the floor is read as white
FLOOR_DRAWS = 8  # draws of the transducer noise the stated floor averages over


def welch(x, dt, seg_s=SEGMENT_S):
    """(f, one-sided PSD, number of averaged segments) along the last axis; mean kept.

    Welch's estimate (periodic Hann window, 50 % overlap, no detrending, density scaling,
    as ``scipy.signal.welch`` with those options) with all segments of a row in one FFT;
    scipy's transforms them one by one (on a system case's floors: 2.8 s against 8.2 s)."""
    x = np.asarray(x, dtype=float)
    size = x.shape[-1]
    nper = int(min(size, max(8, round(seg_s / dt))))
    step = nper - nper // 2
    n_seg = 1 + (size - nper) // step
    win = signal.get_window("hann", nper)
    scale = dt / float(win @ win)
    f = np.fft.rfftfreq(nper, dt)
    rows = x.reshape(-1, size)
    p = np.empty((rows.shape[0], f.size))
    for i, row in enumerate(rows):
        segs = np.lib.stride_tricks.sliding_window_view(row, nper)[::step][:n_seg]
        spec = np.fft.rfft(segs * win, axis=-1)
        p[i] = (spec.real ** 2 + spec.imag ** 2).mean(axis=0) * scale
    p[:, 1:(nper + 1) // 2] *= 2.0  # one-sided: all but DC (and Nyquist for even nper)
    return f, p.reshape(x.shape[:-1] + (f.size,)), n_seg


def white_level(x, dt):
    """Median PSD over 50-400 Hz (clipped below Nyquist), corrected for the median's bias."""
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


def noise_floor(trial, sim, config, params, *, seed=0, method="auto") -> dict:
    """Noise floor of the residual of each measured channel: see the module docstring.

    ``sim`` is the simulation of ``params`` on ``trial`` (the residual is ``trial - sim``).

    ``method``: ``periodic``, ``stated``, or ``auto`` (default): for a periodic trial the
    lower of the two per channel (the period-to-period variation also carries what is left
    of slowly decaying transients, such as the swing's 400 s mode), otherwise stated.
    """
    if method not in ("auto", "periodic", "stated"):
        raise ValueError(f"unknown noise floor method {method!r}")
    chans = [c for c in MEASURED[config] if trial.has(c)]
    dt, n = trial.dt, trial.n
    res = {c: trial.get(c) - sim.channel(c) for c in chans}
    period = trial.metadata.get("period_s")
    m = round(float(period) / dt) if period else 0
    periodic = {}
    if m >= 2 and n - (m + 1) // 2 >= 2 * m and method != "stated":
        for c in chans:
            r = res[c][n - 2 * m:]
            d = (r[m:] - r[:m]) / np.sqrt(2.0)
            f, p, k = welch(d, dt)
            periodic[c] = {"method": "periodic", "psd_f": f, "psd": p,
                           "variance": float(np.mean(d**2)), "dof": np.full(f.size, 2.0 * k)}
    if method == "periodic":
        if not periodic:
            raise ValueError("the trial is not periodic (no period_s, or under 2.5 periods)")
        return periodic
    stated = _stated_floor(trial, sim, config, params, res, chans, seed,
                           m if periodic else 0)
    if not periodic:
        return stated
    return {c: min(_with_start(periodic[c], stated[c], n), stated[c],
                   key=lambda fl: fl["variance"]) for c in chans}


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


def _stated_floor(trial, sim, config, params, res, chans, seed, period: int = 0) -> dict:
    """White sensor floor plus the simulated response to the noise of what the free run is
    given: the transducer noise of the measured inputs, and the sensor noise of the start
    state (a free run starts from the first measured sample, so a lightly damped mode
    carries that sample's noise for minutes: the swing's decays over about 400 s).

    The inputs' part is averaged over ``FLOOR_DRAWS`` draws of the noise: a lightly damped
    mode turns it into a narrow-band signal whose energy over one trial has only about ten
    degrees of freedom, so a single draw can be off by a factor of two either way. The
    start's part is exact to first order: the response to a one-sigma error of each
    measured start value (central differences), independent between values. The spread of
    the draws' energies and the start part's few degrees of freedom give ``energy_dof``,
    the degrees of freedom of the residual energy expected under this floor, which the
    channel tests use instead of assuming a broadband residual.
    """
    dt = trial.dt
    x0, policy = initial_state(trial, config, params)
    policy = sim.info.get("x0_policy", policy)  # a run from the equilibrium has no start noise
    white = {c: white_level(res[c], dt) for c in chans}
    # a first-sample start: each measured start value is off by one sample's sensor noise
    start_sd = ({OUTPUTS.index(c): float(np.sqrt(white[c] / (2.0 * dt))) for c in chans}
                if policy == "first-sample" else {})
    draws, starts = _floor_runs(trial, sim, config, params, x0, start_sd,
                                np.random.default_rng(seed))
    return {c: _channel_floor(white[c], res[c], draws, starts, OUTPUTS.index(c), dt, period)
            for c in chans}


def _floor_runs(trial, sim, config, params, x0, start_sd: dict, rng):
    """(input-noise responses (m, n, 4) or None, start responses [(n, 4) per start value,
    to a one-sigma error]) from one batch: the noise-free run (``sim`` itself when it
    started at ``x0``), ``FLOOR_DRAWS`` runs on noisy inputs, two per start value."""
    n = trial.n
    reuse = (sim.t.size == n and np.array_equal(sim.x0, x0)
             and bool(np.all(np.isfinite(sim.outputs))))
    clean = {u: np.asarray(trial.get(u), float) for u in INPUTS[config] if trial.has(u)}
    n_draw = FLOOR_DRAWS if clean else 0
    lead = 0 if reuse else 1
    rows = lead + n_draw + 2 * len(start_sd)
    if rows == lead:
        return None, []
    inputs = {u: np.tile(v, (rows, 1)) for u, v in clean.items()}
    for u, v in inputs.items():
        sd = np.sqrt(white_level(clean[u], trial.dt) / (2.0 * trial.dt))
        v[lead:lead + n_draw] += rng.normal(0.0, sd, (n_draw, n))
    X0 = np.tile(x0, (rows, 1))
    for i, (j, sd) in enumerate(start_sd.items()):
        X0[lead + n_draw + 2 * i, j] += sd
        X0[lead + n_draw + 2 * i + 1, j] -= sd
    outs, status = simulate_batch(config, [params] * rows, dt=trial.dt, x0=X0, n=n,
                                  variant=sim.variant, substeps=sim.substeps,
                                  tau_swing=inputs.get("tau_swing"), tau_gen=inputs.get("tau_gen"))
    if not reuse and status[0] >= 0:
        raise SimulationDiverged("the noise-floor simulation of the baseline diverged",
                                 t=float(trial.t[status[0]]), index=int(status[0]))
    base = sim.outputs if reuse else outs[0]
    ok = lead + np.flatnonzero(status[lead:lead + n_draw] < 0)  # a diverged draw is left out
    draws = outs[ok] - base if ok.size >= 2 else None
    first = lead + n_draw
    starts = []
    for i in range(len(start_sd)):
        up, down = outs[first + 2 * i], outs[first + 2 * i + 1]
        ok_up, ok_down = status[first + 2 * i] < 0, status[first + 2 * i + 1] < 0
        if ok_up or ok_down:  # central difference, or one-sided when one side diverged
            starts.append(0.5 * (up - down) if ok_up and ok_down
                          else (up - base if ok_up else base - down))
        else:
            warnings.warn(f"noise floor: both runs from a one-sigma error of start value "
                          f"{OUTPUTS[list(start_sd)[i]]} diverged; the floor leaves out "
                          f"its response", RuntimeWarning, stacklevel=3)
    return draws, starts


def _channel_floor(white: float, res_c, draws, starts, j: int, dt: float,
                   period: int = 0) -> dict:
    """One channel's stated floor from the responses of :func:`_floor_runs`; with
    ``period`` (samples), also the start part left in the last two periods' difference
    (what a periodic floor of the same trial holds of it)."""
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
    start = _start_part(starts, j, dt, f, period)
    # the PSD as Welch sees it (what the band tests compare the residual's Welch PSD
    # with); the variance as the samples have it (Welch's tapered segments under-weigh a
    # transient at the record's start)
    psd = white + p_tr + start["psd"]
    with np.errstate(divide="ignore", invalid="ignore"):
        # the floor estimate's own uncertainty: the draws' (the start part is computed)
        dof = np.minimum(np.where(p_tr > 0, 2.0 * k * m * (psd / p_tr) ** 2, np.inf),
                         np.where(v_tr > 0, 2.0 * psd**2 / v_tr, np.inf))
    rest = float(np.trapezoid(white + p_tr, f))
    variance = rest + start["variance"]
    e_w = max(rest - e_tr, 0.0)  # the white part: one dof per sample
    d_rest = e_w**2 / n + (e_tr**2 / nu_tr if np.isfinite(nu_tr) else 0.0)
    d_start = start["variance"] ** 2 / start["dof"] if np.isfinite(start["dof"]) else 0.0
    denom = d_rest + d_start
    return {"method": "stated", "psd_f": f, "psd": psd, "variance": variance,
            "dof": np.minimum(dof, 1e9), "draws": int(m),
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
