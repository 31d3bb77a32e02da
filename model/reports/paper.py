"""The paper's published numbers (Tables A.2 and A.3), the output levels they imply, and
ipwec's numbers beside them.

For every row, fit % = 100 (1 - ||y - y_sim|| / ||y - mean y||) and RMSE = ||y - y_sim|| /
sqrt(n), so the standard deviation of the measured output is RMSE / (1 - fit / 100): each
of the paper's rows fixes the size of the motion it was measured on. The nonlinear and the
linear row of a channel are two readings of the same standard deviation; their mean is the
level the emulated trials are calibrated to (:func:`implied_sd`).

Table A.2's fourth swing row is labelled "Linear Model Accuracy for Swing Angle" in the
paper; by its place and its RMSE row it is the swing velocity's.
"""

from __future__ import annotations

import math

__all__ = ["PAPER", "implied_rows", "implied_sd", "side_by_side"]

#: (config, channel, variant) -> (fit % train average, fit % validation, RMSE train
#: average, RMSE validation); RMSE in deg or deg/s as printed
PAPER = {
    ("swing", "theta_swing", "nonlinear"): (92.08, 92.47, 0.41, 0.23),
    ("swing", "theta_swing", "linear"): (40.81, 60.54, 3.13, 1.18),
    ("swing", "omega_swing", "nonlinear"): (89.81, 90.71, 2.35, 1.24),
    ("swing", "omega_swing", "linear"): (39.66, 60.06, 14.09, 5.29),
    ("pendulum", "theta_rel", "nonlinear"): (55.22, 46.19, 4.28, 5.09),
    ("pendulum", "theta_rel", "linear"): (7.63, 6.38, 8.83, 8.82),
    ("pendulum", "omega_rel", "nonlinear"): (65.15, 63.99, 9.11, 9.60),
    ("pendulum", "omega_rel", "linear"): (4.60, 4.53, 24.99, 24.97),
    ("system", "theta_swing", "nonlinear"): (74.52, 78.6, 0.37, 0.42),
    ("system", "theta_swing", "linear"): (-10.53, -0.95, 1.76, 1.96),
    ("system", "omega_swing", "nonlinear"): (77.09, 78.17, 1.51, 1.91),
    ("system", "omega_swing", "linear"): (-4.63, 4.14, 7.53, 8.41),
    ("system", "theta_rel", "nonlinear"): (43.12, 46.35, 3.39, 3.06),
    ("system", "theta_rel", "linear"): (-109.38, -132.99, 12.89, 13.30),
    ("system", "omega_rel", "nonlinear"): (67.83, 65.80, 7.05, 7.48),
    ("system", "omega_rel", "linear"): (-58.82, -81.00, 37.71, 39.65),
}
PARTS = ("train", "validation")


def _channels(config: str) -> list[str]:
    return list(dict.fromkeys(ch for c, ch, _ in PAPER if c == config))


def implied_rows(config: str) -> list[dict]:
    """The inference written out: per channel, part and variant, the paper's fit and RMSE
    and the standard deviation they imply (deg or deg/s)."""
    rows = []
    for ch in _channels(config):
        for j, part in enumerate(PARTS):
            for variant in ("nonlinear", "linear"):
                fit, rmse = PAPER[(config, ch, variant)][j], PAPER[(config, ch, variant)][2 + j]
                rows.append({"channel": ch, "part": part, "model": variant, "fit": fit,
                             "rmse": rmse, "implied_sd": rmse / (1.0 - fit / 100.0)})
    return rows


def implied_sd(config: str) -> dict[str, dict[str, float]]:
    """channel -> part ("train": the training trials' average, "validation") -> the
    measured output's standard deviation the paper's tables imply, SI (rad, rad/s): the
    mean of the nonlinear and linear rows' readings."""
    out: dict[str, dict[str, float]] = {}
    for r in implied_rows(config):
        out.setdefault(r["channel"], {}).setdefault(r["part"], []).append(  # type: ignore
            math.radians(r["implied_sd"]))
    return {ch: {p: sum(v) / len(v) for p, v in parts.items()}  # type: ignore
            for ch, parts in out.items()}


def side_by_side(config: str, doc: dict) -> list[dict]:
    """Every row of Tables A.2 and A.3 for ``config``: the paper's fit % and RMSE, ipwec's
    (``doc``: a :func:`model.reports.identify.result_document`) and the differences."""
    avg = doc["fit_average_train"]
    val = doc["fit"]["validation"][0] if doc["fit"]["validation"] else {}
    val_r = doc["rmse"]["validation"][0] if doc["rmse"]["validation"] else {}
    rows = []
    for ch in _channels(config):
        for variant in ("nonlinear", "linear"):
            p_fit_t, p_fit_v, p_rmse_t, p_rmse_v = PAPER[(config, ch, variant)]
            mine = avg.get(variant, {}).get(ch, {})
            unit = mine.get("rmse_unit", "")
            for part, p_fit, p_rmse, fit, rmse in (
                    ("train avg", p_fit_t, p_rmse_t, mine.get("fit_percent"), mine.get("rmse")),
                    ("validation", p_fit_v, p_rmse_v, val.get(variant, {}).get(ch),
                     val_r.get(variant, {}).get(ch))):
                rows.append({
                    "output": ch, "model": variant, "part": part, "paper_fit": p_fit,
                    "ipwec_fit": fit, "fit_diff": None if fit is None else fit - p_fit,
                    "paper_rmse": p_rmse, "ipwec_rmse": rmse, "unit": unit,
                    "rmse_ratio": None if rmse is None else rmse / p_rmse})
    return rows
