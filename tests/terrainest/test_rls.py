"""RLS (seed A eqs. 3-6): exactness against closed-form weighted least squares, and P health."""

from __future__ import annotations

import numpy as np
import pytest

from terrainest.models.rls import RLS, RLSState, rls_init, rls_run, rls_step, weighted_lstsq


def _problem(T=300, n=5, n_out=2, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(T, n))
    D = X @ rng.normal(size=(n, n_out)) + 0.1 * rng.normal(size=(T, n_out))
    return X, D


@pytest.mark.parametrize("forgetting", [1.0, 0.99, 0.95])
def test_pure_steps_equal_closed_form_weighted_least_squares(forgetting):
    X, D = _problem()
    state = rls_init(5, 2, beta=1e-4, max_trace=np.inf)
    for x, d in zip(X, D):
        state, _, updated = rls_step(state, x, d, forgetting=forgetting)
        assert updated
    ref = weighted_lstsq(X, D, forgetting=forgetting, beta=1e-4)
    np.testing.assert_allclose(state.W, ref, rtol=0, atol=1e-8 * max(1.0, np.abs(ref).max()))
    # P is the inverse of the weighted autocorrelation plus the decayed prior.
    T = X.shape[0]
    w = forgetting ** np.arange(T - 1, -1, -1)
    R = (X * w[:, None]).T @ X + forgetting**T * 1e-4 * np.eye(5)
    np.testing.assert_allclose(state.P @ R, np.eye(5), atol=1e-7)


def test_closed_form_itself_against_lstsq():
    # The reference is itself checked: forgetting 1 and a vanishing penalty is ordinary least squares.
    X, D = _problem()
    ref = weighted_lstsq(X, D, forgetting=1.0, beta=1e-12)
    ols = np.linalg.lstsq(X, D, rcond=None)[0].T
    np.testing.assert_allclose(ref, ols, atol=1e-10)


def test_prior_and_first_step_by_hand():
    state = rls_init(3, 1, beta=1e-4)
    np.testing.assert_array_equal(state.P, np.eye(3) * 1e4)
    np.testing.assert_array_equal(state.W, np.zeros((1, 3)))
    assert state.max_trace == pytest.approx(3e4)
    x = np.array([1.0, 0.0, 0.0])
    new, y, _ = rls_step(state, x, np.array([2.0]), forgetting=0.99)
    assert y[0] == 0.0
    k = 1e4 / (0.99 + 1e4)  # eq. 4
    assert new.W[0, 0] == pytest.approx(2.0 * k, rel=1e-14)  # eq. 6
    assert new.P[0, 0] == pytest.approx((1e4 - 1e4 * k) / 0.99, rel=1e-12)  # eq. 5
    assert new.P[1, 1] == pytest.approx(1e4 / 0.99, rel=1e-14)  # unexcited direction: forgetting only
    # Forgetting is suspended once it would lift trace(P) above the cap trace(P(0)) = 3e4.
    s = new
    for _ in range(200):
        s, _, _ = rls_step(s, x, np.array([2.0]), forgetting=0.99)
    assert np.trace(s.P) <= 3e4 * (1 + 1e-12)
    assert s.P[1, 1] > 1e4
    assert state.P[0, 0] == 1e4  # pure: input not modified


def test_fast_path_equals_pure_steps():
    X, D = _problem(T=500, n=8, n_out=3, seed=1)
    state = rls_init(8, 3)
    for x, d in zip(X, D):
        state, _, _ = rls_step(state, x, d, forgetting=0.99)
    fast = rls_run(rls_init(8, 3), X, D, forgetting=0.99)
    np.testing.assert_allclose(fast.W, state.W, atol=1e-8)
    np.testing.assert_allclose(fast.P, state.P, rtol=1e-9, atol=1e-9 * np.abs(state.P).max())
    holder = RLS(8, 3)
    holder.partial_fit(X[:200], D[:200]).partial_fit(X[200:], D[200:])
    np.testing.assert_allclose(holder.W, fast.W, atol=1e-10)
    np.testing.assert_allclose(holder.predict(X[:4]), X[:4] @ fast.W.T)


def test_P_exactly_symmetric():
    X, D = _problem(T=2000, n=10, n_out=1, seed=2)
    P = RLS(10).partial_fit(X, D[:, :1]).P
    np.testing.assert_array_equal(P, P.T)


def _health(P, cap):
    assert np.all(np.isfinite(P))
    np.testing.assert_array_equal(P, P.T)
    ev = np.linalg.eigvalsh(P)
    assert ev.min() >= -1e-9 * ev.max()
    assert np.trace(P) <= cap * (1 + 1e-9)


def _inputs(kind, T, n, rng):
    if kind == "zero":
        return np.zeros((T, n))
    if kind == "constant":
        return np.tile(rng.uniform(-1, 1, n), (T, 1))
    if kind == "saturated":  # reservoir-like: states pinned near +/-1 with tiny noise
        return np.sign(rng.normal(size=n)) * (1 - 1e-6 * rng.random((T, n)))
    if kind == "exploding":  # grows geometrically until it overflows to inf
        with np.errstate(over="ignore"):
            g = np.exp(np.linspace(0, 800, T))
        return g[:, None] * rng.uniform(0.5, 1.0, n)[None, :]
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["zero", "constant", "saturated", "exploding"])
def test_P_healthy_over_1e5_steps(kind):
    n, T = 20, 100_000
    rng = np.random.default_rng(3)
    X = _inputs(kind, T, n, rng)
    D = np.ones((T, 1))
    rls = RLS(n, 1, forgetting=0.99, beta=1e-4)
    rls.partial_fit(X, D)
    _health(rls.P, rls.max_trace)
    assert np.all(np.isfinite(rls.W))
    if kind == "zero":
        assert rls.n_skipped == T
        np.testing.assert_array_equal(rls.P, np.eye(n) * 1e4)
    if kind in ("constant", "saturated"):
        assert rls.n_capped > 0  # the guard had work to do
        x = X[-1]
        assert abs(float(rls.predict(x[None])[0, 0]) - 1.0) < 1e-6  # still fits the excited direction
    if kind == "exploding":
        assert rls.n_skipped > 0  # overflowing steps skipped, not propagated


def test_without_guard_P_winds_up():
    # The guard is needed: unguarded, P grows like 0.99^-t in the unexcited directions until
    # rounding (about 1/eps) stops it, far beyond the prior.
    n, T = 20, 30_000
    X = _inputs("constant", T, n, np.random.default_rng(4))
    rls = RLS(n, 1, max_trace=np.inf)
    rls.partial_fit(X, np.ones((T, 1)))
    assert np.trace(rls.P) > 1e6 * (n / 1e-4)  # a million times the prior trace


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["zero", "constant", "saturated", "exploding"])
def test_P_healthy_over_1e6_steps(kind):
    n, chunk = 50, 100_000
    rls = RLS(n, 1)
    for i in range(10):  # 10^6 steps in chunks, to keep memory small
        X = _inputs(kind, chunk, n, np.random.default_rng(5 if kind == "constant" else 5 + i))
        if kind == "exploding":
            X = X if i == 0 else np.full((chunk, n), np.inf)  # overflowed for good
        rls.partial_fit(X, np.ones((chunk, 1)))
    _health(rls.P, rls.max_trace)
    assert np.all(np.isfinite(rls.W))


def test_mixed_excitation_long_run_tracks_and_stays_bounded():
    # Rich input, then none, then rich again: the readout recovers and P stays bounded.
    rng = np.random.default_rng(6)
    n, w = 10, rng.normal(size=10)
    rich = rng.normal(size=(20_000, n))
    X = np.vstack([rich, np.zeros((50_000, n)), np.tile(rich[:1], (20_000, 1)), rich])
    rls = RLS(n, 1)
    rls.partial_fit(X, (X @ w)[:, None])
    _health(rls.P, rls.max_trace)
    np.testing.assert_allclose(rls.W[0], w, atol=1e-8)


@pytest.mark.parametrize(
    "kwargs, word",
    [({"forgetting": 0.0}, "forgetting"), ({"forgetting": 1.5}, "forgetting"),
     ({"forgetting": np.nan}, "forgetting"), ({"beta": 0.0}, "beta"), ({"beta": np.inf}, "beta"),
     ({"max_trace": -1.0}, "max_trace")],
)
def test_bad_parameters(kwargs, word):
    with pytest.raises(ValueError, match=word):
        RLS(4, 1, **kwargs)


def test_bad_shapes():
    with pytest.raises(ValueError, match="n_features"):
        rls_init(0)
    with pytest.raises(ValueError, match="shape"):
        RLS(4, 1).partial_fit(np.zeros((10, 3)), np.zeros((10, 1)))
    assert isinstance(RLS(3).state, RLSState)
