"""Random generators: one `numpy.random.Generator` per call, never numpy's global state.

A leaf module (imports nothing of terrainest), like `terrainest.recording`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["as_generator", "RandomState"]

RandomState = "int | np.random.Generator | None"


def as_generator(random_state: "int | np.random.Generator | None") -> np.random.Generator:
    """Return the Generator a call should use.

    ``None`` -> fresh OS entropy; a non-negative int -> ``default_rng(seed)``; a Generator ->
    itself (the caller's stream is advanced). Anything else is a TypeError.
    """
    if isinstance(random_state, np.random.Generator):
        return random_state
    if random_state is None:
        return np.random.default_rng()
    if isinstance(random_state, (int, np.integer)) and not isinstance(random_state, bool):
        if random_state < 0:
            raise ValueError(f"random_state must be a non-negative integer, got {random_state}")
        return np.random.default_rng(int(random_state))
    raise TypeError(
        f"random_state must be None, a non-negative int or a numpy Generator, got {random_state!r}"
    )
