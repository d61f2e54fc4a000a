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
from terrainest.filters.observer_batch import flags_batch_joint

__all__ = ["observer_signals", "observer_keys", "window_reliability", "observed_reliability",
           "first_recorded", "block_flags", "joint_block_flags"]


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


def first_recorded(sigs: np.ndarray) -> np.ndarray:
    """Index of the first time step of each block (m, n, c) with a recorded sample on some
    channel (n where none has), shape (m,)."""
    valid = ~np.isnan(sigs).all(axis=2)
    return np.where(valid.any(axis=1), np.argmax(valid, axis=1), sigs.shape[1])


def block_flags(obs: DisturbanceObserver, sigs: np.ndarray, starts: np.ndarray) -> list[Any]:
    """``obs.flags(sigs[i, starts[i]:])`` for every block (None where ``starts[i]`` is the
    block's length), computed in one `DisturbanceObserver.flags_batch` pass."""
    return joint_block_flags([(obs, sigs, starts)])[0]


def joint_block_flags(jobs: Sequence[tuple[DisturbanceObserver, np.ndarray, np.ndarray]]
                      ) -> list[list[Any]]:
    """`block_flags` of every ``(obs, sigs, starts)`` of `jobs`, the observers run together
    (`terrainest.filters.observer_batch.flags_batch_joint`)."""
    outs: list[list[Any]] = [[None] * sigs.shape[0] for _, sigs, _ in jobs]
    live = [k for k, (_, sigs, _) in enumerate(jobs) if sigs.shape[0]]
    flags = flags_batch_joint([(jobs[k][0], jobs[k][1],
                                np.minimum(jobs[k][2], jobs[k][1].shape[1])) for k in live])
    for k, fl in zip(live, flags):
        sigs, starts = jobs[k][1], jobs[k][2]
        for i, s in enumerate(starts):
            if s < sigs.shape[1]:
                outs[k][i] = type(fl)(*(f[i, s:] for f in fl))
    return outs


def observed_reliability(observers: Mapping[str, DisturbanceObserver], keys: Sequence[str],
                         extended: np.ndarray, length: int, cuts: np.ndarray | None = None,
                         pooled: Sequence[Any] | None = None) -> np.ndarray:
    """Reliability under every hypothesis of windows given with their lead-in, shape (n, H).

    `extended` is (n, n_channels, lead + length), uncut, and only the last `length` samples
    count (the lead-in lets the observers' filters settle); `cuts` (n, lead + length) marks the
    time steps cut out as bumps; `pooled` (n,) holds the pooled observer's flags over each
    window from its first recorded sample, when computed already."""
    n, _, total = extended.shape
    sigs = extended.transpose(0, 2, 1)
    # skip the lead-in before the recording began (never into the window itself)
    starts = np.minimum(first_recorded(sigs), total - length)
    unique = list(dict.fromkeys(keys))
    todo = {key: np.array([not (key == "" and pooled is not None and pooled[i] is not None)
                           for i in range(n)], dtype=bool) for key in unique}
    computed = joint_block_flags([(observers[key], sigs, starts) if todo[key].all() else
                                  (observers[key], sigs[todo[key]], starts[todo[key]])
                                  for key in unique])
    flags = {}
    for key, fl in zip(unique, computed):
        merged = [None if key != "" or pooled is None else pooled[i] for i in range(n)]
        for i, f in zip(np.flatnonzero(todo[key]), fl):
            merged[i] = f
        flags[key] = merged
    out = np.ones((n, len(keys)))
    for i in range(n):
        s = int(starts[i])
        cut = None if cuts is None else cuts[i, s:]
        a, b = np.array([total - s - length]), np.array([total - s])
        cols = {key: window_reliability(observers[key], flags[key][i], a, b, length, cut)[0]
                for key in flags}
        out[i] = [cols[k] for k in keys]
    return out
