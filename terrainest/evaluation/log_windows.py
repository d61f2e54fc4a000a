"""Single-window scores of candidate measurement models on a folder of labelled logs.

Before a measurement model goes into the filter, one wants to know how well it scores single
windows of runs it has not seen. `window_scores` fits each candidate on the training runs of the
``logs`` protocol's splits (`terrainest.evaluation.logs.split_runs`, the same splits for the same
seed) and scores the windows of the test runs: accuracy and log loss per sensor. The windows are
the estimator's (`terrainest.training.training_windows`, at most `max_per_class` training windows
per terrain, as `TerrainEstimator(max_per_class=500)` keeps). What these numbers do not show is
whether a model's errors persist along a run, which is what the filter cannot undo: the
``logs`` protocol measures that.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Mapping

import numpy as np

from terrainest._rng import as_generator

__all__ = ["window_scores"]


def _score(make: Callable[[], Any], X: np.ndarray, y: np.ndarray, Xt: np.ndarray,
           yt: np.ndarray) -> dict[str, float]:
    """Fit a fresh model on (X, y); its accuracy and log loss on the windows of (Xt, yt) it can
    score, and its fit time (s)."""
    from sklearn.metrics import log_loss

    t0 = time.perf_counter()
    model = make().fit(X, y)
    fit_s = time.perf_counter() - t0
    P = np.asarray(model.predict_proba(Xt), dtype=float)
    classes = np.asarray(model.classes_)
    ok = ~np.isnan(P).any(axis=1) & np.isin(yt, classes)
    return {"accuracy": float(np.mean(classes[np.argmax(P[ok], axis=1)] == yt[ok])),
            "log_loss": float(log_loss(yt[ok], np.clip(P[ok], 1e-12, 1.0), labels=classes)),
            "fit_s": fit_s}


def window_scores(data: Any, models: Mapping[str, Callable[[], Any]], *, config: Any = None,
                  seed: int = 0, splits: int = 10, train_fraction: float = 0.7,
                  window: float = 1.5, hop: float | None = None,
                  max_per_class: int = 500) -> dict[str, Any]:
    """Accuracy and log loss of each candidate model on the test runs' single windows.

    Parameters
    ----------
    data : path
        A folder of labelled logs (`terrainest.load_log_folder`).
    models : mapping of str -> callable
        Candidate name -> a function returning a fresh unfitted model with ``fit`` and
        ``predict_proba`` (e.g. ``SpectralFeatureClassifier``).
    config : path or mapping, optional
        The folder's configuration.
    seed : int
        Seed of the splits (the ``logs`` protocol's splits for the same seed).
    splits : int
        Number of random 70/30 splits by run.
    window, hop : float
        Window length and hop in s (default hop: half the window).
    max_per_class : int
        Training windows kept per terrain (a seeded subsample).

    Returns
    -------
    dict
        ``sensor -> model -> {"accuracy", "log_loss", "fit_s"}``, each ``{"mean", "std",
        "per_split"}``; windows a model cannot score (NaN rows) are left out of its figures.
    """
    from terrainest.evaluation.logs import _folder, _summary, split_runs
    from terrainest.training import balanced, training_windows

    if not models:
        raise ValueError("models is empty: give at least one name -> model factory")
    if isinstance(splits, bool) or not isinstance(splits, int) or splits < 1:
        raise ValueError(f"splits must be a positive integer, got {splits!r}")
    hop = window / 2 if hop is None else hop
    folder = _folder(data, config)
    terrains = [r.terrain for r in folder.runs]
    rng = as_generator(seed)
    figures: dict[str, dict[str, dict[str, list[float]]]] = {}
    for _ in range(splits):
        train, test = split_runs(terrains, train_fraction, rng)
        sub_seed = int(rng.integers(2**31))  # as the logs protocol draws its estimator's seed
        train_recs = folder.recordings([folder.runs[i] for i in train])
        test_recs = folder.recordings([folder.runs[i] for i in test])
        for sensor, recs in train_recs.items():
            if sensor not in test_recs:
                continue
            X, y, keys = training_windows(recs, window, hop)
            X, y, _ = balanced(X, y, keys[:, 0], max_per_class, as_generator(sub_seed))
            Xt, yt, _ = training_windows(test_recs[sensor], window, hop)
            for name, make in models.items():
                row = figures.setdefault(sensor, {}).setdefault(
                    name, {"accuracy": [], "log_loss": [], "fit_s": []})
                for key, value in _score(make, X, y, Xt, yt).items():
                    row[key].append(value)
    return {s: {m: {k: _summary(v) for k, v in row.items()} for m, row in per.items()}
            for s, per in figures.items()}
