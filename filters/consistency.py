"""Consistency checks for filters, shipped for users' own pytest suites.

Continuous filters (Bar-Shalom, Li & Kirubarajan, *Estimation with Applications to Tracking and
Navigation*, 2001, sec. 5.4): for a consistent filter the normalised estimation error squared
``NEES_t = e_t^T P_t^{-1} e_t`` (``e`` = truth - estimate, ``P`` = reported covariance) is
chi-square with ``n`` degrees of freedom, and the normalised innovation squared
``NIS_t = nu_t^T S_t^{-1} nu_t`` is chi-square with ``dim z`` degrees of freedom. Averaged over
``N`` independent Monte Carlo runs, ``N * mean_NEES_t`` is chi-square with ``N n`` degrees of
freedom, so ``mean_NEES_t`` should lie in :func:`chi2_band` for a fraction ``1 - alpha`` of the
time steps.

Discrete posteriors: expected calibration error, Brier score, log loss and a distribution check.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.stats import chi2

__all__ = [
    "nees",
    "nis",
    "chi2_band",
    "ConsistencyResult",
    "check_nees",
    "assert_nees_consistent",
    "check_nis",
    "assert_nis_consistent",
    "expected_calibration_error",
    "brier_score",
    "log_loss",
    "assert_distribution",
]


def nees(errors, covs) -> np.ndarray:
    """Normalised estimation error squared ``e_t^T P_t^{-1} e_t``.

    Parameters
    ----------
    errors : array_like, shape (T, n) or (n,)
        Truth minus estimate.
    covs : array_like, shape (T, n, n) or (n, n)
        Reported covariances (symmetric positive definite); one (n, n) matrix is shared by all t.

    Returns
    -------
    ndarray, shape (T,) (a float for 1-d `errors`)
    """
    e = np.asarray(errors, dtype=float)
    one = e.ndim == 1
    if one:
        e = e[None, :]
    if e.ndim != 2:
        raise ValueError(f"errors must be (T, n) or (n,), got shape {np.shape(errors)}")
    P = np.asarray(covs, dtype=float)
    n = e.shape[1]
    if P.ndim == 2:
        P = np.broadcast_to(P, (e.shape[0], *P.shape))
    if P.shape != (e.shape[0], n, n):
        raise ValueError(f"covs must be ({e.shape[0]}, {n}, {n}) or ({n}, {n}), got shape {np.shape(covs)}")
    if not (np.all(np.isfinite(e)) and np.all(np.isfinite(P))):
        raise ValueError("errors and covs must be finite")
    try:
        sol = np.linalg.solve(P, e[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError as exc:
        raise ValueError("covs must be non-singular (positive definite) matrices") from exc
    out = np.einsum("ti,ti->t", e, sol)
    return float(out[0]) if one else out


def nis(innovations, S) -> np.ndarray:
    """Normalised innovation squared ``nu_t^T S_t^{-1} nu_t`` (same shapes as :func:`nees`)."""
    return nees(innovations, S)


def chi2_band(dof: int, n_runs: int = 1, alpha: float = 0.05) -> tuple[float, float]:
    """Two-sided ``1 - alpha`` band of the average of `n_runs` chi-square(dof) variables.

    ``(chi2.ppf(alpha / 2, dof * n_runs), chi2.ppf(1 - alpha / 2, dof * n_runs)) / n_runs``.
    """
    if dof < 1 or n_runs < 1:
        raise ValueError(f"dof and n_runs must be >= 1, got dof={dof}, n_runs={n_runs}")
    if not (0 < alpha < 1):
        raise ValueError(f"alpha must be in (0, 1), got {alpha!r}")
    k = dof * n_runs
    return float(chi2.ppf(alpha / 2, k) / n_runs), float(chi2.ppf(1 - alpha / 2, k) / n_runs)


class ConsistencyResult(NamedTuple):
    """Outcome of :func:`check_nees` / :func:`check_nis`.

    Attributes
    ----------
    mean : ndarray, shape (T,)
        Average over runs at each step.
    lo, hi : float
        The chi-square band of the average.
    fraction_inside : float
        Fraction of steps whose average lies in the band (expected ``1 - alpha``).
    overall_mean : float
        Average over all runs and steps (expected ``dof``).
    passed : bool
        ``fraction_inside >= min_fraction``.
    """

    mean: np.ndarray
    lo: float
    hi: float
    fraction_inside: float
    overall_mean: float
    passed: bool


def check_nees(values, dof: int, *, alpha: float = 0.05, min_fraction: float = 0.9) -> ConsistencyResult:
    """Check Monte Carlo NEES (or NIS) values against their chi-square band.

    Parameters
    ----------
    values : array_like, shape (n_runs, T)
        NEES of each run at each step (independent runs).
    dof : int
        State dimension n (NEES) or measurement dimension (NIS).
    alpha : float
        Two-sided significance of the band.
    min_fraction : float
        Fraction of steps that must fall in the band (a consistent filter gives ``1 - alpha``
        on average).
    """
    v = np.asarray(values, dtype=float)
    if v.ndim == 1:
        v = v[:, None]
    if v.ndim != 2 or v.size == 0 or not np.all(np.isfinite(v)):
        raise ValueError(f"values must be a finite (n_runs, T) array, got shape {np.shape(values)}")
    lo, hi = chi2_band(dof, v.shape[0], alpha)
    mean = v.mean(axis=0)
    frac = float(np.mean((mean >= lo) & (mean <= hi)))
    return ConsistencyResult(mean, lo, hi, frac, float(v.mean()), frac >= min_fraction)


def assert_nees_consistent(values, dof: int, *, alpha: float = 0.05, min_fraction: float = 0.9) -> ConsistencyResult:
    """:func:`check_nees`, raising AssertionError with a diagnosis when it fails."""
    res = check_nees(values, dof, alpha=alpha, min_fraction=min_fraction)
    if not res.passed:
        side = "overconfident (covariance too small)" if res.overall_mean > dof else "underconfident (covariance too large)"
        raise AssertionError(
            f"average NEES/NIS inside its {100 * (1 - alpha):.0f}% chi-square band "
            f"[{res.lo:.3f}, {res.hi:.3f}] at only {100 * res.fraction_inside:.1f}% of the steps "
            f"(need {100 * min_fraction:.0f}%); overall mean {res.overall_mean:.3f} vs dof {dof}: "
            f"the filter looks {side}"
        )
    return res


check_nis = check_nees
assert_nis_consistent = assert_nees_consistent


def _check_probs_labels(probs, y_true) -> tuple[np.ndarray, np.ndarray]:
    P = np.asarray(probs, dtype=float)
    y = np.asarray(y_true)
    if P.ndim != 2 or P.shape[0] == 0:
        raise ValueError(f"probs must be a non-empty (n, K) array, got shape {P.shape}")
    if y.shape != (P.shape[0],) or not np.issubdtype(y.dtype, np.integer):
        raise ValueError(f"y_true must be ({P.shape[0]},) integer class indices into the columns of probs")
    if y.min() < 0 or y.max() >= P.shape[1]:
        raise ValueError(f"y_true must index the {P.shape[1]} columns of probs")
    if not np.all(np.isfinite(P)):
        raise ValueError("probs must be finite (drop missing rows first)")
    return P, y.astype(int)


def expected_calibration_error(probs, y_true, n_bins: int = 10) -> float:
    """Top-label expected calibration error.

    ``ECE = sum_b (n_b / n) |acc_b - conf_b|`` over equal-width confidence bins
    ``(b / B, (b + 1) / B]`` (bin 0 also holds confidence 0), with ``conf`` = max probability of
    a row and ``acc`` = whether its argmax equals the label (ties go to the first column).
    """
    P, y = _check_probs_labels(probs, y_true)
    if n_bins < 1:
        raise ValueError(f"n_bins must be >= 1, got {n_bins}")
    conf = P.max(axis=1)
    correct = (P.argmax(axis=1) == y).astype(float)
    b = np.clip(np.ceil(conf * n_bins).astype(int) - 1, 0, n_bins - 1)
    ece = 0.0
    n = P.shape[0]
    for k in range(n_bins):
        sel = b == k
        if sel.any():
            ece += sel.sum() / n * abs(correct[sel].mean() - conf[sel].mean())
    return float(ece)


def brier_score(probs, y_true) -> float:
    """Multiclass Brier score ``mean_i sum_k (p_ik - [y_i = k])^2`` (in [0, 2]).

    For K = 2 this is twice scikit-learn's binary ``brier_score_loss(y, p[:, 1])``.
    """
    P, y = _check_probs_labels(probs, y_true)
    onehot = np.zeros_like(P)
    onehot[np.arange(P.shape[0]), y] = 1.0
    return float(np.mean(np.sum((P - onehot) ** 2, axis=1)))


def log_loss(probs, y_true, *, eps: float = 1e-15) -> float:
    """Mean negative log probability of the true class, clipped to ``[eps, 1]`` (nats)."""
    P, y = _check_probs_labels(probs, y_true)
    p = np.clip(P[np.arange(P.shape[0]), y], eps, 1.0)
    return float(-np.mean(np.log(p)))


def assert_distribution(probs, atol: float = 1e-9) -> None:
    """Raise AssertionError unless every row is finite, non-negative and sums to 1 (within atol).

    Parameters
    ----------
    probs : array_like, shape (n, K) or (K,)
    atol : float
    """
    P = np.asarray(probs, dtype=float)
    if P.ndim == 1:
        P = P[None, :]
    if P.ndim != 2:
        raise AssertionError(f"probs must be (n, K) or (K,), got shape {np.shape(probs)}")
    bad = ~np.isfinite(P).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise AssertionError(f"row {i} of probs is not finite: {P[i]}")
    neg = (P < -atol).any(axis=1)
    if neg.any():
        i = int(np.flatnonzero(neg)[0])
        raise AssertionError(f"row {i} of probs has negative entries: {P[i]}")
    s = P.sum(axis=1)
    off = np.abs(s - 1.0) > atol
    if off.any():
        i = int(np.flatnonzero(off)[0])
        raise AssertionError(f"row {i} of probs sums to {s[i]!r}, not 1 (atol={atol})")
