"""The residual force a model leaves, from measured states (inverse dynamics), beside a found force.

Along a trial, the measured accelerations (Savitzky-Golay derivatives of the measured
velocities over :data:`WINDOW_S`) minus the model's at the smoothed measured states and
inputs, turned into joint torques through the model's own response to a unit torque on
each joint (:func:`model.sim.term_series.joint_responses`). A found force that is right
lies on the diagonal against it; the discovery report carries both, decimated, with the
slope and correlation. Samples where a joint nearly stands still (|omega| below
:data:`OMEGA_MIN`) are left out: there a Coulomb friction is set-valued (whatever holds the
joint), and its regularised tanh swings over its whole range on velocity errors far below
any sensor's, so inverse dynamics cannot say what force acts.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import savgol_filter

from ...core.configs import OUTPUTS
from ...core.params import ParamSet
from ...data.trials import Trial
from ...sim.term_series import force_series, joint_responses

__all__ = ["residual_torques", "force_check", "smoothed_states", "WINDOW_S", "POINTS"]

#: smoothing window of the derivatives (s)
WINDOW_S = 0.2
#: points of each series in the report
POINTS = 1500
#: joint speed (rad/s) below which a sample is left out (sticking, reversals)
OMEGA_MIN = 0.02


def smoothed_states(trial: Trial, config: str) -> tuple[np.ndarray, np.ndarray]:
    """Measured states (n, 4) smoothed, and the global accelerations (n, 2)."""
    w = max(5, int(round(WINDOW_S / trial.dt)) | 1)
    X = np.zeros((trial.n, 4))
    for j, ch in enumerate(OUTPUTS):
        if trial.has(ch):
            X[:, j] = savgol_filter(trial.get(ch), w, 3)
        elif ch.startswith("omega") and trial.has("theta" + ch[5:]):
            X[:, j] = savgol_filter(trial.get("theta" + ch[5:]), w, 3, deriv=1,
                                    delta=trial.dt)
    a_sw = savgol_filter(X[:, 2], w, 3, deriv=1, delta=trial.dt)
    a_rel = savgol_filter(X[:, 3], w, 3, deriv=1, delta=trial.dt)
    if config == "pendulum":
        a_sw = np.zeros_like(a_sw)
    return X, np.column_stack([a_sw, a_sw + a_rel])


def _inputs_seen(trial: Trial, role: str) -> np.ndarray | None:
    """A held input as the smoothed derivative at sample k sees it: the mean of the held
    values either side of t_k (u[k-1] over the interval before, u[k] after), smoothed with
    the same window. Taking u[k] alone is half a sample late: on the swing's 40 N m drive at
    0.3 Hz and 200 Hz that alone is a 0.13 N m error."""
    if not trial.has(role):
        return None
    u = trial.get(role)
    mid = 0.5 * (u + np.concatenate([u[:1], u[:-1]]))
    w = max(5, int(round(WINDOW_S / trial.dt)) | 1)
    return savgol_filter(mid, w, 3)


def residual_torques(config: str, params: ParamSet, trial: Trial) -> dict[str, np.ndarray]:
    """Joint -> the torque (N m) the model misses along ``trial``: what, added on that joint,
    makes the model's accelerations the measured ones (both joints solved together in
    ``system``)."""
    X, acc = smoothed_states(trial, config)
    r = joint_responses(config, params, X, tau_swing=_inputs_seen(trial, "tau_swing"),
                        tau_gen=_inputs_seen(trial, "tau_gen"))
    da = acc - r[:, :2]
    if config == "swing":
        return {"swing": da[:, 0] / r[:, 2]}
    if config == "pendulum":
        return {"pendulum": da[:, 1] / r[:, 5]}
    # system: da = e_sw * col_sw + e_rel * col_rel, per sample
    det = r[:, 2] * r[:, 5] - r[:, 4] * r[:, 3]
    e_sw = (da[:, 0] * r[:, 5] - r[:, 4] * da[:, 1]) / det
    e_rel = (r[:, 2] * da[:, 1] - r[:, 3] * da[:, 0]) / det
    return {"swing": e_sw, "pendulum": e_rel}


def force_check(config: str, found: ParamSet, trial: Trial, joint: str, name: str) -> dict:
    """The found force of ``found`` on ``joint`` and the residual torque ``found`` without
    its terms leaves there, along ``trial`` (decimated to :data:`POINTS`), with the
    least-squares slope of the residual on the found force and their correlation (None
    where they cannot be had: no moving samples, a found force without spread). The states
    are the smoothed measured ones (a velocity the trial lacks from its angle)."""
    bare = found.replace(terms=[])
    X, _ = smoothed_states(trial, config)
    f = force_series(config, found, X, tau_swing=trial.get("tau_swing"),
                     tau_gen=trial.get("tau_gen")).get(joint, np.zeros(trial.n))
    res = residual_torques(config, bare, trial)[joint]
    w = max(5, int(round(WINDOW_S / trial.dt)) | 1)
    moving = np.ones(trial.n, dtype=bool)
    for j in {"swing": (2,), "pendulum": (3,), "system": (2, 3)}[config]:
        moving &= np.abs(X[:, j]) > OMEGA_MIN
    moving[:w] = moving[-w:] = False  # the filter's edges
    f, res = f[moving], res[moving]
    ok = np.isfinite(f) & np.isfinite(res)
    f, res = f[ok], res[ok]
    ff = float(f @ f)
    spread = f.size > 2 and float(np.std(f)) > 1e-12 * float(np.max(np.abs(f)))
    slope = float(f @ res / ff) if ff > 0 else None
    corr = float(np.corrcoef(f, res)[0, 1]) if spread and np.std(res) > 0 else None
    step = max(1, f.size // POINTS)
    return {"trial": name, "joint": joint, "found": f[::step].round(6).tolist(),
            "residual": res[::step].round(6).tolist(), "slope": slope, "correlation": corr}
