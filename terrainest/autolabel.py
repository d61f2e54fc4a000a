"""Auto-labelling of never-seen terrain (seed B, section IV), as its own part.

While "new" is the most probable hypothesis, the windows of every sensor are buffered. Once
`min_new_windows` are buffered for every sensor and at least two consecutive windows were judged
new, the labeller proposes a class made of the buffer. While the belief stays on a class it
created, further windows are buffered again and every `retrain_every` of them are proposed as
more training data for it, until it holds `max_per_class` windows. The labeller only proposes:
the estimator's session retrains its own copy of the models, and the fitted estimator changes
only when the user adopts the created classes (`TerrainEstimator.adopt`).
"""

from __future__ import annotations

from typing import Callable, Mapping, NamedTuple, Sequence

import numpy as np

__all__ = ["AutoLabeler", "Proposal"]


class Proposal(NamedTuple):
    """What the labeller proposes after a window.

    Attributes
    ----------
    kind : str
        ``"created"`` (a new class) or ``"retrained"`` (more windows of a created class).
    name : str
        The class.
    windows : dict of str -> ndarray, shape (n, n_channels, length)
        The buffered windows per sensor (at most `max_per_class`, the latest).
    """

    kind: str
    name: str
    windows: dict[str, np.ndarray]


class AutoLabeler:
    """Seed B's rules for creating classes from windows judged new.

    Parameters
    ----------
    sensors : sequence of str
        Every fitted sensor: a class is created only when each has enough windows.
    min_new_windows : int
        Buffered new windows per sensor before a class is created (seed B: 30).
    retrain_every : int
        Further windows of a created class before they are added (seed B: 20).
    max_per_class : int
        Training windows kept per class.
    """

    def __init__(self, sensors: Sequence[str], *, min_new_windows: int = 30,
                 retrain_every: int = 20, max_per_class: int = 500) -> None:
        self.sensors = tuple(sensors)
        self.min_new_windows = int(min_new_windows)
        self.retrain_every = int(retrain_every)
        self.max_per_class = int(max_per_class)
        self.n_created = 0
        self._new = self._empty()
        self._created: dict[str, dict[str, list[np.ndarray]]] = {}
        self._streak = 0

    def _empty(self) -> dict[str, list[np.ndarray]]:
        return {s: [] for s in self.sensors}

    @staticmethod
    def _append(buffer: dict[str, list[np.ndarray]], windows: Mapping[str, np.ndarray]) -> int:
        for s, X in windows.items():
            if s in buffer and not np.isnan(X).all():
                buffer[s].append(X)
        return min(len(v) for v in buffer.values())

    def _take(self, buffer: dict[str, list[np.ndarray]]) -> dict[str, np.ndarray]:
        out = {s: np.array(v[-self.max_per_class:]) for s, v in buffer.items()}
        for v in buffer.values():
            v.clear()
        return out

    def observe(self, map_: str, windows: Mapping[str, np.ndarray],
                class_count: Callable[[str], int]) -> Proposal | None:
        """Take the window's most probable hypothesis and its (cut) windows per sensor.

        Parameters
        ----------
        map_ : str
            Most probable hypothesis after the window (``"new"`` for the new terrain).
        windows : dict of str -> ndarray, shape (n_channels, length)
        class_count : callable
            Training windows a class holds now (its fewest over the sensors).

        Returns
        -------
        Proposal or None
        """
        if map_ == "new":
            self._streak += 1
            n_buf = self._append(self._new, windows)
            if n_buf >= self.min_new_windows and self._streak >= 2:
                self.n_created += 1
                name = f"new_{self.n_created}"
                self._created[name] = self._empty()
                self._streak = 0
                return Proposal("created", name, self._take(self._new))
            return None
        self._streak = 0
        buffer = self._created.get(map_)
        if buffer is None:
            return None
        n_buf = self._append(buffer, windows)
        if n_buf >= self.retrain_every and class_count(map_) < self.max_per_class:
            return Proposal("retrained", map_, self._take(buffer))
        return None

    def buffered_new(self) -> dict[str, np.ndarray]:
        """The windows judged new so far, per sensor (shape (n, n_channels, length))."""
        return {s: np.array(v) for s, v in self._new.items()}
