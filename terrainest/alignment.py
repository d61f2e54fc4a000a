"""Cutting several sensors' recordings into windows on one common time grid."""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from terrainest.recording import Recording

__all__ = ["window_grid", "windows_at", "majority_labels"]


def window_grid(recordings: Mapping[str, Recording], window: float, step: float) -> np.ndarray:
    """Start times (s) of the windows that fit in the common time span of all recordings.

    Window ``k`` covers ``[start_k, start_k + window)``; consecutive starts are `step` apart.
    """
    if not recordings:
        raise ValueError("need at least one sensor recording")
    for name, rec in recordings.items():
        if not isinstance(rec, Recording):
            raise TypeError(f"recordings[{name!r}] must be a Recording, got {type(rec).__name__}")
    t0 = max(float(r.t[0]) for r in recordings.values())
    t1 = min(float(r.t[-1]) + 1.0 / r.sample_rate for r in recordings.values())
    if t1 - t0 < window - 1e-9:
        spans = {k: (float(r.t[0]), float(r.t[-1])) for k, r in recordings.items()}
        raise ValueError(
            f"the recordings share less than one window ({window} s) of time: spans {spans}; "
            "pass time-aligned recordings of one course"
        )
    n = int(math.floor((t1 - t0 - window) / step + 1e-9)) + 1
    return t0 + step * np.arange(n)


def windows_at(rec: Recording, starts: np.ndarray, window: float) -> tuple[np.ndarray, np.ndarray]:
    """The windows of `rec` beginning at times `starts`.

    Returns
    -------
    X : ndarray, shape (n_windows, n_channels, length)
        ``length = round(window * rec.sample_rate)`` samples from the first sample at or after
        each start; windows running past the end of the recording are padded with NaN.
    y : ndarray of str, shape (n_windows,)
        Majority label of each window (ties: the label that occurs first).
    """
    length = max(1, int(round(window * rec.sample_rate)))
    first = np.searchsorted(rec.t, starts - 1e-9 / rec.sample_rate, side="left")
    idx = first[:, None] + np.arange(length)[None, :]
    valid = idx < rec.n_samples
    idx_c = np.minimum(idx, rec.n_samples - 1)
    X = rec.signals[idx_c].transpose(0, 2, 1).copy()
    if not valid.all():
        X[np.broadcast_to(~valid[:, None, :], X.shape)] = np.nan
    labels = rec.labels[idx_c]
    return X, majority_labels(labels)


def majority_labels(labels: np.ndarray) -> np.ndarray:
    """Majority label per row of a (n, length) label array; ties go to the first to occur."""
    labels = np.asarray(labels)
    first = labels[:, 0]
    same = np.all(labels == first[:, None], axis=1)
    out = first.copy()
    for k in np.flatnonzero(~same):
        row = labels[k].tolist()
        counts: dict[str, int] = {}
        for v in row:
            counts[v] = counts.get(v, 0) + 1
        best = max(counts.values())
        out[k] = next(v for v in row if counts[v] == best)
    return out
