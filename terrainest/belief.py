"""`BeliefTrace`: the estimator's belief over one course, and the scoring helpers on it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from terrainest.catalogue import PROPERTY_NAMES
from terrainest.filters.hmm import map_index

__all__ = ["BeliefTrace", "PROPERTY_NAMES", "trace_from_rows", "estimates"]


def estimates(hypotheses: Sequence[str], log_scores: np.ndarray) -> np.ndarray:
    """The estimated hypothesis (str) of every row of log scores (n, H) over `hypotheses`
    (unnormalised log posteriors, such as a window's fused log-likelihoods): the belief's
    `terrainest.filters.map_index`, as the filter's `BeliefTrace.map` is chosen."""
    z = np.asarray(log_scores, dtype=float)
    z = z - z.max(axis=1, keepdims=True)
    p = np.exp(z) / np.exp(z).sum(axis=1, keepdims=True)
    hyps = list(hypotheses)
    return np.array(hyps)[map_index(p, hyps.index("new") if "new" in hyps else None)]


@dataclass
class BeliefTrace:
    """The estimator's belief over one course.

    Attributes
    ----------
    t : ndarray, shape (n_windows,)
        End time of each window (s).
    hypotheses : tuple of str
        Known classes, classes created on the way, then "new".
    probs : ndarray, shape (n_windows, n_hypotheses)
        Filtered posterior after each window (0 for a class before it was created).
    map : ndarray of str, shape (n_windows,)
        Estimated hypothesis per window (`terrainest.filters.map_index`: the most probable,
        "new" only where it is more probable than not); ``""`` (no information) where the
        belief is not informed (see `informed`).
    truth : ndarray of str, shape (n_windows,)
        Majority label of each window in the recordings ("" where unlabelled).
    sensor_probs : dict of str -> ndarray, shape (n_windows, n_hypotheses)
        Each sensor's own single-window posterior (NaN where it had no measurement).
    reliability : dict of str -> ndarray, shape (n_windows,)
        Weight each sensor's window received (fusion weight times valid fraction).
    properties : ndarray, shape (n_windows, 3)
        Filtered physical properties `PROPERTY_NAMES` (NaN when unknown).
    properties_std : ndarray, shape (n_windows, 3)
    events : list of dict
        Classes created or retrained on the way (window index, time, name, kind, estimated
        properties).
    created : list of dict
        Every class created on the way: ``name``, ``windows`` (sensor -> ndarray (n,
        n_channels, length), its training windows) and ``properties`` (ndarray (3,) or None);
        `TerrainEstimator.adopt` takes them in.
    informed : ndarray of bool, shape (n_windows,), or None
        Whether the belief carries information from the sensors: some sensor gave evidence at
        or before the window, and the belief is not (yet) back at the terrain process's prior.
        None: every window is informed.
    health : dict of str -> ndarray, shape (n_windows,)
        Each sensor's filtered probability of being healthy after each window (1 throughout
        without the health model: one sensor, or ``sensor_health=False``).
    """

    t: np.ndarray
    hypotheses: tuple[str, ...]
    probs: np.ndarray
    map: np.ndarray
    truth: np.ndarray
    sensor_probs: dict[str, np.ndarray]
    reliability: dict[str, np.ndarray]
    properties: np.ndarray
    properties_std: np.ndarray
    property_names: tuple[str, ...] = PROPERTY_NAMES
    events: list[dict[str, Any]] = field(default_factory=list)
    created: list[dict[str, Any]] = field(default_factory=list)
    informed: np.ndarray | None = None
    health: dict[str, np.ndarray] = field(default_factory=dict)

    def _scored(self, settle: float) -> np.ndarray:
        return (self.truth != "") & (self.time_since_switch() >= settle)

    def _informed(self) -> np.ndarray:
        return np.ones(self.t.size, dtype=bool) if self.informed is None else np.asarray(self.informed)

    def accuracy(self, *, settle: float = 0.0, known: Sequence[str] | None = None) -> float:
        """Fraction of labelled, informed windows whose MAP equals the truth, skipping `settle`
        seconds after the start and after every true terrain switch (NaN when there is none:
        see `coverage`). With `known`, a window of a terrain outside `known` counts as correct
        when the MAP is "new" or a created class (not when it is ``""``, no information)."""
        ok = self.correct(known=known)
        mask = self._scored(settle) & self._informed()
        return float(ok[mask].mean()) if mask.any() else float("nan")

    def coverage(self, *, settle: float = 0.0) -> float:
        """Fraction of the labelled windows (after `settle`) that `accuracy` scores: those
        whose belief is informed (NaN without labelled windows)."""
        mask = self._scored(settle)
        return float(self._informed()[mask].mean()) if mask.any() else float("nan")

    def correct(self, *, known: Sequence[str] | None = None) -> np.ndarray:
        if known is None:
            return self.map == self.truth
        known = set(known)
        novel_truth = np.array([t not in known for t in self.truth])
        novel_map = np.array([m not in known and m != "" for m in self.map])
        return np.where(novel_truth, novel_map, self.map == self.truth)

    def time_since_switch(self) -> np.ndarray:
        """Seconds since the start or the last change of the true terrain, per window."""
        out = np.empty(self.t.size)
        start = self.t[0] if self.t.size else 0.0
        for k in range(self.t.size):
            if k > 0 and self.truth[k] != self.truth[k - 1]:
                start = self.t[k - 1]
            out[k] = self.t[k] - start
        return out


def _widen(vec: np.ndarray, H: int, new_terrain: bool) -> np.ndarray:
    """A row over the hypotheses of its window, padded to the trace's `H` (classes created later
    get 0; "new" stays last)."""
    full = np.zeros(H)
    if new_terrain:
        full[: vec.size - 1] = vec[:-1]
        full[-1] = vec[-1]
    else:
        full[: vec.size] = vec
    return full


def trace_from_rows(t: np.ndarray, truth: np.ndarray, rows: list[dict], sensors: Sequence[str],
                    hypotheses: Sequence[str], new_terrain: bool,
                    created: list[dict[str, Any]] | None = None) -> BeliefTrace:
    """A `BeliefTrace` from the estimator's per-window rows (``posterior``, ``map``, ``event``,
    ``property_mean``, ``property_std``, and per sensor ``loglik`` and ``weight``)."""
    H, n = len(hypotheses), len(rows)
    probs = np.array([_widen(r["posterior"], H, new_terrain) for r in rows]) if rows else np.zeros((0, H))
    sensor_probs, reliability = {}, {}
    for s in sensors:
        sp = np.full((n, H), np.nan)
        for k, r in enumerate(rows):
            ll = r["loglik"].get(s)
            if ll is not None and not np.isnan(ll).all():
                p = np.exp(ll - ll.max())
                sp[k] = _widen(p / p.sum(), H, new_terrain)
        sensor_probs[s] = sp
        reliability[s] = np.array([r["weight"].get(s, 0.0) for r in rows])
    return BeliefTrace(
        t=t, hypotheses=tuple(hypotheses), probs=probs,
        map=np.array([r["map"] for r in rows], dtype=str), truth=np.asarray(truth).astype(str),
        sensor_probs=sensor_probs, reliability=reliability,
        properties=np.array([r["property_mean"] for r in rows]).reshape(n, len(PROPERTY_NAMES)),
        properties_std=np.array([r["property_std"] for r in rows]).reshape(n, len(PROPERTY_NAMES)),
        events=[e for r in rows for e in r.get("events", [r["event"]]) if e is not None],
        created=list(created or []),
        informed=np.array([r.get("informed", True) for r in rows], dtype=bool),
        health={s: np.array([1.0 - (r.get("faults") or {}).get(s, 0.0) for r in rows])
                for s in sensors},
    )
