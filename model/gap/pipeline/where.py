"""Sim-to-real gap diagnosis, part "Where": where the residual of a baseline lies.

The residual r = y - y_sim of each measured channel is compared with a noise floor
(:func:`model.gap.pipeline.floor.noise_floor`) and split (:func:`where_splits`) by channel,
frequency band, operating regime (joint speed, velocity reversals, spring angle, input
level) and time window. :func:`describe` says in one line where the gap lies.

Every test here counts effective degrees of freedom, never one per sample: the channel and
regime tests take the residual energy's from the floor's spectrum (the equivalent dof
2 T (int S)^2 / int S^2 of a Gaussian record with the floor's PSD, at most the floor's own
``energy_dof``, which adds the narrow-band response parts' few), the band tests Welch's
(2 K per bin, adjacent Hann bins counted as half), and each adds the floor estimate's own
scatter. Each channel row also gives ``lr_dof``, the effective dof of a likelihood ratio
on that channel (:func:`model.gap.pipeline.noise.lr_dof`: 2 T int S / S at the residual's
excess, the batch-means count; at most the energy test's), the weight the held-out tests
of :mod:`model.gap.pipeline.matched` should give it. The bins about a mains line of the floor
(``lines_hz``) are left out of the band
tests: a line at mains frequency is floor, never a gap.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from ...core.configs import CHANNEL_LABELS, INPUTS, MEASURED
from ...core.params import default_params
from .floor import welch
from .noise import line_mask, lr_dof

__all__ = ["BAND_EDGES", "describe", "where_splits"]

BAND_EDGES = (0.0, 0.1, 0.3, 0.6, 1.0, 1.6, 2.5, 5.0, 20.0, 100.0)  # Hz, then Nyquist
SPEED_EDGES = (0.0, 0.05, 0.3, 1.0, np.inf)  # rad/s
THETA_MAG_EDGES = (0.0, 10.0, 25.0, 45.0, np.inf)  # deg
REVERSAL_S = 0.1
P_BAND = 1e-3  # band test level
DOF_CAP = 1000.0  # bins and segments are not independent, nor is the floor exactly known
_HANN_BINS = 2.0  # contiguous Hann bins carry about half the naive 2 K n_bins dof
LINE_EXCLUDE_HZ = 0.5  # Hz either side of a floor's mains line left out of the band tests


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

    Returns f, residual PSD, floor PSD, variance of the floor PSD estimate, segments and
    the bins of the floors' mains lines (:data:`LINE_EXCLUDE_HZ` about each).
    """
    f = None
    acc_r = acc_f = acc_v = 0.0
    k_tot = 0
    lines: set = set()
    for k in keys:
        lines.update(floors[k][c].get("lines_hz") or ())
        f_k, p_k, n_seg = welch(res[k][c], dt)
        f = f_k if f is None else f
        fl = floors[k][c]
        flo = np.interp(f, fl["psd_f"], fl["psd"])
        dof = np.interp(f, fl["psd_f"], np.asarray(fl.get("dof", np.full(f.size, 1e9))))
        acc_r = acc_r + n_seg * np.interp(f, f_k, p_k)
        acc_f = acc_f + n_seg * flo
        acc_v = acc_v + n_seg**2 * flo**2 * 2.0 / dof
        k_tot += n_seg
    df = float(f[1] - f[0]) if f.size > 1 else 0.0
    mask = line_mask(f, sorted(lines), max(LINE_EXCLUDE_HZ, 3.0 * df))
    return f, acc_r / k_tot, acc_f / k_tot, acc_v / k_tot**2, k_tot, mask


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
    """1 + 5 sigma of the variance ratio under the floor: the residual's effective dof
    n_eff = duration * min(10, 2 * bandwidth), the equivalent dof 2 T (int S)^2 / int S^2 of
    a record with the floor's spectrum S (``bandwidth``: :func:`_bandwidth`; one per sample
    only for white noise, and never more than ten a second), at most the floor's
    ``energy_dof`` (a narrow-band residual has fewer than its Welch bandwidth suggests),
    plus the floor estimate's own scatter."""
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


@dataclass(frozen=True)
class _ChannelPool:
    """One channel's squared residual and floor variance, sample by sample over the trials,
    with what the significance threshold of a subset of the samples needs."""

    channel: str
    r2: np.ndarray  # squared residual
    fv: np.ndarray  # the floor's variance at each sample
    total: float  # sum of r2
    dt: float  # s
    bandwidth: float  # effective bandwidth of the floor, Hz
    floor_dof: float  # dof of the floor energy

    def bin(self, var, lo, hi, label, mask) -> dict:
        """The regime row of the samples in ``mask`` (``var`` between ``lo`` and ``hi``)."""
        return _bin_stats(self.channel, var, lo, hi, label, mask, self.r2, self.fv,
                          self.total, self.dt, self.bandwidth, self.floor_dof)


def where_splits(config, trials, sims, floors, *, role_of, params=None) -> dict:
    """Split the residual by channel, band, regime and window against the floors.

    ``trials``, ``sims``, ``floors``: by trial name; ``role_of``: name -> ``train`` or
    ``validation``. ``params`` (optional, the baseline ParamSet) gives N_2 and theta_s of
    the spring angle theta_mag = N_2 theta_rel - theta_s; without it the configuration's
    defaults are used. Returns the JSON-ready ``where`` entry of the gap report.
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
        channels += _channel_rows(trials, res, floors, ks, chans, role, dt)
    bands, regimes, windows = [], [], []
    nyq = 0.5 / dt
    edges = [e for e in BAND_EDGES if e < nyq] + [nyq]
    for c in chans:
        kc = [k for k in names if c in res[k]]
        f, p_r, p_f, v_f, k_tot, lines = _pool(res, floors, kc, c, dt)
        bw, nu_f = _bandwidth(p_f, v_f, f[1]), _floor_dof(p_f, v_f)
        bands += _band_rows(c, edges, f, p_r, p_f, v_f, k_tot, lines)
        regimes += _regime_rows(config, c, kc, trials, sims, res, floors, params, dt, bw, nu_f)
        windows += _window_rows(c, kc, trials, res, floors, dt)
    primary = "validation" if "validation" in roles else "train"
    sig_rows = [row for row in channels if row["role"] == primary and row["significant"]]
    return {"config": config, "channels": channels, "bands": bands, "regimes": regimes,
            "windows": windows, "dominant": _dominant(sig_rows, bands, regimes),
            "significant": bool(sig_rows)}


#: points of the compact spectra a channel row carries (log-spaced to Nyquist)
SPECTRUM_POINTS = 48


def floor_summary(floors: list[dict], f, p_floor, p_resid) -> dict:
    """What a channel row says of its floor: the method(s) and whether the noise was
    stated or estimated (over the trials pooled), the noise's shape and mains lines, and
    the floor's and the residual's spectra on :data:`SPECTRUM_POINTS` log-spaced bins
    (Hz, unit^2/Hz; each the mean of the pooled PSD over the bin) for plotting."""
    def joined(key):
        vals = sorted({str(fl[key]) for fl in floors if fl.get(key) is not None})
        return "+".join(vals) if vals else None

    f = np.asarray(f, dtype=float)
    ok = f > 0
    out = {"floor_method": joined("method"), "floor_source": joined("source"),
           "noise_shape": joined("noise_method"),
           "mains_lines_hz": sorted({float(x) for fl in floors for x in fl.get("lines_hz") or []})}
    if ok.sum() >= 2:
        edges = np.geomspace(f[ok][0], f[ok][-1] * (1 + 1e-9), SPECTRUM_POINTS + 1)
        idx = np.digitize(f[ok], edges) - 1
        pts = [i for i in range(SPECTRUM_POINTS) if np.any(idx == i)]
        mean = lambda p: [float(np.mean(np.asarray(p)[ok][idx == i])) for i in pts]  # noqa: E731
        out["spectrum"] = {"f_hz": [float(np.sqrt(edges[i] * edges[i + 1])) for i in pts],
                           "floor_psd": mean(p_floor), "residual_psd": mean(p_resid)}
    return out


def _channel_rows(trials, res, floors, ks, chans, role, dt) -> list[dict]:
    """Per channel, over the trials ``ks`` (of ``role``): residual RMS against the floor's,
    the significance threshold of their ratio, and the channel's share of the residual
    energy (each channel relative to its signal)."""
    rows, norm = [], {}
    for c in chans:
        kc = [k for k in ks if c in res[k]]
        if not kc:
            continue
        nn = sum(res[k][c].size for k in kc)
        mse = sum(float(np.sum(res[k][c] ** 2)) for k in kc) / nn
        msy = sum(float(np.sum(trials[k].get(c) ** 2)) for k in kc) / nn
        fv = sum(floors[k][c]["variance"] * res[k][c].size for k in kc) / nn
        f, p_r, p_f, v_f, _, _ = _pool(res, floors, kc, c, dt)
        ratio = _ratio(mse, fv)
        thr = _threshold(nn * dt, _bandwidth(p_f, v_f, f[1]), _floor_dof(p_f, v_f),
                         _energy_dof(floors, kc, c, {k: res[k][c].size for k in kc}))
        # a likelihood ratio's dof: the residual's excess over the floor is where a model
        # difference lies; no more than the energy test's own (floor scatter, start part)
        nu_lr = min(lr_dof(f, p_f, nn * dt, weight=p_r - p_f),
                    50.0 / (thr - 1.0) ** 2 if thr > 1.0 else math.inf, float(nn))
        norm[c] = mse / msy if msy > 0 else 0.0
        rows.append({"channel": c, "role": role, "rms": _num(np.sqrt(mse)),
                     "floor_rms": _num(np.sqrt(fv)), "ratio_to_floor": ratio,
                     "threshold": _num(thr), "lr_dof": _num(nu_lr),
                     "significant": bool(ratio is not None and ratio > thr),
                     **floor_summary([floors[k][c] for k in kc], f, p_f, p_r)})
    tot = sum(norm.values())
    for row in rows:
        row["energy_share"] = norm[row["channel"]] / tot if tot > 0 else 0.0
    return rows


def _band_rows(c, edges, f, p_r, p_f, v_f, k_tot, lines=None) -> list[dict]:
    """Channel ``c``'s residual energy per frequency band (Hz) against the floor's, with
    an F test of their ratio at level ``P_BAND`` on Welch's dof (2 K a bin, adjacent Hann
    bins as half); the bins about a mains line (``lines``, a mask) are left out of the
    test, so a line is never a gap (the energy share counts every bin)."""
    rows = []
    total = float(np.sum(p_r))
    off = np.ones(f.size, bool) if lines is None else ~np.asarray(lines, bool)
    for j, (lo, hi) in enumerate(itertools.pairwise(edges)):
        band = (f >= lo) & ((f < hi) if j < len(edges) - 2 else (f <= hi))
        sel = band & off
        excess = _ratio(float(p_r[sel].sum()), float(p_f[sel].sum()))
        dof_r = min(DOF_CAP, max(2.0 * k_tot, 2.0 * k_tot * sel.sum() / _HANN_BINS))
        dof_f = min(DOF_CAP, _floor_dof(p_f, v_f, sel)) if sel.any() else DOF_CAP
        sig = bool(excess is not None and sel.any()
                   and stats.f.sf(excess, dof_r, dof_f) < P_BAND)
        rows.append({"channel": c, "lo": float(lo), "hi": float(hi),
                     "energy_share": float(p_r[band].sum()) / total if total > 0 else 0.0,
                     "excess": excess, "significant": sig})
    return rows


def _regime_rows(config, c, kc, trials, sims, res, floors, params, dt, bw, nu_f) -> list[dict]:
    """Channel ``c``'s residual pooled over the trials ``kc`` and split by operating
    regime: speed of its joint, near a velocity reversal, spring angle (pendulum, system)
    and input level."""
    cat = np.concatenate
    joint = "swing" if c.endswith("_swing") else "rel"
    wname = f"omega_{joint}"
    r2 = cat([res[k][c] ** 2 for k in kc])
    fv = cat([np.full(res[k][c].size, floors[k][c]["variance"]) for k in kc])
    w = [trials[k].get(wname) if trials[k].has(wname) else sims[k].channel(wname)
         for k in kc]
    pool = _ChannelPool(c, r2, fv, float(r2.sum()), dt, bw, nu_f)
    speed = np.abs(cat(w))
    rows = [pool.bin(f"|{wname}|", lo, hi, _range_label(f"|{wname}|", lo, hi, "rad/s"),
                     (speed >= lo) & (speed < hi))
            for lo, hi in itertools.pairwise(SPEED_EDGES)]
    rows.append(pool.bin("reversal", 0.0, REVERSAL_S,
                         f"within {REVERSAL_S:g} s of a {wname} reversal",
                         cat([_reversal_mask(wk, dt) for wk in w])))
    if config in ("pendulum", "system"):
        rows += _spring_angle_rows(pool, config, trials, kc, params)
    for u in INPUTS[config]:
        rows += _input_rows(pool, u, trials, kc)
    return rows


def _spring_angle_rows(pool: _ChannelPool, config, trials, kc, params) -> list[dict]:
    """Regime rows by the spring angle |theta_mag| = |N_2 theta_rel - theta_s| (deg)."""
    params = params or default_params(config)
    n_2, theta_s = params["N_2"], params["theta_s"]
    thm = np.rad2deg(np.abs(np.concatenate([n_2 * trials[k].get("theta_rel") - theta_s
                                            for k in kc])))
    return [pool.bin("|theta_mag|", lo, hi, _range_label("|theta_mag|", lo, hi, "deg"),
                     (thm >= lo) & (thm < hi))
            for lo, hi in itertools.pairwise(THETA_MAG_EDGES)]


def _input_rows(pool: _ChannelPool, u, trials, kc) -> list[dict]:
    """Regime rows by the level of input ``u`` (N m): its 0-50, 50-90, 90-100 percentiles."""
    tau = np.abs(np.concatenate([trials[k].get(u) for k in kc]))
    qs = np.percentile(tau, [0, 50, 90, 100])
    rows = []
    for j, ((lo, hi), pct) in enumerate(zip(itertools.pairwise(qs), ("0-50", "50-90",
                                                                      "90-100"))):
        mask = (tau >= lo) & ((tau < hi) if j < 2 else (tau <= hi))
        label = f"|{u}| {lo:.3g}-{hi:.3g} N m ({pct} percentile)"
        rows.append(pool.bin(f"|{u}|", lo, hi, label, mask))
    return rows


def _window_rows(c, kc, trials, res, floors, dt) -> list[dict]:
    """Channel ``c``'s residual energy in ten equal time windows of each trial."""
    rows = []
    for k in kc:
        r = res[k][c]
        tk, fvk, tot_k = trials[k].t, floors[k][c]["variance"], float(np.sum(r**2))
        for idx in np.array_split(np.arange(r.size), 10):
            e = float(np.sum(r[idx] ** 2))
            rows.append({"trial": k, "channel": c, "t0": float(tk[idx[0]]),
                         "t1": float(tk[idx[-1]] + dt),
                         "energy_share": e / tot_k if tot_k > 0 else 0.0,
                         "excess": _ratio(e / idx.size, fvk)})
    return rows


def _dominant(sig_rows, bands, regimes) -> list[str]:
    """Where the gap lies, in words: the significant channel with the largest share of
    the residual, its strongest significant band and its most concentrated regime."""
    if not sig_rows:
        return []
    c = max(sig_rows, key=lambda row: row["energy_share"])["channel"]
    dominant = [f"{CHANNEL_LABELS[c]} ({c})"]
    sb = [b for b in bands if b["channel"] == c and b["significant"]]
    if sb:
        b = max(sb, key=lambda b: b["energy_share"])
        dominant.append(f"{_fmt(b['lo'])}-{_fmt(b['hi'])} Hz")
    sr = [g for g in regimes if g["channel"] == c and g["significant"]
          and (g["concentration"] or 0.0) > 1.0]
    if sr:
        g = max(sr, key=lambda g: g["concentration"])
        dominant.append(g["label"] if g["variable"] == "reversal" else f"at {g['label']}")
    return dominant


def describe(where: dict) -> str:
    """One line: where the gap lies, or that the residual is within the noise floor."""
    dom = where.get("dominant") or []
    return "; ".join(dom) if dom else "the residual is within the noise floor"
