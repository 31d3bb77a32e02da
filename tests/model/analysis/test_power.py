"""Power take-off, irregular waves, Bode/power figures and the bode/power commands."""

import json

import numpy as np
import pytest

import model
from model.analysis import power
from model.data import waves
from model.reports.bode import bode_data, bode_figure, power_figure
from model.data.grids import parse_grid
from model.core.errors import ConfigError, IpwecError


def _frictionless(config="system"):
    """Default parameters without Coulomb friction (the LTI model drops it too)."""
    p = model.default_params(config)
    names = [n for n in ("mu_1", "mu_2") if n in p.names]
    return p.replace(bounds={n: (0.0, 1.0) for n in names}, **{n: 0.0 for n in names})


def _run(argv):
    """The ipwec entry point (exit 2 and ``error: ...`` on bad input)."""
    from model.cli.main import main

    return main(argv)


# ---- spectra and waves -----------------------------------------------------------------
@pytest.mark.parametrize("hs,tp", [(1.0, 8.0), (2.5, 1.6), (0.3, 0.9)])
def test_spectra_integrate_to_hs2_over_16(hs, tp):
    f = np.linspace(1e-4, 60.0 / tp, 400_001)
    m0 = hs**2 / 16
    assert np.trapezoid(waves.pierson_moskowitz(f, hs, tp), f) == pytest.approx(m0, rel=1e-3)
    for gamma in (1.0, 3.3, 7.0):
        S = waves.jonswap(f, hs, tp, gamma)
        assert np.trapezoid(S, f) == pytest.approx(m0, rel=0.02)
        # the peak sits at fp = 1/tp
        assert f[np.argmax(S)] == pytest.approx(1 / tp, rel=1e-3)
    np.testing.assert_allclose(waves.jonswap(f, hs, tp, 1.0),
                               waves.pierson_moskowitz(f, hs, tp), rtol=1e-12)
    # a sharper peak with a larger gamma, and no energy at f <= 0
    assert waves.jonswap(1 / tp, hs, tp, 7.0) > waves.jonswap(1 / tp, hs, tp, 3.3)
    assert waves.pierson_moskowitz(np.array([0.0, -1.0]), hs, tp).tolist() == [0.0, 0.0]


def test_waves_are_reproducible_and_scaled():
    kw = dict(hs=1.0, tp=2.0, duration=200.0, dt=0.01)
    t, a = waves.pitch_torque("jonswap", seed=7, **kw)
    _, b = waves.pitch_torque("jonswap", seed=7, **kw)
    _, c = waves.pitch_torque("jonswap", seed=8, **kw)
    assert t.size == a.size == 20_000 and t[1] - t[0] == pytest.approx(0.01)
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a - c)) > 0.5
    # RMS = gain * sqrt(m0) = 8 * hs / 4 = 2 N m for the default gain, per seed exactly the
    # sum of the component powers
    for u in (a, c):
        assert np.sqrt(np.mean(u**2)) == pytest.approx(2.0, rel=0.03)
    _, pm = waves.pitch_torque("pm", seed=7, gain=1.0, **kw)
    assert np.sqrt(np.mean(pm**2)) == pytest.approx(0.25, rel=0.03)
    # components on the 1/duration grid up to f_max only, peak near fp
    X = np.abs(np.fft.rfft(a))
    fk = np.fft.rfftfreq(a.size, 0.01)
    assert X[fk > 3.0 + 1e-9].max() < 1e-9 * X.max()
    assert abs(fk[np.argmax(X)] - 0.5) < 0.1
    with pytest.raises(ConfigError, match="spectrum"):
        waves.pitch_torque("bretschneider", seed=1, **kw)
    with pytest.raises(ConfigError, match="hs"):
        waves.pitch_torque("pm", seed=1, hs=-1.0, tp=2.0, duration=10.0)


# ---- folding the damper into b_rel -----------------------------------------------------
def test_folded_damping_equals_explicit_feedback():
    # the closed-loop RK4 evaluates tau_gen = -c omega_rel at every stage with the original
    # b_rel; the folded simulation only changes b_rel -> b_rel + N_1 c
    p = model.default_params("system")
    _, tau = waves.pitch_torque(hs=1.0, tp=1.5, duration=15.0, dt=1e-3, seed=3)
    for c in (0.3, 4.0):
        fold = power.simulate_pto("system", p, c, tau_swing=tau, dt=1e-3)
        loop = power.simulate_pto("system", p, c, tau_swing=tau, dt=1e-3, closed_loop=True)
        assert np.ptp(fold.omega_rel) > 0.05
        np.testing.assert_allclose(loop.outputs, fold.outputs, rtol=0, atol=1e-10)
        # and the damping really acts: the unloaded run differs
        free = model.simulate("system", p, tau_swing=tau, dt=1e-3)
        assert np.max(np.abs(free.omega_rel - fold.omega_rel)) > 1e-2
    pp = model.default_params("pendulum")
    x0 = [0.0, 0.3, 0.0, 0.0]
    fold = power.simulate_pto("pendulum", pp, 0.2, dt=1e-3, n=5000, x0=x0)
    loop = power.simulate_pto("pendulum", pp, 0.2, dt=1e-3, n=5000, x0=x0, closed_loop=True)
    np.testing.assert_allclose(loop.outputs, fold.outputs, rtol=0, atol=1e-10)


def test_folding_matches_state_feedback_in_the_lti_model():
    # sign check independent of the folding: tau_gen = -c omega_rel as state feedback
    for config in ("system", "pendulum"):
        p = model.default_params(config)
        base = model.lti(config, p)
        ig, iw = base.inputs.index("tau_gen"), base.outputs.index("omega_rel")
        for c in (0.1, 2.5):
            A_fb = base.A - c * np.outer(base.B[:, ig], base.C[iw])
            np.testing.assert_allclose(power.pto_lti(config, p, c).A, A_fb, atol=1e-12)
    # and the fast affine form used by the searches equals model.lti of the folded set
    p = model.default_params("system")
    lin = power._LinearPTO("system", p)
    np.testing.assert_allclose(lin.A(0.37), model.lti("system", power.fold_damping(p, 0.37)).A,
                               atol=1e-12)
    # a strong PTO exceeds b_rel's fit bounds: they are widened, not an error
    assert power.fold_damping(p, 50.0)["b_rel"] == pytest.approx(p["b_rel"] + 150.0)


def test_pto_stiffness_closed_loop_matches_lti():
    # k_pto is integrated exactly in closed loop; at small amplitude without Coulomb the
    # steady-state omega_rel amplitude is the closed-loop LTI model's
    p = _frictionless()
    c, k, f, A = 0.2, 1.5, 0.6, 0.05
    dt = 2e-3
    t = dt * np.arange(int(120 / dt))
    res = power.absorbed_power("system", p, c, tau_swing=A * np.sin(2 * np.pi * f * t), dt=dt,
                               k_pto=k, settle_s=120 - 10 / f)
    sys = power.pto_lti("system", p, c, k)
    n = sys.A.shape[0]
    x = np.linalg.solve(2j * np.pi * f * np.eye(n) - sys.A, sys.B[:, 0])
    hw = abs((sys.C @ x)[sys.outputs.index("omega_rel")])
    expected = 0.5 * p["N_1"] * c * (A * hw) ** 2
    assert res["mean_power_w"] == pytest.approx(expected, rel=0.01)
    # the stiffness only stores energy: over whole periods the shaft power equals the
    # damper's, and it does change the answer compared with k_pto = 0
    assert res["mean_mechanical_power_w"] == pytest.approx(res["mean_power_w"], rel=0.01)
    no_k = power.linear_power("system", p, [c], f, A)[0]
    assert abs(no_k - expected) > 0.05 * expected


# ---- absorbed power --------------------------------------------------------------------
def test_absorbed_power_is_the_damper_power_over_the_window():
    p = model.default_params("system")
    dt = 1e-3
    t = dt * np.arange(20_000)
    _, sea = waves.pitch_torque("jonswap", hs=1.0, tp=1.6, duration=20.0, dt=dt, seed=5)
    drives = {"sine 0.75 Hz": 2.0 * np.sin(2 * np.pi * 0.75 * t),
              "sine 0.3 Hz": 3.0 * np.sin(2 * np.pi * 0.3 * t), "jonswap": sea}
    for name, tau in drives.items():
        for c in (0.0, 0.05, 0.5, 5.0):
            r = power.absorbed_power("system", p, c, tau_swing=tau, dt=dt, settle_s=5.0)
            w = r["result"].omega_rel
            np.testing.assert_allclose(r["power_w"], p["N_1"] * c * w ** 2)
            # the mean is over the samples from settle_s = 5 s on, and without k_pto the
            # shaft power is the damper's
            assert r["mean_power_w"] == pytest.approx(p["N_1"] * c * np.mean(w[5000:] ** 2))
            assert r["mean_mechanical_power_w"] == pytest.approx(r["mean_power_w"])
            if c == 0.0:
                assert not r["power_w"].any() and r["mean_power_w"] == 0.0
            elif name != "sine 0.3 Hz":
                assert r["mean_power_w"] > 1e-6, (name, c)
            assert r["samples"] == 15_000 and r["settle_s"] == 5.0


@pytest.mark.parametrize("k_pto", [0.0, 2.0])
def test_absorbed_energy_is_the_energy_the_rig_loses(k_pto):
    """A frictionless pendulum released from an angle: the only loss is the damper, so the
    absorbed energy (integral of P = N_1 c omega_rel^2) is the fall of the rig's mechanical
    energy plus the PTO stiffness's stored energy N_1 k_pto (theta_rel - theta_rel,eq)^2 / 2."""
    pp = _frictionless("pendulum").replace(b_rel=0.0, bounds={"b_rel": (0.0, 1.0)})
    dt, c = 1e-3, 0.05
    # k_pto = 0: the damper folded into b_rel; k_pto > 0: the closed-loop integrator
    r = power.absorbed_power("pendulum", pp, c, dt=dt, n=6000, x0=[0, 0.3, 0, 0],
                             settle_s=0.0, k_pto=k_pto)
    res = r["result"]
    e = model.total_energy("pendulum", pp, res.outputs)
    th_eq = model.equilibrium("pendulum", pp)[1]
    e = e + 0.5 * pp["N_1"] * k_pto * (res.theta_rel - th_eq) ** 2
    absorbed = np.trapezoid(r["power_w"], res.t)
    assert e[0] - e[-1] > 0.1  # J: the damper took a good part of the energy out
    assert absorbed == pytest.approx(e[0] - e[-1], rel=1e-5)


def test_absorbed_power_refuses_bad_requests():
    p = model.default_params("system")
    u = np.zeros(1000)
    with pytest.raises(ConfigError, match="no generator"):
        power.absorbed_power("swing", model.default_params("swing"), 0.1, tau_swing=u, dt=1e-3)
    with pytest.raises(ConfigError, match="passive"):
        power.absorbed_power("system", p, -0.1, tau_swing=u, dt=1e-3)
    with pytest.raises(ConfigError, match="no tau_swing"):
        power.absorbed_power("pendulum", model.default_params("pendulum"), 0.1, tau_swing=u,
                             dt=1e-3)
    with pytest.raises(ConfigError, match="settle_s"):
        power.absorbed_power("system", p, 0.1, tau_swing=u, dt=1e-3, settle_s=5.0)
    with pytest.raises(ConfigError, match="only input is tau_gen"):
        power.power_map("pendulum", model.default_params("pendulum"), [0.1], [0.5],
                        amplitude=1.0)
    with pytest.raises(ConfigError, match="no generator"):
        power.power_map("swing", model.default_params("swing"), [0.1], [0.5], amplitude=1.0)
    with pytest.raises(ConfigError, match="only input is tau_gen"):
        power.optimal_damping_linear("pendulum", model.default_params("pendulum"), 0.5, 1.0)


# ---- linear optimum and the power map --------------------------------------------------
def test_optimal_damping_linear_is_a_maximum():
    p = model.default_params("system")
    f = model.modes("system", p)[1]["natural_frequency_hz"]
    c, P = power.optimal_damping_linear("system", p, f, 1.0)
    assert 1e-3 < c < 10 and P > 0
    around = power.linear_power("system", p, [0.9 * c, c, 1.1 * c, 0.0], f, 1.0)
    assert around[1] == pytest.approx(P, rel=1e-9)
    assert around[0] < P and around[2] < P and around[3] == 0.0
    c2, P2 = power.optimal_damping_linear("system", p, f, 3.0)
    assert c2 == pytest.approx(c, rel=1e-4) and P2 == pytest.approx(9 * P, rel=1e-6)


def test_power_map_peaks_near_the_linear_optimum():
    p = _frictionless()
    f = model.modes("system", p)[1]["natural_frequency_hz"]
    C = np.linspace(0.0, 0.3, 13)  # step 0.025 N m s/rad, not aligned with the optimum
    m = power.power_map("system", p, C, [f, 1.02 * f], amplitude=0.2, periods=8, settle_s=25.0)
    assert m["power_w"].shape == (13, 2) and m["diverged"] == 0
    assert np.all(m["power_w"][0] == 0)
    step = C[1] - C[0]
    for j in range(2):
        col = m["power_w"][:, j]
        c_lin = m["linear_optimum"]["damping"][j]
        assert abs(m["best_damping"][j] - c_lin) <= 1.5 * step, (j, m["best_damping"], c_lin)
        # an interior peak, not a flat or monotone map
        assert col.max() > 1.05 * col[-1] and col.max() > 1.05 * col[1], col
        # small amplitude, no Coulomb: the nonlinear power is the linear model's
        np.testing.assert_allclose(col[1:], m["linear_power_w"][1:, j], rtol=0.02)
    # default parameters: Coulomb friction holds the pendulum at a small drive
    m0 = power.power_map("system", model.default_params("system"), [0.05], [f],
                         amplitude=0.2, periods=4, settle_s=10.0)
    assert m0["power_w"][0, 0] < 0.05 * m0["linear_power_w"][0, 0]
    fig = power_figure(m)
    kinds = [tr.type for tr in fig.data]
    assert "heatmap" in kinds and "contour" in kinds
    line = [tr for tr in fig.data if tr.name == "linear-model optimal damping"][0]
    np.testing.assert_allclose(line.y, m["linear_optimum"]["damping"])
    assert "damping" in fig.layout.yaxis.title.text and "Hz" in fig.layout.xaxis.title.text
    doc = power.map_document(m)
    json.dumps(doc, allow_nan=False)
    assert len(doc["power_w"]) == 13 and len(doc["power_w"][0]) == 2


# ---- Bode ------------------------------------------------------------------------------
def test_bode_data_and_figure():
    p = model.default_params("system")
    d = bode_data("system", p, np.logspace(-1.3, 0.5, 120))
    assert len(d["responses"]) == 8 and len(d["modes"]) == 2
    json.dumps(d, allow_nan=False)
    fr = model.frequency_response("system", p, d["frequency_hz"])
    r = [x for x in d["responses"] if x["input"] == "tau_gen" and x["output"] == "theta_rel"][0]
    np.testing.assert_allclose(r["magnitude"], np.abs(fr["H"][:, 1, 1]))
    np.testing.assert_allclose(r["magnitude_db"], 20 * np.log10(np.abs(fr["H"][:, 1, 1])))
    # the swing drive's response peaks at a natural frequency
    r = [x for x in d["responses"] if x["input"] == "tau_swing" and x["output"] ==
         "theta_swing"][0]
    f_peak = d["frequency_hz"][int(np.argmax(r["magnitude"]))]
    assert min(abs(f_peak - m["natural_frequency_hz"]) for m in d["modes"]) < 0.02
    fig = bode_figure("system", p)
    labels = [t for tr in fig.data if tr.text is not None for t in tr.text if t]
    assert len(labels) == 2 * 2 and all("Hz" in t for t in labels)
    assert fig.layout.xaxis.type == "log"
    pd = bode_data("pendulum", model.default_params("pendulum"))
    assert len(pd["responses"]) == 2 and len(pd["frequency_hz"]) == 400


# ---- command line ----------------------------------------------------------------------
def test_parse_grid():
    np.testing.assert_allclose(parse_grid("0:1:5", "--dampings"), [0, 0.25, 0.5, 0.75, 1])
    np.testing.assert_allclose(parse_grid(" 0.1, 0.5,2 ", "--x"), [0.1, 0.5, 2.0])
    np.testing.assert_allclose(parse_grid("3", "--x"), [3.0])
    for bad in ("0:1", "0:1:x", "0:1:2.5", "0:1:0", "a,b", "1,,2", "", "1,nan", "0:inf:3"):
        with pytest.raises(IpwecError, match="--dampings"):
            parse_grid(bad, "--dampings")


def test_cli_bode(tmp_path, capsys):
    out, js = tmp_path / "b.html", tmp_path / "b.json"
    assert _run(["bode", "--config", "system", "--n", "50", "--out", str(out), "--json",
                 str(js)]) == 0
    printed = capsys.readouterr().out
    assert printed.count("natural frequency") == 2
    data = json.loads(js.read_text(), parse_constant=lambda s: pytest.fail(f"{s} in JSON"))
    assert len(data["frequency_hz"]) == 50 and len(data["responses"]) == 8
    assert {"magnitude", "phase_deg"} <= set(data["responses"][0])
    text = out.read_text()
    assert "plotly" in text and len(text) > 1_000_000  # plotly.js inlined
    assert _run(["bode", "--config", "pendulum", "--fmin", "2", "--fmax", "1"]) == 2
    assert "--fmax" in capsys.readouterr().err


def test_cli_power_map_and_waves(tmp_path, capsys):
    out, html = tmp_path / "p.json", tmp_path / "p.html"
    assert _run(["power", "--config", "system", "--dampings", "0:0.4:3", "--frequencies",
                 "0.5,0.75", "--amplitude", "2", "--periods", "3", "--settle", "5",
                 "--out", str(out), "--html", str(html)]) == 0
    printed = capsys.readouterr().out
    assert printed.count("linear optimum") == 2
    doc = json.loads(out.read_text())
    assert np.array(doc["power_w"]).shape == (3, 2) and doc["dampings"] == [0.0, 0.2, 0.4]
    assert "plotly" in html.read_text()
    wout = tmp_path / "w.json"
    assert _run(["power", "--config", "system", "--waves", "jonswap", "--hs", "1", "--tp",
                 "1.6", "--duration", "20", "--seed", "4", "--damping", "0.2", "--settle", "5",
                 "--out", str(wout), "--html", str(tmp_path / "w.html")]) == 0
    assert "mean absorbed power" in capsys.readouterr().out
    w = json.loads(wout.read_text())
    assert w["mean_power_w"] > 0 and w["tau_swing_rms_Nm"] == pytest.approx(2.0, rel=0.1)


@pytest.mark.parametrize("argv,needle", [
    (["--config", "pendulum", "--dampings", "0:1:3", "--frequencies", "0.5",
      "--amplitude", "1"], "tau_gen, which is the PTO"),
    (["--config", "swing", "--dampings", "0:1:3", "--frequencies", "0.5",
      "--amplitude", "1"], "no generator"),
    (["--config", "system", "--dampings", "0:1:x", "--frequencies", "0.5",
      "--amplitude", "1"], "--dampings"),
    (["--config", "system", "--dampings", "0,1", "--frequencies", "0.5;0.7",
      "--amplitude", "1"], "--frequencies"),
    (["--config", "system", "--dampings=-1,1", "--frequencies", "0.5",
      "--amplitude", "1"], "--dampings"),
    (["--config", "system", "--dampings", "0,1", "--frequencies", "0,0.5",
      "--amplitude", "1"], "--frequencies"),
    (["--config", "system", "--dampings", "0,1", "--frequencies", "0.5"], "--amplitude"),
    (["--config", "system", "--waves", "pm", "--hs", "1", "--tp", "2", "--duration", "10",
      "--damping", "0.1", "--amplitude", "1"], "--amplitude"),
    (["--config", "system", "--waves", "pm", "--hs", "1", "--duration", "10",
      "--damping", "0.1"], "--tp"),
    (["--config", "system", "--waves", "pm", "--hs", "-1", "--tp", "2", "--duration", "10",
      "--damping", "0.1"], "--hs"),
])
def test_cli_power_refuses_bad_input(tmp_path, capsys, argv, needle):
    out = tmp_path / "p.json"
    assert _run(["power", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and needle in err
    assert not out.exists()
