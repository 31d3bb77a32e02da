"""Metric sweeps (model.analysis.sweep): the map agrees with direct runs; steady state is real."""

import json
import math

import numpy as np
import pytest

import model
from model.core.errors import ConfigError
from model.data.metrics import thd_percent
from model.analysis.sweep import sweep
from model.reports.sweep import write_sweep_html


def _direct(config, params, inp, amp, freq, duration, dt=1e-3, periods=None):
    """A plain long run from the equilibrium, metrics over the last whole periods."""
    m = int(round(1.0 / (freq * dt)))
    dt = 1.0 / (freq * m)
    n = int(round(duration / dt))
    n -= n % m
    t = np.arange(n) * dt
    u = amp * np.sin(2 * math.pi * freq * t)
    out = {}
    for variant in ("nonlinear", "linear"):
        out[variant] = model.simulate(config, params, dt=dt, variant=variant, **{inp: u})
    k = (periods or 5) * m
    return out, k, periods or 5


@pytest.mark.parametrize("config,inp,amp,freq,duration", [
    ("pendulum", "tau_gen", 0.3, 0.4, 240.0),
    ("system", "tau_swing", 2.0, 0.3, 600.0),
])
def test_map_agrees_with_direct_runs(config, inp, amp, freq, duration):
    p = model.default_params(config)
    r = sweep(config, p, [amp], [freq])
    assert r.steady[0, 0]
    out, k, periods = _direct(config, p, inp, amp, freq, duration)
    for ch in model.MEASURED[config]:
        ynl = out["nonlinear"].channel(ch)[-k:]
        ylin = out["linear"].channel(ch)[-k:]
        rmse = np.degrees(np.sqrt(np.mean((ynl - ylin) ** 2)))
        thd = thd_percent(ynl, periods)
        assert r.rmse[ch][0, 0] == pytest.approx(rmse, rel=0.03, abs=1e-3), ch
        assert r.thd[ch][0, 0] == pytest.approx(thd, rel=0.05, abs=0.05), ch


def test_lightly_damped_swing_reaches_the_true_steady_state():
    """The swing (damping ratio 0.00056) near resonance: shooting finds the orbit a 2500 s
    run reaches, where a period-to-period test after a short run would be fooled."""
    p = model.default_params("swing")
    fast = sweep("swing", p, [5.0], [0.69])
    slow = sweep("swing", p, [5.0], [0.69], shoot=False, tol=1e-5, max_time=6000)
    assert fast.steady[0, 0] and slow.steady[0, 0]
    assert slow.settle_time[0, 0] > 1000  # it really takes that long by plain simulation
    assert fast.settle_time[0, 0] < 100
    assert fast.rmse["theta_swing"][0, 0] == pytest.approx(slow.rmse["theta_swing"][0, 0],
                                                          rel=0.01)


def test_small_amplitude_off_resonance_is_linear_and_thd_grows_where_friction_rules():
    sw = sweep("swing", model.default_params("swing"), [0.1, 5.0], [0.1, 0.69])
    rm = sw.rmse["theta_swing"]
    # small amplitude, far below resonance: both models agree; near resonance, large
    # amplitude: the largest error of the four
    assert rm[0, 0] < 0.01 * rm[1, 1] and sw.fit["omega_swing"][0, 0] > 90
    assert rm[1, 1] == rm.max()
    pd = sweep("pendulum", model.default_params("pendulum"), [0.1, 0.4], [0.1, 1.4])
    # the slowest, smallest motion that still breaks friction away has the most distortion
    assert pd.thd["omega_rel"][0, 0] == np.nanmax(pd.thd["omega_rel"])
    # friction matters less at the larger amplitude, at either frequency; the fastest,
    # largest motion is close to a pure sine
    assert np.all(pd.thd["omega_rel"][1] < pd.thd["omega_rel"][0])
    assert pd.thd["omega_rel"][1, 1] < 5.0
    # the velocity weights harmonic k by k against the angle: its THD is the larger one
    assert np.all(pd.thd["omega_rel"] > pd.thd["theta_rel"])


def test_flags_a_pendulum_that_falls_over():
    p = model.default_params("pendulum")
    r = sweep("pendulum", p, [0.05, 3.0], [0.55])
    flagged = {fl["amplitude"]: fl["flags"] for fl in r.flags}
    assert 0.05 not in flagged
    assert "fell" in flagged[3.0] or "spring" in flagged[3.0]


def test_document_and_html(tmp_path):
    p = model.default_params("swing")
    r = sweep("swing", p, [0.5, 2.0, 4.0], [0.3, 0.7, 1.1])
    doc = r.to_dict()
    text = json.dumps(doc, allow_nan=False)
    assert len(doc["rmse"]["theta_swing"]) == 3 and len(doc["rmse"]["theta_swing"][0]) == 3
    for key in ("amplitudes", "frequencies", "rmse", "fit", "thd", "steady", "flags"):
        assert key in doc
    assert "omega_swing" in text
    out = write_sweep_html(tmp_path / "s.html", [doc])
    html = out.read_text()
    assert html.count("frequency, Hz") >= 6 and "THD of the nonlinear model" in html


def test_bad_requests():
    p = model.default_params("pendulum")
    with pytest.raises(ConfigError, match="input 'tau_swing'"):
        sweep("pendulum", p, [1.0], [0.5], input="tau_swing")
    with pytest.raises(ConfigError, match="amplitudes"):
        sweep("pendulum", p, [-1.0], [0.5])
    with pytest.raises(ConfigError, match="frequencies"):
        sweep("pendulum", p, [1.0], [0.0])
    with pytest.raises(ConfigError, match="parameters are for"):
        sweep("pendulum", model.default_params("swing"), [1.0], [0.5])


def test_sweep_cli(tmp_path, capsys):
    from model.cli.main import main

    rc = main(["sweep", "--config", "swing", "--amplitudes", "0.5,2", "--frequencies",
               "0.3:0.9:3", "--out", str(tmp_path / "s.json"), "--html", str(tmp_path / "s.html")])
    assert rc == 0
    doc = json.loads((tmp_path / "s.json").read_text())
    assert doc["amplitudes"] == [0.5, 2.0] and len(doc["frequencies"]) == 3
    assert "RMSE max" in capsys.readouterr().out
    rc = main(["sweep", "--config", "swing", "--amplitudes", "0.5:x:3", "--out",
               str(tmp_path / "b.json")])
    assert rc == 2 and "--amplitudes" in capsys.readouterr().err
    rc = main(["sweep", "--config", "pendulum", "--input", "tau_swing", "--out",
               str(tmp_path / "c.json")])
    assert rc == 2 and "tau_swing" in capsys.readouterr().err
