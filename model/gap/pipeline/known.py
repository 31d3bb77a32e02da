"""Sensor dynamics the trial files state: known, carried by every model, never a candidate.

A drive that reports a joint's velocity as the derivative of its encoder (a backward
difference, then a first-order low-pass at cutoff f_c) lags that velocity column behind the
true velocity. The trial files may state it (``velocity_<joint>: derivative <f_c>``,
docs/trials.md, :class:`model.data.trials.Sensors`). Where every trial of a diagnosis (training
and validation) states the same filter for a joint, the lag is known sensor dynamics, not an
unmodelled effect: :func:`known_sensors` returns it as the catalogue's ``velocity_lag`` at
that joint. The cutoff fixes its time constant only to within the filter's discretisation
(:func:`lag_range`, from the pole-matched filter's delay to :func:`lag_of`'s): before any
model is fitted :meth:`KnownSensors.refined` chooses it there from the trials' own angle and
velocity columns (the lag that maps the angle's centred derivative onto the velocity
column), which no missing effect can lean on. The diagnosis
(:mod:`model.gap.pipeline.diagnosis`) puts it on the baseline, given or identified (on the
ParamSet the identification starts from: identification estimates only a configuration's
own parameters and carries the effects of its start as they are), so that every candidate,
refit and restart starts from it; a refit frees only the parameters of the effects it
re-identifies (:func:`model.gap.pipeline.refit.refit`), and the screen skips an effect the
baseline already has and is not offered it (:meth:`KnownSensors.screened`), so the known lag
is never estimated by a model. Trials that state different filters for a joint, or a
filter that some do not state, leave the joint as it was, with a warning in the report's
baseline warnings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy import optimize

from ...core.effects import CATALOGUE, Effect, locations_in
from ...core.params import ParamSet
from ...data.trials import JOINTS, Trial
from ...sim.simulate import lag_filter
from .key import Key

__all__ = ["KnownSensors", "known_sensors", "lag_of", "lag_range", "CUTOFF_TOL"]

#: stated cutoffs (and sample intervals) within this relative spread are the same filter
CUTOFF_TOL = 0.01


def lag_of(cutoff_hz: float, dt: float) -> float:
    """The time constant (s) of the ``velocity_lag`` that models a drive's filtered
    derivative: 1 / (2 pi f_c) + dt / 2. The first-order low-pass at f_c lags a slow signal
    by its time constant 1 / (2 pi f_c); the backward difference before it,
    (x_k - x_{k-1}) / dt, is the derivative at the middle of the last sample interval, half
    a sample (dt / 2) behind the sample it is reported at. At the rig's frequencies (far
    below f_c) the two delays add, and a first-order lag of their sum is the same to first
    order in frequency."""
    return 1.0 / (2.0 * math.pi * cutoff_hz) + dt / 2.0


def lag_range(cutoff_hz: float, dt: float) -> tuple[float, float]:
    """The time constants (s) a drive's filtered derivative at ``cutoff_hz`` can have, by
    how its first-order low-pass is discretised: from the pole-matched filter
    (y_k = a y_k-1 + (1 - a) x_k, a = exp(-x), x = 2 pi f_c dt; delay dt / (e^x - 1),
    about 1 / (2 pi f_c) - dt / 2) to the bilinear or RC form (delay 1 / (2 pi f_c)), each
    plus the backward difference's dt / 2. The stated cutoff leaves this much open; at
    1 kHz and 100 Hz about 0.5 ms of 2.1 ms, at 2 kHz and 270 Hz 0.6-0.85 ms."""
    x = 2.0 * math.pi * cutoff_hz * dt
    return dt / math.expm1(x) + dt / 2.0, lag_of(cutoff_hz, dt)


def _same(values: Sequence[float]) -> bool:
    return max(values) <= (1.0 + CUTOFF_TOL) * min(values)


@dataclass(frozen=True)
class KnownSensors:
    """The known sensor dynamics of a diagnosis: the effects, the report's rows
    (``baseline.known_sensors``) and the warnings for filters stated inconsistently."""

    effects: tuple[Effect, ...] = ()
    rows: tuple[dict, ...] = ()
    warnings: tuple[str, ...] = ()

    @property
    def keys(self) -> set[Key]:
        return {Key.of(e) for e in self.effects}

    def applied(self, params: ParamSet) -> ParamSet:
        """``params`` carrying the known effects (an effect of its own at the same place
        replaced by the known one)."""
        if not self.effects:
            return params
        keys = self.keys
        return params.replace(effects=[*(e for e in params.effects if Key.of(e) not in keys),
                                       *self.effects])

    def refined(self, train: Sequence[Trial], params: ParamSet
                ) -> tuple[ParamSet, "KnownSensors"]:
        """``params`` with each known lag's time constant chosen within its
        :func:`lag_range` from the training trials' own columns, and the sensors with their
        rows saying what was chosen. The drive filters the encoder's derivative, so the
        lag is the one that maps the angle column's centred derivative onto the velocity
        column (least squares over every sample): no model is involved, so no missing
        effect (an input delay delays the angle as much as the velocity) can lean on it.
        The discretisation is the drive's, the cutoff the file's: the data pick within
        what the file leaves open."""
        if not self.effects:
            return params, self
        effects, rows = [], []
        for e, row in zip(self.effects, self.rows):
            angle, column = JOINTS[e.location]
            pairs = [(t.get(column), np.gradient(t.get(angle), t.dt), t.dt) for t in train
                     if t.has(column) and t.has(angle)]
            lo, hi = row["tau_v_range"]
            tau = row["tau_v"]
            if pairs:
                def cost(tau, pairs=pairs):
                    return sum(float(np.sum((y - lag_filter(v, tau, dt)) ** 2))
                               for y, v, dt in pairs)

                tau = float(optimize.minimize_scalar(
                    cost, bounds=(lo, hi), method="bounded",
                    options={"xatol": 1e-3 * (hi - lo)}).x)
            effects.append(Effect(e.name, e.location, {"tau_v": tau}))
            rows.append({**row, "tau_v": tau, "tau_v_chosen": (
                "by the training trials' angle and velocity columns" if pairs else
                "the range's upper end (no trial holds both columns)")})
        new = KnownSensors(tuple(effects), tuple(rows), self.warnings)
        return new.applied(params), new

    def screened(self, pairs: list[Key]) -> list[Key]:
        """The catalogue pairs to screen without the known ones."""
        keys = self.keys
        return [p for p in pairs if Key(*p) not in keys]

    def report(self, baseline_entry: dict) -> None:
        """Write the rows (``known_sensors``, only when there are any) and the warnings into
        the report's ``baseline`` entry."""
        if self.rows:
            baseline_entry["known_sensors"] = [dict(r) for r in self.rows]
        if self.warnings:
            baseline_entry["warnings"] = [*baseline_entry.get("warnings", []), *self.warnings]


def _dt(trial: Trial) -> float:
    return float(np.median(np.diff(trial.t)))


def known_sensors(config: str, trials: Sequence[Trial]) -> KnownSensors:
    """The velocity lags ``trials`` state for ``config``'s joints (module docstring): for
    each joint whose velocity column the trials hold, a ``velocity_lag`` of
    :func:`lag_of` (the mean stated cutoff and sample interval) when every trial holding the
    column states ``derivative <f_c>`` with cutoffs and sample intervals equal within
    :data:`CUTOFF_TOL`; a warning instead when some state a derivative filter and the
    trials disagree or some state none."""
    effects, rows, warns = [], [], []
    for joint in [j for j in locations_in(config) if j in CATALOGUE["velocity_lag"].locations]:
        column = JOINTS[joint][1]
        holding = [t for t in trials if t.has(column)]
        stated = [t.sensors.velocity.get(joint) for t in holding]
        derivs = [s for s in stated if s is not None and s[0] == "derivative"]
        if not derivs:  # nothing stated, or tachometers: no known lag
            continue
        cutoffs = [float(s[1] or 0.0) for s in derivs]
        dts = [_dt(t) for t in holding]
        if len(derivs) < len(holding):
            n = len(holding) - len(derivs)
            warns.append(f"velocity_{joint}: {len(derivs)} of {len(holding)} trials state a "
                         f"derivative filter, {n} do not (or state another sensor); the "
                         "filter is not applied as known sensor dynamics")
        elif not _same(cutoffs):
            warns.append(f"velocity_{joint}: the trials state different derivative filters "
                         f"({', '.join(f'{c:g}' for c in sorted(set(cutoffs)))} Hz); none is "
                         "applied as known sensor dynamics")
        elif not _same(dts):
            warns.append(f"velocity_{joint}: the trials state one derivative filter but are "
                         "sampled at different intervals (the lag's half-sample part "
                         "differs); the filter is not applied as known sensor dynamics")
        else:
            fc, dt = float(np.mean(cutoffs)), float(np.mean(dts))
            tau = lag_of(fc, dt)
            effects.append(Effect("velocity_lag", joint, {"tau_v": tau}))
            rows.append({"joint": joint,
                         "source": f"trial metadata (velocity_{joint}: derivative {fc:g})",
                         "cutoff_hz": fc, "tau_v": tau, "tau_v_range": list(lag_range(fc, dt)),
                         "tau_v_chosen": "the range's upper end (not refined)"})
    return KnownSensors(tuple(effects), tuple(rows), tuple(warns))
