"""One sensor's front end: raw samples of a window to a `terrainest.filters.WindowMeasurement`.

The disturbance observers follow the sensor's stream from its first sample, their filters'
state carried from window to window (`terrainest.filters.observer_stream.ObserverStream`:
causal, so a recording judged at once and the same samples pushed as they arrive give the
same flags). The exciser, whose baseline is centred, makes one pass over a whole recording in
`TerrainEstimator.run` (as over the training recordings); in `TerrainEstimator.step` it judges
each window from a *segment* of the stream that begins at least its lead-in before the window
(on a multiple of its evaluation stride from the stream's start) and ends its look-ahead
after it, with the stream's last valid samples before the segment carried in
(`terrainest.filters.ExcursionDetector.flags_batch`), which gives the window the flags of the
pass over the whole stream, to the bit. So the two give the same measurements. Per window:

1. bumps are cut out (marked lost), as they were in the training windows: those the exciser
   (`terrainest.filters.ExcursionDetector`) finds and those the pooled
   `terrainest.filters.DisturbanceObserver` flags;
2. the observers give the window's reliability under every hypothesis (each known terrain's
   observer, the pooled one under "new" and created classes; `terrainest.reliability`);
3. the measurement model (`terrainest.measurement.SensorModel`) gives the log-likelihood of the
   cut window per known class and of "new", in the estimator's class order.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from terrainest.filters.disturbance import DisturbanceFlags
from terrainest.filters.fuse import WindowMeasurement
from terrainest.filters.looks import look_prior
from terrainest.filters.observer_stream import ObserverStream, ObserverStreams
from terrainest.recording import Recording
from terrainest.reliability import observer_keys, window_reliability

__all__ = ["SensorFrontEnd", "recording_windows", "window_starts", "window_flags", "window_rows",
           "BlockStream", "FlagStream", "bump_mask"]

#: What a field of `DisturbanceFlags` holds where nothing was recorded.
_UNRECORDED = (False, True, False, np.nan, np.nan)
#: The fields of `DisturbanceFlags` that measuring a window does not use.
_HEAVY = ("nis", "disturbance")


def recording_windows(rec: Recording, starts: np.ndarray, length: int) -> np.ndarray:
    """The windows of `rec` beginning at times `starts` (s), each from the first sample at or
    after its start (`window_starts`).

    Returns
    -------
    ndarray, shape (n_windows, n_channels, length)
        Samples past the recording's end are NaN.
    """
    first = window_starts(rec, starts)
    idx = first[:, None] + np.arange(length)[None, :]
    inside = idx < rec.n_samples
    X = rec.signals[np.minimum(idx, rec.n_samples - 1)].transpose(0, 2, 1).copy()
    X[np.broadcast_to(~inside[:, None, :], X.shape)] = np.nan
    return X


def window_starts(rec: Recording, starts: np.ndarray) -> np.ndarray:
    """Index of the first sample at or after each window start `starts` (s) of `rec`, (n,)."""
    return np.searchsorted(rec.t, starts - 1e-9 / rec.sample_rate, side="left")


def window_rows(field: np.ndarray, first: np.ndarray, length: int, fill: Any) -> np.ndarray:
    """The windows of a stream's per-sample `field` (N, ...): shape (n, length, ...), window
    ``i`` from sample ``first[i]`` (it may lie outside the stream, whose samples there are
    `fill`); slices of a sliding view, whole rows at a time."""
    first = np.asarray(first, dtype=np.int64)
    N = field.shape[0]
    pad = int(max(length, -first.min(initial=0), first.max(initial=0) + length - N, 0))
    edge = np.full((pad,) + field.shape[1:], fill, dtype=field.dtype)
    view = sliding_window_view(np.concatenate([edge, field, edge]), length, axis=0)
    return np.moveaxis(view[first + pad], -1, 1)


def window_flags(flags: Mapping[str, DisturbanceFlags], first: np.ndarray,
                 length: int, light: bool = True) -> dict[str, DisturbanceFlags]:
    """The observers' flags over the windows of one stream.

    Parameters
    ----------
    flags : mapping of str -> DisturbanceFlags
        Each observer's flags over the stream, fields of shape (N, c).
    first : ndarray of int, shape (n,)
        Index of each window's first sample (it may lie outside the stream).
    length : int
        Samples per window.
    light : bool
        Leave out the NIS and disturbance fields (None), which measuring does not use.

    Returns
    -------
    dict of str -> DisturbanceFlags
        Fields of shape (n, length, c); samples outside the stream are lost and unflagged.
    """
    return {key: DisturbanceFlags(*(None if field is None or (light and name in _HEAVY)
                                    else window_rows(field, first, length, fill)
                                    for name, field, fill in zip(fl._fields, fl, _UNRECORDED)))
            for key, fl in flags.items()}


def _pooled_flags(pooled: Any, signals: np.ndarray) -> DisturbanceFlags:
    """The pooled observer's flags over a whole stream, followed as the front end follows it
    (`ObserverStream`) where it can be."""
    if int(pooled.order) == 2 and pooled.engine == "scalar":
        return ObserverStream(pooled).push(signals)
    return pooled.flags(signals)


def bump_mask(signals: np.ndarray, exciser: Any, pooled: Any = None,
              pooled_flags: Any = None, excised: np.ndarray | None = None) -> np.ndarray:
    """Time steps of `signals` (n, c) to cut out as bumps, shape (n,) bool: those the
    `exciser` flags (`excised`: its flags over `signals` if computed already) and those the
    `pooled` observer flags as bumps (`pooled_flags`: likewise). None cut without an exciser."""
    bad = np.zeros(signals.shape[0], dtype=bool)
    if exciser is None:
        return bad
    bad |= exciser.flags(signals) if excised is None else excised
    if pooled_flags is None and pooled is not None:
        pooled_flags = _pooled_flags(pooled, signals)
    if pooled_flags is not None:
        bad |= pooled_flags.bump.any(axis=1)
    return bad


class SensorFrontEnd:
    """The fitted pipeline of one sensor, from a block of samples to a window measurement.

    Parameters
    ----------
    model : SensorModel
        Fitted measurement model.
    classes : tuple of str
        The estimator's known classes (the order of the measurement's entries).
    sample_rate : float
        Hz.
    window : float
        Window length in s.
    observers : dict of str -> DisturbanceObserver
        One per known terrain and the pooled one (key ``""``); empty for none.
    exciser : ExcursionDetector or None
        Cuts bumps out before measuring (with the pooled observer's bumps).
    new_terrain : bool
        The measurements carry a "new" entry.
    looks : bool
        The filter scores "new" under the sensor's looks of a never-seen terrain: the "new"
        entry is then the evidence of looking like no known class (`look_alike=0`).
    """

    _SAVED = ("model", "classes", "sample_rate", "window", "observers", "exciser", "new_terrain",
              "looks")

    def __init__(self, *, model: Any, classes: Sequence[str], sample_rate: float, window: float,
                 observers: Mapping[str, Any] | None = None, exciser: Any = None,
                 new_terrain: bool = True, looks: bool = False) -> None:
        self.model = model
        self.classes = tuple(classes)
        self.sample_rate = float(sample_rate)
        self.window = float(window)
        self.observers = dict(observers or {})
        self.exciser = exciser
        self.new_terrain = bool(new_terrain)
        self.looks = bool(looks)

    @property
    def length(self) -> int:
        """Samples per window."""
        return max(1, int(round(self.window * self.sample_rate)))

    @property
    def lead(self) -> int:
        """Samples before a window that streaming keeps for it: what the exciser's flags of
        the window look back at (`ExcursionDetector.lead_in`, 250 samples with its defaults)
        and one evaluation stride of room to begin the segment on the stride's grid; 0 without
        an exciser (the observers follow the stream itself)."""
        return sum(self.segment_grid)

    @property
    def segment_grid(self) -> tuple[int, int]:
        """``(lead_in, stride)`` of the exciser's segments in streaming
        (`BlockStream.segment`); ``(0, 1)`` without an exciser."""
        if self.exciser is None:
            return 0, 1
        return int(self.exciser.lead_in), int(self.exciser.stride)

    @property
    def ahead(self) -> int:
        """Samples after a window that streaming waits for: what the exciser's flags of the
        window look at after it (`ExcursionDetector.look_ahead`, 225 samples, 2.25 s at 100 Hz,
        with its defaults), so that the window is cut as one pass over the whole recording cuts
        it (as the training recordings were cut); 0 without an exciser (the observers are
        causal)."""
        return 0 if self.exciser is None else int(self.exciser.look_ahead)

    @property
    def hypotheses(self) -> tuple[str, ...]:
        return self.classes + (("new",) if self.new_terrain else ())

    def with_model(self, model: Any, classes: Sequence[str]) -> "SensorFrontEnd":
        """The same front end with another model and class list (a created class)."""
        return SensorFrontEnd(model=model, classes=classes, sample_rate=self.sample_rate,
                              window=self.window, observers=self.observers, exciser=self.exciser,
                              new_terrain=self.new_terrain, looks=self.looks)

    def look_prior(self) -> np.ndarray | None:
        """Log prior of a never-seen terrain's looks to this sensor, or None without looks."""
        if not (self.looks and self.new_terrain):
            return None
        nov = self.model.novelty_
        order = [list(self.model.classes_).index(k) for k in self.classes]
        return look_prior(self.model.class_prior_[order], 1.0 if nov is None else nov.look_alike)

    # -- bumps ----------------------------------------------------------------------------------
    def cut_mask(self, signals: np.ndarray, pooled_flags: Any = None,
                 excised: np.ndarray | None = None) -> np.ndarray:
        """`bump_mask` of `signals` (n, c) with this front end's exciser and pooled observer."""
        return bump_mask(signals, self.exciser, self.observers.get(""), pooled_flags, excised)

    def flag_keys(self) -> list[str]:
        """The observers whose flags the windows need (key ``""``: the pooled one, whose bumps
        are cut out and which judges "new" and created classes)."""
        keys = observer_keys(self.observers, self.hypotheses) if self.observers else []
        if self.exciser is not None and "" in self.observers:
            keys.append("")
        return list(dict.fromkeys(keys))

    def observer_streams(self) -> ObserverStreams:
        """The observers of `flag_keys` ready to follow one stream of this sensor from its
        start (`ObserverStreams.push` gives their flags by key)."""
        return ObserverStreams({key: self.observers[key] for key in self.flag_keys()})

    def recording_flags(self, rec: Recording) -> dict[str, DisturbanceFlags]:
        """The observers' flags over a whole recording, fields of shape (n_samples, c)."""
        return self.observer_streams().push(rec.signals)

    def recording_excised(self, signals: np.ndarray) -> np.ndarray:
        """The exciser's flags over a whole stream `signals` (n, c), shape (n,) bool (none
        without an exciser): one pass, as over the training recordings."""
        if self.exciser is None:
            return np.zeros(signals.shape[0], dtype=bool)
        return self.exciser.flags(signals)

    def stream_window(self, segment: np.ndarray, offset: int,
                      before: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A window's samples and the exciser's flags over them, from a segment of the stream.

        Parameters
        ----------
        segment : ndarray, shape (T, n_channels)
            Received samples from a multiple of the exciser's stride (from the stream's
            start) at least its lead-in before the window to its look-ahead after the window,
            or to the last sample received when the stream has ended (`BlockStream.segment`).
        offset : int
            Index of the window's first sample in `segment`.
        before : ndarray, shape (n_channels,)
            The stream's last valid sample of every channel before the segment (NaN where
            none).

        Returns
        -------
        window : ndarray, shape (n_channels, length)
            NaN past the last sample received.
        excised : ndarray, shape (length,) bool
            As `recording_excised` over the whole stream gives them there.
        """
        a, b = offset, offset + self.length
        window = np.full((segment.shape[1], self.length), np.nan)
        got = segment[a:b]
        window[:, :got.shape[0]] = got.T
        excised = np.zeros(self.length, dtype=bool)
        if self.exciser is not None and got.shape[0]:
            hi = a + got.shape[0]
            flags = self.exciser.flags_batch(segment[None], span=(a, hi), before=before[None])
            excised[:got.shape[0]] = flags[0, a:hi]
        return window, excised

    def _reliability(self, flags: Mapping[str, DisturbanceFlags], cuts: np.ndarray) -> np.ndarray:
        """Reliability (n, H) of the windows under every hypothesis' observer
        (`terrainest.reliability.window_reliability` over the window's time steps)."""
        keys = observer_keys(self.observers, self.hypotheses)
        cols = {key: window_reliability(self.observers[key], flags[key], 0, self.length, cuts)
                for key in dict.fromkeys(keys)}
        return np.stack([cols[k] for k in keys], axis=1)

    # -- measuring ------------------------------------------------------------------------------
    def measure(self, windows: np.ndarray, t: np.ndarray,
                flags: Mapping[str, DisturbanceFlags] | None = None,
                excised: np.ndarray | None = None) -> tuple[list[WindowMeasurement], np.ndarray]:
        """Measure windows.

        Parameters
        ----------
        windows : ndarray, shape (n, n_channels, length)
            Raw samples (NaN = lost or outside the recording), uncut.
        t : ndarray, shape (n,)
            End time of each window (s).
        flags : mapping of str -> DisturbanceFlags
            The `observer_streams`' flags over each window's own samples, fields of shape
            (n, length, n_channels) (`window_flags`); needed when the front end has observers.
        excised : ndarray of bool, shape (n, length)
            The exciser's flags over each window's samples (`recording_excised`,
            `stream_window`); needed when the front end has an exciser.

        Returns
        -------
        measurements : list of WindowMeasurement
        windows : ndarray, shape (n, n_channels, length)
            The windows as measured (bumps cut out, NaN).
        """
        n = windows.shape[0]
        flags = dict(flags or {})
        missing = [k for k in self.flag_keys() if k not in flags]
        if missing:
            raise ValueError(f"measure needs the observers' flags of the windows for {missing}; "
                             "follow the stream with observer_streams() (window_flags)")
        if windows.ndim != 3 or windows.shape[2] != self.length:
            raise ValueError(f"windows must have shape (n, n_channels, {self.length}), got "
                             f"{windows.shape}")
        cuts = np.zeros((n, self.length), dtype=bool)
        if self.exciser is not None:
            if excised is None:
                raise ValueError("measure needs the exciser's flags of the windows (excised); "
                                 "see recording_excised and stream_window")
            cuts |= np.asarray(excised, dtype=bool)
        if "" in flags and self.exciser is not None:
            cuts |= flags[""].bump.any(axis=2)
        panels = np.where(cuts[:, None, :], np.nan, windows)
        observed = self._reliability(flags, cuts) if self.observers else None
        ll, valid = self._loglik(panels)
        novelty = np.full(n, np.nan)
        if self.new_terrain:
            with np.errstate(invalid="ignore"):
                novelty = ll[:, -1] - np.max(ll[:, :-1], axis=1)
        stuck = self._stuck(flags, n)
        return [WindowMeasurement(float(t[i]), ll[i], float(valid[i]),
                                  None if observed is None else observed[i], float(novelty[i]),
                                  float(stuck[i]))
                for i in range(n)], panels

    def _stuck(self, flags: Mapping[str, DisturbanceFlags], n: int) -> np.ndarray:
        """Fraction (n,) of each window's time steps stuck on its worst channel by every
        observer's flags (`WindowMeasurement.stuck`); zeros without observers."""
        if not flags:
            return np.zeros(n)
        stuck = np.logical_and.reduce([fl.stuck for fl in flags.values()])  # (n, length, c)
        return stuck.mean(axis=1).max(axis=1) if stuck.shape[2] else np.zeros(n)

    def _loglik(self, panels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(log-likelihoods (n, H) in the estimator's order with NaN rows where missing, valid
        fractions (n,))."""
        model = self.model
        if self.looks and self.new_terrain and model.novelty_ is not None:
            # the "new" entry is the evidence of looking like no known class; the chance of
            # looking like one is the filter's look prior
            ll, valid = model.log_likelihoods(panels, look_alike=0.0)
        else:
            ll, valid = model.log_likelihoods(panels)
        order = [list(model.classes_).index(k) for k in self.classes]
        ll = np.concatenate([ll[:, order], ll[:, -1:]], axis=1)
        if not self.new_terrain:
            ll = ll[:, :-1]
        missing = np.isnan(ll).all(axis=1)
        ll = np.where(np.isnan(ll), 0.0, ll)
        ll[missing] = np.nan
        return ll, valid


class BlockStream:
    """Samples of one sensor as they arrive, kept for the windows still to measure.

    Window ``k`` starts at sample ``ceil(k hop fs)`` of the stream; it is ready `ahead` samples
    after its end. The `lead` samples before the earliest window still to measure are kept, and
    the last valid sample of every channel before them.
    """

    def __init__(self, *, n_channels: int, sample_rate: float, hop: float, length: int,
                 lead: int, ahead: int = 0) -> None:
        self.sample_rate, self.hop, self.length, self.lead = float(sample_rate), float(hop), length, lead
        self.ahead = int(ahead)
        self._history = np.full((lead, n_channels), np.nan)
        self._last = np.full(n_channels, np.nan)  # before the history
        self._stream = np.zeros((0, n_channels))
        self._dropped = 0

    def start(self, k: int) -> int:
        """Sample index of window `k`'s first sample."""
        return int(math.ceil(k * self.hop * self.sample_rate - 1e-9))

    def push(self, samples: np.ndarray) -> None:
        self._stream = np.concatenate([self._stream, samples])

    def ready(self, k: int) -> bool:
        return self._stream.shape[0] >= self.start(k) - self._dropped + self.length + self.ahead

    def complete(self, k: int) -> bool:
        """Window `k`'s own samples have arrived (its `ahead` samples may not have)."""
        return self._stream.shape[0] >= self.start(k) - self._dropped + self.length

    def segment(self, k: int, lead_in: int, stride: int) -> tuple[np.ndarray, int, np.ndarray]:
        """The stream around window `k` for `SensorFrontEnd.stream_window`.

        Returns
        -------
        segment : ndarray, shape (T, n_channels)
            From the last multiple of `stride` (counted from the stream's first sample) at
            least `lead_in` (<= `lead` - `stride` + 1) samples before the window, but not
            before the stream, to `ahead` samples after the window or the last sample
            received.
        offset : int
            Index of the window's first sample in `segment`.
        before : ndarray, shape (n_channels,)
            The last valid sample of every channel before the segment (NaN where none).
        """
        first = self.start(k)
        b0 = max(0, ((first - lead_in) // stride) * stride)
        base = self._dropped - self.lead  # the stream index of the history's first row
        if b0 < base:
            raise ValueError(f"window {k}'s segment begins before the samples kept; the stream "
                             f"keeps {self.lead}, and needs {lead_in} + {stride} - 1")
        joined = np.concatenate([self._history, self._stream])
        stop = min(self._dropped + self._stream.shape[0], first + self.length + self.ahead)
        return joined[b0 - base:stop - base], first - b0, _last_valid(joined[:b0 - base], self._last)

    def release(self, k_next: int) -> None:
        """Forget what no window from `k_next` on needs (keeping its lead-in)."""
        drop = self.start(k_next) - self._dropped
        joined = np.concatenate([self._history, self._stream[:drop]])
        self._last = _last_valid(joined[:joined.shape[0] - self.lead], self._last)
        self._history = joined[joined.shape[0] - self.lead:]
        self._stream = self._stream[drop:]
        self._dropped += drop


def _last_valid(rows: np.ndarray, before: np.ndarray) -> np.ndarray:
    """The last finite value of every column of `rows` (T, c), `before` where a column has
    none."""
    ok = np.isfinite(rows)
    if not ok.any():
        return before.copy()
    idx = rows.shape[0] - 1 - np.argmax(ok[::-1], axis=0)
    return np.where(ok.any(axis=0), rows[idx, np.arange(rows.shape[1])], before)


class FlagStream:
    """The observers' flags of one sensor's stream as its samples arrive, kept from the first
    sample of the earliest window still to measure (`SensorFrontEnd.observer_streams`).

    Sample indices count from the stream's first sample, as `BlockStream.start` does.
    """

    def __init__(self, front_end: SensorFrontEnd, n_channels: int) -> None:
        self._streams = front_end.observer_streams()
        self._kept = {key: DisturbanceFlags(*(None if name in _HEAVY else
                                              np.full((0, n_channels), fill)
                                              for name, fill in zip(DisturbanceFlags._fields,
                                                                    _UNRECORDED)))
                      for key in front_end.flag_keys()}
        self._dropped = 0

    def push(self, samples: np.ndarray) -> None:
        for key, new in self._streams.push(samples).items():
            self._kept[key] = DisturbanceFlags(*(None if a is None else np.concatenate([a, b])
                                                 for a, b in zip(self._kept[key], new)))

    def window(self, first: int, length: int) -> dict[str, DisturbanceFlags]:
        """Flags (fields (1, length, c)) of the window from sample `first`; samples not
        received are lost."""
        return window_flags(self._kept, np.array([first - self._dropped]), length)

    def release(self, first: int) -> None:
        """Forget the flags of the samples before sample `first`."""
        drop = max(0, first - self._dropped)
        self._kept = {key: DisturbanceFlags(*(None if a is None else a[drop:] for a in fl))
                      for key, fl in self._kept.items()}
        self._dropped += drop

