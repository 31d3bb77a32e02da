"""Gap diagnosis, "Where": the residual against its noise floor (model.gap.pipeline.where,
model.gap.pipeline.floor)."""

import json

import numpy as np
import pytest

import model
from model.data.bench import SensorModel, bench_trials, protocol_inputs
from model.core.effects import Effect
from model.gap.pipeline.floor import noise_floor
from model.gap.pipeline.where import describe, where_splits
from model.data.trials import Trial

SEED, DURATION = 3, 60.0  # multisine: period 24 s, 2.5 periods
SENSOR = SensorModel()


def _analyse(config, trials, baseline, method="auto"):
    sims = {k: model.simulate_trial(tr, config, baseline) for k, tr in trials.items()}
    floors = {k: noise_floor(tr, sims[k], config, baseline, method=method)
              for k, tr in trials.items()}
    role_of = {k: "validation" if k == "validation" else "train" for k in trials}
    where = where_splits(config, trials, sims, floors, role_of=role_of, params=baseline)
    return sims, floors, where


@pytest.fixture(scope="module")
def truth_runs():
    """Emulated trials of the plain model, analysed with the truth as baseline."""
    out = {}
    for config in ("pendulum", "system"):
        p = model.default_params(config)
        trials = bench_trials(config, p, seed=SEED, duration=DURATION)
        method = "periodic" if config == "system" else "auto"
        out[config] = (p, trials, *_analyse(config, trials, p, method))
    return out


@pytest.fixture(scope="module")
def damping_run(truth_runs):
    """system trials of the plain model, baseline with 20 % less pendulum damping."""
    p, trials = truth_runs["system"][:2]
    return _analyse("system", trials, p.replace(b_rel=0.8 * p["b_rel"]))[2]


@pytest.fixture(scope="module")
def drag_run():
    """pendulum trials with quadratic drag on the pendulum joint, plain baseline."""
    p = model.default_params("pendulum")
    truth = p.replace(effects=[Effect("quadratic_drag", "pendulum", {"c_q": 0.05})])
    trials = bench_trials("pendulum", truth, seed=SEED, duration=DURATION)
    return _analyse("pendulum", trials, p)[2]


def _row(where, channel, role):
    (row,) = [r for r in where["channels"] if r["channel"] == channel and r["role"] == role]
    return row


def _sensor_sigma(channel):
    if channel.startswith("omega"):
        return SENSOR.velocity_sigma(channel)
    return SENSOR.quantum(channel) / np.sqrt(12.0)


@pytest.mark.parametrize("config, method", [("pendulum", "stated"), ("system", "periodic")])
def test_truth_baseline_is_at_the_floor(truth_runs, config, method):
    floors, where = truth_runs[config][3:]
    assert {f["method"] for fl in floors.values() for f in fl.values()} == {method}
    assert not any(r["significant"] for r in where["channels"])
    assert where["significant"] is False
    assert where["dominant"] == []
    assert describe(where) == "the residual is within the noise floor"
    for ch in model.MEASURED[config]:
        ratio = _row(where, ch, "all")["ratio_to_floor"]
        lo, hi = (0.75, 1.33) if ch.startswith("omega") else (0.5, 2.0)
        assert lo < ratio < hi, (ch, ratio)


@pytest.mark.parametrize("config", ["pendulum", "system"])
def test_floor_is_sensor_noise_plus_transducer_noise_response(truth_runs, config):
    """Above 50 Hz the floor is the velocity sensor's white noise; in total it is that
    plus the response to the torque transducers' noise (which the sensor noise alone
    misses: on these trials it adds some 10-80 % to the velocity variance)."""
    p, trials, _, floors, _ = truth_runs[config]
    inputs = {name: u for name, u, _ in protocol_inputs(config, seed=SEED, duration=DURATION,
                                                        truth=p)}
    sigma_in = {"tau_swing": SENSOR.torque_noise_swing, "tau_gen": SENSOR.torque_noise_gen}
    rng = np.random.default_rng(7)
    x0 = model.equilibrium(config, p)
    pooled = {}
    for name, trial in trials.items():
        u = inputs[name]
        noisy = {r: v + rng.normal(0.0, sigma_in[r], v.size) for r, v in u.items()}
        clean = model.simulate(config, p, dt=trial.dt, x0=x0, **u)
        pert = model.simulate(config, p, dt=trial.dt, x0=x0, **noisy)
        for ch in ("omega_swing", "omega_rel"):
            if ch not in floors[name]:
                continue
            fl, sigma = floors[name][ch], _sensor_sigma(ch)
            hf = (fl["psd_f"] >= 50) & (fl["psd_f"] <= 400)
            white = 2.0 * sigma**2 * trial.dt  # one-sided PSD of white noise of RMS sigma
            assert np.mean(fl["psd"][hf]) == pytest.approx(white, rel=0.1)
            assert fl["variance"] > 1.05 * sigma**2
            transmitted = np.var((pert.channel(ch) - clean.channel(ch))[trial.n // 5:])
            a, b = pooled.get(ch, (0.0, 0.0))
            pooled[ch] = (a + fl["variance"], b + sigma**2 + transmitted)
    assert pooled
    for ch, (floor_var, expected) in pooled.items():
        assert floor_var / expected == pytest.approx(1.0, abs=0.3), ch


def test_wrong_damping_is_found_on_the_pendulum_velocity(damping_run):
    where = damping_run
    row = _row(where, "omega_rel", "validation")
    assert row["significant"] and row["ratio_to_floor"] > 10
    assert where["significant"] is True
    assert where["dominant"][0] == "pendulum velocity (omega_rel)"
    assert describe(where) == "; ".join(where["dominant"])
    assert where["dominant"][1].endswith(" Hz")
    for ch in model.MEASURED["system"]:
        shares = [b["energy_share"] for b in where["bands"] if b["channel"] == ch]
        assert len(shares) == 10 and sum(shares) == pytest.approx(1.0, abs=1e-9)
        speed = [g for g in where["regimes"]
                 if g["channel"] == ch and g["variable"].startswith("|omega")]
        assert len(speed) == 4
        assert sum(g["sample_share"] for g in speed) == pytest.approx(1.0)
        assert sum(g["energy_share"] for g in speed) == pytest.approx(1.0)
        assert any(g["variable"] == "|theta_mag|" for g in where["regimes"])
        for trial in ("train_1", "validation"):
            win = [w for w in where["windows"] if w["channel"] == ch and w["trial"] == trial]
            assert len(win) == 10 and sum(w["energy_share"] for w in win) == pytest.approx(1)
            assert win[0]["t0"] == 0.0 and win[-1]["t1"] == pytest.approx(DURATION)
    # the residual of a damping error lies where the pendulum moves: 0.3-1 Hz
    bands = [b for b in where["bands"] if b["channel"] == "omega_rel"]
    assert sum(b["energy_share"] for b in bands if 0.3 <= b["lo"] < 1.0) > 0.8


def test_quadratic_drag_is_found_at_high_pendulum_speed(drag_run):
    where = drag_run
    assert _row(where, "omega_rel", "validation")["significant"]
    dom = where["dominant"]
    assert len(dom) == 3 and dom[0].startswith("pendulum ")
    speed = [g for g in where["regimes"]
             if g["channel"] == "omega_rel" and g["variable"] == "|omega_rel|"]
    top = max(speed, key=lambda g: g["concentration"])
    assert (top["lo"], top["hi"]) == (1.0, None)  # |omega_rel| > 1 rad/s
    assert top["concentration"] > 1.3 and top["significant"]
    if dom[0] == "pendulum velocity (omega_rel)":
        assert dom[2] == "at |omega_rel| > 1 rad/s"


def _plain(x):
    if isinstance(x, dict):
        return all(isinstance(k, str) and _plain(v) for k, v in x.items())
    if isinstance(x, list):
        return all(_plain(v) for v in x)
    return x is None or type(x) in (str, bool, int, float)


def test_everything_is_json(truth_runs, damping_run, drag_run):
    wheres = [damping_run, drag_run] + [r[4] for r in truth_runs.values()]
    for where in wheres:
        json.dumps(where, allow_nan=False)
        assert _plain(where)
        assert set(where) >= {"channels", "bands", "regimes", "windows", "dominant",
                              "significant"}


def test_method_falls_back_to_stated(truth_runs):
    p, trials, sims, _, _ = truth_runs["system"]
    tr = trials["validation"]
    for meta in ({}, {"period_s": "30"}):  # no period; too few whole periods
        other = Trial(tr.t, tr.columns, metadata=meta, config="system")
        fl = noise_floor(other, sims["validation"], "system", p)
        assert {f["method"] for f in fl.values()} == {"stated"}
        assert set(fl) == set(model.MEASURED["system"])
        for f in fl.values():  # the start transient by its samples' energy, the rest the PSD's
            rest = np.trapezoid(f["psd"] - f["start_psd"], f["psd_f"])
            # (the broadband part above the fit band is the observed spectrum, linear
            # between its 1 Hz bins: integrated on another grid it differs by ~1e-6)
            assert f["variance"] == pytest.approx(rest + f["start_variance"], rel=1e-4)


def test_auto_floor_takes_the_lower_estimate(truth_runs):
    p, trials, sims = truth_runs["system"][:3]
    tr = trials["validation"]
    from model.gap.pipeline.floor import _stated_floor

    per = noise_floor(tr, sims["validation"], "system", p, method="periodic")
    st = noise_floor(tr, sims["validation"], "system", p, method="stated")
    auto = noise_floor(tr, sims["validation"], "system", p)
    m = round(float(tr.metadata["period_s"]) / tr.dt)
    res = {c: tr.get(c) - sims["validation"].channel(c) for c in st}
    st_m = _stated_floor(tr, sims["validation"], "system", p, res, list(st), 0, m)
    for ch in auto:
        # the periodic floor gets the start transient the stated one carries, less what
        # the last two periods' difference holds of it
        add = st_m[ch]["start_variance"] - st_m[ch]["start_periodic_variance"]
        assert 0 < st_m[ch]["start_periodic_variance"] < st_m[ch]["start_variance"]
        assert st_m[ch]["variance"] == pytest.approx(st[ch]["variance"], rel=1e-12)
        with_start = per[ch]["variance"] + add
        assert auto[ch]["variance"] == pytest.approx(min(with_start, st[ch]["variance"]),
                                                     rel=1e-12)
        if auto[ch]["method"] == "periodic":  # computed, so no loss of the estimate's dof
            assert np.all(auto[ch]["dof"] >= per[ch]["dof"] - 1e-9)
    with pytest.raises(ValueError, match="not periodic"):
        noise_floor(Trial(tr.t, tr.columns, {}, (), "system"),
                    sims["validation"], "system", p, method="periodic")


@pytest.fixture(scope="module")
def swing_truth_runs():
    """Full-length swing protocols of the plain model at their truth, for three hidden
    draws of the parameters (seed 1007 was a false alarm of the single-draw floor)."""
    from model.gap.selfcheck.cases import draw_case

    out = {}
    for seed in (1007, 2101, 2102):
        truth = draw_case("swing", seed, kind="none")["truth"]
        trials = bench_trials("swing", truth, seed=seed)
        out[seed] = (truth, trials, *_analyse("swing", trials, truth))
    return out


def test_the_swing_residual_at_the_truth_is_within_the_floor(swing_truth_runs):
    # the transducer noise excites the swing's lightly damped mode: its share of the
    # residual is narrow-band, about ten dof per trial, and varies two-fold between noise
    # draws; a floor from one draw, or tests that assume a broadband residual, call that
    # a model error
    for seed, (truth, trials, sims, floors, where) in swing_truth_runs.items():
        assert not where["significant"], seed
        for c in ("theta_swing", "omega_swing"):
            row = _row(where, c, "validation")
            assert row["ratio_to_floor"] < row["threshold"], (seed, c)
            fl = floors["validation"][c]
            assert fl["method"] == "stated" and fl["draws"] == 8
            n = trials["validation"].n
            assert fl["energy_dof"] < 0.001 * n  # far from one dof per sample


def test_the_stated_floor_hardly_depends_on_its_noise_draws(swing_truth_runs):
    truth, trials, sims = swing_truth_runs[2101][:3]
    tr, sim = trials["validation"], sims["validation"]
    a = noise_floor(tr, sim, "swing", truth, seed=11, method="stated")
    b = noise_floor(tr, sim, "swing", truth, seed=12, method="stated")
    for c in ("theta_swing", "omega_swing"):
        assert a[c]["variance"] / b[c]["variance"] == pytest.approx(1.0, abs=0.3), c


@pytest.mark.parametrize("shape, dt, seg_s", [((30001,), 1e-3, 2.0), ((2, 3, 5003), 0.01, 7.0),
                                              ((4, 999), 1e-3, 0.251), ((50,), 1e-3, 20.0)])
def test_the_welch_estimate_is_scipys(shape, dt, seg_s):
    """The vectorised Welch estimate equals scipy's with the same options (odd and even
    segment lengths, leading axes, a record shorter than one segment)."""
    from scipy import signal

    from model.gap.pipeline.floor import welch

    x = np.random.default_rng(5).standard_normal(shape) + 0.3
    f, p, k = welch(x, dt, seg_s)
    nper = int(min(shape[-1], max(8, round(seg_s / dt))))
    f_ref, p_ref = signal.welch(x, fs=1.0 / dt, window="hann", nperseg=nper,
                                noverlap=nper // 2, detrend=False, axis=-1)
    assert p.shape == p_ref.shape
    np.testing.assert_allclose(f, f_ref)
    np.testing.assert_allclose(p, p_ref, rtol=1e-10, atol=1e-14 * p_ref.max())
    assert k == 1 + (shape[-1] - nper) // (nper - nper // 2)


def test_the_stated_floor_reuses_the_baseline_run_only_when_it_started_there(monkeypatch):
    """The noise-free run of the floor is the baseline simulation itself when that started
    from the same state (8 noisy runs, not 9); a baseline run from elsewhere (here the
    equilibrium) is not a valid reference, so the noise-free run is simulated again, and
    the transducer-noise response comes out the same either way."""
    import model.gap.pipeline.floor as gf
    from model.data.evaluate import simulate_trial

    p = model.default_params("pendulum")
    tr = bench_trials("pendulum", p, seed=8, duration=30.0)["train_1"]
    rows = []
    real = gf.simulate_batch

    def counting(*a, **k):
        out = real(*a, **k)
        rows.append(out[0].shape[0])
        return out

    monkeypatch.setattr(gf, "simulate_batch", counting)
    here = simulate_trial(tr, "pendulum", p)
    elsewhere = simulate_trial(tr, "pendulum", p, x0="equilibrium")
    assert not np.array_equal(here.x0, elsewhere.x0)
    a = noise_floor(tr, here, "pendulum", p, seed=1, method="stated")
    b = noise_floor(tr, elsewhere, "pendulum", p, seed=1, method="stated")
    # +- one sigma on each measured start value, for the run from the first sample only
    starts = 2 * len(model.MEASURED["pendulum"])
    assert rows == [gf.FLOOR_DRAWS + starts, gf.FLOOR_DRAWS + 1]
    for c in a:
        # the channel's own noise is fitted on each residual (with the draws' response as
        # a known part of it): the rest of the floor is the same either way
        sensor_a, sensor_b = a[c]["sensor_psd"], b[c]["sensor_psd"]
        np.testing.assert_allclose(a[c]["psd"] - sensor_a - a[c]["start_psd"],
                                   b[c]["psd"] - sensor_b, rtol=1e-9,
                                   atol=1e-12 * float(sensor_a.max()))
        assert a[c]["start_variance"] > 0 and b[c]["start_variance"] == 0
        assert a[c]["draws"] == b[c]["draws"] == gf.FLOOR_DRAWS


def test_the_floor_carries_the_free_run_start_from_a_noisy_first_sample():
    """A free run starts from the first measured sample (here its velocity over the first
    5 ms, as the diagnosis reads it; trials start at rest), whose velocity noise the swing's lightly damped mode carries for minutes (the false alarm of matrix case 89: 25-bit
    angles, x3.4 velocity noise). The floor's start part is the response to a one-sigma
    start error; on trials that start at rest, the residual energy at the truth is the
    rest of the floor plus that part scaled by the actual (first sample / sigma)^2, and
    without it the residual is well above the floor."""
    from model.data.bench import emulate
    from model.gap.selfcheck.cases import draw_case
    from model.gap.pipeline.floor import white_level
    from model.data.starts import (START_HALF_S, half_width, line_weights, velocity_at,
                                   with_start_window)

    truth = draw_case("swing", 4242, kind="none")["truth"]
    name, u, _ = protocol_inputs("swing", seed=4, duration=120.0, truth=truth)[0]
    sensor = SensorModel(noise_scale={"omega_swing": 3.4, "tau_swing": 0.3})
    res_e, predicted, z2, rest = [], [], [], []
    for k in range(12):
        tr = with_start_window(emulate("swing", truth, seed=100 + k, sensor=sensor, **u))
        sim = model.simulate_trial(tr, "swing", truth)
        fl = noise_floor(tr, sim, "swing", truth, seed=k, method="stated")["theta_swing"]
        r_omega = tr.get("omega_swing") - sim.channel("omega_swing")
        sigma = np.sqrt(white_level(r_omega, tr.dt) / (2.0 * tr.dt))
        # the start velocity is the line's intercept over the first few ms
        w = line_weights(0, half_width(tr.dt))
        v0 = velocity_at(tr.get("omega_swing"), 0, tr.dt, START_HALF_S)
        z2.append((v0 / (sigma * np.linalg.norm(w))) ** 2)
        assert fl["start_variance"] > 0 and 1.0 <= fl["start_dof"] <= 2.0
        rest.append(fl["variance"] - fl["start_variance"])
        predicted.append(rest[-1] + z2[-1] * fl["start_variance"])
        res_e.append(float(np.mean((tr.get("theta_swing") - sim.channel("theta_swing")) ** 2)))
    assert sum(res_e) / sum(predicted) == pytest.approx(1.0, abs=0.2)
    assert np.mean(z2) == pytest.approx(1.0, abs=0.6)  # sigma is the velocity noise's
    assert sum(res_e) / sum(rest) > 2.0


def test_the_start_part_is_computed_so_it_adds_no_estimate_uncertainty():
    """Synthetic responses: the start part (a decaying oscillation, one per start value)
    raises the variance by its samples' energy and sets the residual energy's degrees of
    freedom near its own one or two, but never lowers the floor estimate's dof; added to
    a periodic floor it subtracts what the last two periods already hold."""
    from model.gap.pipeline.floor import _channel_floor, _with_start

    rng = np.random.default_rng(3)
    dt, n, m = 1e-2, 30000, 10000
    t = np.arange(n) * dt
    draws = rng.normal(0.0, 1e-3, (8, n, 4))
    starts = [np.zeros((n, 4)) for _ in range(2)]
    starts[0][:, 0] = 0.05 * np.exp(-t / 60.0) * np.sin(4.4 * t)
    starts[1][:, 0] = 0.02 * np.exp(-t / 60.0) * np.cos(4.4 * t)
    res = rng.normal(0.0, 1e-3, n)
    bare = _channel_floor(2e-8, res, draws, [], 0, dt, m)
    full = _channel_floor(2e-8, res, draws, starts, 0, dt, m)
    e = sum(float(np.mean(s[:, 0] ** 2)) for s in starts)
    assert full["start_variance"] == pytest.approx(e)
    assert full["variance"] == pytest.approx(bare["variance"] + e)
    assert 1.0 <= full["start_dof"] <= 2.0 and full["energy_dof"] < 0.01 * bare["energy_dof"]
    assert np.all(full["dof"] >= bare["dof"] - 1e-9)
    assert 0 < full["start_periodic_variance"] < 0.05 * e  # 100 s in, it has decayed
    per = {"method": "periodic", "psd_f": bare["psd_f"], "psd": bare["psd"].copy(),
           "variance": bare["variance"], "dof": np.full(bare["psd_f"].size, 30.0)}
    both = _with_start(per, full, n)
    assert both["variance"] == pytest.approx(bare["variance"] + e
                                             - full["start_periodic_variance"])
    assert np.all(both["dof"] >= per["dof"]) and both["energy_dof"] < 10.0
