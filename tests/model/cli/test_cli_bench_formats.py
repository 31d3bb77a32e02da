"""The CLI on the files benches write (MATLAB structs, matrices with a column list, v7.3,
';'/decimal-comma CSVs; written by scipy and h5py, not ipwec), and with parameter bounds
widened by --bound: a what-if simulation and an identification beyond the paper's."""

from __future__ import annotations

import json

import numpy as np
import pytest

import model
from model import read_trial
from model.cli.main import main
from model.data.trials import write_trial
from tests.bench_files import columns_of, european_csv, mat73_bytes, savemat_bytes


@pytest.fixture(scope="module")
def trial(bench):
    """A 20 s emulated pendulum trial (inputs and measured outputs)."""
    return bench("pendulum", seed=2, duration=20.0)["validation"]


def _files(cols) -> dict[str, tuple[bytes, list[str]]]:
    """name -> (file bytes, the extra CLI options it needs)."""
    names = list(cols)
    m = np.column_stack(list(cols.values()))
    return {
        "struct.mat": (savemat_bytes({"data": {**cols, "config": "pendulum"}}), []),
        "matrix.mat": (savemat_bytes({"M": m, "columns": np.array(names, dtype=object)}), []),
        "bare_matrix.mat": (savemat_bytes({"M": m}), ["--columns", ",".join(names)]),
        "v73_struct.mat": (mat73_bytes({"data": {**cols, "config": "pendulum"}}), []),
        "v73_matrix.mat": (mat73_bytes({"M": m, "columns": names}), []),
        "semicolon.csv": (european_csv(cols), []),
        "semicolon_told.csv": (european_csv(cols), ["--sep", ";", "--decimal", ","]),
        "tabs.txt": (european_csv(cols, sep="\t"), ["--sep", "tab", "--decimal", ","]),
    }


def test_simulate_reads_every_bench_format(trial, tmp_path, capsys):
    ref_in = write_trial(tmp_path / "ref.csv", trial)
    assert main(["simulate", "--config", "pendulum", "--trial", str(ref_in),
                 "--out", str(tmp_path / "ref_out.csv")]) == 0
    ref = read_trial(tmp_path / "ref_out.csv")
    ref_fits = capsys.readouterr().out.split("\n", 1)[1]
    for name, (data, opts) in _files(columns_of(trial)).items():
        path = tmp_path / name
        path.write_bytes(data)
        out = tmp_path / f"{name}.out.csv"
        assert main(["simulate", "--config", "pendulum", "--trial", str(path),
                     "--out", str(out), *opts]) == 0, name
        got = read_trial(out)
        np.testing.assert_allclose(got.get("theta_rel"), ref.get("theta_rel"), rtol=1e-9,
                                   atol=1e-12, err_msg=name)
        assert capsys.readouterr().out.split("\n", 1)[1] == ref_fits, name  # same scores


def test_a_bad_file_is_a_clear_cli_error(trial, tmp_path, capsys):
    cols = columns_of(trial)
    m5 = np.column_stack([*cols.values(), cols["t"]])
    path = tmp_path / "five.mat"
    path.write_bytes(savemat_bytes({"M": m5, "columns": np.array(list(cols), dtype=object)}))
    assert main(["simulate", "--config", "pendulum", "--trial", str(path),
                 "--out", str(tmp_path / "o.csv")]) == 2
    err = capsys.readouterr().err
    assert "five.mat" in err and "5 columns" in err and "4 names" in err
    csv = tmp_path / "bad.csv"
    csv.write_bytes(european_csv(cols).replace(b"\n0,05;", b"\n0,05;x", 1))
    assert main(["simulate", "--config", "pendulum", "--trial", str(csv),
                 "--out", str(tmp_path / "o.csv")]) == 2
    err = capsys.readouterr().err
    assert "column 'tau_gen'" in err and "row 51" in err


def test_a_widened_bound_admits_a_what_if_simulation(trial, tmp_path, capsys):
    src = write_trial(tmp_path / "in.csv", trial)
    params = tmp_path / "heavy.json"
    params.write_text(json.dumps({"m_2": 20.0}))
    args = ["simulate", "--config", "pendulum", "--trial", str(src), "--params", str(params)]
    assert main([*args, "--out", str(tmp_path / "refused.csv")]) == 2
    err = capsys.readouterr().err
    assert "m_2 = 20 kg is outside its bounds [13, 15]" in err and "--bound m_2=" in err
    out = tmp_path / "heavy.csv"
    assert main([*args, "--bound", "m_2=0.5:30", "--out", str(out)]) == 0
    heavy = read_trial(out).get("theta_rel")
    p = model.default_params("pendulum")
    want = model.simulate_trial(trial, "pendulum", p.replace(
        bounds={"m_2": (0.5, 30.0)}, m_2=20.0)).channel("theta_rel")
    default = model.simulate_trial(trial, "pendulum", p).channel("theta_rel")
    np.testing.assert_allclose(heavy, want, rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(heavy - default)) > 1e-3  # m_2 = 20 was simulated
    for bad, words in (("m_2=-1:30", "lower bound -1 kg is physically impossible"),
                       ("m_2=30:1", "lower 30 must be below upper 1"),
                       ("m_2=abc", "expected NAME=LO:HI"),
                       ("mass=1:2", "unknown parameter 'mass'")):
        assert main([*args, "--bound", bad, "--out", str(tmp_path / "x.csv")]) == 2, bad
        assert words in capsys.readouterr().err, bad


def test_identify_beyond_the_paper_s_bound_with_a_widened_one(tmp_path, capsys):
    """A bench whose pendulum weighs 20 kg (more than the paper's 15 kg bound), its trials
    given as a MATLAB v7.3 file and a ';'/decimal-comma CSV: with the paper's bounds m_2
    ends at the upper bound and the warning says which; with --bound it is found."""
    truth = tmp_path / "truth.json"
    truth.write_text(json.dumps({"m_2": 20.0}))
    d = tmp_path / "bench"
    assert main(["bench", "--config", "pendulum", "--duration", "40", "--seed", "3",
                 "--params", str(truth), "--bound", "m_2=5:30", "--out-dir", str(d)]) == 0
    t1, t2 = read_trial(d / "train_1.csv"), read_trial(d / "train_2.csv")
    (tmp_path / "train_1.mat").write_bytes(mat73_bytes({"data": columns_of(t1)}))
    (tmp_path / "train_2.csv").write_bytes(european_csv(columns_of(t2)))
    base = ["identify", "--config", "pendulum", "--train", str(tmp_path / "train_1.mat"),
            str(tmp_path / "train_2.csv"), "--free", "m_2"]
    capsys.readouterr()
    assert main([*base, "--out", str(tmp_path / "paper.json")]) == 0
    printed = capsys.readouterr().out
    assert "warning: m_2 = 15 kg ended at its upper bound 15 kg (bounds [13, 15])" in printed
    assert "--bound m_2=LO:HI" in printed
    assert main([*base, "--bound", "m_2=5:30", "--out", str(tmp_path / "wide.json")]) == 0
    doc = json.loads((tmp_path / "wide.json").read_text())
    row = next(r for r in doc["table"] if r["name"] == "m_2")
    assert (row["min"], row["max"]) == (5.0, 30.0)
    assert row["estimate"] == pytest.approx(20.0, rel=0.03)  # other parameters at the start
    assert not any("bound" in w for w in doc["warnings"])
