"""A prediction score that stays meaningful when free-run simulation is sensitive.

The paper scores a model by the fit of a free-run simulation of each validation trial. A
lightly damped mode (the swing's) or a motion that can settle on either side of a dead zone
(a wide backlash) makes free-run output error hang on small errors of the start or of the
effect's shape: a model that is right can score worse than one that is wrong. The score
here is the one identification's segmented stage minimises: each validation trial cut into
``SEGMENT_S`` segments, each simulated from the measured state at its start, and the
residual energy per channel against that residual's own noise floor.

The floor of a short simulation is not the free-run one: what a right model leaves is the
sensor noise of each sample plus its response to the noise of the measured start state and
of the measured torques over one segment. :class:`ShortSims` simulates that response with
``DRAWS`` draws of each column's own noise (its spectrum as
:func:`model.gap.pipeline.noise.estimate` finds it: stated, or fitted above the excitation
and extrapolated with its shape, coloured where it is; a torque column's on the column as
logged, as the free-run floor has it), so each channel is weighed by its
own noise here too (:func:`model.gap.pipeline.scores.weighted`), and the sensor noise's
share of the likelihood ratio's dof is its effective count on the decimated samples
(:meth:`~model.gap.pipeline.noise.NoiseSpectrum.dof_fraction`), not one a sample.
"""

from __future__ import annotations

import numpy as np

from ...core.configs import MEASURED, OUTPUTS
from ...core.errors import SimulationDiverged
from ...data.evaluate import simulate_trial
from ...data.starts import half_width, line_weights, window_of
from ...identification.residuals import ResidualProblem
from ...sim.simulate import simulate_batch
from .noise import COLUMN_BAND, FIT_BAND, INPUT_SEG_S, estimate, input_band
from .reading import as_logged, is_sampled, mean_of_pairs

__all__ = ["ShortSims", "SEGMENT_S", "DRAWS", "RESPONSE_DOF"]

SEGMENT_S = 10.0  # s, as identification's segments
DECIMATE = 10  # every k-th sample of a segment enters the score
DRAWS = 4  # noise draws of the floor
RESPONSE_DOF = 2.0  # dof a segment of the response to the start state's noise


class ShortSims:
    """Short simulations from measured states over the validation trials of one case
    (trials at different sample rates are cut and simulated rate by rate)."""

    def __init__(self, config: str, trials: list, baseline, *, seed: int = 0):
        self.config = config
        self.channels = [c for c in MEASURED[config] if any(t.has(c) for t in trials)]
        by_rate: dict = {}
        for t in trials:
            by_rate.setdefault(round(t.dt, 12), []).append(t)
        self.problems = [ResidualProblem(config, baseline, [], group,
                                         {c: 1.0 for c in MEASURED[config]},
                                         segment_s=SEGMENT_S, decimate=DECIMATE)
                         for group in by_rate.values()]
        self._chan = [np.concatenate([np.full(y.size, ch, dtype=object)
                                      for g in pr.groups for ch, y in g["ys"]])
                      for pr in self.problems]
        self._signal = self._signal_energy()
        self._floor, self.dof = self._floor_energy(baseline, np.random.default_rng(seed))

    def _signal_energy(self) -> dict:
        out = {c: 0.0 for c in self.channels}
        for pr in self.problems:
            for g in pr.groups:
                for ch, y in g["ys"]:
                    out[ch] += float(((y - y.mean()) ** 2).sum())
        return out

    def _levels(self, trial, params) -> tuple[dict, dict]:
        """(noise sigma, noise spectrum) of every column of ``trial`` (outputs and inputs);
        an output's from its residual against a free run of ``params`` (the motion
        removed, as the free-run floor has it), or from the column itself above
        ``COLUMN_BAND``'s lower edge if that run diverges; a start velocity the trial does
        not measure is the angle differenced over one sample, whose noise is
        sqrt(2) sigma_angle / dt."""
        try:
            sim = simulate_trial(trial, self.config, params)
        except SimulationDiverged:
            sim = None
        spec = {}
        for c in (*OUTPUTS, "tau_swing", "tau_gen"):
            if not trial.has(c):
                continue
            if c not in OUTPUTS:  # a torque column: above its excitation, as logged
                x = as_logged(trial, c)
                spec[c] = estimate(x, trial.dt, column=c, sensors=trial.sensors,
                                   band=input_band(x, trial.dt), seg_s=INPUT_SEG_S)
                continue
            if sim is not None:
                x, band = trial.get(c) - sim.channel(c), FIT_BAND
            else:
                x, band = trial.get(c), COLUMN_BAND
            spec[c] = estimate(x, trial.dt, column=c, sensors=trial.sensors, band=band)
        sd = {c: m.sd() for c, m in spec.items()}
        for ang, vel in (("theta_swing", "omega_swing"), ("theta_rel", "omega_rel")):
            if ang in sd and vel not in sd:
                sd[vel] = float(np.sqrt(2.0) * sd[ang] / trial.dt)
        return sd, spec

    @staticmethod
    def _input_draw(spec: dict, u: str, shape, rng, sampled: bool = False) -> np.ndarray:
        """A draw of input column ``u``'s noise, one record cut into the segments (through
        the two-tap mean for a trial read as samples, :mod:`.reading`)."""
        if u not in spec:
            return rng.normal(0.0, 0.0, shape)  # zeros, the random stream kept as it was
        if spec[u].power is None and spec[u].deriv is None and not spec[u].lines:
            d = spec[u].draws(shape, rng)  # white: the segments' draws as ever
            return mean_of_pairs(d) if sampled else d
        d = spec[u].draw(int(np.prod(shape)), rng)
        return (mean_of_pairs(d) if sampled else d).reshape(shape)

    def _floor_energy(self, params, rng) -> tuple[dict, dict]:
        """Per channel: the expected residual energy of a right model (see the module),
        and the effective degrees of freedom of that energy (:meth:`_dof`)."""
        out = {c: 0.0 for c in self.channels}
        white = {c: [0.0, 0] for c in self.channels}  # energy, samples
        smooth = {c: [0.0, 0] for c in self.channels}  # energy, segments
        for pr, g in ((p, g) for p in self.problems for g in p.groups):
            tr = pr.trials[g["trial"]]
            sd, spec = self._levels(tr, params)
            # a segment's start velocity is estimated over the trial's start window
            # (model.data.starts): its noise is that estimate's, not one sample's
            h = half_width(tr.dt, window_of(tr))
            start = {c: (spec[c].weighted_sd(line_weights(h, h))
                         if c.startswith("omega") and c in spec else v) for c, v in sd.items()}
            clean = self._run(tr, params, g["X0"], g["U_sw"], g["U_gen"])
            sampled = is_sampled(tr)  # its draws pass the two-tap mean
            resp = {ch: 0.0 for ch, _ in g["ys"]}
            for _ in range(DRAWS):
                X0 = g["X0"] + np.column_stack([rng.normal(0.0, start.get(c, 0.0), len(g["X0"]))
                                                for c in OUTPUTS])
                noisy = self._run(tr, params, X0,
                                  g["U_sw"] + self._input_draw(spec, "tau_swing",
                                                               g["U_sw"].shape, rng, sampled),
                                  g["U_gen"] + self._input_draw(spec, "tau_gen",
                                                                g["U_gen"].shape, rng, sampled))
                for ch in resp:
                    d = noisy[:, :, OUTPUTS.index(ch)] - clean[:, :, OUTPUTS.index(ch)]
                    d = d[np.all(np.isfinite(d), axis=1)]
                    if d.size:
                        resp[ch] += float((d ** 2).sum()) * len(g["X0"]) / d.shape[0] / DRAWS
            for ch, y in g["ys"]:
                # a segment's first sample is its measured start: no residual there
                w = sd.get(ch, 0.0) ** 2 * (y.size - y.shape[0])
                out[ch] += resp[ch] + w
                white[ch][0] += w
                # the sensor noise's effective count on these decimated samples
                frac = (spec[ch].dof_fraction(DECIMATE, y.shape[1] - 1, linear=True)
                        if ch in spec else 1.0)
                white[ch][1] += (y.size - y.shape[0]) * frac
                smooth[ch][0] += resp[ch]
                smooth[ch][1] += y.shape[0]
        return out, {c: self._dof(white[c], smooth[c]) for c in self.channels}

    @staticmethod
    def _dof(white, smooth) -> float:
        """The dof that weighs this channel's residual differences in a likelihood ratio
        (:func:`model.gap.pipeline.scores.log_odds`): the sensor noise part has its
        effective count (one a decimated sample when it is white), the response to the noise of the
        start state and of the torques is smooth over a
        segment (``RESPONSE_DOF`` a segment, a low count: in ``system`` the state has four
        components). A difference along the response's directions has the variance of
        both parts, so the weight is the conservative (e_w + e_r) / (e_w / n_w + e_r / n_r),
        below Satterthwaite's dof of the energy where the response matters."""
        (ew, nw), (er, nseg) = white, smooth
        denom = (ew / nw if nw else 0.0) + (er / (RESPONSE_DOF * nseg) if nseg else 0.0)
        return float((ew + er) / denom) if denom > 0 else 0.0

    def _run(self, trial, params, X0, U_sw, U_gen):
        sims, _ = simulate_batch(self.config, params, dt=trial.dt, x0=X0, tau_swing=U_sw,
                                 tau_gen=U_gen)
        return sims[:, ::DECIMATE]

    def energies(self, psets) -> list[dict]:
        """Per parameter set: channel -> (residual, floor, signal) energy, the layout of
        :func:`model.gap.pipeline.scores.energies`."""
        e = [{c: 0.0 for c in self.channels} for _ in psets]
        for pr, chan in zip(self.problems, self._chan):
            for k, r in enumerate(pr.residuals_for(list(psets))):
                for c in self.channels:
                    e[k][c] += float((r[chan == c] ** 2).sum())
        return [{c: (ek[c], self._floor[c], self._signal[c]) for c in self.channels}
                for ek in e]
