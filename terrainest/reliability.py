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

__all__ = ["observer_signals", "observer_keys", "window_reliability"]


def observer_signals(signals: list[np.ndarray], budget: int = 30000) -> list[np.ndarray]:
    """An equal share of every recording, `budget` samples in all, to fit an observer on
    (its gate and stuck threshold run over all of it, at Python speed)."""
    share = max(200, budget // max(1, len(signals)))
    return [sig[:share] for sig in signals]


def observer_keys(observers: Mapping[str, DisturbanceObserver], hypotheses: Sequence[str]) -> list[str]:
    """The observer used under each hypothesis: its own terrain's, else the pooled one (``""``)."""
    return [h if h in observers else "" for h in hypotheses]


def window_reliability(obs: DisturbanceObserver, fl: Any, a: int, b: int,
                       cut: np.ndarray | None = None) -> np.ndarray:
    """Reliability of the time steps ``[a, b)`` of every block from an observer's batch flags
    `fl` (fields of shape (m, n, c), `DisturbanceObserver.flags_batch`); time steps in `cut`
    (m, n) (bumps cut out before measuring) count as lost, not as bumps. Returns shape (m,),
    in [0, 1]."""
    lost = fl.lost[:, a:b] if cut is None else fl.lost[:, a:b] | cut[:, a:b, None]
    bad = lost | fl.stuck[:, a:b]
    bump = fl.bump[:, a:b] & ~bad
    r = 1.0 - (bad.sum(axis=1) + obs.bump_weight * bump.sum(axis=1)) / float(b - a)
    r = np.clip(r, 0.0, 1.0)
    return r.min(axis=1) if obs.channel_reduce == "min" else r.mean(axis=1)

