"""Parquet and MATLAB trial files: the same table, units, mapping and refusals as a CSV."""

from __future__ import annotations

import io

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from scipy.io import savemat

from model import TrialError, read_trial


@pytest.fixture
def arrays():
    t = np.arange(3000) * 1e-3
    return {"t": t, "tau_gen": np.sin(t), "theta_rel": 0.01 * np.sin(3 * t),
            "omega_rel": 0.03 * np.cos(3 * t)}


def _parquet(columns, metadata=None) -> bytes:
    table = pa.table(columns).replace_schema_metadata(metadata or {})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return sink.getvalue().to_pybytes()


def _mat(variables) -> bytes:
    buf = io.BytesIO()
    savemat(buf, variables)
    return buf.getvalue()


@pytest.mark.parametrize("write", [_parquet, _mat])
def test_parquet_and_mat_read_as_a_csv_would(write, arrays):
    degrees = {**arrays, "theta_rel_deg": np.degrees(arrays["theta_rel"])}
    del degrees["theta_rel"]
    data = write(degrees)
    tr = read_trial(data, config="pendulum", mapping={"theta_rel": "theta_rel_deg[deg]"})
    assert tr.n == 3000 and np.allclose(tr.get("theta_rel"), arrays["theta_rel"])
    assert np.allclose(tr.get("tau_gen"), arrays["tau_gen"])
    with pytest.raises(TrialError, match="theta_rel"):  # a needed column missing
        read_trial(data, config="pendulum")


def test_metadata_and_refusals_of_the_binary_formats(arrays):
    tr = read_trial(_parquet(arrays, {"config": "pendulum", "operator": "A"}))
    assert tr.config == "pendulum" and tr.metadata["operator"] == "A"
    tr = read_trial(_mat({**arrays, "config": "pendulum"}))
    assert tr.config == "pendulum"
    bad = {**arrays, "omega_rel": arrays["omega_rel"][:-5]}
    with pytest.raises(TrialError, match="differ in length"):
        read_trial(_mat(bad), config="pendulum")
    holes = {**arrays, "theta_rel": arrays["theta_rel"].copy()}
    holes["theta_rel"][100:110] = np.nan
    with pytest.raises(TrialError, match="theta_rel") as err:  # the row range is named
        read_trial(_parquet(holes), config="pendulum")
    assert "101" in str(err.value)
    with pytest.raises(TrialError, match="v7.3"):
        read_trial(b"\x00" * 512 + b"\x89HDF\r\n\x1a\n" + b"\x00" * 100, config="pendulum")
