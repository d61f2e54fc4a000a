"""Model outputs to robust log-likelihoods: Bayes inversion, new hypothesis, floor, tempering."""

from __future__ import annotations

import math

import numpy as np
import pytest

from terrainest.filters.hmm import hmm_filter
from terrainest.filters.likelihood import (
    combine_new_hypothesis,
    floor_loglik,
    measurement_loglik,
    novelty_loglik_ratio,
    posterior_to_loglik,
    temper,
)
from terrainest.filters.terrain_filter import TerrainFilter


def _lse(a):
    m = np.max(a)
    return m + math.log(np.exp(a - m).sum())


def test_posterior_to_loglik_hand_values_and_bayes_consistency():
    proba = np.array([[0.6, 0.3, 0.1], [0.0, 0.5, 0.5], [np.nan] * 3])
    prior = np.array([0.5, 0.25, 0.25])
    ll = posterior_to_loglik(proba, prior)
    np.testing.assert_allclose(ll[0], np.log([1.2, 1.2, 0.4]))
    assert ll[1, 0] == -np.inf and ll[1, 1] == pytest.approx(math.log(2.0))
    assert np.isnan(ll[2]).all()
    assert _lse(ll[0] + np.log(prior)) == pytest.approx(0.0, abs=1e-14)
    # One Bayes step from the training prior recovers the classifier's posterior.
    post = hmm_filter(prior, np.eye(3), ll[:1])
    np.testing.assert_allclose(post.filtered_probs[0], proba[0], atol=1e-14)
    np.testing.assert_allclose(posterior_to_loglik(proba[0], prior), ll[0])


def test_posterior_to_loglik_errors():
    prior = np.array([0.5, 0.5])
    with pytest.raises(ValueError, match="sum to 1"):
        posterior_to_loglik([[0.5, 0.6]], prior)
    with pytest.raises(ValueError, match="class_prior"):
        posterior_to_loglik([[0.5, 0.5]], [0.5, 0.4])
    with pytest.raises(ValueError, match="one entry per column"):
        posterior_to_loglik([[0.5, 0.5]], [1.0])
    with pytest.raises(ValueError, match="mixes NaN"):
        posterior_to_loglik([[0.5, np.nan]], prior)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        posterior_to_loglik([[1.5, -0.5]], prior)


def test_combine_new_hypothesis_scale_and_missing_parts():
    C = np.array([[1.0, 0.0, -1.0], [2.0, 2.0, 2.0], [np.nan] * 3, [np.nan] * 3, [0.0, -np.inf, 0.0]])
    r = np.array([0.5, -3.0, 1.0, np.nan, np.nan])
    out = combine_new_hypothesis(C, r)
    assert out.shape == (5, 4)
    norm0 = _lse(C[0] - math.log(3))
    np.testing.assert_allclose(out[0], [1 - norm0, -norm0, -1 - norm0, 0.5])
    np.testing.assert_allclose(out[1], [0.0, 0.0, 0.0, -3.0], atol=1e-14)
    np.testing.assert_array_equal(out[2], [0.0, 0.0, 0.0, 1.0])
    assert np.isnan(out[3]).all()
    assert out[4, 1] == -np.inf and out[4, 3] == 0.0
    # with posterior_to_loglik rows and the same prior the class columns are unchanged
    prior = np.array([0.2, 0.3, 0.5])
    ll = posterior_to_loglik([[0.1, 0.2, 0.7]], prior)
    np.testing.assert_allclose(combine_new_hypothesis(ll, [0.0], class_prior=prior)[0, :3], ll[0], atol=1e-14)
    with pytest.raises(ValueError, match="one value per row"):
        combine_new_hypothesis(C, [0.0])


def test_floor_bounds_log_odds_and_matches_linear_formula():
    rng = np.random.default_rng(0)
    L = rng.normal(scale=30.0, size=(200, 5))
    L[rng.random(L.shape) < 0.2] = -np.inf
    L[L.max(axis=1) == -np.inf, 0] = 0.0
    eps = 0.05
    F = floor_loglik(L, eps)
    assert np.all(np.isfinite(F))
    spread = F.max(axis=1) - F.min(axis=1)
    assert spread.max() <= math.log(1 / eps) + 1e-12
    row = np.array([0.0, -1.0, -np.inf, 2.0])
    Lin = np.exp(row)
    np.testing.assert_allclose(floor_loglik(row, 0.1), np.log(0.9 * Lin + 0.1 * Lin.max()))
    np.testing.assert_allclose(floor_loglik(row, 0.1, relative_to="mean"),
                               np.log(0.9 * Lin + 0.1 * Lin.mean()))
    np.testing.assert_array_equal(floor_loglik(row, 0.0), row)
    special = floor_loglik([[np.nan] * 3, [-np.inf] * 3], 0.1)
    assert np.isnan(special[0]).all() and np.isneginf(special[1]).all()
    with pytest.raises(ValueError, match="floor"):
        floor_loglik(row, 1.0)
    with pytest.raises(ValueError, match="relative_to"):
        floor_loglik(row, 0.1, relative_to="min")


def test_floor_keeps_one_outlier_from_flipping_a_confident_belief():
    good = np.array([0.0, -2.0, -2.0])
    outlier = np.array([-60.0, 0.0, -60.0])  # a bump: the window screams "class b"

    def run(eps):
        f = TerrainFilter(["a", "b"], p_stay=0.95)
        for _ in range(10):
            f.update(floor_loglik(good, eps))
        f.update(floor_loglik(outlier, eps))
        return f.map

    assert run(0.0) == "b"  # exact Bayes on an unbounded likelihood flips
    assert run(0.05) == "a"  # bounded to log(20) = 3 nats, it cannot


def test_temper():
    L = np.array([[0.0, -2.0, -np.inf], [1.0, -1.0, 0.5], [np.nan] * 3])
    out = temper(L, [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(out[0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(out[1], [0.5, -0.5, 0.25])
    assert np.isnan(out[2]).all()
    np.testing.assert_array_equal(temper(L[1], 1.0), L[1])
    f, g = TerrainFilter(["a", "b"]), TerrainFilter(["a", "b"])
    f.update(temper(L[0], 0.0))
    g.predict()
    np.testing.assert_allclose(f.posterior, g.posterior, atol=1e-15)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        temper(L, 1.5)
    with pytest.raises(ValueError, match="one value per row"):
        temper(L, [0.5, 0.5])


def test_novelty_loglik_ratio_is_a_ratio_of_gaussian_densities():
    from scipy.stats import multivariate_normal

    rng = np.random.default_rng(4)
    d = 3
    M = rng.normal(size=(d, d))
    Sigma = M @ M.T + d * np.eye(d)
    mu = rng.normal(size=d)
    x = mu + rng.normal(scale=3.0, size=(20, d))
    diff = x - mu
    d2 = np.einsum("ni,ij,nj->n", diff, np.linalg.inv(Sigma), diff)
    k = 2.5
    ref = multivariate_normal(mu, k**2 * Sigma).logpdf(x) - multivariate_normal(mu, Sigma).logpdf(x)
    np.testing.assert_allclose(novelty_loglik_ratio(d2, d, inflation=k), ref, rtol=1e-10, atol=1e-10)
    crossing = 2 * 6 * math.log(3) / (1 - 1 / 9)
    assert novelty_loglik_ratio([crossing], 6)[0] == pytest.approx(0.0, abs=1e-12)
    assert np.isnan(novelty_loglik_ratio([np.nan], 2)[0])
    with pytest.raises(ValueError, match="inflation"):
        novelty_loglik_ratio([1.0], 2, inflation=1.0)
    with pytest.raises(ValueError, match="mahalanobis_sq"):
        novelty_loglik_ratio([-1.0], 2)


def test_measurement_loglik_chain():
    proba = np.array([[0.7, 0.2, 0.1], [0.1, 0.1, 0.8]])
    prior = np.array([0.3, 0.3, 0.4])
    r = np.array([-1.0, 4.0])
    w = np.array([1.0, 0.5])
    out = measurement_loglik(proba, prior, new_loglik=r, floor=0.1, reliability=w)
    ref = temper(floor_loglik(combine_new_hypothesis(posterior_to_loglik(proba, prior), r,
                                                     class_prior=prior), 0.1), w)
    np.testing.assert_allclose(out, ref)
    assert out.shape == (2, 4)
    one = measurement_loglik(proba[0], prior)
    np.testing.assert_allclose(one, floor_loglik(posterior_to_loglik(proba[0], prior), 0.05))
