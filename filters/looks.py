"""The look of a never-seen terrain, held for as long as the robot stays on it.

Under the "new terrain" hypothesis a sensor sees the new terrain either like one known class
``k`` (probability ``look_alike * prior_k``) or like none of them (``1 - look_alike``). Drawn
afresh every window (`terrainest.measurement.FeatureNovelty` alone), a sensor that sees a
never-seen terrain as "floor" in every window votes against "new" in every window, and its votes
add up. But the look is a property of the terrain: a carpet that feels like floor to the leg feels
like floor all the way across. Held per visit, the look ``c`` is a latent of the "new" state, and
its belief ``q`` (given "new") is filtered alongside the terrain:

- predict: ``q^ = (s q' + e prior) / (s + e)``, with ``s = p(new) A[new, new]`` the mass that
  stays on the new terrain and ``e = sum_k p(k) A[k, new]`` the mass that enters a new one
  (drawing its look from the prior); ``q' = kappa q + (1 - kappa) prior`` when the look is kept
  from one window to the next only with probability ``kappa`` (`keep`);
- the likelihood of "new" for the window: ``log sum_c q^_c exp(l_c)``, with ``l_c`` the window's
  log-likelihood under look ``c`` (class ``k``'s for "like k", the novelty evidence for "like
  none");
- update: ``q_c propto q^_c exp(l_c)``.

For one sensor this is exact Bayes on the expanded hidden Markov model whose states are the known
classes and one state per (new, look) pair (looks redrawn from the prior with probability
``1 - kappa`` per step) (validated against `terrainest.filters.hmm_filter` on
that model, tests/filters/test_looks.py). Several sensors' looks are independent a priori; the
belief is kept as a product of per-sensor beliefs, which is exact until probability re-enters
"new" while some is already there (the mixture of the old belief and the prior is then replaced
by its per-sensor marginals: assumed-density filtering).

At the prior, ``log sum_c prior_c exp(l_c) = log(rho + (1 - rho) exp(l_none))`` when the class
log-likelihoods are posteriors divided by the training prior (``sum_k prior_k exp(l_k) = 1``):
the per-window look-alike mixture, so the first window on a new terrain is scored as before.
"""

from __future__ import annotations

import numpy as np

__all__ = ["look_prior", "predict_looks", "new_loglik", "predict_look_counts", "urn_looks"]


def look_prior(class_prior, look_alike: float) -> np.ndarray:
    """Log prior of the looks ``[like class 0, ..., like class K-1, like none]``, shape (K + 1,).

    Parameters
    ----------
    class_prior : array_like, shape (K,)
        Training prior of the known classes (normalised here).
    look_alike : float
        Probability in [0, 1] that a new terrain looks like a known one to this sensor (1: the
        sensor cannot tell new terrain, "like none" is impossible).
    """
    pi = np.asarray(class_prior, dtype=float)
    rho = float(look_alike)
    if pi.ndim != 1 or pi.size == 0 or not np.isfinite(pi).all() or (pi < 0).any() or pi.sum() <= 0:
        raise ValueError(f"class_prior must be a non-empty vector of non-negative numbers, got {pi!r}")
    if not (0.0 <= rho <= 1.0):
        raise ValueError(f"look_alike must be in [0, 1], got {look_alike!r}")
    p = np.append(rho * pi / pi.sum(), 1.0 - rho)
    with np.errstate(divide="ignore"):
        return np.log(p)


def _mix(a: np.ndarray, b: np.ndarray, wa: float, wb: float) -> np.ndarray:
    """``log(wa exp(a) + wb exp(b)) - log(wa + wb)`` for non-negative weights, not both 0."""
    if not (wb > 0):
        return a.copy()
    if not (wa > 0):
        return b.copy()
    total = wa + wb
    return np.logaddexp(np.log(wa / total) + a, np.log(wb / total) + b)


def predict_looks(log_q: np.ndarray | None, log_prior: np.ndarray, stay: float,
                  enter: float, keep: float = 1.0) -> np.ndarray:
    """Predicted log belief over the looks given "new", shape (K + 1,).

    Parameters
    ----------
    log_q : ndarray, shape (K + 1,), or None
        Filtered log belief after the last window (None: at the prior).
    log_prior : ndarray, shape (K + 1,)
        From `look_prior`.
    stay, enter : float
        Predicted probability mass that stays in "new" and that enters it from known classes.
    keep : float
        Probability in [0, 1] that the look is kept from one window to the next on the same
        terrain (1: held for the whole visit; 0: drawn afresh every window, which makes the
        likelihood of "new" the per-window look-alike mixture).
    """
    if not (0.0 <= keep <= 1.0):
        raise ValueError(f"keep must be in [0, 1], got {keep!r}")
    if log_q is None or not (stay > 0):
        return log_prior.copy()
    held = _mix(log_q, log_prior, keep, 1.0 - keep)
    return _mix(held, log_prior, stay, enter)


def new_loglik(log_q_pred: np.ndarray, loglik_looks: np.ndarray) -> tuple[float, np.ndarray]:
    """The window's log-likelihood of "new" and the updated log belief over the looks.

    Parameters
    ----------
    log_q_pred : ndarray, shape (K + 1,)
        From `predict_looks`.
    loglik_looks : ndarray, shape (K + 1,)
        The window's log-likelihood under each look (finite; tempered already if wanted).

    Returns
    -------
    loglik : float
        ``log sum_c q^_c exp(l_c)``.
    log_q : ndarray, shape (K + 1,)
        ``log q^ + l - loglik`` (a normalised log belief).
    """
    a = log_q_pred + loglik_looks
    top = float(a.max())
    if not np.isfinite(top):  # every look impossible (-inf), or one certain (+inf)
        return top, np.full(a.shape, 0.0 if top > 0 else -np.inf)
    ll = top + float(np.log(np.exp(a - top).sum()))  # scipy's logsumexp costs 0.5 ms a call here
    return ll, a - ll


# -- a never-seen terrain's mix of looks ---------------------------------------------------------
# A look held for the whole visit (`predict_looks` with keep = 1) fits a sensor that sees the new
# terrain as one known class. A sensor may instead see it as a mix: to the leg, carpet is floor in
# some windows and brick in others. Then the terrain has a latent mix ``theta`` of looks, drawn
# from ``Dirichlet(alpha prior)`` when the robot enters it, and every window's look is drawn from
# ``theta``. Given the (soft) counts ``n`` of the looks seen on this visit, the next window's look
# is ``(alpha prior + n) / (alpha + sum n)`` (the Polya urn); the counts grow by each window's
# look posterior times its weight, and are scaled by ``s / (s + e)`` on prediction (the mass that
# stays on the visit; what enters starts with no counts). With hard looks and a single visit
# this is the Dirichlet-multinomial predictive, exact (validated against its closed-form
# marginal likelihood, tests/filters/test_looks.py); with soft looks, adding the posterior to the
# counts is an assumed-density step, checked against enumeration of every look sequence there.
# ``alpha`` large draws every window's look from the prior (the per-window look-alike mixture);
# ``alpha`` small soon follows the visit's own mix.


def predict_look_counts(counts: np.ndarray | None, n_looks: int, stay: float,
                        enter: float) -> np.ndarray:
    """Soft counts of the looks seen on the current visit, predicted: shape (K + 1,).

    Parameters
    ----------
    counts : ndarray, shape (K + 1,), or None
        Counts after the last window (None: no visit yet).
    n_looks : int
        K + 1.
    stay, enter : float
        Predicted probability mass that stays in "new" and that enters it from known classes.
    """
    if counts is None or not (stay > 0):
        return np.zeros(n_looks)
    return np.asarray(counts, dtype=float) * (stay / (stay + max(enter, 0.0)))


def urn_looks(log_prior: np.ndarray, counts: np.ndarray, concentration: float) -> np.ndarray:
    """Predicted log belief over the next window's look, ``log((alpha prior + n) / (alpha +
    sum n))``, shape (K + 1,).

    Parameters
    ----------
    log_prior : ndarray, shape (K + 1,)
        From `look_prior`.
    counts : ndarray, shape (K + 1,)
        From `predict_look_counts` (non-negative).
    concentration : float
        ``alpha`` > 0 of the Dirichlet law of the visit's mix of looks.
    """
    alpha = float(concentration)
    if not (np.isfinite(alpha) and alpha > 0):
        raise ValueError(f"concentration must be a positive number, got {concentration!r}")
    counts = np.asarray(counts, dtype=float)
    with np.errstate(divide="ignore"):
        return np.log(alpha * np.exp(log_prior) + counts) - np.log(alpha + counts.sum())
