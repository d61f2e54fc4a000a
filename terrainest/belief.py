"""`BeliefTrace`: the estimator's belief over one course, and the scoring helpers on it."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

__all__ = ["BeliefTrace", "PROPERTY_NAMES", "catalogue_properties"]

PROPERTY_NAMES = ("log10_stiffness", "damping", "roughness_rms")


def catalogue_properties(name: str) -> np.ndarray | None:
    """``[log10 youngs_modulus (Pa), damping (s/m), roughness_rms (m)]`` of a catalogue terrain."""
    from terrainest.physics.terrain import TERRAINS

    terrain = TERRAINS.get(name)
    if terrain is None:
        return None
    return np.array([math.log10(terrain.youngs_modulus), terrain.damping, terrain.roughness_rms])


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
        Most probable hypothesis per window.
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
        Classes created on the way (window index, time, name, estimated properties).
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

    def accuracy(self, *, settle: float = 0.0, known: Sequence[str] | None = None) -> float:
        """Fraction of labelled windows whose MAP equals the truth, skipping `settle` seconds
        after the start and after every true terrain switch. With `known`, a window of a
        terrain outside `known` counts as correct when the MAP is "new" or a created class."""
        ok = self.correct(known=known)
        mask = (self.truth != "") & (self.time_since_switch() >= settle)
        return float(ok[mask].mean()) if mask.any() else float("nan")

    def correct(self, *, known: Sequence[str] | None = None) -> np.ndarray:
        if known is None:
            return self.map == self.truth
        known = set(known)
        novel_truth = np.array([t not in known for t in self.truth])
        novel_map = np.array([m not in known for m in self.map])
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
