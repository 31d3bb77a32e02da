"""Sim-to-real gap diagnosis, part "Where": where the residual of a baseline lies.

The residual r = y - y_sim of each measured channel is compared with a noise floor
(:func:`noise_floor`) and split (:func:`where_splits`) by channel, frequency band,
operating regime (joint speed, velocity reversals, spring angle, input level) and time
window. :func:`describe` says in one line where the gap lies.

Floors: ``periodic`` (multisine trials: the period-to-period variation of the residual,
in which any periodic model error cancels) or ``stated`` (a white sensor floor read off
the residual above 50 Hz, plus the baseline's response to the transducer noise of the
measured inputs, simulated). Each floor dict also carries ``dof``, the degrees of freedom
of its PSD estimate per bin, used by the band tests.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy import signal, stats

from ..core.configs import INPUTS, MEASURED, OUTPUTS
from ..core.errors import SimulationDiverged
from ..data.evaluate import initial_state
from ..core.params import default_params
from ..sim.simulate import simulate_batch

__all__ = ["BAND_EDGES", "CHANNEL_NAMES", "describe", "noise_floor", "where_splits"]

BAND_EDGES = (0.0, 0.1, 0.3, 0.6, 1.0, 1.6, 2.5, 5.0, 20.0, 100.0)  # Hz, then Nyquist
SPEED_EDGES = (0.0, 0.05, 0.3, 1.0, np.inf)  # rad/s
THETA_MAG_EDGES = (0.0, 10.0, 25.0, 45.0, np.inf)  # deg
CHANNEL_NAMES = {"theta_swing": "swing angle", "theta_rel": "pendulum angle",
                 "omega_swing": "swing velocity", "omega_rel": "pendulum velocity"}
SEGMENT_S = 20.0  # Welch segment length, s
WHITE_BAND = (50.0, 400.0)  # Hz, where the floor is read as white
REVERSAL_S = 0.1
P_BAND = 1e-3  # band test level
FLOOR_DRAWS = 8  # draws of the transducer noise the stated floor averages over
DOF_CAP = 1000.0  # bins and segments are not independent, nor is the floor exactly known
_HANN_BINS = 2.0  # contiguous Hann bins carry about half the naive 2 K n_bins dof


def _welch(x, dt, seg_s=SEGMENT_S):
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


def _white_level(x, dt):
    """Median PSD over 50-400 Hz (clipped below Nyquist), corrected for the median's bias."""
    f, p, k = _welch(x, dt, seg_s=1.0)  # short segments: many averages, a tight median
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
            f, p, k = _welch(d, dt)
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
            sd = np.sqrt(_white_level(clean, dt) / (2.0 * dt))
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
        white = _white_level(res[c], dt)
        if draws and ok.size >= 2:
            j = OUTPUTS.index(c)
            d = outs[ok, :, j] - base[:, j]
            f, p_draws, k = _welch(d, dt)
            m = ok.size
            p_tr = p_draws.mean(axis=0)
            v_tr = p_draws.var(axis=0, ddof=1) / m  # scatter of the mean over the draws
            e_draws = np.mean(d**2, axis=1)
            e_tr = float(e_draws.mean())
            nu_tr = (2.0 * e_tr**2 / float(e_draws.var(ddof=1))
                     if e_draws.var(ddof=1) > 0 else np.inf)
        else:
            f, _, k = _welch(res[c], dt)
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


def _num(x):
    x = float(x)
    return x if np.isfinite(x) else None


def _ratio(a, b):
    return _num(a / b) if b > 0 else None


def _fmt(v):
    return f"{v:.1f}" if v < 10 else f"{v:.0f}"


def _range_label(var, lo, hi, unit):
    if not np.isfinite(hi):
        return f"{var} > {lo:g} {unit}"
    return f"{var} {lo:g}-{hi:g} {unit}"


def _reversal_mask(w, dt):
    k = max(1, round(0.01 / dt))  # 10 ms moving average against noise chatter
    ws = np.convolve(w, np.ones(k) / k, mode="same")
    s = np.sign(ws)
    flip = np.zeros(w.size)
    flip[1:] = (s[1:] * s[:-1] < 0) | (s[1:] == 0)
    h = round(REVERSAL_S / dt)
    return np.convolve(flip, np.ones(2 * h + 1), mode="same") > 0.5


def _pool(res, floors, keys, c, dt):
    """Residual and floor PSDs of channel c averaged over trials (weights: segments).

    Returns f, residual PSD, floor PSD, variance of the floor PSD estimate, segments.
    """
    f = None
    acc_r = acc_f = acc_v = 0.0
    k_tot = 0
    for k in keys:
        f_k, p_k, n_seg = _welch(res[k][c], dt)
        f = f_k if f is None else f
        fl = floors[k][c]
        flo = np.interp(f, fl["psd_f"], fl["psd"])
        dof = np.interp(f, fl["psd_f"], np.asarray(fl.get("dof", np.full(f.size, 1e9))))
        acc_r = acc_r + n_seg * np.interp(f, f_k, p_k)
        acc_f = acc_f + n_seg * flo
        acc_v = acc_v + n_seg**2 * flo**2 * 2.0 / dof
        k_tot += n_seg
    return f, acc_r / k_tot, acc_f / k_tot, acc_v / k_tot**2, k_tot


def _floor_dof(p_f, v_f, sel=slice(None)):
    """Satterthwaite dof of the floor energy over the bins ``sel`` (Hann bins correlate)."""
    e, v = float(p_f[sel].sum()), float(v_f[sel].sum())
    if v <= 0:
        return np.inf
    nu_bin = 2.0 * p_f[sel] ** 2 / np.maximum(v_f[sel], 1e-300)
    return max(float(nu_bin.min()), 2.0 * e**2 / v / _HANN_BINS)


def _bandwidth(p_f, v_f, df):
    """Effective bandwidth (sum S)^2 / sum S^2 of the floor (Hz), S^2 debiased."""
    s2 = float(np.sum(p_f**4 / np.maximum(p_f**2 + v_f, 1e-300)))
    return float(np.sum(p_f)) ** 2 * df / s2 if s2 > 0 else np.inf


def _energy_dof(floors, keys, c, sizes):
    """Degrees of freedom of the residual energy pooled over trials (Satterthwaite), from
    the floors' ``energy_dof``; None when a floor does not carry one (periodic floors)."""
    e = [floors[k][c]["variance"] * sizes[k] for k in keys]
    nu = [floors[k][c].get("energy_dof") for k in keys]
    if any(v is None for v in nu) or sum(e) <= 0:
        return None
    return sum(e) ** 2 / sum(ek**2 / max(v, 1.0) for ek, v in zip(e, nu))


def _threshold(duration, bandwidth, floor_dof, energy_dof=None):
    """1 + 5 sigma of the variance ratio under the floor: the residual's n_eff =
    duration * min(10, 2 * bandwidth), at most the floor's ``energy_dof`` (a narrow-band
    residual has fewer than its Welch bandwidth suggests), plus the floor estimate's own
    scatter."""
    n_r = max(1.0, duration * min(10.0, 2.0 * bandwidth))
    if energy_dof is not None:
        n_r = max(1.0, min(n_r, energy_dof))
    n_f = min(floor_dof, 10.0 * duration)
    return 1.0 + 5.0 * np.sqrt(2.0 / n_r + 2.0 / max(n_f, 1.0))


def _bin_stats(ch, var, lo, hi, label, mask, r2, fv, total_r2, dt, bw, nu_f):
    cnt, n = int(mask.sum()), mask.size
    e = float(r2[mask].sum())
    sample_share, energy_share = cnt / n, (e / total_r2 if total_r2 > 0 else 0.0)
    excess = _ratio(e, float(fv[mask].sum())) if cnt else None
    thr = _threshold(cnt * dt, bw, nu_f)
    return {"channel": ch, "variable": var, "lo": _num(lo), "hi": _num(hi), "label": label,
            "sample_share": sample_share, "energy_share": energy_share,
            "concentration": _ratio(energy_share, sample_share),
            "excess": excess, "significant": bool(excess is not None and excess > thr)}


def where_splits(config, trials, sims, floors, *, role_of, params=None) -> dict:
    """Split the residual by channel, band, regime and window against the floors.

    ``params`` (optional, the baseline ParamSet) gives N_2 and theta_s of the spring angle
    theta_mag = N_2 theta_rel - theta_s; without it the configuration's defaults are used.
    """
    names = list(trials)
    dt = trials[names[0]].dt
    chans = [c for c in MEASURED[config] if any(c in floors[k] for k in names)]
    res = {k: {c: trials[k].get(c) - sims[k].channel(c) for c in chans if c in floors[k]}
           for k in names}
    roles = [r for r in ("train", "validation") if any(role_of[k] == r for k in names)]
    channels = []
    for role in ["all"] + roles:
        ks = [k for k in names if role == "all" or role_of[k] == role]
        rows, norm = [], {}
        for c in chans:
            kc = [k for k in ks if c in res[k]]
            if not kc:
                continue
            nn = sum(res[k][c].size for k in kc)
            mse = sum(float(np.sum(res[k][c] ** 2)) for k in kc) / nn
            msy = sum(float(np.sum(trials[k].get(c) ** 2)) for k in kc) / nn
            fv = sum(floors[k][c]["variance"] * res[k][c].size for k in kc) / nn
            f, _, p_f, v_f, _ = _pool(res, floors, kc, c, dt)
            ratio = _ratio(mse, fv)
            thr = _threshold(nn * dt, _bandwidth(p_f, v_f, f[1]), _floor_dof(p_f, v_f),
                             _energy_dof(floors, kc, c, {k: res[k][c].size for k in kc}))
            norm[c] = mse / msy if msy > 0 else 0.0
            rows.append({"channel": c, "role": role, "rms": _num(np.sqrt(mse)),
                         "floor_rms": _num(np.sqrt(fv)), "ratio_to_floor": ratio,
                         "threshold": _num(thr),
                         "significant": bool(ratio is not None and ratio > thr)})
        tot = sum(norm.values())
        for row in rows:
            row["energy_share"] = norm[row["channel"]] / tot if tot > 0 else 0.0
        channels += rows

    bands, regimes, windows = [], [], []
    nyq = 0.5 / dt
    edges = [e for e in BAND_EDGES if e < nyq] + [nyq]
    for c in chans:
        kc = [k for k in names if c in res[k]]
        f, p_r, p_f, v_f, k_tot = _pool(res, floors, kc, c, dt)
        bw, nu_f = _bandwidth(p_f, v_f, f[1]), _floor_dof(p_f, v_f)
        total = float(np.sum(p_r))
        for j, (lo, hi) in enumerate(itertools.pairwise(edges)):
            sel = (f >= lo) & ((f < hi) if j < len(edges) - 2 else (f <= hi))
            excess = _ratio(float(p_r[sel].sum()), float(p_f[sel].sum()))
            dof_r = min(DOF_CAP, max(2.0 * k_tot, 2.0 * k_tot * sel.sum() / _HANN_BINS))
            dof_f = min(DOF_CAP, _floor_dof(p_f, v_f, sel)) if sel.any() else DOF_CAP
            sig = bool(excess is not None and sel.any()
                       and stats.f.sf(excess, dof_r, dof_f) < P_BAND)
            bands.append({"channel": c, "lo": float(lo), "hi": float(hi),
                          "energy_share": float(p_r[sel].sum()) / total if total > 0 else 0.0,
                          "excess": excess, "significant": sig})

        # regimes, pooled over trials
        joint = "swing" if c.endswith("_swing") else "rel"
        wname = f"omega_{joint}"
        cat = np.concatenate
        r2 = cat([res[k][c] ** 2 for k in kc])
        fv = cat([np.full(res[k][c].size, floors[k][c]["variance"]) for k in kc])
        w = [trials[k].get(wname) if trials[k].has(wname) else sims[k].channel(wname)
             for k in kc]
        tot = float(r2.sum())
        speed = np.abs(cat(w))
        for lo, hi in itertools.pairwise(SPEED_EDGES):
            mask = (speed >= lo) & (speed < hi)
            regimes.append(_bin_stats(c, f"|{wname}|", lo, hi,
                                      _range_label(f"|{wname}|", lo, hi, "rad/s"),
                                      mask, r2, fv, tot, dt, bw, nu_f))
        rev = cat([_reversal_mask(wk, dt) for wk in w])
        regimes.append(_bin_stats(c, "reversal", 0.0, REVERSAL_S,
                                  f"within {REVERSAL_S:g} s of a {wname} reversal",
                                  rev, r2, fv, tot, dt, bw, nu_f))
        if config in ("pendulum", "system"):
            params = params or default_params(config)
            n_2, theta_s = params["N_2"], params["theta_s"]
            thm = np.rad2deg(np.abs(cat([n_2 * trials[k].get("theta_rel") - theta_s
                                         for k in kc])))
            for lo, hi in itertools.pairwise(THETA_MAG_EDGES):
                mask = (thm >= lo) & (thm < hi)
                regimes.append(_bin_stats(c, "|theta_mag|", lo, hi,
                                          _range_label("|theta_mag|", lo, hi, "deg"),
                                          mask, r2, fv, tot, dt, bw, nu_f))
        for u in INPUTS[config]:
            tau = np.abs(cat([trials[k].get(u) for k in kc]))
            qs = np.percentile(tau, [0, 50, 90, 100])
            pcts = ("0-50", "50-90", "90-100")
            for j, ((lo, hi), pct) in enumerate(zip(itertools.pairwise(qs), pcts)):
                mask = (tau >= lo) & ((tau < hi) if j < 2 else (tau <= hi))
                label = f"|{u}| {lo:.3g}-{hi:.3g} N m ({pct} percentile)"
                regimes.append(_bin_stats(c, f"|{u}|", lo, hi, label, mask, r2, fv, tot,
                                          dt, bw, nu_f))
        for k in kc:
            r = res[k][c]
            tk, fvk, tot_k = trials[k].t, floors[k][c]["variance"], float(np.sum(r**2))
            for idx in np.array_split(np.arange(r.size), 10):
                e = float(np.sum(r[idx] ** 2))
                windows.append({"trial": k, "channel": c, "t0": float(tk[idx[0]]),
                                "t1": float(tk[idx[-1]] + dt),
                                "energy_share": e / tot_k if tot_k > 0 else 0.0,
                                "excess": _ratio(e / idx.size, fvk)})

    primary = "validation" if "validation" in roles else "train"
    sig_rows = [row for row in channels if row["role"] == primary and row["significant"]]
    dominant = []
    if sig_rows:
        c = max(sig_rows, key=lambda row: row["energy_share"])["channel"]
        dominant.append(f"{CHANNEL_NAMES[c]} ({c})")
        sb = [b for b in bands if b["channel"] == c and b["significant"]]
        if sb:
            b = max(sb, key=lambda b: b["energy_share"])
            dominant.append(f"{_fmt(b['lo'])}-{_fmt(b['hi'])} Hz")
        sr = [g for g in regimes if g["channel"] == c and g["significant"]
              and (g["concentration"] or 0.0) > 1.0]
        if sr:
            g = max(sr, key=lambda g: g["concentration"])
            dominant.append(g["label"] if g["variable"] == "reversal" else f"at {g['label']}")
    return {"config": config, "channels": channels, "bands": bands, "regimes": regimes,
            "windows": windows, "dominant": dominant, "significant": bool(sig_rows)}


def describe(where: dict) -> str:
    """One line: where the gap lies, or that the residual is within the noise floor."""
    dom = where.get("dominant") or []
    return "; ".join(dom) if dom else "the residual is within the noise floor"
