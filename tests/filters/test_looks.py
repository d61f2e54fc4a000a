"""The look of a never-seen terrain held per visit (terrainest.filters.looks)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import logsumexp

from terrainest.filters import hmm_filter, sticky_transition_matrix
from terrainest.filters.looks import look_prior, new_loglik, predict_look_counts, predict_looks, urn_looks


def _expanded_model(A: np.ndarray, prior: np.ndarray, keep: float) -> np.ndarray:
    """Transition matrix over the known classes and one (new, look) state per look."""
    K = A.shape[0] - 1
    C = prior.size
    B = np.zeros((K + C, K + C))
    B[:K, :K] = A[:K, :K]
    B[:K, K:] = A[:K, [K]] * prior[None, :]
    B[K:, :K] = A[[K], :K]
    B[K:, K:] = A[K, K] * (keep * np.eye(C) + (1 - keep) * prior[None, :])
    return B


@pytest.mark.parametrize("seed, keep", [(0, 1.0), (1, 1.0), (2, 1.0), (3, 0.7), (4, 0.0)])
def test_one_sensor_equals_the_expanded_hmm(seed, keep):
    """Filtering the look alongside the terrain is exact Bayes on the expanded model."""
    rng = np.random.default_rng(seed)
    K, T = 4, 60
    A = sticky_transition_matrix(K + 1, p_stay=0.9)
    pi = rng.dirichlet(np.ones(K))
    log_prior = look_prior(pi, 0.6)
    L_known = rng.normal(0, 2, size=(T, K))
    L_looks = rng.normal(0, 2, size=(T, K + 1))
    p = np.full(K + 1, 1.0 / (K + 1))

    B = _expanded_model(A, np.exp(log_prior), keep)
    p0 = np.concatenate([p[:K], p[K] * np.exp(log_prior)])
    brute = hmm_filter(p0 @ B, B, np.concatenate([L_known, L_looks], axis=1))

    log_q = None
    for t in range(T):
        stay, enter = p[K] * A[K, K], p[:K] @ A[:K, K]
        q_pred = predict_looks(log_q, log_prior, stay, enter, keep)
        ll_new, log_q = new_loglik(q_pred, L_looks[t])
        w = (p @ A) * np.exp(np.append(L_known[t], ll_new))
        p = w / w.sum()
        f = brute.filtered_probs[t]
        np.testing.assert_allclose(p[:K], f[:K], atol=1e-10)
        np.testing.assert_allclose(p[K], f[K:].sum(), atol=1e-10)
        np.testing.assert_allclose(np.exp(log_q), f[K:] / f[K:].sum(), atol=1e-9)


def test_at_the_prior_it_is_the_per_window_mixture():
    """With class log-likelihoods = posterior / prior, the first window scores
    log(rho + (1 - rho) exp(l_none))."""
    rng = np.random.default_rng(0)
    pi = rng.dirichlet(np.ones(5))
    post = rng.dirichlet(np.ones(5))
    l_none, rho = 1.7, 0.4
    looks = np.append(np.log(post / pi), l_none)
    ll, log_q = new_loglik(predict_looks(None, look_prior(pi, rho), 0.0, 1.0), looks)
    assert ll == pytest.approx(np.log(rho + (1 - rho) * np.exp(l_none)), abs=1e-12)
    assert logsumexp(log_q) == pytest.approx(0.0, abs=1e-12)


def test_the_look_is_learnt_and_relaxes_to_the_prior():
    """Windows that all look like class 1 concentrate the belief there; the mass entering "new"
    from known classes pulls it back towards the prior."""
    pi = np.full(3, 1 / 3)
    log_prior = look_prior(pi, 0.5)
    log_q = None
    for _ in range(10):
        q_pred = predict_looks(log_q, log_prior, 0.99, 0.01)
        _, log_q = new_loglik(q_pred, np.array([-3.0, 2.0, -3.0, 0.0]))
    assert np.exp(log_q)[1] > 0.99
    relaxed = predict_looks(log_q, log_prior, 1.0, 1.0)  # half the mass is a fresh terrain
    np.testing.assert_allclose(np.exp(relaxed), 0.5 * np.exp(log_q) + 0.5 * np.exp(log_prior))
    # no mass in "new": the look restarts from the prior; nothing entering: unchanged
    np.testing.assert_array_equal(predict_looks(log_q, log_prior, 0.0, 1.0), log_prior)
    np.testing.assert_array_equal(predict_looks(log_q, log_prior, 1.0, 0.0), log_q)


def test_a_sensor_that_cannot_see_novelty_has_no_like_none_look():
    lp = look_prior([1.0, 3.0], 1.0)
    assert lp[-1] == -np.inf
    np.testing.assert_allclose(np.exp(lp), [0.25, 0.75, 0.0])
    ll, log_q = new_loglik(lp, np.array([0.5, -0.5, 40.0]))
    assert np.isfinite(ll) and log_q[-1] == -np.inf  # "like none" evidence is ignored


def test_a_look_drawn_afresh_every_window_is_the_per_window_mixture():
    pi = np.array([0.2, 0.3, 0.5])
    log_prior = look_prior(pi, 0.5)
    log_q = np.log([0.9, 0.05, 0.03, 0.02])
    np.testing.assert_allclose(predict_looks(log_q, log_prior, 0.7, 0.3, keep=0.0), log_prior)
    with pytest.raises(ValueError, match="keep"):
        predict_looks(log_q, log_prior, 0.7, 0.3, keep=1.5)


@pytest.mark.parametrize("prior, rho, match", [
    ([], 0.5, "class_prior"), ([0.5, np.nan], 0.5, "class_prior"), ([-1.0, 2.0], 0.5, "class_prior"),
    ([[0.5, 0.5]], 0.5, "class_prior"), ([0.5, 0.5], 1.5, "look_alike"), ([0.5, 0.5], -0.1, "look_alike"),
])
def test_bad_look_priors_are_refused(prior, rho, match):
    with pytest.raises(ValueError, match=match):
        look_prior(prior, rho)


# -- a never-seen terrain's mix of looks (Polya urn) ---------------------------------------------
def _urn_visit(log_prior, L, alpha, weights=None):
    """Sum of the "new" log-likelihoods of one visit's windows `L` (T, C) under the urn."""
    counts, total = None, 0.0
    for t, row in enumerate(L):
        c = predict_look_counts(counts, log_prior.size, 1.0 if t else 0.0, 0.0)
        ll, log_q = new_loglik(urn_looks(log_prior, c, alpha), row)
        total += ll
        counts = c + (1.0 if weights is None else weights[t]) * np.exp(log_q)
    return total


def _dirichlet_multinomial(seq, p, alpha):
    from scipy.special import gammaln

    n = np.bincount(seq, minlength=p.size)
    return float(gammaln(alpha) - gammaln(alpha + len(seq)) + np.sum(gammaln(alpha * p + n) - gammaln(alpha * p)))


@pytest.mark.parametrize("alpha", [0.3, 2.0, 20.0])
def test_urn_with_hard_looks_is_the_dirichlet_multinomial(alpha):
    """When every window's look is known, the urn's predictives multiply to the closed-form
    Dirichlet-multinomial probability of the look sequence."""
    rng = np.random.default_rng(1)
    log_prior = look_prior([0.2, 0.5, 0.3], 0.7)
    seq = rng.integers(0, 4, size=25)
    L = np.full((25, 4), -np.inf)
    L[np.arange(25), seq] = 0.0
    got = _urn_visit(log_prior, L, alpha)
    assert got == pytest.approx(_dirichlet_multinomial(seq, np.exp(log_prior), alpha), abs=1e-10)


def test_urn_with_soft_looks_is_close_to_enumerating_every_look_sequence():
    """With uncertain looks the counts grow by the look posterior (an assumed-density step):
    over six windows, within 0.35 nats of the exact marginal likelihood (every one of the 3^6
    look sequences, weighted by its Dirichlet-multinomial probability), and unbiased."""
    import itertools

    rng = np.random.default_rng(0)
    log_prior = look_prior([0.5, 0.5], 0.6)
    p = np.exp(log_prior)
    errors = []
    for _ in range(20):
        L = rng.normal(scale=1.5, size=(6, 3))
        exact = logsumexp([_dirichlet_multinomial(np.array(seq), p, 2.0) + L[np.arange(6), seq].sum()
                           for seq in itertools.product(range(3), repeat=6)])
        errors.append(_urn_visit(log_prior, L, 2.0) - exact)
    assert np.max(np.abs(errors)) < 0.35 and abs(np.mean(errors)) < 0.05


def test_urn_limits_and_arguments():
    rng = np.random.default_rng(2)
    log_prior = look_prior([0.4, 0.6], 0.5)
    L = rng.normal(size=(10, 3))
    # a huge concentration draws every window's look from the prior: the per-window mixture
    per_window = sum(logsumexp(log_prior + row) for row in L)
    assert _urn_visit(log_prior, L, 1e12) == pytest.approx(per_window, abs=1e-8)
    # counts of a visit that is left: what stays keeps its share, what enters starts afresh
    np.testing.assert_allclose(predict_look_counts(np.array([2.0, 1.0, 1.0]), 3, 0.3, 0.1),
                               [1.5, 0.75, 0.75])
    np.testing.assert_array_equal(predict_look_counts(np.ones(3), 3, 0.0, 0.5), np.zeros(3))
    np.testing.assert_array_equal(predict_look_counts(None, 3, 0.9, 0.1), np.zeros(3))
    np.testing.assert_allclose(np.exp(urn_looks(log_prior, np.zeros(3), 2.0)), np.exp(log_prior))
    for bad in (0.0, -1.0, np.inf, np.nan):
        with pytest.raises(ValueError, match="concentration"):
            urn_looks(log_prior, np.zeros(3), bad)
