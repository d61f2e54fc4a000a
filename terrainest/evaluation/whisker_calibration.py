"""Calibration protocol of the whisker rig against seed B's supervised baseline.

Seed B (Sec. II-B, V-B) classifies 1.5 s windows (150 samples at 100 Hz) of the three Hall
channels by the eigen-decomposition of their covariance (eqs. 1-3: ``C_D = R_vec R_val R_vec^T``,
features ``[R_vec, R_val]``: 9 eigenvector entries and 3 eigenvalues) and logistic regression,
and reports 86.2 % over six terrains at 0.2 m/s (ten random 70/30 splits, Fig. 8b), with
carpet confused with the flat floor. This protocol simulates the six terrains with
`WhiskerRig`, runs that pipeline, and reports

- the mean accuracy and confusion matrix over ten random stratified 70/30 splits of the
  windows of one set of simulation seeds (the seed's protocol), and
- the accuracy and confusion matrix when training on every window of seed ``s`` and testing on
  the windows of an independent seed ``s + 1`` (new profiles, jitter and noise), which rules
  out window-to-window leakage from overlapping ground.

The variability that makes the problem non-trivial is physical, from the rig: random profiles
(roughness, cobble and joint jitter), terrain heterogeneity patches, speed jitter, sensor noise
and ADC quantisation. The rig's defaults are the calibrated values.

Run: ``python -m terrainest.evaluation.whisker_calibration --seed 0 [--quick] [--json]`` or
``terrainest evaluate --protocol whisker-calibration --seed 0``. The results with the rig's
defaults (scores, main confusions, run time) are in ``docs/protocols.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any, Sequence

import numpy as np

from terrainest._rng import as_generator
from terrainest.physics.terrain import SEED_B_TERRAINS
from terrainest.physics.whisker import WhiskerRig

__all__ = ["run", "main"]

WINDOW = 150  # samples: 1.5 s at 100 Hz (seed B)


def _eigen_features(X: np.ndarray) -> np.ndarray:
    """Seed B eqs. 1-3 for panels X (n_windows, 3, length) -> features (n_windows, 12).

    Eigenvalues in descending order; each eigenvector (a column of R_vec) signed so that its
    entry of largest magnitude is positive. Features: the 9 entries of R_vec (row-major, columns
    in eigenvalue order) then the 3 eigenvalues.
    """
    Xc = X - X.mean(axis=2, keepdims=True)
    cov = np.einsum("wct,wdt->wcd", Xc, Xc) / (X.shape[2] - 1)
    vals, vecs = np.linalg.eigh(cov)
    vals, vecs = vals[:, ::-1], vecs[:, :, ::-1]
    big = np.argmax(np.abs(vecs), axis=1)
    signs = np.sign(np.take_along_axis(vecs, big[:, None, :], axis=1))
    signs[signs == 0] = 1.0
    vecs = vecs * signs
    return np.concatenate([vecs.reshape(len(X), -1), vals], axis=1)


def _dataset(rig: WhiskerRig, terrains: Sequence[str], seconds: float, runs: int,
             rng: np.random.Generator, bar: Any = None) -> tuple[np.ndarray, np.ndarray]:
    feats, labels = [], []
    streams = rng.spawn(len(terrains))
    for terrain, stream in zip(terrains, streams):
        for child in stream.spawn(runs):
            rec = rig.simulate(terrain, duration=seconds / runs, random_state=child)
            X, y = rec.windows(WINDOW)
            feats.append(_eigen_features(X))
            labels.append(y)
            if bar is not None:
                bar.update(1)
    return np.concatenate(feats), np.concatenate(labels)


def _pipeline():
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    return make_pipeline(StandardScaler(), LogisticRegression(max_iter=5000))


def _confusion(y_true, y_pred, classes) -> np.ndarray:
    from sklearn.metrics import confusion_matrix

    cm = confusion_matrix(y_true, y_pred, labels=list(classes)).astype(float)
    return cm / np.maximum(cm.sum(axis=1, keepdims=True), 1.0)


def _check_run_args(seed: Any, seconds: Any, runs: Any, splits: Any) -> float:
    """`seconds` as a float; a clear error for a bad seed, count of drives or splits, or drives
    shorter than three windows."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if not (isinstance(runs, int) and runs >= 1):
        raise ValueError(f"runs must be a positive integer, got {runs!r}")
    if not (isinstance(splits, int) and splits >= 1):
        raise ValueError(f"splits must be a positive integer, got {splits!r}")
    seconds = float(seconds)
    if not (np.isfinite(seconds) and seconds / runs >= 3 * WINDOW / 100.0):
        raise ValueError(f"seconds must give every drive at least {3 * WINDOW / 100.0} s, got {seconds}")
    return seconds


def _two_seeds(rig: WhiskerRig, terrains: Sequence[str], seconds: float, runs: int, seed: int,
               progress: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Features and labels of every window of seed `seed` and of seed ``seed + 1``."""
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=2 * len(terrains) * runs, desc="whisker drives", unit="drive")
    try:
        Xa, ya = _dataset(rig, terrains, seconds, runs, as_generator(int(seed)), bar)
        Xb, yb = _dataset(rig, terrains, seconds, runs, as_generator(int(seed) + 1), bar)
    finally:
        if bar is not None:
            bar.close()
    return Xa, ya, Xb, yb


def _random_splits(X: np.ndarray, y: np.ndarray, classes: list[str], splits: int,
                   seed: int) -> tuple[list[float], list[np.ndarray]]:
    """Accuracy and row-normalised confusion matrix of the pipeline on each of `splits`
    stratified 70/30 splits of the windows (splits seeded by `seed`)."""
    from sklearn.model_selection import StratifiedShuffleSplit

    accs, cms = [], []
    splitter = StratifiedShuffleSplit(n_splits=splits, test_size=0.3, random_state=int(seed))
    for train, test in splitter.split(X, y):
        model = _pipeline().fit(X[train], y[train])
        pred = model.predict(X[test])
        accs.append(float(np.mean(pred == y[test])))
        cms.append(_confusion(y[test], pred, classes))
    return accs, cms


def run(*, seed: int = 0, seconds: float = 600.0, runs: int = 10, speed: float = 0.2,
        splits: int = 10, terrains: Sequence[str] = SEED_B_TERRAINS,
        rig_kwargs: dict[str, Any] | None = None, quick: bool = False,
        progress: bool = False) -> dict[str, Any]:
    """Run the calibration protocol.

    Parameters
    ----------
    seed : int
        Training seed; the across-seed test uses ``seed + 1``.
    seconds : float
        Simulated seconds per terrain and seed (seed B recorded 600 s), in `runs` drives.
    runs : int
        Separate drives per terrain (each with its own profile and jitter).
    speed : float
        Robot speed in m/s.
    splits : int
        Random stratified 70/30 splits for the within-seed score.
    terrains : sequence of str
        Terrain names (default seed B's six).
    rig_kwargs : dict, optional
        Extra `WhiskerRig` parameters.
    quick : bool
        Short run (120 s per terrain in 4 drives) instead of `seconds` and `runs`: the same
        scores and confusions from a fifth of the windows, so with a wider spread.
    progress : bool
        Show a progress bar over the drives (tqdm, on stderr).

    Returns
    -------
    dict
        Plain values: ``classes``, ``accuracy_random_split`` (mean) and ``_std``,
        ``confusion_random_split`` (rows: true class, row-normalised), ``accuracy_across_seed``,
        ``confusion_across_seed``, ``n_windows``, ``wall_time_s``, ``real_time_factor``,
        ``command``.
    """
    if quick:
        seconds, runs = 120.0, 4
    seconds = _check_run_args(seed, seconds, runs, splits)
    rig = WhiskerRig(speed=speed, **(rig_kwargs or {}))
    t0 = time.perf_counter()
    Xa, ya, Xb, yb = _two_seeds(rig, terrains, seconds, runs, seed, progress)
    sim_wall = time.perf_counter() - t0
    classes = list(terrains)
    accs, cms = _random_splits(Xa, ya, classes, splits, seed)
    pred_b = _pipeline().fit(Xa, ya).predict(Xb)
    wall = time.perf_counter() - t0
    return {
        "classes": classes,
        "speed": float(speed),
        "seed": int(seed),
        "seconds_per_terrain": seconds,
        "runs": runs,
        "n_windows": int(len(ya)),
        "accuracy_random_split": float(np.mean(accs)),
        "accuracy_random_split_std": float(np.std(accs)),
        "confusion_random_split": np.mean(cms, axis=0).round(4).tolist(),
        "accuracy_across_seed": float(np.mean(pred_b == yb)),
        "confusion_across_seed": _confusion(yb, pred_b, classes).round(4).tolist(),
        "seed_b_reported_accuracy": 0.862,
        "wall_time_s": wall,
        "real_time_factor": 2 * seconds * len(classes) / sim_wall,
        "command": (f"python -m terrainest.evaluation.whisker_calibration --seed {int(seed)} "
                    f"--seconds {seconds:g} --runs {runs} --speed {speed:g}"),
    }


def _format(result: dict[str, Any]) -> str:
    classes = result["classes"]
    lines = [
        f"whisker calibration (seed {result['seed']}, {result['speed']} m/s, "
        f"{result['seconds_per_terrain']:g} s per terrain, {result['n_windows']} windows)",
        f"  random 70/30 splits: {100 * result['accuracy_random_split']:.1f} % "
        f"+- {100 * result['accuracy_random_split_std']:.1f}   (seed B: 86.2 %)",
        f"  train seed {result['seed']}, test seed {result['seed'] + 1}: "
        f"{100 * result['accuracy_across_seed']:.1f} %",
    ]
    for title, key in (("random splits", "confusion_random_split"),
                       ("across seeds", "confusion_across_seed")):
        lines.append(f"  confusion ({title}; rows true, columns predicted, %):")
        lines.append("    " + " " * 12 + "".join(f"{c[:8]:>9s}" for c in classes))
        for c, row in zip(classes, result[key]):
            lines.append(f"    {c:12s}" + "".join(f"{100 * v:9.1f}" for v in row))
    lines.append(f"  wall time {result['wall_time_s']:.1f} s, simulation "
                 f"{result['real_time_factor']:.0f}x real time")
    lines.append(f"  command: {result['command']}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m terrainest.evaluation.whisker_calibration",
        description="Calibrate the whisker rig against seed B's eigen-feature + logistic "
                    "regression baseline (six terrains, 1.5 s windows).")
    parser.add_argument("--seed", type=int, default=0, help="training seed (test: seed + 1)")
    parser.add_argument("--seconds", type=float, default=600.0, help="simulated s per terrain and seed")
    parser.add_argument("--runs", type=int, default=10, help="separate drives per terrain")
    parser.add_argument("--speed", type=float, default=0.2, help="robot speed in m/s")
    parser.add_argument("--quick", action="store_true", help="120 s per terrain in 4 drives")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args(argv)
    try:
        result = run(seed=args.seed, seconds=args.seconds, runs=args.runs, speed=args.speed,
                     quick=args.quick, progress=not args.json)
    except ValueError as exc:
        parser.error(str(exc))
    print(json.dumps(result, indent=2) if args.json else _format(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
