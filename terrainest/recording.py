"""The `Recording`: one time-stamped, multi-channel stream of one sensor.

This module is the leaf of the package: it imports nothing of terrainest, and every other
module may import it. A recording is immutable (its arrays are read-only copies); methods that
change something return a new recording.

File format (``.npz``, read with ``allow_pickle=False``)
-------------------------------------------------------
``t`` float64 (n,), ``signals`` float64 (n, n_channels), ``labels`` unicode (n,), and
``header``: a 0-d unicode array holding JSON with ``format`` (``"terrainest.recording"``),
``version``, ``channels``, ``sample_rate``, ``meta`` and ``sha256`` (a digest of the three
arrays and of the channels, rate and meta, so a truncated or edited file is refused).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import secrets
import zipfile
from collections import Counter
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

__all__ = ["Recording", "load_recording", "FORMAT", "FORMAT_VERSION"]

FORMAT = "terrainest.recording"
FORMAT_VERSION = 2
#: Versions this release reads (version 1's digest did not cover the header fields).
READABLE_VERSIONS = (1, 2)


def _plain_meta(meta: Mapping[str, Any] | None) -> dict:
    """Return `meta` as plain JSON values (tuples become lists), or raise ValueError."""
    if meta is None:
        return {}
    if not isinstance(meta, Mapping):
        raise TypeError(f"meta must be a mapping of plain values, got {type(meta).__name__}")
    try:
        text = json.dumps(dict(meta), default=_json_default)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"meta must hold only plain values (str, int, float, bool, None, lists, dicts): {exc}"
        ) from None
    return json.loads(text)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"value of type {type(value).__name__} is not a plain value")


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.array(array, copy=True)
    array.setflags(write=False)
    return array


def _check_times(t: Any) -> np.ndarray:
    """`t` as a float array (n,) with n >= 1, finite and strictly increasing, or ValueError."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"t must be one-dimensional (n,), got shape {t.shape}")
    if t.shape[0] == 0:
        raise ValueError("a recording needs at least one sample; t is empty")
    if not np.all(np.isfinite(t)):
        bad = int(np.flatnonzero(~np.isfinite(t))[0])
        raise ValueError(f"t must be finite; t[{bad}] = {t[bad]}")
    if t.shape[0] > 1:
        dt = np.diff(t)
        if np.any(dt <= 0):
            bad = int(np.flatnonzero(dt <= 0)[0])
            raise ValueError(
                f"t must be strictly increasing; t[{bad + 1}] = {t[bad + 1]} "
                f"follows t[{bad}] = {t[bad]}"
            )
    return t


def _check_signals(signals: Any, n: int) -> np.ndarray:
    """`signals` as a float array (n, n_channels) without infinities (NaN allowed)."""
    signals = np.asarray(signals, dtype=float)
    if signals.ndim == 1:
        signals = signals[:, None]
    if signals.ndim != 2 or signals.shape[0] != n:
        raise ValueError(
            f"signals must have shape (n, n_channels) with n = len(t) = {n}, "
            f"got shape {signals.shape}"
        )
    if np.any(np.isinf(signals)):
        row, col = np.argwhere(np.isinf(signals))[0]
        raise ValueError(
            f"signals must not be infinite (use NaN for a lost sample); "
            f"signals[{row}, {col}] = {signals[row, col]}"
        )
    return signals


def _check_channels(channels: Sequence[str] | str, n_columns: int) -> tuple[str, ...]:
    """`channels` as a tuple of `n_columns` unique non-empty names."""
    if isinstance(channels, str):
        channels = (channels,)
    channels = tuple(channels)
    if not all(isinstance(c, str) and c for c in channels):
        raise ValueError(f"channels must be non-empty strings, got {channels!r}")
    if len(channels) != n_columns:
        raise ValueError(f"got {len(channels)} channel names for {n_columns} signal columns")
    if len(set(channels)) != len(channels):
        dup = [c for c, k in Counter(channels).items() if k > 1]
        raise ValueError(f"channel names must be unique; repeated: {dup}")
    return channels


def _check_labels(labels: Any, n: int) -> np.ndarray:
    """`labels` as a unicode array (n,); None gives ``""`` (unknown) and a scalar is repeated."""
    if labels is None:
        return np.full(n, "", dtype="<U1")
    labels = np.asarray(labels)
    if labels.ndim == 0:
        labels = np.full(n, str(labels))
    if labels.shape != (n,):
        raise ValueError(f"labels must have shape ({n},), got {labels.shape}")
    if labels.dtype.kind != "U":
        if labels.dtype.kind == "O" and all(isinstance(v, str) for v in labels):
            labels = labels.astype(str)
        else:
            raise ValueError(
                f"labels must be strings (terrain names, '' for unknown), "
                f"got dtype {labels.dtype}"
            )
    return labels


def _check_sample_rate(sample_rate: Any, t: np.ndarray) -> float:
    """`sample_rate` in Hz as a positive finite float; None infers ``1 / median(diff(t))``
    (1 Hz for a single sample)."""
    if sample_rate is None:
        spacing = float(np.median(np.diff(t))) if t.shape[0] > 1 else 1.0
        with np.errstate(over="ignore", divide="ignore"):
            sample_rate = 1.0 / spacing
        if not math.isfinite(sample_rate):
            raise ValueError(f"the time steps are too small (median spacing {spacing:.3g} s) "
                             "to infer a sample rate; give t in seconds or pass sample_rate")
    try:
        if isinstance(sample_rate, (str, bytes, bool)):
            raise TypeError
        sample_rate = float(sample_rate)
    except (TypeError, ValueError):
        raise ValueError(f"sample_rate must be a number in Hz, got {sample_rate!r}") from None
    if not (math.isfinite(sample_rate) and sample_rate > 0):
        raise ValueError(f"sample_rate must be positive and finite, got {sample_rate}")
    return sample_rate


class Recording:
    """One stream of one sensor: samples of several channels over time, with terrain labels.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times in seconds, finite and strictly increasing.
    signals : array_like, shape (n, n_channels)
        Sensor values in SI units (volts, newtons, radians, ...). NaN marks a lost sample
        (transient sensor loss); infinities are refused.
    channels : sequence of str, length n_channels
        Unique channel names, for example ``("hall_bottom", "hall_middle", "hall_top")``.
    labels : array_like of str, shape (n,), optional
        Terrain name of every sample; ``""`` where unknown (the default).
    sample_rate : float, optional
        Nominal sample rate in Hz. Default: ``1 / median(diff(t))``.
    meta : mapping, optional
        Plain JSON values describing the recording (rig, seed, injected faults, ...).

    Raises
    ------
    ValueError
        If shapes disagree, times are not finite and increasing, a signal is infinite, channel
        names are missing or repeated, or `meta` is not plain data.

    Examples
    --------
    >>> import numpy as np
    >>> rec = Recording(np.arange(4) / 100.0, np.ones((4, 1)), ("force",), sample_rate=100.0)
    >>> X, y = rec.windows(2)
    >>> X.shape
    (2, 1, 2)
    """

    __slots__ = ("_t", "_signals", "_channels", "_labels", "_sample_rate", "_meta")

    def __init__(
        self,
        t: Any,
        signals: Any,
        channels: Sequence[str],
        labels: Any = None,
        *,
        sample_rate: float | None = None,
        meta: Mapping[str, Any] | None = None,
    ) -> None:
        t = _check_times(t)
        signals = _check_signals(signals, t.shape[0])
        channels = _check_channels(channels, signals.shape[1])
        labels = _check_labels(labels, t.shape[0])
        sample_rate = _check_sample_rate(sample_rate, t)
        self._t = _readonly(t)
        self._signals = _readonly(signals)
        self._channels = channels
        self._labels = _readonly(labels)
        self._sample_rate = sample_rate
        self._meta = _plain_meta(meta)

    # -- attributes -------------------------------------------------------------------------
    @property
    def t(self) -> np.ndarray:
        """Sample times in s, shape (n,)."""
        return self._t

    @property
    def signals(self) -> np.ndarray:
        """Sensor values, shape (n, n_channels); NaN where a sample was lost."""
        return self._signals

    @property
    def channels(self) -> tuple[str, ...]:
        """Channel names, in column order of `signals`."""
        return self._channels

    @property
    def labels(self) -> np.ndarray:
        """Terrain name per sample, shape (n,); ``""`` where unknown."""
        return self._labels

    @property
    def sample_rate(self) -> float:
        """Nominal sample rate in Hz."""
        return self._sample_rate

    @property
    def meta(self) -> dict:
        """Plain-JSON metadata (a copy; edit it through `replace`)."""
        return json.loads(json.dumps(self._meta))

    @property
    def n_samples(self) -> int:
        return int(self._t.shape[0])

    @property
    def n_channels(self) -> int:
        return int(self._signals.shape[1])

    @property
    def duration(self) -> float:
        """Time span in s: ``n_samples / sample_rate``."""
        return self.n_samples / self._sample_rate

    def __len__(self) -> int:
        return self.n_samples

    def __repr__(self) -> str:
        terrains = sorted(set(self._labels.tolist()) - {""})
        return (
            f"Recording(n_samples={self.n_samples}, channels={self._channels}, "
            f"sample_rate={self._sample_rate:g}, duration={self.duration:.2f} s, "
            f"terrains={terrains})"
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Recording):
            return NotImplemented
        return (
            self._channels == other._channels
            and self._sample_rate == other._sample_rate
            and np.array_equal(self._t, other._t)
            and np.array_equal(self._signals, other._signals, equal_nan=True)
            and np.array_equal(self._labels, other._labels)
            and json.dumps(self._meta, sort_keys=True) == json.dumps(other._meta, sort_keys=True)
        )

    __hash__ = None  # type: ignore[assignment]

    # -- derived recordings -----------------------------------------------------------------
    def replace(self, **changes: Any) -> "Recording":
        """Return a copy with some of ``t, signals, channels, labels, sample_rate, meta`` changed."""
        allowed = {"t", "signals", "channels", "labels", "sample_rate", "meta"}
        unknown = set(changes) - allowed
        if unknown:
            raise TypeError(f"replace() got unknown fields {sorted(unknown)}; allowed: {sorted(allowed)}")
        fields = dict(
            t=self._t, signals=self._signals, channels=self._channels, labels=self._labels,
            sample_rate=self._sample_rate, meta=self._meta,
        )
        fields.update(changes)
        return Recording(
            fields["t"], fields["signals"], fields["channels"], fields["labels"],
            sample_rate=fields["sample_rate"], meta=fields["meta"],
        )

    def select(self, channels: Iterable[str]) -> "Recording":
        """Return the recording restricted to `channels` (in the order given)."""
        if isinstance(channels, str):
            channels = [channels]
        channels = list(channels)
        missing = [c for c in channels if c not in self._channels]
        if missing:
            raise ValueError(f"unknown channels {missing}; this recording has {list(self._channels)}")
        if not channels:
            raise ValueError("select() needs at least one channel")
        idx = [self._channels.index(c) for c in channels]
        return self.replace(signals=self._signals[:, idx], channels=tuple(channels))

    def between(self, start: float, stop: float) -> "Recording":
        """Return the samples with ``start <= t < stop`` (seconds)."""
        mask = (self._t >= start) & (self._t < stop)
        if not mask.any():
            raise ValueError(
                f"no samples in [{start}, {stop}) s; the recording spans "
                f"[{self._t[0]}, {self._t[-1]}] s"
            )
        return self.replace(t=self._t[mask], signals=self._signals[mask], labels=self._labels[mask])

    # -- windows ------------------------------------------------------------------------------
    def window_starts(self, length: int, step: int | None = None) -> np.ndarray:
        """Start index of every full window of `length` samples, hop `step` (default `length`)."""
        length, step = self._check_window_args(length, step)
        if self.n_samples < length:
            return np.zeros(0, dtype=int)
        return np.arange(0, self.n_samples - length + 1, step, dtype=int)

    def _check_window_args(self, length: Any, step: Any) -> tuple[int, int]:
        if isinstance(length, (bool, np.bool_)) or not isinstance(length, (int, np.integer)):
            raise TypeError(f"length must be an integer number of samples, got {length!r}")
        if length < 1:
            raise ValueError(f"length must be at least 1 sample, got {length}")
        if step is None:
            step = length
        if isinstance(step, (bool, np.bool_)) or not isinstance(step, (int, np.integer)):
            raise TypeError(f"step must be an integer number of samples, got {step!r}")
        if step < 1:
            raise ValueError(f"step must be at least 1 sample, got {step}")
        return int(length), int(step)

    def windows(self, length: int, step: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Cut the recording into windows.

        Parameters
        ----------
        length : int
            Window length in samples (150 samples = 1.5 s at 100 Hz, seed B's window).
        step : int, optional
            Hop between window starts in samples; default `length` (no overlap). Only full
            windows are returned.

        Returns
        -------
        X : ndarray, shape (n_windows, n_channels, length)
            The panel (aeon/sktime convention); ``X[k, c, j] = signals[start_k + j, c]``.
        y : ndarray of str, shape (n_windows,)
            Majority label of each window; a tie goes to the label that occurs first in the
            window.
        """
        starts = self.window_starts(length, step)
        length = int(length)
        if starts.size == 0:
            return (
                np.zeros((0, self.n_channels, length)),
                np.zeros(0, dtype=self._labels.dtype),
            )
        idx = starts[:, None] + np.arange(length)[None, :]
        X = np.ascontiguousarray(self._signals[idx].transpose(0, 2, 1))
        win_labels = self._labels[idx]
        first = win_labels[:, 0]
        if np.all(win_labels == first[:, None]):
            return X, first.copy()
        y = np.empty(starts.size, dtype=self._labels.dtype)
        for k, row in enumerate(win_labels):
            counts = Counter(row.tolist())
            best = max(counts.values())
            y[k] = next(v for v in row.tolist() if counts[v] == best)
        return X, y

    # -- persistence --------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write the recording to `path` (``.npz``), atomically: no half file on failure.

        Returns the path written. The suffix ``.npz`` is added when missing.
        """
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        header = {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "channels": list(self._channels),
            "sample_rate": self._sample_rate,
            "meta": self._meta,
            "sha256": _digest(self._t, self._signals, self._labels,
                              header=_header_fields(self._channels, self._sample_rate, self._meta)),
        }
        arrays = {
            "t": self._t,
            "signals": self._signals,
            "labels": self._labels,
            "header": np.array(json.dumps(header)),
        }
        atomic_savez(path, arrays)
        return path


def _header_fields(channels: Any, sample_rate: Any, meta: Any) -> str:
    return json.dumps({"channels": list(channels), "sample_rate": sample_rate, "meta": meta},
                      sort_keys=True)


def _digest(*arrays: np.ndarray, header: str | None = None) -> str:
    h = hashlib.sha256()
    if header is not None:
        h.update(header.encode())
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype.str).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _write_npz(fh: Any, arrays: Mapping[str, np.ndarray]) -> None:
    """An ``.npz`` archive (readable by `numpy.load`) whose bytes depend only on the arrays:
    entries in the given order with a fixed time stamp, so equal data give equal files."""
    with zipfile.ZipFile(fh, mode="w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.external_attr = 0o644 << 16
            with zf.open(info, mode="w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)


def _create_temporary(path: Path) -> tuple[int, Path]:
    """Open a new hidden file next to `path` for writing; its mode is ``0o666`` less the umask
    (`tempfile.mkstemp` would give ``0o600`` whatever the umask)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    for _ in range(100):
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(8)}.tmp")
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"could not create a temporary file next to {path}")


def atomic_savez(path: str | os.PathLike, arrays: Mapping[str, np.ndarray]) -> None:
    """Write `arrays` to the ``.npz`` file `path` through a temporary file and a rename.

    The archive's bytes depend only on the arrays (fixed time stamps), so identical data give
    byte-identical files. The file's permissions follow the process umask, as for `open`
    (``0o644`` under the usual umask ``0o022``)."""
    path = Path(path)
    if not path.parent.exists():
        raise ValueError(f"cannot write {path}: folder {path.parent} does not exist")
    atomic_write(path, lambda fh: _write_npz(fh, arrays), binary=True)


def atomic_write(path: Path, write: Any, *, binary: bool) -> None:
    """Call ``write(fh)`` on a new hidden file next to `path`, then rename it to `path`, so
    readers never see half a file; the temporary file is removed if anything fails. Its mode
    is ``0o666`` less the umask."""
    fd, tmp = _create_temporary(Path(path))
    try:
        with os.fdopen(fd, "wb" if binary else "w") as fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def read_npz(path: Path, kind: str) -> dict[str, np.ndarray]:
    """All arrays of an ``.npz`` file, read with ``allow_pickle=False``.

    Raises FileNotFoundError for a missing file and ValueError ("not a terrainest `kind` or is
    corrupted") for anything that is not a readable archive of plain arrays.
    """
    if not path.exists():
        raise FileNotFoundError(f"no such {kind} file: {path}")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except ValueError as exc:
        reason = "not an .npz archive of plain arrays" if "pickle" in str(exc) else str(exc)
        raise ValueError(f"{path} is not a terrainest {kind} or is corrupted ({reason})") from None
    except (zipfile.BadZipFile, OSError, KeyError, EOFError) as exc:
        raise ValueError(f"{path} is not a terrainest {kind} or is corrupted/truncated "
                         f"({type(exc).__name__}: {exc})") from None


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the True runs of a boolean mask (stop exclusive)."""
    edges = np.diff(np.concatenate([[0], np.asarray(mask).astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def load_recording(path: str | os.PathLike) -> Recording:
    """Read a recording written by `Recording.save`.

    Raises
    ------
    FileNotFoundError
        If `path` does not exist.
    ValueError
        If the file is not a terrainest recording, is truncated or corrupted, or was edited
        (its checksum does not match).
    """
    path = Path(path)
    data = read_npz(path, "recording")
    needed = {"t", "signals", "labels", "header"}
    if not needed <= set(data):
        raise ValueError(f"{path} is not a terrainest recording or is corrupted (missing arrays "
                         f"{sorted(needed - set(data))}); write recordings with Recording.save")
    try:
        header = json.loads(str(data["header"][()]))
    except (json.JSONDecodeError, ValueError):
        raise ValueError(f"{path} is corrupted: its header is not JSON") from None
    t, signals, labels = data["t"], data["signals"], data["labels"]
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ValueError(f"{path} is not a terrainest recording (format tag missing or foreign)")
    version = header.get("version")
    if version not in READABLE_VERSIONS:
        raise ValueError(
            f"{path} has recording format version {version}; this terrainest "
            f"reads versions {list(READABLE_VERSIONS)}"
        )
    try:
        fields = None if version == 1 else _header_fields(header["channels"], header["sample_rate"],
                                                           header.get("meta", {}))
    except (KeyError, TypeError):
        raise ValueError(f"{path} is corrupted: its header lacks channels or sample_rate") from None
    if header.get("sha256") != _digest(t, signals, labels, header=fields):
        raise ValueError(f"{path} is corrupted: its checksum does not match its contents")
    return Recording(
        t, signals, tuple(header["channels"]), labels,
        sample_rate=header["sample_rate"], meta=header.get("meta", {}),
    )
