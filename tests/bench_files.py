"""Trial files as a bench writes them, made by scipy.io.savemat and h5py (never by ipwec):
MATLAB v5 structs and matrices, MATLAB v7.3 (HDF5) files laid out as MATLAB lays them out,
and CSVs with ';' or tabs and decimal commas. Shared by tests/model/data, tests/model/cli
and tests/server (``from tests.bench_files import ...``)."""

from __future__ import annotations

import io

import h5py
import numpy as np
from scipy.io import savemat

__all__ = ["columns_of", "savemat_bytes", "mat73_bytes", "european_csv", "MatStructArray"]


def columns_of(trial) -> dict[str, np.ndarray]:
    """``{"t": ..., role: ...}`` of a model Trial, t first."""
    return {"t": np.asarray(trial.t), **{k: np.asarray(v) for k, v in trial.columns.items()}}


def savemat_bytes(variables: dict) -> bytes:
    """What MATLAB's ``save(..., '-v7')`` of these variables writes (scipy's writer): a dict
    is a struct, an object array of strings a cell array, a str array a char matrix."""
    buf = io.BytesIO()
    savemat(buf, variables)
    return buf.getvalue()


class MatStructArray(list):
    """A 1 x n MATLAB struct array (each element a dict of fields) for :func:`mat73_bytes`."""


#: the text MATLAB writes at the start of a v7.3 file's 512-byte userblock
_HEADER = (b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 "
           b"HDF5 schema 1.00 .")


def mat73_bytes(variables: dict, userblock: bool = True) -> bytes:
    """A MATLAB v7.3 file as MATLAB writes it: HDF5 after a 512-byte userblock with MATLAB's
    header text (``userblock=False``: none), each variable a dataset with a MATLAB_class
    attribute, stored transposed (MATLAB is column-major: its N x k matrix is a k x N
    dataset, a column vector 1 x N), char arrays as uint16 codes, a struct a group of its
    fields, a cell array a dataset of object references into ``#refs#``, an empty array
    its dimensions with MATLAB_empty = 1.

    Values: a 1-D array is a column vector (N x 1), a 2-D array a matrix, a str a char row,
    a list of str a 1 x k cell array, a dict a struct, a :class:`MatStructArray` a struct
    array, None an empty double."""
    buf = io.BytesIO()
    with h5py.File(buf, "w", **({"userblock_size": 512} if userblock else {})) as f:
        for name, value in variables.items():
            _put(f, f, name, value)
    data = bytearray(buf.getvalue())
    if userblock:
        data[:116] = _HEADER.ljust(116)
        data[116:128] = b"\x00" * 8 + b"\x00\x02IM"  # subsystem offset, version, endianness
    return bytes(data)


def _cls(d, name: str) -> None:
    d.attrs["MATLAB_class"] = np.bytes_(name)


def _put(f, group, name: str, value) -> None:
    if isinstance(value, MatStructArray):
        g = group.create_group(name)
        _cls(g, "struct")
        refs = f.require_group("#refs#")
        for field in value[0]:
            rr = []
            for i, el in enumerate(value):
                key = f"{name}_{field}_{i}"
                _put(f, refs, key, el[field])
                rr.append(refs[key].ref)
            g.create_dataset(field, data=np.array(rr, dtype=h5py.ref_dtype).reshape(-1, 1))
    elif isinstance(value, dict):
        g = group.create_group(name)
        _cls(g, "struct")
        for k, v in value.items():
            _put(f, g, k, v)
    elif isinstance(value, str):
        d = group.create_dataset(name, data=np.array([[ord(c)] for c in value], np.uint16))
        _cls(d, "char")
        d.attrs["MATLAB_int_decode"] = np.int32(2)
    elif isinstance(value, list):
        refs = f.require_group("#refs#")
        rr = []
        for i, s in enumerate(value):
            key = f"{name}_{i}"
            _put(f, refs, key, s)
            rr.append(refs[key].ref)
        d = group.create_dataset(name, data=np.array(rr, dtype=h5py.ref_dtype).reshape(-1, 1))
        _cls(d, "cell")
    elif value is None:
        d = group.create_dataset(name, data=np.array([0, 0], np.uint64))
        _cls(d, "double")
        d.attrs["MATLAB_empty"] = np.uint8(1)
    else:
        arr = np.asarray(value, dtype=float)
        matlab = arr.reshape(-1, 1) if arr.ndim == 1 else np.atleast_2d(arr)  # N x 1
        d = group.create_dataset(name, data=np.ascontiguousarray(matlab.T))
        _cls(d, "double")


def european_csv(columns: dict[str, np.ndarray], sep: str = ";", meta: dict | None = None,
                 header: list[str] | None = None) -> bytes:
    """A CSV as a spreadsheet set to a European locale writes it: ``sep`` between fields,
    decimal commas (``0,5``), ``# key: value`` lines first."""
    names = header or list(columns)
    lines = [f"# {k}: {v}" for k, v in (meta or {}).items()] + [sep.join(names)]
    arrays = list(columns.values())
    for i in range(arrays[0].size):
        lines.append(sep.join(repr(float(a[i])).replace(".", ",") for a in arrays))
    return ("\n".join(lines) + "\n").encode()
