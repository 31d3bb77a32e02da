"""Trial files other than CSV: Parquet and MATLAB ``.mat`` (the paper's rig ran MATLAB).

Each becomes the same table a CSV does (one column per name, ``role`` or ``role[unit]``,
or any name a mapping points at), so the trial reader applies the same unit, mapping and
refusal rules (docs/trials.md) after this. The format is known by the file's first bytes,
not its name: Parquet starts with ``PAR1``, a MATLAB v5/v7 file with ``MATLAB 5.0 MAT-file``,
a MATLAB v7.3 file is HDF5 (its signature at byte 0 or after a 512-byte userblock).

A MATLAB file (v5/v7 through :func:`scipy.io.loadmat`, v7.3 through ``h5py``) holds its
columns in any of these forms, which may be mixed:

- one numeric vector variable per column (``t``, ``tau_gen``, ``theta_rel``, ...);
- a struct (``data.t``, ``data.theta_rel``, ...): its fields are read as variables, so
  ``save('trial.mat', 'data')`` of a struct of vectors loads as it is;
- one N x k numeric matrix with its k column names: a cell array of strings or a char
  matrix in the file (preferably called ``columns``, ``names`` or ``header``; a char
  variable of that name with comma-separated names works too), or the ``columns``
  option (CLI ``--columns t,tau_gen,theta_rel``, API form field ``columns``), which wins
  over the file's. A k x N matrix (channels as rows) is read the same way. A matrix
  without names is ignored when the file has vector columns, else refused.

Char variables and fields are metadata (``config = 'pendulum'`` as a CSV's ``# config:``
line), so are numeric scalars (``fs = 1000``). v7.3 files store arrays transposed
(MATLAB is column-major) and char arrays as uint16 codes: both are undone here. Every
refusal names the variable, field or column.
"""

from __future__ import annotations

import io
import re
from typing import Any, Sequence

import numpy as np
import pandas as pd

from ..core.errors import TrialError, TrialTooLarge

__all__ = ["sniff", "binary_table", "split_names"]

_MAT = b"MATLAB 5.0 MAT-file"
_HDF5 = b"\x89HDF\r\n\x1a\n"
#: names of a variable that holds a matrix's column names, in order of preference
_NAME_VARS = ("columns", "column_names", "colnames", "names", "header", "headers", "labels",
              "channels", "varnames", "variable_names")


def sniff(content: bytes | str) -> str:
    """"parquet", "mat" or "csv" (anything else, text included)."""
    if isinstance(content, str):
        return "csv"
    if content[:4] == b"PAR1":
        return "parquet"
    if content[:len(_MAT)] == _MAT or content[512:520] == _HDF5 or content[:8] == _HDF5:
        return "mat"
    return "csv"


def split_names(text: str) -> list[str]:
    """``"t, tau_gen ,theta_rel[deg]"`` -> ``["t", "tau_gen", "theta_rel[deg]"]`` (commas
    or semicolons between names; a unit in brackets may hold spaces)."""
    return [n.strip() for n in re.split(r"[,;]", text) if n.strip()]


def binary_table(kind: str, content: bytes, label: str, max_rows: int | None = None,
                 columns: Sequence[str] | None = None
                 ) -> tuple[pd.DataFrame, dict[str, str]]:
    """The table and metadata of a Parquet (``kind`` "parquet") or MATLAB ("mat") file;
    TrialTooLarge, before anything is decoded where the format allows, for more than
    ``max_rows`` rows. ``columns``: the names of a MATLAB file's matrix columns (ignored
    for Parquet and for a MATLAB file without a matrix)."""
    if kind == "parquet":
        return _parquet(content, label, max_rows)
    return _mat(content, label, max_rows, columns)


def _too_many(label: str, rows: int, max_rows: int | None) -> None:
    if max_rows is not None and rows > max_rows:
        raise TrialTooLarge(f"{label}: {rows} rows, more than the {max_rows} allowed")


def _parquet(content: bytes, label: str, max_rows: int | None) -> tuple[pd.DataFrame, dict]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        meta_rows = pq.ParquetFile(pa.BufferReader(content)).metadata.num_rows
        _too_many(label, meta_rows, max_rows)
        table = pq.read_table(pa.BufferReader(content))
    except TrialError:
        raise
    except Exception as exc:  # whatever a damaged file makes pyarrow raise
        raise TrialError(f"{label}: not a readable Parquet file ({exc})") from None
    meta = {k.decode(errors="replace"): v.decode(errors="replace")
            for k, v in (table.schema.metadata or {}).items() if not k.startswith(b"pandas")}
    return table.to_pandas(), meta


class _Other:
    """A variable this reader does not take (a struct array, a cell of numbers, ...)."""

    def __init__(self, what: str):
        self.what = what


def _mat(content: bytes, label: str, max_rows: int | None,
         columns: Sequence[str] | None) -> tuple[pd.DataFrame, dict]:
    if _HDF5 in (content[512:520], content[:8]):
        variables = _mat73_variables(content, label, max_rows)
    else:
        variables = _mat5_variables(content, label, max_rows)
    df, meta = _assemble(variables, label, columns)
    _too_many(label, len(df), max_rows)
    return df, meta


# ---- MATLAB v5/v7 (scipy) ------------------------------------------------------------------
def _mat5_variables(content: bytes, label: str, max_rows: int | None) -> dict[str, Any]:
    from scipy.io import loadmat, whosmat

    try:
        sizes = [max(shape, default=0) for _, shape, cls in whosmat(io.BytesIO(content))
                 if cls != "char"]
        _too_many(label, max(sizes, default=0), max_rows)
        mat = loadmat(io.BytesIO(content), squeeze_me=True, struct_as_record=False)
    except TrialError:
        raise
    except Exception as exc:  # whatever a damaged file makes scipy raise
        raise TrialError(f"{label}: not a readable MATLAB file ({exc})") from None
    return {k: _from_mat5(v) for k, v in mat.items() if not k.startswith("__")}


def _from_mat5(value) -> Any:
    """A loadmat value as str, list[str], a numeric ndarray, a dict (a struct) or _Other."""
    from scipy.io.matlab import mat_struct

    if isinstance(value, mat_struct):
        return {f: _from_mat5(getattr(value, f)) for f in value._fieldnames}
    if isinstance(value, (str, bytes)):
        return value.decode(errors="replace") if isinstance(value, bytes) else value
    if isinstance(value, (int, float, bool, np.number, np.bool_)):
        return np.asarray(value)
    if not isinstance(value, np.ndarray):
        return _Other(f"a {type(value).__name__}")  # a sparse matrix, a function handle
    if value.dtype.kind == "U":  # a char matrix: one string per row
        return str(value) if value.ndim == 0 else [str(s).strip() for s in value.ravel()]
    if value.dtype.kind == "O":
        items = [_from_mat5(v) for v in value.ravel()]
        if items and all(isinstance(v, str) for v in items):
            return [v.strip() for v in items]
        if items and all(isinstance(v, dict) for v in items):
            return _Other(f"a struct array of {len(items)} elements (one struct per file: "
                          "its fields one vector per column)")
        return _Other(f"a cell array of {len(items)} elements, not all strings")
    if value.dtype.names:  # a struct loaded as a record (not with struct_as_record=False)
        if value.size != 1:
            return _Other(f"a struct array of {value.size} elements")
        rec = value.ravel()[0]
        return {f: _from_mat5(rec[f]) for f in value.dtype.names}
    return value


# ---- MATLAB v7.3 (HDF5, h5py) --------------------------------------------------------------
def _mat73_variables(content: bytes, label: str, max_rows: int | None) -> dict[str, Any]:
    try:
        import h5py
    except ImportError:  # pragma: no cover - a dependency of the package
        raise TrialError(f"{label}: a MATLAB v7.3 (HDF5) file, which needs the h5py package "
                         "(pip install h5py); or save it with save(..., '-v7')") from None
    try:
        f = h5py.File(io.BytesIO(content), "r")
    except Exception as exc:
        raise TrialError(f"{label}: not a readable MATLAB v7.3 (HDF5) file ({exc})") from None
    with f:
        try:
            return {k: _from_h5(f, f[k], k, label, max_rows) for k in f
                    if not k.startswith("#")}
        except TrialError:
            raise
        except Exception as exc:  # a damaged dataset, an HDF5 feature h5py cannot read
            raise TrialError(f"{label}: a MATLAB v7.3 (HDF5) file that cannot be read "
                             f"({exc})") from None


def _attr(obj, name: str) -> str | None:
    """An HDF5 attribute as text (MATLAB writes fixed-length byte strings), None if absent."""
    v = obj.attrs.get(name)
    if v is None:
        return None
    a = np.asarray(v).ravel()
    x = v if isinstance(v, bytes) else (a[0] if a.size else b"")
    return x.decode(errors="replace") if isinstance(x, bytes) else str(x)


def _chars(codes: np.ndarray) -> str | list[str]:
    """A MATLAB char array (uint16 codes in MATLAB's orientation) as a string, or one
    string per row of a char matrix."""
    rows = np.atleast_2d(codes)
    text = ["".join(map(chr, r.astype(np.int64).tolist())).rstrip("\x00 ") for r in rows]
    return text[0] if len(text) == 1 else [s.strip() for s in text]


def _from_h5(f, obj, path: str, label: str, max_rows: int | None) -> Any:
    """An HDF5 object written by MATLAB as str, list[str], a numeric ndarray (MATLAB's
    orientation), a dict (a struct) or _Other."""
    import h5py

    cls = _attr(obj, "MATLAB_class")
    if isinstance(obj, h5py.Group):
        if cls not in (None, "struct"):
            return _Other(f"a MATLAB {cls} object")
        fields = {}
        for k in obj:
            sub = obj[k]
            if (isinstance(sub, h5py.Dataset) and sub.dtype == h5py.ref_dtype
                    and _attr(sub, "MATLAB_class") != "cell"):
                return _Other(f"a struct array of {sub.size} elements (one struct per file: "
                              "its fields one vector per column)")
            fields[k] = _from_h5(f, sub, f"{path}.{k}", label, max_rows)
        return fields
    empty = obj.attrs.get("MATLAB_empty")
    if empty is not None and np.asarray(empty).ravel()[:1].any():
        return "" if cls == "char" else np.zeros(0)
    if cls == "cell" or obj.dtype == h5py.ref_dtype:
        refs = obj[()]
        items = [_from_h5(f, f[r], path, label, max_rows) for r in np.asarray(refs).T.ravel()]
        if items and all(isinstance(v, str) for v in items):
            return [v.strip() for v in items]
        return _Other(f"a cell array of {len(items)} elements, not all strings")
    if obj.dtype.names and {"real", "imag"} <= set(obj.dtype.names):
        raise TrialError(f"{label}: variable {path!r} is complex; trial columns are real",
                         column=path)
    if cls not in (None, "char") and obj.dtype.kind not in "fiub":
        return _Other(f"a MATLAB {cls} array")
    if cls != "char":
        _too_many(label, max(obj.shape, default=0), max_rows)
    data = np.asarray(obj[()])
    if cls is not None:  # MATLAB writes column-major: its N x k is stored k x N
        data = data.T
    if cls == "char":
        return _chars(data)
    return data


# ---- the table -----------------------------------------------------------------------------
def _flatten(variables: dict[str, Any], label: str) -> tuple[dict[str, Any], dict[str, str]]:
    """Structs' fields raised to variables: {name: value} and {name: how to call it}."""
    out: dict[str, Any] = {}
    called: dict[str, str] = {}

    def put(name: str, value, path: str, top: bool) -> None:
        if isinstance(value, dict):
            for k, v in value.items():
                put(k, v, f"{path}.{k}", False)
            return
        what = f"variable {path!r}" if top else f"field {path}"
        if name in out:
            raise TrialError(f"{label}: two variables give {name!r}: {called[name]} and "
                             f"{what}", column=name)
        out[name] = value
        called[name] = what

    for name, value in variables.items():
        put(name, value, name, True)
    return out, called


def _assemble(variables: dict[str, Any], label: str,
              columns: Sequence[str] | None) -> tuple[pd.DataFrame, dict[str, str]]:
    """The columns and metadata of a MATLAB file's variables (see the module docstring)."""
    flat, called = _flatten(variables, label)
    vectors: dict[str, np.ndarray] = {}
    matrices: dict[str, np.ndarray] = {}
    name_lists: dict[str, list[str]] = {}
    meta: dict[str, str] = {}
    others: list[str] = []
    for name, value in flat.items():
        if isinstance(value, _Other):
            others.append(f"{called[name]} ({value.what})")
        elif isinstance(value, str):
            meta[name] = value
            if name.lower() in _NAME_VARS and len(split_names(value)) > 1:
                name_lists[name] = split_names(value)
        elif isinstance(value, list):
            name_lists[name] = value
        else:
            arr = np.asarray(value)
            if arr.dtype.kind == "c":
                raise TrialError(f"{label}: {called[name]} is complex; trial columns are real",
                                 column=name)
            if arr.dtype.kind not in "fiub":
                others.append(f"{called[name]} (a {arr.dtype} array)")
            elif arr.size == 1:
                meta[name] = str(arr.ravel()[0].item())
            elif arr.size == 0:
                others.append(f"{called[name]} (empty)")
            elif arr.ndim == 1 or (arr.ndim == 2 and 1 in arr.shape):
                vectors[name] = arr.ravel().astype(float)
            elif arr.ndim == 2:
                matrices[name] = arr
            else:
                others.append(f"{called[name]} (a {'x'.join(map(str, arr.shape))} array)")
    cols = dict(vectors)
    if matrices:
        cols = _with_matrix(cols, matrices, name_lists, columns, called, label)
    if not cols:
        found = f"; found {', '.join(others)}" if others else ""
        raise TrialError(
            f"{label}: no numeric vector variables (one per column: t, tau_gen, theta_rel, "
            "...), no struct of them and no N x k matrix with column names" + found)
    lengths = {k: v.size for k, v in cols.items()}
    if len(set(lengths.values())) > 1:
        raise TrialError(f"{label}: the vectors differ in length ("
                         + ", ".join(f"{k} {n}" for k, n in lengths.items()) + ")",
                         column=max(lengths, key=lambda k: abs(lengths[k] - lengths.get("t", 0))))
    return pd.DataFrame(cols), meta


def _shape(a: np.ndarray) -> str:
    return " x ".join(map(str, a.shape))


def _with_matrix(cols: dict, matrices: dict[str, np.ndarray], name_lists: dict[str, list[str]],
                 columns: Sequence[str] | None, called: dict[str, str], label: str) -> dict:
    """``cols`` with the one matrix's columns, each under its name."""
    if len(matrices) > 1:
        raise TrialError(f"{label}: {len(matrices)} numeric matrices ("
                         + ", ".join(f"{called[k]} {_shape(v)}" for k, v in matrices.items())
                         + "); one N x k matrix (with its column names) is read: keep one "
                         "in the file, or save one vector per column", column=next(iter(matrices)))
    (mname, mat), = matrices.items()
    what = called[mname]
    if columns is not None:
        names, source = [str(c).strip() for c in columns], "the columns option"
    else:
        picked = _names_for(mat, name_lists)
        if picked is None:
            if cols:  # vector columns and an unnamed matrix: the matrix is not a trial's
                return cols
            if not name_lists:
                raise TrialError(
                    f"{label}: {what} is a {_shape(mat)} matrix without column names: store "
                    "them in the file (a cell array, e.g. columns = {'t', 'tau_gen', "
                    "'theta_rel'}) or give them with the columns option (CLI --columns "
                    "t,tau_gen,theta_rel; API form field columns)", column=mname)
            lname, lst = next(iter(name_lists.items()))
            names, source = lst, called[lname]
        else:
            names, source = name_lists[picked], called[picked]
    k = len(names)
    if mat.shape[1] != k and mat.shape[0] == k:  # channels as rows (k x N)
        mat = mat.T
    if mat.shape[1] != k:
        raise TrialError(
            f"{label}: {what} is {_shape(mat)}: {mat.shape[1]} columns, but {source} gives "
            f"{k} names ({', '.join(names)}); give one name per column", column=mname)
    for j, n in enumerate(names):
        if not n:
            raise TrialError(f"{label}: column {j + 1} of {what} has an empty name in "
                             f"{source}", column=mname)
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise TrialError(f"{label}: {source} names column {dup[0]!r} twice", column=dup[0])
    out = dict(cols)
    for j, n in enumerate(names):
        if n in out:
            raise TrialError(f"{label}: two variables give {n!r}: {called[n]} and column "
                             f"{j + 1} of {what}", column=n)
        out[n] = mat[:, j].astype(float)
    return out


def _names_for(mat: np.ndarray, name_lists: dict[str, list[str]]) -> str | None:
    """The name list that fits ``mat`` (as many names as columns, else as rows), a
    conventionally named one first; None when none fits."""
    def rank(name: str) -> int:
        low = name.lower()
        return _NAME_VARS.index(low) if low in _NAME_VARS else len(_NAME_VARS)

    for dim in (1, 0):
        fits = [n for n, lst in name_lists.items() if len(lst) == mat.shape[dim]]
        if fits:
            return min(fits, key=rank)
    return None
