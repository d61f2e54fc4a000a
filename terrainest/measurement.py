"""One sensor's measurement model for the terrain filter.

A `SensorModel` wraps a classifier (any scikit-learn-style estimator with ``fit``,
``predict_proba`` and ``classes_`` on panels) and turns a window into one log-likelihood per
hypothesis (the known classes, then ``"new"``):

- known classes: ``log p(k | x) - log pi_k`` (the classifier's posterior divided by the training
  prior, `terrainest.filters.posterior_to_loglik`): a likelihood up to a factor common to all
  classes of that window;
- ``"new"``: an absolute-scale log-likelihood ratio ``log p(x | new) / p(x | known)`` from a
  density model of the window's features (`FeatureNovelty`): Gaussian class densities in a
  reduced feature space, whose negative log mixture density is mapped to a log-odds by a
  logistic calibration fitted on leave-one-class-out scores (each known class in turn plays the
  never-seen terrain, as in seed B's Table I protocol).

Windows with too few valid samples are reported as missing (all-NaN rows); partly lost windows
are filled by repeating their valid samples (`fill_gaps`) before classification, their
novelty evidence is used only when at least ``novelty_min_valid`` of the window is valid, and
their reliability (valid fraction) is returned so that the estimator can temper them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sklearn.base import clone
from sklearn.covariance import LedoitWolf
from sklearn.linear_model import LogisticRegression
from sklearn.preprocessing import StandardScaler

from terrainest._rng import as_generator
from terrainest.filters.likelihood import posterior_to_loglik
from terrainest.models._validation import check_labels, check_panel
from terrainest.models.spectral import spectral_features

__all__ = ["FeatureNovelty", "SensorModel", "fill_gaps", "valid_fraction"]


def valid_fraction(X: np.ndarray) -> np.ndarray:
    """Fraction of time steps of each window at which every channel is valid, shape (n,)."""
    return (~np.isnan(X).any(axis=1)).mean(axis=1)


def fill_gaps(X: np.ndarray) -> np.ndarray:
    """Fill lost samples by repeating the window's valid samples (all channels together).

    The valid time steps of a window (those where every channel is valid), in their order, are
    tiled to the window's length. Unlike interpolation, this keeps the window's amplitude
    distribution, spectrum and channel covariance close to those of the valid part (only the
    splices are new), which is what the terrain features measure. A window without any valid
    time step becomes 0.
    """
    lost = np.isnan(X).any(axis=1)
    if not lost.any():
        return X
    out = X.copy()
    length = X.shape[2]
    for i in np.flatnonzero(lost.any(axis=1)):
        valid = np.flatnonzero(~lost[i])
        if valid.size == 0:
            out[i] = 0.0
            continue
        out[i] = X[i][:, valid[np.arange(length) % valid.size]]
    return out


def _logsumexp(a: np.ndarray, axis: int) -> np.ndarray:
    m = np.max(a, axis=axis, keepdims=True)
    return (m + np.log(np.sum(np.exp(a - m), axis=axis, keepdims=True))).squeeze(axis)


class _Gaussians:
    """Per-class Gaussians (Ledoit-Wolf shrinkage plus a ridge) in a feature space."""

    def __init__(self, Z: np.ndarray, y: np.ndarray, classes: np.ndarray, ridge: float) -> None:
        d = Z.shape[1]
        self.means, self.precisions, self.logdets, self.log_prior = [], [], [], []
        for k in classes:
            Zk = Z[y == k]
            mean = Zk.mean(axis=0)
            cov = LedoitWolf().fit(Zk).covariance_ if Zk.shape[0] > 1 else np.eye(d)
            cov = cov + ridge * np.eye(d)
            sign, logdet = np.linalg.slogdet(cov)
            self.means.append(mean)
            self.precisions.append(np.linalg.inv(cov))
            self.logdets.append(logdet)
            self.log_prior.append(np.log(np.mean(y == k)))
        self.means = np.array(self.means)
        self.precisions = np.array(self.precisions)
        self.logdets = np.array(self.logdets)
        self.log_prior = np.array(self.log_prior)
        self.d = d

    def log_densities(self, Z: np.ndarray) -> np.ndarray:
        diff = Z[:, None, :] - self.means[None, :, :]
        m2 = np.einsum("nkd,kde,nke->nk", diff, self.precisions, diff)
        return -0.5 * (m2 + self.logdets[None, :] + self.d * np.log(2 * np.pi))

    def score(self, Z: np.ndarray) -> np.ndarray:
        """Negative log mixture density (nats): large where no known class explains the window."""
        return -_logsumexp(self.log_densities(Z) + self.log_prior[None, :], axis=1)


class FeatureNovelty:
    """Calibrated "new terrain" evidence from a density model of window features.

    Parameters
    ----------
    ridge : float
        Added to every class covariance (in standardised units).
    random_state : int, Generator or None
        For the random halves of the in-class calibration scores.

    Attributes
    ----------
    calibration_ : (float, float)
        Slope and intercept of ``log-odds(new) = a * score + b``.
    """

    def __init__(self, *, ridge: float = 1e-3, random_state: Any = None) -> None:
        self.ridge = ridge
        self.random_state = random_state

    def fit(self, F: np.ndarray, y: np.ndarray) -> "FeatureNovelty":
        """Fit on features `F` (n, n_features) with labels `y` (n,); needs >= 3 classes."""
        rng = as_generator(self.random_state)
        F = np.asarray(F, dtype=float)
        self.classes_ = np.unique(y)
        if self.classes_.size < 3:
            raise ValueError("novelty calibration needs at least three known terrains "
                             "(each is held out in turn)")
        self.scaler_ = StandardScaler().fit(F)
        Z = self.scaler_.transform(F)
        self.gaussians_ = _Gaussians(Z, y, self.classes_, self.ridge)
        known, novel = [], []
        halves = rng.random(len(y)) < 0.5
        for part in (halves, ~halves):
            if len(np.unique(y[~part])) == self.classes_.size:
                g = _Gaussians(Z[~part], y[~part], self.classes_, self.ridge)
                known.append(g.score(Z[part]))
        for k in self.classes_:
            others = y != k
            g = _Gaussians(Z[others], y[others], self.classes_[self.classes_ != k], self.ridge)
            novel.append(g.score(Z[~others]))
        s = np.concatenate(known + novel)
        target = np.concatenate([np.zeros(sum(len(a) for a in known)), np.ones(sum(len(a) for a in novel))])
        scale = float(np.std(s)) or 1.0
        lr = LogisticRegression(class_weight="balanced", C=1.0).fit((s / scale)[:, None], target)
        self.calibration_ = (float(lr.coef_[0, 0] / scale), float(lr.intercept_[0]))
        return self

    def score(self, F: np.ndarray) -> np.ndarray:
        """Negative log density of the known-terrain mixture, shape (n,)."""
        return self.gaussians_.score(self.scaler_.transform(F))

    def log_ratio(self, F: np.ndarray) -> np.ndarray:
        """``log p(F | new) - log p(F | known)`` (nats), shape (n,): positive means "new"."""
        a, b = self.calibration_
        return a * self.score(F) + b


class SensorModel:
    """Classifier plus novelty model of one sensor, giving log-likelihoods for the filter.

    Parameters
    ----------
    classifier : estimator
        Unfitted; cloned in `fit`. Needs ``fit(X, y)``, ``predict_proba(X)`` and ``classes_``.
    novelty : bool
        Fit a `FeatureNovelty` (needs >= 3 classes). Its features are ``classifier.transform``
        when the classifier has one (e.g. eigen-features), else `spectral_features`.
    min_valid : float
        Windows with a smaller fraction of valid samples are treated as missing.
    novelty_min_valid : float
        Windows with a smaller valid fraction give no novelty evidence ("new" column 0).
    random_state : int, Generator or None
    """

    def __init__(self, classifier: Any, *, novelty: bool = True, min_valid: float = 0.3,
                 novelty_min_valid: float = 0.8, random_state: Any = None) -> None:
        self.classifier = classifier
        self.novelty = novelty
        self.min_valid = min_valid
        self.novelty_min_valid = novelty_min_valid
        self.random_state = random_state

    def _features(self, X: np.ndarray) -> np.ndarray:
        if hasattr(self.classifier_, "transform"):
            F = np.asarray(self.classifier_.transform(X), dtype=float)
            if F.ndim == 2 and F.shape[0] == X.shape[0]:
                return F
        return spectral_features(X, n_bands=8)

    def fit(self, X: Any, y: Any) -> "SensorModel":
        X = check_panel(X, allow_nan=True)
        y = check_labels(y, X.shape[0])
        keep = valid_fraction(X) >= self.min_valid
        if not keep.any():
            raise ValueError("no training window has enough valid samples")
        X, y = fill_gaps(X[keep]), y[keep]
        rng = as_generator(self.random_state)
        self.classifier_ = clone(self.classifier)
        if "random_state" in self.classifier_.get_params():
            self.classifier_.set_params(random_state=int(rng.integers(2**31)))
        self.classifier_.fit(X, y)
        self.classes_ = np.asarray(self.classifier_.classes_).astype(str)
        self.n_channels_ = X.shape[1]
        self.length_ = X.shape[2]
        self.class_prior_ = np.array([np.mean(y == k) for k in self.classes_])
        self.novelty_ = None
        if self.novelty and self.classes_.size >= 3:
            self.novelty_ = FeatureNovelty(random_state=rng.spawn(1)[0]).fit(self._features(X), y)
        return self

    def proba(self, X: Any) -> tuple[np.ndarray, np.ndarray]:
        """Classifier posteriors (n, K) (NaN rows for missing windows) and reliability (n,)."""
        X = check_panel(X, n_channels=self.n_channels_, allow_nan=True)
        frac = valid_fraction(X)
        ok = frac >= self.min_valid
        P = np.full((X.shape[0], self.classes_.size), np.nan)
        if ok.any():
            P[ok] = self.classifier_.predict_proba(fill_gaps(X[ok]))
        return P, np.where(ok, frac, 0.0)

    def log_likelihoods(self, X: Any) -> tuple[np.ndarray, np.ndarray]:
        """Per-window log-likelihoods over ``classes_`` then "new", and the reliability.

        Returns
        -------
        loglik : ndarray, shape (n, K + 1)
            Rows of missing windows are all NaN; the "new" column is NaN when the sensor has no
            novelty model.
        reliability : ndarray, shape (n,)
            Valid-sample fraction of each window (0 for missing windows).
        """
        X = check_panel(X, n_channels=self.n_channels_, allow_nan=True)
        P, rel = self.proba(X)
        out = np.full((X.shape[0], self.classes_.size + 1), np.nan)
        ok = rel > 0
        if ok.any():
            P_ok = np.clip(P[ok], 1e-12, None)
            P_ok /= P_ok.sum(axis=1, keepdims=True)
            out[ok, :-1] = posterior_to_loglik(P_ok, self.class_prior_)
            if self.novelty_ is not None:
                nov = rel >= self.novelty_min_valid
                out[ok, -1] = 0.0
                if nov.any():
                    out[nov, -1] = self.novelty_.log_ratio(self._features(fill_gaps(X[nov])))
        return out, rel
