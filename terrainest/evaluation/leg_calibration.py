"""Calibration protocol of the hexapod leg's variability (seed A's six terrains).

The rig's variability (gait jitter, terrain heterogeneity from step to step, sensor noise, the
side support of a sunken foot) is calibrated so that seed A's terrains are neither trivially
separable nor indistinguishable from the foot force alone. Two yardsticks, both on windows of
``foot_force`` (2 s by default), trained on recordings from some simulation seeds and tested
on recordings from other seeds:

1. Seed A's standard-deviation baseline (its eqs. 7-8): per terrain, the mean of the training
   windows' mean forces plus or minus their standard deviation; a test window is terrain k if
   its mean force lies in exactly one terrain's interval, else "unknown". Seed A's pattern:
   the floor is easy, foams B and C (similar means) end up unknown or confused.
2. A simple statistics-plus-logistic-regression classifier: per-window mean, standard
   deviation, minimum, maximum and the 10/25/50/75/90 % percentiles, standardised, into a
   multinomial logistic regression. Target: 60 % to 97 % test accuracy.

Run ``python -m terrainest.evaluation.leg_calibration --seed 0 [--quick] [--json]``,
``terrainest evaluate --protocol leg-calibration --seed 0`` or call `run`. Results with the
rig's defaults and run times: ``docs/protocols.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any, Mapping, Sequence

import numpy as np

from terrainest.physics.leg import HexapodLeg
from terrainest.physics.terrain import SEED_A_TERRAINS

__all__ = ["run", "window_features", "main", "FEATURE_NAMES"]

FEATURE_NAMES = ("mean", "std", "min", "max", "p10", "p25", "p50", "p75", "p90")
UNKNOWN = "unknown"


def window_features(windows: np.ndarray) -> np.ndarray:
    """Statistics of force windows: (n_windows, length) -> (n_windows, 9); see FEATURE_NAMES."""
    w = np.asarray(windows, dtype=float)
    if w.ndim != 2 or w.shape[1] < 2:
        raise ValueError(f"windows must have shape (n_windows, length >= 2), got {w.shape}")
    pct = np.percentile(w, [10, 25, 50, 75, 90], axis=1).T
    return np.column_stack([w.mean(axis=1), w.std(axis=1), w.min(axis=1), w.max(axis=1), pct])


def _sd_baseline_fit(means: np.ndarray, labels: np.ndarray, classes: Sequence[str]) -> dict:
    out = {}
    for c in classes:
        m = means[labels == c]
        out[c] = (float(np.mean(m)), float(np.std(m, ddof=1)))
    return out


def _sd_baseline_predict(model: Mapping[str, tuple[float, float]], means: np.ndarray) -> np.ndarray:
    pred = []
    for m in means:
        hits = [c for c, (mu, sd) in model.items() if abs(m - mu) <= sd]
        pred.append(hits[0] if len(hits) == 1 else UNKNOWN)
    return np.array(pred)


def _confusion(actual: np.ndarray, predicted: np.ndarray, rows: Sequence[str],
               cols: Sequence[str]) -> list[list[float]]:
    """Row-normalised confusion matrix in percent (rows actual, columns predicted)."""
    out = []
    for r in rows:
        sel = predicted[actual == r]
        n = max(len(sel), 1)
        out.append([round(100.0 * float(np.sum(sel == c)) / n, 1) for c in cols])
    return out


def _windows(rec, window: float, step: float | None) -> tuple[np.ndarray, np.ndarray]:
    length = int(round(window * rec.sample_rate))
    hop = None if step is None else int(round(step * rec.sample_rate))
    X, y = rec.select(["foot_force"]).windows(length, step=hop)
    return X[:, 0, :], np.asarray(y)


def run(*, seed: int = 0, duration_train: float = 120.0, duration_test: float = 60.0,
        window: float = 2.0, terrains: Sequence[str] = SEED_A_TERRAINS,
        leg_params: Mapping[str, Any] | None = None, quick: bool = False) -> dict[str, Any]:
    """Simulate, train on some seeds, test on others; return accuracies and confusion matrices.

    Parameters
    ----------
    seed : int
        Base seed; training recordings use seeds ``10000 seed + j``, test recordings
        ``10000 seed + 5000 + j`` (j = terrain index), so train and test never share a seed.
    duration_train, duration_test : float
        Seconds simulated per terrain for training and for testing.
    window : float
        Window length in s (training windows overlap by half, test windows do not).
    terrains : sequence of str
        Terrain names (default: seed A's six).
    leg_params : mapping, optional
        Keyword arguments for `HexapodLeg` (default: the rig's defaults, i.e. the calibration).
    quick : bool
        Half the simulated time (60 s of training and 30 s of testing per terrain) instead of
        `duration_train` and `duration_test`: the same two yardsticks on half the windows.

    Returns
    -------
    dict
        ``logistic_accuracy``, ``logistic_confusion`` (percent, rows actual, columns
        ``classes``), ``sd_accuracy`` (share of test windows assigned their own terrain),
        ``sd_unknown`` (share "unknown"), ``sd_confusion`` (columns ``classes + ["unknown"]``),
        ``sd_intervals`` (terrain -> [mean, sd] of window means in N), ``classes``,
        ``n_train``, ``n_test``, ``leg_params``, ``seconds`` (wall time) and ``command``.
    """
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    if quick:
        duration_train, duration_test = 60.0, 30.0
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    for name, value in (("duration_train", duration_train), ("duration_test", duration_test),
                        ("window", window)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be positive, got {value}")
    if window * 2 > min(duration_train, duration_test):
        raise ValueError("window must be at most half of duration_train and duration_test")
    terrains = list(terrains)
    leg = HexapodLeg(**dict(leg_params or {}))
    start = time.perf_counter()
    train_x, train_y, test_x, test_y = [], [], [], []
    for j, name in enumerate(terrains):
        rec = leg.simulate(name, duration=duration_train, random_state=10000 * int(seed) + j)
        w, y = _windows(rec, window, window / 2)
        train_x.append(w)
        train_y.append(y)
        rec = leg.simulate(name, duration=duration_test, random_state=10000 * int(seed) + 5000 + j)
        w, y = _windows(rec, window, None)
        test_x.append(w)
        test_y.append(y)
    Xtr, ytr = np.concatenate(train_x), np.concatenate(train_y)
    Xte, yte = np.concatenate(test_x), np.concatenate(test_y)
    clf = make_pipeline(StandardScaler(), LogisticRegression(max_iter=2000))
    clf.fit(window_features(Xtr), ytr)
    pred = clf.predict(window_features(Xte))
    sd_model = _sd_baseline_fit(Xtr.mean(axis=1), ytr, terrains)
    sd_pred = _sd_baseline_predict(sd_model, Xte.mean(axis=1))
    return {
        "classes": terrains,
        "logistic_accuracy": round(float(np.mean(pred == yte)), 4),
        "logistic_confusion": _confusion(yte, pred, terrains, terrains),
        "sd_accuracy": round(float(np.mean(sd_pred == yte)), 4),
        "sd_unknown": round(float(np.mean(sd_pred == UNKNOWN)), 4),
        "sd_confusion": _confusion(yte, sd_pred, terrains, terrains + [UNKNOWN]),
        "sd_intervals": {c: [round(m, 3), round(s, 3)] for c, (m, s) in sd_model.items()},
        "n_train": int(len(ytr)), "n_test": int(len(yte)),
        "leg_params": leg.get_params(),
        "seconds": round(time.perf_counter() - start, 2),
        "command": (f"python -m terrainest.evaluation.leg_calibration --seed {int(seed)} "
                    f"--train {duration_train:g} --test {duration_test:g} --window {window:g}"),
    }


def _table(title: str, rows: Sequence[str], cols: Sequence[str], matrix) -> str:
    width = max(len(c) for c in list(cols) + list(rows)) + 1
    lines = [title, " " * width + "".join(f"{c:>{width}}" for c in cols)]
    for r, vals in zip(rows, matrix):
        lines.append(f"{r:<{width}}" + "".join(f"{v:>{width}.0f}" for v in vals))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m terrainest.evaluation.leg_calibration --seed 0 [--json]``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0, help="base simulation seed (default 0)")
    parser.add_argument("--train", type=float, default=120.0,
                        help="s simulated per terrain for training")
    parser.add_argument("--test", type=float, default=60.0,
                        help="s simulated per terrain for testing")
    parser.add_argument("--window", type=float, default=2.0, help="window length in s")
    parser.add_argument("--quick", action="store_true", help="60 s of training, 30 s of test per terrain")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args(argv)
    result = run(seed=args.seed, duration_train=args.train, duration_test=args.test,
                 window=args.window, quick=args.quick)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    cls = result["classes"]
    print(f"logistic regression on window statistics: accuracy {result['logistic_accuracy']:.1%}")
    print(_table("confusion (%; rows actual)", cls, cls, result["logistic_confusion"]))
    print(f"\nseed A's SD baseline: accuracy {result['sd_accuracy']:.1%}, "
          f"unknown {result['sd_unknown']:.1%}")
    print(_table("confusion (%; rows actual)", cls, cls + [UNKNOWN], result["sd_confusion"]))
    print("\nintervals (N): " + ", ".join(f"{c} {m:.2f}+/-{s:.2f}"
                                          for c, (m, s) in result["sd_intervals"].items()))
    print(f"\n{result['n_train']} training and {result['n_test']} test windows, "
          f"{result['seconds']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
