"""Bring recordings onto a regular clock: `resample` one recording, `common_rate` for a sensor's files.

Real logs have time stamps of their own: a logger that writes at "200 Hz" gives one file whose
median spacing is 200.014 Hz and another's 200.034 Hz, and `TerrainEstimator.fit` wants one rate
per sensor. `common_rate` picks that rate when the files agree within a tolerance, and
`resample` moves each file onto it.
"""

from __future__ import annotations

import math
from typing import Iterable, Mapping

import numpy as np

from terrainest.recording import Recording

__all__ = ["resample", "common_rate", "MAX_SAMPLES"]

#: The most samples `resample` makes (a guard against a rate given in the wrong unit).
MAX_SAMPLES = 10**9
#: Samples within this fraction of a period of the grid count as on the grid.
_ON_GRID = 1e-6


def resample(recording: Recording, sample_rate: float, *, max_gap: float | None = None) -> Recording:
    """The recording on a regular grid at `sample_rate` from its first time stamp.

    Each channel is interpolated linearly between the two samples around a grid time, so the
    values are what the signal passes through, not new extremes. What is lost stays lost:

    - a NaN sample (transient sensor loss) makes NaN every grid time whose interpolation needs
      it, that is every grid time less than one source period from it (a gap of NaN samples
      stays a gap, a little wider by up to a period at each end); a grid time within a
      millionth of a period of a sample takes that sample's value;
    - a hole in the time stamps longer than `max_gap` seconds (default: three periods of the
      source, ``3 / recording.sample_rate``, so one or two missing rows are bridged) gives NaN
      at every grid time inside it; nothing is invented over a longer silence.

    Labels go to each grid time from the nearest sample in time (the earlier one on a tie).
    A recording whose samples already lie on the grid (within a millionth of a period) keeps
    its samples and time stamps unchanged and only takes the new `sample_rate`. There is no
    anti-aliasing filter: use it to bring files to a nearly equal rate or to raise the rate,
    and low-pass a signal yourself before lowering its rate much.

    Parameters
    ----------
    recording : Recording
        Time stamps in s, any spacing.
    sample_rate : float
        Rate of the grid in Hz; the grid is ``t[0] + k / sample_rate`` up to ``t[-1]``.
    max_gap : float, optional
        Longest hole in the time stamps (s) that is interpolated over.

    Returns
    -------
    Recording
        Shape (n_grid, n_channels) with ``n_grid = floor((t[-1] - t[0]) * sample_rate) + 1``;
        `meta` gains ``"resampled": True`` and ``"resampled_from"``, the source rate in Hz.

    Raises
    ------
    ValueError
        If `sample_rate` or `max_gap` is not a positive finite number, or the grid would have
        more than `MAX_SAMPLES` samples.
    """
    if not isinstance(recording, Recording):
        raise TypeError(f"recording must be a Recording, got {type(recording).__name__}")
    rate = positive_number(sample_rate, "sample_rate", "Hz")
    gap = 3.0 / recording.sample_rate if max_gap is None else positive_number(max_gap, "max_gap", "s")
    t = recording.t
    span = (t[-1] - t[0]) * rate
    if span >= MAX_SAMPLES:
        raise ValueError(f"sample_rate={rate:g} Hz over {t[-1] - t[0]:g} s would give {span:.3g} "
                         f"samples (limit {MAX_SAMPLES:g}); give the rate in Hz")
    grid = t[0] + np.arange(int(math.floor(span + 1e-9)) + 1) / rate
    meta = {**recording.meta, "resampled": True, "resampled_from": recording.sample_rate}
    if grid.size == t.size and np.all(np.abs(t - grid) <= _ON_GRID / rate):
        return recording.replace(sample_rate=rate, meta=meta)
    signals, labels = _interpolate(t, recording.signals, recording.labels, grid, gap, _ON_GRID / rate)
    return Recording(grid, signals, recording.channels, labels, sample_rate=rate, meta=meta)


def _interpolate(t: np.ndarray, x: np.ndarray, labels: np.ndarray, grid: np.ndarray,
                 max_gap: float, snap: float) -> tuple[np.ndarray, np.ndarray]:
    """Signals (n_grid, n_channels) interpolated at `grid` and the nearest sample's labels.
    A grid time within `snap` seconds of a sample takes that sample as it is. `t` has at least
    two samples (a single one is always on the grid)."""
    left = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, t.size - 2)
    t0, t1 = t[left], t[left + 1]
    w = ((grid - t0) / (t1 - t0))[:, None]
    x0, x1 = x[left], x[left + 1]
    with np.errstate(invalid="ignore"):
        out = x0 + w * (x1 - x0)
    on0, on1 = grid - t0 <= snap, t1 - grid <= snap
    out = np.where(on0[:, None], x0, np.where(on1[:, None], x1, out))
    hole = (t1 - t0 > max_gap + snap) & ~on0 & ~on1
    out[hole] = np.nan
    nearest = np.where(grid - t0 <= t1 - grid, left, left + 1)
    return out, labels[nearest]


def common_rate(recordings: "Iterable[Recording] | Mapping[str, Recording]", *,
                tolerance: float = 0.01) -> float:
    """The one sample rate (Hz) that a sensor's recordings share.

    The recordings' rates (`Recording.sample_rate`, the median spacing of each file's time
    stamps) must lie within `tolerance` of each other: ``(max - min) / min <= tolerance``.
    The rate returned is the roundest number (fewest significant digits; of equally round
    ones, the nearest to the median rate) that is within `tolerance` of every recording's
    rate. A round rate rather than the median, because the logger's nominal rate is usually
    round (100 Hz, 6.5 Hz) and every file that already runs at it keeps its samples unchanged
    through `resample`, while no file's rate moves by more than `tolerance`.

    Parameters
    ----------
    recordings : iterable of Recording, or mapping of name -> Recording
        A sensor's recordings; names (or each recording's ``meta["source"]``) are used in the
        error message.
    tolerance : float
        Largest relative difference of the rates, at least 0.

    Raises
    ------
    ValueError
        If there is no recording, `tolerance` is negative or not finite, or the rates differ
        by more than `tolerance` (the message names the files with their rates).
    """
    named = _named_rates(recordings)
    if (isinstance(tolerance, bool) or not isinstance(tolerance, (int, float))
            or not (math.isfinite(tolerance) and tolerance >= 0)):
        raise ValueError(f"tolerance must be a finite number >= 0, got {tolerance!r}")
    rates = np.array([r for _, r in named])
    lo, hi = float(rates.min()), float(rates.max())
    if hi - lo > tolerance * lo:
        shown = sorted(named, key=lambda nr: nr[1])
        if len(shown) > 6:
            shown = shown[:3] + [("...", math.nan)] + shown[-3:]
        listing = ", ".join(n if n == "..." else f"{n} at {r:.6g} Hz" for n, r in shown)
        raise ValueError(
            f"the recordings' sample rates differ by {100 * (hi - lo) / lo:.3g}%, more than "
            f"tolerance={tolerance:g} ({100 * tolerance:g}%): {listing}; resample them to one "
            "rate with terrainest.resample.resample(recording, rate), give a larger tolerance, "
            "or treat the files of different rates as different sensors")
    return _roundest(hi * (1 - tolerance), lo * (1 + tolerance), float(np.median(rates)))


def _named_rates(recordings: object) -> list[tuple[str, float]]:
    """(name, sample rate) of every recording, or ValueError/TypeError for bad input."""
    items = list(recordings.items()) if isinstance(recordings, Mapping) else [
        (None, r) for r in recordings]  # type: ignore[union-attr]
    if not items:
        raise ValueError("common_rate needs at least one recording")
    named = []
    for k, (name, rec) in enumerate(items):
        if not isinstance(rec, Recording):
            raise TypeError(f"common_rate takes Recordings, got {type(rec).__name__} at {k}")
        named.append((str(name) if name is not None else
                      str(rec.meta.get("source", f"recording {k}")), rec.sample_rate))
    return named


def _roundest(lo: float, hi: float, centre: float) -> float:
    """The number in [lo, hi] with the fewest significant digits, nearest `centre` among
    equals (`centre` itself when no shorter number is inside)."""
    top = math.floor(math.log10(hi))
    for digits in range(1, 16):
        exponent = top - digits + 1
        step = 10.0**exponent
        k = min(max(round(centre / step), math.ceil(lo / step)), math.floor(hi / step))
        for kk in (k, k - 1, k + 1):
            value = float(f"{kk}e{exponent}")
            if lo <= value <= hi:
                return value
    return centre


def positive_number(value: object, name: str, unit: str) -> float:
    """`value` as a positive finite float, else ValueError naming the argument."""
    try:
        if isinstance(value, (str, bytes, bool)):
            raise TypeError
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in {unit}, got {value!r}") from None
    if not (math.isfinite(number) and number > 0):
        raise ValueError(f"{name} must be positive and finite ({unit}), got {number}")
    return number
