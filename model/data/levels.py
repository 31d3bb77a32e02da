"""Trial levels calibrated to given output standard deviations (``ipwec reproduce``).

The protocol's signal shapes and its 5:4 and 3:4 gains between trials are kept
(:func:`model.data.bench.protocol_inputs`); what is chosen is each input's two base gains
(multisine A and B, or the training and the validation noise), so that the training
trials' average standard deviation and the validation trial's of the channel each input
drives most (tau_swing the swing angle, tau_gen the pendulum angle) match their targets.
The rig is simulated without sensor noise (it adds nothing visible to these levels); a few
fixed-point steps converge because each base gain moves mostly its own part.
"""

from __future__ import annotations

import numpy as np

from ..core.configs import INPUTS
from ..core.params import ParamSet
from ..sim.simulate import simulate
from .bench import TRIAL_NAMES, protocol_inputs, rig_truth

__all__ = ["DRIVES", "calibrate_levels", "output_sd"]

DRIVES = {"tau_swing": "theta_swing", "tau_gen": "theta_rel"}


def output_sd(config: str, truth: ParamSet, sets) -> dict[str, dict[str, float]]:
    """trial -> channel -> standard deviation of the rig's true output (SI)."""
    rig = rig_truth(truth)
    out = {}
    for name, inputs, _ in sets:
        res = simulate(config, rig, dt=1e-3, variant="nonlinear", **inputs)
        out[name] = {ch: float(np.std(res.channel(ch)))
                     for ch in ("theta_swing", "theta_rel", "omega_swing", "omega_rel")}
    return out


def _parts(sd: dict, ch: str) -> tuple[float, float]:
    train = [sd[n][ch] for n in TRIAL_NAMES if n != "validation"]
    return float(np.mean(train)), sd["validation"][ch]


def _step(config: str, levels: dict, sd: dict, targets: dict) -> None:
    """One fixed-point step on each input's two base gains."""
    multisine = config in ("swing", "system")
    for role in INPUTS[config]:
        ch = DRIVES[role]
        (t_train, t_val), (train, val) = (targets[ch]["train"], targets[ch]["validation"]), \
            _parts(sd, ch)
        a, b = levels[role]
        if not multisine:
            levels[role] = (a * t_train / train, b * t_val / val)
            continue
        f_b = t_val / val  # B: the validation trial (x 0.75) and train_2
        s_b = sd["train_2"][ch] * f_b
        s_a = 0.5 * (sd["train_1"][ch] + sd["train_3"][ch] / 1.25)
        need_a = max(3.0 * t_train - s_b, 0.1 * s_a) / 2.25  # train avg = (2.25 A + B) / 3
        levels[role] = (a * need_a / s_a, b * f_b)


def calibrate_levels(config: str, truth: ParamSet, targets: dict, *, seed: int = 1,
                     duration: float | None = None, steps: int = 5, tol: float = 0.02):
    """(levels, sd): the base gains (role -> (first, second)) whose trials' driven channels
    match ``targets`` (channel -> {"train", "validation"} standard deviations, SI) within
    ``tol``, and the standard deviations reached (trial -> channel)."""
    levels = {role: (1.0, 1.0) for role in INPUTS[config]}
    for k in range(steps + 1):
        sets = protocol_inputs(config, seed=seed, duration=duration, truth=truth,
                               levels=levels)
        sd = output_sd(config, truth, sets)
        errs = [abs(got / targets[DRIVES[r]][part] - 1.0)
                for r in INPUTS[config]
                for part, got in zip(("train", "validation"), _parts(sd, DRIVES[r]))]
        if max(errs) <= tol or k == steps:
            return levels, sd
        _step(config, levels, sd, targets)
    raise AssertionError("unreachable")
