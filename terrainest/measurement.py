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
from scipy import stats
from sklearn.base import clone
from sklearn.preprocessing import StandardScaler

from terrainest._rng import as_generator
from terrainest.filters.likelihood import posterior_to_loglik
from terrainest.models._validation import check_labels, check_panel
from terrainest.models.novelty import regularised_covariance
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


class _Gaussians:
    """Per-class means and precisions (correlations shrunk, plus a ridge) in a feature space."""

    def __init__(self, Z: np.ndarray, y: np.ndarray, classes: np.ndarray, ridge: float) -> None:
        d = Z.shape[1]
        means, precisions = [], []
        for k in classes:
            Zk = Z[y == k]
            cov = regularised_covariance(Zk, ridge=ridge) if Zk.shape[0] > 1 else np.eye(d)
            means.append(Zk.mean(axis=0))
            precisions.append(np.linalg.inv(cov))
        self.means = np.array(means)
        self.precisions = np.array(precisions)

    def sq_distances(self, Z: np.ndarray) -> np.ndarray:
        """Squared Mahalanobis distance of every row to every class, shape (n, K)."""
        diff = Z[:, None, :] - self.means[None, :, :]
        return np.einsum("nkd,kde,nke->nk", diff, self.precisions, diff)

    def score(self, Z: np.ndarray) -> np.ndarray:
        """Half the squared Mahalanobis distance to the nearest class (nats on the Gaussian
        scale): large where no known class explains the window. Unlike the mixture density it
        does not favour classes with tight covariances."""
        return 0.5 * self.sq_distances(Z).min(axis=1)


class FeatureNovelty:
    """Absolute-scale "new terrain" evidence from a density model of window features.

    The known terrains are Gaussians in the standardised feature space (per-class means,
    covariances with shrunk correlations and a ridge). A window's score is half its squared
    Mahalanobis distance to the nearest class. On known terrain the score follows a gamma law
    (a scaled chi-square for Gaussian classes), fitted to held-out scores: each half of the
    training windows scored by a model fitted on the other half, so the spread of real known
    windows is seen rather than the optimistic in-sample one. A never-seen terrain either looks
    like a known one to this sensor (probability `look_alike`: its score then follows the same
    law) or has a score spread evenly over ``[0, width * median known score]``. Hence

    ``log p(x | new) - log p(x | known) = log(rho + (1 - rho) f_flat(s) / f_known(s))``,

    which is bounded below by ``log(look_alike)``: a sensor that cannot tell a new terrain from
    a known one does not veto the others, and one that sees a window far from every known class
    says so with growing weight.

    Parameters
    ----------
    width : float
        Range of the never-seen terrain's scores, in medians of the known scores (> 1). Smaller
        is bolder: at 2, a score beyond about twice the known median already favours "new".
    look_alike : float
        Probability that a never-seen terrain looks known to this sensor, in [0, 1).
    ridge : float
        Added to every class covariance (standardised units).
    random_state : int, Generator or None
        For the random halves.

    Attributes
    ----------
    score_shape_, score_scale_ : float
        The gamma law of known scores.
    new_log_density_ : float
        ``log f_flat``.
    """

    def __init__(self, *, width: float = 2.0, look_alike: float = 0.5, ridge: float = 1e-3,
                 random_state: Any = None) -> None:
        self.width = width
        self.look_alike = look_alike
        self.ridge = ridge
        self.random_state = random_state

    def fit(self, F: np.ndarray, y: np.ndarray) -> "FeatureNovelty":
        """Fit on features `F` (n, n_features) with labels `y` (n,); NaN rows are ignored."""
        if not (np.isfinite(self.width) and self.width > 1.0):
            raise ValueError(f"width must be a number > 1, got {self.width!r}")
        if not (0.0 <= self.look_alike < 1.0):
            raise ValueError(f"look_alike must be in [0, 1), got {self.look_alike!r}")
        rng = as_generator(self.random_state)
        F = np.asarray(F, dtype=float)
        ok = np.isfinite(F).all(axis=1)
        F, y = F[ok], np.asarray(y)[ok]
        self.classes_ = np.unique(y)
        if self.classes_.size < 2:
            raise ValueError("the novelty model needs windows of at least two known terrains")
        self.scaler_ = StandardScaler().fit(F)
        Z = self.scaler_.transform(F)
        self.gaussians_ = _Gaussians(Z, y, self.classes_, self.ridge)
        halves = rng.random(len(y)) < 0.5
        held_out = []
        for part in (halves, ~halves):
            train = ~part
            if all(np.sum(y[train] == k) >= 2 for k in self.classes_) and part.any():
                g = _Gaussians(Z[train], y[train], self.classes_, self.ridge)
                held_out.append(g.score(Z[part]))
        scores = np.concatenate(held_out) if held_out else self.gaussians_.score(Z)
        scores = scores[np.isfinite(scores)]
        # the score's distribution on known terrain: a gamma law (a scaled chi-square for
        # Gaussian classes), fitted to the held-out scores
        shape, _, scale = stats.gamma.fit(np.maximum(scores, 1e-9), floc=0.0)
        self.score_shape_, self.score_scale_ = float(shape), float(scale)
        # the never-seen terrain: scores spread evenly up to `width` times the known median
        self.new_log_density_ = -float(np.log(self.width * np.median(scores)))
        return self

    def score(self, F: np.ndarray) -> np.ndarray:
        """Negative log density of the known-terrain mixture, shape (n,); NaN for NaN rows."""
        F = np.asarray(F, dtype=float)
        out = np.full(F.shape[0], np.nan)
        ok = np.isfinite(F).all(axis=1)
        if ok.any():
            out[ok] = self.gaussians_.score(self.scaler_.transform(F[ok]))
        return out

    def log_ratio(self, F: np.ndarray) -> np.ndarray:
        """``log p(F | new) - log p(F | known)`` (nats), shape (n,): positive means "new".

        Computed on the score: ``log f_new(s) - log f_known(s)`` with `f_known` the fitted gamma
        density of known windows' scores and `f_new` flat."""
        s = self.score(F)
        with np.errstate(divide="ignore", invalid="ignore"):
            known = stats.gamma.logpdf(np.maximum(s, 1e-9), self.score_shape_, scale=self.score_scale_)
            flat = self.new_log_density_ - known
            # a new terrain may look like a known one to this sensor (probability `look_alike`)
            rho = self.look_alike
            ratio = np.logaddexp(np.log(rho), np.log1p(-rho) + flat) if rho > 0 else flat
        return np.where(np.isfinite(s), ratio, np.nan)


class SensorModel:
    """Classifier plus novelty model of one sensor, giving log-likelihoods for the filter.

    Parameters
    ----------
    classifier : estimator
        Unfitted; cloned in `fit`. Needs ``fit(X, y)``, ``predict_proba(X)`` and ``classes_``.
    novelty : bool
        Fit a `FeatureNovelty`. Its features are the classifier's
        ``novelty_features`` (eigen-features with log eigenvalues), else its ``transform``, else
        `spectral_features`.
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
        if hasattr(self.classifier_, "novelty_features"):
            return np.asarray(self.classifier_.novelty_features(X), dtype=float)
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
        if self.novelty and self.classes_.size >= 2:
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
                    ratio = self.novelty_.log_ratio(self._features(fill_gaps(X[nov])))
                    out[nov, -1] = np.where(np.isfinite(ratio), ratio, 0.0)
        return out, rel
