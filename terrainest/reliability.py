"""Window reliabilities from disturbance observers (pure functions under `TerrainEstimator`).

A window's reliability under one observer is the fraction of its time steps that are neither
lost, stuck nor bumped (bumps count `DisturbanceObserver.bump_weight` each; time steps cut out
as bumps before measuring count as lost), per channel, reduced over channels by the observer's
``channel_reduce``. The estimator keeps one observer per known terrain (what is a bump on the
floor is texture on cobblestone) and a pooled one (key ``""``) for "new"; `observer_keys` says
which one each hypothesis uses.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from terrainest.filters.disturbance import DisturbanceObserver

__all__ = ["observer_signals", "observer_keys", "window_reliability", "observed_reliability"]


def observer_signals(signals: list[np.ndarray], budget: int = 30000) -> list[np.ndarray]:
    """An equal share of every recording, `budget` samples in all, to fit an observer on
    (its gate and stuck threshold run over all of it, at Python speed)."""
    share = max(200, budget // max(1, len(signals)))
    return [sig[:share] for sig in signals]


def observer_keys(observers: Mapping[str, DisturbanceObserver], hypotheses: Sequence[str]) -> list[str]:
    """The observer used under each hypothesis: its own terrain's, else the pooled one (``""``)."""
    return [h if h in observers else "" for h in hypotheses]


def window_reliability(obs: DisturbanceObserver, fl: Any, a: np.ndarray, b: np.ndarray,
                       length: int, cut: np.ndarray | None = None) -> np.ndarray:
    """Reliability of the windows ``[a, b)`` (sample indices, shape (n,)) from an observer's
    flags `fl` over the signal; time steps in `cut` (bumps cut out before measuring) count as
    lost, not as bumps. Returns shape (n,), in [0, 1]."""
    lost = fl.lost if cut is None else fl.lost | cut[:, None]
    bad = np.vstack([np.zeros((1, lost.shape[1])), np.cumsum(lost | fl.stuck, axis=0)])
    bump = np.vstack([np.zeros((1, lost.shape[1])),
                      np.cumsum(fl.bump & ~(lost | fl.stuck), axis=0)])
    r = 1.0 - ((bad[b] - bad[a]) + obs.bump_weight * (bump[b] - bump[a])) / float(length)
    r = np.clip(r, 0.0, 1.0)
    return r.min(axis=1) if obs.channel_reduce == "min" else r.mean(axis=1)


def observed_reliability(observers: Mapping[str, DisturbanceObserver], keys: Sequence[str],
                         extended: np.ndarray, length: int, cuts: np.ndarray | None = None,
                         pooled: Sequence[Any] | None = None) -> np.ndarray:
    """Reliability under every hypothesis of windows given with their lead-in, shape (n, H).

    `extended` is (n, n_channels, lead + length), uncut, and only the last `length` samples
    count (the lead-in lets the observers' filters settle); `cuts` (n, lead + length) marks the
    time steps cut out as bumps; `pooled` (n,) holds the pooled observer's flags over each
    window from its first recorded sample, when computed already."""
    n = extended.shape[0]
    out = np.ones((n, len(keys)))
    for i in range(n):
        sig = extended[i].T
        start = 0
        while start < sig.shape[0] - length and np.isnan(sig[start]).all():
            start += 1  # lead-in before the recording began
        sig = sig[start:]
        cut = None if cuts is None else cuts[i, start:]
        a, b = np.array([sig.shape[0] - length]), np.array([sig.shape[0]])
        cols = {}
        for key in dict.fromkeys(keys):
            obs = observers[key]
            fl = pooled[i] if key == "" and pooled is not None else None
            fl = obs.flags(sig) if fl is None else fl
            cols[key] = window_reliability(obs, fl, a, b, length, cut)[0]
        out[i] = [cols[k] for k in keys]
    return out
