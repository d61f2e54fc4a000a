"""Seed B's evaluation protocol (tapered whisker, TWSSRC) as functions over recordings.

Every experiment takes recordings as ``{terrain: [Recording, ...]}`` (three Hall channels,
100 Hz), cuts them into non-overlapping windows of `length` samples (150 = seed B's 1.5 s) and
returns plain dicts of numbers (JSON-ready). Training and test recordings are passed
separately, so test data can come from other simulation seeds than training data (the seed's
random 70/30 sub-sampling is kept inside each set where the paper uses it). Window labels are
the dictionary keys.

========================  ===========================================================
function                  seed B
========================  ===========================================================
`detection_rates`         Table I / Fig. 4: new-terrain detection against M_disc
`m_disc_scale_study`      Table I: which reading of eq. 6 gives M_disc its 17-29 scale
`property_estimates`      Fig. 5 / 10: nearest two terrains and weights (eqs. 8-9)
`confusion_matrices`      Fig. 8: ten random 70/30 trials, semi-supervised and supervised
`accuracy_vs_length`      Fig. 9: accuracy against the segment (window) length
`disturbance_comparison`  Fig. 11: floor with thin wood strips against clean floor
`speed_comparison`        Fig. 12: robot speeds 0.1-0.5 m/s
`semi_supervised_stream`  Section IV: the online system meets the unknown terrain
`run`                     all of it on `WhiskerRig` data
========================  ===========================================================

`synthetic_whisker_recordings` makes cheap stand-in recordings (filtered noise whose spectrum and
channel covariance depend on the terrain's catalogue parameters) for tests and for trying the
protocol without the physics rig.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.signal import lfilter

from terrainest._rng import as_generator
from terrainest.models.eigen import EIGENVALUE_FLOOR, EigenFeatureClassifier, _panel_features
from terrainest.models.novelty import (
    TRUST_FACTOR,
    NoveltyDetector,
    class_gaussians,
    m_disc_for_acceptance,
    mahalanobis_to_classes,
    novelty_decision,
    novelty_score,
)
from terrainest.models.properties import (
    estimate_physical_properties,
    estimate_properties,
    nearest_two,
    property_weights,
)
from terrainest.models.semisupervised import SemiSupervisedTerrainClassifier
from terrainest.recording import Recording

__all__ = [
    "panel",
    "synthetic_whisker_recordings",
    "detection_rates",
    "m_disc_scale_study",
    "property_estimates",
    "eigen_neighbours",
    "confusion_matrices",
    "accuracy_vs_length",
    "disturbance_comparison",
    "speed_comparison",
    "semi_supervised_stream",
    "run",
]

Recordings = Mapping[str, Sequence[Recording]]
M_DISC_GRID = (17.0, 20.0, 23.0, 26.0, 29.0)


# -- data -------------------------------------------------------------------------------------
def panel(recordings: Recordings, terrains: Sequence[str] | None = None, *,
          length: int = 150) -> tuple[np.ndarray, np.ndarray]:
    """Windows of the recordings, labelled by their dictionary key.

    Returns
    -------
    X : ndarray, shape (n_windows, n_channels, length)
    y : ndarray of str, shape (n_windows,)
    """
    if not isinstance(recordings, Mapping) or not recordings:
        raise ValueError("recordings must be a non-empty mapping terrain -> list of Recording")
    terrains = list(recordings) if terrains is None else list(terrains)
    Xs, ys = [], []
    for name in terrains:
        if name not in recordings:
            raise ValueError(f"no recordings of terrain {name!r}; have {sorted(recordings)}")
        recs = recordings[name]
        if isinstance(recs, Recording):
            recs = [recs]
        for rec in recs:
            X, _ = rec.windows(int(length))
            Xs.append(X)
            ys.append(np.full(X.shape[0], name))
    X = np.concatenate(Xs) if Xs else np.zeros((0, 3, length))
    if X.shape[0] == 0:
        raise ValueError(f"recordings of {terrains} give no window of {length} samples")
    return X, np.concatenate(ys).astype(str)


def synthetic_whisker_recordings(terrains: Sequence[str] = ("cobblestone", "brick", "grass", "sand",
                                                            "floor", "carpet"), *,
                                 n_recordings: int = 1, duration: float = 60.0,
                                 sample_rate: float = 100.0, speed: float = 0.2,
                                 random_state: Any = None) -> dict[str, list[Recording]]:
    """Stand-in whisker recordings: class-dependent filtered noise on three channels.

    Not physics: a quick generator whose statistics follow the catalogue. Two resonant AR(2)
    sources drive the whisker: the texture, at ``f_tex = speed / roughness_correlation``
    (clipped to 2-40 Hz) with amplitude ``10 sqrt(roughness_rms)`` (V), and the contact
    resonance, at ``f_c = 2.5 log10(E / 1 kPa)`` Hz with damping ratio ``0.05 + 0.25 alpha``
    (alpha the Hunt-Crossley damping) and amplitude ``0.05 (1 + alpha)``. The three channels see
    each source through first-order low-pass gains of corner 25, 10 and 4 Hz (bottom, middle,
    top: the taper separates frequencies), plus a common 3 Hz chassis vibration, Hall-sensor
    offsets of 2.5 V and white noise; each 1.5 s block's amplitudes vary by the terrain's
    heterogeneity.

    Returns
    -------
    dict
        terrain -> list of `n_recordings` Recordings (channels ``hall_bottom, hall_middle,
        hall_top``; labels the terrain name).
    """
    from terrainest.physics.terrain import get_terrain

    rng = as_generator(random_state)
    n = int(round(duration * sample_rate))
    if n < 2:
        raise ValueError(f"duration {duration} s gives fewer than 2 samples")
    fs = float(sample_rate)
    t = np.arange(n) / fs
    out: dict[str, list[Recording]] = {}
    streams = rng.spawn(len(terrains))
    corners = np.array([25.0, 10.0, 4.0])  # bottom, middle, top

    def resonator(f0: float, zeta: float, noise: np.ndarray) -> np.ndarray:
        r = math.exp(-zeta * 2 * math.pi * f0 / fs)
        x = lfilter([1.0], [1.0, -2 * r * math.cos(2 * math.pi * f0 / fs), r * r], noise)
        return x / max(float(np.std(x)), 1e-12)

    for name, stream in zip(terrains, streams):
        ter = get_terrain(name)
        f_tex = float(np.clip(speed / ter.roughness_correlation, 2.0, 40.0))
        f_c = float(np.clip(2.5 * math.log10(ter.youngs_modulus / 1e3), 2.0, 40.0))
        zeta = float(np.clip(0.05 + 0.25 * ter.damping, 0.05, 0.6))
        a_tex = 10.0 * math.sqrt(ter.roughness_rms)
        a_c = 0.05 * (1.0 + ter.damping)
        g_tex = 1.0 / np.sqrt(1.0 + (f_tex / corners) ** 2)
        g_c = 1.0 / np.sqrt(1.0 + (f_c / corners) ** 2)
        recs = []
        for child in stream.spawn(int(n_recordings)):
            blocks = n // 150 + 1
            m1 = np.repeat(1.0 + ter.heterogeneity * child.standard_normal(blocks), 150)[:n]
            m2 = np.repeat(1.0 + ter.heterogeneity * child.standard_normal(blocks), 150)[:n]
            s1 = a_tex * m1 * resonator(f_tex, 0.1, child.standard_normal(n))
            s2 = a_c * m2 * resonator(f_c, zeta, child.standard_normal(n))
            chassis = 0.05 * np.sin(2 * np.pi * 3.0 * t + child.uniform(0, 2 * np.pi))
            chassis = chassis + 0.02 * child.standard_normal(n)
            sig = (2.5 + g_tex[None, :] * s1[:, None] + g_c[None, :] * s2[:, None]
                   + np.array([0.3, 0.6, 1.0])[None, :] * chassis[:, None]
                   + 0.01 * child.standard_normal((n, 3)))
            recs.append(Recording(t, sig, ("hall_bottom", "hall_middle", "hall_top"),
                                  np.full(n, ter.name), sample_rate=fs,
                                  meta={"generator": "synthetic_whisker_recordings", "speed": speed}))
        out[name] = recs
    return out


def _split(y: np.ndarray, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """Indices of a random `fraction` of the windows of every class (stratified)."""
    idx = []
    for c in np.unique(y):
        members = np.flatnonzero(y == c)
        k = max(2, int(round(fraction * members.size)))
        idx.append(rng.choice(members, size=min(k, members.size), replace=False))
    return np.sort(np.concatenate(idx))


def _known(recordings: Recordings, unknown: str | Sequence[str]) -> list[str]:
    unknown = [unknown] if isinstance(unknown, str) else list(unknown)
    for u in unknown:
        if u not in recordings:
            raise ValueError(f"unknown terrain {u!r} has no recordings; have {sorted(recordings)}")
    return [t for t in recordings if t not in unknown]


# -- Table I / Fig. 4 -------------------------------------------------------------------------
def _separation(new: np.ndarray, known: np.ndarray) -> dict[str, float]:
    """How far the novelty score separates a held-out terrain's windows (`new`) from known
    ones (`known`), whatever the threshold: the ROC AUC (the probability that a new window
    scores above a known one) and the share of new windows above the score that flags 10% of
    the known windows (a threshold chosen on the test windows themselves: a bound on what
    any M_disc achieves at that false-alarm rate, not an operating point)."""
    new, known = new[np.isfinite(new)], known[np.isfinite(known)]
    if new.size == 0 or known.size == 0:
        return {"auc": float("nan"), "new_detected_at_10pct_flagged": float("nan")}
    greater = np.mean(new[:, None] > known[None, :])
    ties = np.mean(new[:, None] == known[None, :])
    return {"auc": float(greater + 0.5 * ties),
            "new_detected_at_10pct_flagged": float(np.mean(new > np.quantile(known, 0.9)))}


def detection_rates(train: Recordings, test: Recordings, *,
                    held_out: Sequence[str] = ("cobblestone", "brick", "carpet", "floor"),
                    m_disc: Sequence[float] = M_DISC_GRID, p_disc: float = 0.7, length: int = 150,
                    distance: str = "squared", trust_factor: float = TRUST_FACTOR,
                    random_state: Any = 0) -> dict[str, Any]:
    """New-terrain detection rate against M_disc, each terrain of `held_out` unknown in turn.

    For every M_disc of the grid the detector's decision (`novelty_decision`) is evaluated
    under three rules: ``rule="seed"`` with the trust bound ``m_trust = trust_factor * M_disc``
    (the library default, top-level keys), seed B's literal section V-A (``m_trust = inf``,
    ``literal_seed_rule``) and eq. 7 alone (``distance_rule``).

    Parameters
    ----------
    distance : {"squared", "mahalanobis"}
        Scale of M_disc (`NoveltyDetector`).
    trust_factor : float
        ``m_trust / m_disc`` of the seed rule (>= 1).

    Returns
    -------
    dict
        ``m_disc`` (list), ``held_out`` -> terrain -> ``new_detected`` (fraction of its test
        windows detected as new, per M_disc), ``known_accepted`` (fraction of the known
        terrains' test windows accepted as known) and ``known_flagged`` (1 - accepted), the same
        under ``literal_seed_rule`` and ``distance_rule``, and the score's ``auc`` and
        ``new_detected_at_10pct_flagged`` (`_separation`); ``mean_new_detected`` (per M_disc).
    """
    grid = [float(m) for m in m_disc]
    if not float(trust_factor) >= 1.0:
        raise ValueError(f"trust_factor must be >= 1 (m_trust >= m_disc), got {trust_factor!r}")
    out: dict[str, Any] = {"m_disc": grid, "p_disc": float(p_disc), "distance": distance,
                           "trust_factor": float(trust_factor), "held_out": {}}
    rules = (("seed", float(trust_factor)), ("literal", math.inf), ("distance", math.inf))
    for h in held_out:
        known = _known(train, h)
        X, y = panel(train, known, length=length)
        det = NoveltyDetector(m_disc=grid[0], p_disc=p_disc, distance=distance,
                              random_state=random_state).fit(X, y)
        Xk, _ = panel(test, [t for t in known if t in test], length=length)
        Xn, _ = panel(test, [h], length=length)
        res: dict[str, Any] = {"new_detected": [], "known_accepted": [], "known_flagged": [],
                               "literal_seed_rule": {"new_detected": [], "known_accepted": [],
                                                     "known_flagged": []},
                               "distance_rule": {"new_detected": [], "known_accepted": [],
                                                 "known_flagged": []}}
        dests = {"seed": res, "literal": res["literal_seed_rule"], "distance": res["distance_rule"]}
        scores = {}
        for Xs, is_new in ((Xn, True), (Xk, False)):
            F = det.features(Xs)
            pmax = det.readout_._proba_features(F).max(axis=1)
            score = novelty_score(det.distances_from_features(F).min(axis=1), distance)
            scores[is_new] = score
            for m in grid:
                for name, factor in rules:
                    rule = "distance" if name == "distance" else "seed"
                    value = novelty_decision(pmax, score, m_disc=m, p_disc=float(p_disc), rule=rule,
                                             m_trust=factor * m)
                    dest = dests[name]
                    if is_new:
                        dest["new_detected"].append(float(np.mean(value < 0)))
                    else:
                        dest["known_accepted"].append(float(np.mean(value >= 0)))
                        dest["known_flagged"].append(float(np.mean(value < 0)))
        res.update(_separation(scores[True], scores[False]))
        out["held_out"][h] = res
    out["mean_new_detected"] = [float(np.mean([out["held_out"][h]["new_detected"][i] for h in held_out]))
                                for i in range(len(grid))]
    return out


def _candidate_scores(F: np.ndarray, y: np.ndarray, Ft: np.ndarray, kind: str) -> np.ndarray:
    """Nearest-class Mahalanobis distance (eq. 6) of the rows of Ft under one reading of C_D."""
    classes = np.unique(y)
    if kind == "library":  # standardised features, shrunk correlations + ridge, per class
        mu, s = F.mean(axis=0), F.std(axis=0)
        s = np.where(s > 1e-12, s, 1.0)
        Z, Zt = (F - mu) / s, (Ft - mu) / s
        g = class_gaussians(Z, y, classes)
        return mahalanobis_to_classes(Zt, g).min(axis=1)
    means = np.stack([F[y == c].mean(axis=0) for c in classes])
    covs = [np.cov(F[y == c], rowvar=False) for c in classes]
    if kind == "class_inverse":
        precs = [np.linalg.inv(c) for c in covs]
    elif kind == "class_pinv":
        precs = [np.linalg.pinv(c, rcond=1e-10, hermitian=True) for c in covs]
    elif kind == "pooled_within":
        W = sum(c * (np.sum(y == k) - 1) for c, k in zip(covs, classes)) / (y.size - classes.size)
        precs = [np.linalg.inv(W)] * classes.size
    elif kind in ("dataset", "nearest_window"):
        P = np.linalg.pinv(np.cov(F, rowvar=False), rcond=1e-10, hermitian=True)
        if kind == "nearest_window":
            best = np.full(Ft.shape[0], np.inf)
            for i in range(0, F.shape[0], 256):
                D = Ft[:, None, :] - F[None, i:i + 256]
                q = np.einsum("nmi,ij,nmj->nm", D, P, D)
                best = np.minimum(best, np.sqrt(np.maximum(q, 0.0)).min(axis=1))
            return best
        precs = [P] * classes.size
    else:
        raise ValueError(f"unknown covariance reading {kind!r}")
    out = np.full(Ft.shape[0], np.inf)
    for m, P in zip(means, precs):
        D = Ft - m
        out = np.minimum(out, np.sqrt(np.maximum(np.einsum("ni,ij,nj->n", D, P, D), 0.0)))
    return out


SCALE_CANDIDATES = (
    ("log", "library"), ("log", "class_inverse"), ("log", "pooled_within"), ("log", "dataset"),
    ("raw", "library"), ("raw", "class_inverse"), ("raw", "class_pinv"), ("raw", "pooled_within"),
    ("raw", "dataset"), ("raw", "nearest_window"),
)
"""(features, covariance) readings of eq. 6 compared by `m_disc_scale_study`."""


def m_disc_scale_study(train: Recordings, test: Recordings, *, unknown: str = "carpet",
                       m_disc: Sequence[float] = (17.0, 23.0, 29.0), p_disc: float = 0.7,
                       length: int = 150, random_state: Any = 0) -> dict[str, Any]:
    """Which reading of seed B's eq. 6 puts a sensible M_disc at 17-29 (Table I's scale)?

    Every candidate computes the nearest-class distance ``d`` of each test window; eq. 7 is then
    applied to ``d`` and to ``d^2`` at every M_disc of the grid, under seed B's literal
    section V-A rule (``seed``: a readout probability above `p_disc` means known) and eq. 7
    alone (``distance``). Readings (`SCALE_CANDIDATES`), each on ``"log"`` features
    (``[R_vec, log R_val]``, the library's) and ``"raw"`` features (``[R_vec, R_val]``, seed B's
    eq. 3):

    - ``library``: standardised features, per-class covariance with shrunk correlations and a
      ridge (`NoveltyDetector`);
    - ``class_inverse`` / ``class_pinv``: per-class sample covariance, inverse or
      pseudo-inverse, no regularisation;
    - ``pooled_within``: one within-class covariance pooled over the known classes;
    - ``dataset``: the covariance of the whole known data set (eq. 6's ``C_D`` read as the
      covariance of the "existing data reservoir feature base");
    - ``nearest_window``: distance to the nearest training window under the data-set
      covariance instead of to a class mean.

    The readout of the seed rule is `EigenFeatureClassifier` on the same features.

    Returns
    -------
    dict
        ``m_disc``, ``unknown``, ``candidates`` -> ``"{features}|{reading}|{d or d2}"`` ->
        ``median_known``, ``median_new`` (median score of known / unknown test windows) and per
        rule (``seed``, ``distance``) ``new_detected`` and ``known_flagged`` lists (per M_disc).
    """
    grid = [float(m) for m in m_disc]
    known = _known(train, unknown)
    X, y = panel(train, known, length=length)
    Xk, _ = panel(test, [t for t in known if t in test], length=length)
    Xn, _ = panel(test, [unknown], length=length)
    Xt = np.concatenate([Xk, Xn])
    is_new = np.arange(Xt.shape[0]) >= Xk.shape[0]
    out: dict[str, Any] = {"m_disc": grid, "unknown": unknown, "p_disc": float(p_disc),
                           "candidates": {}}
    for feats in ("log", "raw"):
        floor = EIGENVALUE_FLOOR if feats == "log" else None
        F, Ft = _panel_features(X, 1, floor), _panel_features(Xt, 1, floor)
        readout = EigenFeatureClassifier(log_eigenvalues=feats == "log", random_state=random_state)
        readout.n_channels_ = X.shape[1]
        pmax = readout._fit_features(F, y)._proba_features(Ft).max(axis=1)
        for f_kind, reading in SCALE_CANDIDATES:
            if f_kind != feats:
                continue
            d = _candidate_scores(F, y, Ft, reading)
            for power, tag in ((1, "d"), (2, "d2")):
                score = d**power
                entry: dict[str, Any] = {"median_known": float(np.median(score[~is_new])),
                                         "median_new": float(np.median(score[is_new]))}
                for rule in ("seed", "distance"):
                    nd, kf = [], []
                    for m in grid:
                        new = novelty_decision(pmax, score, m_disc=m, p_disc=float(p_disc),
                                               rule=rule) < 0
                        nd.append(float(np.mean(new[is_new])))
                        kf.append(float(np.mean(new[~is_new])))
                    entry[rule] = {"new_detected": nd, "known_flagged": kf}
                out["candidates"][f"{feats}|{reading}|{tag}"] = entry
    return out


# -- Fig. 5 / 10 ------------------------------------------------------------------------------
def property_estimates(train: Recordings, test: Recordings, *,
                       held_out: Sequence[str] = ("carpet", "brick", "grass"), length: int = 150,
                       random_state: Any = 0) -> dict[str, Any]:
    """Nearest two known terrains and their weights for each held-out terrain (eqs. 8-9).

    Also the eigenvalue-only variant of Fig. 5 (distances on ``R_val`` alone) and the implied
    catalogue parameters (`estimate_physical_properties`) with the held-out terrain's true
    catalogue values for comparison.
    """
    from terrainest.physics.terrain import TERRAINS, terrain_properties

    catalogue = terrain_properties(TERRAINS)
    out: dict[str, Any] = {}
    for h in held_out:
        known = _known(train, h)
        X, y = panel(train, known, length=length)
        det = NoveltyDetector(random_state=random_state).fit(X, y)
        Xn, _ = panel(test, [h], length=length)
        weights = estimate_properties(det, Xn)
        # eigenvalue-only: Gaussians on the last c standardised features
        c = det.n_channels_
        Z = det._standardise(det.features(X))[:, -c:]
        g = class_gaussians(Z, y, det.classes_, shrinkage=det.shrinkage, ridge=det.ridge)
        Fn = det.features(Xn)
        mean_new = Fn[np.isfinite(Fn).all(axis=1)].mean(axis=0)[None]
        D = mahalanobis_to_classes(det._standardise(mean_new)[:, -c:], g)
        k1, k2, d1, d2 = nearest_two(D)
        x1, x2 = property_weights(d1, d2)
        entry: dict[str, Any] = {
            "weights": weights,
            "eigenvalue_only_weights": {str(det.classes_[k1]): float(x1), str(det.classes_[k2]): float(x2)},
        }
        if all(k in TERRAINS for k in det.classes_):
            phys = estimate_physical_properties(det, Xn, catalogue=catalogue)
            entry["physical"] = {k: v for k, v in phys.items() if k != "weights"}
            if h in TERRAINS:
                entry["truth"] = dict(catalogue[h])
        out[h] = entry
    return out


def eigen_neighbours(recordings: Recordings, *, length: int = 150) -> dict[str, dict[str, float]]:
    """Distances between the terrains' class means in the whisker's eigen-space: which known
    terrain each one is nearest to, as the whisker sees them.

    Features ``[R_vec, log R_val]`` (the default whisker model's), one within-class covariance
    pooled over every terrain given, so that a terrain whose windows spread widely is not near
    everything (per-class covariances, as in `property_estimates`, make the broad classes the
    nearest to every new terrain).

    Returns
    -------
    dict
        terrain -> other terrain -> Mahalanobis distance of the class means (dimensionless),
        sorted nearest first.
    """
    X, y = panel(recordings, length=length)
    F = _panel_features(X, 1, EIGENVALUE_FLOOR)
    ok = np.isfinite(F).all(axis=1)
    F, y = F[ok], y[ok]
    names = [str(n) for n in recordings]
    means = {n: F[y == n].mean(axis=0) for n in names}
    dof = y.size - len(names)
    if dof < F.shape[1]:
        raise ValueError(f"{y.size} windows of {len(names)} terrains cannot estimate a "
                         f"{F.shape[1]}-feature covariance; give longer recordings")
    W = sum((F[y == n] - means[n]).T @ (F[y == n] - means[n]) for n in names) / dof
    P = np.linalg.pinv(W, rcond=1e-10, hermitian=True)
    out: dict[str, dict[str, float]] = {}
    for a in names:
        d = {b: float(np.sqrt(max((means[a] - means[b]) @ P @ (means[a] - means[b]), 0.0)))
             for b in names if b != a}
        out[a] = dict(sorted(d.items(), key=lambda kv: kv[1]))
    return out


# -- Fig. 8 -----------------------------------------------------------------------------------
def _confusion(y_true: np.ndarray, y_pred: np.ndarray, rows: list[str], cols: list[str]) -> np.ndarray:
    M = np.zeros((len(rows), len(cols)))
    ri = {r: i for i, r in enumerate(rows)}
    ci = {c: i for i, c in enumerate(cols)}
    for t, p in zip(y_true.tolist(), y_pred.tolist()):
        if t in ri and p in ci:
            M[ri[t], ci[p]] += 1
    return M / np.maximum(M.sum(axis=1, keepdims=True), 1)


def confusion_matrices(train: Recordings, test: Recordings, *, unknown: str = "carpet",
                       n_trials: int = 10, train_fraction: float = 0.7, m_disc: float = 17.0,
                       p_disc: float = 0.7, rule: str = "seed", length: int = 150,
                       random_state: Any = 0) -> dict[str, Any]:
    """Seed B Fig. 8: ten random 70/30 trials, semi-supervised (unknown held out) and supervised.

    Each trial trains on a random `train_fraction` of the training windows (per class) and
    tests on a random ``1 - train_fraction`` of the test windows. Semi-supervised: a
    `NoveltyDetector` on the known terrains; its test windows of `unknown` are correct when
    called "new". Supervised: an `EigenFeatureClassifier` on all terrains.

    Returns
    -------
    dict
        ``semi_supervised``: ``rows``, ``cols`` (known terrains + "new"), ``matrix``
        (row-normalised, mean over trials), ``new_detected``, ``known_accuracy``,
        ``known_flagged_new``, ``accuracy`` (mean and std over trials); ``supervised``:
        ``labels``, ``matrix``, ``accuracy``.
    """
    rng = as_generator(random_state)
    terrains = list(train)
    known = _known(train, unknown)
    X, y = panel(train, terrains, length=length)
    Xt, yt = panel(test, [t for t in terrains if t in test], length=length)
    semi_M, sup_M = [], []
    stats = {"new_detected": [], "known_accuracy": [], "known_flagged_new": [], "accuracy": [],
             "supervised_accuracy": []}
    for trial_rng in rng.spawn(int(n_trials)):
        tr = _split(y, train_fraction, trial_rng)
        te = _split(yt, 1.0 - train_fraction, trial_rng)
        Xa, ya, Xb, yb = X[tr], y[tr], Xt[te], yt[te]
        k = np.isin(ya, known)
        det = NoveltyDetector(m_disc=m_disc, p_disc=p_disc, rule=rule, random_state=0).fit(Xa[k], ya[k])
        pred = det.predict_terrain(Xb)
        is_unknown = yb == unknown
        truth = np.where(is_unknown, "new", yb)
        semi_M.append(_confusion(yb, pred, terrains, known + ["new"]))
        stats["new_detected"].append(float(np.mean(pred[is_unknown] == "new")))
        stats["known_accuracy"].append(float(np.mean(pred[~is_unknown] == yb[~is_unknown])))
        stats["known_flagged_new"].append(float(np.mean(pred[~is_unknown] == "new")))
        stats["accuracy"].append(float(np.mean(pred == truth)))
        clf = EigenFeatureClassifier(random_state=0).fit(Xa, ya)
        sp = clf.predict(Xb)
        sup_M.append(_confusion(yb, sp, terrains, terrains))
        stats["supervised_accuracy"].append(float(np.mean(sp == yb)))

    def ms(v: list[float]) -> dict[str, float]:
        return {"mean": float(np.mean(v)), "std": float(np.std(v))}

    return {
        "n_trials": int(n_trials), "unknown": unknown, "m_disc": float(m_disc), "p_disc": float(p_disc),
        "rule": rule,
        "semi_supervised": {"rows": terrains, "cols": known + ["new"],
                            "matrix": np.mean(semi_M, axis=0).tolist(),
                            **{k: ms(stats[k]) for k in ("new_detected", "known_accuracy",
                                                         "known_flagged_new", "accuracy")}},
        "supervised": {"labels": terrains, "matrix": np.mean(sup_M, axis=0).tolist(),
                       "accuracy": ms(stats["supervised_accuracy"])},
    }


# -- Fig. 9 -----------------------------------------------------------------------------------
def _semi_and_supervised(train: Recordings, test: Recordings, unknown: str, length: int,
                         m_disc: float, p_disc: float, rule: str = "seed") -> dict[str, float]:
    terrains = list(train)
    known = _known(train, unknown)
    X, y = panel(train, terrains, length=length)
    Xt, yt = panel(test, [t for t in terrains if t in test], length=length)
    k = np.isin(y, known)
    det = NoveltyDetector(m_disc=m_disc, p_disc=p_disc, rule=rule, random_state=0).fit(X[k], y[k])
    pred = det.predict_terrain(Xt)
    u = yt == unknown
    sup = EigenFeatureClassifier(random_state=0).fit(X, y).predict(Xt)
    return {"semi_supervised_accuracy": float(np.mean(pred == np.where(u, "new", yt))),
            "known_accuracy": float(np.mean(pred[~u] == yt[~u])) if (~u).any() else float("nan"),
            "new_detected": float(np.mean(pred[u] == "new")) if u.any() else float("nan"),
            "supervised_accuracy": float(np.mean(sup == yt))}


def accuracy_vs_length(train: Recordings, test: Recordings, *,
                       lengths: Sequence[int] = (25, 50, 100, 150, 200, 300), unknown: str = "carpet",
                       m_disc: float = 17.0, p_disc: float = 0.7, rule: str = "seed") -> dict[str, Any]:
    """Seed B Fig. 9: accuracy against the number of samples per segment (window length).

    Returns
    -------
    dict
        ``length`` (samples), ``seconds`` (at the recordings' sample rate), and per length
        ``semi_supervised_accuracy``, ``known_accuracy``, ``new_detected``,
        ``supervised_accuracy``.
    """
    rate = next(iter(next(iter(train.values())))).sample_rate
    out: dict[str, Any] = {"length": [int(n) for n in lengths],
                           "seconds": [float(n / rate) for n in lengths]}
    for n in lengths:
        res = _semi_and_supervised(train, test, unknown, int(n), m_disc, p_disc, rule)
        for key, v in res.items():
            out.setdefault(key, []).append(v)
    return out


# -- Fig. 11 ----------------------------------------------------------------------------------
def disturbance_comparison(train: Recordings, clean: Sequence[Recording], disturbed: Sequence[Recording],
                           *, terrain: str = "floor", unknown: str = "carpet", m_disc: float = 17.0,
                           p_disc: float = 0.7, rule: str = "seed", length: int = 150) -> dict[str, Any]:
    """Seed B Fig. 11: identification of `terrain` with and without disturbances (wood strips).

    The system is trained on the terrains of `train` except `unknown`; `clean` and `disturbed`
    are recordings of `terrain` without and with the disturbance.

    Returns
    -------
    dict
        For ``clean`` and ``disturbed``: ``accuracy`` (windows called `terrain`),
        ``flagged_new`` and ``readout_accuracy`` (the readout's most probable class alone).
    """
    known = _known(train, unknown)
    if terrain not in known:
        raise ValueError(f"terrain {terrain!r} must be one of the known terrains {known}")
    X, y = panel(train, known, length=length)
    det = NoveltyDetector(m_disc=m_disc, p_disc=p_disc, rule=rule, random_state=0).fit(X, y)
    out: dict[str, Any] = {"terrain": terrain}
    for key, recs in (("clean", clean), ("disturbed", disturbed)):
        Xs, _ = panel({terrain: list(recs)}, length=length)
        pred = det.predict_terrain(Xs)
        out[key] = {"accuracy": float(np.mean(pred == terrain)),
                    "flagged_new": float(np.mean(pred == "new")),
                    "readout_accuracy": float(np.mean(det.readout_.predict(Xs) == terrain)),
                    "n_windows": int(Xs.shape[0])}
    return out


# -- Fig. 12 ----------------------------------------------------------------------------------
def speed_comparison(data_by_speed: Mapping[float, tuple[Recordings, Recordings]], *,
                     unknown: str = "carpet", m_disc: float = 17.0, p_disc: float = 0.7,
                     rule: str = "seed", length: int = 150) -> dict[str, Any]:
    """Seed B Fig. 12: the semi-supervised system at several speeds (trained and tested per speed).

    Parameters
    ----------
    data_by_speed : mapping speed (m/s) -> (train, test)
    """
    out: dict[str, Any] = {"speed": []}
    for speed in sorted(data_by_speed):
        train, test = data_by_speed[speed]
        res = _semi_and_supervised(train, test, unknown, length, m_disc, p_disc, rule)
        out["speed"].append(float(speed))
        for key, v in res.items():
            out.setdefault(key, []).append(v)
    return out


# -- Section IV -------------------------------------------------------------------------------
def semi_supervised_stream(train: Recordings, test: Recordings, *, unknown: str = "carpet",
                           m_disc: float = 17.0, p_disc: float = 0.7, rule: str = "seed",
                           length: int = 150, random_state: Any = 0, **params: Any) -> dict[str, Any]:
    """Run `SemiSupervisedTerrainClassifier` on a stream: known test windows, then the unknown.

    Returns
    -------
    dict
        ``events`` (created / retrained / promoted, with the segment index), ``created``
        (properties of created classes), and the fraction of the unknown terrain's windows that
        ended up in a created class (``unknown_in_created``, predicted after the stream).
        The created classes' physical properties come from the simulator's terrains unless
        `params` gives another ``catalogue``.
    """
    from terrainest.physics.terrain import TERRAINS, terrain_properties

    params.setdefault("catalogue", terrain_properties(TERRAINS))
    known = _known(train, unknown)
    X, y = panel(train, known, length=length)
    model = SemiSupervisedTerrainClassifier(m_disc=m_disc, p_disc=p_disc, rule=rule,
                                            random_state=random_state, **params).fit(X, y)
    Xk, yk = panel(test, [t for t in known if t in test], length=length)
    Xu, _ = panel(test, [unknown], length=length)
    model.partial_fit(Xk)
    model.partial_fit(Xu)
    created = [c for c in model.known_classes_ if c not in known]
    pred_u = model.predict(Xu)
    pred_k = model.predict(Xk)
    return {"unknown": unknown, "events": model.events_, "created": model.properties_,
            "unknown_in_created": float(np.mean(np.isin(pred_u, created))) if created else 0.0,
            "known_accuracy_after": float(np.mean(pred_k == yk)),
            "n_retrains": int(model.n_retrains_)}


# -- everything on WhiskerRig data ------------------------------------------------------------
def _simulate(rig: Any, terrains: Sequence[Any], duration: float, rng: np.random.Generator,
              n_recordings: int) -> dict[str, list[Recording]]:
    out: dict[str, list[Recording]] = {}
    for ter, child in zip(terrains, rng.spawn(len(terrains))):
        name = ter if isinstance(ter, str) else ter.name
        out[name] = [rig.simulate(ter, duration=duration, random_state=g)
                     for g in child.spawn(int(n_recordings))]
    return out


def _speed_data(speeds: Sequence[float], rng: np.random.Generator, at_02: tuple[Recordings, Recordings],
                train_s: float, test_s: float) -> tuple[dict[float, Any], dict[str, str]]:
    """Training and test recordings of seed B's terrains per robot speed (m/s): `at_02` for
    0.2 m/s, fresh simulations (two child streams of one per speed) for the others. A speed
    whose simulation fails is left out, and its error is returned by speed."""
    from terrainest.physics.terrain import SEED_B_TERRAINS
    from terrainest.physics.whisker import WhiskerRig

    by_speed: dict[float, Any] = {}
    errors: dict[str, str] = {}
    for speed, g in zip(speeds, rng.spawn(len(speeds))):
        if abs(speed - 0.2) < 1e-12:
            by_speed[float(speed)] = at_02
            continue
        r = WhiskerRig(speed=float(speed))
        a, b = g.spawn(2)
        try:
            by_speed[float(speed)] = (_simulate(r, SEED_B_TERRAINS, train_s, a, 1),
                                      _simulate(r, SEED_B_TERRAINS, test_s, b, 1))
        except (RuntimeError, ValueError) as exc:  # a failed simulation loses one speed only
            errors[str(float(speed))] = f"{type(exc).__name__}: {exc}"
    return by_speed, errors


def run(*, seed: int = 0, quick: bool = False, duration: float | None = None,
        train_seconds: float | None = None, speeds: Sequence[float] = (0.1, 0.2, 0.3, 0.4, 0.5), n_trials: int = 10,
        m_disc: float = 17.0, rule: str = "seed") -> dict[str, Any]:
    """Seed B's experiments on `terrainest.physics.whisker.WhiskerRig` data.

    Training and test recordings come from independent child seeds of `seed`. Seed B records
    600 s per terrain; the default here is 300 s for training and 150 s for testing per terrain.

    Parameters
    ----------
    quick : bool
        60 s of training and 45 s of test per terrain, at most three trials, speeds 0.2 and
        0.4 only: every experiment, on less data.
    duration : float, optional
        Training seconds per terrain, with half as much test.
    train_seconds : float, optional
        Training seconds per terrain (test seconds as without it): how the experiments hold
        with little training data.
    m_disc, rule
        Operating point of the semi-supervised experiments (Fig. 8, 9, 11, 12, section IV), on
        the library's default scale (squared Mahalanobis distance, trust bound 1.25 m_disc;
        `terrainest.models.novelty`). Table I is computed on seed B's grid (17-29) on that
        scale (``table_1``) and, for comparison, with M_disc compared with the distance itself
        on a grid 3-8 (``table_1_low``); ``scale_study`` is `m_disc_scale_study` (carpet held
        out); ``calibrated`` repeats Fig. 8 and section IV at ``m_disc_for_acceptance(0.99)``
        (26.2, the chi-square(12) 0.99 quantile) with ``rule="distance"``.

    Returns
    -------
    dict
        ``table_1`` and ``table_1_low`` (`detection_rates`), ``scale_study``
        (`m_disc_scale_study`), ``fig_10`` (`property_estimates`), ``neighbours``
        (`eigen_neighbours` of the training recordings),
        ``fig_8`` (`confusion_matrices`), ``fig_9``, ``fig_11``, ``fig_12`` (with ``errors``:
        speeds whose simulation failed, and why), ``section_4``, ``calibrated`` and ``config``.
    """
    from terrainest.physics.terrain import SEED_B_TERRAINS, TERRAINS
    from terrainest.physics.whisker import WhiskerRig

    from terrainest.evaluation.common import check_train_seconds

    train_seconds = check_train_seconds(train_seconds)
    rng = as_generator(seed)
    train_s = duration if duration is not None else (60.0 if quick else 300.0)
    test_s = train_s / 2 if duration is not None else (45.0 if quick else 150.0)
    if train_seconds is not None:
        train_s = train_seconds
    if quick:
        speeds, n_trials = [s for s in speeds if s in (0.2, 0.4)] or [0.2], min(n_trials, 3)
    g_train, g_test, g_strip, g_speed = rng.spawn(4)
    rig = WhiskerRig(speed=0.2)
    train = _simulate(rig, SEED_B_TERRAINS, train_s, g_train, 1)
    test = _simulate(rig, SEED_B_TERRAINS, test_s, g_test, 1)
    strips = dataclasses.replace(TERRAINS["floor"], name="floor_strips", obstacle_spacing=0.5,
                                 obstacle_height=0.005, obstacle_width=0.02)
    disturbed = _simulate(rig, [strips], test_s, g_strip, 1)["floor_strips"]
    by_speed, speed_errors = _speed_data(speeds, g_speed, (train, test), train_s, test_s)
    op = {"m_disc": float(m_disc), "rule": rule}
    cal = {"m_disc": m_disc_for_acceptance(0.99, 12), "rule": "distance"}
    return {
        "config": {"seed": int(seed), "quick": bool(quick), "train_s": train_s, "test_s": test_s,
                   "window": 150, "speed": 0.2, "speeds": [float(s) for s in speeds],
                   "n_trials": int(n_trials), **op},
        "table_1": detection_rates(train, test),
        "table_1_low": detection_rates(train, test, m_disc=(3.0, 4.0, 5.0, 6.0, 8.0),
                                       distance="mahalanobis"),
        "scale_study": m_disc_scale_study(train, test),
        "fig_10": property_estimates(train, test),
        "neighbours": eigen_neighbours(train),
        "fig_8": confusion_matrices(train, test, n_trials=n_trials, random_state=seed, **op),
        "fig_9": accuracy_vs_length(train, test, **op),
        "fig_11": disturbance_comparison(train, test["floor"], disturbed, **op),
        "fig_12": {**speed_comparison(by_speed, **op), "errors": speed_errors},
        "section_4": semi_supervised_stream(train, test, **op),
        "calibrated": {
            **cal,
            "fig_8": confusion_matrices(train, test, n_trials=n_trials, random_state=seed, **cal),
            "section_4": semi_supervised_stream(train, test, **cal),
        },
    }
