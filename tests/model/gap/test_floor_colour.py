"""The noise floor on coloured noise (model.gap.pipeline.noise, model.gap.pipeline.floor):
each column's spectrum over the whole band, mains lines, stated sensors, effective dof."""

import json
import math

import numpy as np
import pytest
from scipy import signal

import model
from model.core.effects import Effect
from model.core.errors import TrialError
from model.data.bench import SensorModel, bench_trials
from model.data.trials import Trial, read_trial, trial_from_arrays, write_trial
from model.gap.pipeline.floor import noise_floor
from model.gap.pipeline.noise import INPUT_SEG_S, equivalent_dof, estimate, input_band, lr_dof
from model.gap.pipeline.where import where_splits

DT, N = 1e-3, 300_000  # 300 s at 1 kHz
BANDS = [(0.05, 0.3), (0.3, 1.0), (1.0, 5.0), (5.0, 20.0), (20.0, 100.0), (100.0, 500.0)]
#: how close an estimated floor's band variance is to the truth: in the fit band (above
#: 20 Hz), and below it where an estimated shape is extrapolated (two decades down a 1/f
#: part); a stated spectrum is exact
IN_BAND, EXTRAPOLATED = 1.25, 2.5


def _shaped(rng, psd, n=N, dt=DT):
    f = np.fft.rfftfreq(n, dt)
    return np.fft.irfft(np.fft.rfft(rng.standard_normal(n)) * np.sqrt(psd(f) / (2 * dt)), n)


def _band_var(psd, lo, hi):
    g = np.linspace(lo, hi, 20001)
    return float(np.trapezoid(psd(g), g))


def _lowpass(fc):
    return signal.butter(1, fc, fs=1.0 / DT)


def _h2(fc):
    b, a = _lowpass(fc)
    return lambda g: np.abs(signal.freqz(b, a, worN=np.asarray(g, float), fs=1.0 / DT)[1]) ** 2


W_TAU = 2 * 0.005**2 * DT  # the generator transducer's white level (0.005 N m RMS)


def _one_over_f(corner=10.0):
    return lambda g: W_TAU * (1.0 + corner / np.maximum(np.asarray(g, float), 1.0 / (N * DT)))


def _case(name, rng):
    """(column, record, true PSD) of each synthetic noise."""
    if name == "1/f torque":
        psd = _one_over_f()
        return "tau_gen", _shaped(rng, psd), psd
    if name == "AR(1)":
        rho, sig = 0.9, 1e-5
        psd = lambda g: 2 * DT * sig**2 / np.abs(1 - rho * np.exp(-2j * np.pi * np.asarray(g) * DT)) ** 2
        return "theta_rel", signal.lfilter([1.0], [1.0, -rho], rng.normal(0.0, sig, N)), psd
    if name == "filtered derivative":
        q = 2 * np.pi / 2**19 / 3  # the generator encoder's count behind its 3:1 gearbox
        e = rng.uniform(-q / 2, q / 2, N)
        b, a = _lowpass(100.0)
        x = signal.lfilter(b, a, np.diff(e, prepend=e[0]) / DT)
        h2 = _h2(100.0)
        psd = lambda g: 2 * DT * q * q / 12 * (2 * np.sin(np.pi * np.asarray(g) * DT) / DT) ** 2 * h2(g)
        return "omega_rel", x, psd
    if name == "low-passed white":
        b, a = _lowpass(100.0)
        h2 = _h2(100.0)
        return ("omega_rel", signal.lfilter(b, a, rng.normal(0.0, 1e-3, N)),
                lambda g: 2 * DT * 1e-6 * h2(g))
    if name == "white":
        return "theta_rel", rng.normal(0.0, 1e-5, N), lambda g: np.full(np.shape(g), 2 * DT * 1e-10)
    raise KeyError(name)


@pytest.mark.parametrize("name", ["1/f torque", "AR(1)", "filtered derivative",
                                  "low-passed white", "white"])
def test_the_estimated_spectrum_follows_the_noise_over_the_whole_band(name):
    column, x, psd = _case(name, np.random.default_rng(11))
    m = estimate(x, DT, column=column)
    assert m.source == "estimated"
    assert (m.method == "white") == (name == "white"), m.method
    if name == "filtered derivative":
        assert m.method.startswith("filtered derivative")
    for lo, hi in BANDS:
        ratio = _band_var(m.broadband, lo, hi) / _band_var(psd, lo, hi)
        tol = IN_BAND if lo >= 20.0 or name != "1/f torque" else EXTRAPOLATED
        assert 1 / tol < ratio < tol, (name, lo, hi, ratio)
    # what a flat reading of the level above 50 Hz would say below 1 Hz
    if name in ("1/f torque", "filtered derivative"):
        hf = _band_var(psd, 50.0, 400.0) / 350.0
        flat = hf * 0.95 / _band_var(psd, 0.05, 1.0)
        assert flat < 0.1 or flat > 10.0, flat


def test_a_mains_line_is_a_line_not_broadband_noise():
    rng = np.random.default_rng(4)
    t = np.arange(N) * DT
    psd = _one_over_f()
    x = _shaped(rng, psd) + 0.01 * np.sin(2 * np.pi * 50 * t) + 0.003 * np.sin(2 * np.pi * 150 * t + 1)
    m = estimate(x, DT, column="tau_gen")
    assert m.mains_hz == 50.0 and "mains lines (50 Hz)" in m.method
    lines = dict(m.lines)
    assert set(lines) == {50.0, 150.0}
    assert lines[50.0] == pytest.approx(0.01**2 / 2, rel=0.1)
    assert lines[150.0] == pytest.approx(0.003**2 / 2, rel=0.1)
    for lo, hi in BANDS[2:]:  # the broadband part is the noise's, not raised by the hum
        tol = IN_BAND if lo >= 20.0 else EXTRAPOLATED
        assert 1 / tol < _band_var(m.broadband, lo, hi) / _band_var(psd, lo, hi) < tol
    assert m.variance() == pytest.approx(np.var(x), rel=0.2)
    # stated mains: only its harmonics
    meta = trial_from_arrays(t, {"tau_gen": x}, metadata={"mains_hz": "60"}).sensors
    assert estimate(x, DT, column="tau_gen", sensors=meta).lines == ()


def _quantised_derivative(rng, q, fc, sd_extra=0.0):
    """A derivative velocity of an encoder's quantisation error (plus white angle noise of
    sd ``sd_extra`` before the derivative, as clock jitter adds), low-passed at ``fc``."""
    e = rng.uniform(-q / 2, q / 2, N) + sd_extra * rng.standard_normal(N)
    b, a = _lowpass(fc)
    return signal.lfilter(b, a, np.diff(e, prepend=e[0]) / DT)


def test_stated_sensors_are_used_as_given():
    t = np.arange(N) * DT
    rng = np.random.default_rng(5)
    meta = {"noise_tau_gen": "0.005", "noise_tau_gen_corner_hz": "10",
            "encoder_counts_pendulum": "262144", "velocity_pendulum": "derivative 100"}
    q = 2 * np.pi / 262144
    cols = {"tau_gen": _shaped(rng, _one_over_f()),
            "theta_rel": rng.uniform(-q / 2, q / 2, N),
            "omega_rel": _quantised_derivative(rng, q, 100.0)}
    tr = trial_from_arrays(t, cols, config="pendulum", metadata=meta)
    tau = estimate(tr.get("tau_gen"), DT, column="tau_gen", sensors=tr.sensors)
    assert tau.source == "stated" and tau.method == "white + 1/f"
    for lo, hi in BANDS[:-1]:  # below the fit band's top (the tail above it is observed)
        assert _band_var(tau.broadband, lo, hi) == pytest.approx(
            _band_var(_one_over_f(), lo, hi), rel=0.01)
    ang = estimate(tr.get("theta_rel"), DT, column="theta_rel", sensors=tr.sensors)
    assert ang.source == "stated" and ang.method == "quantisation"
    assert ang.variance() == pytest.approx(q * q / 12, rel=0.02)
    vel = estimate(tr.get("omega_rel"), DT, column="omega_rel", sensors=tr.sensors)
    assert vel.source == "stated" and vel.method == "filtered derivative"
    h2 = _h2(100.0)
    truth = lambda g: 2 * DT * q * q / 12 * (2 * np.sin(np.pi * g * DT) / DT) ** 2 * h2(g)
    for lo, hi in BANDS:
        assert _band_var(vel.broadband, lo, hi) == pytest.approx(_band_var(truth, lo, hi),
                                                                 rel=0.05)


def test_a_stated_encoder_is_the_least_noise_its_columns_have():
    """Clock jitter (an angle error of 20 counts' sd at each sample) on a 2^18-count
    encoder: the stated resolution is a bound, the columns' floors are what the data show
    above the band (the quantisation alone would be 70x too low)."""
    t = np.arange(N) * DT
    rng = np.random.default_rng(8)
    q = 2 * np.pi / 262144
    meta = {"encoder_counts_pendulum": "262144", "velocity_pendulum": "derivative 100"}
    cols = {"theta_rel": rng.uniform(-q / 2, q / 2, N) + 20 * q * rng.standard_normal(N),
            "omega_rel": _quantised_derivative(rng, q, 100.0, sd_extra=20 * q)}
    tr = trial_from_arrays(t, cols, config="pendulum", metadata=meta)
    ang = estimate(tr.get("theta_rel"), DT, column="theta_rel", sensors=tr.sensors)
    assert ang.source == "stated" and ang.method == "quantisation, above quantisation"
    assert ang.variance() == pytest.approx(q * q / 12 + 400 * q * q, rel=0.05)
    vel = estimate(tr.get("omega_rel"), DT, column="omega_rel", sensors=tr.sensors)
    assert vel.method == "filtered derivative, above quantisation"
    h2 = _h2(100.0)
    level = 2 * DT * (q * q / 12 + 400 * q * q)
    truth = lambda g: level * (2 * np.sin(np.pi * g * DT) / DT) ** 2 * h2(g)
    for lo, hi in BANDS[1:]:
        assert _band_var(vel.broadband, lo, hi) == pytest.approx(_band_var(truth, lo, hi),
                                                                 rel=0.15), (lo, hi)


def test_a_drive_filter_near_nyquist_is_read_from_the_data():
    """A pole-matched low-pass at 300 Hz on a 1 kHz derivative: near Nyquist it does not
    roll off as the floor's bilinear shape does (27x apart at 450 Hz); above the fit band
    the floor is the column's observed spectrum."""
    rng = np.random.default_rng(12)
    a = np.exp(-2 * np.pi * 300.0 * DT)
    x = signal.lfilter([1 - a], [1, -a], np.diff(rng.normal(0, 1e-5, N), prepend=0.0) / DT)
    m = estimate(x, DT, column="omega_rel")
    truth = lambda g: (2 * DT * 1e-10 * (2 * np.sin(np.pi * g * DT) / DT) ** 2
                       * (1 - a) ** 2 / np.abs(1 - a * np.exp(-2j * np.pi * g * DT)) ** 2)
    assert m.to_dict()["observed_above_hz"] == 400.0
    for lo, hi in ((400.0, 450.0), (450.0, 499.0)):
        assert _band_var(m.broadband, lo, hi) == pytest.approx(_band_var(truth, lo, hi),
                                                               rel=0.1), (lo, hi)


def test_an_input_columns_fit_starts_above_its_excitation():
    """A generator torque: a multisine to 2.5 Hz plus an AR(1) noise whose knee (2 Hz) lies
    under the outputs' fit band: the column's own band starts above the excitation and
    sees the knee, so the in-band noise is not a 1/f^2 law extrapolated two decades (that
    read it 100-3000x too high)."""
    rng = np.random.default_rng(21)
    t = np.arange(N) * DT
    k = np.arange(1, 751)  # multiples of 1/300 Hz to 2.5 Hz
    u = sum(np.sin(2 * np.pi * kk / 300.0 * t + ph) / np.sqrt(kk)
            for kk, ph in zip(k[::10], rng.uniform(0, 2 * np.pi, k[::10].size)))
    u *= 0.5 / np.std(u)
    rho = math.exp(-2 * math.pi * 2.0 * DT)
    sd = 0.01
    noise = signal.lfilter([1.0], [1.0, -rho], rng.normal(0, sd * math.sqrt(1 - rho**2), N))
    band = input_band(u + noise, DT)
    assert 3.0 <= band[0] <= 4.5, band
    m = estimate(u + noise, DT, column="tau_gen", band=band, seg_s=INPUT_SEG_S)
    psd = lambda g: 2 * DT * sd**2 * (1 - rho**2) / np.abs(1 - rho * np.exp(-2j * np.pi * np.asarray(g) * DT)) ** 2
    for lo, hi in ((0.05, 0.3), (0.3, 1.0), (1.0, 2.5), (5.0, 20.0)):
        assert 0.5 < _band_var(m.broadband, lo, hi) / _band_var(psd, lo, hi) < 2.0, (lo, hi)


def test_the_effective_dof_of_an_ar1_series():
    """An AR(1) of rho = 0.9: its energy has n (1 - rho^2) / (1 + rho^2) dof, a likelihood
    ratio's noise term against a slow difference n (1 - rho) / (1 + rho) (batch means),
    both from the estimated spectrum; white noise has one a sample."""
    rho = 0.9
    _, x, _ = _case("AR(1)", np.random.default_rng(2))
    m = estimate(x, DT, column="theta_rel")
    assert m.dof(N) / N == pytest.approx((1 - rho**2) / (1 + rho**2), rel=0.2)
    assert m.dof_fraction(1, 5000, linear=True) == pytest.approx((1 - rho) / (1 + rho), rel=0.2)
    g = np.linspace(0.0, 0.5 / DT, 200001)
    slow = (g < 1.0).astype(float)
    assert lr_dof(g, m.broadband(g), N * DT, weight=slow) / N == pytest.approx(
        (1 - rho) / (1 + rho), rel=0.2)
    white = estimate(np.random.default_rng(3).standard_normal(N), DT, column="theta_rel")
    assert white.dof(N) == pytest.approx(N, rel=0.01)
    assert equivalent_dof(g, np.ones(g.size), N * DT) == pytest.approx(N, rel=1e-3)


def _coloured(tr: Trial, seed: int, hum: float = 0.01) -> Trial:
    """A bench trial as a real rig records it: 1/f transducer noise (corner 10 Hz) and
    50 Hz hum on the torque column (the model is driven by it), the velocity's sensor
    noise through a drive's 100 Hz low-pass."""
    rng = np.random.default_rng(seed)
    cols = dict(tr.columns)
    f = np.fft.rfftfreq(tr.n, tr.dt)
    pink = np.fft.irfft(np.fft.rfft(rng.standard_normal(tr.n))
                        * np.sqrt(W_TAU * 10.0 / np.maximum(f, 1.0 / (tr.n * tr.dt)) / (2 * tr.dt)),
                        tr.n)
    cols["tau_gen"] = cols["tau_gen"] + pink + hum * np.sin(2 * np.pi * 50 * tr.t + rng.uniform(0, 6))
    b, a = _lowpass(100.0)
    sigma = SensorModel().velocity_sigma("omega_rel")
    cols["omega_rel"] = cols["omega_rel"] + signal.lfilter(b, a, rng.normal(0.0, sigma, tr.n))
    return Trial(tr.t, cols, tr.metadata, tr.warnings, tr.config, tr.source)


def _coloured_where(truth, baseline, metadata=None, upper=False):
    sensor = SensorModel(noise_scale={"omega_rel": 0.0})  # its noise is added, low-passed
    trials = bench_trials("pendulum", truth, seed=3, duration=120.0, sensor=sensor)
    trials = {k: _coloured(t, i) for i, (k, t) in enumerate(trials.items())}
    if metadata:
        trials = {k: Trial(t.t, t.columns, {**t.metadata, **metadata}, t.warnings, t.config,
                           t.source) for k, t in trials.items()}
    sims = {k: model.simulate_trial(t, "pendulum", baseline) for k, t in trials.items()}
    floors = {k: noise_floor(t, sims[k], "pendulum", baseline, upper=upper)
              for k, t in trials.items()}
    role_of = {k: "validation" if k == "validation" else "train" for k in trials}
    return floors, where_splits("pendulum", trials, sims, floors, role_of=role_of,
                                params=baseline)


@pytest.fixture(scope="module")
def clean_coloured():
    """The floors with the torque's 1/f noise at the upper end its spectrum leaves open
    (the fit band, 4-400 Hz, cannot tell a knee under it from none)."""
    p = model.default_params("pendulum")
    return _coloured_where(p, p, upper=True)


def test_a_clean_rig_with_coloured_sensors_is_no_gap(clean_coloured):
    floors, where = clean_coloured
    upper = floors["validation"]["theta_rel"]["noise"]["inputs"]["tau_gen"]
    assert upper["method"].endswith("(upper end)")
    assert upper["power_law"]["f_knee_hz"] < 0.01  # a pure power law, knee at 1 / duration
    assert not where["significant"]
    for r in where["channels"]:
        assert r["ratio_to_floor"] < r["threshold"], r
        assert r["lr_dof"] < 0.1 * 120_000  # far from one a sample
    assert not any(b["significant"] for b in where["bands"])
    fl = floors["validation"]
    assert fl["theta_rel"]["noise"]["inputs"]["tau_gen"]["method"].startswith("white + power law")
    assert 50.0 in [ln["f_hz"] for ln in fl["theta_rel"]["noise"]["inputs"]["tau_gen"]["lines"]]
    for c, f in fl.items():
        assert f["source"] == "estimated" and f["noise_method"]
        assert f["psd_f"].shape == f["psd"].shape
        json.dumps(f["noise"], allow_nan=False)


def test_a_stated_clean_rig_is_at_its_floor():
    p = model.default_params("pendulum")
    meta = {"noise_tau_gen": "0.005", "noise_tau_gen_corner_hz": "10", "mains_hz": "50",
            "encoder_counts_pendulum": str(2**18)}
    floors, where = _coloured_where(p, p, meta)
    assert not where["significant"]
    fl = floors["validation"]
    assert fl["theta_rel"]["source"] == "stated"
    assert fl["omega_rel"]["source"] == "estimated"  # its velocity sensor is not stated
    row = [r for r in where["channels"] if r["role"] == "all" and r["channel"] == "theta_rel"][0]
    assert 0.5 < row["ratio_to_floor"] < 2.0, row


def test_a_real_effect_is_still_found_on_coloured_sensors():
    p = model.default_params("pendulum")
    truth = p.replace(effects=[Effect("quadratic_drag", "pendulum", {"c_q": 0.12})])
    _, where = _coloured_where(truth, p)
    assert where["significant"]
    row = [r for r in where["channels"] if r["role"] == "validation" and r["channel"] == "theta_rel"][0]
    assert row["significant"] and row["ratio_to_floor"] > 10 * row["threshold"]


@pytest.mark.parametrize("key, value", [
    ("encoder_counts_pendulum", "2.5"), ("encoder_counts_knee", "4096"),
    ("velocity_swing", "differentiated"), ("velocity_pendulum", "derivative -3"),
    ("noise_tau_foo", "0.1"), ("noise_tau_gen", "nan"), ("noise_theta_rel_corner_hz", "3"),
    ("mains_hz", "fifty")])
def test_sensor_metadata_errors_name_the_key(key, value, tmp_path):
    t = np.arange(200) * DT
    with pytest.raises(TrialError, match=key) as exc:
        trial_from_arrays(t, {"theta_rel": np.zeros(200)}, metadata={key: value})
    assert exc.value.column == key
    path = tmp_path / "bad.csv"
    path.write_text(f"# {key}: {value}\nt,theta_rel\n" + "".join(f"{x},0\n" for x in t))
    with pytest.raises(TrialError, match=key):
        read_trial(path)


def test_sensor_metadata_round_trips(tmp_path):
    t = np.arange(200) * DT
    meta = {"encoder_counts_rel": "262144", "velocity_pendulum": "derivative 150",
            "velocity_swing": "tachometer", "noise_tau_gen": "0.005",
            "noise_tau_gen_corner_hz": "2.5", "mains_hz": "60", "trial": "x"}
    tr = trial_from_arrays(t, {"theta_rel": np.zeros(200), "tau_gen": np.ones(200)},
                           config="pendulum", metadata=meta)
    s = tr.sensors
    assert s.encoder_counts == {"pendulum": 262144}
    assert s.velocity == {"pendulum": ("derivative", 150.0), "swing": ("tachometer", None)}
    assert s.noise == {"tau_gen": (0.005, 2.5)} and s.mains_hz == 60.0
    assert s.quantum("omega_rel") == pytest.approx(2 * np.pi / 262144)
    back = read_trial(write_trial(tmp_path / "a.csv", tr))
    assert back.sensors == s and back.metadata["trial"] == "x"
    again = read_trial(write_trial(tmp_path / "b.csv", back))
    assert again.sensors == s and dict(again.metadata) == dict(back.metadata)
    assert not trial_from_arrays(t, {"theta_rel": np.zeros(200)}).sensors


def test_a_mains_line_locked_to_the_period_is_floor_on_a_periodic_trial():
    """50 Hz hum on a velocity column, a whole number of cycles a period (24 s): the last
    two periods' difference cancels it, the residual keeps it; the periodic floor adds the
    line back, and no band calls it a gap."""
    p = model.default_params("system")
    trials = bench_trials("system", p, seed=3, duration=60.0, names=["validation"])
    tr = trials["validation"]
    cols = dict(tr.columns)
    cols["omega_swing"] = cols["omega_swing"] + 0.01 * np.sin(2 * np.pi * 50.0 * tr.t)
    hum = Trial(tr.t, cols, tr.metadata, tr.warnings, tr.config, tr.source)
    sims = {"validation": model.simulate_trial(hum, "system", p)}
    plain = noise_floor(tr, model.simulate_trial(tr, "system", p), "system", p, method="periodic")
    fl = noise_floor(hum, sims["validation"], "system", p, method="periodic")
    assert fl["omega_swing"]["lines_hz"] == [50.0]
    added = fl["omega_swing"]["variance"] - plain["omega_swing"]["variance"]
    assert added == pytest.approx(0.01**2 / 2, rel=0.15)
    where = where_splits("system", {"validation": hum}, sims, {"validation": fl},
                         role_of={"validation": "validation"}, params=p)
    row = [r for r in where["channels"] if r["channel"] == "omega_swing" and r["role"] == "all"][0]
    assert row["ratio_to_floor"] < row["threshold"]
    assert not any(b["significant"] for b in where["bands"] if b["channel"] == "omega_swing")
