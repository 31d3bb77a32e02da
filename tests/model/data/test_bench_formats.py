"""The files benches write, read as a CSV would be: MATLAB structs, N x k matrices with a
column list (in the file or given), v7.3 (HDF5) files, and CSVs with ';' or tabs and
decimal commas. Every file here is written by scipy.io.savemat or h5py, not by ipwec."""

from __future__ import annotations

import numpy as np
import pytest

from model import TrialError, read_trial
from model.core.errors import TrialTooLarge
from model.data.trials import read_trial_parts
from tests.bench_files import MatStructArray, european_csv, mat73_bytes, savemat_bytes

N = 3000


@pytest.fixture(scope="module")
def cols():
    t = np.arange(N) * 1e-3
    return {"t": t, "tau_gen": np.sin(t), "theta_rel": 0.01 * np.sin(3 * t),
            "omega_rel": 0.03 * np.cos(3 * t)}


def _same(tr, cols):
    assert tr.n == N
    for k, v in cols.items():
        np.testing.assert_allclose(tr.t if k == "t" else tr.get(k), v, rtol=1e-12, atol=1e-15,
                                   err_msg=k)


def _matrix(cols):
    return np.column_stack(list(cols.values()))


# ---- MATLAB v5/v7 (scipy.io.savemat) --------------------------------------------------------
def test_a_struct_of_vectors_is_a_trial(cols):
    # save('trial.mat', 'data') of a struct; its char field is metadata (config), a scalar too
    tr = read_trial(savemat_bytes({"data": {**cols, "config": "pendulum", "fs": 1000}}))
    _same(tr, cols)
    assert tr.config == "pendulum" and tr.metadata["fs"] == "1000"
    # the same struct as loadmat's default sees it: a record array
    rec = np.array([tuple(cols.values())], dtype=[(k, "O") for k in cols])
    _same(read_trial(savemat_bytes({"data": rec}), config="pendulum"), cols)


def test_a_matrix_with_a_column_list_is_a_trial(cols):
    m, names = _matrix(cols), list(cols)
    cell = np.array(names, dtype=object)  # a cell array {'t', 'tau_gen', ...}
    _same(read_trial(savemat_bytes({"M": m, "columns": cell}), config="pendulum"), cols)
    # a char matrix of names (padded rows), under another variable name
    _same(read_trial(savemat_bytes({"X": m, "names": np.array(names)}), config="pendulum"),
          cols)
    # the names given by the user (a list or comma-separated), channels as rows (k x N)
    _same(read_trial(savemat_bytes({"M": m}), config="pendulum", columns=names), cols)
    _same(read_trial(savemat_bytes({"M": m.T}), config="pendulum",
                     columns="t, tau_gen, theta_rel, omega_rel"), cols)
    # a unit in a name converts as in a CSV header
    deg = m.copy()
    deg[:, 2] = np.degrees(deg[:, 2])
    tr = read_trial(savemat_bytes({"M": deg, "columns": np.array(
        ["t", "tau_gen", "theta_rel[deg]", "omega_rel"], dtype=object)}), config="pendulum")
    _same(tr, cols)


def test_a_matrix_whose_names_do_not_fit_is_refused_naming_both(cols):
    m5 = np.column_stack([_matrix(cols), cols["t"]])
    cell = np.array(list(cols), dtype=object)
    with pytest.raises(TrialError, match=r"variable 'M' is 3000 x 5: 5 columns, but variable "
                       r"'columns' gives 4 names \(t, tau_gen, theta_rel, omega_rel\)") as e:
        read_trial(savemat_bytes({"M": m5, "columns": cell}), config="pendulum")
    assert e.value.column == "M"
    with pytest.raises(TrialError, match="5 columns, but the columns option gives 4 names"):
        read_trial(savemat_bytes({"M": m5}), config="pendulum", columns=list(cols))
    with pytest.raises(TrialError, match=r"'M' is a 3000 x 4 matrix without column names.*"
                                         r"--columns"):
        read_trial(savemat_bytes({"M": _matrix(cols)}), config="pendulum")
    with pytest.raises(TrialError, match="names column 't' twice"):
        read_trial(savemat_bytes({"M": _matrix(cols)}), columns=["t", "t", "a", "b"])
    with pytest.raises(TrialError, match=r"2 numeric matrices \(variable 'A' 3000 x 4, "
                                         r"variable 'B' 3000 x 4\)"):
        read_trial(savemat_bytes({"A": _matrix(cols), "B": _matrix(cols), "columns": cell}))


def test_what_cannot_be_a_trial_is_named(cols):
    with pytest.raises(TrialError, match=r"no numeric vector variables.*found variable "
                                         r"'data' \(a struct array of 2 elements"):
        read_trial(savemat_bytes({"data": np.array([{"t": cols["t"]}, {"t": cols["t"]}])}))
    with pytest.raises(TrialError, match="two variables give 't': variable 't' and field "
                                         "data.t"):
        read_trial(savemat_bytes({"t": cols["t"], "data": {"t": cols["t"]}}))
    with pytest.raises(TrialError, match="variable 'theta_rel' is complex") as e:
        read_trial(savemat_bytes({**cols, "theta_rel": cols["theta_rel"] * 1j}))
    assert e.value.column == "theta_rel"
    with pytest.raises(TrialError, match=r"differ in length \(.*omega_rel 2990"):
        read_trial(savemat_bytes({"data": {**cols, "omega_rel": cols["omega_rel"][:-10]}}))
    # vector columns and a matrix without names: the matrix is not read (a calibration)
    tr = read_trial(savemat_bytes({**cols, "calibration": np.eye(3)}), config="pendulum")
    _same(tr, cols)


# ---- MATLAB v7.3 (HDF5, h5py) ---------------------------------------------------------------
@pytest.mark.parametrize("userblock", [True, False])
def test_v73_struct_and_matrix_read_as_matlab_stored_them(cols, userblock):
    tr = read_trial(mat73_bytes({"data": {**cols, "config": "pendulum", "operator": "Zoë"}},
                                userblock=userblock))
    _same(tr, cols)
    assert tr.config == "pendulum" and tr.metadata["operator"] == "Zoë"  # uint16 chars
    # an N x k matrix, stored k x N, with a cell array of its names
    data = mat73_bytes({"M": _matrix(cols), "columns": list(cols), "empty": None},
                       userblock=userblock)
    _same(read_trial(data, config="pendulum"), cols)
    _same(read_trial(mat73_bytes(dict(cols), userblock=userblock), config="pendulum"), cols)


def test_v73_storage_is_transposed_back():
    """The dataset of a MATLAB 3000 x 4 matrix is 4 x 3000: read back as 3000 rows."""
    import io

    import h5py

    t = np.arange(N) * 1e-3
    m = np.column_stack([t, 0 * t, 0.001 * t, 0.001 + 0 * t])
    data = mat73_bytes({"M": m})
    with h5py.File(io.BytesIO(data), "r") as f:
        assert f["M"].shape == (4, N) and f["M"].attrs["MATLAB_class"] == b"double"
    tr = read_trial(data, columns=["t", "tau_gen", "theta_rel", "omega_rel"])
    np.testing.assert_allclose(tr.get("theta_rel"), 0.001 * t, atol=1e-15)


def test_v73_refusals_name_the_variable(cols):
    m5 = np.column_stack([_matrix(cols), cols["t"]])
    with pytest.raises(TrialError, match=r"variable 'M' is 3000 x 5: 5 columns, but variable "
                                         r"'columns' gives 4 names"):
        read_trial(mat73_bytes({"M": m5, "columns": list(cols)}), config="pendulum")
    arr = MatStructArray([{"t": cols["t"]}, {"t": cols["t"]}])
    with pytest.raises(TrialError, match=r"variable 'runs' \(a struct array of 2 elements"):
        read_trial(mat73_bytes({"runs": arr}))
    with pytest.raises(TrialError, match="v7.3"):  # HDF5's signature, then nothing readable
        read_trial(b"\x00" * 512 + b"\x89HDF\r\n\x1a\n" + b"\x00" * 100, config="pendulum")


def test_the_row_limit_holds_for_matlab_files(cols):
    with pytest.raises(TrialTooLarge, match="3000 rows, more than the 1000"):
        read_trial_parts(mat73_bytes({"data": cols}), max_rows=1000)
    with pytest.raises(TrialTooLarge, match="more than the 1000"):
        read_trial_parts(savemat_bytes({"data": cols}), max_rows=1000)  # inside a struct


# ---- CSV: separators and decimal commas -----------------------------------------------------
def test_a_semicolon_csv_with_decimal_commas_is_read(cols):
    text = european_csv(cols, meta={"config": "pendulum"})
    assert b";0,001;" in text or b"0,001;" in text
    _same(read_trial(text), cols)  # unambiguous: found from the file
    _same(read_trial(text, sep=";", decimal=","), cols)
    tabs = european_csv(cols, sep="\t")
    _same(read_trial(tabs, config="pendulum"), cols)
    _same(read_trial(tabs, config="pendulum", sep="tab", decimal=","), cols)
    # ';' with decimal points
    points = text.replace(b",", b".")
    _same(read_trial(points), cols)
    _same(read_trial(points, sep=";", decimal="."), cols)


def _with_cell(lines, row, col, value):
    """The CSV ``lines`` with data row ``row`` (1-based) field ``col`` set to ``value``."""
    fields = lines[1 + row].split(";")  # after the metadata line and the header
    fields[col] = value
    return "\n".join(lines[:1 + row] + [";".join(fields)] + lines[2 + row:]) + "\n"


def test_csv_options_and_refusals_name_the_column_and_row(cols):
    text = european_csv(cols, meta={"config": "pendulum"}).decode()
    lines = text.splitlines()
    # a decimal point among the commas of the first rows: ambiguous, refused with what to give
    early = _with_cell(lines, 10, 2, "0.5")
    with pytest.raises(TrialError, match="one field.*delimiter ';'.*sep"):
        read_trial(early)
    with pytest.raises(TrialError, match=r"column 'theta_rel' has non-numeric value '0.5' at "
                                         r"row 10 \(file line 12\).*decimal mark is ','") as e:
        read_trial(early, sep=";", decimal=",")
    assert (e.value.column, e.value.row) == ("theta_rel", 10)
    # further on (the decimal comma found from the first rows), the cell is named all the same
    with pytest.raises(TrialError, match=r"column 'theta_rel' has non-numeric value '0.5' at "
                                         r"row 700 \(file line 702\)"):
        read_trial(_with_cell(lines, 700, 2, "0.5"))
    with pytest.raises(TrialError, match=r"column 'theta_rel' has non-numeric value 'abc' at "
                                         r"row 700"):
        read_trial(_with_cell(lines, 700, 2, "abc"))
    with pytest.raises(TrialError, match=r"non-numeric value '0,0'.*decimal ','"):
        read_trial(text, decimal=".")  # told '.', the commas are named
    with pytest.raises(TrialError, match="decimal ',' needs another separator than ','"):
        read_trial(text, sep=",", decimal=",")
    with pytest.raises(TrialError, match=r"sep '\|': the separator must be"):
        read_trial(text, sep="|")
    with pytest.raises(TrialError, match="decimal 'x': the decimal mark must be"):
        read_trial(text, decimal="x")
    with pytest.raises(TrialError, match="the header .* is separated by commas"):
        read_trial("t,theta_rel\n0,0.1\n0.001,0.1\n", decimal=",")
