"""Sim-to-real gap diagnosis: the noise floor a baseline's residual is judged against.

Floors (:func:`noise_floor`): ``periodic`` (multisine trials: the period-to-period variation
of the residual, in which any periodic model error cancels) or ``stated`` (a white sensor
floor read off the residual above 50 Hz, plus the baseline's response to the transducer
noise of the measured inputs, simulated). Each floor is a dict per channel: ``method``,
``psd_f`` (Hz) and ``psd`` (one-sided PSD, unit^2/Hz), ``variance`` (unit^2, the PSD's
integral) and ``dof``, the degrees of freedom of the PSD estimate per bin, used by the band
tests of :mod:`model.gap.where`; a stated floor also carries ``draws`` and ``energy_dof``.
"""

from __future__ import annotations

import numpy as np
from scipy import signal, stats

from ..core.configs import INPUTS, MEASURED, OUTPUTS
from ..core.errors import SimulationDiverged
from ..data.evaluate import initial_state
from ..sim.simulate import simulate_batch

__all__ = ["FLOOR_DRAWS", "SEGMENT_S", "noise_floor", "welch", "white_level"]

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
    stated = _stated_floor(trial, sim, config, params, res, chans, seed)
    if not periodic:
        return stated
    return {c: min(periodic[c], stated[c], key=lambda fl: fl["variance"]) for c in chans}


def _stated_floor(trial, sim, config, params, res, chans, seed) -> dict:
    """White sensor floor plus the simulated response to the transducer noise.

    The response is averaged over ``FLOOR_DRAWS`` draws of the noise: a lightly damped
    mode (the swing's decays over minutes) turns it into a narrow-band signal whose energy
    over one trial has only about ten degrees of freedom, so a single draw can be off by a
    factor of two either way. The spread of the draws' energies gives ``energy_dof``, the
    degrees of freedom of the residual energy expected under this floor, which the
    channel tests use instead of assuming a broadband residual.
    """
    dt, n = trial.dt, trial.n
    x0 = initial_state(trial, config, params)[0]
    rng = np.random.default_rng(seed)
    # the noise-free run is ``sim`` itself when it started where the draws start (the batch
    # simulator gives the same samples as a single run); otherwise it is simulated with them
    reuse = (sim.t.size == n and np.array_equal(sim.x0, x0)
             and bool(np.all(np.isfinite(sim.outputs))))
    draws = {}
    for u in INPUTS[config]:
        if trial.has(u):
            clean = np.asarray(trial.get(u), float)
            sd = np.sqrt(white_level(clean, dt) / (2.0 * dt))
            noisy = clean + rng.normal(0.0, sd, (FLOOR_DRAWS, n))
            draws[u] = noisy if reuse else np.vstack([clean, noisy])
    if draws:
        rows = FLOOR_DRAWS + (0 if reuse else 1)
        outs, status = simulate_batch(config, params, dt=dt, x0=np.tile(x0, (rows, 1)),
                                      variant=sim.variant, substeps=sim.substeps, **draws)
        if reuse:
            base = sim.outputs
        else:
            if status[0] >= 0:
                raise SimulationDiverged("the noise-floor simulation of the baseline diverged",
                                         t=float(trial.t[status[0]]), index=int(status[0]))
            base, outs, status = outs[0], outs[1:], status[1:]
        ok = np.flatnonzero(status < 0)  # a draw that diverged is left out
    out = {}
    for c in chans:
        white = white_level(res[c], dt)
        if draws and ok.size >= 2:
            j = OUTPUTS.index(c)
            d = outs[ok, :, j] - base[:, j]
            f, p_draws, k = welch(d, dt)
            m = ok.size
            p_tr = p_draws.mean(axis=0)
            v_tr = p_draws.var(axis=0, ddof=1) / m  # scatter of the mean over the draws
            e_draws = np.mean(d**2, axis=1)
            e_tr = float(e_draws.mean())
            nu_tr = (2.0 * e_tr**2 / float(e_draws.var(ddof=1))
                     if e_draws.var(ddof=1) > 0 else np.inf)
        else:
            f, _, k = welch(res[c], dt)
            p_tr = v_tr = np.zeros(f.size)
            m, e_tr, nu_tr = 1, 0.0, np.inf
        psd = white + p_tr
        with np.errstate(divide="ignore", invalid="ignore"):
            dof = np.minimum(np.where(p_tr > 0, 2.0 * k * m * (psd / p_tr) ** 2, np.inf),
                             np.where(v_tr > 0, 2.0 * psd**2 / v_tr, np.inf))
        variance = float(np.trapezoid(psd, f))
        e_w = max(variance - e_tr, 0.0)  # the white part: one dof per sample
        denom = e_w**2 / n + (e_tr**2 / nu_tr if np.isfinite(nu_tr) else 0.0)
        out[c] = {"method": "stated", "psd_f": f, "psd": psd, "variance": variance,
                  "dof": np.minimum(dof, 1e9), "draws": int(m),
                  "energy_dof": float(min(variance**2 / denom, n)) if denom > 0 else float(n)}
    return out
