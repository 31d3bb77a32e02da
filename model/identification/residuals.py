"""The residuals an identification minimises: segmented or full-length simulation.

A :class:`ResidualProblem` holds the training trials cut into segments (each started from
the measured state at its start; one segment per trial for a full-length stage), the
channel weights and the parameter scaling, and evaluates scaled residuals with the parallel
batch simulator, in chunks of about a second of work so that a cancel request is seen
quickly.

The Jacobian comes from the forward sensitivities of the compiled integrator
(:mod:`model.sim.sensitivity`: one augmented run per segment instead of one run per
parameter, the exact derivative of the residual the optimiser sees), or from one-sided
finite differences. ``jacobian="sensitivity"`` always takes the sensitivities, ``"fd"``
(the check path, ``--jacobian fd``) always the differences, and ``"auto"`` (the default)
the one its cost model (:data:`SENS_COST`) says is cheaper for the problem at hand: an
augmented run costs a fixed multiple of a plain run plus a little per column, so the
differences of a few parameters of the light 1-DOF swing (a plain swing step costs a
quarter of a pendulum's) are cheaper than any augmented run. Parameters without
sensitivities (:func:`model.sim.sensitivity.sensitivity_columns`) take differences in every
mode. The default is :data:`DEFAULT_JACOBIAN`, which the ``IPWEC_JACOBIAN`` environment
variable sets (worker processes inherit it).
"""

from __future__ import annotations

import copy

import math

import os

import numba
import numpy as np

from ..core.configs import MEASURED
from ..core.errors import ConfigError
from ..core.params import ParamSet
from ..sim.sensitivity import sensitivity_columns, simulate_sens_batch
from ..sim.simulate import simulate_batch
from ..data.starts import velocity_at, window_of
from ..data.trials import Trial
from ..runtime.cancel import check_cancel
from .options import IdentifyOptions

__all__ = ["ResidualProblem", "solve", "filtered_inputs", "default_weights", "JACOBIANS",
           "DEFAULT_JACOBIAN", "set_default_jacobian", "check_jacobian"]

#: how a Jacobian is computed: forward sensitivities or finite differences
JACOBIANS = ("auto", "sensitivity", "fd")

#: per configuration, an augmented (sensitivity) run's cost in plain runs of the same
#: samples: (fixed, per column), measured on identification problems of 3 x 300 s bench
#: trials at 1 kHz, segmented and full length (``python benchmarks/jacobian.py --kernel``
#: prints the ratios). On real trials a plain step is cheap (the friction's tanh saturates
#: and is skipped), so the augmented run's fixed part dominates.
SENS_COST = {"swing": (6.5, 0.05), "pendulum": (5.5, 0.05), "system": (4.5, 0.07)}


def _env_jacobian() -> str:
    """``IPWEC_JACOBIAN`` as set (checked where it is used, :func:`check_jacobian`, so that a
    bad value is a clear error of the command, not a failed import)."""
    return os.environ.get("IPWEC_JACOBIAN", "auto").strip() or "auto"


def check_jacobian(kind: str) -> str:
    """``kind`` if it is one of :data:`JACOBIANS`, else ConfigError naming where a default
    came from."""
    if kind not in JACOBIANS:
        where = " (IPWEC_JACOBIAN)" if kind == DEFAULT_JACOBIAN else ""
        raise ConfigError(f"jacobian{where} must be one of {', '.join(JACOBIANS)}, got "
                          f"{kind!r}")
    return kind


DEFAULT_JACOBIAN = _env_jacobian()


def set_default_jacobian(kind: str) -> None:
    """Set the Jacobian every later :class:`ResidualProblem` uses unless told otherwise, in
    this process and in the worker processes it starts (through ``IPWEC_JACOBIAN``)."""
    global DEFAULT_JACOBIAN
    if kind not in JACOBIANS:
        raise ConfigError(f"jacobian must be one of {', '.join(JACOBIANS)}, got {kind!r}")
    DEFAULT_JACOBIAN = kind
    os.environ["IPWEC_JACOBIAN"] = kind


def _segments(trial: Trial, config: str, seg_n: int, decim: int, channels):
    """(x0 rows, start indices) of the segments of one trial, measured states at starts."""
    n = trial.n
    starts = list(range(0, n - seg_n + 1, seg_n)) if seg_n < n else [0]
    x0 = []
    for s in starts:
        row = np.zeros(4)
        for j, ch in enumerate(("theta_swing", "theta_rel", "omega_swing", "omega_rel")):
            if trial.has(ch) and ch.startswith("omega"):  # its start window (data.starts)
                row[j] = velocity_at(trial.columns[ch], s, trial.dt, window_of(trial))
            elif trial.has(ch):
                row[j] = trial.columns[ch][s]
            elif ch.startswith("omega"):  # no velocity measured: difference the angle
                ang = "theta" + ch[5:]
                if trial.has(ang):
                    a = trial.columns[ang]
                    k = min(s + 1, n - 1)
                    row[j] = (a[k] - a[max(k - 1, 0)]) / trial.dt
        x0.append(row)
    return np.array(x0), starts


class ResidualProblem:
    """Scaled residuals of one stage (segmented or full length).

    ``free``: the parameters varied (in ``base``'s units, scaled by their start values);
    ``weights``: channel -> factor on its residual (1/RMS by default, :func:`default_weights`).
    ``segment_s``: segment length (s; None: one full-length run per trial), each segment
    started from the measured state at its start; ``decimate``: every k-th sample enters;
    ``regularisation``: weight of the rows pulling the scaled parameters to their start
    (0: none); ``stride``: every k-th segment is used; ``jacobian``: "auto", "sensitivity" or
    "fd" (default :data:`DEFAULT_JACOBIAN`). :meth:`from_options` takes these from an
    :class:`IdentifyOptions` (where their defaults live).
    """

    def __init__(self, config: str, base: ParamSet, free, trials, weights, *,
                 segment_s: float | None, decimate: int, regularisation: float = 0.0,
                 stride: int = 1, progress=None, cancel=None, label: str = "stage",
                 jacobian: str | None = None):
        self.jacobian = check_jacobian(DEFAULT_JACOBIAN if jacobian is None else jacobian)
        self.config = config
        self.base = base
        self.free = list(free)
        self.trials = trials
        self.reg = regularisation
        self.progress = progress
        self.cancel = cancel
        self.label = label
        self.simulations = 0
        self.evaluations = 0
        self.sens_fallbacks = 0  # Jacobians whose sensitivities overflowed (then: differences)
        self.channels = [c for c in MEASURED[config]]
        dt = trials[0].dt
        if any(abs(t.dt - dt) > 1e-9 * dt for t in trials):
            raise ConfigError("all trials of one identification need the same sample rate")
        self.dt = dt
        # one batch group per distinct segment length
        self.groups = []
        self.blocks = []  # residual block sizes, per trial and channel, in order
        for ti, tr in enumerate(trials):
            seg_n = tr.n if segment_s is None else max(int(round(segment_s / dt)), 10)
            seg_n = min(seg_n, tr.n)
            X0, starts = _segments(tr, config, seg_n, decimate, self.channels)
            X0, starts = X0[::stride], starts[::stride]
            ys, ws = [], []
            for ch in self.channels:
                if not tr.has(ch):
                    continue
                y = tr.columns[ch]
                ys.append((ch, np.stack([y[s:s + seg_n][::decimate] for s in starts])))
                self.blocks.append(ys[-1][1].size)
                ws.append(weights[ch])
            U_sw = np.stack([tr.get("tau_swing")[s:s + seg_n] for s in starts])
            U_gen = np.stack([tr.get("tau_gen")[s:s + seg_n] for s in starts])
            # t_frac of each segment's first sample and per sample, over its whole trial
            step = 1.0 / max(tr.n - 1, 1)
            TF = np.array([[s * step, step] for s in starts])
            self.groups.append({"trial": ti, "X0": X0, "U_sw": U_sw, "U_gen": U_gen,
                                "ys": ys, "ws": ws, "seg_n": seg_n, "TF": TF})
        self.decim = decimate
        self.n_runs = sum(g["X0"].shape[0] for g in self.groups)
        self._set_scaling()
        self.n_res = None
        self._last = None  # (z, residuals) of the last evaluation
        self._stacked = None  # the groups stacked by segment length (see _batches)

    def _set_scaling(self):
        """Parameters in units of their start magnitude (or half their bound width)."""
        base, free = self.base, self.free
        self.scale = np.array([abs(base[n]) if base[n] != 0 else
                               0.5 * (base.bound(n)[1] - base.bound(n)[0]) for n in free])
        self.scale[~np.isfinite(self.scale) | (self.scale == 0)] = 1.0
        self.z_init = np.array([base[n] for n in free]) / self.scale
        lo = np.array([base.bound(n)[0] for n in free]) / self.scale
        hi = np.array([base.bound(n)[1] for n in free]) / self.scale
        self.bounds = (lo, hi)

    @classmethod
    def from_options(cls, config: str, base: ParamSet, free, trials, weights,
                     options: IdentifyOptions, *, full_length: bool = False,
                     stride: int | None = None, decimate_factor: int = 1,
                     regularised: bool = True, progress=None, cancel=None,
                     label: str = "stage") -> "ResidualProblem":
        """The problem of one stage run with ``options``' settings: segments of
        ``options.segment_s`` (one full-length run per trial if ``full_length``), every
        ``options.decimate * decimate_factor``-th sample, ``options.regularisation`` (0
        unless ``regularised``), every ``stride``-th segment (default
        ``options.segment_stride`` for segments, 1 at full length)."""
        if stride is None:
            stride = 1 if full_length else options.segment_stride
        return cls(config, base, free, trials, weights,
                   segment_s=None if full_length else options.segment_s,
                   decimate=options.decimate * decimate_factor,
                   regularisation=options.regularisation if regularised else 0.0,
                   stride=stride, progress=progress, cancel=cancel, label=label,
                   jacobian=options.jacobian)

    def rebased(self, base: ParamSet) -> "ResidualProblem":
        """The same segments, weights and free parameters around another start ``base``
        (a fresh evaluation count)."""
        out = copy.copy(self)
        out.base, out.simulations, out.evaluations, out._last = base, 0, 0, None
        out._set_scaling()
        return out

    def params_at(self, z) -> ParamSet:
        vals = {n: float(v) for n, v in zip(self.free, z * self.scale)}
        # mypy matches **vals against spring= and bounds= too; the keys are parameter names
        return self.base.replace(**vals)  # type: ignore[arg-type]

    def _check_cancel(self):
        check_cancel(self.cancel)

    def simulate_sets(self, zs) -> list[np.ndarray]:
        """Residual vectors for several parameter points, in parallel batches."""
        res = self.residuals_for([self.params_at(z) for z in zs])
        out = []
        for r, z in zip(res, zs):
            if self.reg > 0:
                r = np.concatenate([r, math.sqrt(self.reg * r.size) * (z - self.z_init)])
            out.append(r)
        self.evaluations += len(zs)
        return out

    def segment_index(self) -> np.ndarray:
        """For each residual entry, the number of the segment (over all trials) it is in."""
        idx, base = [], 0
        for g in self.groups:
            m = g["X0"].shape[0]
            for _, y in g["ys"]:
                idx.append(np.repeat(np.arange(base, base + m), y.shape[1]))
            base += m
        return np.concatenate(idx)

    def _batches(self):
        """Groups of equal segment length, stacked so that one batch runs them together:
        a full-length evaluation of three equal trials is one parallel batch of three runs,
        not three one-run batches that leave the other cores idle."""
        if self._stacked is None:
            by_len = {}
            for gi, g in enumerate(self.groups):
                by_len.setdefault(g["seg_n"], []).append(gi)
            self._stacked = []
            for seg_n, gis in by_len.items():
                rows = [(gi, r) for gi in gis for r in range(self.groups[gi]["X0"].shape[0])]
                self._stacked.append({
                    "seg_n": seg_n, "rows": rows,
                    "U_sw": np.concatenate([self.groups[gi]["U_sw"] for gi in gis]),
                    "U_gen": np.concatenate([self.groups[gi]["U_gen"] for gi in gis]),
                    "X0": np.concatenate([self.groups[gi]["X0"] for gi in gis]),
                    "TF": np.concatenate([self.groups[gi]["TF"] for gi in gis])})
        return self._stacked

    def _chunk(self, seg_n, n_jobs) -> int:
        """Runs per batch call: about a second of work (a cancel is seen quickly), a
        multiple of the cores (a prange over 3 runs on 2 cores idles one of them a third of
        the time), and balanced so the last call is not a lone run."""
        per_run = seg_n * 2.5e-7 * (2.0 if self.config == "system" else 1.0)
        cores = max(1, int(numba.get_num_threads()))
        def ceil_div(a, b):
            return -(-a // b)

        chunk = cores * ceil_div(max(1, int(1.0 / max(per_run, 1e-9))), cores)
        calls = ceil_div(n_jobs, chunk)
        return cores * ceil_div(ceil_div(n_jobs, calls), cores)

    def residuals_for(self, psets) -> list[np.ndarray]:
        """Weighted residual vectors (no regularisation rows) for several parameter sets."""
        outs = {}
        for b in self._batches():
            jobs = [(k, ri) for k in range(len(psets)) for ri in range(len(b["rows"]))]
            chunk = self._chunk(b["seg_n"], len(jobs))
            for c0 in range(0, len(jobs), chunk):
                self._check_cancel()
                part = jobs[c0:c0 + chunk]
                rows = [ri for _, ri in part]
                out, status = simulate_batch(
                    self.config, [psets[k] for k, _ in part], tau_swing=b["U_sw"],
                    tau_gen=b["U_gen"], dt=self.dt, x0=b["X0"][rows], input_index=rows,
                    t_frac=(b["TF"][rows, 0], b["TF"][rows, 1]))
                self.simulations += len(part)
                for (k, ri), o, st in zip(part, out, status):
                    outs[(k, *b["rows"][ri])] = (np.ascontiguousarray(o[::self.decim]), st)
        res: list[list[np.ndarray]] = [[] for _ in psets]
        for gi, g in enumerate(self.groups):
            m = g["X0"].shape[0]
            for k in range(len(psets)):
                for (ch, y), w in zip(g["ys"], g["ws"]):
                    j = ("theta_swing", "theta_rel", "omega_swing", "omega_rel").index(ch)
                    sim = np.stack([outs[(k, gi, r)][0][:, j] for r in range(m)])
                    bad = np.array([outs[(k, gi, r)][1] >= 0 for r in range(m)])
                    r_ = (sim - y) * w
                    if bad.any():  # a diverged run: a large finite penalty, never NaN
                        r_[bad] = 1e3
                    res[k].append(r_.ravel())
        return [np.concatenate(rk) for rk in res]

    def fun(self, z):
        z = np.asarray(z, dtype=float)
        last = self._last  # least_squares asks for the Jacobian where it just evaluated
        if last is not None and np.array_equal(last[0], z):
            return last[1].copy()
        r = self.simulate_sets([z])[0]
        self._last = (z.copy(), r)
        return r.copy()

    def jac(self, z):
        """The Jacobian of :meth:`fun` at ``z``: forward sensitivities for the columns that
        have them (unless ``jacobian`` is "fd", or "auto" and they cost more), one-sided
        differences for the rest."""
        z = np.asarray(z, dtype=float)
        cols = sensitivity_columns(self.params_at(z), self.free)
        if self.jacobian == "fd" or not cols.names or (
                self.jacobian == "auto" and not self.sensitivities_pay(len(cols.names))):
            return self._jac_fd(z, range(z.size))
        sens_idx = [self.free.index(n) for n in cols.names]
        data = self._jac_sens(z, list(cols.names))
        if not (np.all(np.isfinite(data)) and np.abs(data).max(initial=0.0) < 1e100):
            # a trajectory so unstable over the trial that its derivative overflows (finite
            # differences of the same runs stay bounded by the runs' own differences)
            self.sens_fallbacks += 1
            return self._jac_fd(z, range(z.size))
        J = np.empty((self.fun(z).size, z.size))
        nd = data.shape[0]
        J[:nd, sens_idx] = data
        if self.reg > 0:  # the rows pulling z to its start: sqrt(reg n) (z - z_init)
            J[nd:, sens_idx] = 0.0
            J[nd + np.array(sens_idx), sens_idx] = math.sqrt(self.reg * nd)
        fd_idx = [self.free.index(n) for n in cols.fd]
        if fd_idx:
            J[:, fd_idx] = self._jac_fd(z, fd_idx)
        return J

    def sensitivities_pay(self, ncols: int) -> bool:
        """Whether ``ncols`` sensitivity columns cost less than as many difference runs, by
        :data:`SENS_COST` and the batches' rounds over the cores (a few long runs leave
        cores idle in the augmented batch that the differences' runs fill)."""
        base, per = SENS_COST[self.config]
        cores = max(1, int(numba.get_num_threads()))
        runs = max(1, self.n_runs)
        rounds = -(-runs // cores)
        if runs < cores:  # a lone run splits its columns over the cores
            return (base + per * ncols / cores) < ncols
        return (base + per * ncols) * rounds < -(-runs * ncols // cores)

    def _jac_fd(self, z, idx):
        """One-sided finite-difference columns ``idx`` of the Jacobian (a simulation each)."""
        h = 1e-6 * np.maximum(np.abs(z), 1e-2)
        lo, hi = self.bounds
        pts = []
        steps = []
        for j in idx:
            hj = h[j] if z[j] + h[j] <= hi[j] else -h[j]
            zj = z.copy()
            zj[j] += hj
            pts.append(zj)
            steps.append(hj)
        r0 = self.fun(z)
        rs = self.simulate_sets(pts)
        J = np.empty((r0.size, len(pts)))
        for j, (rj, hj) in enumerate(zip(rs, steps)):
            J[:, j] = (rj - r0) / hj
        return J

    def _jac_sens(self, z, names):
        """The data rows of the Jacobian columns of ``names`` from forward sensitivities
        (scaled parameters; a diverged run's rows, a constant penalty, have zero
        derivative)."""
        ps = self.params_at(z)
        scale = np.array([self.scale[self.free.index(n)] for n in names])
        sens_of = {}
        for b in self._batches():
            for c0 in range(0, len(b["rows"]), self._sens_chunk(b["seg_n"])):
                self._check_cancel()
                rows = list(range(c0, min(c0 + self._sens_chunk(b["seg_n"]), len(b["rows"]))))
                _, sens, status = simulate_sens_batch(
                    self.config, ps, names, tau_swing=b["U_sw"], tau_gen=b["U_gen"],
                    dt=self.dt, x0=b["X0"][rows], input_index=rows,
                    t_frac=(b["TF"][rows, 0], b["TF"][rows, 1]), stride=self.decim)
                self.simulations += len(rows)
                sens *= scale
                sens[status >= 0] = 0.0
                for ri, sv in zip(rows, sens):
                    sens_of[b["rows"][ri]] = sv
        blocks = []
        for gi, g in enumerate(self.groups):
            m = g["X0"].shape[0]
            for (ch, _), w in zip(g["ys"], g["ws"]):
                j = ("theta_swing", "theta_rel", "omega_swing", "omega_rel").index(ch)
                blocks.append(w * np.concatenate([sens_of[(gi, r)][:, j, :] for r in range(m)]))
        return np.concatenate(blocks)

    def _sens_chunk(self, seg_n) -> int:
        """Runs per sensitivity batch: about 50 MB of sensitivities, a multiple of the
        cores."""
        per_run = 4 * 8 * max(1, len(self.free)) * (seg_n // self.decim + 1)
        cores = max(1, int(numba.get_num_threads()))
        return cores * max(1, int(5e7 // per_run) // cores)


def solve(problem: ResidualProblem, max_nfev: int, *, ftol=1e-6, xtol=1e-8, gtol=1e-8,
          on_eval=None):
    """``scipy.optimize.least_squares`` (trf, bounds, Jacobian scaling) on ``problem``
    without the Jacobian it computes after its last allowed evaluation.

    Once ``max_nfev`` evaluations are spent, trf still differentiates at an accepted point
    and then stops: that Jacobian only fills the result's ``jac``, ``grad`` and
    ``optimality``, never ``x``. It costs a simulation per parameter, so it is skipped (the
    previous one is returned in its place). ``x`` is the same as without the skip; use
    least_squares itself where the final Jacobian is wanted (an uncertainty), or
    differentiate again at ``x`` when the result's ``jac_skipped`` says it was skipped.
    ``on_eval(n)`` is called before the n-th evaluation (progress)."""
    from scipy.optimize import least_squares

    state = {"nfev": 0, "J": None, "skipped": False}

    def fun(z):
        state["nfev"] += 1
        if on_eval is not None:
            on_eval(state["nfev"])
        return problem.fun(z)

    def jac(z):
        if state["nfev"] >= max_nfev and state["J"] is not None:
            state["skipped"] = True
            return state["J"]
        state["J"] = problem.jac(z)
        return state["J"]

    sol = least_squares(fun, problem.z_init, jac=jac, bounds=problem.bounds, method="trf",
                        x_scale="jac", max_nfev=max_nfev, ftol=ftol, xtol=xtol, gtol=gtol)
    sol.jac_skipped = state["skipped"]
    return sol


def filtered_inputs(trial: Trial, f_hz: float) -> Trial:
    """The trial with its torque columns zero-phase low-passed at ``f_hz``."""
    from scipy.signal import butter, sosfiltfilt

    nyq = 0.5 / trial.dt
    if not 0 < f_hz < nyq:
        raise ConfigError(f"input_filter_hz must be in (0, {nyq:g}) Hz, got {f_hz!r}")
    sos = butter(4, f_hz / nyq, output="sos")
    cols = dict(trial.columns)
    for role in ("tau_swing", "tau_gen"):
        if role in cols and cols[role].size > 30:
            cols[role] = sosfiltfilt(sos, cols[role])
    return Trial(trial.t, cols, trial.metadata, trial.warnings, trial.config, trial.source)


def default_weights(trials, channels):
    """1 / RMS of each measured channel over the training trials."""
    w = {}
    for ch in channels:
        vals = [t.columns[ch] for t in trials if t.has(ch)]
        if not vals:
            continue
        y = np.concatenate(vals)
        s = float(np.sqrt(np.mean((y - y.mean()) ** 2)))
        w[ch] = 1.0 / s if s > 0 else 1.0
    return w
