"""Pure HMM inference: brute-force enumeration, smoothing, edge rows, transition matrices."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from terrainest.filters.hmm import (
    check_transition_matrix,
    fixed_lag_smoother,
    hmm_filter,
    hmm_smoother,
    p_stay,
    stationary_distribution,
    sticky_transition_matrix,
)


def _random_model(rng, K, T, *, p_missing=0.2, p_neginf=0.1):
    p0 = rng.dirichlet(np.ones(K))
    A = rng.dirichlet(np.ones(K), size=K)
    L = rng.normal(scale=2.0, size=(T, K))
    L[rng.random((T, K)) < p_neginf] = -np.inf
    L[np.isneginf(L).all(axis=1), 0] = 0.0  # keep every row informative here
    L[rng.random(T) < p_missing] = np.nan
    return p0, A, L


def _path_weights(p0, A, L):
    """All state paths of length T with their unnormalised joint weights (brute force)."""
    T, K = L.shape
    paths = np.array(list(itertools.product(range(K), repeat=T)))
    w = p0[paths[:, 0]].copy()
    for t in range(1, T):
        w *= A[paths[:, t - 1], paths[:, t]]
    for t in range(T):
        if not np.isnan(L[t]).all():
            w *= np.exp(L[t, paths[:, t]])
    return paths, w


def _marginals(paths, w, t, K):
    out = np.array([w[paths[:, t] == k].sum() for k in range(K)])
    return out / out.sum()


@pytest.mark.parametrize("seed", range(6))
def test_filter_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    K, T = 3, 6
    p0, A, L = _random_model(rng, K, T)
    post = hmm_filter(p0, A, L)
    for t in range(T):
        paths, w = _path_weights(p0, A, L[: t + 1])
        np.testing.assert_allclose(post.filtered_probs[t], _marginals(paths, w, t, K), atol=1e-10, rtol=0)
    paths, w = _path_weights(p0, A, L)
    assert post.marginal_loglik == pytest.approx(math.log(w.sum()), abs=1e-10)
    np.testing.assert_array_equal(post.missing, np.isnan(L).all(axis=1))
    assert not post.rejected.any()
    np.testing.assert_allclose(post.predicted_probs[0], p0, atol=1e-15)


@pytest.mark.parametrize("seed", range(4))
def test_smoother_equals_brute_force_marginals(seed):
    rng = np.random.default_rng(100 + seed)
    K, T = 3, 6
    p0, A, L = _random_model(rng, K, T)
    sm = hmm_smoother(p0, A, L)
    paths, w = _path_weights(p0, A, L)
    for t in range(T):
        np.testing.assert_allclose(sm.smoothed_probs[t], _marginals(paths, w, t, K), atol=1e-10, rtol=0)
    np.testing.assert_allclose(sm.smoothed_probs[-1], sm.filtered_probs[-1], atol=1e-12)


def test_fixed_lag_limits_and_intermediate_lag():
    rng = np.random.default_rng(7)
    K, T = 4, 12
    p0, A, L = _random_model(rng, K, T)
    full = hmm_smoother(p0, A, L)
    for lag in (T - 1, T, 50):
        fl = fixed_lag_smoother(p0, A, L, lag)
        np.testing.assert_allclose(fl.smoothed_probs, full.smoothed_probs, atol=1e-12)
    np.testing.assert_allclose(fixed_lag_smoother(p0, A, L, 0).smoothed_probs, full.filtered_probs,
                               atol=1e-12)
    lag = 3
    fl = fixed_lag_smoother(p0, A, L, lag)
    for t in range(T):
        stop = min(t + lag, T - 1) + 1
        ref = hmm_smoother(p0, A, L[:stop]).smoothed_probs[t]
        np.testing.assert_allclose(fl.smoothed_probs[t], ref, atol=1e-12)
    with pytest.raises(ValueError, match="lag"):
        fixed_lag_smoother(p0, A, L, -1)


def test_all_neginf_row_is_rejected_like_a_missing_row():
    rng = np.random.default_rng(3)
    p0, A, L = _random_model(rng, 3, 8, p_missing=0.0, p_neginf=0.0)
    L_rej = L.copy()
    L_rej[4] = -np.inf
    L_mis = L.copy()
    L_mis[4] = np.nan
    a, b = hmm_filter(p0, A, L_rej), hmm_filter(p0, A, L_mis)
    np.testing.assert_array_equal(a.filtered_probs, b.filtered_probs)
    assert a.rejected.tolist() == [False] * 4 + [True] + [False] * 3
    assert b.missing[4] and not b.rejected.any()
    assert a.marginal_loglik == b.marginal_loglik
    sa, sb = hmm_smoother(p0, A, L_rej), hmm_smoother(p0, A, L_mis)
    np.testing.assert_allclose(sa.smoothed_probs, sb.smoothed_probs, atol=1e-14)


def test_conflicting_measurement_is_rejected_not_nan():
    # Identity transitions and a certain start in state 0: a row ruling out state 0 conflicts.
    A = np.eye(3)
    p0 = np.array([1.0, 0.0, 0.0])
    L = np.array([[0.0, 1.0, 2.0], [-np.inf, 0.0, 0.0], [0.0, -1.0, -1.0]])
    post = hmm_filter(p0, A, L)
    assert post.rejected.tolist() == [False, True, False]
    assert np.all(np.isfinite(post.filtered_probs))
    np.testing.assert_allclose(post.filtered_probs, np.tile(p0, (3, 1)))


def test_none_rows_in_a_list_are_missing():
    rng = np.random.default_rng(5)
    p0, A, L = _random_model(rng, 3, 5, p_missing=0.0)
    rows = [L[0], None, L[2], None, L[4]]
    L_nan = L.copy()
    L_nan[[1, 3]] = np.nan
    a, b = hmm_filter(p0, A, rows), hmm_filter(p0, A, L_nan)
    np.testing.assert_array_equal(a.filtered_probs, b.filtered_probs)
    assert a.missing.tolist() == [False, True, False, True, False]


def test_invalid_log_likelihoods_raise():
    p0, A = np.ones(2) / 2, np.eye(2)
    with pytest.raises(ValueError, match="mixes NaN"):
        hmm_filter(p0, A, [[0.0, np.nan]])
    with pytest.raises(ValueError, match=r"\+inf"):
        hmm_filter(p0, A, [[0.0, np.inf]])
    with pytest.raises(ValueError, match="shape"):
        hmm_filter(p0, A, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="one value per state"):
        hmm_filter(p0, A, [[0.0, 1.0], [0.0]])
    with pytest.raises(ValueError, match="initial_probs"):
        hmm_filter([0.7, 0.7], A, np.zeros((2, 2)))


def test_transition_matrix_validation():
    with pytest.raises(ValueError, match="row-stochastic"):
        check_transition_matrix([[0.5, 0.4], [0.5, 0.5]])
    with pytest.raises(ValueError, match="square"):
        check_transition_matrix(np.ones((2, 3)) / 3)
    with pytest.raises(ValueError, match="non-negative"):
        check_transition_matrix([[1.5, -0.5], [0.5, 0.5]])
    with pytest.raises(ValueError, match=r"\(3, 3\)"):
        check_transition_matrix(np.eye(2), 3)


@pytest.mark.slow  # 37 s: in .ci/run's slow tests
def test_million_extreme_steps_stay_finite_and_normalised():
    rng = np.random.default_rng(11)
    T, K = 10**6, 4
    L = rng.normal(scale=1e3, size=(T, K))
    L[rng.random((T, K)) < 0.2] = -np.inf
    L[rng.random((T, K)) < 0.01] = 1e300
    L[rng.random((T, K)) < 0.01] = -1e300
    L[rng.random(T) < 0.01] = np.nan
    L[rng.random(T) < 0.01] = -np.inf
    A = sticky_transition_matrix(K, p_stay=0.999)
    post = hmm_filter(np.ones(K) / K, A, L)
    assert np.all(np.isfinite(post.filtered_probs))
    assert np.all(post.filtered_probs >= 0)
    np.testing.assert_allclose(post.filtered_probs.sum(axis=1), 1.0, atol=1e-12)
    assert post.rejected.sum() >= 0.009 * T


def test_sticky_transition_matrix():
    A = sticky_transition_matrix(5, expected_duration=10.0, dt=1.5)
    np.testing.assert_allclose(A.sum(axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.diag(A), math.exp(-0.15))
    off = A[~np.eye(5, dtype=bool)]
    np.testing.assert_allclose(off, (1 - math.exp(-0.15)) / 4)
    np.testing.assert_allclose(A.sum(axis=0), 1.0, atol=1e-15)  # doubly stochastic

    G = sticky_transition_matrix(4, expected_duration=10.0, dt=1.5, method="geometric", new_state=3,
                                 new_entry_weight=0.5)
    np.testing.assert_allclose(G.sum(axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.diag(G), 0.85)
    # from a known class: two known targets weight 1, "new" weight 0.5
    np.testing.assert_allclose(G[0, 1:], 0.15 * np.array([1, 1, 0.5]) / 2.5)
    np.testing.assert_allclose(G[3, :3], 0.05)  # from "new": uniform over known
    # geometric: the discrete dwell time has mean dt / (1 - p) = expected_duration
    assert 1.5 / (1 - p_stay(10.0, 1.5, method="geometric")) == pytest.approx(10.0)
    np.testing.assert_array_equal(sticky_transition_matrix(1, p_stay=0.5), [[1.0]])
    np.testing.assert_allclose(np.diag(sticky_transition_matrix(3, p_stay=0.9)), 0.9)


def test_sticky_transition_matrix_errors():
    with pytest.raises(ValueError, match="n_states"):
        sticky_transition_matrix(0)
    with pytest.raises(ValueError, match="p_stay"):
        sticky_transition_matrix(3, p_stay=1.5)
    with pytest.raises(ValueError, match="expected_duration"):
        p_stay(-1.0, 1.0)
    with pytest.raises(ValueError, match="dt"):
        p_stay(1.0, 0.0)
    with pytest.raises(ValueError, match="geometric"):
        p_stay(1.0, 2.0, method="geometric")
    with pytest.raises(ValueError, match="method"):
        p_stay(1.0, 0.5, method="linear")


@pytest.mark.parametrize("seed", range(5))
def test_stationary_distribution_is_where_predict_steps_converge(seed):
    rng = np.random.default_rng(seed)
    A = rng.dirichlet(np.ones(5), size=5)
    pi = stationary_distribution(A)
    assert np.all(pi >= 0) and pi.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(pi @ A, pi, atol=1e-12)
    p = np.full(5, 0.2)
    for _ in range(2000):
        p = p @ A
    np.testing.assert_allclose(pi, p, atol=1e-10)


def test_stationary_distribution_of_sticky_matrices():
    A = sticky_transition_matrix(4, p_stay=0.9, new_state=3)  # doubly stochastic: uniform
    np.testing.assert_allclose(stationary_distribution(A), 0.25, atol=1e-12)
    B = sticky_transition_matrix(4, p_stay=0.9, new_state=3, new_entry_weight=0.3)
    pi = stationary_distribution(B)
    np.testing.assert_allclose(pi @ B, pi, atol=1e-12)
    assert pi[3] < pi[0] and pi[0] == pytest.approx(pi[1]) == pytest.approx(pi[2])
    with pytest.raises(ValueError):
        stationary_distribution(np.ones((2, 3)))


def test_map_index_calls_new_only_when_more_probable_than_not():
    from terrainest.filters import map_index
    spread = np.array([0.12, 0.13, 0.11, 0.14, 0.5])  # known terrains split the rest
    assert int(np.argmax(spread)) == 4 and map_index(spread, new_state=4) == 3
    assert map_index(np.array([0.1, 0.1, 0.1, 0.1, 0.6]), new_state=4) == 4
    assert map_index(np.array([0.5, 0.2, 0.3]), new_state=2) == 0
    assert map_index(spread) == 4  # without a new state: the plain arg max
    # the decision is the belief's arg max whenever "new" is not the arg max
    rng = np.random.default_rng(0)
    for p in rng.dirichlet(np.ones(5), 200):
        best = int(np.argmax(p))
        got = map_index(p, new_state=4)
        assert got == best if best != 4 or p[4] > 0.5 else got == int(np.argmax(p[:4]))


@pytest.mark.parametrize("probs, new_state, msg", [
    (np.array([0.5, np.nan, 0.5]), 2, "NaN"),
    (np.zeros((2, 2, 2)), None, "shape"),
    (np.array([0.2, 0.8]), 2, "new_state"),
    (np.array([0.2, 0.8]), 1.0, "new_state"),
])
def test_map_index_refuses_bad_input(probs, new_state, msg):
    from terrainest.filters import map_index
    with pytest.raises(ValueError, match=msg):
        map_index(probs, new_state)
