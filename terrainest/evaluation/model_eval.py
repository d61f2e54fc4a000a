"""Protocol ``model``: a saved `TerrainEstimator` on dataset folders made by `terrainest dataset`.

Every recording of every dataset is filtered by the estimator with the sensor of its rig alone
(datasets of different rigs are not time-aligned); reported per sensor and terrain: the
filtered accuracy after ``settle`` seconds, and the rate of windows called "new" (terrains the
model was not trained on count as correct when called new).

Rerun: ``terrainest evaluate --protocol model --model FILE --data DIR [--data DIR ...]``
(``--quick``: the first recording of every terrain only).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

__all__ = ["run"]


def run(*, model: Any, data: Sequence[Any], seed: int = 0, settle: float = 3.0,
        quick: bool = False, progress: bool = False) -> dict[str, Any]:
    """Evaluate a fitted estimator (or a path to a saved one) on dataset folders.

    Parameters
    ----------
    model : TerrainEstimator or path
        A fitted estimator, or a file from `terrainest.save_model` (``terrainest train``).
    data : path or sequence of paths
        Dataset folders (``terrainest dataset``); each is filtered with the sensor of its rig.
    seed : int
        Reported with the result (the protocol draws nothing at random).
    settle : float
        Seconds after the start of every recording (and after every switch) not scored.
    quick : bool
        Score only the first recording of every terrain in every dataset: the same
        per-terrain figures from fewer windows.
    progress : bool
        Accepted for the command line; this protocol prints nothing.

    Returns
    -------
    dict
        ``classes``, ``sensors`` -> rig -> terrain -> ``filtered_accuracy``, ``called_new``,
        ``known``; ``<rig>_mean_accuracy`` over the known terrains; ``seed``, ``quick``.
    """
    import json
    from pathlib import Path

    from terrainest.datasets import load_dataset
    from terrainest.estimator import TerrainEstimator
    from terrainest.persistence import load_model

    est = load_model(model) if not isinstance(model, TerrainEstimator) else model
    if not isinstance(est, TerrainEstimator):
        raise ValueError(f"{model} holds a {type(est).__name__}, not a TerrainEstimator")
    if isinstance(data, (str, Path)):
        data = [data]
    known = list(est.classes_)
    out: dict[str, Any] = {"classes": known, "sensors": {}}
    for folder in data:
        rig = json.loads((Path(folder) / "manifest.json").read_text())["config"]["rig"]
        if rig not in est.sensor_names_:
            raise ValueError(f"dataset {folder} is of rig {rig!r}; the model knows sensors "
                             f"{list(est.sensor_names_)}")
        per: dict[str, list[np.ndarray]] = {}
        new_rate: dict[str, list[np.ndarray]] = {}
        for terrain, recs in load_dataset(folder).items():
            for rec in (recs[:1] if quick else recs):
                trace = est.run({rig: rec})
                steady = trace.time_since_switch() >= settle
                per.setdefault(terrain, []).append(trace.correct(known=known)[steady])
                new_rate.setdefault(terrain, []).append((trace.map == "new")[steady])
        res = {t: {"filtered_accuracy": float(np.concatenate(v).mean()),
                   "called_new": float(np.concatenate(new_rate[t]).mean()),
                   "known": t in known} for t, v in per.items()}
        out["sensors"].setdefault(rig, {}).update(res)
    for rig, res in out["sensors"].items():
        known_acc = [v["filtered_accuracy"] for t, v in res.items() if v["known"]]
        out[f"{rig}_mean_accuracy"] = float(np.mean(known_acc)) if known_acc else None
    out["seed"] = seed
    if quick:
        out["quick"] = True
    return out
