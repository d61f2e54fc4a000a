"""From measurement-model outputs to robust log-likelihoods for the terrain filter.

The filter (:class:`terrainest.filters.terrain_filter.TerrainFilter`) is exact Bayes on the
log-likelihoods it receives; this module is where robustness is applied. The recommended chain
for one window ``x`` is

1. :func:`posterior_to_loglik`: a classifier's posterior ``p(k | x)`` becomes a scaled likelihood
   ``log p(k | x) - log pi_k = log p(x | k) - log p(x)`` (Bayes' rule; ``pi`` is the training
   class prior). The common term ``log p(x)`` cancels in the filter, so the known classes are on
   a common *relative* scale.
2. :func:`combine_new_hypothesis`: append the "new terrain" column from a model with an absolute
   scale (a novelty density or Mahalanobis / chi-square model, a forward-model residual), given as
   the log-likelihood ratio ``log p(x | new) - log p(x | known)``.
3. :func:`floor_loglik`: mix each likelihood with a small floor, bounding the log-odds one window
   can move by ``log(1 / eps)`` (``relative_to="max"``), so one outlier cannot flip a confident
   belief.
4. :func:`temper`: multiply by the window's reliability ``w`` in [0, 1] (a power likelihood
   ``p(x | k)^w``); ``w = 0`` is no information.

Missing windows are all-NaN rows throughout (the filter treats them as predict-only steps).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "posterior_to_loglik",
    "novelty_loglik_ratio",
    "combine_new_hypothesis",
    "floor_loglik",
    "temper",
    "measurement_loglik",
]


def _as_table(a, name: str, n_cols: int | None = None) -> tuple[np.ndarray, bool]:
    """2-d float copy of `a` (a 1-d input is one row); also returns whether it was 1-d."""
    arr = np.array(a, dtype=float, copy=True)
    one = arr.ndim == 1
    if one:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] == 0:
        raise ValueError(f"{name} must be a (n, K) array (or one row of K values), got shape {np.shape(a)}")
    if n_cols is not None and arr.shape[1] != n_cols:
        raise ValueError(f"{name} must have {n_cols} columns, got {arr.shape[1]}")
    nan = np.isnan(arr)
    partial = nan.any(axis=1) & ~nan.all(axis=1)
    if partial.any():
        raise ValueError(
            f"{name} row {int(np.flatnonzero(partial)[0])} mixes NaN with numbers; use an all-NaN "
            f"row for a missing window"
        )
    if np.any(arr == np.inf):
        raise ValueError(f"{name} contains +inf")
    return arr, one


def _out(arr: np.ndarray, one: bool) -> np.ndarray:
    return arr[0] if one else arr


def posterior_to_loglik(proba, class_prior, *, atol: float = 1e-6) -> np.ndarray:
    """Classifier posteriors to scaled log-likelihoods: ``log p(k | x) - log pi_k``.

    By Bayes' rule ``p(x | k) = p(k | x) p(x) / pi_k``; the factor ``p(x)`` is common to all
    classes of one window and cancels in the filter. Zero probabilities give ``-inf`` (bound
    them afterwards with :func:`floor_loglik`).

    Parameters
    ----------
    proba : array_like, shape (n, K) or (K,)
        Rows of class probabilities (``predict_proba``, columns in ``classes_`` order); all-NaN
        rows are missing windows and stay all NaN.
    class_prior : array_like, shape (K,)
        Class frequencies of the training set (positive, sum to 1).
    atol : float
        Tolerance on row sums.

    Returns
    -------
    ndarray, shape like `proba`
        Natural-log scaled likelihoods; each finite row satisfies
        ``logsumexp(row + log pi) = 0``.
    """
    P, one = _as_table(proba, "proba")
    prior = np.array(class_prior, dtype=float)
    if prior.shape != (P.shape[1],):
        raise ValueError(f"class_prior must have one entry per column of proba ({P.shape[1]}), got shape {prior.shape}")
    if not np.all(np.isfinite(prior)) or np.any(prior <= 0) or abs(prior.sum() - 1) > atol:
        raise ValueError(f"class_prior must be positive and sum to 1, got {prior}")
    ok = ~np.isnan(P).all(axis=1)
    if np.any(P[ok] < 0) or np.any(P[ok] > 1 + atol):
        raise ValueError("proba must lie in [0, 1]")
    sums = P[ok].sum(axis=1)
    if np.any(np.abs(sums - 1) > atol):
        raise ValueError(f"proba rows must sum to 1 (found a row summing to {sums[np.argmax(np.abs(sums - 1))]!r})")
    with np.errstate(divide="ignore"):
        out = np.log(np.clip(P, 0.0, None)) - np.log(prior)[None, :]
    return _out(out, one)


def novelty_loglik_ratio(mahalanobis_sq, dof: int, *, inflation: float = 3.0) -> np.ndarray:
    """Log-likelihood ratio "new" versus "known" from a squared Mahalanobis distance.

    Known terrain: the features are Gaussian ``N(mu, Sigma)`` (the novelty model), so
    ``d^2 = (x - mu)^T Sigma^{-1} (x - mu)`` is chi-square with `dof` degrees of freedom. New
    terrain: a broad Gaussian around the same centre, ``N(mu, k^2 Sigma)`` with ``k`` =
    `inflation` > 1. The ratio of the two densities is

        log p(x | new) - log p(x | known) = 0.5 d^2 (1 - 1 / k^2) - dof log k,

    an absolute scale (no classifier posterior involved); it is 0 at
    ``d^2 = 2 dof log k / (1 - 1 / k^2)`` (for k = 3 and dof = 6: 14.8, the 97.8 % chi-square
    quantile) and grows linearly beyond.

    Parameters
    ----------
    mahalanobis_sq : array_like, shape (n,)
        Squared Mahalanobis distances (>= 0; NaN = missing, stays NaN).
    dof : int
        Feature dimension.
    inflation : float
        Scale factor k > 1 of the "new" density.

    Returns
    -------
    ndarray, shape (n,)
    """
    d2 = np.asarray(mahalanobis_sq, dtype=float)
    if np.any(d2[~np.isnan(d2)] < 0) or np.any(np.isinf(d2)):
        raise ValueError("mahalanobis_sq must be finite and >= 0 (NaN for missing windows)")
    if isinstance(dof, bool) or not isinstance(dof, (int, np.integer)) or dof < 1:
        raise ValueError(f"dof must be a positive integer (the feature dimension), got {dof!r}")
    k = float(inflation)
    if not (np.isfinite(k) and k > 1):
        raise ValueError(f"inflation must be > 1, got {inflation!r}")
    return 0.5 * d2 * (1.0 - 1.0 / k**2) - dof * np.log(k)


def _logsumexp_rows(a: np.ndarray) -> np.ndarray:
    m = a.max(axis=1, keepdims=True)
    m_safe = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore", under="ignore"):
        return (np.log(np.exp(a - m_safe).sum(axis=1, keepdims=True)) + m_safe)[:, 0]


def combine_new_hypothesis(class_loglik, new_loglik, *, class_prior=None) -> np.ndarray:
    """Append the "new terrain" column on a common scale with the known classes.

    The known classes' likelihoods are relative; fix their scale so that their prior-weighted
    mixture is the known-terrain density: ``log p(x | k) - log p(x | known)`` with
    ``p(x | known) = sum_k pi_k p(x | k)``, i.e. subtract ``logsumexp(class_loglik + log pi)``
    per row (a no-op for rows from :func:`posterior_to_loglik`). The new column is
    ``new_loglik = log p(x | new) - log p(x | known)``, a log-likelihood ratio with an absolute
    scale (for a Gaussian novelty model of the features with d dimensions and a broad
    alternative, e.g. ``0.5 * mahalanobis**2 - c``).

    Parameters
    ----------
    class_loglik : array_like, shape (n, K)
        Scaled log-likelihoods of the known classes; all-NaN rows = classifier missing.
    new_loglik : array_like, shape (n,)
        Log-likelihood ratio of "new" versus "known" (nats); NaN = novelty model missing.
    class_prior : array_like, shape (K,), optional
        Prior of the known classes; default uniform.

    Returns
    -------
    ndarray, shape (n, K + 1)
        Columns: the classes, then "new". A row with only the classifier missing gets 0 for every
        known class (uninformative among them); a row with only the novelty score missing gets 0
        for "new" (ratio 1: uninformative about novelty); both missing gives an all-NaN row.
    """
    C, one = _as_table(class_loglik, "class_loglik")
    n, K = C.shape
    r = np.array(new_loglik, dtype=float).reshape(-1)
    if r.shape != (n,):
        raise ValueError(f"new_loglik must have one value per row of class_loglik ({n}), got shape {np.shape(new_loglik)}")
    if np.any(r == np.inf):
        raise ValueError("new_loglik contains +inf")
    if class_prior is None:
        log_prior = np.full(K, -np.log(K))
    else:
        prior = np.asarray(class_prior, dtype=float)
        if prior.shape != (K,) or np.any(prior <= 0) or not np.all(np.isfinite(prior)):
            raise ValueError(f"class_prior must have {K} positive entries, got {class_prior!r}")
        log_prior = np.log(prior / prior.sum())
    cls_missing = np.isnan(C).all(axis=1)
    new_missing = np.isnan(r)
    out = np.empty((n, K + 1))
    known = ~cls_missing
    norm = _logsumexp_rows(C[known] + log_prior[None, :])
    with np.errstate(invalid="ignore"):
        rel = C[known] - np.where(np.isfinite(norm), norm, 0.0)[:, None]
    out[known, :K] = rel
    out[cls_missing, :K] = 0.0
    out[:, K] = np.where(new_missing, 0.0, r)
    out[cls_missing & new_missing] = np.nan
    return _out(out, one)


def floor_loglik(loglik, floor: float = 0.05, *, relative_to: str = "max") -> np.ndarray:
    """Mix each likelihood with a small floor, bounding the influence of one window.

    In likelihood space, per row ``L' = (1 - eps) L + eps * r``, with ``r = max(L)``
    (``relative_to="max"``) or ``r = mean(L)`` (``"mean"``). Computed in log space:
    ``l' = m + log((1 - eps) exp(l - m) + eps * r / exp(m))`` with ``m = max(l)``. The ratio of
    any two floored likelihoods lies in ``[eps, 1 / eps]`` for ``"max"`` (at most
    ``log(1 / eps)`` nats of log-odds per window), ``[eps / K, K / eps]``-ish for ``"mean"``.
    ``-inf`` entries become finite; all-NaN rows stay NaN; all ``-inf`` rows stay all ``-inf``
    (the filter rejects them). ``eps = 0`` returns the input.

    Parameters
    ----------
    loglik : array_like, shape (n, H) or (H,)
    floor : float
        ``eps`` in [0, 1).
    relative_to : {"max", "mean"}

    Returns
    -------
    ndarray, shape like `loglik`
    """
    eps = float(floor)
    if not (0.0 <= eps < 1.0):
        raise ValueError(f"floor must be in [0, 1), got {floor!r}")
    if relative_to not in ("max", "mean"):
        raise ValueError(f"relative_to must be 'max' or 'mean', got {relative_to!r}")
    L, one = _as_table(loglik, "loglik")
    if eps == 0.0:
        return _out(L, one)
    m = L.max(axis=1, keepdims=True)
    ok = np.isfinite(m[:, 0])
    with np.errstate(under="ignore", over="ignore"):  # a spread beyond the float range: e -> 0
        e = np.exp(L[ok] - m[ok])
    ref = 1.0 if relative_to == "max" else e.mean(axis=1, keepdims=True)
    L[ok] = m[ok] + np.log((1.0 - eps) * e + eps * ref)
    return _out(L, one)


def temper(loglik, weight) -> np.ndarray:
    """Reliability tempering: ``loglik * weight`` (a power likelihood ``L^w``).

    Parameters
    ----------
    loglik : array_like, shape (n, H) or (H,)
    weight : float or array_like, shape (n,)
        Reliability in [0, 1] per row. ``w = 0`` gives an all-zero row (no information: the
        filter's update equals a predict step up to rounding); ``-inf * 0`` is taken as 0.
        All-NaN rows stay NaN.

    Returns
    -------
    ndarray, shape like `loglik`
    """
    L, one = _as_table(loglik, "loglik")
    w = np.array(weight, dtype=float).reshape(-1)
    if w.size == 1:
        w = np.full(L.shape[0], w[0])
    if w.shape != (L.shape[0],):
        raise ValueError(f"weight must be a scalar or one value per row ({L.shape[0]}), got shape {np.shape(weight)}")
    if not np.all(np.isfinite(w)) or np.any(w < 0) or np.any(w > 1):
        raise ValueError("weight must lie in [0, 1] (0 = no information, 1 = full trust)")
    zero = w == 0
    with np.errstate(invalid="ignore"):
        out = L * w[:, None]
    out[zero & ~np.isnan(L).all(axis=1)] = 0.0
    return _out(out, one)


def measurement_loglik(proba, class_prior, *, new_loglik=None, floor: float = 0.05,
                       reliability=None) -> np.ndarray:
    """The recommended chain: :func:`posterior_to_loglik`, then :func:`combine_new_hypothesis`
    (when `new_loglik` is given), :func:`floor_loglik` and :func:`temper` (when `reliability`
    is given).

    Parameters
    ----------
    proba : array_like, shape (n, K)
        Classifier posteriors.
    class_prior : array_like, shape (K,)
        Training class frequencies.
    new_loglik : array_like, shape (n,), optional
        ``log p(x | new) - log p(x | known)`` (e.g. :func:`novelty_loglik_ratio`).
    floor : float
        ``eps`` of :func:`floor_loglik`.
    reliability : float or array_like, shape (n,), optional
        Weights in [0, 1] (e.g. ``DisturbanceObserver.window_reliability``).

    Returns
    -------
    ndarray, shape (n, K) or (n, K + 1)
        Rows ready for ``TerrainFilter.update`` (columns: classes, then "new").
    """
    ll = posterior_to_loglik(proba, class_prior)
    one = ll.ndim == 1
    if new_loglik is not None:
        ll = combine_new_hypothesis(np.atleast_2d(ll), np.atleast_1d(new_loglik), class_prior=class_prior)
    ll = floor_loglik(np.atleast_2d(ll), floor)
    if reliability is not None:
        ll = temper(ll, reliability)
    return ll[0] if one else ll
