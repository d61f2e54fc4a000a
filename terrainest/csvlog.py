"""Import real sensor logs from CSV files as `Recording` objects."""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from terrainest.recording import Recording

__all__ = ["read_csv"]

_MAX_REPORTED = 5
MAX_RESAMPLED = 1e9  # samples a resampled log may have


def read_csv(
    path: "str | os.PathLike",
    *,
    time: str = "time",
    channels: Sequence[str] | None = None,
    label: str | None = None,
    terrain: str | None = None,
    sample_rate: float | None = None,
    delimiter: str = ",",
) -> Recording:
    """Read a sensor log with a header row into a `Recording`.

    Parameters
    ----------
    path : str or path-like
        CSV file with a header row naming its columns.
    time : str
        Name of the time column, in seconds.
    channels : sequence of str, optional
        Columns to read as signals, in this order. Default: every column but `time` and `label`.
    label : str, optional
        Name of a column that holds the terrain name of each row.
    terrain : str, optional
        One terrain name for every row (for logs with one terrain per file, like BorealTC).
        Not together with `label`.
    sample_rate : float, optional
        When given, the log is resampled onto a uniform grid at this rate (Hz) starting at the
        first time stamp: signals by linear interpolation, labels by the nearest earlier row.
        Otherwise the file's own time stamps are kept and the rate is ``1 / median(dt)``.
    delimiter : str
        Field separator.

    Returns
    -------
    Recording
        With ``meta = {"source": str(path), "columns": [...], "resampled": bool}``.

    Raises
    ------
    ValueError
        If the file is empty, a named column is missing (the message lists the columns there
        are), rows cannot be parsed (reported by line number), or time does not increase.
    """
    path = Path(path)
    if label is not None and terrain is not None:
        raise ValueError("give either label (a column name) or terrain (one name for all rows), not both")
    if sample_rate is not None:
        if isinstance(sample_rate, (str, bytes, bool)):
            raise ValueError(f"sample_rate must be a number in Hz, got {sample_rate!r}")
        try:
            sample_rate = float(sample_rate)
        except (TypeError, ValueError):
            raise ValueError(f"sample_rate must be a number in Hz, got {sample_rate!r}") from None
        if not (math.isfinite(sample_rate) and sample_rate > 0):
            raise ValueError(f"sample_rate must be positive and finite, got {sample_rate}")
    try:
        fh = path.open(newline="", encoding="utf-8")
    except FileNotFoundError:
        raise FileNotFoundError(f"no such CSV file: {path}") from None
    with fh:
        reader = csv.reader(fh, delimiter=delimiter)
        try:
            header = next(reader)
        except StopIteration:
            raise ValueError(f"{path} is empty: expected a header row and data rows") from None
        except (csv.Error, UnicodeDecodeError) as exc:
            raise ValueError(f"{path} is not a readable CSV file: {exc}") from None
        header = [h.strip() for h in header]
        if time not in header:
            raise ValueError(f"{path} has no time column {time!r}; its columns are {header}")
        if channels is None:
            channels = [h for h in header if h not in (time, label)]
        else:
            if isinstance(channels, str):
                channels = [channels]
            channels = list(channels)
        if not channels:
            raise ValueError(f"{path}: no signal columns to read (columns: {header})")
        missing = [c for c in channels if c not in header]
        if label is not None and label not in header:
            missing.append(label)
        if missing:
            raise ValueError(f"{path} has no column(s) {missing}; its columns are {header}")
        t_idx = header.index(time)
        c_idx = [header.index(c) for c in channels]
        l_idx = header.index(label) if label is not None else None
        times, values, labels, bad, line_nos = [], [], [], [], []
        try:
            for line_no, row in enumerate(reader, start=2):
                if not row or all(not cell.strip() for cell in row):
                    continue
                try:
                    if len(row) != len(header):
                        raise ValueError(f"{len(row)} fields, expected {len(header)}")
                    tv = float(row[t_idx])
                    vals = [float(row[i]) if row[i].strip() else math.nan for i in c_idx]
                    if not math.isfinite(tv):
                        raise ValueError("time is not finite")
                    if any(math.isinf(v) for v in vals):
                        raise ValueError("infinite value")
                except ValueError as exc:
                    bad.append(f"line {line_no}: {exc}")
                    continue
                times.append(tv)
                values.append(vals)
                line_nos.append(line_no)
                if l_idx is not None:
                    labels.append(row[l_idx].strip())
        except (csv.Error, UnicodeDecodeError) as exc:
            raise ValueError(f"{path} is not a readable CSV file: {exc}") from None
    if bad:
        more = f" (and {len(bad) - _MAX_REPORTED} more)" if len(bad) > _MAX_REPORTED else ""
        raise ValueError(
            f"{path}: {len(bad)} row(s) could not be parsed: "
            + "; ".join(bad[:_MAX_REPORTED]) + more
        )
    if not times:
        raise ValueError(f"{path} has a header but no data rows")
    t = np.asarray(times)
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.flatnonzero(dt <= 0)[0])
        raise ValueError(
            f"{path}: time must increase; line {line_nos[k + 1]} has time {t[k + 1]} "
            f"after {t[k]} on line {line_nos[k]}"
        )
    signals = np.asarray(values, dtype=float)
    if l_idx is not None:
        lab = np.asarray(labels, dtype=str)
    elif terrain is not None:
        lab = np.full(t.shape, str(terrain))
    else:
        lab = None
    meta = {"source": str(path), "columns": header, "resampled": sample_rate is not None}
    if sample_rate is None:
        return Recording(t, signals, tuple(channels), lab, meta=meta)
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
    return Recording(grid, out, tuple(channels), lab, sample_rate=sample_rate, meta=meta)
