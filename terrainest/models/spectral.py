"""Spectral features and a logistic-regression classifier for generic vibration sensors.

For sensors without a physical reservoir of their own (an IMU on a wheeled robot, motor
currents), the usual proprioceptive terrain features are the power in frequency bands of each
channel, the channel means and spreads, and the correlations between channels (see e.g.
LaRocque et al., "Proprioception is all you need", 2024, for BorealTC). These are what
`spectral_features` computes; `SpectralFeatureClassifier` puts a standardised multinomial
logistic regression on top and serves as a measurement model for the terrain filter.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.linear_model import LogisticRegression
from sklearn.preprocessing import StandardScaler

from terrainest.models._validation import check_labels, check_panel

__all__ = ["spectral_features", "SpectralFeatureClassifier"]


def _fill_nan(X: np.ndarray) -> np.ndarray:
    """Replace NaN samples by the channel's window mean (0 for an all-NaN channel)."""
    lost = np.isnan(X)
    if not lost.any():
        return X
    count = (~lost).sum(axis=2, keepdims=True)
    total = np.where(lost, 0.0, X).sum(axis=2, keepdims=True)
    mean = np.divide(total, count, out=np.zeros_like(total), where=count > 0)
    return np.where(lost, mean, X)


def spectral_features(X: Any, *, n_bands: int = 24, correlations: bool = True,
                      moments: bool = True) -> np.ndarray:
    """Band powers, means, spreads and cross-correlations of each window.

    Parameters
    ----------
    X : array_like, shape (n_windows, n_channels, length)
        Windows; NaN samples are replaced by the window's channel mean.
    n_bands : int
        Number of equal-width frequency bands between the first non-zero frequency and the
        Nyquist frequency (fewer when the window is short).
    correlations : bool
        Whether to append the ``n_channels (n_channels - 1) / 2`` correlation coefficients.
    moments : bool
        Whether to append each channel's mean and log standard deviation (without them and
        the correlations: log band powers only, the plain baseline of the ``logs`` protocol).

    Returns
    -------
    ndarray, shape (n_windows, n_features)
        ``[log band power (n_channels x n_bands), mean (n_channels), log std (n_channels),
        correlations]``. Power is of the mean-removed, Hann-windowed signal in the input unit
        squared. A constant channel gives finite values (log of a 1e-12 floor; correlation 0).
    """
    X = _fill_nan(check_panel(X, allow_nan=True))
    if not (isinstance(n_bands, (int, np.integer)) and n_bands >= 1):
        raise ValueError(f"n_bands must be a positive integer, got {n_bands!r}")
    n, c, length = X.shape
    mean = X.mean(axis=2)
    Xc = X - mean[:, :, None]
    spec = np.abs(np.fft.rfft(Xc * np.hanning(length), axis=2)) ** 2 / length
    n_freq = spec.shape[2]
    edges = np.unique(np.linspace(1, n_freq, int(n_bands) + 1).astype(int))
    if edges.size < 2:
        edges = np.array([0, n_freq])
    bands = np.add.reduceat(spec, edges[:-1], axis=2)[:, :, : edges.size - 1]
    bands = bands / np.diff(edges)[None, None, :]
    std = Xc.std(axis=2)
    parts = [np.log(bands + 1e-12).reshape(n, -1)]
    if moments:
        parts += [mean, np.log(std + 1e-12)]
    if correlations and c > 1:
        cov = np.einsum("nct,ndt->ncd", Xc, Xc) / length
        sd = np.sqrt(np.einsum("ncc->nc", cov))
        safe = np.where(sd > 1e-12, sd, np.inf)
        corr = cov / safe[:, :, None] / safe[:, None, :]
        iu = np.triu_indices(c, 1)
        parts.append(corr[:, iu[0], iu[1]])
    return np.concatenate(parts, axis=1)


class SpectralFeatureClassifier(ClassifierMixin, BaseEstimator):
    """Spectral features + standardised multinomial logistic regression.

    Parameters
    ----------
    n_bands : int
        Frequency bands per channel (see `spectral_features`).
    correlations : bool
        Append inter-channel correlations.
    moments : bool
        Append each channel's mean and log standard deviation.
    C : float
        Inverse L2 regularisation strength of the logistic regression.
    max_iter : int
        Iterations of the lbfgs solver.

    Attributes
    ----------
    classes_ : ndarray of str, shape (n_classes,)
    n_channels_ : int
    scaler_ : StandardScaler
    readout_ : LogisticRegression
    class_prior_ : ndarray, shape (n_classes,)
        Fraction of training windows per class (to turn posteriors into likelihoods).
    """

    _SAVED = ("n_bands", "correlations", "moments", "C", "max_iter", "classes_", "n_channels_",
              "length_", "scaler_", "readout_", "class_prior_")

    def __init__(self, *, n_bands: int = 24, correlations: bool = True, moments: bool = True,
                 C: float = 0.1, max_iter: int = 3000) -> None:
        self.n_bands = n_bands
        self.correlations = correlations
        self.moments = moments
        self.C = C
        self.max_iter = max_iter

    def _features(self, X: Any) -> np.ndarray:
        return spectral_features(X, n_bands=self.n_bands, correlations=self.correlations,
                                 moments=self.moments)

    def fit(self, X: Any, y: Any) -> "SpectralFeatureClassifier":
        """Fit on windows `X` (n_windows, n_channels, length) with terrain labels `y`."""
        X = check_panel(X, allow_nan=True)
        y = check_labels(y, X.shape[0])
        if not (np.isfinite(self.C) and self.C > 0):
            raise ValueError(f"C must be positive, got {self.C}")
        if np.isnan(X).all(axis=(1, 2)).any():
            raise ValueError("X holds a window with no valid sample at all; drop it before fit")
        self.classes_ = np.unique(y)
        if self.classes_.size < 2:
            raise ValueError("fit needs windows of at least two terrains")
        self.n_channels_ = X.shape[1]
        self.length_ = X.shape[2]
        F = self._features(X)
        self.scaler_ = StandardScaler().fit(F)
        self.readout_ = LogisticRegression(C=self.C, max_iter=self.max_iter).fit(
            self.scaler_.transform(F), y)
        self.class_prior_ = np.array([np.mean(y == k) for k in self.classes_])
        return self

    def _check_fitted(self, X: Any) -> np.ndarray:
        if not hasattr(self, "readout_"):
            raise ValueError("this SpectralFeatureClassifier is not fitted; call fit first")
        X = check_panel(X, n_channels=self.n_channels_, allow_nan=True)
        if X.shape[2] != self.length_:
            raise ValueError(f"X has windows of length {X.shape[2]} samples but the model was "
                             f"fitted on windows of length {self.length_}")
        return X

    def predict_proba(self, X: Any) -> np.ndarray:
        """Class probabilities, shape (n_windows, n_classes), columns in `classes_` order."""
        X = self._check_fitted(X)
        return self.readout_.predict_proba(self.scaler_.transform(self._features(X)))

    def log_likelihoods(self, X: Any) -> np.ndarray:
        """Scaled log-likelihoods ``log p(k | x) - log pi_k``, shape (n_windows, n_classes).

        The readout's log posterior divided by the training prior `class_prior_` (natural log,
        columns in `classes_` order): the likelihood up to a term common to the classes of one
        window. Rows of windows without a single valid sample are all NaN.
        """
        X = self._check_fitted(X)
        out = self.readout_.predict_log_proba(self.scaler_.transform(self._features(X)))
        out = out - np.log(self.class_prior_)[None, :]
        out[np.isnan(X).all(axis=(1, 2))] = np.nan
        return out

    def predict(self, X: Any) -> np.ndarray:
        """Most probable terrain of each window, shape (n_windows,)."""
        proba = self.predict_proba(X)
        return self.classes_[np.argmax(proba, axis=1)]
