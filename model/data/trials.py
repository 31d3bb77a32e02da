"""Trial files (docs/trials.md): read, validate, convert to SI, resample, write.

A trial CSV has optional ``# key: value`` metadata lines, one header row, then one row per
sample. Known columns are ``t``, ``tau_swing``, ``tau_gen``, ``theta_swing``, ``theta_rel``,
``omega_swing``, ``omega_rel``; a unit in brackets overrides the SI default
(``theta_rel[deg]``). Other headers are read through an explicit mapping
(role -> ``"column"``, ``"column[unit]"`` or ``{"column": ..., "unit": ...}``).

The separator is ``,`` unless ``sep`` says ``;`` or a tab (``"tab"``, ``"\\t"``); the decimal
mark is ``.`` unless ``decimal`` says ``,`` (which needs a separator other than ``,``).
Without ``sep``, a header with no comma but semicolons (or tabs) is split there when
every data row of the file's start has as many fields; then, without ``decimal``, numbers
written ``0,5`` (and none ``0.5``) are read with a decimal comma. A file that mixes them
is refused with what to give.

Every refusal is a :class:`~model.core.errors.TrialError` whose message names the column and
row (data rows count from 1; the file line is given too) and suggests the fix.
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.csv as pa_csv

from ..core.configs import CONFIGS, INPUTS, MEASURED, OUTPUTS, check_config
from ..core.errors import TrialError, TrialTooLarge
from .formats import binary_table, sniff
from .starts import velocity_at, window_of

__all__ = ["Trial", "read_trial", "read_trial_parts", "write_trial", "ROLES", "UNITS",
           "trial_from_arrays", "MIN_PART_ROWS", "SEPARATORS", "csv_options", "Sensors",
           "parse_sensors", "JOINTS"]

#: role -> physical quantity
ROLES = {
    "t": "time",
    "tau_swing": "torque",
    "tau_gen": "torque",
    "theta_swing": "angle",
    "theta_rel": "angle",
    "omega_swing": "angular velocity",
    "omega_rel": "angular velocity",
}
#: quantity -> {unit: factor to SI}
UNITS = {
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "min": 60.0},
    "angle": {"rad": 1.0, "deg": math.pi / 180, "°": math.pi / 180, "degrees": math.pi / 180,
              "mrad": 1e-3, "rev": 2 * math.pi},
    "angular velocity": {"rad/s": 1.0, "deg/s": math.pi / 180, "°/s": math.pi / 180,
                         "rpm": 2 * math.pi / 60,
                         "rev/s": 2 * math.pi, "mrad/s": 1e-3},
    "torque": {"N m": 1.0, "Nm": 1.0, "N*m": 1.0, "N.m": 1.0, "mN m": 1e-3, "mNm": 1e-3,
               "N mm": 1e-3, "Nmm": 1e-3, "kN m": 1e3, "kNm": 1e3},
}
SI_UNIT = {"time": "s", "angle": "rad", "angular velocity": "rad/s", "torque": "N m"}
#: largest plausible magnitude in SI, and the likely mistake past it
_PLAUSIBLE = {
    "angle": (2 * math.pi, "deg"),  # neither joint turns over
    "angular velocity": (60.0, "deg/s"),
    "torque": (1000.0, "N mm"),
}
_IRREGULAR_TOL = 0.01  # relative deviation of a time step from the median
_HEADER = re.compile(r"^\s*([^\[\]]+?)\s*(?:\[\s*([^\]]*?)\s*\])?\s*$")


#: the joints a sensor key names (``encoder_counts_<joint>``, ``velocity_<joint>``), with
#: each joint's angle and velocity columns; ``rel`` is read as ``pendulum``
JOINTS = {"swing": ("theta_swing", "omega_swing"), "pendulum": ("theta_rel", "omega_rel")}
_JOINT_ALIASES = {"swing": "swing", "pendulum": "pendulum", "rel": "pendulum"}
_SENSOR_PREFIXES = ("encoder_counts_", "velocity_", "noise_")


@dataclass(frozen=True)
class Sensors:
    """What a trial's metadata states of its sensors (docs/trials.md, "Sensor metadata");
    what it leaves out the noise floor estimates from the data.

    ``encoder_counts``: joint -> counts per revolution; ``velocity``: joint ->
    ``("tachometer", None)`` or ``("derivative", cutoff Hz)`` (a first-order filter of the
    encoder's derivative); ``noise``: column -> (sd in SI, 1/f corner Hz or None);
    ``mains_hz``: the mains frequency, or None."""

    encoder_counts: Mapping[str, int] = field(default_factory=dict)
    velocity: Mapping[str, tuple[str, float | None]] = field(default_factory=dict)
    noise: Mapping[str, tuple[float, float | None]] = field(default_factory=dict)
    mains_hz: float | None = None

    def __bool__(self) -> bool:
        return bool(self.encoder_counts or self.velocity or self.noise
                    or self.mains_hz is not None)

    def quantum(self, column: str) -> float | None:
        """The encoder count (rad) behind angle or velocity ``column``, if stated."""
        for joint, cols in JOINTS.items():
            if column in cols and joint in self.encoder_counts:
                return 2.0 * math.pi / self.encoder_counts[joint]
        return None

    def velocity_of(self, column: str) -> tuple[str, float | None] | None:
        """How velocity ``column`` is measured, if stated."""
        for joint, (_, vel) in JOINTS.items():
            if column == vel and joint in self.velocity:
                return self.velocity[joint]
        return None

    def to_metadata(self) -> dict[str, str]:
        """The ``# key: value`` lines that state these sensors (read back as they are)."""
        out = {f"encoder_counts_{j}": str(int(n)) for j, n in self.encoder_counts.items()}
        for j, (kind, fc) in self.velocity.items():
            out[f"velocity_{j}"] = kind if fc is None else f"{kind} {fc:g}"
        for c, (sd, corner) in self.noise.items():
            out[f"noise_{c}"] = f"{sd:.12g}"
            if corner is not None:
                out[f"noise_{c}_corner_hz"] = f"{corner:.12g}"
        if self.mains_hz is not None:
            out["mains_hz"] = f"{self.mains_hz:g}"
        return out


def _positive(key: str, value: str, what: str) -> float:
    try:
        v = float(value)
    except ValueError:
        v = float("nan")
    if not (math.isfinite(v) and v > 0):
        raise TrialError(f"metadata '{key}: {value}': {what} must be a positive number",
                         column=key)
    return v


def _sensor_joint(key: str, value: str, prefix: str) -> str:
    name = key[len(prefix):]
    if name not in _JOINT_ALIASES:
        raise TrialError(f"metadata '{key}: {value}': unknown joint {name!r}; write "
                         f"{prefix}swing or {prefix}pendulum", column=key)
    return _JOINT_ALIASES[name]


def parse_sensors(meta: Mapping[str, str]) -> Sensors:
    """The sensor keys of ``meta`` (``encoder_counts_<joint>``, ``velocity_<joint>``,
    ``noise_<column>`` with ``noise_<column>_corner_hz``, ``mains_hz``) checked and
    converted; a bad one raises :class:`TrialError` naming the key."""
    counts: dict = {}
    vel: dict[str, tuple[str, float | None]] = {}
    noise: dict = {}
    corners: dict = {}
    mains = None
    for key, raw in meta.items():
        value = str(raw).strip()
        if key == "mains_hz":
            mains = _positive(key, value, "the mains frequency (Hz)")
        elif key.startswith("encoder_counts_"):
            joint = _sensor_joint(key, value, "encoder_counts_")
            n = _positive(key, value, "the counts per revolution")
            if n != int(n) or n < 2:
                raise TrialError(f"metadata '{key}: {value}': the counts per revolution "
                                 f"must be a whole number of at least 2", column=key)
            counts[joint] = int(n)
        elif key.startswith("velocity_"):
            joint = _sensor_joint(key, value, "velocity_")
            words = value.lower().split()
            if words == ["tachometer"]:
                vel[joint] = ("tachometer", None)
            elif len(words) == 2 and words[0] == "derivative":
                fc = _positive(key, words[1], "the derivative filter's cutoff (Hz)")
                vel[joint] = ("derivative", fc)
            else:
                raise TrialError(f"metadata '{key}: {value}': write 'tachometer' or "
                                 f"'derivative <cutoff Hz>'", column=key)
        elif key.startswith("noise_") and key.endswith("_corner_hz"):
            corners[key[len("noise_"):-len("_corner_hz")]] = (
                key, _positive(key, value, "the 1/f corner (Hz)"))
        elif key.startswith("noise_"):
            col = key[len("noise_"):]
            if col not in ROLES or col == "t":
                raise TrialError(f"metadata '{key}: {value}': unknown column {col!r}; "
                                 f"noise_ takes one of {', '.join(r for r in ROLES if r != 't')}",
                                 column=key)
            noise[col] = _positive(key, value, f"the noise sd of {col} (SI units)")
    for col, (key, _) in corners.items():
        if col not in noise:
            raise TrialError(f"metadata '{key}': a 1/f corner needs the noise level too "
                             f"(noise_{col}: <sd>)", column=key)
    return Sensors(counts, vel, {c: (sd, corners.get(c, (None, None))[1])
                                 for c, sd in noise.items()}, mains)


@dataclass(frozen=True)
class Trial:
    """A validated trial on a uniform time grid, all columns in SI units.

    ``sensors`` is what the metadata states of the sensors (:class:`Sensors`), parsed from
    ``metadata`` when the trial is made (a bad sensor key raises TrialError naming it)."""

    t: np.ndarray
    columns: Mapping[str, np.ndarray]
    metadata: Mapping[str, str] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    config: str | None = None
    source: str = ""
    sensors: Sensors = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "sensors", parse_sensors(self.metadata or {}))

    @property
    def n(self) -> int:
        return int(self.t.size)

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0]) if self.t.size > 1 else float("nan")

    @property
    def rate_hz(self) -> float:
        return 1.0 / self.dt

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def has(self, role: str) -> bool:
        return role in self.columns

    def get(self, role: str) -> np.ndarray:
        """A column in SI; absent inputs are zero, absent outputs raise TrialError."""
        if role in self.columns:
            return self.columns[role]
        if role in ("tau_swing", "tau_gen"):
            return np.zeros(self.n)
        raise TrialError(f"trial has no column {role}", column=role)

    def measured_state0(self) -> np.ndarray | None:
        """First-sample state (theta_swing, theta_rel, omega_swing, omega_rel) or None.

        Angles from the first sample; velocities where measured (over the trial's start
        window, :mod:`model.data.starts`: by default the first sample), else zero. None
        when the trial measures none of the configuration's angles.
        """
        chans = MEASURED[self.config] if self.config else OUTPUTS
        angles = [c for c in chans if c.startswith("theta")]
        if not any(self.has(c) for c in angles):
            return None
        half = window_of(self)
        return np.array([(velocity_at(self.columns[c], 0, self.dt, half)
                          if c.startswith("omega") else self.columns[c][0])
                         if self.has(c) else 0.0 for c in OUTPUTS])


def _split_header(h: str) -> tuple[str, str | None]:
    m = _HEADER.match(str(h))
    if not m:
        return str(h).strip(), None
    return m.group(1).strip(), (m.group(2) if m.group(2) is not None else None)


def _factor(role: str, unit: str | None, column: str) -> float:
    q = ROLES[role]
    if unit is None or unit == "":
        return 1.0
    norm = " ".join(unit.split())
    table = UNITS[q]
    if norm in table:
        return table[norm]
    raise TrialError(
        f"column {column!r}: unknown unit [{unit}] for {q}; known units: "
        f"{', '.join(table)}", column=column)


def _row_ranges(idx: np.ndarray, limit: int = 3) -> str:
    """'rows 4-9, 12' for 0-based data indices (printed 1-based)."""
    if idx.size == 0:
        return ""
    parts, start, prev = [], idx[0], idx[0]
    for i in idx[1:]:
        if i == prev + 1:
            prev = i
            continue
        parts.append((start, prev))
        start = prev = i
    parts.append((start, prev))
    text = ", ".join(f"{a + 1}" if a == b else f"{a + 1}-{b + 1}" for a, b in parts[:limit])
    more = f" and {len(parts) - limit} more" if len(parts) > limit else ""
    return ("rows " if idx.size > 1 else "row ") + text + more


def _parse_mapping(mapping: Mapping | None) -> dict[str, tuple[str, str | None]]:
    if not mapping:
        return {}
    out = {}
    for role, spec in mapping.items():
        if role not in ROLES:
            raise TrialError(f"mapping: unknown role {role!r}; roles are {', '.join(ROLES)}",
                             column=str(role))
        if isinstance(spec, Mapping):
            col = spec.get("column")
            unit = spec.get("unit")
            if not col:
                raise TrialError(f"mapping for {role}: give a 'column'", column=role)
            out[role] = (str(col), unit)
        elif isinstance(spec, str):
            name, unit = _split_header(spec)
            out[role] = (spec if unit is None else name, unit)
        else:
            raise TrialError(f"mapping for {role} must be a column name or "
                             "{'column': ..., 'unit': ...}", column=role)
    return out


#: how much of a file's start is decoded for its metadata lines and header checks
HEAD_BYTES = 65_536


def _read_source(source) -> tuple[bytes | str, str]:
    """The file's content, undecoded (bytes; text as given) and its label for messages."""
    if isinstance(source, (str, Path)) and not (isinstance(source, str) and "\n" in source):
        path = Path(source)
        if not path.exists():
            raise TrialError(f"trial file {path} does not exist")
        return path.read_bytes(), str(path)
    if isinstance(source, (bytes, bytearray, memoryview)):
        return bytes(source), "<upload>"
    if hasattr(source, "read"):
        data = source.read()
        return (bytes(data) if isinstance(data, (bytes, bytearray)) else str(data)), "<stream>"
    return str(source), "<text>"


def _head(content: bytes | str, label: str) -> tuple[dict[str, str], int, list[str]]:
    """(metadata, number of metadata lines, the first lines): from the first
    :data:`HEAD_BYTES` of ``content``, more when they do not reach two data rows."""
    size = HEAD_BYTES
    while True:
        lines = _head_lines(content, label, size)
        meta, n_meta = _read_metadata(lines)
        if n_meta + 3 <= len(lines) or size >= len(content):
            return meta, n_meta, lines
        size *= 4


def _head_lines(content: bytes | str, label: str, size: int) -> list[str]:
    """The whole lines within the first ``size`` bytes (characters) of ``content``."""
    if isinstance(content, str):
        lines = content[:size].splitlines()
        return lines[:-1] if len(content) > size and len(lines) > 1 else lines
    head = content[:size]
    try:
        text = head.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        # the whole file, or more than a character cut at the boundary of its head
        if len(content) <= size or exc.start < len(head) - 3:
            raise TrialError(_not_utf8(label)) from None
        text = head[:exc.start].decode("utf-8-sig")
    lines = text.splitlines()
    return lines[:-1] if len(content) > size and len(lines) > 1 else lines


def _not_utf8(label: str) -> str:
    return ("the upload is not a UTF-8 text (CSV) file" if label == "<upload>"
            else f"{label} is not a UTF-8 text (CSV) file")


#: the ``sep`` values a CSV may be read with -> the character
SEPARATORS = {",": ",", ";": ";", "\t": "\t", "tab": "\t", "\\t": "\t"}


@dataclass(frozen=True)
class _Csv:
    """How a file's text is read: ``sep`` and ``decimal`` (None: found from the file), the
    names of a MATLAB matrix's columns (``columns``; other files ignore them)."""

    sep: str | None = None
    decimal: str | None = None
    columns: tuple[str, ...] | None = None


def csv_options(sep: str | None = None, decimal: str | None = None) -> tuple[str | None,
                                                                             str | None]:
    """``sep`` and ``decimal`` checked and normalised (``"tab"`` -> a tab); TrialError
    naming the option otherwise. None stays None (found from the file)."""
    if sep is not None and sep != "":
        if sep not in SEPARATORS:
            raise TrialError(f"sep {sep!r}: the separator must be ',', ';' or a tab "
                             "('tab' or '\\t')", column="sep")
        sep = SEPARATORS[sep]
    else:
        sep = None
    if decimal is not None and decimal != "":
        if decimal not in (".", ","):
            raise TrialError(f"decimal {decimal!r}: the decimal mark must be '.' or ','",
                             column="decimal")
    else:
        decimal = None
    if sep == "," and decimal == ",":
        raise TrialError("decimal ',' needs another separator than ','; give sep ';' or a "
                         "tab", column="decimal")
    return sep, decimal


def read_trial(source, *, config: str | None = None, mapping: Mapping | None = None,
               require_outputs: bool = True, sep: str | None = None,
               decimal: str | None = None, columns: Sequence[str] | None = None) -> Trial:
    """Read and validate a trial file (path, bytes, text or file object): CSV, Parquet or
    MATLAB ``.mat`` (v5/v7 and v7.3; :mod:`model.data.formats`), known by its first bytes.

    ``config`` checks that the file has what that configuration needs (and agrees with a
    ``# config:`` metadata line); ``require_outputs=False`` accepts input-only files.
    ``sep`` (``,`` ``;`` or a tab) and ``decimal`` (``.`` or ``,``) say how a CSV is
    written (default: found from the file, see the module docstring); ``columns`` names
    the columns of a MATLAB file's N x k matrix. Binary files ignore ``sep`` and
    ``decimal``, CSV and Parquet files ``columns``.
    Columns come back in SI units on a uniform time grid (irregular sampling is resampled,
    with a warning). Raises :class:`TrialError` naming the file, and the column and row of
    the problem.
    """
    return read_trial_parts(source, config=config, mapping=mapping,
                            require_outputs=require_outputs, sep=sep, decimal=decimal,
                            columns=columns)[0]


def read_trial_parts(source, *, config: str | None = None, mapping: Mapping | None = None,
                     require_outputs: bool = True, split_gaps: bool = False,
                     max_rows: int | None = None, sep: str | None = None,
                     decimal: str | None = None,
                     columns: Sequence[str] | None = None) -> list[Trial]:
    """:func:`read_trial`, and with ``split_gaps`` a file whose rows have empty (NaN) cells
    in places is split there instead of refused: one trial per stretch of at least
    :data:`MIN_PART_ROWS` rows between them, each with a warning naming the gap's rows.
    ``max_rows``: a file with more rows is refused (TrialTooLarge) without reading them all."""
    if config is not None:
        check_config(config)
    sep, decimal = csv_options(sep, decimal)
    if isinstance(columns, str):
        columns = [c.strip() for c in re.split(r"[,;]", columns) if c.strip()]
    how = _Csv(sep, decimal, None if columns is None else tuple(str(c) for c in columns))
    content, label = _read_source(source)
    try:
        return _parse_trial(content, label, config, mapping, require_outputs, split_gaps,
                            max_rows, how)
    except TrialError as exc:
        msg = str(exc)
        if msg.startswith(label) or label.startswith("<"):  # a file is named, text is not
            raise
        raise TrialError(f"{label}: {msg}", column=exc.column, row=exc.row) from None


def _parse_trial(content: bytes | str, label: str, config, mapping, require_outputs,
                 split_gaps: bool = False, max_rows: int | None = None,
                 how: _Csv = _Csv()) -> list[Trial]:
    """The file's trial, or with ``split_gaps`` one per stretch between rows with an empty
    (NaN) cell, each at least :data:`MIN_PART_ROWS` long, with a warning that says where."""
    kind = sniff(content)
    decimal = "."
    if kind == "csv":
        df, meta, header_line, decimal = _csv_table(content, label, max_rows, how)
    else:  # Parquet, MATLAB: data row i is row i of the file's table
        assert isinstance(content, bytes)
        (df, meta), header_line = binary_table(kind, content, label, max_rows,
                                               how.columns), 0
        if len(df) < 2:
            raise TrialError(f"{label}: needs at least 2 data rows, found {len(df)}")
    cfg = _trial_config(meta.get("config"), config)
    chosen, ignored = _choose_columns([str(c) for c in df.columns], _parse_mapping(mapping),
                                      label)
    warnings: list[str] = []
    if ignored:
        warnings.append(f"ignored column(s) not in the trial format: {', '.join(ignored)}")
    if cfg is not None:
        warnings += _check_needed_columns(chosen, cfg, require_outputs)
    parts = _gap_parts(df, chosen, header_line) if split_gaps else [(0, len(df), None)]
    return [_trial_of(df.iloc[a:b].reset_index(drop=True), chosen, cfg, meta,
                      warnings + ([note] if note else []), header_line + a, label, decimal)
            for a, b, note in parts]


#: the shortest stretch between NaN gaps kept as a trial of its own
MIN_PART_ROWS = 100


def _gap_parts(df: pd.DataFrame, chosen, header_line: int) -> list[tuple[int, int, str | None]]:
    """(first row, end row, warning) of each stretch between rows with a NaN cell in a
    column the trial uses; the whole table (and no warning) when there is no such row."""
    gap = np.zeros(len(df), bool)
    for col, _ in chosen.values():  # empty or NaN cells; other text stays an error
        c = df[col]
        gap |= c.isna().to_numpy()
        if not pd.api.types.is_numeric_dtype(c):
            gap |= c.astype(str).str.strip().str.lower().isin(["", "nan"]).to_numpy()
    if not gap.any():
        return [(0, len(df), None)]
    edges = np.flatnonzero(np.diff(np.r_[1, gap.astype(int), 1]))
    runs = [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]  # non-gap stretches
    kept = [(a, b) for a, b in runs if b - a >= MIN_PART_ROWS]
    if not kept:
        raise TrialError(f"no stretch of {MIN_PART_ROWS} rows between the empty (NaN) cells "
                         f"({_row_ranges(np.flatnonzero(gap))})")
    where = _row_ranges(np.flatnonzero(gap))
    return [(a, b, f"split at the empty (NaN) cells of {where}: part {k + 1} of "
                   f"{len(kept)}, rows {a + 1}-{b} (file lines {header_line + a + 1}-"
                   f"{header_line + b})")
            for k, (a, b) in enumerate(kept)]


def _trial_of(df: pd.DataFrame, chosen, cfg, meta, warnings: list[str], header_line: int,
              label: str, decimal: str = ".") -> Trial:
    """The chosen columns of ``df`` as a checked trial in SI units on a uniform grid."""
    data = {role: _column_si(df[col], role, col, unit, header_line, decimal)
            for role, (col, unit) in chosen.items()}
    t = data.pop("t")
    _check_rates(t, data, chosen)
    t, data, resampled = _uniform_grid(t, data, chosen["t"][0], header_line)
    if resampled:
        warnings = [*warnings, resampled]
    return Trial(t=t, columns=data, metadata=meta, warnings=tuple(warnings), config=cfg,
                 source=label)


def _csv_table(content: bytes | str, label: str, max_rows: int | None = None,
               how: _Csv = _Csv()) -> tuple[pd.DataFrame, dict[str, str], int, str]:
    """A CSV's table, its ``# key: value`` metadata, the file line of its header (data
    row i is on line header + i) and its decimal mark."""
    meta, n_meta, lines = _head(content, label)
    if n_meta >= len(lines) or not lines[n_meta].strip():
        raise TrialError(f"{label}: no header row after the metadata lines")
    sep, decimal = _dialect(lines[n_meta:], how.sep, how.decimal)
    _check_fields(lines[n_meta:], sep, decimal)
    return (_read_table(content, n_meta, label, max_rows, sep, decimal), meta, n_meta + 1,
            decimal)


_COMMA_NUMBER = re.compile(r"^\s*[-+]?\d*,\d+(?:[eE][-+]?\d+)?\s*$")
_POINT_NUMBER = re.compile(r"^\s*[-+]?\d*\.\d+(?:[eE][-+]?\d+)?\s*$")


def _split_rows(lines: list[str], sep: str) -> tuple[list[str], list[list[str]]]:
    """The header's fields and those of the (up to 50) first non-blank data rows."""
    head = next(csv.reader([lines[0]], delimiter=sep))
    rows = [next(csv.reader([ln], delimiter=sep)) for ln in lines[1:51] if ln.strip()]
    return head, rows


def _decimal_of(rows: list[list[str]]) -> str | None:
    """',' when some fields are numbers with a decimal comma and none with a point, '.'
    when none has a comma, None when both are there (ambiguous)."""
    comma = any(_COMMA_NUMBER.match(f) for r in rows for f in r)
    point = any(_POINT_NUMBER.match(f) for r in rows for f in r)
    if comma and point:
        return None
    return "," if comma else "."


def _dialect(lines: list[str], sep: str | None, decimal: str | None) -> tuple[str, str]:
    """The separator and decimal mark the file is read with: the ones given, else found
    from the header and the first data rows (the module docstring says how); ','/'.' when
    nothing else is clear (the checks then say what looks wrong)."""
    if sep is None:
        header = lines[0]
        sep = ","
        if "," not in header:
            for cand in (";", "\t"):
                if cand not in header:
                    continue
                head, rows = _split_rows(lines, cand)
                lined_up = bool(rows) and all(len(r) == len(head) or (len(r) == len(head) + 1
                                                                and not r[-1].strip())
                                        for r in rows)
                dec = decimal or (_decimal_of(rows) if lined_up else None)
                if lined_up and dec is not None:
                    sep, decimal = cand, dec
                break
        if sep == "," and decimal == "," and "," not in header:
            sep = ";"  # one column: no separator to find, and ',' is the decimal mark
        elif sep == "," and decimal == ",":
            raise TrialError(f"decimal ',': the header {header[:60]!r} is separated by "
                             "commas; give the separator (sep ';' or tab) the file uses",
                             column="decimal")
    if decimal is None:
        decimal = "." if sep == "," else (_decimal_of(_split_rows(lines, sep)[1]) or ".")
    return sep, decimal


def _read_metadata(lines: list[str]) -> tuple[dict[str, str], int]:
    """The leading ``# key: value`` lines as a dict, and how many comment lines lead."""
    meta, n_meta = {}, 0
    for line in lines:
        if not line.startswith("#"):
            break
        n_meta += 1
        body = line[1:].strip()
        if ":" in body:
            k, v = body.split(":", 1)
            meta[k.strip()] = v.strip()
    return meta, n_meta


def _trial_config(file_config: str | None, config: str | None) -> str | None:
    """The trial's configuration: the one asked for, else the file's ``# config:`` line.

    Raises TrialError if the file names an unknown configuration or another one than asked.
    """
    if file_config is not None and file_config not in CONFIGS:
        raise TrialError(f"metadata 'config: {file_config}' is not one of swing, pendulum, "
                         "system", column="config")
    if config is not None and file_config is not None and file_config != config:
        raise TrialError(
            f"this is a {file_config!r} trial (metadata 'config: {file_config}'), but config "
            f"{config!r} was asked; pick config {file_config!r} or another file",
            column="config")
    return config or file_config


def _check_fields(lines: list[str], sep: str = ",", decimal: str = ".") -> None:
    """Refuse a header whose fields do not line up with the data (another delimiter,
    decimal commas, a repeated name) before pandas guesses: it would take the surplus
    fields of every row as an index and rename a repeated column."""
    head = next(csv.reader([lines[0]], delimiter=sep))
    others = [d for d in (",", ";", "\t") if d != sep]
    if len(head) == 1 and any(d in lines[0] for d in others):
        shown = {",": "','", ";": "';'", "\t": "a tab"}
        raise TrialError(
            f"the header {lines[0][:60]!r} is one field: the columns must be separated by "
            f"{shown[sep]} (is the delimiter "
            f"{' or '.join(shown[d] for d in others if d in lines[0])}? give it as sep, "
            "e.g. sep ';', and a decimal comma as decimal ',')")
    names = [h.strip() for h in head]
    dup = sorted({h for h in names if h and names.count(h) > 1})
    if dup:
        raise TrialError(f"column {dup[0]!r} appears more than once in the header",
                         column=dup[0])
    for i, line in enumerate(lines[1:51], start=1):
        if not line.strip():
            continue
        row = next(csv.reader([line], delimiter=sep))
        extra = len(row) - len(head)
        if extra > 1 or (extra == 1 and row[-1].strip()):
            hint = ("are decimals written with ',' (give decimal ',' and the separator, "
                    "e.g. sep ';') or is the delimiter not ','?" if sep == "," else
                    f"is the delimiter not {'a tab' if sep == chr(9) else repr(sep)}?")
            raise TrialError(
                f"data row {i} has {len(row)} fields but the header has {len(head)}: "
                + hint, row=i)
        break


def _read_table(content: bytes | str, n_meta: int, label: str,
                max_rows: int | None = None, sep: str = ",",
                decimal: str = ".") -> pd.DataFrame:
    """The header and data rows (after the ``n_meta`` metadata lines) as a DataFrame of at
    least 2 rows, parsed straight from the file's bytes by pyarrow's multithreaded CSV
    reader (0.25 s for a 750 000-row trial on this 2-core machine class, pandas' C engine
    with the options below 0.68 s), else, for what pyarrow refuses (a trailing delimiter,
    bytes that are not UTF-8), by pandas' C engine, whose errors name the problem."""
    df = _pyarrow_table(content, n_meta, sep, decimal)
    if df is None:
        df = _c_table(content, n_meta, label, max_rows, sep, decimal)
    if max_rows is not None and len(df) > max_rows:
        raise TrialTooLarge(f"{label}: more than the {max_rows} rows allowed")
    if len(df) < 2:
        raise TrialError(f"{label}: needs at least 2 data rows, found {len(df)}")
    return df


def _pyarrow_table(content: bytes | str, n_meta: int, sep: str = ",",
                   decimal: str = ".") -> pd.DataFrame | None:
    """The table by pyarrow's CSV reader, None when it refuses the file."""
    raw = content.encode() if isinstance(content, str) else content
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    import pyarrow as pa
    import pyarrow.csv as pc

    try:  # pyarrow itself, as pandas' pyarrow engine calls it, less a copy (0.25 s, not 0.3)
        table = pc.read_csv(pa.py_buffer(raw), read_options=pc.ReadOptions(skip_rows=n_meta),
                            parse_options=pc.ParseOptions(delimiter=sep),
                            convert_options=pc.ConvertOptions(decimal_point=decimal))
        # inside the try: a header that is not UTF-8 fails only here, naming its columns
        return table.to_pandas(split_blocks=True, self_destruct=True)
    except Exception:  # the C engine reads it again and says what is wrong
        return None


def _c_table(content: bytes | str, n_meta: int, label: str,
             max_rows: int | None, sep: str = ",", decimal: str = ".") -> pd.DataFrame:
    buf = io.BytesIO(content) if isinstance(content, bytes) else io.StringIO(content)
    try:
        # index_col=False: a trailing delimiter must not shift the columns into an index
        df = pd.read_csv(buf, skiprows=n_meta, skip_blank_lines=True, index_col=False,
                         encoding="utf-8-sig", low_memory=False, sep=sep, decimal=decimal,
                         nrows=None if max_rows is None else max_rows + 1)
    except UnicodeDecodeError:
        raise TrialError(_not_utf8(label)) from None
    except pd.errors.ParserError as exc:
        raise TrialError(f"{label}: not a well-formed CSV ({exc})") from None
    except pd.errors.EmptyDataError:
        raise TrialError(f"{label}: the file is empty") from None
    return df


def _choose_columns(headers: list[str], maps: dict[str, tuple[str, str | None]],
                    label: str) -> tuple[dict[str, tuple[str, str | None]], list[str]]:
    """Which file column serves which role, in which unit: {role: (column, unit)}, and
    the columns no role uses. The mapping comes first, then headers named after a role."""
    dup = sorted({h for h in headers if headers.count(h) > 1})
    if dup:
        raise TrialError(f"column {dup[0]!r} appears more than once in the header",
                         column=dup[0])
    chosen: dict[str, tuple[str, str | None]] = {}
    for role, (col, unit) in maps.items():
        if col not in headers:
            raise TrialError(f"mapping for {role}: column {col!r} is not in the file; "
                             f"columns are {', '.join(headers)}", column=col)
        chosen[role] = (col, unit)
    used = {c for c, _ in chosen.values()}
    ignored = []
    for h in headers:
        if h in used:
            continue
        name, unit = _split_header(h)
        if name in ROLES and name not in chosen:
            chosen[name] = (h, unit)
        elif name in ROLES:
            raise TrialError(f"two columns give {name}: {chosen[name][0]!r} and {h!r}",
                             column=h)
        else:
            ignored.append(h)
    if "t" not in chosen:
        hint = (" (units go in square brackets: t[s], theta_rel[deg])"
                if any("(" in h for h in headers) else "")
        raise TrialError(
            f"{label}: no time column 't'; columns are {', '.join(headers)}. Name it t "
            f"(or t[ms]) or pass a column mapping{hint}", column="t")
    return chosen, ignored


def _check_needed_columns(chosen: Mapping[str, tuple], cfg: str,
                          require_outputs: bool) -> list[str]:
    """Refuse a trial without the angles ``cfg`` measures (when outputs are required);
    return a warning per absent input, which is taken as zero."""
    needed = list(MEASURED[cfg]) if require_outputs else []
    needed = [c for c in needed if not c.startswith("omega")]
    missing = [c for c in needed if c not in chosen]
    if missing:
        others = [c for c in chosen if c.startswith("theta")]
        hint = ""
        if others:
            guess = "swing" if others == ["theta_swing"] else (
                "pendulum" if others == ["theta_rel"] else "system")
            hint = f"; the file has {', '.join(others)}: is it a {guess!r} trial?"
        raise TrialError(f"column {missing[0]} is required for config {cfg!r} but "
                         f"missing{hint}", column=missing[0])
    return [f"no {role} column: taken as zero" for role in INPUTS[cfg] if role not in chosen]


def _column_si(col_data: pd.Series, role: str, col: str, unit: str | None,
               header_line: int, decimal: str = ".") -> np.ndarray:
    """One column in SI units, refused if a cell is not a finite number (in the file's
    ``decimal`` mark) or the values are implausible for the quantity (the likely unit
    mistake is named)."""
    factor = _factor(role, unit, col)
    if not pd.api.types.is_numeric_dtype(col_data):  # a cell is not a number: find it
        raw = col_data.astype(str).str.strip()
        if decimal == ",":  # 0,5 is a number here, 0.5 is not
            num = pd.to_numeric(raw.where(~raw.str.contains(".", regex=False))
                                .str.replace(",", ".", regex=False), errors="coerce")
        else:
            num = pd.to_numeric(raw, errors="coerce")
        bad_text = (num.isna() & (raw != "") & (raw.str.lower() != "nan")).to_numpy()
        if bad_text.any():
            i = int(np.argmax(bad_text))
            mark = ""
            if decimal == "," and "." in raw.iloc[i]:
                mark = "; the file's decimal mark is ',' (give decimal '.' if it is not)"
            elif decimal == "." and _COMMA_NUMBER.match(raw.iloc[i]):
                mark = "; a decimal comma? give decimal ',' (and sep ';' or a tab)"
            raise TrialError(
                f"column {col!r} has non-numeric value {raw.iloc[i]!r} at row {i + 1} "
                f"(file line {header_line + i + 1}){mark}", column=col, row=i + 1)
        col_data = num
    vals = col_data.to_numpy(dtype=float)
    bad = ~np.isfinite(vals)
    if bad.any():
        idx = np.flatnonzero(bad)
        raise TrialError(
            f"column {col!r} has NaN/inf or empty cells at {_row_ranges(idx)} (file line "
            f"{header_line + idx[0] + 1}); remove or fill those rows",
            column=col, row=int(idx[0] + 1))
    q = ROLES[role]
    if q in _PLAUSIBLE:
        lim, likely = _PLAUSIBLE[q]
        peak = np.max(np.abs(vals * factor))
        if peak > lim:
            i = int(np.argmax(np.abs(vals)))
            raise TrialError(
                f"column {col!r} reaches {vals[i]:g} {unit or SI_UNIT[q]} at row {i + 1}, "
                f"implausible for {q} in {unit or SI_UNIT[q]} (limit {lim:g} "
                f"{SI_UNIT[q]}); if it is in {likely}, name the column {role}[{likely}]",
                column=col, row=i + 1)
    return vals * factor


def _check_rates(t: np.ndarray, data: dict, chosen: Mapping) -> None:
    """Refuse an angle and its velocity in different angle units: the velocity's slope on
    the angle's derivative (smoothed over 20 ms) is then about 57 or 1/57, where any
    consistent pair gives about 1 (checked only when the angle moves)."""
    for ang, vel in (("theta_swing", "omega_swing"), ("theta_rel", "omega_rel")):
        if ang not in data or vel not in data or t.size < 10:
            continue
        dt = float(np.median(np.diff(t)))
        k = max(1, int(round(0.02 / dt))) if dt > 0 else 1
        c = np.concatenate(([0.0], np.cumsum(data[ang])))  # a moving mean of k samples
        smooth = (c[k:] - c[:-k]) / k
        if smooth.size < 3:
            continue
        d = np.gradient(smooth, dt)
        w = data[vel][(k - 1) // 2:(k - 1) // 2 + d.size]  # aligned with the smoothed angle
        if float(np.sqrt(np.mean(d**2))) < 0.01:
            continue
        # the least-squares slope of the velocity on the angle's derivative: velocity
        # noise, uncorrelated with the motion, does not bias it
        ratio = abs(float(np.dot(w, d) / np.dot(d, d)))
        if ratio > 20.0 or ratio < 0.05:
            raise TrialError(
                f"column {chosen[vel][0]!r} is {ratio:.3g} times the rate of change of "
                f"{chosen[ang][0]!r} (about 57 or 1/57: one is in degrees, the other in "
                f"radians); give each its unit in brackets, e.g. {vel}[deg/s] or "
                f"{ang}[deg]", column=chosen[vel][0])


def _uniform_grid(t: np.ndarray, data: dict[str, np.ndarray], t_col: str,
                  header_line: int) -> tuple[np.ndarray, dict[str, np.ndarray], str | None]:
    """The samples on a uniform time grid of the median step, s, and the warning of a
    resampling (None when the steps were regular to 1 %).

    Raises TrialError where time repeats or goes backwards, or if the median step is
    0.5 s or more (t probably in ms).
    """
    steps = np.diff(t)
    if (steps <= 0).any():
        i = int(np.argmax(steps <= 0)) + 1
        verb = "repeats" if steps[i - 1] == 0 else "goes backwards"
        raise TrialError(
            f"time {verb} at row {i + 1} (file line {header_line + i + 1}): t = {t[i]:g} s "
            f"after {t[i - 1]:g} s; time must increase", column=t_col, row=i + 1)
    med = float(np.median(steps))
    if med >= 0.5:
        raise TrialError(
            f"median time step is {med:g} s, implausible for a 1 kHz bench record; if t is "
            f"in ms name the column t[ms]", column=t_col)
    irregular = np.abs(steps - med) > _IRREGULAR_TOL * med
    if irregular.any():
        return _resample(t, data, steps, med, np.flatnonzero(irregular))
    t = t[0] + med * np.arange(t.size) if np.max(np.abs(steps - med)) > 0 else t
    return t, data, None


def _resample(t: np.ndarray, data: dict[str, np.ndarray], steps: np.ndarray, med: float,
              idx: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray], str]:
    """Linear interpolation onto ``t[0] + med k``; ``idx``: the irregular steps."""
    n_new = int(math.floor((t[-1] - t[0]) / med + 1e-9)) + 1
    grid = t[0] + med * np.arange(n_new)
    where = _row_ranges(idx + 1)
    warning = (
        f"irregular sampling at {where} (t = {t[idx[0]]:.6g}-{t[idx[-1] + 1]:.6g} s, "
        f"largest step {steps.max():g} s); resampled to the median interval {med:g} s by "
        f"linear interpolation ({t.size} -> {n_new} samples)")
    return grid, {k: np.interp(grid, t, v) for k, v in data.items()}, warning


def trial_from_arrays(t, columns: Mapping[str, np.ndarray], *, config: str | None = None,
                      metadata: Mapping[str, str] | None = None) -> Trial:
    """A Trial from SI arrays (e.g. a generated signal or an emulated bench record)."""
    t = np.asarray(t, dtype=float)
    cols = {}
    for k, v in columns.items():
        if k not in ROLES or k == "t":
            raise TrialError(f"unknown trial column {k!r}", column=k)
        v = np.asarray(v, dtype=float)
        if v.shape != t.shape:
            raise TrialError(f"column {k} has {v.size} samples, t has {t.size}", column=k)
        cols[k] = v
    meta = dict(metadata or {})
    if config:
        meta.setdefault("config", config)
    return Trial(t=t, columns=cols, metadata=meta, config=config, source="<arrays>")


def write_trial(path, trial: Trial | None = None, *, t=None, columns=None, metadata=None) -> Path:
    """Write a trial CSV in SI units with ``# key: value`` metadata lines."""
    if trial is not None:
        t, columns = trial.t, trial.columns
        # the sensor keys as the trial holds them (checked, in their canonical spelling)
        raw = {k: v for k, v in dict(trial.metadata).items()
               if k != "mains_hz" and not k.startswith(_SENSOR_PREFIXES)}
        metadata = {**raw, **trial.sensors.to_metadata(), **dict(metadata or {})}
    parse_sensors(metadata or {})  # refuse to write what could not be read back
    order = ["t"] + [c for c in ROLES if c != "t" and c in columns]
    arrays = [np.asarray(t if c == "t" else columns[c], dtype=float) for c in order]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as fh:
        head = "".join(f"# {k}: {str(v).replace(chr(10), ' ')}\n"
                       for k, v in (metadata or {}).items())
        fh.write((head + ",".join(order) + "\n").encode())
        # pyarrow writes shortest round-trip floats, some 30x faster than pandas
        pa_csv.write_csv(pa.table(dict(zip(order, arrays))), fh,
                         write_options=pa_csv.WriteOptions(include_header=False))
    return path
