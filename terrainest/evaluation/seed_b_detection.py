"""Seed B's Table I / Fig. 4: new-terrain detection against M_disc, and the scale of M_disc.

`detection_rates` holds each terrain of a list out in turn and reports the detector's
detection of it and its false alarms on the known terrains, per M_disc and rule;
`m_disc_scale_study` compares the readings of eq. 6 that could give M_disc its 17-29 scale.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from terrainest.evaluation.common import separation
from terrainest.evaluation.whisker_data import Recordings, _known, panel
from terrainest.models.eigen import EIGENVALUE_FLOOR, EigenFeatureClassifier, _panel_features
from terrainest.models.novelty import (
    TRUST_FACTOR,
    NoveltyDetector,
    class_gaussians,
    mahalanobis_to_classes,
    novelty_decision,
    novelty_score,
)

__all__ = ["M_DISC_GRID", "SCALE_CANDIDATES", "detection_rates", "m_disc_scale_study"]

M_DISC_GRID = (17.0, 20.0, 23.0, 26.0, 29.0)

#: The M_disc of seed B's Fig. 4 (94.6% average detection over gravel, brick, carpet and flat).
SEED_M_DISC = 20.0


def _separation(new: np.ndarray, known: np.ndarray) -> dict[str, float]:
    """How far the novelty score separates a held-out terrain's windows (`new`) from known
    ones (`known`), whatever the threshold (`terrainest.evaluation.common.separation` at 10%
    of the known windows flagged): ``auc`` and ``new_detected_at_10pct_flagged``."""
    auc, detected = separation(new, known, 0.1)
    return {"auc": auc, "new_detected_at_10pct_flagged": detected}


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
        ``new_detected_at_10pct_flagged`` (`_separation`); where the grid holds seed B's
        M_disc of 20, ``new_detected_at_20`` and ``known_flagged_at_20`` (the seed rule's);
        ``mean_new_detected`` (per M_disc).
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
        if SEED_M_DISC in grid:  # seed B's Fig. 4 operating point
            at = grid.index(SEED_M_DISC)
            res["new_detected_at_20"] = res["new_detected"][at]
            res["known_flagged_at_20"] = res["known_flagged"][at]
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
