"""Seed B's Fig. 11 through the whole estimator: floor with thin wood strips.

Seed B's classifier judges each 1.5 s window alone, so a window that holds a strip's knock is
often called another terrain (the seed: about 64% of floor-with-strips windows still floor).
`TerrainEstimator` sees the same whisker through its disturbance observer (a strip is a bump,
cut out before measuring) and its terrain filter (a knock in one window does not outweigh the
visit's evidence). `estimator_disturbance` trains the estimator on the known terrains'
recordings and reports the share of the run's steady windows called the terrain, clean and
with the strips.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from terrainest.evaluation.whisker_data import Recordings, _known
from terrainest.recording import Recording

__all__ = ["estimator_disturbance", "SETTLE_S"]

#: Seconds at the start of a run left out of the steady windows: the filter starts from its
#: prior, and the front end's first window ends one window length (1.5 s) in.
SETTLE_S = 3.0


def _steady_share(est: Any, recs: Sequence[Recording], terrain: str) -> dict[str, Any]:
    """Share of steady windows whose most probable hypothesis is `terrain`, over `recs`."""
    hits, new = [], []
    for rec in recs:
        trace = est.run({"whisker": rec})
        steady = trace.t >= rec.t[0] + SETTLE_S
        if trace.informed is not None:
            steady &= trace.informed
        hits.append(trace.map[steady] == terrain)
        new.append(~np.isin(trace.map[steady], [str(c) for c in est.classes_]))
    hits_all, new_all = np.concatenate(hits), np.concatenate(new)
    return {"accuracy": float(hits_all.mean()) if hits_all.size else float("nan"),
            "called_new": float(new_all.mean()) if new_all.size else float("nan"),
            "n_windows": int(hits_all.size)}


def estimator_disturbance(train: Recordings, clean: Sequence[Recording],
                          disturbed: Sequence[Recording], *, terrain: str = "floor",
                          unknown: str = "carpet", random_state: int = 0) -> dict[str, Any]:
    """`TerrainEstimator` (defaults, the whisker alone) on `terrain` without and with strips.

    Parameters
    ----------
    train : mapping of str -> list of Recording
        Whisker recordings per terrain; every terrain but `unknown` is trained on.
    clean, disturbed : list of Recording
        Recordings of `terrain` without and with the disturbance.
    random_state : int
        Seed of the estimator.

    Returns
    -------
    dict
        ``clean`` and ``disturbed``: ``accuracy`` (steady windows called `terrain`),
        ``called_new`` (steady windows called "new" or a created class) and ``n_windows``.
    """
    from terrainest.estimator import TerrainEstimator

    known = _known(train, unknown)
    if terrain not in known:
        raise ValueError(f"terrain {terrain!r} must be one of the known terrains {known}")
    recs = [r for k in known for r in train[k]]
    est = TerrainEstimator(random_state=random_state).fit({"whisker": recs})
    return {"terrain": terrain, "settle_s": SETTLE_S,
            "clean": _steady_share(est, clean, terrain),
            "disturbed": _steady_share(est, disturbed, terrain)}
