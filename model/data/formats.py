"""Trial files other than CSV: Parquet and MATLAB ``.mat`` (the paper's rig ran MATLAB).

Each becomes the same table a CSV does (one column per name, ``role`` or ``role[unit]``,
or any name a mapping points at), so the trial reader applies the same unit, mapping and
refusal rules (SPEC section 8) after this. The format is known by the file's first bytes,
not its name: Parquet starts with ``PAR1``, a MATLAB v5/v7 file with ``MATLAB 5.0 MAT-file``
(v7.3 files are HDF5 and are refused with what to do).
"""

from __future__ import annotations

import io

import numpy as np
import pandas as pd

from ..core.errors import TrialError, TrialTooLarge

__all__ = ["sniff", "binary_table"]

_MAT = b"MATLAB 5.0 MAT-file"
_HDF5 = b"\x89HDF\r\n\x1a\n"


def sniff(content: bytes | str) -> str:
    """"parquet", "mat" or "csv" (anything else, text included)."""
    if isinstance(content, str):
        return "csv"
    if content[:4] == b"PAR1":
        return "parquet"
    if content[:len(_MAT)] == _MAT or content[512:520] == _HDF5 or content[:8] == _HDF5:
        return "mat"
    return "csv"


def binary_table(kind: str, content: bytes, label: str,
                 max_rows: int | None = None) -> tuple[pd.DataFrame, dict[str, str]]:
    """The table and metadata of a Parquet (``kind`` "parquet") or MATLAB ("mat") file;
    TrialTooLarge, before anything is decoded, for more than ``max_rows`` rows."""
    return (_parquet if kind == "parquet" else _mat)(content, label, max_rows)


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


def _mat(content: bytes, label: str, max_rows: int | None) -> tuple[pd.DataFrame, dict]:
    from scipy.io import loadmat, whosmat

    if _HDF5 in (content[512:520], content[:8]):
        raise TrialError(f"{label}: a MATLAB v7.3 (HDF5) file; save it with "
                         "save(..., '-v7') or export a CSV")
    try:
        sizes = [int(np.prod(shape)) for _, shape, _ in whosmat(io.BytesIO(content))]
        _too_many(label, max(sizes, default=0), max_rows)
        mat = loadmat(io.BytesIO(content), squeeze_me=True, struct_as_record=False)
    except TrialError:
        raise
    except Exception as exc:  # whatever a damaged file makes scipy raise
        raise TrialError(f"{label}: not a readable MATLAB file ({exc})") from None
    columns, meta = {}, {}
    for name, value in mat.items():
        if name.startswith("__"):
            continue
        arr = np.asarray(value)
        if arr.dtype.kind in "US" and arr.ndim == 0:
            meta[name] = str(arr)  # a char variable: metadata (config, operator, ...)
        elif arr.dtype.kind in "fiub" and arr.ndim == 1:
            columns[name] = arr.astype(float)
        elif arr.dtype.kind in "fiub" and arr.ndim == 2 and 1 in arr.shape:
            columns[name] = arr.ravel().astype(float)
    if not columns:
        raise TrialError(f"{label}: no numeric vector variables (one per column: t, "
                         "tau_gen, theta_rel, ...)")
    lengths = {k: v.size for k, v in columns.items()}
    if len(set(lengths.values())) > 1:
        raise TrialError(f"{label}: the vectors differ in length ("
                         + ", ".join(f"{k} {n}" for k, n in lengths.items()) + ")",
                         column=max(lengths, key=lambda k: abs(lengths[k] - lengths.get("t", 0))))
    return pd.DataFrame(columns), meta
