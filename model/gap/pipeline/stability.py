"""Stability test: does a joint's dissipation drift within a trial? (docs/effects.md)

Each trial is cut into the segments identification uses (``IdentifyOptions().segment_s``
long, each simulated from the measured state at its start, torques low-passed as
identification low-passes them) and the output-error residual r of the baseline and its
Jacobian J with respect to the dissipative parameters of every joint of the configuration
(swing: ``b_1``, ``mu_1``; pendulum: ``b_rel``, ``mu_2``) are evaluated once, in the
problem's scaled coordinates. The segments are grouped into ``windows`` consecutive windows
of equal length; in window w one Gauss-Newton step from the baseline,

    delta_w = -(J_w^T J_w)^-1 J_w^T r_w,

gives that window's estimates, and their robust covariance is the sandwich
H^-1 (sum_s g_s g_s^T) H^-1 * m/(m-1) over the window's m segments, g_s = J_s^T e_s the
per-segment score of the residual e = r_w + J_w delta_w that remains (batch means over the
segments, as the screen's Wald variance), so a residual coloured within a segment does not
make the estimate look more precise than it is.

The trend of one parameter is the weighted least-squares line (weights 1/stderr^2) through
the window estimates against the window centre as a fraction of the trial (0..1): its slope
is the change over the whole trial, its standard error the WLS one from the windows' own
standard errors (inflated by the scatter about the line when that is larger), and
z = slope/stderr is referred to the normal distribution (two-sided). A parameter drifts when
p is below 0.01 / (number of (trial, parameter) tests), a Bonferroni bound on the chance that any
constant parameter is called drifting.
"""

from __future__ import annotations

import math

import numpy as np

from ...core.configs import MEASURED, check_config
from ...core.errors import ConfigError, ParameterError
from ...core.params import ParamSet, param_specs
from ...identification.options import IdentifyOptions
from ...identification.residuals import ResidualProblem, default_weights, filtered_inputs
from ...runtime.cancel import check_cancel
from .screen import JOINT_PARAMS

__all__ = ["stability_test", "DISSIPATIVE", "FAMILY_LEVEL"]

#: the dissipative parameters re-identified per window, by joint
DISSIPATIVE = {"swing": ("b_1", "mu_1"), "pendulum": ("b_rel", "mu_2")}
#: family-wise level of the drift tests (Bonferroni over the (trial, parameter) tests)
FAMILY_LEVEL = 0.01


def _joint_params(params: ParamSet) -> list[tuple[str, str]]:
    """(joint, parameter) of the dissipative parameters this parameter set has."""
    return [(joint, n) for joint, names in DISSIPATIVE.items() for n in JOINT_PARAMS[joint]
            if n in names and n in params.names]


def _segment_frac(problem: ResidualProblem, trial, stride: int, n_seg: int) -> np.ndarray:
    """Centre of each segment of a one-trial problem as a fraction of the trial.

    ``_segments`` starts segment i at sample i * seg_n (non-overlapping, from the trial's
    first sample); every ``stride``-th of them is kept."""
    seg_n = int(problem.groups[0]["seg_n"])
    starts = np.arange(n_seg) * seg_n * stride
    span = max(trial.n - 1, 1)
    return np.clip((starts + 0.5 * (seg_n - 1)) / span, 0.0, 1.0)


def _window_step(J: np.ndarray, r: np.ndarray, seg: np.ndarray):
    """One Gauss-Newton step on these rows and its batch-means covariance (scaled)."""
    k = J.shape[1]
    H = J.T @ J
    if not np.all(np.isfinite(H)) or np.linalg.cond(H) > 1e12:
        return np.full(k, np.nan), np.full((k, k), np.nan)
    Hi = np.linalg.inv(H)
    delta = -Hi @ (J.T @ r)
    e = r + J @ delta
    ids, inv = np.unique(seg, return_inverse=True)
    m = ids.size
    G = np.zeros((m, k))
    np.add.at(G, inv, J * e[:, None])  # per-segment scores
    V = Hi @ (G.T @ G) @ Hi * (m / (m - 1) if m > 1 else np.nan)
    return delta, V


def _physical(problem: ResidualProblem, z: np.ndarray) -> np.ndarray:
    """The free parameters' physical values at scaled point z (NaN where not finite)."""
    if not np.all(np.isfinite(z)):
        return z * problem.scale
    try:
        p = problem.params_at(z)
        return np.array([p[n] for n in problem.free])
    except ParameterError:  # a step outside the bounds: same scaling, unchecked
        return z * problem.scale


def _trend(t: np.ndarray, y: np.ndarray, se: np.ndarray) -> dict | None:
    """WLS slope of y on t (weights 1/se^2), its stderr, z and two-sided p.

    The windows' standard errors are known (the robust sandwich of each window), so the
    slope's stderr is sqrt(1 / sum w (t - tb)^2), inflated by the scatter about the line
    when that is larger than they say (the factor max(1, chi^2 / (W - 2)), so an
    underestimated stderr cannot make a constant parameter drift), and the reference is
    the normal distribution: with 4 windows a t test on the scatter alone has 2 degrees
    of freedom and, after the Bonferroni bound, almost no power."""
    from scipy import stats

    ok = np.isfinite(t) & np.isfinite(y) & np.isfinite(se) & (se > 0)
    t, y, w = t[ok], y[ok], 1.0 / se[ok] ** 2
    dof = t.size - 2
    if dof < 1:
        return None
    tb, yb = (w @ t) / w.sum(), (w @ y) / w.sum()
    sxx = float(w @ (t - tb) ** 2)
    if not sxx > 0:
        return None
    slope = float(w @ ((t - tb) * (y - yb))) / sxx
    res = y - yb - slope * (t - tb)
    s2 = max(1.0, float(w @ res**2) / dof)
    sse = math.sqrt(s2 / sxx)
    if sse > 0:
        tstat = slope / sse
        p = float(2.0 * stats.norm.sf(abs(tstat)))
    else:  # the estimates lie exactly on a line
        tstat, p = (math.inf if slope else 0.0), (0.0 if slope else 1.0)
    return {"slope": slope, "stderr": sse, "t": tstat, "p": p}


def _num(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _trial_windows(config, params, free, trial, weights, options, windows, cancel):
    """Window estimates of the ``free`` parameters on one trial: (t_frac, estimate,
    stderr) in physical units, one row per window, or the reason there are none (str)."""
    stride = options.segment_stride
    problem = ResidualProblem.from_options(config, params, free, [trial], weights, options,
                                           stride=stride, regularised=False, cancel=cancel,
                                           label="stability")
    seg = problem.segment_index()
    n_seg = int(seg.max()) + 1
    # a window's robust covariance sums per-segment scores that add up to zero: it needs
    # more segments than parameters to be of full rank
    per = max(2, len(free) + 2)
    n_win = min(windows, n_seg // per)
    if n_win < 3:
        return (f"{n_seg} segment(s) of {options.segment_s:g} s: too short for 3 windows "
                f"of {per} segments")
    z0 = problem.z_init
    J, r = problem.jac(z0), problem.fun(z0)
    ok = np.isfinite(r) & np.all(np.isfinite(J), axis=1)
    frac = _segment_frac(problem, trial, stride, n_seg)
    groups = np.array_split(np.arange(n_seg), n_win)
    t_frac, est, se = [], [], []
    for g in groups:
        rows = ok & np.isin(seg, g)
        delta, V = _window_step(J[rows], r[rows], seg[rows])
        t_frac.append(float(frac[g].mean()))
        est.append(_physical(problem, z0 + delta))
        var = np.diag(V)
        se.append(np.sqrt(np.where(var >= 0, var, np.nan)) * problem.scale)
    return np.array(t_frac), np.array(est), np.array(se)


def _row(trial, role, joint, name, unit, base, t_frac, est, se):
    """One parameter's window estimates and trend (None: too few usable windows)."""
    tr = _trend(t_frac, est, se)
    if tr is None:
        return None
    return {"trial": trial, "role": role, "joint": joint, "param": name, "unit": unit,
            "t_frac": [float(x) for x in t_frac], "estimate": [_num(x) for x in est],
            "stderr": [_num(x) for x in se], "baseline": float(base),
            "slope_per_trial": _num(tr["slope"]), "slope_stderr": _num(tr["stderr"]),
            "change_pct": _num(tr["slope"] / base * 100.0) if base else None,
            "t": _num(tr["t"]), "p_value": float(min(max(tr["p"], 0.0), 1.0)),
            "drifts": False}


def _summary(rows, drifting, level) -> str:
    if not rows:
        return "no stability test could be made (see skipped)"
    if not drifting:
        return (f"no dissipative parameter drifts ({len(rows)} tests, each at level "
                f"{level:.2g})")
    parts = [f"{r['param']} on {r['trial']} ("
             + (f"{r['change_pct']:+.1f} % over the trial, " if r["change_pct"] is not None
                else "") + f"p = {r['p_value']:.2g})" for r in rows if r["drifts"]]
    return "drift: " + "; ".join(parts) + f" (level {level:.2g} per test)"


def _trial_rows(config, params, name, trial, role, windows, options, cancel):
    """The rows of one trial (``drifts`` still unset) and its skipped parameters."""
    pairs = _joint_params(params)
    free = [n for _, n in pairs]
    if not free:
        return [], [{"trial": name, "param": None,
                     "reason": "the parameter set has no dissipative parameter"}]
    if options.input_filter_hz is not None:  # the torques as identification sees them
        trial = filtered_inputs(trial, options.input_filter_hz)
    # each trial is its own problem: its channels weighted by its own 1/RMS
    weights = default_weights([trial], [c for c in MEASURED[config] if trial.has(c)])
    got = _trial_windows(config, params, free, trial, weights, options, windows, cancel)
    if isinstance(got, str):
        return [], [{"trial": name, "param": n, "reason": got} for n in free]
    t_frac, est, se = got
    units = {s.name: s.unit for s in param_specs(config)}
    rows, skipped = [], []
    for j, (joint, n) in enumerate(pairs):
        row = _row(name, role, joint, n, units[n], params[n], t_frac, est[:, j], se[:, j])
        if row is None:
            skipped.append({"trial": name, "param": n,
                            "reason": "fewer than 3 windows with a finite estimate"})
        else:
            rows.append(row)
    return rows, skipped


def _method(params, windows, options, n_tests) -> str:
    names = ", ".join(n for _, n in _joint_params(params)) or "none"
    return (f"Each joint's dissipative parameters ({names}) re-estimated in {windows} "
            f"equal time windows of each trial (fewer on a short trial) by one Gauss-Newton "
            f"step from the baseline on the segmented output-error residual "
            f"({options.segment_s:g} s segments, batch-means standard errors over them), the "
            f"trend the weighted least-squares slope against time as a fraction of the trial, "
            f"its standard error from the windows' own (inflated by the scatter about the "
            f"line when larger), tested two-sided against the normal distribution at "
            f"{FAMILY_LEVEL:g} Bonferroni-corrected over the {n_tests} (trial, parameter) "
            f"tests")


def stability_test(config: str, trials: dict, params: ParamSet, *, windows: int = 4,
                   role_of: dict | None = None, cancel=None) -> dict:
    """Re-identify each joint's dissipative parameters per time window of each trial and
    test their trend (see the module docstring); a JSON-ready dict.

    ``trials``: name -> Trial; ``params``: the baseline (ideally identified on these data:
    the window estimates are one Gauss-Newton step from it); ``windows``: windows per trial
    (>= 3; fewer on a trial too short for 2 segments per window); ``role_of``: name ->
    "train" | "validation" (default "train"). Trials too short for 3 windows, and parameters
    with too few usable windows, are listed under ``skipped`` with the reason.
    Raises ConfigError for a bad request, IdentificationCancelled when ``cancel()`` is true.
    """
    check_config(config)
    if params.config != config:
        raise ConfigError(f"parameters are for {params.config!r}, not {config!r}")
    if not (isinstance(windows, int) and windows >= 3):
        raise ConfigError(f"windows must be a whole number >= 3, got {windows!r}")
    options = IdentifyOptions()
    rows, skipped = [], []
    for name, trial in trials.items():
        check_cancel(cancel)
        got = _trial_rows(config, params, name, trial, (role_of or {}).get(name, "train"),
                          windows, options, cancel)
        rows += got[0]
        skipped += got[1]
    level = FAMILY_LEVEL / max(len(rows), 1)
    for row in rows:
        row["drifts"] = bool(row["p_value"] < level)
    drifting = [f"{r['param']} on {r['trial']}" for r in rows if r["drifts"]]
    return {"method": _method(params, windows, options, len(rows)), "windows": int(windows),
            "level": float(level), "rows": rows, "drifting": drifting, "skipped": skipped,
            "summary": _summary(rows, drifting, level)}
