"""What `TerrainEstimator.fit` learns, as functions: observers, training windows, models, fusion.

Fusion weights are tempering exponents per sensor, learnt from out-of-fold predictions (folds of
whole recordings of every terrain that has several, time blocks of a single one:
`terrainest.fusion`) as the exponents that minimise the log loss of the terrain filter's
posterior along random courses spliced from held-out stretches. A per-window loss cannot see
errors that persist along a run (a model that is wrong about a whole run is wrong in every one
of its windows); weighted for single windows such a sensor is over-counted by the filter, which
then locks onto a wrong terrain. The same courses then check the weights: when one sensor alone
is clearly more accurate there than the fusion (recording by recording, beyond their spread:
`terrainest.fusion.clearly_better`), that sensor alone is used.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np
from threadpoolctl import threadpool_limits

from terrainest.alignment import windows_at
from terrainest.filters.disturbance import DisturbanceObserver
from terrainest.filters.hmm import sticky_transition_matrix
from terrainest.filters.likelihood import floor_loglik
from terrainest.fusion import clearly_better, course_indices, filtered_hits, fold_ids, fusion_weights
from terrainest.measurement import MIN_CLASS_SCORES, SensorModel
from terrainest.recording import Recording
from terrainest.reliability import observer_signals

__all__ = ["fit_observers", "training_windows", "balanced", "fit_sensor_model", "learn_fusion",
           "data_warnings", "TrainingDataWarning",
           "refit_front_ends", "shared_classes"]

#: Windows of the held-out courses on which fusion weights are learnt and checked.
COURSE_WINDOWS = 20000

#: Samples of a terrain a recording must hold for that terrain to get its own observer.
MIN_OBSERVER_SAMPLES = 200


def fit_observers(recs: Sequence[Recording]) -> dict[str, DisturbanceObserver]:
    """A disturbance observer per known terrain (what is a bump on the floor is texture on
    cobblestone) and a pooled one (key ``""``) for "new", created classes and terrains whose
    recordings hold a channel constant."""
    def make(signals: list[np.ndarray], ml_fit: bool) -> DisturbanceObserver:
        # the observer's fit solves many tiny Riccati equations: BLAS threads only add overhead
        with threadpool_limits(limits=1):
            return DisturbanceObserver(engine="scalar", max_fit_samples=3000,
                                       ml_fit=ml_fit).fit(observer_signals(signals))

    out = {"": make([r.signals for r in recs], True)}
    by_class: dict[str, list[np.ndarray]] = {}
    for r in recs:
        for name in np.unique(r.labels):
            mask = r.labels == name
            if name != "" and mask.sum() >= MIN_OBSERVER_SAMPLES:
                by_class.setdefault(str(name), []).append(r.signals[mask])
    for name, signals in by_class.items():
        try:
            out[name] = make(signals, False)  # the learned gate does the calibrating
        except ValueError:
            # a channel this terrain's recordings hold constant (a wheel speed driven at one
            # speed) has no dynamics to learn: the pooled observer judges this terrain
            continue
    return out


def training_windows(recs: Sequence[Recording], window: float,
                     hop: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Labelled windows of the recordings.

    Returns
    -------
    X : ndarray, shape (n, n_channels, length)
    y : ndarray of str, shape (n,)
    keys : ndarray of int, shape (n, 2)
        Recording index and start time (ms) of every window.
    """
    Xs, ys, keys = [], [], []
    for i, rec in enumerate(recs):
        starts = np.arange(rec.t[0], rec.t[-1] + 1.0 / rec.sample_rate - window + 1e-9, hop)
        if starts.size == 0:
            continue
        X, y = windows_at(rec, starts, window)
        keep = (y != "") & ~np.isnan(X).all(axis=(1, 2))
        Xs.append(X[keep])
        ys.append(y[keep])
        keys.append(np.stack([np.full(starts.size, i), np.round(starts * 1000)], axis=1)[keep])
    if not Xs or sum(len(y) for y in ys) == 0:
        raise ValueError("the recordings hold no labelled window; are they shorter than the window?")
    return np.concatenate(Xs), np.concatenate(ys).astype(str), np.concatenate(keys).astype(np.int64)


def balanced(X: np.ndarray, y: np.ndarray, groups: np.ndarray, max_per_class: int,
             rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """At most `max_per_class` windows of every class (a seeded subsample, in time order),
    with their labels and recordings (`groups`)."""
    keep = []
    for k in np.unique(y):
        idx = np.flatnonzero(y == k)
        if idx.size > max_per_class:
            idx = np.sort(rng.choice(idx, max_per_class, replace=False))
        keep.append(idx)
    keep = np.concatenate(keep)
    return X[keep], y[keep], groups[keep]


def with_created(train: tuple[np.ndarray, np.ndarray, np.ndarray], Xb: np.ndarray,
                 name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Training windows, labels and recordings `train` with the windows `Xb` of a created class
    `name` appended; all of a created class's windows count as one recording of its own."""
    X, y, groups = train
    old = groups[y == name]
    g = old[0] if old.size else (groups.max() + 1 if groups.size else 0)
    return (np.concatenate([X, Xb]), np.concatenate([y, np.full(len(Xb), name)]),
            np.concatenate([groups, np.full(len(Xb), g, dtype=groups.dtype)]))


class TrainingDataWarning(UserWarning):
    """`TerrainEstimator.fit` was given too little training data for a model it learns."""


def data_warnings(panels: Mapping[str, tuple], *, window: float, hop: float,
                  new_terrain: bool) -> list[str]:
    """What the training windows (sensor -> (X, y, keys)) are too few for, one message each.

    - fewer than `MIN_CLASS_SCORES` windows of a terrain: the novelty model judges that
      terrain's windows by the law pooled over all terrains, and a classifier learns little;
    - one recording of a terrain (with a "new" hypothesis): its novelty law is calibrated
      within that run, and a new run of the terrain, which differs from it more than two
      stretches of one run do, may be called new.
    """
    def seconds(n: int) -> float:
        return window + (n - 1) * hop

    out = []
    for s, (_, y, keys) in panels.items():
        for k in sorted(set(y.tolist())):
            sel = y == k
            n = int(sel.sum())
            if n < MIN_CLASS_SCORES:
                out.append(f"sensor {s!r} has {n} training windows of terrain {k!r} (about "
                           f"{seconds(n):.0f} s); its models need at least {MIN_CLASS_SCORES} "
                           f"(about {seconds(MIN_CLASS_SCORES):.0f} s of labelled recording)")
            if new_terrain and np.unique(keys[sel, 0]).size == 1:
                out.append(f"sensor {s!r} has one recording of terrain {k!r}: the 'new terrain' "
                           f"evidence is calibrated within that run, and a new run of {k!r} may "
                           f"be called new; give two or more recordings per terrain")
    return out


def fit_sensor_model(spec: Any, X: np.ndarray, y: np.ndarray, groups: np.ndarray, *,
                     novelty: bool, look_alike: float | None,
                     rng: np.random.Generator) -> SensorModel:
    """A `SensorModel` around a fresh copy of the unfitted classifier `spec`, fitted on windows
    `X` with labels `y` from recordings `groups` (the novelty law is calibrated across them)."""
    model = SensorModel(spec, novelty=novelty, look_alike=look_alike,
                        random_state=int(rng.integers(2**31)))
    return model.fit(X, y, recordings=groups)


def shared_classes(panels: Mapping[str, tuple]) -> tuple[str, ...]:
    """The terrains every sensor's training windows (sensor -> (X, y, ...)) hold, sorted; a
    ValueError when the sensors disagree or fewer than two terrains are given."""
    classes = None
    for s, (_, y, *_) in panels.items():
        cls = tuple(sorted(set(y.tolist())))
        if classes is not None and cls != classes:
            raise ValueError(f"sensor {s!r} was trained on terrains {cls}, others on "
                             f"{classes}; give every sensor recordings of the same terrains")
        classes = cls
    if classes is None or len(classes) < 2:
        raise ValueError("fit needs labelled recordings of at least two terrains")
    return classes


def refit_front_ends(est: Any, front_ends: Mapping[str, Any], train: Mapping[str, tuple],
                     classes: Sequence[str], rng: np.random.Generator) -> dict[str, Any]:
    """Every sensor's front end with a model refitted on `train` (sensor -> (X, y, groups)), for the
    classes `classes` (known and created): balanced, then fitted, sensor by sensor."""
    specs = est.sensor_specs(est.sensor_names_)
    out = dict(front_ends)
    for s in est.sensor_names_:
        model = fit_sensor_model(specs[s], *balanced(*train[s], est.max_per_class, rng),
                                 novelty=est.new_terrain, look_alike=est.look_alike_of(s), rng=rng)
        out[s] = front_ends[s].with_model(model, classes)
    return out


def _out_of_fold(specs: Mapping[str, Any], panels: Mapping[str, tuple], classes: Sequence[str],
                 n_folds: "int | str", max_per_class: int,
                 rng: np.random.Generator) -> tuple[dict, dict, set]:
    """Every sensor's out-of-fold class log-likelihoods keyed by (recording, start ms); each
    held-out model is fitted as the deployed one is, on at most `max_per_class` windows of
    every class (`balanced`)."""
    oof: dict[str, dict[tuple[int, int], np.ndarray]] = {}
    labels: dict[tuple[int, int], str] = {}
    kinds = set()
    for s, (X, y, keys) in panels.items():
        folds, kind = fold_ids(keys, y, n_folds)
        kinds.add(kind)
        oof[s] = {}
        for f in range(int(folds.max(initial=0)) + 1):
            test = folds == f
            train = ~test
            if not test.any() or len(np.unique(y[train])) != len(classes):
                continue  # this fold lacks a class
            Xt, yt, _ = balanced(X[train], y[train], keys[train, 0], max_per_class, rng)
            model = SensorModel(specs[s], novelty=False,
                                random_state=int(rng.integers(2**31))).fit(Xt, yt)
            ll, _ = model.log_likelihoods(X[test])
            order = [list(model.classes_).index(k) for k in classes]
            for key, row, lab in zip(map(tuple, keys[test]), ll[:, order], y[test]):
                oof[s][key] = row
                labels[key] = lab
    return oof, labels, kinds


def _fixed_weights(given: Mapping[str, float], sensors: Sequence[str]) -> dict[str, float]:
    weights = {s: float(given.get(s, 1.0)) for s in sensors}
    for s, w in weights.items():
        if not (math.isfinite(w) and w >= 0):
            raise ValueError(f"fusion weight of {s!r} must be >= 0, got {w}")
    return weights


def learn_fusion(specs: Mapping[str, Any], panels: Mapping[str, tuple], classes: Sequence[str], *,
                 fusion: "str | Mapping[str, float]", n_folds: "int | str", floor: float,
                 expected_duration: float, hop: float, max_per_class: int,
                 rng: np.random.Generator) -> tuple[dict[str, float], dict[str, float], dict | None]:
    """Fusion weights per sensor and the filter's check of them (see the module docstring).

    Returns
    -------
    weights : dict of str -> float
        The exponent of each sensor's likelihood when the sensors are fused.
    solo : dict of str -> float
        The exponent of each sensor's likelihood when it is the only one with a measurement
        (the other sensors lost, or a run without them): the weight learnt for it alone, which
        differs from its fused weight (a sensor the others make redundant gets 0 there).
    check : dict or None
        ``filtered_accuracy`` of the fused weights and of every sensor alone on the courses,
        the kind of folds (``folds``), the window count (``courses_windows``) and what was kept
        (``chosen``); None when the weights were given or could not be checked.
    """
    sensors = list(panels)
    if isinstance(fusion, Mapping):
        weights = _fixed_weights(fusion, sensors)
        return weights, dict(weights), None
    if fusion != "auto":
        raise ValueError(f"fusion_weights must be 'auto' or a dict, got {fusion!r}")
    oof, labels, kinds = _out_of_fold(specs, panels, classes, n_folds, max_per_class, rng)
    common = set.intersection(*(set(d) for d in oof.values())) if oof else set()
    if len(common) < 20:
        return {s: 1.0 for s in sensors}, {s: 1.0 for s in sensors}, None
    keys = np.array(sorted(common))
    y = np.array([list(classes).index(labels[tuple(k)]) for k in keys])
    L = {s: np.nan_to_num(floor_loglik(np.array([oof[s][tuple(k)] for k in keys]), floor))
         for s in sensors}
    idx = course_indices(keys, y, step_ms=1000.0 * hop, mean_windows=expected_duration / hop,
                         n_windows=min(10 * len(y), COURSE_WINDOWS), random_state=rng)
    A = sticky_transition_matrix(len(classes), expected_duration=expected_duration, dt=hop)
    weights = fusion_weights(L, y, course=idx, transition=A)
    solo = {s: fusion_weights({s: L[s]}, y, course=idx, transition=A)[s] for s in sensors}
    if len(sensors) < 2:
        return weights, solo, None
    candidates = {"fused": weights}
    for s in sensors:  # each sensor alone, with the weight it would get alone
        candidates[s] = {t: (solo[s] if t == s else 0.0) for t in sensors}
    hits = {name: filtered_hits(L, y, w, idx, expected_duration=expected_duration, dt=hop)
            for name, w in candidates.items()}
    acc = {name: float(h.mean()) for name, h in hits.items()}
    best = max(sensors, key=lambda s: acc[s])
    chosen = best if clearly_better(hits[best], hits["fused"], keys[idx, 0]) else "fused"
    check = {"folds": " and ".join(sorted(kinds)), "filtered_accuracy": acc, "chosen": chosen,
             "courses_windows": int(idx.size)}
    return candidates[chosen], solo, check
