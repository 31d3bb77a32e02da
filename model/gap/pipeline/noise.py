"""The noise spectrum of one trial column, over the whole band, from the data (or stated).

A column's noise is seen directly only where the rig's motion has no energy: above the
excitation band (the protocol's signals stop at 2.5 Hz) and below Nyquist. There, in
``FIT_BAND`` (20-400 Hz at 1 kHz; 0.4-0.8 Nyquist at lower rates), :func:`estimate` fits a
low-order shape to the column's Welch spectrum (1 s segments) by Whittle's likelihood and
extrapolates that shape over the whole band; it never reads the level there as white and
carries it flat to DC unless the data say the noise is white:

- ``white``: a constant level;
- ``white + power law``: w + a (f_ref^2 / (f^2 + f_k^2))^(alpha/2), a 1/f^alpha part with a
  knee f_k (an AR(1) noise: alpha = 2 and its corner; a 1/f transducer: f_k below the
  band, held flat below 1 / duration so the part stays finite). Only an input (torque)
  column's may rise below the band: a measured output's knee is at least half the band's
  lower edge, since what rises there in a residual is the rig's motion (a model error,
  the response to the inputs' noise) more likely than its sensor;
- ``filtered derivative`` (velocity columns only): w + s D(f), D = (2 sin(pi f dt) / dt)^2
  / (1 + (tan(pi f dt) / tan(pi f_c dt))^2), the spectrum of a drive's derivative of a quantised
  encoder through a
  first-order low-pass: it rises with f and rolls off at the cutoff.

An input (torque) column is fitted from just above its excitation instead
(:func:`input_band`), its power law no steeper than 1/f^2 (:data:`TORQUE_ALPHA_MAX`), and
where its knee lies under the band the pure power law the band cannot reject is kept as its
``upper`` end. Above the fit band's top the broadband part is the column's observed
spectrum (a sensor chain's roll-off near Nyquist no shape here has). A stated encoder
resolution is the least noise its columns have (:func:`_at_least`).

A coloured shape replaces ``white`` only when a likelihood-ratio test against white rejects
it at ``P_COLOUR`` (the statistic halved for the correlation of adjacent Hann bins). Mains
hum is a set of spectral lines, not broadband noise: the bins within ``LINE_HALF_HZ`` of
every harmonic of 50 and 60 Hz (or of the stated ``mains_hz``) are left out of the fit,
and each harmonic whose excess over the fitted shape is ``LINE_Z`` sigma (and a
``LINE_SHARE`` of the shape's power about it) is kept as a line of that power. The fitted
parameters' covariance (the Whittle information) gives the
relative uncertainty of the shape at any frequency (:meth:`NoiseSpectrum.log_sd`), which
grows where the shape is extrapolated.

Stated sensors (:class:`model.data.trials.Sensors`) are used as given: an angle column's
encoder counts give its quantisation floor q^2 / 12, a velocity column's derivative cutoff
fixes the filter (with the encoder counts, or a stated noise sd, its level too), a stated
``noise_<column>`` sd with an optional 1/f corner f_c is w (1 + f_c / f), w = 2 sd^2 dt
(the sd is the white part's RMS over the whole band); what is not stated is estimated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import ndimage, optimize, signal, stats

__all__ = ["NoiseSpectrum", "estimate", "welch", "equivalent_dof", "lr_dof", "FIT_BAND",
           "COLUMN_BAND", "MAINS", "input_band",
           "P_COLOUR", "LINE_HALF_HZ", "line_mask"]

FIT_BAND = (20.0, 400.0)  # Hz, where a column's noise is seen directly
INPUT_EDGE = (3.0, 20.0)  # Hz, the range of an input column's fit band's lower edge
INPUT_SEG_S = 4.0  # s, Welch segments of an input column's fit (0.25 Hz bins)
EXCITATION_GAP_HZ = 1.0  # and its fit band starts this far above the excitation's top
COLUMN_BAND = (50.0, 400.0)  # Hz, the same for a measured output's raw column (not a residual)
FIT_SEG_S = 1.0  # s, Welch segments of the fit: 1 Hz bins, many averages
MAINS = (50.0, 60.0)  # Hz, the mains frequencies looked for when none is stated
LINE_HALF_HZ = 2.5  # Hz either side of a mains harmonic left out of the broadband fit
LINE_Z = 5.0  # a harmonic is a line when its excess over the shape is this many sigma
LINE_SHARE = 0.2  # and at least this share of the shape's power about it
P_COLOUR = 1e-3  # level of the test against white
HANN_BINS = 2.0  # adjacent Hann bins are correlated: about half the naive information
ALPHA_RANGE = (0.3, 4.0)
TORQUE_ALPHA_MAX = 2.0  # a torque column's steepest power law (:func:`_alpha_max`)


def welch(x, dt, seg_s=20.0):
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


def welch_dof(k: int) -> float:
    """Degrees of freedom of one bin of a 50 %-overlap Hann Welch estimate of k segments."""
    return 2.0 * k / (1.0 + 2.0 * 0.167**2) if k > 1 else 2.0


def equivalent_dof(f, psd, duration: float) -> float:
    """The equivalent degrees of freedom of the energy of a Gaussian record of this
    one-sided spectrum over ``duration`` s: 2 T (int S df)^2 / int S^2 df (Welch's
    bandwidth argument; white noise over 0-Nyquist gives one per sample, a narrow band
    of width B gives about 2 B T)."""
    f, psd = np.asarray(f, float), np.maximum(np.asarray(psd, float), 0.0)
    s1, s2 = float(np.trapezoid(psd, f)), float(np.trapezoid(psd**2, f))
    return 2.0 * duration * s1**2 / s2 if s2 > 0 else math.inf


def lr_dof(f, psd, duration: float, weight=None) -> float:
    """The effective dof of a likelihood ratio's noise term (a residual difference that
    lies where ``weight`` has its energy, against noise of this one-sided spectrum):
    2 T int S df / S_w,
    S_w the spectrum's ``weight``-weighted mean (``weight`` None: S itself). White noise
    gives one per sample; an AR(1) of coefficient rho, against a difference at low
    frequency, n (1 - rho) / (1 + rho), the batch-means count."""
    f, psd = np.asarray(f, float), np.maximum(np.asarray(psd, float), 0.0)
    w = psd if weight is None else np.maximum(np.asarray(weight, float), 0.0)
    if float(np.sum(w)) <= 0:
        w = psd
    s_w = float(np.sum(w * psd) / np.sum(w)) if np.sum(w) > 0 else 0.0
    return 2.0 * duration * float(np.trapezoid(psd, f)) / s_w if s_w > 0 else math.inf


def line_mask(f, lines_hz, half_hz: float) -> np.ndarray:
    """Bins of ``f`` within ``half_hz`` of any of ``lines_hz``."""
    f = np.asarray(f, float)
    mask = np.zeros(f.size, bool)
    for fl in lines_hz:
        mask |= np.abs(f - fl) <= half_hz
    return mask


def _deriv_shape(f, dt, fc):
    """(2 sin(pi f dt) / dt)^2 through a first-order digital low-pass of cutoff fc (the
    bilinear form; the analog 1 / (1 + (f / fc)^2) well below Nyquist)."""
    f = np.asarray(f, float)
    tc = math.tan(math.pi * min(max(fc, 1e-6), 0.4999 / dt) * dt)
    return (2.0 * np.sin(np.pi * f * dt) / dt) ** 2 / (1.0 + (np.tan(np.pi * f * dt) / tc) ** 2)


@dataclass(frozen=True)
class NoiseSpectrum:
    """A column's noise spectrum over the whole band (module docstring): a broadband
    shape plus spectral lines, with where each part came from."""

    column: str
    dt: float
    duration: float
    white: float = 0.0  # one-sided PSD level of the white part, unit^2/Hz
    power: tuple | None = None  # (a at f_ref, f_knee, alpha)
    deriv: tuple | None = None  # (s, f_c): s D(f) of the module docstring
    f_ref: float = FIT_BAND[0]
    lines: tuple = ()  # ((f Hz, power unit^2), ...)
    mains_hz: float | None = None
    source: str = "estimated"  # stated | estimated
    method: str = "white"
    stated: tuple = ()  # the metadata keys used
    p_white: float | None = None  # p-value of the test against white (None: not tested)
    fk_min: float = 0.0  # the lowest knee a fit may take (module docstring)
    #: above the fit band, the column's observed spectrum: (from Hz, f, psd) or None
    tail: tuple | None = field(default=None, repr=False, compare=False)
    #: a torque column's highest shape the fit band cannot reject (a pure power law where
    #: the fitted knee lies below the band), or None (module docstring)
    upper: "NoiseSpectrum | None" = field(default=None, repr=False, compare=False)
    cov: np.ndarray | None = field(default=None, repr=False, compare=False)
    _names: tuple = field(default=(), repr=False, compare=False)  # free parameters of cov

    @property
    def f_low(self) -> float:
        """Below this (1 / duration) a power-law part is held flat."""
        return 1.0 / max(self.duration, 10.0 * self.dt)

    def broadband(self, f) -> np.ndarray:
        """The broadband one-sided PSD at ``f`` (Hz), lines left out."""
        f = np.abs(np.asarray(f, float))
        s = np.full(f.shape, float(self.white))
        if self.power is not None:
            a, fk, alpha = self.power
            fe = np.maximum(f, self.f_low)
            s = s + a * (self.f_ref**2 / (fe**2 + fk**2)) ** (0.5 * alpha)
        if self.deriv is not None:
            s_d, fc = self.deriv
            s = s + s_d * _deriv_shape(f, self.dt, fc)
        if self.tail is not None:
            f0, tf, tp = self.tail
            up = f > f0
            s[up] = np.interp(f[up], tf, tp)
        return s

    def psd_on(self, f) -> np.ndarray:
        """The PSD on the uniform grid ``f`` with each line's power in the bins about it
        (Hann-like weights 1/4, 1/2, 1/4), so that the PSD integrates to the variance."""
        f = np.asarray(f, float)
        p = self.broadband(f)
        if self.lines and f.size > 2:
            df = float(f[1] - f[0])
            for fl, pw in self.lines:
                j = int(round(fl / df))
                for dj, w in ((-1, 0.25), (0, 0.5), (1, 0.25)):
                    if 0 <= j + dj < f.size:
                        p[j + dj] += w * pw / df
        return p

    def _grid(self):
        return np.linspace(0.0, 0.5 / self.dt, 1 + max(2048, int(0.5 / self.dt / self.f_low)))

    def variance(self) -> float:
        """The noise variance per sample: the broadband PSD's integral to Nyquist plus the
        lines' power."""
        g = self._grid()
        return float(np.trapezoid(self.broadband(g), g)) + sum(p for _, p in self.lines)

    def sd(self) -> float:
        return math.sqrt(max(self.variance(), 0.0))

    def weighted_sd(self, w) -> float:
        """The sd of sum_k w_k x_k over consecutive samples of this noise (a start velocity's
        estimate, :mod:`model.data.starts`): sqrt(w' R w), R the autocovariance the spectrum
        gives, r(k) = int S(f) cos(2 pi f k dt) df plus each line's power times its cosine."""
        w = np.asarray(w, float)
        if w.size == 1:
            return abs(float(w[0])) * self.sd()
        g = self._grid()
        s = self.broadband(g)
        lag = np.arange(w.size)
        r = np.trapezoid(s[None, :] * np.cos(2 * np.pi * np.outer(lag, g) * self.dt), g, axis=1)
        for fl, pw in self.lines:
            r = r + pw * np.cos(2 * np.pi * fl * lag * self.dt)
        cov = r[np.abs(lag[:, None] - lag[None, :])]
        return math.sqrt(max(float(w @ cov @ w), 0.0))

    def dof(self, n: int) -> float:
        """Equivalent degrees of freedom of this noise's energy over n samples
        (:func:`equivalent_dof`; a line's energy over many of its cycles hardly varies, so
        it adds to the mean and not to the scatter)."""
        g = self._grid()
        s = self.broadband(g)
        t = n * self.dt
        s1 = float(np.trapezoid(s, g)) + sum(p for _, p in self.lines)
        s2 = float(np.trapezoid(s**2, g))
        return float(min(2.0 * t * s1**2 / s2, n)) if s2 > 0 else float(n)

    def dof_fraction(self, step: int, m: int, *, linear: bool = False) -> float:
        """Equivalent dof per sample of m samples taken every ``step`` samples of this
        noise: for their energy 1 / (1 + 2 sum_k (1 - k / m) rho(k step)^2), for a linear
        statistic (a likelihood ratio's noise term, ``linear``) the same with rho, not
        rho^2 (the batch-means count: (1 - rho) / (1 + rho) for an AR(1)); rho the
        broadband part's autocorrelation (1 for white noise, or for samples further apart
        than its correlation time)."""
        if m < 2:
            return 1.0
        n_fft = 1 << int(math.ceil(math.log2(2 * step * m)))
        f = np.fft.rfftfreq(n_fft, self.dt)
        r = np.fft.irfft(self.broadband(f), n_fft)
        if r[0] <= 0:
            return 1.0
        k = np.arange(1, m)
        rho = r[k * step] / r[0]
        tail = np.sum((1.0 - k / m) * (rho if linear else rho**2))
        return float(min(1.0, 1.0 / max(1.0 + 2.0 * tail, 1.0 / m)))

    def log_sd(self, f) -> np.ndarray:
        """Relative standard deviation of the broadband PSD at ``f`` from the fitted
        parameters' covariance (0 where nothing was fitted); grows off the fit band."""
        f = np.asarray(f, float)
        if self.cov is None or not self._names:
            return np.zeros(f.shape)
        theta = _pack(self, self._names)
        g = np.empty((len(self._names),) + f.shape)
        base = np.log(np.maximum(self.broadband(f), 1e-300))
        for i in range(len(self._names)):
            h = 1e-4 * max(1.0, abs(theta[i]))
            th = theta.copy()
            th[i] += h
            g[i] = (np.log(np.maximum(_unpack(self, self._names, th).broadband(f), 1e-300))
                    - base) / h
        var = np.einsum("i...,ij,j...->...", g, self.cov, g)
        return np.sqrt(np.clip(var, 0.0, 4.0))  # at most a factor e^2 per sigma

    def draw(self, n: int, rng) -> np.ndarray:
        """A Gaussian record of n samples with this spectrum (shaped white noise), plus
        each line as a sinusoid of its power and a random phase."""
        e = rng.standard_normal(n)
        f = np.fft.rfftfreq(n, self.dt)
        x = np.fft.irfft(np.fft.rfft(e) * np.sqrt(self.broadband(f) / (2.0 * self.dt)), n)
        if self.lines:
            t = np.arange(n) * self.dt
            for fl, pw in self.lines:
                x += math.sqrt(2.0 * pw) * np.cos(2 * np.pi * fl * t + rng.uniform(0, 2 * np.pi))
        return x

    def draws(self, shape, rng) -> np.ndarray:
        """Records of this noise, one a row of ``shape`` (rows, n): :meth:`draw` each, or
        for white noise plain normal draws (the stream a white floor has always used)."""
        rows, n = int(np.prod(shape[:-1])), int(shape[-1])
        if self.power is None and self.deriv is None and not self.lines:
            return rng.normal(0.0, self.sd(), tuple(shape))
        return np.stack([self.draw(n, rng) for _ in range(rows)]).reshape(shape)

    def to_dict(self) -> dict:
        """JSON form: source, method, the shape's parameters, lines, test p-value."""
        out = {"source": self.source, "method": self.method, "stated": list(self.stated),
               "white_psd": float(self.white), "sd": self.sd(),
               "lines": [{"f_hz": float(f), "power": float(p)} for f, p in self.lines],
               "mains_hz": self.mains_hz, "p_white": self.p_white}
        if self.power is not None:
            out["power_law"] = {"a": float(self.power[0]), "f_ref_hz": float(self.f_ref),
                                "f_knee_hz": float(self.power[1]),
                                "alpha": float(self.power[2])}
        if self.deriv is not None:
            out["derivative"] = {"s": float(self.deriv[0]), "cutoff_hz": float(self.deriv[1])}
        if self.tail is not None:
            out["observed_above_hz"] = float(self.tail[0])
        if self.upper is not None and self.upper.power is not None:
            a, fk, alpha = self.upper.power
            out["upper"] = {"method": self.upper.method, "sd": self.upper.sd(),
                            "power_law": {"a": float(a), "f_ref_hz": float(self.f_ref),
                                          "f_knee_hz": float(fk), "alpha": float(alpha)}}
        return out


# ---- parameters as an unconstrained vector -------------------------------------------------
def _pack(m: NoiseSpectrum, names) -> np.ndarray:
    vals = {"w": math.log(max(m.white, 1e-300))}
    if m.power is not None:
        vals.update(a=math.log(max(m.power[0], 1e-300)), fk=math.log(max(m.power[1], m.f_low)),
                    alpha=m.power[2])
    if m.deriv is not None:
        vals.update(s=math.log(max(m.deriv[0], 1e-300)), fc=math.log(max(m.deriv[1], 1e-3)))
    return np.array([vals[k] for k in names], float)


def _alpha_max(column: str) -> float:
    """The steepest power law a column's noise may take: a torque transducer's no steeper
    than a random walk's 1/f^2 (an AR(1) above its knee is exactly that; a steeper rise at
    the bottom of its fit band is what is left of the excitation there, and read as noise
    it extrapolated to floors 1e5 too high), an output's up to ``ALPHA_RANGE``'s end."""
    return TORQUE_ALPHA_MAX if column.startswith("tau") else ALPHA_RANGE[1]


def _unpack(m: NoiseSpectrum, names, theta) -> NoiseSpectrum:
    v = dict(zip(names, theta))
    kw: dict = {}
    if "w" in v:
        kw["white"] = math.exp(min(v["w"], 700.0))
    if m.power is not None:
        a, fk, alpha = m.power
        kw["power"] = (math.exp(min(v["a"], 700.0)) if "a" in v else a,
                       max(math.exp(min(v["fk"], 50.0)), m.fk_min) if "fk" in v else fk,
                       float(np.clip(v["alpha"], ALPHA_RANGE[0], _alpha_max(m.column)))
                       if "alpha" in v else alpha)
    if m.deriv is not None:
        s, fc = m.deriv
        kw["deriv"] = (math.exp(min(v["s"], 700.0)) if "s" in v else s,
                       max(math.exp(min(v["fc"], 50.0)), 1e-3) if "fc" in v else fc)
    return _replace(m, **kw)


def _replace(m: NoiseSpectrum, **kw) -> NoiseSpectrum:
    return replace(m, **kw)


# ---- the fit -------------------------------------------------------------------------------
class _Fit:
    """Whittle's likelihood of a shape on the fit bins: sum of log S + P / S, with a
    known part (the transmitted response, for a residual) added to the shape."""

    def __init__(self, f, p, known, nu):
        self.f, self.p, self.known, self.nu = f, p, known, nu

    def cost(self, m: NoiseSpectrum) -> float:
        s = m.broadband(self.f) + self.known
        if not np.all(np.isfinite(s)) or np.any(s <= 0):
            return 1e300
        return float(np.sum(np.log(s) + self.p / s))

    def fit(self, m: NoiseSpectrum, names, starts) -> tuple[NoiseSpectrum, float]:
        best, best_c = m, self.cost(m)
        for th0 in starts:
            r = optimize.minimize(lambda th: self.cost(_unpack(m, names, th)), th0,
                                  method="Nelder-Mead",
                                  options={"xatol": 1e-4, "fatol": 1e-7, "maxiter": 2000})
            cand = _unpack(m, names, r.x)
            c = self.cost(cand)
            if c < best_c:
                best, best_c = cand, c
        return best, best_c

    def covariance(self, m: NoiseSpectrum, names) -> np.ndarray | None:
        """Inverse Whittle information (nu / 2 / HANN_BINS) sum dlogS dlogS^T."""
        if not names:
            return None
        theta = _pack(m, names)
        s0 = m.broadband(self.f) + self.known
        g = np.empty((len(names), self.f.size))
        for i in range(len(names)):
            h = 1e-4 * max(1.0, abs(theta[i]))
            th = theta.copy()
            th[i] += h
            g[i] = (_unpack(m, names, th).broadband(self.f) - m.broadband(self.f)) / h / s0
        info = 0.5 * self.nu / HANN_BINS * (g @ g.T)
        try:
            return np.linalg.pinv(info, rcond=1e-10)
        except np.linalg.LinAlgError:
            return None


def input_band(x, dt: float) -> tuple[float, float]:
    """The fit band of an input (torque) column: from just above its excitation to
    ``FIT_BAND``'s upper edge. Above its excitation a measured torque is its transducer's
    noise alone, so the fit starts there rather than at the outputs' edge (the rig's motion
    reaches higher in a residual), and a coloured noise's knee between the two (an AR(1)
    noise's) is seen instead of extrapolated over.

    The excitation's top is found by its roll-off, not its level: no sensor noise falls
    faster than 1/f^4 (``ALPHA_RANGE``), a band-limited excitation (and the window's leakage
    from it) does. On the column's spectrum (``INPUT_SEG_S`` segments, a 5-bin running
    median), the top is the highest frequency under ``FIT_BAND``'s lower edge where the
    spectrum falls faster than that (its log-log slope over +-2 bins) while standing at
    least twice the level it settles to at that edge; the band starts
    ``EXCITATION_GAP_HZ`` above it, within ``INPUT_EDGE``."""
    x = np.asarray(x, float)
    f, p, _ = welch(x - np.mean(x), dt, seg_s=min(INPUT_SEG_S, x.size * dt))
    ref = (f >= 0.5 * FIT_BAND[0]) & (f <= FIT_BAND[0])
    if ref.sum() < 4 or f.size < 8:
        return FIT_BAND
    level = float(np.median(p[ref]))
    lp = np.log(np.maximum(ndimage.median_filter(p, size=5, mode="nearest"), 1e-300))
    lf = np.log(np.maximum(f, f[1]))
    slope = np.full(f.size, 0.0)
    slope[2:-2] = (lp[4:] - lp[:-4]) / (lf[4:] - lf[:-4])
    steep = ((f > 0) & (f < FIT_BAND[0]) & (slope < -ALPHA_RANGE[1])
             & (lp > math.log(2.0 * level)))
    top = float(f[steep].max()) if steep.any() else 0.0
    return float(np.clip(top + EXCITATION_GAP_HZ, *INPUT_EDGE)), FIT_BAND[1]


def _bands(dt, band=FIT_BAND):
    nyq = 0.5 / dt
    return min(band[0], 0.4 * nyq), min(band[1], 0.8 * nyq)


def estimate(x, dt: float, *, column: str, sensors=None, known=None,
             band=FIT_BAND, seg_s: float = FIT_SEG_S) -> NoiseSpectrum:
    """The noise spectrum of ``x`` (a column, or a residual), sampled at ``dt``: stated
    from ``sensors`` (a :class:`model.data.trials.Sensors`) where they say it, else fitted
    in ``FIT_BAND`` (module docstring). ``known``: a callable f -> PSD of a part of ``x``
    already accounted for (the response to the inputs' noise, for a residual), added to
    the shape in the fit so that it is not read as the column's own noise. ``band``: the
    fit band (Hz; clipped to 0.4-0.8 Nyquist); a measured output's raw column, whose
    motion reaches further up than its residual's, is fitted higher (``COLUMN_BAND``)."""
    x = np.asarray(x, float)
    n = x.size
    f_all, p_all, k = welch(x - x.mean(), dt, seg_s=min(seg_s, n * dt))
    f1, f2 = _bands(dt, band)
    mains_stated = getattr(sensors, "mains_hz", None) if sensors is not None else None
    cands = (mains_stated,) if mains_stated else MAINS
    harmonics = [h * m for m in cands for h in range(1, int(0.5 / dt / m) + 1)]
    sel = (f_all >= f1) & (f_all <= f2) & ~line_mask(f_all, harmonics, LINE_HALF_HZ)
    if sel.sum() < 8:  # a record too short for its band: the upper half of its spectrum
        sel = f_all >= 0.5 * f_all[-1]
    f, p = f_all[sel], p_all[sel]
    kn = np.zeros(f.size) if known is None else np.maximum(np.asarray(known(f), float), 0.0)
    fit = _Fit(f, p, kn, welch_dof(k))
    base = NoiseSpectrum(column=column, dt=dt, duration=n * dt, f_ref=f1,
                         mains_hz=mains_stated)
    m = _stated(base, column, sensors, fit)
    if m is None:
        m = _fitted(base, column, fit)
    m = _with_tail(_with_lines(m, f_all, p_all, k, cands, mains_stated, f2), f_all, p_all,
                   f2, harmonics)
    if m.upper is not None:
        m = replace(m, upper=replace(m.upper, lines=m.lines, tail=m.tail,
                                     method=m.method + " (upper end)"))
    return m


def _with_tail(m: NoiseSpectrum, f, p, f2: float, harmonics) -> NoiseSpectrum:
    """``m`` with its broadband part above the fit band's upper edge ``f2`` read from the
    column's spectrum ``p`` (mains harmonics' bins bridged): up there, near Nyquist, the
    spectrum is the sensor chain's roll-off (a drive filter's discretisation, an
    anti-alias filter), which no shape here models and in which the rig has no motion,
    so what is seen is the noise."""
    up = f >= f2
    if up.sum() < 4:
        return m
    keep = up & ~line_mask(f, harmonics, LINE_HALF_HZ)
    if keep.sum() < 2:
        return m
    tf = f[up]
    return replace(m, tail=(float(f2), tf, np.interp(tf, f[keep], p[keep])))


def _stated(base: NoiseSpectrum, column, sensors, fit: _Fit) -> NoiseSpectrum | None:
    """The spectrum as the metadata states it (free levels fitted), or None."""
    if not sensors:
        return None
    dt = base.dt
    noise = sensors.noise.get(column)
    q = sensors.quantum(column)
    vel = sensors.velocity_of(column) if column.startswith("omega") else None
    keys = []
    if column.startswith("omega") and vel is not None:
        joint = "swing" if column.endswith("swing") else "pendulum"
        keys.append(f"velocity_{joint}")
        kind, fc = vel
        if kind == "derivative":
            m = _replace(base, white=0.0, deriv=(1.0, fc), method="filtered derivative")
            if noise is not None:  # the column's noise RMS fixes the filtered level
                keys.append(f"noise_{column}")
                unit = m.variance()
                return _replace(m, deriv=(noise[0] ** 2 / unit, fc), source="stated",
                                stated=tuple(keys))
            if q is not None:  # the derivative of the encoder's quantisation noise, or more
                keys.append(f"encoder_counts_{joint}")
                m = _replace(m, deriv=(2.0 * q * q / 12.0 * dt, fc), source="stated",
                             stated=tuple(keys))
                return _at_least(m, fit, "s")
            w0 = max(float(np.median(fit.p)), 1e-300)
            d0 = float(np.median(_deriv_shape(fit.f, dt, fc)))
            m, _ = fit.fit(_replace(m, white=1e-6 * w0, deriv=(w0 / d0, fc)), ("w", "s"),
                           [np.log([1e-6 * w0, w0 / d0]), np.log([0.3 * w0, 0.7 * w0 / d0])])
            return _replace(m, stated=tuple(keys), cov=fit.covariance(m, ("w", "s")),
                            _names=("w", "s"))
        if noise is None:  # a tachometer: white, level from the data
            w = max(float(np.mean(np.maximum(fit.p - fit.known, 0.0))), 1e-300)
            m, _ = fit.fit(_replace(base, white=w), ("w",), [np.log([w])])
            return _replace(m, method="white", stated=tuple(keys))
    if noise is not None:
        sd, corner = noise
        keys.append(f"noise_{column}")
        w = 2.0 * sd * sd * dt
        power = None
        if corner is not None:
            keys.append(f"noise_{column}_corner_hz")
            power = (w * corner / base.f_ref, 0.0, 1.0)
        return _replace(base, white=w, power=power, source="stated", stated=tuple(keys),
                        method="white" if power is None else "white + 1/f")
    if column.startswith("theta") and q is not None:
        joint = "swing" if column.endswith("swing") else "pendulum"
        return _at_least(_replace(base, white=2.0 * q * q / 12.0 * dt, source="stated",
                                  method="quantisation", stated=(f"encoder_counts_{joint}",)),
                         fit, "w")
    return None


def _at_least(m: NoiseSpectrum, fit: _Fit, name: str) -> NoiseSpectrum:
    """``m`` (an encoder's quantisation, the least noise its column can have), its level
    ``name`` raised to what the fit band shows when that is more (clock jitter moves every
    sample by its error times the velocity, and a derivative turns that into the same
    differenced-white spectrum as quantisation; electrical noise adds to it): the stated
    resolution is a bound, not a claim that nothing else is there."""
    q_level = _pack(m, (name,))
    fitted, _ = fit.fit(m, (name,), [q_level])
    if _pack(fitted, (name,))[0] <= q_level[0]:
        return m
    return _replace(fitted, method=m.method + ", above quantisation",
                    cov=fit.covariance(fitted, (name,)), _names=(name,))


def _fitted(base: NoiseSpectrum, column, fit: _Fit) -> NoiseSpectrum:
    """White, or the coloured shape the test against white prefers (module docstring)."""
    dt = base.dt
    w0 = max(float(np.mean(np.maximum(fit.p - fit.known, 0.0))), 1e-300)
    white, c_w = fit.fit(_replace(base, white=w0), ("w",), [np.log([w0])])
    white = _replace(white, cov=fit.covariance(white, ("w",)), _names=("w",))
    scale = fit.nu / HANN_BINS  # -2 log L per unit of the Whittle cost
    best, best_aic, p_best = white, 0.0, None
    f1 = base.f_ref
    cands = []
    # a measured output's own noise may fall above a knee but does not rise below the band:
    # what rises there is the rig's motion (a model error's residual, the response to the
    # inputs' noise) more likely than its sensor; a transducer's may (1/f)
    fk_min = 0.0 if column.startswith("tau") else 0.5 * f1
    knees = ((1.0, base.f_low), (2.0, base.f_low)) if fk_min == 0.0 else ((1.0, f1), (2.0, f1))
    starts = [np.array([np.log(0.5 * w0), np.log(0.5 * w0), np.log(fk), al])
              for al, fk in (*knees, (2.0, 2.0 * f1), (3.0, 5.0 * f1))]
    pw, c = fit.fit(_replace(base, white=0.5 * w0, power=(0.5 * w0, max(base.f_low, fk_min), 1.0),
                             method="white + power law", fk_min=fk_min),
                    ("w", "a", "fk", "alpha"), starts)
    names: tuple[str, ...] = ("w", "a", "fk", "alpha")
    # below the band a knee and a pure power law (1/f^alpha down to 1 / duration) may fit
    # the band alike and differ by orders of magnitude there: the maximum-likelihood knee
    # (which nests the pure law) is the floor, and the pure law, when the band cannot
    # reject it, its ``upper`` end (which the diagnosis needs a gap to exceed before it
    # calls it unexplained); taking the higher as the floor buried every effect under an
    # AR(1) noise whose knee lay just under the band
    cands.append((pw, c, 3, names))
    if column.startswith("omega"):
        nyq = 0.5 / dt
        d_starts = []
        for fc in (0.15 * nyq, 0.6 * nyq):
            d0 = float(np.median(_deriv_shape(fit.f, dt, fc)))
            d_starts.append(np.array([np.log(0.05 * w0), np.log(w0 / d0), np.log(fc)]))
        dv, c = fit.fit(_replace(base, white=0.05 * w0, deriv=(1.0, 0.25 * nyq),
                                 method="filtered derivative"), ("w", "s", "fc"), d_starts)
        cands.append((dv, c, 2, ("w", "s", "fc")))
    for i, (m, c, extra, names) in enumerate(cands):
        # no white part unless the data need one: below the band, a needless white level
        # would stand for the whole in-band floor of a shape that falls there
        rest = names[1:]
        m0, c0 = fit.fit(_replace(m, white=0.0), rest, [_pack(m, rest)])
        if scale * (c0 - c) < stats.chi2.isf(P_COLOUR, 1):
            cands[i] = m, c, extra, names = m0, c0, extra, rest
        stat = max(0.0, scale * (c_w - c))
        p = float(stats.chi2.sf(stat, extra))
        aic = stat - 2.0 * extra
        p_best = p if p_best is None else min(p_best, p)
        if p < P_COLOUR and aic > best_aic:
            best, best_aic = _replace(m, cov=fit.covariance(m, names), _names=names), aic
    best = _replace(best, p_white=p_best)
    if fk_min == 0.0 and best.power is not None:
        best = _replace(best, upper=_pure_law(best, fit, scale, base.f_low))
    return best


def _pure_law(m: NoiseSpectrum, fit: _Fit, scale: float, f_low: float) -> NoiseSpectrum | None:
    """The pure power law (its knee at 1 / duration) refitted from ``m`` when the fit band
    does not reject it against ``m`` at ``P_COLOUR``, else None: a knee below the band and
    no knee fit the band alike and differ by orders of magnitude under it."""
    assert m.power is not None
    names = ("w", "a", "alpha") if m.white > 0 else ("a", "alpha")
    start = _replace(m, power=(m.power[0], f_low, m.power[2]))
    c_m = fit.cost(m)
    pure, c_p = fit.fit(start, names, [_pack(start, names)])
    if scale * (c_p - c_m) >= stats.chi2.isf(P_COLOUR, 1) or pure.power is None:
        return None
    return _replace(pure, cov=fit.covariance(pure, names), _names=names)


def _line_bins(f, fl: float):
    """(the bins of a line at ``fl`` Hz, the bins just beside them) on a 1 Hz Welch grid."""
    dist = np.abs(f - fl)
    return dist <= LINE_HALF_HZ - 1.0, (dist > LINE_HALF_HZ - 1.0) & (dist <= LINE_HALF_HZ)


def _with_lines(m: NoiseSpectrum, f, p, k, cands, stated, f2) -> NoiseSpectrum:
    """``m`` with the mains lines the spectrum ``p`` shows over its broadband shape."""
    nu = welch_dof(k)
    df = float(f[1] - f[0])
    nyq = float(f[-1])
    found: dict[float, list[tuple[float, float]]] = {}
    for mains in cands:
        lines: list[tuple[float, float]] = []
        for h in range(1, int(0.95 * nyq / mains) + 1):
            sel, outer = _line_bins(f, h * mains)
            if not sel.any() or not outer.any():
                continue
            # the shape, scaled to the bins just beside the harmonic (robust to its misfit)
            s = m.broadband(f[sel]) * float(np.mean(p[outer]) / np.mean(m.broadband(f[outer])))
            excess = float(np.sum(p[sel] - s))
            sigma = float(np.sqrt(np.sum(s**2) * 2.0 * HANN_BINS / nu))
            if sigma > 0 and excess > max(LINE_Z * sigma, LINE_SHARE * float(np.sum(s))):
                lines.append((float(h * mains), excess * df))
        found[mains] = lines
    if not stated:
        mains = max(found, key=lambda k_: sum(pw for _, pw in found[k_]))
        if not found[mains]:
            return m
    else:
        mains = stated
    kept = tuple(found.get(mains, ()))
    method = m.method + (f" + mains lines ({mains:g} Hz)" if kept else "")
    return _replace(m, lines=kept, mains_hz=mains, method=method)


def line_powers(x, dt: float, lines_hz) -> list[float]:
    """The power of ``x`` at each of ``lines_hz`` over its spectrum just beside it (the
    excess of the 1 s Welch bins within ``LINE_HALF_HZ`` - 1 Hz over the level of the
    bins out to ``LINE_HALF_HZ``), 0 where there is none."""
    if not len(lines_hz):
        return []
    f, p, _ = welch(np.asarray(x, float) - np.mean(x), dt, seg_s=min(FIT_SEG_S, len(x) * dt))
    df = float(f[1] - f[0])
    out = []
    for fl in lines_hz:
        sel, outer = _line_bins(f, fl)
        if not sel.any() or not outer.any():
            out.append(0.0)
            continue
        out.append(max(0.0, float(np.sum(p[sel] - np.mean(p[outer]))) * df))
    return out
