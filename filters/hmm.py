"""Discrete hidden Markov model inference as pure functions over arrays (dynamax style).

The hidden state ``z_t`` in ``{0, ..., K-1}`` (the terrain hypothesis) evolves as a Markov chain
with ``transition_matrix[i, j] = p(z_{t+1} = j | z_t = i)`` (rows are the "from" states, the
filterpy/dynamax convention), starts from ``initial_probs = p(z_0)`` and emits at every step a
measurement summarised by its log-likelihoods ``log_likelihoods[t, k] = log p(y_t | z_t = k)``
(defined up to an additive constant per row, which only shifts `marginal_loglik`).

Conventions
-----------
* Time step ``t`` is predicted from ``t - 1`` with ``p_pred = transition_matrix.T @ p_filt``;
  ``predicted_probs[0] = initial_probs`` (no transition before the first measurement, as in
  dynamax). The streaming :class:`terrainest.filters.terrain_filter.TerrainFilter` applies a
  transition before every measurement, so it equals ``hmm_filter`` started from
  ``initial_probs @ transition_matrix``.
* A row that is all NaN (or ``None`` in a list) is a missing measurement: a predict-only step
  (``missing[t]`` is True).
* ``-inf`` entries are allowed (that hypothesis is ruled out). A row that rules out every
  hypothesis with non-zero predicted probability (in particular an all ``-inf`` row) carries no
  usable information: it is treated as missing and reported in ``rejected[t]``, never propagated
  as NaN. It contributes nothing to `marginal_loglik`.
* NaN mixed with numbers in one row, or ``+inf``, is a ValueError.

All computations are in log space with max-subtraction before exponentiating: the forward pass
multiplies the predicted probabilities by ``exp(l_t - max(l_t))`` and renormalises, falling back
to a log-domain step when that product underflows; the backward passes run fully in the log
domain.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = [
    "HMMPosterior",
    "HMMSmoothed",
    "ForwardStep",
    "forward_step",
    "hmm_filter",
    "hmm_smoother",
    "fixed_lag_smoother",
    "p_stay",
    "sticky_transition_matrix",
    "stationary_distribution",
    "map_index",
    "check_transition_matrix",
    "check_probabilities",
    "check_log_likelihoods",
]

#: Below this normaliser the linear-domain forward step recomputes in the log domain.
_TINY = 1e-280


class HMMPosterior(NamedTuple):
    """Result of :func:`hmm_filter`.

    Attributes
    ----------
    marginal_loglik : float
        ``log p(y_{1:T})`` in nats (sum over informative steps of the log normalisers).
    filtered_probs : ndarray, shape (T, K)
        ``p(z_t | y_{1:t})``; every row is a distribution.
    predicted_probs : ndarray, shape (T, K)
        ``p(z_t | y_{1:t-1})``; row 0 is the initial distribution.
    missing : ndarray of bool, shape (T,)
        Steps without a measurement (all-NaN rows): predict-only.
    rejected : ndarray of bool, shape (T,)
        Steps whose measurement ruled out every hypothesis still possible (e.g. all ``-inf``);
        treated as no information.
    """

    marginal_loglik: float
    filtered_probs: np.ndarray
    predicted_probs: np.ndarray
    missing: np.ndarray
    rejected: np.ndarray


class HMMSmoothed(NamedTuple):
    """Result of :func:`hmm_smoother` and :func:`fixed_lag_smoother`.

    The fields of :class:`HMMPosterior` plus ``smoothed_probs`` (T, K): ``p(z_t | y_{1:T})`` for
    the smoother, ``p(z_t | y_{1:min(t+lag, T-1)})`` for the fixed-lag smoother.
    """

    marginal_loglik: float
    filtered_probs: np.ndarray
    predicted_probs: np.ndarray
    smoothed_probs: np.ndarray
    missing: np.ndarray
    rejected: np.ndarray


# ---------------------------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------------------------
def check_probabilities(probs, n_states: int | None = None, *, name: str = "initial_probs",
                        atol: float = 1e-8) -> np.ndarray:
    """Validate a probability vector (finite, non-negative, sums to 1 within `atol`).

    Returns a float copy renormalised to sum exactly to 1 (up to rounding).
    """
    p = np.array(probs, dtype=float, copy=True)
    if p.ndim != 1 or p.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-d array of probabilities, got shape {p.shape}")
    if n_states is not None and p.size != n_states:
        raise ValueError(f"{name} must have one entry per state ({n_states}), got {p.size}")
    if not np.all(np.isfinite(p)) or np.any(p < 0):
        raise ValueError(f"{name} must be finite and non-negative, got {p}")
    total = p.sum()
    if abs(total - 1.0) > atol:
        raise ValueError(f"{name} must sum to 1 (got {total!r}); normalise it first")
    return p / total


def check_transition_matrix(transition_matrix, n_states: int | None = None, *,
                            atol: float = 1e-8) -> np.ndarray:
    """Validate a row-stochastic (K, K) transition matrix; return a float copy.

    Raises ValueError when it is not square, has the wrong size, has negative or non-finite
    entries, or a row does not sum to 1 within `atol` (rows are the "from" states).
    """
    A = np.array(transition_matrix, dtype=float, copy=True)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise ValueError(f"transition_matrix must be a square (K, K) array, got shape {A.shape}")
    if n_states is not None and A.shape[0] != n_states:
        raise ValueError(
            f"transition_matrix must be ({n_states}, {n_states}) (one row and column per "
            f"hypothesis), got {A.shape}"
        )
    if not np.all(np.isfinite(A)) or np.any(A < 0):
        raise ValueError("transition_matrix must have finite, non-negative entries")
    sums = A.sum(axis=1)
    bad = np.flatnonzero(np.abs(sums - 1.0) > atol)
    if bad.size:
        raise ValueError(
            f"transition_matrix must be row-stochastic (rows are 'from' states and sum to 1); "
            f"row {int(bad[0])} sums to {sums[bad[0]]!r}"
        )
    return A / sums[:, None]


def check_log_likelihoods(log_likelihoods, n_states: int) -> tuple[np.ndarray, np.ndarray]:
    """Validate a (T, K) log-likelihood table.

    Parameters
    ----------
    log_likelihoods : array_like, shape (T, K), or a sequence of length-K rows / None
        ``None`` rows and all-NaN rows are missing measurements.
    n_states : int
        K.

    Returns
    -------
    loglik : ndarray, shape (T, K)
        Float copy; missing rows are all NaN.
    missing : ndarray of bool, shape (T,)
    """
    if isinstance(log_likelihoods, np.ndarray):
        L = np.array(log_likelihoods, dtype=float, copy=True)
    else:
        rows = list(log_likelihoods)
        L = np.full((len(rows), n_states), np.nan)
        for t, row in enumerate(rows):
            if row is None:
                continue
            r = np.asarray(row, dtype=float)
            if r.shape != (n_states,):
                raise ValueError(
                    f"log_likelihoods[{t}] must have one value per state ({n_states}), "
                    f"got shape {r.shape}"
                )
            L[t] = r
    if L.ndim != 2 or L.shape[1] != n_states:
        raise ValueError(
            f"log_likelihoods must have shape (T, {n_states}) (one column per state), got {L.shape}"
        )
    nan = np.isnan(L)
    missing = nan.all(axis=1)
    partial = nan.any(axis=1) & ~missing
    if partial.any():
        t = int(np.flatnonzero(partial)[0])
        raise ValueError(
            f"log_likelihoods row {t} mixes NaN with numbers; use an all-NaN row (or None) for a "
            f"missing measurement and -inf for a ruled-out state"
        )
    if np.any(L == np.inf):
        t = int(np.flatnonzero((L == np.inf).any(axis=1))[0])
        raise ValueError(f"log_likelihoods row {t} contains +inf; log-likelihoods must be < +inf")
    return L, missing


# ---------------------------------------------------------------------------------------------
# transition matrices
# ---------------------------------------------------------------------------------------------
def p_stay(expected_duration: float, dt: float, *, method: str = "exponential") -> float:
    """Probability of staying on the same terrain for one step of `dt` seconds.

    Parameters
    ----------
    expected_duration : float
        Expected time on one terrain (s), > 0.
    dt : float
        Time between filter steps (s), > 0.
    method : {"exponential", "geometric"}
        ``"exponential"``: ``exp(-dt / expected_duration)``, the exact discretisation of a
        continuous-time switching process with rate ``1 / expected_duration`` (valid for any dt).
        ``"geometric"``: ``1 - dt / expected_duration``, for which the discrete chain's geometric
        dwell time has mean exactly ``expected_duration`` (``dt / (1 - p)``); requires
        ``dt < expected_duration``. The two agree to first order in ``dt / expected_duration``.

    Returns
    -------
    float in (0, 1)
    """
    tau = float(expected_duration)
    dt = float(dt)
    if not (math.isfinite(tau) and tau > 0):
        raise ValueError(f"expected_duration must be a positive number of seconds, got {expected_duration!r}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    if method == "exponential":
        return math.exp(-dt / tau)
    if method == "geometric":
        if dt >= tau:
            raise ValueError(
                f"method='geometric' needs dt < expected_duration (got dt={dt}, "
                f"expected_duration={tau}); use method='exponential'"
            )
        return 1.0 - dt / tau
    raise ValueError(f"method must be 'exponential' or 'geometric', got {method!r}")


_p_stay_from_duration = p_stay


def sticky_transition_matrix(n_states: int, *, p_stay: float | None = None,
                             expected_duration: float = 10.0, dt: float = 1.5,
                             method: str = "exponential", new_state: int | None = None,
                             new_entry_weight: float = 1.0) -> np.ndarray:
    """Sticky (K, K) transition matrix: stay with `p_stay`, otherwise jump elsewhere.

    ``A[i, i] = p_stay``; the off-diagonal mass ``1 - p_stay`` of row i is spread over the other
    states in proportion to weights that are 1 for every state except `new_state`, whose weight
    is `new_entry_weight` (so ``new_entry_weight < 1`` makes entering "new terrain" rarer than
    switching to a known one). With ``new_entry_weight = 1`` the matrix is symmetric and doubly
    stochastic (the uniform distribution is stationary).

    Parameters
    ----------
    n_states : int
        K >= 1 (K = 1 gives ``[[1.0]]``).
    p_stay : float, optional
        Probability of staying, in (0, 1]; default derived from `expected_duration` and `dt` by
        :func:`p_stay` with `method`.
    expected_duration, dt : float
        Expected time on one terrain and step length (s).
    method : {"exponential", "geometric"}
        See :func:`p_stay`.
    new_state : int, optional
        Index of the "new terrain" state (e.g. ``K - 1``), or None.
    new_entry_weight : float
        Relative weight (>= 0) of jumping into `new_state`.

    Returns
    -------
    ndarray, shape (K, K)
        Row-stochastic; rows are "from" states.
    """
    if isinstance(n_states, bool) or not isinstance(n_states, (int, np.integer)) or n_states < 1:
        raise ValueError(f"n_states must be a positive integer, got {n_states!r}")
    K = int(n_states)
    if p_stay is None:
        ps = _p_stay_from_duration(expected_duration, dt, method=method)
    else:
        ps = float(p_stay)
        if not (0.0 < ps <= 1.0):
            raise ValueError(f"p_stay must be in (0, 1], got {p_stay!r}")
    if K == 1:
        return np.ones((1, 1))
    w = np.ones(K)
    if new_state is not None:
        if not (-K <= int(new_state) < K):
            raise ValueError(f"new_state must index one of the {K} states, got {new_state!r}")
        nw = float(new_entry_weight)
        if not (math.isfinite(nw) and nw >= 0):
            raise ValueError(f"new_entry_weight must be a finite number >= 0, got {new_entry_weight!r}")
        w[int(new_state)] = nw
    A = np.empty((K, K))
    for i in range(K):
        wi = w.copy()
        wi[i] = 0.0
        total = wi.sum()
        if total > 0:
            A[i] = (1.0 - ps) * wi / total
            A[i, i] = ps
        else:  # nowhere else to go (K = 2 with new_entry_weight = 0, from the known state)
            A[i] = 0.0
            A[i, i] = 1.0
    return A


# ---------------------------------------------------------------------------------------------
# inference
# ---------------------------------------------------------------------------------------------
def stationary_distribution(transition_matrix) -> np.ndarray:
    """The stationary distribution ``pi = pi A`` of a row-stochastic transition matrix.

    The belief that predict steps alone converge to: where the terrain process spends its time
    in the long run, which is the natural belief before any measurement. Uniform for a doubly
    stochastic matrix (`sticky_transition_matrix` with ``new_entry_weight = 1``); with a smaller
    weight, "new" gets less, with a larger one more. Solved as the least-squares solution of
    ``pi (A - I) = 0``, ``sum(pi) = 1`` (for a chain with several closed classes, where it is
    not unique, one of the stationary distributions). Validated against many predict steps
    from a uniform belief (tests/filters/test_hmm.py).

    Parameters
    ----------
    transition_matrix : array_like, shape (K, K)
        Row-stochastic; rows are "from" states.

    Returns
    -------
    ndarray, shape (K,)
        Non-negative, sums to 1.
    """
    A = check_transition_matrix(transition_matrix)
    K = A.shape[0]
    M = np.vstack([A.T - np.eye(K), np.ones((1, K))])
    b = np.zeros(K + 1)
    b[-1] = 1.0
    pi = np.linalg.lstsq(M, b, rcond=None)[0]
    pi = np.clip(pi, 0.0, None)
    return pi / pi.sum()


def map_index(probs, new_state: int | None = None):
    """The index of the estimated hypothesis under the belief `probs` (H,), or per row of
    beliefs (n, H) (then an int array (n,)).

    Without a new-terrain state, the most probable hypothesis. With one (index `new_state`),
    "new" only when it is more probable than not, else the most probable known one: "new"
    is not one alternative among the known terrains but their complement, so calling it says
    the robot is on *none* of them, which needs ``p(new) > p(some known) = 1 - p(new)``. Under
    a belief spread over the known terrains (a sensor that reads a new run of a known terrain
    as any of them), the plain arg max picks "new" from as little as ``1 / H`` of the mass.
    """
    p = np.asarray(probs, dtype=float)
    if p.ndim not in (1, 2) or p.shape[-1] == 0 or np.isnan(p).any():
        raise ValueError(f"probs must be a belief (H,) or beliefs (n, H) without NaN, got shape "
                         f"{p.shape}" + (" with NaN" if p.size and np.isnan(p).any() else ""))
    if new_state is not None and not (isinstance(new_state, (int, np.integer))
                                      and 0 <= new_state < p.shape[-1]):
        raise ValueError(f"new_state must be an index in [0, {p.shape[-1]}), got {new_state!r}")
    best = np.argmax(p, axis=-1)
    if new_state is not None:
        known = np.argmax(np.where(np.arange(p.shape[-1]) == new_state, -np.inf, p), axis=-1)
        best = np.where((best == new_state) & ~(p[..., new_state] > 0.5), known, best)
    return int(best) if p.ndim == 1 else best


def _logsumexp(a: np.ndarray, axis: int) -> np.ndarray:
    """log(sum(exp(a))) along `axis`, exact for -inf entries, without warnings."""
    m = np.max(a, axis=axis, keepdims=True)
    m_safe = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore", under="ignore", over="ignore", invalid="ignore"):
        s = np.sum(np.exp(a - m_safe), axis=axis, keepdims=True)
        out = np.log(s) + m_safe
    return np.squeeze(out, axis=axis)


def _correct(pred: np.ndarray, row: np.ndarray) -> tuple[np.ndarray | None, float]:
    """Bayes correction of `pred` by log-likelihood `row` (finite max).

    Returns the normalised posterior and ``log sum_k pred_k exp(row_k)``, or ``(None, -inf)``
    when the measurement rules out every state of non-zero predicted probability.
    """
    m = row.max()
    with np.errstate(under="ignore", over="ignore"):
        w = pred * np.exp(row - m)
    s = w.sum()
    if s > _TINY:
        return w / s, math.log(s) + m
    with np.errstate(divide="ignore", under="ignore", over="ignore", invalid="ignore"):
        a = np.log(pred) + row
    am = a.max()
    if not np.isfinite(am):
        return None, -math.inf
    with np.errstate(under="ignore"):
        w = np.exp(a - am)
    s = w.sum()
    return w / s, math.log(s) + am


class ForwardStep(NamedTuple):
    """Result of :func:`forward_step`.

    Attributes
    ----------
    probs : ndarray, shape (K,)
        ``p(z_t | y_{1:t})``; the predicted probabilities when the step was missing or rejected.
    log_normaliser : float
        ``log sum_k pred_k exp(l_k)`` in nats (0 for a missing or rejected step).
    status : str
        ``"updated"``, ``"missing"`` (no measurement) or ``"rejected"`` (the measurement ruled
        out every state of non-zero predicted probability: no information).
    """

    probs: np.ndarray
    log_normaliser: float
    status: str


def forward_step(predicted: np.ndarray, log_likelihood: np.ndarray | None) -> ForwardStep:
    """One Bayes correction of the forward pass, the only one in the code base.

    Parameters
    ----------
    predicted : ndarray, shape (K,)
        ``p(z_t | y_{1:t-1})``, normalised.
    log_likelihood : ndarray, shape (K,), or None
        ``log p(y_t | z_t = k)`` in nats; None or all NaN = no measurement; ``-inf`` allowed.
        Rows are checked by the callers (`check_log_likelihoods`, `TerrainFilter.update`).

    Returns
    -------
    ForwardStep
    """
    if log_likelihood is None:
        return ForwardStep(predicted, 0.0, "missing")
    m = float(np.max(log_likelihood))
    if m != m:
        return ForwardStep(predicted, 0.0, "missing")
    if m == -math.inf:
        return ForwardStep(predicted, 0.0, "rejected")
    with np.errstate(under="ignore", over="ignore"):
        w = predicted * np.exp(log_likelihood - m)
    s = float(w.sum())
    if s > _TINY:
        return ForwardStep(w / s, math.log(s) + m, "updated")
    q, lz = _correct(predicted, log_likelihood)
    if q is None:
        return ForwardStep(predicted, 0.0, "rejected")
    return ForwardStep(q, lz, "updated")


def _forward(p0: np.ndarray, A: np.ndarray, L: np.ndarray, missing: np.ndarray):
    T, K = L.shape
    filt = np.empty((T, K))
    pred = np.empty((T, K))
    rejected = np.zeros(T, dtype=bool)
    logz = 0.0
    p = p0
    for t in range(T):
        if t:
            p = np.dot(p, A)
        pred[t] = p
        step = forward_step(p, None if missing[t] else L[t])
        rejected[t] = step.status == "rejected"
        p = step.probs
        logz += step.log_normaliser
        filt[t] = p
    return logz, filt, pred, rejected


def hmm_filter(initial_probs, transition_matrix, log_likelihoods) -> HMMPosterior:
    """Forward filtering of a discrete HMM in log space.

    Parameters
    ----------
    initial_probs : array_like, shape (K,)
        ``p(z_0)``.
    transition_matrix : array_like, shape (K, K)
        Row-stochastic; ``A[i, j] = p(z_{t+1} = j | z_t = i)``.
    log_likelihoods : array_like, shape (T, K), or a sequence of rows / None
        ``log p(y_t | z_t = k)`` in nats; all-NaN rows or None = no measurement; ``-inf``
        allowed; an all ``-inf`` row is rejected (no information).

    Returns
    -------
    HMMPosterior
    """
    A = check_transition_matrix(transition_matrix)
    K = A.shape[0]
    p0 = check_probabilities(initial_probs, K)
    L, missing = check_log_likelihoods(log_likelihoods, K)
    logz, filt, pred, rejected = _forward(p0, A, L, missing)
    return HMMPosterior(float(logz), filt, pred, missing, rejected)


def _effective_loglik(L: np.ndarray, missing: np.ndarray, rejected: np.ndarray) -> np.ndarray:
    """Log-likelihoods with missing and rejected rows replaced by zeros (no information)."""
    out = L.copy()
    out[missing | rejected] = 0.0
    return out


def _smoothed_from(filt: np.ndarray, log_beta: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", under="ignore"):
        a = np.log(filt) + log_beta
    m = a.max(axis=1, keepdims=True)
    ok = np.isfinite(m[:, 0])
    out = filt.copy()  # degenerate rows (underflow to all zero) keep the filtered belief
    with np.errstate(under="ignore", invalid="ignore"):
        w = np.exp(a[ok] - m[ok])
    out[ok] = w / w.sum(axis=1, keepdims=True)
    return out


def hmm_smoother(initial_probs, transition_matrix, log_likelihoods) -> HMMSmoothed:
    """Forward-backward smoothing: exact ``p(z_t | y_{1:T})``.

    Same arguments and conventions as :func:`hmm_filter`; missing and rejected rows are no
    information in both passes. The backward pass is computed in the log domain,
    ``log beta_t = logsumexp_j(log A[:, j] + l_{t+1, j} + log beta_{t+1, j})``, and
    ``smoothed ∝ filtered * beta``.
    """
    post = hmm_filter(initial_probs, transition_matrix, log_likelihoods)
    A = check_transition_matrix(transition_matrix)
    L, _ = check_log_likelihoods(log_likelihoods, A.shape[0])
    Le = _effective_loglik(L, post.missing, post.rejected)
    T, K = Le.shape
    with np.errstate(divide="ignore"):
        logA = np.log(A)
    log_beta = np.zeros((T, K))
    for t in range(T - 2, -1, -1):
        log_beta[t] = _logsumexp(logA + (Le[t + 1] + log_beta[t + 1])[None, :], axis=1)
        bm = log_beta[t].max()
        if np.isfinite(bm):
            log_beta[t] -= bm  # keep the scale bounded; smoothing only needs beta up to a constant
    smoothed = _smoothed_from(post.filtered_probs, log_beta)
    return HMMSmoothed(post.marginal_loglik, post.filtered_probs, post.predicted_probs, smoothed,
                       post.missing, post.rejected)


def fixed_lag_smoother(initial_probs, transition_matrix, log_likelihoods, lag: int) -> HMMSmoothed:
    """Fixed-lag smoothing: ``p(z_t | y_{1:min(t + lag, T-1)})`` for every t (offline analysis).

    The belief a streaming filter could report `lag` steps late. ``lag = 0`` gives the filtered
    probabilities; ``lag >= T - 1`` gives the full smoother. Cost O(T lag K^2), vectorised over t.

    Parameters
    ----------
    initial_probs, transition_matrix, log_likelihoods
        As in :func:`hmm_filter`.
    lag : int
        Number of future steps used, >= 0.
    """
    if isinstance(lag, bool) or not isinstance(lag, (int, np.integer)) or lag < 0:
        raise ValueError(f"lag must be a non-negative integer number of steps, got {lag!r}")
    post = hmm_filter(initial_probs, transition_matrix, log_likelihoods)
    A = check_transition_matrix(transition_matrix)
    L, _ = check_log_likelihoods(log_likelihoods, A.shape[0])
    Le = _effective_loglik(L, post.missing, post.rejected)
    T, K = Le.shape
    lag = min(int(lag), max(T - 1, 0))
    with np.errstate(divide="ignore"):
        logA = np.log(A)
    log_beta = np.zeros((T, K))
    idx_all = np.arange(T)
    for d in range(lag, 0, -1):
        idx = idx_all[idx_all + d <= T - 1]
        if idx.size == 0:
            continue
        v = Le[idx + d] + log_beta[idx]  # (n, K) over "to" states
        lb = _logsumexp(logA[None, :, :] + v[:, None, :], axis=2)
        m = lb.max(axis=1, keepdims=True)
        log_beta[idx] = lb - np.where(np.isfinite(m), m, 0.0)
    smoothed = _smoothed_from(post.filtered_probs, log_beta)
    return HMMSmoothed(post.marginal_loglik, post.filtered_probs, post.predicted_probs, smoothed,
                       post.missing, post.rejected)
