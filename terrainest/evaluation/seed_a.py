"""Protocol ``seed-a``: seed A's study on simulated AMOS II leg data.

Six terrains (floor, sand, foams A-D), tetrapod gait. Training and test recordings come from
different simulation seeds. Three techniques classify windows of the foot contact force
(`foot_force`, the haptic feedback of seed A): the reservoir network (`EchoStateClassifier`
with its defaults: seed A's Table 1 reservoir trained by RLS, one output per terrain, no
forgetting; the seed's own network, a single output neuron and forgetting 0.99, is reported
too as ``reservoir_level``, and the one-hot readout with forgetting 0.99 as
``reservoir_forgetting_0.99``), the standard-deviation technique (`StdDevClassifier`) and the metrology technique
(`MetrologyClassifier`). Reported: the confusion matrices in the
layout of seed A Table 2 (rows: actual, columns: Floor, Foam C, Sand, Foam B, Foam A, Foam D,
unknown; percent), on windows of 3 s (about three tetrapod gait cycles; seed A does not state
its window), per-terrain accuracy (seed A Fig. 7), and two missing-feedback experiments:
``inject_faults(dropout=0.1)`` on the test data (the issue's criterion: at most 10 points
lost), and seed A Fig. 4 (the feedback removed for a stretch in the middle of a floor
recording; the network keeps classifying).

Rerun: ``terrainest evaluate --protocol seed-a --seed 0 --json``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from terrainest._rng import as_generator

__all__ = ["run", "compare", "TABLE2_ORDER", "confusion_percent"]

#: Row and column order of seed A Table 2.
TABLE2_ORDER = ("floor", "foam_c", "sand", "foam_b", "foam_a", "foam_d")


def confusion_percent(y_true: np.ndarray, y_pred: np.ndarray, rows: tuple[str, ...],
                      cols: tuple[str, ...]) -> list[list[float]]:
    """Row-normalised confusion matrix in percent (rows: actual, columns: predicted)."""
    out = []
    for r in rows:
        sel = y_true == r
        n = max(int(sel.sum()), 1)
        out.append([round(100.0 * float(np.sum(y_pred[sel] == c)) / n, 1) for c in cols])
    return out


def _panel(recs: list, window: int) -> tuple[np.ndarray, np.ndarray]:
    Xs, ys = [], []
    for rec in recs:
        X, y = rec.select(["foot_force"]).windows(window)
        Xs.append(X)
        ys.append(y)
    return np.concatenate(Xs), np.concatenate(ys)


def _window_samples(train: list, test: list, window_s: Any) -> int:
    """The window of `window_s` seconds in samples; a ValueError unless it fits in every
    recording."""
    fs = train[0].sample_rate
    shortest = min(r.n_samples for r in list(train) + list(test)) / fs
    if not (isinstance(window_s, (int, float)) and 0 < window_s <= shortest):
        raise ValueError(f"window must be a length in s in (0, {shortest:g}] (the shortest "
                         f"recording), got {window_s!r}")
    return int(round(window_s * fs))


def compare(train: list, test: list, *, window_s: float = 3.0, dropout: float = 0.1,
            n_reservoirs: int = 5, random_state: Any = 0) -> dict[str, Any]:
    """Seed A's three techniques on given leg recordings (one terrain per recording).

    The reservoir network's result depends on its random reservoir, so `n_reservoirs`
    networks with independent reservoirs are trained and their results averaged (per-terrain
    spread in ``per_terrain_std``).

    Returns the confusion matrices (Table 2 layout), per-terrain accuracies (Fig. 7), the cost
    of ``inject_faults(dropout=dropout)`` and the missing-feedback stretch (Fig. 4).
    """
    from terrainest.models.baselines import MetrologyClassifier, StdDevClassifier
    from terrainest.models.esn import EchoStateClassifier
    from terrainest.physics.sensors import inject_faults

    rng = as_generator(random_state)
    present = {str(r.labels[0]) for r in train}
    terrains = tuple(t for t in TABLE2_ORDER if t in present)
    fs = train[0].sample_rate
    window = _window_samples(train, test, window_s)
    Xtr, ytr = _panel(train, window)
    Xte, yte = _panel(test, window)
    if not (isinstance(n_reservoirs, int) and n_reservoirs >= 1):
        raise ValueError(f"n_reservoirs must be a positive integer, got {n_reservoirs!r}")
    esn_seeds = [int(v) for v in rng.integers(2**31, size=n_reservoirs)]
    models = {
        "reservoir": [EchoStateClassifier(random_state=k) for k in esn_seeds],
        "reservoir_level": [EchoStateClassifier(readout="level", forgetting=0.99, random_state=k)
                            for k in esn_seeds],
        "reservoir_forgetting_0.99": [EchoStateClassifier(forgetting=0.99, random_state=k)
                                      for k in esn_seeds],
        "sd": [StdDevClassifier()],
        "metrology": [MetrologyClassifier()],
    }
    cols = terrains + ("unknown",)
    out: dict[str, Any] = {"terrains": list(terrains), "columns": list(cols)}
    faulty = [inject_faults(r, dropout=dropout, random_state=int(rng.integers(2**31))) for r in test]
    Xf, yf = _panel(faulty, window)
    for name, group in models.items():
        conf, per, unk, drop = [], [], [], []
        for model in group:
            model.fit(Xtr, ytr)
            pred = np.asarray(model.predict(Xte)).astype(str)
            conf.append(confusion_percent(yte, pred, terrains, cols))
            per.append([float(np.mean(pred[yte == t] == t)) for t in terrains])
            unk.append(float(np.mean(pred == "unknown")))
            pf = np.asarray(model.predict(Xf)).astype(str)
            drop.append(float(np.mean([np.mean(pf[yf == t] == t) for t in terrains])))
        per_mean = np.mean(per, axis=0)
        res = {"confusion_percent": np.round(np.mean(conf, axis=0), 1).tolist(),
               "per_terrain_accuracy": dict(zip(terrains, per_mean.tolist())),
               "per_terrain_std": dict(zip(terrains, np.std(per, axis=0).tolist())),
               "mean_accuracy": float(per_mean.mean()),
               "min_terrain_accuracy": float(per_mean.min()),
               "unknown_rate": float(np.mean(unk)), "models": len(group)}
        res["dropout_mean_accuracy"] = float(np.mean(drop))
        res["dropout_cost_points"] = 100.0 * (res["mean_accuracy"] - res["dropout_mean_accuracy"])
        out[name] = res
    models = {k: v[0] for k, v in models.items()}
    # Seed A Fig. 4: feedback removed for a stretch of a floor recording.
    floor = next((r for r in test if r.labels[0] == "floor"), test[0])
    sig = floor.signals.copy()
    k = floor.channels.index("foot_force")
    a, b = int(0.4 * floor.n_samples), min(floor.n_samples, int(0.4 * floor.n_samples + 3 * window))
    sig[a:b, k] = np.nan
    gap = floor.replace(signals=sig).select(["foot_force"])
    Xg, yg = gap.windows(window)
    in_gap = np.isnan(Xg).any(axis=(1, 2))
    # one network runs through the whole stream, as on the robot (seed A Fig. 4)
    pred_gap, _ = models["reservoir"].classify_stream(gap.signals, window)
    pred_gap = np.asarray(pred_gap).astype(str)
    truth = str(floor.labels[0])
    out["missing_feedback"] = {
        "terrain": truth, "gap_s": (b - a) / fs, "windows_in_gap": int(in_gap.sum()),
        "accuracy_in_gap": float(np.mean(pred_gap[in_gap] == truth)) if in_gap.any() else None,
        "accuracy_outside_gap": float(np.mean(pred_gap[~in_gap] == truth)),
    }
    out["windows"] = {"train": int(len(ytr)), "test": int(len(yte)), "window_s": window_s}
    return out


def run(*, seed: int = 0, quick: bool = False, train_seconds: float | None = None,
        test_seconds: float | None = None, window_s: float = 3.0, dropout: float = 0.1,
        progress: bool = False) -> dict[str, Any]:
    """Seed A's comparison on simulated data (training and test seeds differ).

    Parameters
    ----------
    seed : int
        Training recordings use seed ``2000 + seed``, test recordings ``3000 + seed``; the
        reservoirs and the faults are drawn from `seed`.
    quick : bool
        60 s of training and 30 s of test per terrain (unless given) instead of 240 s and
        100 s: the same three techniques and experiments on fewer windows.
    train_seconds, test_seconds : float, optional
        Simulated seconds per terrain for training and for testing.
    window_s : float
        Window length in s.
    dropout : float
        Fraction of test samples lost in the missing-feedback experiment.
    progress : bool
        Progress bars while the recordings are simulated.

    Returns
    -------
    dict
        `compare`'s result and ``setup``.
    """
    from terrainest.evaluation.common import check_train_seconds, training_recordings

    train_seconds = check_train_seconds(train_seconds) or (60.0 if quick else 240.0)
    test_seconds = test_seconds or (30.0 if quick else 100.0)
    train = training_recordings(TABLE2_ORDER, seconds=train_seconds, seeds=(2000 + seed,),
                                sensors=("leg",), progress=progress)["leg"]
    test = training_recordings(TABLE2_ORDER, seconds=test_seconds, seeds=(3000 + seed,),
                               sensors=("leg",), progress=progress)["leg"]
    out = compare(train, test, window_s=window_s, dropout=dropout, random_state=seed)
    out["setup"] = {"train_seconds": train_seconds, "test_seconds": test_seconds,
                    "window_s": window_s, "dropout": dropout, "seed": seed}
    return out
