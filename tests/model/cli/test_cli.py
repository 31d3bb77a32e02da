import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import model
from model import read_trial
from model.cli.main import main
from model.cli.simulate import DEFAULT_RMS

ROOT = Path(__file__).resolve().parents[3]


def test_signal_then_simulate_round_trip(tmp_path, capsys):
    sig = tmp_path / "sig.csv"
    assert main(["signal", "multisine", "--config", "system", "--period", "20", "--periods",
                 "1", "--out", str(sig)]) == 0
    tr = read_trial(sig, config="system", require_outputs=False)
    assert tr.n == 20_000 and tr.has("tau_swing") and tr.has("tau_gen")
    for role in ("tau_swing", "tau_gen"):  # one whole period: the RMS asked for, exactly
        assert np.sqrt(np.mean(tr.get(role) ** 2)) == pytest.approx(DEFAULT_RMS[role])
    out = tmp_path / "sim.csv"
    assert main(["simulate", "--config", "system", "--trial", str(sig), "--out", str(out)]) == 0
    res = read_trial(out, config="system")
    assert res.metadata["x0"] == "equilibrium"  # input-only trial: SPEC fallback
    eq = model.equilibrium("system", model.default_params("system"))
    assert res.get("theta_swing")[0] == pytest.approx(eq[0], abs=1e-12)
    assert res.get("theta_rel")[0] == pytest.approx(eq[1], abs=1e-12)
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


def test_modes_json_is_the_model_s_modes_and_equilibrium(write_file, capsys):
    base_p = model.default_params("pendulum")
    p = base_p.replace(b_rel=2 * base_p["b_rel"])
    path = write_file("p.json", p.to_json())
    assert main(["modes", "--config", "pendulum", "--params", str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    (m,) = data["modes"]
    (ref,) = model.modes("pendulum", p)
    assert m["natural_frequency_hz"] == pytest.approx(ref["natural_frequency_hz"], rel=1e-12)
    assert m["damping_ratio"] == pytest.approx(ref["damping_ratio"], rel=1e-12)
    (base,) = model.modes("pendulum", base_p)
    assert m["damping_ratio"] > 1.5 * base["damping_ratio"]  # the file's b_rel was used
    assert data["equilibrium_rad"] == {
        "theta_rel": pytest.approx(model.equilibrium("pendulum", p)[1], abs=1e-12)}


def test_errors_exit_2_with_a_message(tmp_path, write_file, capsys):
    bad = write_file("bad.csv", "t,tau_gen,theta_rel\n0,0,0\n0.001,0,nan\n")
    assert main(["simulate", "--config", "pendulum", "--trial", str(bad), "--out",
                 str(tmp_path / "o.csv")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "theta_rel" in err and "row 2" in err
    p = write_file("p.json", json.dumps({"m_2": -3}))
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


def test_bench_writes_the_protocol_and_its_truth(pendulum_bench, bench):
    run = pendulum_bench
    truth = json.loads((run.dir / "truth.json").read_text())
    assert truth["effects"] == [{"effect": "quadratic_drag", "location": "pendulum",
                                 "params": {"c_q": 0.01}}]
    assert model.ParamSet.from_dict(truth["params"]) == run.truth
    emulated = bench("pendulum", run.truth, seed=run.seed, duration=run.duration)
    for name, tr in emulated.items():  # the files are those trials, to the printed digit
        got = read_trial(run.dir / f"{name}.csv", config="pendulum")
        assert got.n == tr.n == 40_000
        for ch, v in tr.columns.items():
            np.testing.assert_allclose(got.get(ch), v, rtol=1e-12, atol=1e-15, err_msg=ch)


def test_identify_from_bench_files(pendulum_bench, tmp_path, capsys):
    d = pendulum_bench.dir
    out = tmp_path / "result.json"
    assert main(["identify", "--config", "pendulum", "--train", str(d / "train_1.csv"),
                 str(d / "train_2.csv"), "--validate", str(d / "validation.csv"),
                 "--free", "J_2,b_rel,mu_2", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    for key in ("estimates", "table", "fit", "rmse", "warnings", "method", "elapsed_s"):
        assert key in doc
    assert [r["trial"] for r in doc["fit"]["train"]] == ["train_1", "train_2"]
    assert [r["trial"] for r in doc["fit"]["validation"]] == ["validation"]
    v = doc["fit"]["validation"][0]
    assert set(v["nonlinear"]) == {"theta_rel", "omega_rel"} and "linear" in v
    assert min(v["nonlinear"].values()) > 85.0
    rows = {r["name"]: r for r in doc["table"]}
    assert {n for n, r in rows.items() if r["free"]} == {"J_2", "b_rel", "mu_2"}
    start, truth = model.initial_params("pendulum"), model.default_params("pendulum")
    for name in ("m_2", "r_2", "k_backlash"):  # held at the start (the paper's initial values)
        assert rows[name]["estimate"] == start[name]
    for name in ("J_2", "mu_2"):  # moved from the start toward the truth
        assert abs(rows[name]["estimate"] - truth[name]) < abs(start[name] - truth[name])
    # the unmodelled quadratic drag shows up as extra viscous damping
    assert rows["b_rel"]["estimate"] > truth["b_rel"]
    assert "%" in capsys.readouterr().err  # progress was shown


def test_bench_refuses_a_bad_effect(tmp_path, capsys):
    assert main(["bench", "--config", "swing", "--effect", "backlash:pendulum:delta=0.01",
                 "--out-dir", str(tmp_path)]) == 2
    assert "does not exist in config 'swing'" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.xdist_group("reproduce")  # one worker runs the shared reproduction
def test_reproduce_writes_tables_and_report(reproduced):
    tables = json.loads((reproduced / "tables.json").read_text())
    assert set(tables) == {"swing", "pendulum", "system"}
    html = (reproduced / "report.html").read_text()
    assert html.count("<table") >= 6 and "Plotly.newPlot" in html
    assert "cdn.plot.ly" not in html.split("<script")[1][:200]


def test_a_bad_jacobian_setting_is_a_clear_error(monkeypatch, capsys):
    """--jacobian takes only the known methods (argparse), and a bad IPWEC_JACOBIAN is the
    command's error naming the variable (exit 2), not a failed import."""
    from model.identification import residuals

    with pytest.raises(SystemExit):
        main(["--jacobian", "exact", "modes", "--config", "pendulum"])
    monkeypatch.setattr(residuals, "DEFAULT_JACOBIAN", "bogus")
    assert main(["modes", "--config", "pendulum"]) == 2
    err = capsys.readouterr().err
    assert "IPWEC_JACOBIAN" in err and "'bogus'" in err
    assert main(["--jacobian", "fd", "modes", "--config", "pendulum"]) == 0
    assert residuals.DEFAULT_JACOBIAN == "fd"
    residuals.set_default_jacobian("auto")
