"""Mahalanobis novelty detection in eigen-feature space (seed B eqs. 6-7 and section V-A).

Each known terrain is a Gaussian in the (standardised) eigen-feature space with its own mean
and a regularised covariance. A window's Mahalanobis distance to class k is
``d_k = sqrt((f - mu_k)^T Sigma_k^-1 (f - mu_k))`` (eq. 6). Seed B's rule (eq. 7): the window is
new when ``min_k d_k > M_disc``; section V-A first trusts the logistic readout when its largest
probability exceeds ``P_disc`` and only otherwise looks at the distance.

The pure functions (`class_gaussians`, `mahalanobis`, `mahalanobis_to_classes`,
`gaussian_log_densities`, `new_log_level`, `novelty_decision`, `m_disc_for_acceptance`) work on
arrays; `NoveltyDetector` is a thin scikit-learn outlier detector on top.

Two findings on `WhiskerRig` data (300 s per terrain for training, 150 s from other seeds for
testing; carpet held out; reproduced by `terrainest.evaluation.seed_b.run`):

- Scale of M_disc. With a properly estimated 12-dimensional Gaussian a known window lies about
  ``sqrt(12) = 3.5`` from its class (``m_disc_for_acceptance``), so seed B's M_disc = 17-29
  flags nothing; the seed's operating point (about 85% of carpet detected, about 10% of known
  windows lost) is reached near M_disc = 4-5 with ``rule="distance"`` (Table I protocol:
  98% / 82% of carpet new at M_disc = 4 / 5, 10% / 5% of known windows flagged; Fig. 8
  protocol at M_disc = 5: 78% and 4%). The default stays the seed's 17.
- Section V-A's shortcut. The softmax readout is confident (max probability > 0.7) on many
  windows of the unseen terrain, so ``rule="seed"`` misses them (carpet 40% detected at
  M_disc = 5 against 82% with ``rule="distance"``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from scipy.stats import chi2
from sklearn.base import BaseEstimator, OutlierMixin
from sklearn.covariance import ledoit_wolf
from sklearn.exceptions import NotFittedError

from terrainest.models._validation import check_labels, check_panel
from terrainest.models.eigen import (
    EIGENVALUE_FLOOR,
    EigenFeatureClassifier,
    _panel_features,
    _plain_params,
)

__all__ = [
    "ClassGaussians",
    "class_gaussians",
    "regularised_covariance",
    "mahalanobis",
    "mahalanobis_to_classes",
    "gaussian_log_densities",
    "new_log_level",
    "novelty_decision",
    "m_disc_for_acceptance",
    "NoveltyDetector",
]


class ClassGaussians(NamedTuple):
    """Per-class Gaussians in feature space.

    Attributes
    ----------
    means : ndarray, shape (n_classes, n_features)
    covariances : ndarray, shape (n_classes, n_features, n_features)
    precisions : ndarray, shape (n_classes, n_features, n_features)
        Inverses of `covariances`.
    log_dets : ndarray, shape (n_classes,)
        ``log det covariances[k]``.
    """

    means: np.ndarray
    covariances: np.ndarray
    precisions: np.ndarray
    log_dets: np.ndarray


def regularised_covariance(F: np.ndarray, *, shrinkage: "str | float" = "ledoit_wolf",
                           ridge: float = 1e-3) -> np.ndarray:
    """Covariance of the rows of F with shrunk correlations and a ridge (always invertible).

    The features are first scaled by their own standard deviations ``s`` (a class's eigenvector
    components may vary a thousand times less than its eigenvalues, and shrinking towards a
    multiple of the identity would then swamp exactly the tight, discriminative directions).
    The correlation matrix ``R`` of the scaled rows is shrunk towards the identity,
    ``R_a = (1 - a) R + a I``, with the Ledoit-Wolf intensity ``a`` (``shrinkage="ledoit_wolf"``,
    `sklearn.covariance.ledoit_wolf` on the scaled rows) or a given ``a`` in [0, 1]; then
    ``Sigma = diag(s) R_a diag(s) + ridge I``. The ridge (in feature units squared; the
    detector works on standardised features, so 1e-3 is 0.1% of the pooled variance) keeps a
    class with a constant feature finite.

    Parameters
    ----------
    F : ndarray, shape (n_samples, n_features)

    Returns
    -------
    ndarray, shape (n_features, n_features)
    """
    F = np.asarray(F, dtype=float)
    n, p = F.shape
    if n < 2:
        raise ValueError(f"a class needs at least 2 windows for a covariance, got {n}")
    s = F.std(axis=0)
    s_safe = np.where(s > 0, s, 1.0)
    Z = (F - F.mean(axis=0)) / s_safe
    if isinstance(shrinkage, str):
        if shrinkage != "ledoit_wolf":
            raise ValueError(f"shrinkage must be 'ledoit_wolf' or a number in [0, 1], got {shrinkage!r}")
        R, _ = ledoit_wolf(Z, assume_centered=True)
    else:
        a = float(shrinkage)
        if not 0.0 <= a <= 1.0:
            raise ValueError(f"shrinkage must be 'ledoit_wolf' or a number in [0, 1], got {shrinkage!r}")
        S = (Z.T @ Z) / n
        R = (1 - a) * S + a * np.trace(S) / p * np.eye(p)
    cov = R * np.outer(s, s)
    return 0.5 * (cov + cov.T) + float(ridge) * np.eye(p)


def class_gaussians(F: np.ndarray, y: np.ndarray, classes: np.ndarray, *,
                    shrinkage: "str | float" = "ledoit_wolf", ridge: float = 1e-3) -> ClassGaussians:
    """Mean and regularised covariance (`regularised_covariance`) of each class's features.

    Parameters
    ----------
    F : ndarray, shape (n_samples, n_features)
    y : ndarray of str, shape (n_samples,)
    classes : ndarray of str, shape (n_classes,)
        Order of the returned classes; every class needs at least 2 rows.
    """
    means, covs = [], []
    for c in classes:
        Fc = F[y == c]
        if Fc.shape[0] < 2:
            raise ValueError(f"class {c!r} has {Fc.shape[0]} window(s); at least 2 are needed")
        means.append(Fc.mean(axis=0))
        covs.append(regularised_covariance(Fc, shrinkage=shrinkage, ridge=ridge))
    covs = np.stack(covs)
    sign, _ = np.linalg.slogdet(covs)
    if np.any(sign <= 0):
        raise ValueError("a class covariance is not positive definite; increase ridge")
    return gaussians_from_covariances(np.stack(means), covs)


def mahalanobis(F: np.ndarray, mean: np.ndarray, precision: np.ndarray) -> np.ndarray:
    """Mahalanobis distance of each row of F to one Gaussian (eq. 6), shape (n,)."""
    D = np.atleast_2d(F) - mean
    return np.sqrt(np.maximum(np.einsum("ni,ij,nj->n", D, precision, D), 0.0))


def mahalanobis_to_classes(F: np.ndarray, gaussians: ClassGaussians) -> np.ndarray:
    """Distances of each row of F to every class, shape (n, n_classes); NaN rows stay NaN."""
    D = F[:, None, :] - gaussians.means[None]  # (n, k, p)
    q = np.einsum("nki,kij,nkj->nk", D, gaussians.precisions, D)
    return np.sqrt(np.maximum(q, 0.0))


def gaussian_log_densities(F: np.ndarray, gaussians: ClassGaussians,
                           distances: np.ndarray | None = None) -> np.ndarray:
    """Log Gaussian density of each row of F under every class, shape (n, n_classes).

    ``log N(f; mu_k, Sigma_k) = -0.5 d_k^2 - 0.5 log det Sigma_k - 0.5 p log(2 pi)``, in the
    units of F.
    """
    d = mahalanobis_to_classes(F, gaussians) if distances is None else distances
    p = gaussians.means.shape[1]
    return -0.5 * d**2 - 0.5 * gaussians.log_dets[None] - 0.5 * p * np.log(2 * np.pi)


def new_log_level(gaussians: ClassGaussians, m_disc: float) -> float:
    """Log density of the flat "new terrain" hypothesis, in the units of the features.

    The mean over known classes (log-sum-exp minus log K) of each class's density on its own
    ``d = m_disc`` contour: a window further than ``m_disc`` from every class (eq. 7's "new")
    then has a lower density under every known class than under "new" unless a class is much
    broader than the others. Under class k, ``d_k^2`` is chi-square with p degrees of freedom,
    so a known window reaches this level with probability about ``chi2.sf(m_disc^2, p)``.
    """
    p = gaussians.means.shape[1]
    levels = -0.5 * m_disc**2 - 0.5 * gaussians.log_dets - 0.5 * p * np.log(2 * np.pi)
    top = levels.max()
    return float(top + np.log(np.mean(np.exp(levels - top))))


def novelty_decision(proba_max: np.ndarray, d_min: np.ndarray, *, m_disc: float,
                     p_disc: float, rule: str = "seed") -> np.ndarray:
    """Combined decision value, shape (n,): negative = new, >= 0 = known.

    ``m_disc - d_min`` (eq. 7: new when ``d_min > m_disc``). With ``rule="seed"`` (section V-A)
    windows whose readout is confident (``proba_max > p_disc``) are known: their value is
    clipped below at 0. With ``rule="distance"`` eq. 7 alone decides (the readout's confidence is
    ignored; useful because a softmax readout is often confident far from its training data).
    NaN inputs give NaN.
    """
    value = np.asarray(m_disc - d_min, dtype=float)
    if rule == "distance":
        return value
    if rule != "seed":
        raise ValueError(f"rule must be 'seed' or 'distance', got {rule!r}")
    return np.where(proba_max > p_disc, np.maximum(value, 0.0), value)


def m_disc_for_acceptance(acceptance: float = 0.99, n_features: int = 12) -> float:
    """Discrimination distance that accepts a fraction `acceptance` of a Gaussian class's windows.

    Under a class's own Gaussian, ``d^2`` is chi-square with `n_features` degrees of freedom, so
    ``M_disc = sqrt(chi2.ppf(acceptance, n_features))``: 4.3 / 4.6 / 5.1 for 0.90 / 0.95 / 0.99
    with seed B's 12 features. (Seed B's M_disc of 17-29 cannot be on this scale: a known window
    is then about ``sqrt(12) = 3.5`` from its class, and ``chi2.sf(17**2, 12)`` is 1e-54.)
    """
    a = _as_number(acceptance)
    if a is None or not 0.0 < a < 1.0:
        raise ValueError(f"acceptance must be a fraction strictly between 0 and 1, got {acceptance!r}")
    if isinstance(n_features, bool) or not isinstance(n_features, (int, np.integer)) or n_features < 1:
        raise ValueError(f"n_features must be a positive integer, got {n_features!r}")
    return float(np.sqrt(chi2.ppf(a, int(n_features))))


def _check_rule(rule: Any) -> str:
    if rule not in ("seed", "distance"):
        raise ValueError(f"rule must be 'seed' (section V-A) or 'distance' (eq. 7 alone), got {rule!r}")
    return rule


def _as_number(value: Any) -> float | None:
    if isinstance(value, (bool, np.bool_, str, bytes)) or not np.isscalar(value):
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def _check_disc(m_disc: Any, p_disc: Any) -> tuple[float, float]:
    m = _as_number(m_disc)
    if m is None or not np.isfinite(m) or m <= 0:
        raise ValueError(f"m_disc must be a positive finite distance, got {m_disc!r}")
    p = _as_number(p_disc)
    if p is None or not 0.0 < p < 1.0:
        raise ValueError(f"p_disc must be a probability strictly between 0 and 1, got {p_disc!r}")
    return m, p


def _check_reg(shrinkage: Any, ridge: Any) -> None:
    a = None if isinstance(shrinkage, str) else _as_number(shrinkage)
    if not (shrinkage == "ledoit_wolf" or (a is not None and 0.0 <= a <= 1.0)):
        raise ValueError(f"shrinkage must be 'ledoit_wolf' or a number in [0, 1], got {shrinkage!r}")
    r = _as_number(ridge)
    if r is None or not np.isfinite(r) or r <= 0:
        raise ValueError(f"ridge must be a positive number, got {ridge!r}")


class NoveltyDetector(OutlierMixin, BaseEstimator):
    """New-terrain detector of seed B: logistic readout + Mahalanobis distance (eqs. 6-7).

    Parameters
    ----------
    m_disc : float, default 17.0
        Discrimination distance ``M_disc`` (eq. 7), in Mahalanobis units.
    p_disc : float, default 0.7
        Readout probability above which the readout is trusted (section V-A), in (0, 1).
    shrinkage : "ledoit_wolf" or float in [0, 1], default "ledoit_wolf"
        Covariance shrinkage per class (`regularised_covariance`).
    ridge : float, default 1e-3
        Ridge added to each class covariance, in standardised feature units squared.
    C : float, default 1.0
        Readout regularisation (`EigenFeatureClassifier`).
    ddof : int, default 1
        Covariance degrees of freedom of the features.
    log_eigenvalues : bool, default True
        Work on ``[R_vec, log(R_val + 1e-12)]`` (readout and Gaussians). The eigenvalues are
        variances whose spread within a terrain is multiplicative; raw, they are heavy-tailed
        and the Gaussian class model fails (on `WhiskerRig` data, carpet held out: ROC AUC of
        the distance 0.69 raw, 0.96 with the log). ``False`` is seed B's feature vector.
    rule : {"seed", "distance"}, default "seed"
        ``"seed"``: section V-A (a readout probability above `p_disc` means known, otherwise
        eq. 7); ``"distance"``: eq. 7 alone (`novelty_decision`).
    random_state : int, Generator or None
        Passed to the readout.

    Attributes
    ----------
    classes_ : ndarray of str, shape (n_classes,)
        Known terrains.
    readout_ : EigenFeatureClassifier
        The logistic readout (same `classes_`).
    gaussians_ : ClassGaussians
        Per-class means and covariances in the readout's standardised feature space
        (``z = (f - readout_.feature_mean_) / readout_.feature_scale_``). Mahalanobis distances
        are invariant to this affine map; it only sets the scale of `ridge`.
    new_log_level_ : float
        Log density of the "new" hypothesis in the units of `features` (`new_log_level`).
    new_tail_probability_ : float
        ``chi2.sf(m_disc^2, n_features)``.
    offset_ : float
        ``-m_disc``: ``decision_function = score_samples - offset_`` where the readout is not
        confident (scikit-learn's outlier convention).

    Notes
    -----
    `predict` is ``+1`` (known) where `decision_function` >= 0 and ``-1`` (new) otherwise, so
    the two always agree. See the module docstring for the scale of `m_disc` (use
    `m_disc_for_acceptance` for a chi-square calibrated value) and for when ``rule="distance"``
    is the better choice. For a Bayesian filter use `log_likelihoods`: densities on an absolute
    scale, one column per known class and a last column for "new".
    """

    def __init__(self, *, m_disc: float = 17.0, p_disc: float = 0.7,
                 shrinkage: "str | float" = "ledoit_wolf", ridge: float = 1e-3, C: float = 1.0,
                 ddof: int = 1, log_eigenvalues: bool = True, rule: str = "seed",
                 random_state: Any = None) -> None:
        self.m_disc = m_disc
        self.p_disc = p_disc
        self.shrinkage = shrinkage
        self.ridge = ridge
        self.C = C
        self.ddof = ddof
        self.log_eigenvalues = log_eigenvalues
        self.rule = rule
        self.random_state = random_state

    def _log_floor(self) -> float | None:
        return EIGENVALUE_FLOOR if self.log_eigenvalues else None

    def fit(self, X: Any, y: Any) -> "NoveltyDetector":
        """Fit the readout and the class Gaussians on labelled windows of known terrains.

        Parameters
        ----------
        X : array_like, shape (n_windows, n_channels, length)
        y : array_like of str, shape (n_windows,)
            Every terrain needs at least 2 windows.
        """
        _check_disc(self.m_disc, self.p_disc)
        _check_reg(self.shrinkage, self.ridge)
        _check_rule(self.rule)
        X = check_panel(X, allow_nan=True)
        y = check_labels(y, X.shape[0])
        F = _panel_features(X, self.ddof, self._log_floor())
        bad = np.flatnonzero(~np.isfinite(F).all(axis=1))
        if bad.size:
            raise ValueError(f"X window {int(bad[0])} has too few complete samples; drop it before fit")
        readout = EigenFeatureClassifier(C=self.C, ddof=self.ddof, log_eigenvalues=self.log_eigenvalues,
                                         random_state=self.random_state)
        readout.n_channels_ = X.shape[1]
        return self._fit_features(F, y, readout)

    def _fit_features(self, F: np.ndarray, y: np.ndarray,
                      readout: EigenFeatureClassifier) -> "NoveltyDetector":
        readout._fit_features(F, y)
        self.readout_ = readout
        self.classes_ = readout.classes_
        self.n_channels_ = readout.n_channels_
        Z = (F - readout.feature_mean_) / readout.feature_scale_
        self.gaussians_ = class_gaussians(Z, y, self.classes_, shrinkage=self.shrinkage,
                                          ridge=self.ridge)
        self._set_levels()
        return self

    def _set_levels(self) -> None:
        m_disc, _ = _check_disc(self.m_disc, self.p_disc)
        jac = float(np.sum(np.log(self.readout_.feature_scale_)))
        self.new_log_level_ = new_log_level(self.gaussians_, m_disc) - jac
        self.new_tail_probability_ = float(chi2.sf(m_disc**2, self.gaussians_.means.shape[1]))
        self.offset_ = -m_disc

    # -- array-level helpers ------------------------------------------------------------------
    def _check_fitted(self) -> None:
        if not hasattr(self, "gaussians_"):
            raise NotFittedError("this NoveltyDetector is not fitted yet; call fit(X, y) first")

    def features(self, X: Any) -> np.ndarray:
        """Eigen-features of X, shape (n_windows, n_features); NaN rows for unusable windows."""
        self._check_fitted()
        X = check_panel(X, n_channels=self.n_channels_, allow_nan=True)
        return _panel_features(X, self.ddof, self._log_floor())

    def _standardise(self, F: np.ndarray) -> np.ndarray:
        return (F - self.readout_.feature_mean_) / self.readout_.feature_scale_

    def distances_from_features(self, F: np.ndarray) -> np.ndarray:
        """Mahalanobis distance to every known class, shape (n, n_classes), from features."""
        self._check_fitted()
        return mahalanobis_to_classes(self._standardise(np.asarray(F, dtype=float)), self.gaussians_)

    def _decide(self, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Decision values (n,), readout logits (n, k) and distances (n, k) of features F."""
        Z = self._standardise(F)  # the readout's own standardisation
        logits = Z @ self.readout_.coef_.T + self.readout_.intercept_
        top = logits.max(axis=1)
        p_max = 1.0 / np.exp(logits - top[:, None]).sum(axis=1)  # largest softmax probability
        D = mahalanobis_to_classes(Z, self.gaussians_)
        value = novelty_decision(p_max, D.min(axis=1), m_disc=float(self.m_disc),
                                 p_disc=float(self.p_disc), rule=self.rule)
        return value, logits, D

    # -- public API ---------------------------------------------------------------------------
    def distances(self, X: Any) -> np.ndarray:
        """Mahalanobis distance (eq. 6) of every window to every known class.

        Returns
        -------
        ndarray, shape (n_windows, n_classes)
            Columns in `classes_` order; NaN rows for windows without usable samples.
        """
        return self.distances_from_features(self.features(X))

    def score_samples(self, X: Any) -> np.ndarray:
        """Minus the distance to the nearest known class, shape (n_windows,): higher = more normal."""
        return -np.min(self.distances(X), axis=1)

    def decision_function(self, X: Any) -> np.ndarray:
        """Combined decision value, shape (n_windows,): negative = new terrain.

        ``m_disc - min_k d_k`` (eq. 7), clipped below at 0 for windows whose readout probability
        exceeds `p_disc` when ``rule="seed"`` (section V-A: those are known). NaN for unusable
        windows.
        """
        return self._decide(self.features(X))[0]

    def predict(self, X: Any) -> np.ndarray:
        """+1 for a known terrain, -1 for a new one (int array, shape (n_windows,)).

        Unusable (all-NaN) windows are reported as known (+1): there is no evidence of novelty;
        use `decision_function` (NaN there) to tell them apart.
        """
        value = self._decide(self.features(X))[0]
        return np.where(value < 0, -1, 1)

    def predict_terrain(self, X: Any) -> np.ndarray:
        """Terrain name per window, or ``"new"`` (eq. 7); ``""`` for unusable windows."""
        value, P, _ = self._decide(self.features(X))
        out = self.classes_[np.argmax(np.nan_to_num(P, nan=-1.0), axis=1)].astype(object)
        out[value < 0] = "new"
        out[np.isnan(value)] = ""
        return out.astype(str)

    def log_likelihoods(self, X: Any) -> np.ndarray:
        """Log densities for a Bayesian filter, shape (n_windows, n_classes + 1).

        Columns: the Gaussian log density of the window's features (`features`: eigen-features,
        with log eigenvalues when ``log_eigenvalues``) under each known class (`classes_`
        order, `gaussian_log_densities` with the Jacobian of the standardisation),
        then the flat "new" level `new_log_level_`. Unusable windows give rows of NaN (the
        filter's "no measurement"). These are likelihoods, not posteriors.
        """
        F = self.features(X)
        L = gaussian_log_densities(self._standardise(F), self.gaussians_)
        L = L - float(np.sum(np.log(self.readout_.feature_scale_)))
        new = np.full((F.shape[0], 1), self.new_log_level_)
        out = np.concatenate([L, new], axis=1)
        out[~np.isfinite(F).all(axis=1)] = np.nan
        return out

    @property
    def hypotheses(self) -> tuple[str, ...]:
        """Names of the `log_likelihoods` columns: `classes_` then ``"new"``."""
        self._check_fitted()
        return tuple(self.classes_.tolist()) + ("new",)

    # -- state --------------------------------------------------------------------------------
    def get_state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Learned state as (arrays, JSON-ready dict); inverse `from_state`. No pickle."""
        self._check_fitted()
        r_arrays, r_meta = self.readout_.get_state()
        arrays = {f"readout_{k}": v for k, v in r_arrays.items()}
        arrays.update(means=self.gaussians_.means.copy(),
                      covariances=self.gaussians_.covariances.copy())
        return arrays, {"params": _plain_params(self.get_params()), "readout": r_meta}

    @classmethod
    def from_state(cls, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> "NoveltyDetector":
        """Rebuild a fitted detector from `get_state` output."""
        obj = cls(**meta["params"])
        r_arrays = {k[len("readout_"):]: v for k, v in arrays.items() if k.startswith("readout_")}
        obj.readout_ = EigenFeatureClassifier.from_state(r_arrays, meta["readout"])
        obj.classes_ = obj.readout_.classes_
        obj.n_channels_ = obj.readout_.n_channels_
        obj.gaussians_ = gaussians_from_covariances(arrays["means"], arrays["covariances"])
        obj._set_levels()
        return obj


def gaussians_from_covariances(means: np.ndarray, covariances: np.ndarray) -> ClassGaussians:
    """`ClassGaussians` from stored means (k, p) and covariances (k, p, p)."""
    covs = np.array(covariances, dtype=float)
    _, log_dets = np.linalg.slogdet(covs)
    precisions = np.linalg.inv(covs)
    precisions = 0.5 * (precisions + precisions.transpose(0, 2, 1))
    return ClassGaussians(np.array(means, dtype=float), covs, precisions, log_dets)
