import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from model import read_trial
from model.cli.main import main

ROOT = Path(__file__).resolve().parents[2]


def test_signal_then_simulate_round_trip(tmp_path, capsys):
    sig = tmp_path / "sig.csv"
    assert main(["signal", "multisine", "--config", "system", "--period", "20", "--periods",
                 "1", "--out", str(sig)]) == 0
    tr = read_trial(sig, config="system", require_outputs=False)
    assert tr.n == 20_000 and tr.has("tau_swing") and tr.has("tau_gen")
    out = tmp_path / "sim.csv"
    assert main(["simulate", "--config", "system", "--trial", str(sig), "--out", str(out)]) == 0
    res = read_trial(out, config="system")
    assert res.metadata["x0"] == "equilibrium"  # input-only trial: SPEC fallback
    assert np.ptp(res.get("theta_rel")) > 0
    # simulating the simulated file from its first sample reproduces it
    both = tmp_path / "both.csv"
    tr2 = tmp_path / "trial.csv"
    a = pd.read_csv(sig, comment="#")
    b = pd.read_csv(out, comment="#")
    pd.concat([a, b.drop(columns="t")], axis=1).to_csv(tr2, index=False)
    assert main(["simulate", "--config", "system", "--trial", str(tr2), "--out", str(both)]) == 0
    printed = capsys.readouterr().out
    fits = [float(v) for v in re.findall(r"fit\s+([-\d.]+) %", printed)]
    assert len(fits) == 4 and min(fits) > 99.99


def test_modes_json(capsys):
    assert main(["modes", "--config", "pendulum", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    (m,) = data["modes"]
    assert 0.1 < m["natural_frequency_hz"] < 2 and 0 < m["damping_ratio"] < 1
    assert "theta_rel" in data["equilibrium_rad"]


def test_errors_exit_2_with_a_message(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,tau_gen,theta_rel\n0,0,0\n0.001,0,nan\n")
    assert main(["simulate", "--config", "pendulum", "--trial", str(bad), "--out",
                 str(tmp_path / "o.csv")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "theta_rel" in err and "row 2" in err
    p = tmp_path / "p.json"
    p.write_text(json.dumps({"m_2": -3}))
    assert main(["modes", "--config", "pendulum", "--params", str(p)]) == 2
    assert "m_2" in capsys.readouterr().err


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    cmds = re.findall(r"```(?:sh|bash)?\n(.*?)\n```", readme, flags=re.S)
    assert len(cmds) >= 2
    test_cmd = cmds[1].strip()
    assert "pytest" in test_cmd
    assert test_cmd in ci


def test_bench_then_identify(tmp_path, capsys):
    d = tmp_path / "bench"
    assert main(["bench", "--config", "pendulum", "--duration", "40", "--seed", "3",
                 "--effect", "quadratic_drag:pendulum:c_q=0.01", "--out-dir", str(d)]) == 0
    truth = json.loads((d / "truth.json").read_text())
    assert truth["effects"][0]["effect"] == "quadratic_drag"
    out = tmp_path / "result.json"
    assert main(["identify", "--config", "pendulum", "--train", str(d / "train_1.csv"),
                 str(d / "train_2.csv"), "--validate", str(d / "validation.csv"),
                 "--free", "J_2,b_rel,mu_2", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    for key in ("estimates", "table", "fit", "rmse", "warnings", "method", "elapsed_s"):
        assert key in doc
    assert len(doc["fit"]["train"]) == 2 and len(doc["fit"]["validation"]) == 1
    v = doc["fit"]["validation"][0]
    assert set(v["nonlinear"]) == {"theta_rel", "omega_rel"} and "linear" in v
    row = {r["name"]: r for r in doc["table"]}["J_2"]
    assert row["free"] and row["ci95"][0] < row["estimate"] < row["ci95"][1]
    assert "%" in capsys.readouterr().err  # progress was shown


def test_bench_refuses_a_bad_effect(tmp_path, capsys):
    assert main(["bench", "--config", "swing", "--effect", "backlash:pendulum:delta=0.01",
                 "--out-dir", str(tmp_path)]) == 2
    assert "does not exist in config 'swing'" in capsys.readouterr().err


@pytest.mark.slow
def test_reproduce_writes_tables_and_report(tmp_path):
    assert main(["reproduce", "--out-dir", str(tmp_path), "--duration", "60"]) == 0
    tables = json.loads((tmp_path / "tables.json").read_text())
    assert set(tables) == {"swing", "pendulum", "system"}
    html = (tmp_path / "report.html").read_text()
    assert html.count("<table") >= 6 and "Plotly.newPlot" in html
    assert "cdn.plot.ly" not in html.split("<script")[1][:200]
