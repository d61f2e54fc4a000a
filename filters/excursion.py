"""Excursion detector: bumps as departures from a running baseline, gated per tail.

A terrain sensor's signal often has one heavy tail: a whisker dragged over stones is deflected
one way (sharp positive spikes, up to the sensor's rail) and almost never the other, a foot
force sensor is pressed, not pulled. An external bump (a strip under the wheel, a knock on the
body) shakes the sensor both ways. A symmetric gate on the innovations of a linear model (as
`terrainest.filters.DisturbanceObserver` uses) must be as wide as the heavy tail and so misses
bumps on such terrains; gating each tail on its own keeps the light tail sensitive.

Model, per channel: ``y_t = b_t + s_t e_t`` with a slowly varying baseline ``b_t`` (running
median over `baseline_length` samples) and scale ``s_t`` (1.4826 times the running median of
``|y - b|``, floored at `scale_floor` times its median over the training signal so quantised
quiet stretches do not divide by zero). The standardised excursion ``e_t`` is gated separately
above and below: each gate is the ``1 - gate_alpha`` quantile of that tail over the clean
training signal (never below `min_gate`). A sample outside either gate in any channel flags
its time step, extended `hold_before` samples back and `hold_after` samples forward (a bump's
first half-swing and decaying tail).

Validated against: on Gaussian white noise the per-sample false-alarm rate of each tail equals
`gate_alpha` within sampling error and the gate equals the normal quantile (tests); injected
bumps (`terrainest.physics.inject_faults`) on whisker courses are flagged far more often than
by the symmetric observer gate (``terrainest evaluate --protocol filter``).

Arrays only: pass ``Recording.signals`` (n_samples, n_channels); NaN marks lost samples.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from terrainest._rng import keep_params

__all__ = ["ExcursionDetector"]

_MAD_TO_SD = 1.4826


def _hold_last(y: np.ndarray, before: np.ndarray | None = None) -> np.ndarray:
    """Lost samples (NaN) replaced by the last valid one per channel (the first valid before
    any; 0 for a channel without one), along the time axis -2 of `y` (..., n, c).

    `before` (..., c): the last valid sample of each channel before `y` began (NaN where
    none), which then holds over `y`'s first lost samples, as in one pass over the whole
    stream."""
    if before is not None:
        b = np.asarray(before, dtype=float)[..., None, :]
        return _hold_last(np.concatenate([np.broadcast_to(b, y.shape[:-2] + b.shape[-2:]), y],
                                         axis=-2))[..., 1:, :]
    ok = np.isfinite(y)
    if ok.all():
        return y.copy()
    n = y.shape[-2]
    t = np.arange(n).reshape((n, 1))
    idx = np.maximum.accumulate(np.where(ok, t, 0), axis=-2)
    first = np.where(ok.any(axis=-2, keepdims=True), np.argmax(ok, axis=-2)[..., None, :], 0)
    idx = np.where(t < first, first, idx)
    out = np.take_along_axis(y, idx, axis=-2)
    return np.where(ok.any(axis=-2, keepdims=True), out, 0.0)


_MEDIAN_BLOCK_BYTES = 1 << 20  # windows per median call: what stays in cache


def _running_median(x: np.ndarray, size: int, span: tuple[int, int] | None = None) -> np.ndarray:
    """Centred running median over `size` (odd) samples per column along the time axis -2 of
    `x` (..., n, c), edges padded with the end values; evaluated every ``size // 20`` samples
    and linearly interpolated in between (the baseline and scale vary over seconds, so this
    loses nothing and is ~20x faster).

    With `span` ``(lo, hi)`` only the evaluation points that samples ``lo..hi-1`` need are
    evaluated: the result there is the same to the bit, elsewhere NaN.

    `x` must hold no NaN (lost samples held first) wherever the evaluated medians look.
    Validated against `scipy.ndimage.median_filter` (``mode="nearest"``): equal at the
    evaluation points, within the local variation between them (tests)."""
    if size < 1 or size % 2 == 0:
        raise ValueError(f"the running median needs an odd size, got {size!r}")
    lead = x.shape[:-2]
    x3 = x.reshape((-1,) + x.shape[-2:])
    m, n, c = x3.shape
    half = size // 2
    centres, stride = _centres(n, size)
    used = _used_centres(centres, n, span)
    # time last and contiguous: (m, c, n + 2 half), edges padded with the end values
    xt = np.moveaxis(x3, 1, 2)
    padded = np.concatenate([np.repeat(xt[:, :, :1], half, axis=2), xt,
                             np.repeat(xt[:, :, -1:], half, axis=2)], axis=2)
    windows = sliding_window_view(padded, size, axis=2)  # (m, c, n, size), a view
    k = (n - 1) // stride + 1  # centres on the stride: 0, stride, 2 stride, ...
    a, b = used.start, min(used.stop, k)
    regular = windows[:, :, a * stride:b * stride:stride]  # still a view
    at_t = np.full((m, c, centres.size), np.nan)
    chunk = max(1, _MEDIAN_BLOCK_BYTES // max(1, 8 * max(b - a, 1) * c * size))
    for i in range(0, m, chunk):
        # the middle order statistic (the size is odd): a partition, not np.median's sort-free
        # but checking and averaging path, which costs several times more here
        at_t[i:i + chunk, :, a:b] = np.partition(regular[i:i + chunk], half, axis=-1)[..., half]
    if used.stop > k:  # the last sample, when it is not on the stride
        at_t[:, :, k:] = np.partition(windows[:, :, centres[k:]], half, axis=-1)[..., half]
    at = np.moveaxis(at_t, 2, 1)
    if centres.size == n:
        return at.reshape(lead + (n, c))
    # linear interpolation between the centres, as np.interp, over the samples wanted
    lo, hi = (0, n) if span is None else span
    t = np.arange(lo, hi)
    j = np.clip(np.searchsorted(centres, t, side="right") - 1, 0, centres.size - 2)
    frac = ((t - centres[j]) / (centres[j + 1] - centres[j]))[None, :, None]
    part = at[:, j] + frac * (at[:, j + 1] - at[:, j])
    if span is None:
        return part.reshape(lead + (n, c))
    out = np.full((m, n, c), np.nan)
    out[:, lo:hi] = part
    return out.reshape(lead + (n, c))


def _stride(size: int) -> int:
    """Samples between a running median's evaluation points for a median over `size`."""
    return max(1, size // 20)


def _centres(n: int, size: int) -> tuple[np.ndarray, int]:
    """The running median's evaluation points over `n` samples (every ``size // 20``th and the
    last) and their stride."""
    stride = _stride(size)
    if n <= 4 * stride:  # too short to interpolate: every sample
        stride = 1
    return np.unique(np.append(np.arange(0, n, stride), n - 1)), stride


def _used_centres(centres: np.ndarray, n: int, span: tuple[int, int] | None) -> slice:
    """The evaluation points (indices into `centres`) that interpolate samples ``lo..hi-1``
    of `span` (all of them without one)."""
    if span is None:
        return slice(0, centres.size)
    lo, hi = span
    if not 0 <= lo < hi <= n:
        raise ValueError(f"span must satisfy 0 <= lo < hi <= {n}, got {span!r}")
    first = int(np.searchsorted(centres, lo, side="right")) - 1
    # the interpolation of a sample on an evaluation point still reads the next one (times 0)
    last = int(np.searchsorted(centres, hi - 1, side="right"))
    return slice(max(first, 0), min(last, centres.size - 1) + 1)


def _span_sources(centres: np.ndarray, used: slice, n: int, half: int) -> tuple[int, int]:
    """The samples ``(lo, hi)`` that the medians at ``centres[used]`` look at, the edge sample
    each padding repeats included."""
    lo = int(centres[used.start]) - half
    hi = int(centres[used.stop - 1]) + half + 1
    return max(lo, 0), min(hi, n)


class ExcursionDetector:
    """Flags bumps as excursions from a running baseline, with a gate per tail per channel.

    Parameters
    ----------
    baseline_length : int
        Samples of the running median baseline and scale (odd; 201 = 2 s at 100 Hz).
    gate_alpha : float
        Per-sample false-alarm probability of each tail's gate on clean signal, in (0, 0.5).
    min_gate : float
        Smallest gate (standardised units).
    scale_floor : float
        Floor of the running scale, in medians of the training running scale (> 0).
    hold_before, hold_after : int
        Samples flagged before and after each excursion.

    Attributes
    ----------
    n_channels_ : int
    scale_floor_ : ndarray, shape (c,)
        Floor of the running scale per channel (signal units).
    upper_gate_, lower_gate_ : ndarray, shape (c,)
        Gates on the standardised excursion above and below the baseline.
    """

    _SAVED = ("baseline_length", "gate_alpha", "min_gate", "scale_floor", "hold_before",
              "hold_after", "n_channels_", "scale_floor_", "upper_gate_", "lower_gate_")

    def __init__(self, *, baseline_length: int = 201, gate_alpha: float = 1e-4,
                 min_gate: float = 3.0, scale_floor: float = 1.0, hold_before: int = 5,
                 hold_after: int = 25) -> None:
        keep_params(self, locals())

    @property
    def lead_in(self) -> int:
        """Samples before a span of time steps that the span's flags look back at
        (`flags_batch` with `span`): the hold after a bump, then the two centred running
        medians, each reaching half a baseline and one evaluation stride further back; a whole
        number of strides, so that a block's evaluation points keep their places relative to
        the span."""
        size, stride = int(self.baseline_length) | 1, self.stride
        need = int(self.hold_after) + 2 * (size // 2 + stride)
        return -(-need // stride) * stride

    @property
    def look_ahead(self) -> int:
        """Samples after a span of time steps that the span's flags look at: the hold before a
        bump, then the two centred running medians, each reaching half a baseline and one
        evaluation stride further on (225 samples with the defaults). A block that ends that
        far after the span, or at the end of the stream, gives the span the flags of one pass
        over the whole stream."""
        return int(self.hold_before) + 2 * ((int(self.baseline_length) | 1) // 2 + self.stride)

    @property
    def stride(self) -> int:
        """Samples between the running medians' evaluation points (``baseline_length // 20``);
        a block that begins on a multiple of it from the stream's start evaluates them where
        one pass over the whole stream does."""
        return _stride(int(self.baseline_length) | 1)

    def _check_params(self) -> None:
        for name, lo in (("baseline_length", 3), ("hold_before", 0), ("hold_after", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
        if not (0 < self.gate_alpha < 0.5):
            raise ValueError(f"gate_alpha must be in (0, 0.5), got {self.gate_alpha!r}")
        for name in ("min_gate", "scale_floor"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")

    def _raw(self, y: np.ndarray, floor: np.ndarray | None,
             span: tuple[int, int] | None = None,
             before: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Excursion from the baseline and running scale, both (..., n, c); lost samples held
        (from `before`, see `_hold_last`). With `span` ``(lo, hi)`` both are exact on samples
        ``lo..hi-1`` and NaN where not computed."""
        size = int(self.baseline_length) | 1
        held = _hold_last(y, before)
        dev_span = None
        if span is not None:  # the deviations the scale's medians over `span` look at
            n = y.shape[-2]
            centres, _ = _centres(n, size)
            dev_span = _span_sources(centres, _used_centres(centres, n, span), n, size // 2)
        base = _running_median(held, size, dev_span)
        dev = held - base
        scale = _MAD_TO_SD * _running_median(np.abs(dev), size, span)
        if floor is not None:
            scale = np.maximum(scale, floor[None, :])
        return dev, scale

    @staticmethod
    def _check_signal(sig, n_channels: int | None) -> np.ndarray:
        y = np.asarray(sig, dtype=float)
        if y.ndim == 1:
            y = y[:, None]
        if y.ndim != 2 or y.shape[0] == 0:
            raise ValueError(f"signals must have shape (n_samples, n_channels), got {y.shape}")
        if n_channels is not None and y.shape[1] != n_channels:
            raise ValueError(f"signals have {y.shape[1]} channels; the detector was fitted on "
                             f"{n_channels}")
        if np.isinf(y).any():
            raise ValueError("signals contain infinite values; mark lost samples NaN")
        return y

    def fit(self, signals) -> "ExcursionDetector":
        """Learn the scale floor and both gates of every channel from clean signal.

        Parameters
        ----------
        signals : array_like (n, c) or list of them
            Clean training streams (NaN allowed; ignored).
        """
        self._check_params()
        sigs = list(signals) if isinstance(signals, (list, tuple)) else [signals]
        if not sigs:
            raise ValueError("fit needs at least one training signal")
        ys = [self._check_signal(s, None) for s in sigs]
        c = ys[0].shape[1]
        if any(y.shape[1] != c for y in ys):
            raise ValueError("training signals have different numbers of channels")
        raws = [(self._raw(y, None), np.isfinite(y)) for y in ys]
        scales = np.concatenate([sc[ok.all(axis=1)] for (_, sc), ok in raws])
        if scales.shape[0] < 10:
            raise ValueError("the training signals hold fewer than 10 valid samples")
        med = np.median(scales, axis=0)
        spread = np.array([np.nanstd(np.concatenate([y[:, j] for y in ys])) for j in range(c)])
        med = np.where(med > 0, med, np.where(spread > 0, 0.1 * spread, 1.0))
        self.scale_floor_ = self.scale_floor * med
        ups, lows = [], []
        for y in ys:
            dev, sc = self._raw(y, self.scale_floor_)
            e = dev / sc
            ok = np.isfinite(y).all(axis=1)
            ups.append(e[ok])
            lows.append(-e[ok])
        q = 1.0 - self.gate_alpha
        self.upper_gate_ = np.maximum(np.quantile(np.concatenate(ups), q, axis=0), self.min_gate)
        self.lower_gate_ = np.maximum(np.quantile(np.concatenate(lows), q, axis=0), self.min_gate)
        self.n_channels_ = c
        return self

    def excursions(self, signals) -> np.ndarray:
        """Standardised excursion ``(y - b) / s`` per sample, shape (n, c); NaN where lost."""
        if not hasattr(self, "upper_gate_"):
            raise ValueError("this ExcursionDetector is not fitted; call fit(signals) first")
        y = self._check_signal(signals, self.n_channels_)
        dev, sc = self._raw(y, self.scale_floor_)
        return np.where(np.isfinite(y), dev / sc, np.nan)

    def flags(self, signals) -> np.ndarray:
        """Time steps inside a bump (any channel out of a gate, extended), shape (n,) bool."""
        if not hasattr(self, "upper_gate_"):
            raise ValueError("this ExcursionDetector is not fitted; call fit(signals) first")
        return self.flags_batch(self._check_signal(signals, self.n_channels_)[None])[0]

    def flags_batch(self, blocks, span: tuple[int, int] | None = None,
                    before: np.ndarray | None = None) -> np.ndarray:
        """`flags` of many streams of equal length at once, shape (m, n) bool.

        Parameters
        ----------
        blocks : array_like, shape (m, n_samples, n_channels)
        span : (int, int), optional
            ``(lo, hi)``: only time steps ``lo..hi-1`` are wanted (a window inside its block);
            they are the same to the bit as without `span`, the others are False. The
            running medians are then evaluated only where those time steps need them.
        before : array_like, shape (m, n_channels), optional
            Each block's stream before it: the last valid sample of every channel (NaN where
            none), held over the block's first lost samples. With it, a block cut from a
            stream `lead_in` samples or more before the span, on a multiple of `stride` from
            the stream's start, and `look_ahead` samples or more after it (or at the stream's
            end), gives the span the flags of `flags` over the whole stream, to the bit.
        """
        if not hasattr(self, "upper_gate_"):
            raise ValueError("this ExcursionDetector is not fitted; call fit(signals) first")
        y = np.asarray(blocks, dtype=float)
        if y.ndim != 3 or y.shape[2] != self.n_channels_ or y.shape[1] == 0:
            raise ValueError(f"blocks must have shape (m, n_samples, {self.n_channels_}), "
                             f"got {y.shape}")
        if np.isinf(y).any():
            raise ValueError("signals contain infinite values; mark lost samples NaN")
        n = y.shape[1]
        hits_span = None
        if span is not None:  # the hits that the flags of `span` are extended from
            lo, hi = (int(v) for v in span)
            if not 0 <= lo < hi <= n:
                raise ValueError(f"span must satisfy 0 <= lo < hi <= {n}, got {span!r}")
            hits_span = (max(0, lo - int(self.hold_after)), min(n, hi + int(self.hold_before)))
        if before is not None:
            before = np.asarray(before, dtype=float)
            if before.shape != (y.shape[0], self.n_channels_):
                raise ValueError(f"before must have shape ({y.shape[0]}, {self.n_channels_}), "
                                 f"got {before.shape}")
        dev, sc = self._raw(y, self.scale_floor_, hits_span, before)
        with np.errstate(invalid="ignore"):
            e = np.where(np.isfinite(y), dev / sc, np.nan)
            hit = ((e > self.upper_gate_) | (-e > self.lower_gate_)).any(axis=2)
        out = hit.copy()
        for d in range(-int(self.hold_before), int(self.hold_after) + 1):
            k = max(0, n - abs(d))  # the hits that stay inside the block when moved by d
            if d > 0:
                out[:, d:] |= hit[:, :k]
                out[:, n - 1] |= hit[:, k:].any(axis=1)  # moved past the end: the last step
            elif d < 0:
                out[:, :k] |= hit[:, -d:]
                out[:, 0] |= hit[:, : n - k].any(axis=1)  # moved before the start: the first
        if span is not None:
            out[:, :lo] = False
            out[:, hi:] = False
        return out
