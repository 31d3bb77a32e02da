"""Identification on emulated trials (the full-length protocol runs are marked slow)."""

import dataclasses
import json
import pickle

import numpy as np
import pytest

import model
from model.data.bench import bench_trials
from model.identification import IdentifyOptions
from model.identification.fit import IdentificationCancelled, combination_values, identify
from model.reports.identify import result_document

EXPECTED_HIDDEN = {"swing": {"m_tot", "L_y", "L_x"}, "pendulum": {"m_2", "r_2"},
                   "system": {"m_1", "J_1", "L_y", "L_x", "r_y", "r_x", "m_2", "r_2"}}


def _check_recovery(config, res, truth):
    """2 % on every identifiable parameter and combination; returns the interval misses."""
    misses = []
    for n in res.free:
        if res.identifiable[n]:
            assert res.params[n] == pytest.approx(truth[n], rel=0.02), n
            lo, hi = res.ci95[n]
            if not lo <= truth[n] <= hi:
                misses.append(f"{n}: truth {truth[n]:.6g} outside [{lo:.6g}, {hi:.6g}]")
        else:
            assert any(n in w for w in res.warnings), f"{n} flagged without a warning"
    true_c = combination_values(config, truth.values)
    for c, v in res.combinations.items():
        if v["identifiable"]:
            assert v["estimate"] == pytest.approx(true_c[c], rel=0.02), c
            if abs(v["estimate"] - true_c[c]) > 1.96 * v["stderr"]:
                misses.append(f"{c}: {v['estimate']:.6g} vs {true_c[c]:.6g} +- "
                              f"{1.96 * v['stderr']:.3g}")
    # the structural unknowns are either held or flagged
    flagged = {n for n in res.free if not res.identifiable[n]}
    assert EXPECTED_HIDDEN[config] <= flagged | (set(res.params.names) - set(res.free))
    return misses


@pytest.mark.slow
@pytest.mark.parametrize("config", model.CONFIGS)
def test_recovers_the_truth_from_the_papers_initial_values(config):
    truth = model.default_params(config)
    trials = bench_trials(config, truth, seed=23)
    train = [trials[k] for k in ("train_1", "train_2", "train_3")]
    res = identify(config, train)
    misses = _check_recovery(config, res, truth)
    # the validation fit is limited only by sensor noise: the truth does no better
    doc = result_document(res, {"t1": train[0]}, {"validation": trials["validation"]})
    ceiling = model.score(trials["validation"], model.simulate_trial(
        trials["validation"], config, truth))
    for ch, fit in doc["fit"]["validation"][0]["nonlinear"].items():
        assert fit >= ceiling[ch]["fit_percent"] - 0.5, ch
    json.dumps(doc)  # serialisable as RESULT.json
    assert not misses, "truth outside the 95 % interval: " + "; ".join(misses)


@pytest.mark.slow
def test_interval_coverage_over_seeds():
    """The 95 % intervals cover at their nominal rate: the z-scores of pendulum's J_2, b_rel
    and mu_2 over eight seeds have an RMS near 1. Squaring the batch sums per channel
    (dropping the angle/velocity cross terms) made the intervals
    about 1.45x too narrow (z RMS about 1.7) on these seeds."""
    truth = model.default_params("pendulum")
    z = []
    for seed in range(1, 9):
        trials = bench_trials("pendulum", truth, seed=seed)
        res = identify("pendulum", [trials[k] for k in ("train_1", "train_2", "train_3")])
        for n in ("J_2", "b_rel", "mu_2"):
            lo, hi = res.ci95[n]
            z.append((res.params[n] - truth[n]) / ((hi - lo) / 3.92))
    z = np.array(z)
    assert np.sqrt(np.mean(z**2)) < 1.45, z.round(2)
    assert np.sum(np.abs(z) > 1.96) <= 3, z.round(2)


def test_batch_means_keeps_the_cross_channel_terms():
    """Two channels carrying the same error: the batch sum is 2 g, so B = 4 g g^T."""
    from types import SimpleNamespace

    from model.identification.uncertainty import batch_means

    rng = np.random.default_rng(0)
    m, p = 200, 2
    Jc, rc = rng.normal(size=(m, p)), rng.normal(size=m)
    J, r = np.vstack([Jc, Jc]), np.concatenate([rc, rc])
    problem = SimpleNamespace(groups=[{"ys": [("a", np.zeros(m)), ("b", np.zeros(m))]}])
    g = Jc.T @ rc
    np.testing.assert_allclose(batch_means(J, r, problem, chunk=m), 4 * np.outer(g, g))
    # two batches: their own terms plus half the lag-1 cross terms, both ways
    B = batch_means(J, r, problem, chunk=m // 2)
    g1, g2 = 2 * Jc[:100].T @ rc[:100], 2 * Jc[100:].T @ rc[100:]
    want = np.outer(g1, g1) + np.outer(g2, g2) + 0.5 * (np.outer(g1, g2) + np.outer(g2, g1))
    np.testing.assert_allclose(B, want)
    assert np.all(np.linalg.eigvalsh(B) >= -1e-9)


def test_short_pendulum_identification_and_flags():
    truth = model.default_params("pendulum")
    trials = bench_trials("pendulum", truth, seed=5, duration=120.0)
    train = [trials[k] for k in ("train_1", "train_2", "train_3")]
    res = identify("pendulum", train, IdentifyOptions(free=["J_2", "b_rel", "mu_2", "m_2", "r_2"]))
    assert res.params["J_2"] == pytest.approx(truth["J_2"], rel=0.02)
    assert res.params["b_rel"] == pytest.approx(truth["b_rel"], rel=0.02)
    assert not res.identifiable["m_2"] and not res.identifiable["r_2"]
    assert any("m_2*r_2" in w for w in res.warnings)
    assert res.combinations["m_2*r_2"]["estimate"] == pytest.approx(
        truth["m_2"] * truth["r_2"], rel=0.02)
    assert "segmented" in res.method and "full-length" in res.method
    rows = {r["name"]: r for r in res.table()}
    assert rows["k_backlash"]["free"] is False and rows["k_backlash"]["stderr"] is None
    # the standard errors are the size of the real errors, not an order too small (here the
    # errors are 2.0, 0.4 and 0.2 standard errors)
    for n in ("J_2", "b_rel", "mu_2"):
        row = rows[n]
        assert row["identifiable"] and abs(row["estimate"] - truth[n]) < 4 * row["stderr"], n


def test_cancel_stops_between_simulation_chunks(monkeypatch):
    trials = bench_trials("pendulum", seed=2, duration=60.0)
    calls = {"n": 0, "after": 0, "flag": False}
    import model.identification.residuals as mi

    real = mi.simulate_batch

    def counting(*a, **k):
        if calls["flag"]:
            calls["after"] += 1
        return real(*a, **k)

    monkeypatch.setattr(mi, "simulate_batch", counting)

    def cancel():
        calls["n"] += 1
        if calls["n"] >= 3:
            calls["flag"] = True
        return calls["flag"]

    with pytest.raises(IdentificationCancelled):
        identify("pendulum", [trials["train_1"]], cancel=cancel)
    assert calls["after"] == 0  # nothing more was simulated once the flag was up


def test_diverging_model_gives_a_clear_error():
    trials = bench_trials("pendulum", seed=2, duration=20.0)
    init = model.initial_params("pendulum").replace(J_2=1e-5, bounds={"J_2": (1e-6, 1.0)})
    with pytest.raises(model.SimulationDiverged, match="diverges at the starting parameters"):
        identify("pendulum", [trials["train_1"]], IdentifyOptions(free=["J_2", "b_rel"]), init=init)


def test_options_are_checked_once_frozen_and_travel_to_workers():
    """Bad settings fail when the options are made, before any simulation; the options
    cannot be changed afterwards (one identification's settings are one value), their
    sequences are tuples, and they survive pickling (identify_many ships them to Dask)."""
    for kw, msg in [(dict(method="fast"), "unknown method 'fast'"),
                    (dict(moved_iterations=0), "moved_iterations must be a whole number"),
                    (dict(moved_iterations=2.0), "moved_iterations must be a whole number"),
                    (dict(segment_stride=0), "segment_stride must be a whole number"),
                    (dict(free=["J_2"], fixed=["b_rel"]), "give free or fixed, not both"),
                    (dict(weights={"omega_rel": -1.0}), "weight for 'omega_rel' must be >= 0"),
                    (dict(weights={"omega_rel": float("nan")}), "must be >= 0")]:
        with pytest.raises(model.ConfigError, match=msg):
            IdentifyOptions(**kw)
    opts = IdentifyOptions(free=["J_2", "b_rel"], weights={"omega_rel": 0.5})
    assert opts.free == ("J_2", "b_rel") and opts.fixed is None
    with pytest.raises(dataclasses.FrozenInstanceError):
        opts.max_iterations = 3
    assert pickle.loads(pickle.dumps(opts)) == opts
    assert opts != dataclasses.replace(opts, weights={"omega_rel": 0.25})
    assert hash(opts) == hash(IdentifyOptions(free=("J_2", "b_rel"), weights={}))
    trials = bench_trials("pendulum", seed=2, duration=10.0)
    with pytest.raises(model.ConfigError, match="'theta_swing': not a measured channel"):
        identify("pendulum", [trials["train_1"]], IdentifyOptions(weights={"theta_swing": 1.0}))
    with pytest.raises(TypeError, match="IdentifyOptions"):
        identify("pendulum", [trials["train_1"]], {"free": ["J_2"]})


def test_bad_requests():
    trials = bench_trials("swing", seed=2, duration=10.0)
    with pytest.raises(model.ParameterError, match="unknown free parameter 'm_9'"):
        identify("swing", [trials["train_1"]], IdentifyOptions(free=["m_9"]))
    with pytest.raises(model.ConfigError, match="no theta_rel"):
        identify("pendulum", [trials["train_1"]])


def test_the_jacobian_reuses_the_evaluation_at_its_point_and_nothing_else():
    """least_squares asks for the Jacobian where it just evaluated: that evaluation is
    reused (one simulation per column, not one more), a new point is simulated afresh, and a
    caller that changes a returned vector does not change what the next call returns."""
    from model.identification.residuals import ResidualProblem, default_weights

    p = model.default_params("pendulum")
    tr = bench_trials("pendulum", p, seed=4, duration=30.0)["train_1"]
    w = default_weights([tr], ["theta_rel", "omega_rel"])
    prob = ResidualProblem("pendulum", p, ["J_2", "b_rel"], [tr], w, segment_s=10.0,
                           decimate=20, label="test", jacobian="fd")
    z = prob.z_init.copy()
    r0 = prob.fun(z)
    n = prob.simulations
    J = prob.jac(z)
    assert prob.simulations == 3 * n  # + two columns, one run of each segment per column
    sens = ResidualProblem("pendulum", p, ["J_2", "b_rel"], [tr], w, segment_s=10.0,
                           decimate=20, label="test", jacobian="sensitivity")
    sens.fun(z)
    Js = sens.jac(z)
    assert sens.simulations == 2 * n  # one augmented run per segment, whatever the columns
    np.testing.assert_allclose(Js, J, rtol=0, atol=2e-3 * np.abs(J).max())
    r0[:] = 0.0
    np.testing.assert_array_equal(prob.fun(z), prob.fun(z.copy()))
    assert np.any(prob.fun(z) != 0.0)
    z2 = z * 1.01
    r2 = prob.fun(z2)
    assert prob.simulations == 4 * n and not np.allclose(r2, prob.fun(z))
    # the cached point is a copy: changing z after the call does not fool the cache
    z3 = z.copy()
    r3 = prob.fun(z3)
    z3 *= 1.02
    assert not np.array_equal(prob.fun(z3), r3)
    assert J.shape == (r0.size, 2) and np.all(np.isfinite(J))


@pytest.mark.parametrize("jacobian", ["fd", "sensitivity"])
def test_solve_skips_only_the_jacobian_the_optimiser_never_uses(jacobian):
    """model.identification.residuals.solve ends at the same point as least_squares with
    every Jacobian, one Jacobian (a run of every segment per parameter, or one augmented run
    per segment) cheaper."""
    from scipy.optimize import least_squares

    from model.identification.residuals import ResidualProblem, default_weights, solve

    p = model.default_params("pendulum")
    tr = bench_trials("pendulum", p.replace(b_rel=p["b_rel"] * 1.3), seed=6,
                      duration=30.0)["train_1"]
    w = default_weights([tr], ["theta_rel", "omega_rel"])

    def problem():
        return ResidualProblem("pendulum", p, ["J_2", "b_rel", "mu_2"], [tr], w,
                               segment_s=10.0, decimate=20, label="test", jacobian=jacobian)

    for nfev in (1, 3):
        ref_prob, prob = problem(), problem()
        ref = least_squares(ref_prob.fun, ref_prob.z_init, jac=ref_prob.jac,
                            bounds=ref_prob.bounds, method="trf", x_scale="jac",
                            max_nfev=nfev, ftol=1e-6, xtol=1e-8, gtol=1e-8)
        sol = solve(prob, nfev, ftol=1e-6)
        np.testing.assert_array_equal(sol.x, ref.x)
        assert sol.nfev == ref.nfev == nfev
        per_jacobian = (3 if jacobian == "fd" else 1) * prob.n_runs
        saved = ref_prob.simulations - prob.simulations
        # the first Jacobian is needed to start; after that the last one is skipped
        assert saved == (per_jacobian if nfev > 1 else 0)
    assert not np.array_equal(sol.x, prob.z_init)  # it did move toward the truth


def _bound_pushing_start():
    """Pendulum trials and a start whose held m_2 pushes r_2 onto its upper bound: the
    data want m_2*r_2 = 1.18, and 13.91 * 0.083 is 1.15."""
    trials = bench_trials("pendulum", seed=5, duration=60.0)
    init = model.initial_params("pendulum").replace(
        r_2=0.08, bounds={"r_2": (0.07, 0.083), "m_2": (10.0, 20.0)})
    return [trials["train_1"], trials["train_2"]], init


@pytest.mark.parametrize("worse", [False, True])
def test_a_mass_move_is_kept_only_if_it_lowers_the_cost(monkeypatch, worse):
    """r_2 on its bound: m_2 is moved (m_2*r_2 kept) and the segmented stage refitted. The
    refit is kept when its cost is lower; when it is higher (forced here by reporting a
    higher cost for it), the fit before the move carries on with m_2 where it was."""
    import scipy.optimize

    train, init = _bound_pushing_start()
    real = scipy.optimize.least_squares
    calls = []

    def spy(fun, x0, *a, **k):
        sol = real(fun, x0, *a, **k)
        calls.append(sol)
        if worse and len(calls) == 2:  # the stage after the first move
            sol.cost = calls[0].cost * 10.0
        return sol

    monkeypatch.setattr(scipy.optimize, "least_squares", spy)
    res = identify("pendulum", train, IdentifyOptions(max_iterations=15, refine_iterations=2,
                                                      moved_iterations=3), init=init)
    moved = [st for st in res.stages if "masses moved" in st["stage"]]
    assert moved, [st["stage"] for st in res.stages]
    full = next(st for st in res.stages if st["stage"] == "full")
    if worse:
        assert len(moved) == 1 and "rejected" in moved[0]["status"]
        # the full-length stage started from the fit on the bound (r_2 still there, so
        # hardly better), not from the moved one; the masses are then released
        assert full["cost"] > 0.5 * res.stages[0]["cost"]
        assert res.stages[-1]["stage"] == "full, masses released"
        assert "tried and undone" in res.method
    else:
        assert "rejected" not in moved[0]["status"]
        assert moved[0]["cost"] < 0.01 * res.stages[0]["cost"]
        assert full["cost"] < 0.01 * res.stages[0]["cost"]
        assert res.params["m_2"] != init["m_2"]
        assert "held masses moved" in res.method


def test_a_paying_move_cut_off_at_its_probe_cap_is_finished():
    """A moved rerun gets ``moved_iterations`` to show that it lowers the cost; one that
    lowers it by more than 1 % but was cut off there runs on (swing benchmark cases 14 and 23: a
    half-converged move left the full-length stage on a length bound, and the gap
    diagnosis called a plain quadratic drag 'unexplained'). A probe that barely moves the
    cost is not continued."""
    train, init = _bound_pushing_start()
    res = identify("pendulum", train, IdentifyOptions(max_iterations=15, refine_iterations=2,
                                                      moved_iterations=2), init=init)
    names = [st["stage"] for st in res.stages]
    i = names.index("segmented, masses moved")
    probe, rest = res.stages[i], res.stages[i + 1]
    assert probe["iterations"] == 2 and "rejected" not in probe["status"], names
    assert probe["cost"] < 0.5 * res.stages[0]["cost"]
    assert rest["stage"] == "segmented, masses moved, continued", names
    # it converged within the rest of the stage's budget (15 - 2), and finishing the move
    # paid: the probe's fit was still far from the minimum
    assert rest["iterations"] < 13 and "termination condition" in rest["status"], rest
    assert rest["cost"] < 0.1 * probe["cost"]
    full = next(st for st in res.stages if st["stage"] == "full")
    assert full["cost"] < 0.01 * res.stages[0]["cost"]
    assert "held masses moved" in res.method
    # one iteration lowers the cost by 0.001 % here: no continuation, the probe's fit kept
    res1 = identify("pendulum", train, IdentifyOptions(max_iterations=15, refine_iterations=2,
                                                       moved_iterations=1), init=init)
    names1 = [st["stage"] for st in res1.stages]
    assert "segmented, masses moved" in names1
    assert not any("continued" in n for n in names1), names1


def test_a_capped_last_stage_is_differentiated_again_only_for_the_uncertainty():
    """A stage stopped at its cap is not differentiated again at its end; the last one is,
    for the uncertainty (one Jacobian of the full-length problem). Without it
    (final_jacobian=False, the gap diagnosis) the estimates are the same, the sizes of
    the uncertainty are NaN and a warning says why."""
    train, init = _bound_pushing_start()
    opts = IdentifyOptions(max_iterations=15, refine_iterations=2, moved_iterations=2)
    full = identify("pendulum", train, opts, init=init)
    quick = identify("pendulum", train, dataclasses.replace(opts, final_jacobian=False),
                     init=init)
    assert full.stages[-1]["iterations"] == 2 and "maximum" in full.stages[-1]["status"]
    assert quick.params.to_dict() == full.params.to_dict()
    assert [st["cost"] for st in quick.stages] == [st["cost"] for st in full.stages]
    assert all(np.isfinite(full.stderr[n]) and full.stderr[n] > 0 for n in full.free)
    assert all(np.isnan(quick.stderr[n]) for n in quick.free)
    assert any("uncertainty not computed" in w for w in quick.warnings)
    assert not any("uncertainty not computed" in w for w in full.warnings)
    assert not any("determined only" in w for w in quick.warnings)
    # the saving is the last stage's Jacobian (a run per free parameter and trial) and the
    # held masses' consider columns
    saved = full.simulations - quick.simulations
    assert saved % len(train) == 0 and saved >= len(full.free) * len(train), saved
