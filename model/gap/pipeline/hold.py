"""How the torque columns' samples stand for the torque between them: held, or sampled.

The model is driven by each input sample held over its interval (zero-order hold, the
simulation contract). That is exact when the column logs the command a DAQ holds until the
next sample. A torque transducer logged at the sample instants records something else: the
value of a continuous torque at t_k. Held over [t_k, t_k+1), such samples lag the torque
the rig felt by half a sample (dt / 2): at 1 kHz 0.5 ms, at 100 Hz 5 ms; on a lightly damped
joint that phase is a gap of its own (a clean pendulum rig measured 2.1 floors in energy with
its samples held, 0.9 read as samples).

Read as samples, the torque between two of them is their linear interpolation, whose mean
over the interval is (u_k + u_k+1) / 2: :func:`~.reading.as_sampled` drives the model by
those means (still held, so the integrator and every later stage are unchanged), the exact
impulse of the interpolated torque over each interval; the noise floor estimates the
columns' transducer noise on the columns as logged (:mod:`.reading`).

Which reading a bench's files need is a property of the bench, not of a trial, and no
file states it: :func:`input_hold` decides it on the training trials alone (no validation
sample touches the choice), by re-identifying the baseline from its estimate on the trials
held (to convergence: a capped baseline's cost says more of its iterations than of its
reading; a baseline whose every stage met its tolerances is that fit already), then read
as samples from that fit, and keeping the lower output-error cost. Held,
the baseline stays the one identified (the fits only decided); sampled, it is the sampled
fit, since its inputs are others. The two readings have the same parameters, so with equal
prior weight the likelihood alone decides (no penalty, no threshold); the report's
``baseline.input_hold`` gives both costs and the reading kept.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from ...data.trials import Trial
from ...identification.fit import identify
from ...identification.options import IdentifyOptions
from .reading import INPUTS, as_sampled
from .rules import GapRules
from .stages import Baseline

__all__ = ["as_sampled", "input_hold", "Hold", "INPUTS"]

@dataclass(frozen=True)
class Hold:
    """The reading kept, the baseline identified under it, and the report's row."""

    sampled: bool
    base: Baseline
    row: dict

    def trials(self, trials: Sequence[Trial]) -> list[Trial]:
        """``trials`` read the way kept."""
        return [as_sampled(t) for t in trials] if self.sampled else list(trials)


def input_hold(config: str, train: Sequence[Trial], base: Baseline, rules: GapRules,
               cancel=None) -> Hold:
    """Decide the torque columns' reading on the training trials (module docstring).
    A given baseline (not identified here), trials without torque columns and
    ``rules.hold_iterations`` 0 keep the held reading untested."""
    if (base.info.get("source") == "given" or rules.hold_iterations <= 0
            or not any(t.has(c) for t in train for c in INPUTS)):
        return Hold(False, base, {"reading": "held", "decided": "not tested"})
    options = IdentifyOptions(max_iterations=rules.hold_iterations,
                              refine_iterations=rules.baseline_refine,
                              segment_stride=rules.baseline_stride,
                              moved_iterations=rules.baseline_moved, final_jacobian=False)
    # the held reading first, to convergence (a capped baseline's cost is no measure of
    # its reading), then the sampled one from there: a sampled rig improves on it, a held
    # one cannot
    if base.info.get("converged") and base.info.get("cost") is not None:
        held_params, held_cost = base.params, float(base.info["cost"])  # already there
    else:
        held = identify(config, list(train), options, init=base.params, cancel=cancel)
        held_params, held_cost = held.params, float(held.cost)
    sampled = identify(config, [as_sampled(t) for t in train], options, init=held_params,
                       cancel=cancel)
    keep = sampled.cost < held_cost
    row = {"reading": "sampled" if keep else "held", "decided": "on the training trials",
           "cost_held": held_cost, "cost_sampled": float(sampled.cost),
           "cost_ratio": float(sampled.cost / held_cost) if held_cost > 0 else None}
    if not keep:  # the baseline stays the one identified: the fits only decided the reading
        return Hold(False, base, row)
    info = dict(base.info, method=sampled.method, warnings=list(sampled.warnings))
    return Hold(True, Baseline(sampled.params, list(sampled.free), info), row)
