"""TerrainFilter: exact Bayes (brute force), missing/rejected steps, validation, growth."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from terrainest.filters.hmm import hmm_filter, stationary_distribution, sticky_transition_matrix
from terrainest.filters.terrain_filter import TerrainFilter


def _brute_force_streaming(p0, A, L):
    """p(z_t | y_1..y_t) where z_0 ~ p0 is the state before the first step (all paths)."""
    T, K = L.shape
    out = []
    for t in range(T):
        probs = np.zeros(K)
        for path in itertools.product(range(K), repeat=t + 2):  # z_0 .. z_{t+1}
            w = p0[path[0]]
            for s in range(1, t + 2):
                w *= A[path[s - 1], path[s]]
                row = L[s - 1]
                if not np.isnan(row).all():
                    w *= np.exp(row[path[s]])
            probs[path[-1]] += w
        out.append(probs / probs.sum())
    return np.array(out)


@pytest.mark.parametrize("seed", range(5))
def test_streaming_filter_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    classes = ["a", "b"]
    H = 3
    A = rng.dirichlet(np.ones(H), size=H)
    p0 = rng.dirichlet(np.ones(H))
    L = rng.normal(scale=3.0, size=(5, H))
    L[rng.random((5, H)) < 0.15] = -np.inf
    L[np.isneginf(L).all(axis=1), 1] = 0.5
    L[rng.random(5) < 0.2] = np.nan
    f = TerrainFilter(classes, transition_matrix=A, initial_probs=p0)
    got = []
    for row in L:
        f.update(None if np.isnan(row).all() and seed % 2 else row)
        got.append(f.posterior)
    ref = _brute_force_streaming(p0, A, L)
    np.testing.assert_allclose(np.array(got), ref, atol=1e-10, rtol=0)
    # the streaming filter is hmm_filter started one transition later
    post = hmm_filter(p0 @ A, A, L)
    np.testing.assert_allclose(np.array(got), post.filtered_probs, atol=1e-12)
    assert f.marginal_loglik == pytest.approx(post.marginal_loglik, abs=1e-10)


def test_update_none_is_exactly_a_predict_step():
    rng = np.random.default_rng(1)
    f1 = TerrainFilter(["x", "y", "z"], expected_duration=4.0, dt=1.0)
    f2 = TerrainFilter(["x", "y", "z"], expected_duration=4.0, dt=1.0)
    for _ in range(3):
        row = rng.normal(size=4)
        f1.update(row)
        f2.update(row)
    assert f1.update(None) is False
    f2.predict()
    np.testing.assert_array_equal(f1.posterior, f2.posterior)
    assert f1.update(np.full(4, np.nan)) is False
    f2.predict()
    np.testing.assert_array_equal(f1.posterior, f2.posterior)
    assert f1.n_missing == 2 and f1.last_status == "missing"
    assert f1.n_steps == f2.n_steps == 5


def test_all_neginf_is_rejected_and_reported():
    f = TerrainFilter(["x", "y"], p_stay=0.9)
    g = TerrainFilter(["x", "y"], p_stay=0.9)
    f.update([0.0, -2.0, -5.0])
    g.update([0.0, -2.0, -5.0])
    assert f.update([-np.inf] * 3) is False
    g.predict()
    np.testing.assert_array_equal(f.posterior, g.posterior)
    assert f.n_rejected == 1 and f.last_status == "rejected"
    assert f.update([0.0, -np.inf, -np.inf]) is True
    np.testing.assert_allclose(f.posterior, [1.0, 0.0, 0.0])
    assert f.log_posterior[0] == 0.0 and np.isneginf(f.log_posterior[1])
    assert f.map == "x"


def test_defaults_hypotheses_and_uniform_start():
    f = TerrainFilter(["sand", "floor"])
    assert f.hypotheses == ("sand", "floor", "new")
    np.testing.assert_allclose(f.posterior, np.ones(3) / 3)
    np.testing.assert_allclose(np.diag(f.transition_matrix), np.exp(-1.5 / 10.0))
    g = TerrainFilter(["sand", "floor"], new_terrain=False)
    assert g.hypotheses == ("sand", "floor")
    assert g.transition_matrix.shape == (2, 2)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(classes=["a", "a"]), "unique"),
        (dict(classes=["a", ""]), "non-empty"),
        (dict(classes=["a", "new"]), "reserved"),
        (dict(classes=[]), "at least one"),
        (dict(classes="ab"), "sequence"),
        (dict(classes=["a", "b"], transition_matrix=np.ones((3, 3))), "row-stochastic"),
        (dict(classes=["a", "b"], transition_matrix=np.eye(2)), r"\(3, 3\)"),
        (dict(classes=["a", "b"], transition_matrix=np.eye(3), p_stay=0.9), "either"),
        (dict(classes=["a", "b"], initial_probs=[0.5, 0.5]), "one entry per state"),
        (dict(classes=["a", "b"], p_stay=0.0), "p_stay"),
    ],
)
def test_construction_errors(kwargs, match):
    classes = kwargs.pop("classes")
    with pytest.raises(ValueError, match=match):
        TerrainFilter(classes, **kwargs)


def test_update_errors():
    f = TerrainFilter(["a", "b"])
    with pytest.raises(ValueError, match="one value per hypothesis"):
        f.update([0.0, 1.0])
    with pytest.raises(ValueError, match="mixes NaN"):
        f.update([0.0, np.nan, 1.0])
    with pytest.raises(ValueError, match=r"\+inf"):
        f.update([0.0, np.inf, 1.0])
    np.testing.assert_allclose(f.posterior, np.ones(3) / 3)  # failed updates change nothing
    assert f.n_steps == 0


def test_add_class_moves_new_mass_and_grows_matrix():
    f = TerrainFilter(["a", "b"], p_stay=0.8, initial_probs=[0.5, 0.3, 0.2])
    f.update([-5.0, -5.0, 0.0])
    before = f.posterior
    f.add_class("c")
    assert f.hypotheses == ("a", "b", "c", "new")
    np.testing.assert_allclose(f.posterior, [before[0], before[1], before[2], 0.0])
    np.testing.assert_allclose(f.transition_matrix, sticky_transition_matrix(4, p_stay=0.8, new_state=3))
    f.reset()
    np.testing.assert_allclose(f.posterior, [0.5, 0.3, 0.2, 0.0])
    with pytest.raises(ValueError, match="unique"):
        f.add_class("a")
    g = TerrainFilter(["a"], transition_matrix=np.eye(2))
    with pytest.raises(ValueError, match="grown"):
        g.add_class("b")
    g.add_class("b", transition_matrix=np.eye(3))
    assert g.hypotheses == ("a", "b", "new")
    h = TerrainFilter(["a"], new_terrain=False)
    h.add_class("b")
    np.testing.assert_allclose(h.posterior, [1.0, 0.0])


def test_reset_restores_initial_state():
    f = TerrainFilter(["a", "b"])
    f.update([0.0, -1.0, -3.0])
    f.update(None)
    f.reset()
    np.testing.assert_array_equal(f.posterior, np.ones(3) / 3)
    assert (f.n_steps, f.n_missing, f.n_rejected, f.marginal_loglik) == (0, 0, 0, 0.0)


def _extreme_stream(n, H, seed):
    rng = np.random.default_rng(seed)
    L = rng.normal(scale=1e4, size=(n, H))
    L[rng.random((n, H)) < 0.3] = -np.inf
    L[rng.random((n, H)) < 0.01] = -1e300
    L[rng.random(n) < 0.05] = np.nan
    return L


def test_extreme_stream_stays_a_distribution():
    f = TerrainFilter([f"c{i}" for i in range(5)], p_stay=0.99)
    for row in _extreme_stream(20000, 6, 2):
        f.update(row)
        p = f.posterior
        assert np.all(np.isfinite(p)) and p.min() >= 0 and abs(p.sum() - 1) < 1e-12


@pytest.mark.slow
def test_million_streaming_updates_stay_finite_and_normalised():
    f = TerrainFilter([f"c{i}" for i in range(11)], p_stay=0.99)
    worst = 0.0
    for k, row in enumerate(_extreme_stream(10**6, 12, 3)):
        f.update(row)
        if k % 97 == 0:
            p = f.posterior
            assert np.all(np.isfinite(p)) and p.min() >= 0
            worst = max(worst, abs(p.sum() - 1))
    assert worst < 1e-12
    assert np.all(np.isfinite(f.posterior))


def test_batch_run_equals_streaming_updates():
    rng = np.random.default_rng(9)
    L = rng.normal(scale=2.0, size=(50, 4))
    L[rng.random(50) < 0.1] = np.nan
    L[rng.random(50) < 0.05] = -np.inf
    f, g = TerrainFilter(["a", "b", "c"]), TerrainFilter(["a", "b", "c"])
    f.update(L[0])
    g.update(L[0])
    post = f.run(L[1:])
    for row in L[1:]:
        g.update(row)
    np.testing.assert_allclose(f.posterior, g.posterior, atol=1e-12)
    assert (f.n_steps, f.n_missing, f.n_rejected) == (g.n_steps, g.n_missing, g.n_rejected)
    assert f.marginal_loglik == pytest.approx(g.marginal_loglik, abs=1e-9)
    assert post.filtered_probs.shape == (49, 4)


def test_stationary_initial_belief_is_kept_by_predict_steps_and_follows_added_classes():
    f = TerrainFilter(["a", "b", "c"], p_stay=0.9, new_entry_weight=0.2, initial_probs="stationary")
    pi = stationary_distribution(f.transition_matrix)
    np.testing.assert_allclose(f.posterior, pi)
    assert pi[-1] < pi[0]
    for _ in range(50):
        f.update(None)
    np.testing.assert_allclose(f.posterior, pi, atol=1e-12)
    f.add_class("d")
    f.reset()
    np.testing.assert_allclose(f.posterior, stationary_distribution(f.transition_matrix),
                               atol=1e-12)
    uniform = TerrainFilter(["a", "b"], p_stay=0.9, initial_probs="stationary")
    # new_entry_weight 1: doubly stochastic, so the stationary belief is uniform
    np.testing.assert_allclose(uniform.posterior, 1.0 / 3.0)
    with pytest.raises(ValueError, match="stationary"):
        TerrainFilter(["a", "b"], initial_probs="uniform")
