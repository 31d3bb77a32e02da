"""The residual problem batches runs across trials without mixing them up."""

import numba
import numpy as np
import pytest

import model
from model.data.bench import bench_trials
from model.core.configs import MEASURED
from model.identification.residuals import ResidualProblem, default_weights
from model.sim.simulate import simulate_batch


@pytest.mark.parametrize("seg_s", [None, 10.0])
def test_runs_batched_across_trials_each_get_their_own_trial(seg_s):
    """Trials of equal length are simulated in one batch (the cores share the work); every
    run must still use its own trial's inputs and starting state, and the residuals come
    back in trial, channel, segment order, as one run at a time gives them."""
    p = model.default_params("pendulum")
    long = bench_trials("pendulum", p, seed=3, duration=30.0)
    short = bench_trials("pendulum", p, seed=5, duration=20.0)["train_1"]
    trials = [long["train_1"], short, long["train_2"]]  # two lengths, interleaved
    w = default_weights(trials, ["theta_rel", "omega_rel"])
    prob = ResidualProblem("pendulum", p, ["J_2", "b_rel"], trials, w, segment_s=seg_s,
                           decimate=20, label="test")
    psets = [p, p.replace(b_rel=p["b_rel"] * 1.5), p.replace(J_2=p["J_2"] * 0.9)]
    got = prob.residuals_for(psets)
    assert len(prob._batches()) == (2 if seg_s is None else 1)
    for k, ps in enumerate(psets):
        want = []
        for g in prob.groups:
            runs = []
            for r in range(g["X0"].shape[0]):
                out, _ = simulate_batch("pendulum", ps, tau_swing=g["U_sw"][r],
                                        tau_gen=g["U_gen"][r], dt=prob.dt, x0=g["X0"][r:r + 1])
                runs.append(out[0, ::20])
            for (ch, y), wt in zip(g["ys"], g["ws"]):
                j = ("theta_swing", "theta_rel", "omega_swing", "omega_rel").index(ch)
                want.append(((np.stack([o[:, j] for o in runs]) - y) * wt).ravel())
        np.testing.assert_array_equal(got[k], np.concatenate(want))
    assert not np.array_equal(got[0], got[1])


@pytest.mark.parametrize("seg_n,n_jobs", [(600_000, 45), (600_000, 3), (10_000, 7),
                                          (10_000, 2000), (1, 1)])
def test_batch_calls_keep_every_core_busy(seg_n, n_jobs):
    """Runs per call are a multiple of the cores, never more calls than needed at about a
    second each, and the calls are balanced (the last is not a lone straggler)."""
    p = model.default_params("system")
    tr = bench_trials("system", p, seed=3, duration=5.0)["train_1"]
    w = default_weights([tr], list(MEASURED["system"]))
    prob = ResidualProblem("system", p, ["J_2"], [tr], w, segment_s=None, decimate=20,
                           label="test")
    cores = numba.get_num_threads()
    chunk = prob._chunk(seg_n, n_jobs)
    calls = -(-n_jobs // chunk)
    per_run = seg_n * 2.5e-7 * 2.0
    second = max(1, int(1.0 / per_run))
    assert chunk % cores == 0
    assert calls <= -(-n_jobs // second)
    assert n_jobs - (calls - 1) * chunk > chunk - 2 * cores or calls == 1


def test_a_problem_from_options_takes_its_settings_from_them():
    """Segment length, decimation, stride and regularisation come from the options (their
    defaults live there only); a full-length problem is one run per trial, every sample
    decimated the same way, and ``regularised=False`` drops the regularisation rows."""
    from model.identification.options import IdentifyOptions

    p = model.default_params("pendulum")
    tr = bench_trials("pendulum", p, seed=3, duration=30.0)["train_1"]
    w = default_weights([tr], ["theta_rel", "omega_rel"])
    opts = IdentifyOptions(segment_s=5.0, decimate=10, segment_stride=2, regularisation=1e-4)
    seg = ResidualProblem.from_options("pendulum", p, ["J_2"], [tr], w, opts, label="s")
    n_seg = tr.n // int(round(5.0 / tr.dt))
    assert seg.groups[0]["seg_n"] == int(round(5.0 / tr.dt))
    assert seg.n_runs == -(-n_seg // 2) and seg.decim == 10 and seg.reg == 1e-4
    full = ResidualProblem.from_options("pendulum", p, ["J_2"], [tr], w, opts,
                                        full_length=True, decimate_factor=3,
                                        regularised=False)
    assert full.n_runs == 1 and full.groups[0]["seg_n"] == tr.n
    assert full.decim == 30 and full.reg == 0.0
    default = ResidualProblem.from_options("pendulum", p, ["J_2"], [tr], w,
                                           IdentifyOptions())
    assert default.reg == IdentifyOptions().regularisation
    with pytest.raises(TypeError):
        ResidualProblem("pendulum", p, ["J_2"], [tr], w, 10.0, 20)  # settings by name only
