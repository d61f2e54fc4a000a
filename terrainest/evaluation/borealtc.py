"""Protocol ``borealtc``: the terrain filter on real recordings (BorealTC, Husky A200).

Two sensors: the IMU (angular rates and accelerations, 100 Hz) and the proprioceptive motor
log (left/right motor currents and wheel speeds, resampled to 100 Hz). Runs (one terrain each)
are split 70/30 at random, ten times by default; for each split one estimator over both sensors
is fitted on the training runs, with `SpectralFeatureClassifier` measurement models, and run
over every test run three times: on the IMU log alone, on the motor log alone (each sensor
then filtered with its own weight, `TerrainEstimator.solo_weights_`, as when the other sensor
fails) and on both fused. Reported per setup: the per-window accuracy of the single-window
classifier and of the filter (all windows, including the first ones of each run while the
belief settles), mean and spread over the splits.

Rerun: ``terrainest evaluate --protocol borealtc --data DIR --seed 0 --json`` (``--quick``:
the first two splits). Results and run times: ``docs/protocols.md``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from terrainest._rng import as_generator
from terrainest.belief import estimates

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


def _first_runs(runs: list, runs_per_class: int | None) -> list:
    """The first `runs_per_class` runs of every class, in their order (all runs for None)."""
    if runs_per_class is None:
        return runs
    kept: dict[str, int] = {}
    subset = []
    for r in runs:
        if kept.get(r.terrain, 0) < runs_per_class:
            subset.append(r)
            kept[r.terrain] = kept.get(r.terrain, 0) + 1
    return subset


def _scores(est: Any, test: list, setups: dict[str, tuple[str, ...]]) -> dict[str, tuple[float, float]]:
    """Per setup (name -> sensors), the filtered accuracy and single-window accuracy of the
    fitted estimator over the test runs, pooled over windows; each run's windows are measured
    once for all setups (`TerrainEstimator.run_subsets`). The single-window call is the most
    probable class of the sensors' per-window posteriors fused with the estimator's fusion
    weights (a sensor alone: its solo weight)."""
    filtered = {name: [] for name in setups}
    single = {name: [] for name in setups}
    for r in test:
        traces = est.run_subsets({s: getattr(r, s) for s in setups["fused"]},
                                 list(setups.values()))
        for name, sensors in setups.items():
            trace = traces[sensors]
            weights = est.fusion_weights_ if len(sensors) > 1 else est.solo_weights_
            filtered[name].append(trace.correct())
            fused_single = sum(np.nan_to_num(np.log(np.clip(trace.sensor_probs[s], 1e-12, 1)))
                               * weights[s] for s in sensors)
            single[name].append(estimates(trace.hypotheses, fused_single) == trace.truth)
    return {name: (float(np.concatenate(filtered[name]).mean()),
                   float(np.concatenate(single[name]).mean())) for name in setups}


def _summary(values: list[float]) -> dict[str, Any]:
    vals = np.array(values)
    return {"mean": float(vals.mean()), "std": float(vals.std()), "per_split": vals.round(4).tolist()}


def run(*, data: Any = None, seed: int = 0, splits: int | None = None, window: float = 3.0,
        expected_duration: float = 300.0, train_fraction: float = 0.7,
        runs_per_class: int | None = None, quick: bool = False,
        progress: bool = False) -> dict[str, Any]:
    """Evaluate single-sensor and fused filtering on BorealTC.

    Parameters
    ----------
    data : path, optional
        The BorealTC folder (default: ``../shared/data/borealtc`` or ``$TERRAINEST_BOREALTC``).
    seed : int
        Seed of the splits and the estimators.
    splits : int, optional
        Random train/test splits of the runs (default 10, quick 2).
    window : float
        Window length in s (windows overlap by half).
    expected_duration : float
        The filter's expected time on one terrain (s); BorealTC runs are single-terrain.
    train_fraction : float
        Fraction of runs used for training in every split.
    runs_per_class : int, optional
        Use only the first runs of every class (for quick checks); default all.
    quick : bool
        Fewer splits (2 unless `splits` is given) of all the runs: the first splits of the full
        protocol (the same seed draws them in the same order), so the same comparison of the
        three setups with a wider spread of the mean.
    progress : bool
        A progress bar over the splits (tqdm).

    Returns
    -------
    dict
        ``{"imu": {...}, "pro": {...}, "fused": {...}}`` with ``filtered_accuracy`` and
        ``window_accuracy`` (mean, std, per split), the fusion weights learned (a sensor
        alone: its solo weight), and the setup.
    """
    from terrainest.borealtc import load_borealtc

    splits = (2 if quick else 10) if splits is None else splits
    if not (isinstance(splits, int) and splits >= 1):
        raise ValueError(f"splits must be a positive integer, got {splits!r}")
    if not (0 < train_fraction < 1):
        raise ValueError(f"train_fraction must be in (0, 1), got {train_fraction!r}")
    runs = _first_runs(load_borealtc(data), runs_per_class)
    rng = as_generator(seed)
    setups = {"imu": ("imu",), "pro": ("pro",), "fused": ("imu", "pro")}
    out: dict[str, Any] = {name: {"filtered_accuracy": [], "window_accuracy": [], "fusion_weights": []}
                           for name in setups}
    iterator = range(splits)
    if progress:
        from tqdm.auto import tqdm

        iterator = tqdm(iterator, desc="borealtc splits")
    for _ in iterator:
        order = rng.permutation(len(runs))
        n_train = int(round(train_fraction * len(runs)))
        train = [runs[i] for i in order[:n_train]]
        test = [runs[i] for i in order[n_train:]]
        split_seed = int(rng.integers(2**31))
        est = make_estimator(setups["fused"], window=window, expected_duration=expected_duration,
                             random_state=split_seed)
        est.fit({s: [getattr(r, s) for r in train] for s in setups["fused"]})
        scores = _scores(est, test, setups)
        for name, sensors in setups.items():
            filtered, single = scores[name]
            out[name]["filtered_accuracy"].append(filtered)
            out[name]["window_accuracy"].append(single)
            out[name]["fusion_weights"].append(dict(est.fusion_weights_) if len(sensors) > 1 else
                                               {s: est.solo_weights_[s] for s in sensors})
    for name in setups:
        for key in ("filtered_accuracy", "window_accuracy"):
            out[name][key] = _summary(out[name][key])
    out["setup"] = {"runs": len(runs), "splits": splits, "train_fraction": train_fraction,
                    "window_s": window, "step_s": window / 2,
                    "expected_duration_s": expected_duration, "seed": seed,
                    "classes": sorted({r.terrain for r in runs})}
    return out
