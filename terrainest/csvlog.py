"""Import real sensor logs from CSV files as `Recording` objects.

Two parsers give the same values. The fast one hands the numeric columns to `numpy.loadtxt`
(C code) and takes plain files only: no quote characters, NUL bytes or lone carriage returns,
every row with as many fields as the header, finite and increasing times. Every other file, and
every file in which the fast parser meets anything it does not accept, goes through the
reference parser (the `csv` module and Python's `float`, row by row), which is the one that
reports problems by line and column. ``docs/loading.md`` has the measurements behind the choice
of numpy over pandas and pyarrow.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
from dataclasses import dataclass
from itertools import repeat
from pathlib import Path
from typing import Sequence

import numpy as np

from terrainest.recording import Recording

__all__ = ["read_csv", "TIME_UNITS"]

_MAX_REPORTED = 5
MAX_RESAMPLED = 1e9  # samples a resampled log may have
#: Units of the time column and their number per second.
TIME_UNITS = {"s": 1.0, "ms": 1e3, "us": 1e6, "ns": 1e9}


@dataclass(frozen=True)
class _Columns:
    """Where the time, signal and label columns of a file are (indices into `header`)."""

    header: list[str]
    time: int
    channels: tuple[str, ...]
    values: list[int]
    label: int | None


def read_csv(
    path: "str | os.PathLike",
    *,
    time: str = "time",
    channels: Sequence[str] | None = None,
    label: str | None = None,
    terrain: str | None = None,
    sample_rate: float | None = None,
    time_unit: str = "s",
    delimiter: str = ",",
) -> Recording:
    """Read a sensor log with a header row into a `Recording`.

    Parameters
    ----------
    path : str or path-like
        CSV file (UTF-8) with a header row naming its columns.
    time : str
        Name of the time column.
    channels : sequence of str, optional
        Columns to read as signals, in this order. Default: every column but `time` and `label`.
        An empty cell is a lost sample (NaN).
    label : str, optional
        Name of a column that holds the terrain name of each row.
    terrain : str, optional
        One terrain name for every row (for logs with one terrain per file, like BorealTC).
        Not together with `label`.
    sample_rate : float, optional
        When given, the log is resampled onto a uniform grid at this rate (Hz) starting at the
        first time stamp: signals by linear interpolation between the finite samples (a NaN
        gap is bridged), labels by the nearest earlier row; a file of one data row is then
        accepted. Otherwise the file's own time stamps are kept, the rate is
        ``1 / median(dt)``, and the file needs at least two data rows.
    time_unit : {"s", "ms", "us", "ns"}
        Unit of the time column; times are divided by `TIME_UNITS[time_unit]` into seconds.
    delimiter : str
        Field separator, one character.

    Returns
    -------
    Recording
        Times in s, with ``meta = {"source": str(path), "columns": [...], "resampled": bool}``.

    Raises
    ------
    FileNotFoundError
        If `path` does not exist.
    ValueError
        If an argument is invalid, the file is empty or not UTF-8 text, a named column is
        missing (the message lists the columns there are), rows cannot be parsed (reported
        by line number and column name), there are fewer than two data rows without
        `sample_rate`, or time does not increase.
    """
    path = Path(path)
    if label is not None and terrain is not None:
        raise ValueError("give either label (a column name) or terrain (one name for all rows), not both")
    sample_rate = _check_sample_rate(sample_rate)
    per_second = _check_time_unit(time_unit)
    if not (isinstance(delimiter, str) and len(delimiter) == 1) or delimiter in '\r\n"':
        raise ValueError(f"delimiter must be one character other than a quote or line break, "
                         f"got {delimiter!r}")
    text = _read_text(path)
    cols = _find_columns(path, _read_header(path, text, delimiter), time, channels, label)
    parsed = _parse_fast(text, cols, delimiter)
    if parsed is None:
        parsed = _parse_rows(path, text, cols, delimiter)
    t, signals, row_labels = parsed
    if t.size < 2 and sample_rate is None:
        raise ValueError(f"{path} has only one data row: a recording needs at least two to infer "
                         "its sample rate; add rows, or pass sample_rate (Hz) to read one sample")
    if per_second != 1.0:
        t = t / per_second
    lab = None if terrain is None else np.full(t.shape, str(terrain))
    if row_labels is not None:
        lab = np.asarray(row_labels, dtype=str)
    meta = {"source": str(path), "columns": cols.header, "resampled": sample_rate is not None}
    if sample_rate is None:
        return Recording(t, signals, cols.channels, lab, meta=meta)
    return _resampled(t, signals, cols.channels, lab, sample_rate, meta)


def _check_sample_rate(sample_rate: object) -> float | None:
    """`sample_rate` as a positive finite float (or None), else ValueError."""
    from terrainest.resample import positive_number

    return None if sample_rate is None else positive_number(sample_rate, "sample_rate", "Hz")


def _check_time_unit(time_unit: object) -> float:
    """Number of `time_unit` per second, else ValueError naming the units there are."""
    if not isinstance(time_unit, str) or time_unit not in TIME_UNITS:
        raise ValueError(f"time_unit must be one of {list(TIME_UNITS)}, got {time_unit!r}")
    return TIME_UNITS[time_unit]


def _read_text(path: Path) -> str:
    """The whole file as text, or FileNotFoundError / ValueError saying why not."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"no such CSV file: {path}") from None
    except IsADirectoryError:
        raise ValueError(f"{path} is a folder, not a CSV file") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path} is not a readable CSV file: {exc}") from None


def _read_header(path: Path, text: str, delimiter: str) -> list[str]:
    """The column names of the first row, stripped of surrounding spaces."""
    first = text.partition("\n")[0]
    reader = csv.reader(io.StringIO(text if '"' in first else first, newline=""), delimiter=delimiter)
    try:
        header = next(reader)
    except StopIteration:
        raise ValueError(f"{path} is empty: expected a header row and data rows") from None
    except csv.Error as exc:
        raise ValueError(f"{path} is not a readable CSV file: {exc}") from None
    return [h.strip() for h in header]


def _find_columns(path: Path, header: list[str], time: str, channels: Sequence[str] | None,
                  label: str | None) -> _Columns:
    """Indices of the named columns, or ValueError listing the columns the file has."""
    if time not in header:
        raise ValueError(f"{path} has no time column {time!r}; its columns are {header}")
    if channels is None:
        channels = [h for h in header if h not in (time, label)]
    elif isinstance(channels, str):
        channels = [channels]
    channels = list(channels)
    if not channels:
        raise ValueError(f"{path}: no signal columns to read (columns: {header})")
    missing = [c for c in channels if c not in header]
    if label is not None and label not in header:
        missing.append(label)
    if missing:
        raise ValueError(f"{path} has no column(s) {missing}; its columns are {header}")
    return _Columns(header, header.index(time), tuple(channels),
                    [header.index(c) for c in channels],
                    header.index(label) if label is not None else None)


def _parse_fast(text: str, cols: _Columns, delimiter: str):
    """``(t, signals, labels)`` parsed by `numpy.loadtxt`, or None when the file needs the
    reference parser (quotes, odd line ends, ragged rows, blank or bad cells, bad times)."""
    if '"' in text or "\x00" in text or delimiter == " ":
        return None
    if "\r" in text:
        if text.count("\r") != text.count("\r\n"):
            return None
        text = text.replace("\r\n", "\n")
    rows = text.partition("\n")[2].split("\n")
    if "" in rows:
        rows = [row for row in rows if row]
    if not rows or {*map(str.count, rows, repeat(delimiter))} != {len(cols.header) - 1}:
        return None
    data = _loadtxt(rows, cols, delimiter)
    if data is None and _has_empty_cell(rows, delimiter):
        d = re.escape(delimiter)
        filled = re.sub(rf"(^|{d})(?={d}|$)", r"\g<1>nan", "\n".join(rows), flags=re.MULTILINE)
        data = _loadtxt(filled.split("\n"), cols, delimiter)
    if data is None:
        return None
    t, signals = data[:, 0].copy(), data[:, 1:].copy()
    if (data.shape[0] != len(rows) or not np.isfinite(t).all() or np.isinf(signals).any()
            or not (np.diff(t) > 0).all()):
        return None
    labels = None
    if cols.label is not None:
        labels = [row.split(delimiter)[cols.label].strip() for row in rows]
    return t, signals, labels


def _loadtxt(rows: list[str], cols: _Columns, delimiter: str) -> np.ndarray | None:
    """The time and signal columns of `rows` as floats, shape (n_rows, 1 + n_channels), or
    None if a cell is not a number to numpy."""
    try:
        return np.loadtxt(rows, delimiter=delimiter, comments=None, dtype=float,
                          usecols=[cols.time, *cols.values], ndmin=2)
    except ValueError:
        return None


def _has_empty_cell(rows: list[str], delimiter: str) -> bool:
    d = delimiter
    return any(row.startswith(d) or row.endswith(d) or d + d in row for row in rows)


def _parse_rows(path: Path, text: str, cols: _Columns, delimiter: str):
    """The reference parser: ``(t, signals, labels)`` row by row with the `csv` module, or a
    ValueError that names every bad row's line and column (the first few of them)."""
    reader = csv.reader(io.StringIO(text, newline=""), delimiter=delimiter)
    times, values, labels, bad, line_nos = [], [], [], [], []
    try:
        next(reader)
        for line_no, row in enumerate(reader, start=2):
            if not row or all(not cell.strip() for cell in row):
                continue
            try:
                tv, vals = _parse_row(row, cols)
            except ValueError as exc:
                bad.append(f"line {line_no}{exc}")
                continue
            times.append(tv)
            values.append(vals)
            line_nos.append(line_no)
            if cols.label is not None:
                labels.append(row[cols.label].strip())
    except csv.Error as exc:
        raise ValueError(f"{path} is not a readable CSV file: {exc}") from None
    if bad:
        more = f" (and {len(bad) - _MAX_REPORTED} more)" if len(bad) > _MAX_REPORTED else ""
        raise ValueError(f"{path}: {len(bad)} row(s) could not be parsed: "
                         + "; ".join(bad[:_MAX_REPORTED]) + more)
    if not times:
        raise ValueError(f"{path} has a header but no data rows")
    t = np.asarray(times)
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.flatnonzero(dt <= 0)[0])
        raise ValueError(f"{path}: time must increase; line {line_nos[k + 1]} has time {t[k + 1]} "
                         f"after {t[k]} on line {line_nos[k]}")
    signals = np.asarray(values, dtype=float).reshape(len(times), len(cols.values))
    return t, signals, (labels if cols.label is not None else None)


def _parse_row(row: list[str], cols: _Columns) -> tuple[float, list[float]]:
    """Time and signal values of one row; ValueError(": what" or ", column 'c': what")."""
    if len(row) != len(cols.header):
        raise ValueError(f": {len(row)} fields, expected {len(cols.header)}")
    tv = _number(row[cols.time], cols.header[cols.time], blank=False)
    vals = [_number(row[i], cols.header[i], blank=True) for i in cols.values]
    if not math.isfinite(tv):
        raise ValueError(f", column {cols.header[cols.time]!r}: time is not finite ({tv})")
    for i, v in zip(cols.values, vals):
        if math.isinf(v):
            raise ValueError(f", column {cols.header[i]!r}: infinite value (use an empty cell "
                             "or nan for a lost sample)")
    return tv, vals


def _number(cell: str, column: str, *, blank: bool) -> float:
    """`cell` as a float; a blank cell is NaN where `blank` allows it."""
    if blank and not cell.strip():
        return math.nan
    try:
        return float(cell)
    except ValueError:
        what = "an empty cell" if not cell.strip() else f"{cell!r}"
        raise ValueError(f", column {column!r}: {what} is not a number") from None


def _resampled(t: np.ndarray, signals: np.ndarray, channels: tuple[str, ...],
               lab: np.ndarray | None, sample_rate: float, meta: dict) -> Recording:
    """The log on a uniform grid at `sample_rate` from ``t[0]``: signals interpolated
    linearly between finite samples, labels from the nearest earlier row."""
    span = (t[-1] - t[0]) * sample_rate
    if span > MAX_RESAMPLED:
        raise ValueError(f"sample_rate={sample_rate:g} Hz over {t[-1] - t[0]:g} s would give "
                         f"{span:.3g} samples (limit {MAX_RESAMPLED:g}); choose a lower sample_rate")
    n_out = int(math.floor(span + 1e-9)) + 1
    grid = t[0] + np.arange(n_out) / sample_rate
    out = np.empty((n_out, signals.shape[1]))
    for k in range(signals.shape[1]):
        col = signals[:, k]
        ok = np.isfinite(col)
        out[:, k] = np.interp(grid, t[ok], col[ok]) if ok.any() else np.nan
    if lab is not None:
        nearest = np.clip(np.searchsorted(t, grid + 1e-12, side="right") - 1, 0, t.size - 1)
        lab = lab[nearest]
    return Recording(grid, out, channels, lab, sample_rate=sample_rate, meta=meta)
