"""Protocol ``borealtc``: the terrain filter on real recordings (BorealTC, Husky A200).

Two sensors: the IMU (angular rates and accelerations, 100 Hz) and the proprioceptive motor
log (left/right motor currents and wheel speeds, resampled to 100 Hz). Runs (one terrain each)
are split 70/30 at random, ten times by default; for each split three estimators are fitted on
the training runs (IMU only, motor only, both fused), each with `SpectralFeatureClassifier`
measurement models, and run over every test run. Reported per estimator: the per-window
accuracy of the single-window classifier and of the filter (all windows, including the first
ones of each run while the belief settles), mean and spread over the splits.

Rerun: ``terrainest evaluate --protocol borealtc --data DIR --seed 0 --json``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from terrainest._rng import as_generator

__all__ = ["run", "make_estimator"]


def make_estimator(sensors, *, window: float = 3.0, expected_duration: float = 300.0,
                   random_state: Any = None, **options: Any):
    """The protocol's `TerrainEstimator` over `sensors` (names), each with a
    `SpectralFeatureClassifier`: windows of `window` s overlapping by half, no new-terrain
    hypothesis (BorealTC has no held-out terrain), every training window kept; `options` go
    to the estimator (e.g. ``excise=False``)."""
    from terrainest.estimator import TerrainEstimator
    from terrainest.models.spectral import SpectralFeatureClassifier

    return TerrainEstimator(sensors={s: SpectralFeatureClassifier() for s in sensors},
                            window=window, hop=window / 2, new_terrain=False,
                            expected_duration=expected_duration, auto_label=False,
                            max_per_class=100000, random_state=random_state, **options)


def run(*, data: Any = None, seed: int = 0, splits: int = 10, window: float = 3.0,
        expected_duration: float = 300.0, train_fraction: float = 0.7,
        runs_per_class: int | None = None, progress: bool = False) -> dict[str, Any]:
    """Evaluate single-sensor and fused filtering on BorealTC.

    Parameters
    ----------
    data : path, optional
        The BorealTC folder (default: ``../shared/data/borealtc`` or ``$TERRAINEST_BOREALTC``).
    seed : int
        Seed of the splits and the estimators.
    splits : int
        Random train/test splits of the runs.
    window : float
        Window length in s (windows overlap by half).
    expected_duration : float
        The filter's expected time on one terrain (s); BorealTC runs are single-terrain.
    train_fraction : float
        Fraction of runs used for training in every split.
    runs_per_class : int, optional
        Use only the first runs of every class (for quick checks); default all.

    Returns
    -------
    dict
        ``{"imu": {...}, "pro": {...}, "fused": {...}}`` with ``filtered_accuracy`` and
        ``window_accuracy`` (mean, std, per split), the fusion weights learned, and the setup.
    """
    from terrainest.borealtc import load_borealtc

    if not (isinstance(splits, int) and splits >= 1):
        raise ValueError(f"splits must be a positive integer, got {splits!r}")
    if not (0 < train_fraction < 1):
        raise ValueError(f"train_fraction must be in (0, 1), got {train_fraction!r}")
    runs = load_borealtc(data)
    if runs_per_class is not None:
        kept: dict[str, int] = {}
        subset = []
        for r in runs:
            if kept.get(r.terrain, 0) < runs_per_class:
                subset.append(r)
                kept[r.terrain] = kept.get(r.terrain, 0) + 1
        runs = subset
    rng = as_generator(seed)
    setups = {"imu": ("imu",), "pro": ("pro",), "fused": ("imu", "pro")}
    out: dict[str, Any] = {name: {"filtered_accuracy": [], "window_accuracy": [], "fusion_weights": []}
                           for name in setups}
    iterator = range(splits)
    if progress:
        from tqdm.auto import tqdm

        iterator = tqdm(iterator, desc="borealtc splits")
    for split in iterator:
        order = rng.permutation(len(runs))
        n_train = int(round(train_fraction * len(runs)))
        train = [runs[i] for i in order[:n_train]]
        test = [runs[i] for i in order[n_train:]]
        split_seed = int(rng.integers(2**31))
        for name, sensors in setups.items():
            est = make_estimator(sensors, window=window, expected_duration=expected_duration,
                                 random_state=split_seed)
            est.fit({s: [getattr(r, s) for r in train] for s in sensors})
            filtered, single = [], []
            for r in test:
                trace = est.run({s: getattr(r, s) for s in sensors})
                filtered.append(trace.correct())
                fused_single = sum(np.nan_to_num(np.log(np.clip(trace.sensor_probs[s], 1e-12, 1)))
                                   * est.fusion_weights_[s] for s in sensors)
                single.append(np.array(trace.hypotheses)[np.argmax(fused_single, axis=1)] == trace.truth)
            out[name]["filtered_accuracy"].append(float(np.concatenate(filtered).mean()))
            out[name]["window_accuracy"].append(float(np.concatenate(single).mean()))
            out[name]["fusion_weights"].append(dict(est.fusion_weights_))
    for name in setups:
        for key in ("filtered_accuracy", "window_accuracy"):
            vals = np.array(out[name][key])
            out[name][key] = {"mean": float(vals.mean()), "std": float(vals.std()),
                              "per_split": vals.round(4).tolist()}
    out["setup"] = {"runs": len(runs), "splits": splits, "train_fraction": train_fraction,
                    "window_s": window, "step_s": window / 2,
                    "expected_duration_s": expected_duration, "seed": seed,
                    "classes": sorted({r.terrain for r in runs})}
    return out
