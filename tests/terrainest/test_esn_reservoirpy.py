"""Our reservoir (eq. 1) and RLS (eqs. 3-6) against reservoirpy 0.4.2, the reference implementation.

Convention check (read from reservoirpy 0.4.2's source): ``Reservoir._step`` computes
``(1 - lr) * x + lr * f(W @ x + Win @ u + bias)``, so the bias sits inside the non-linearity and
the leak mixes old state and new activation, exactly as eq. 1. Passing ``W``, ``Win`` and
``bias`` as arrays makes reservoirpy use them as given (``sr``, ``input_scaling`` and the
connectivities then only apply to initialisers). ``RLS`` initialises ``P = I / alpha`` (so
``alpha = beta``), divides the downdated ``P`` by ``forgetting`` each step (eq. 5) and uses the
gain ``P(t) x(t)``, which equals eq. 4's ``P(t-1) x / (lam + x' P(t-1) x)``; ``fit_bias=False``
drops its separately learned bias (seed A's readout has none). Our wind-up guard is disabled
(``max_trace=inf``) because reservoirpy has none.
"""

from __future__ import annotations

import numpy as np
import pytest

rpy_nodes = pytest.importorskip("reservoirpy.nodes")

from terrainest.models.esn import EchoStateClassifier  # noqa: E402
from terrainest.models.reservoir import Reservoir, make_reservoir, run_reservoir  # noqa: E402
from terrainest.models.rls import RLS, rls_init, rls_step  # noqa: E402

N = 50


def _setup(n_inputs=1, T=1500, seed=0):
    params = make_reservoir(N, n_inputs, random_state=seed)
    rng = np.random.default_rng(seed + 100)
    t = np.arange(T)
    U = np.sin(0.1 * t)[:, None] * rng.uniform(0.5, 1.5, n_inputs) + 0.2 * rng.normal(size=(T, n_inputs))
    D = np.stack([np.cos(0.1 * t), np.sin(0.05 * t) ** 2], axis=1)
    return params, U, D


def _rpy_reservoir(params):
    return rpy_nodes.Reservoir(
        units=N, lr=params.leak_rate, W=params.reservoir_weights.copy(), Win=params.input_weights.copy(),
        bias=np.full(N, params.bias), input_scaling=1.0, activation="tanh",
    )


@pytest.mark.parametrize("n_inputs", [1, 3])
def test_reservoir_states_equal_reservoirpy(n_inputs):
    params, U, _ = _setup(n_inputs)
    ours = run_reservoir(params, U)
    theirs = _rpy_reservoir(params).run(U)
    assert np.max(np.abs(ours - theirs)) < 1e-10
    # The stateful holder gives the same states step by step.
    holder = Reservoir(params)
    stepped = np.array([holder.step(u) for u in U[:50]])
    assert np.max(np.abs(stepped - theirs[:50])) < 1e-10


def test_rls_readout_weights_equal_reservoirpy_after_training():
    params, U, D = _setup()
    S = run_reservoir(params, U)
    node = rpy_nodes.RLS(alpha=1e-4, forgetting=0.99, fit_bias=False)
    node.partial_fit(S, D)
    W_rpy = node.Wout.T  # reservoirpy stores (units, outputs)

    fast = RLS(N, 2, forgetting=0.99, beta=1e-4, max_trace=np.inf).partial_fit(S, D)
    assert np.max(np.abs(fast.W - W_rpy)) < 1e-8
    # With this well-excited input the default wind-up guard never acts, so it agrees too.
    guarded = RLS(N, 2).partial_fit(S, D)
    assert guarded.n_capped == 0 and guarded.n_skipped == 0
    assert np.max(np.abs(guarded.W - W_rpy)) < 1e-8

    state = rls_init(N, 2, beta=1e-4, max_trace=np.inf)
    for x, d in zip(S, D):
        state, _, _ = rls_step(state, x, d, forgetting=0.99)
    assert np.max(np.abs(state.W - W_rpy)) < 1e-8
    np.testing.assert_allclose(state.P, node.P, rtol=1e-6, atol=1e-6 * np.abs(node.P).max())


def test_online_loop_equals_reservoirpy_step_by_step():
    # Reservoir update and RLS in one loop (the benchmarked kernel) against reservoirpy's
    # Reservoir.step + RLS.partial_fit on one step at a time.
    params, U, D = _setup(T=800)
    W_in, W, b0, lr = params
    res = _rpy_reservoir(params)
    node = rpy_nodes.RLS(alpha=1e-4, forgetting=0.99, fit_bias=False)
    rpy_states = []
    for u, d in zip(U, D[:, :1]):
        s = res.step(u)
        rpy_states.append(s.copy())
        node.partial_fit(s[None, :], d[None, :])
    rls = RLS(N, 1, max_trace=np.inf)
    x = np.zeros(N)
    states = np.empty((U.shape[0], N))
    rls._run(U @ W_in.T + b0, np.ascontiguousarray(D[:, :1]), reservoir=(np.asfortranarray(W), lr, x),
             states_out=states)
    assert np.max(np.abs(states - np.array(rpy_states))) < 1e-10
    assert np.max(np.abs(rls.W - node.Wout.T)) < 1e-8


def test_classifier_uses_the_same_reservoir_as_reservoirpy():
    # The fitted classifier's learned weights drive reservoirpy to the same states.
    rng = np.random.default_rng(1)
    X = rng.normal(size=(6, 1, 80))
    y = np.array(["a", "b"] * 3)
    clf = EchoStateClassifier(random_state=3).fit(X, y)
    U = ((X[0] - clf.input_mean_[:, None]) / clf.input_scale_[:, None]).T
    res = rpy_nodes.Reservoir(
        units=N, lr=clf.leak_rate, W=clf.reservoir_weights_.copy(), Win=clf.input_weights_.copy(),
        bias=np.full(N, clf.bias), activation="tanh",
    )
    theirs = res.run(U)
    ours = run_reservoir(clf._params, U)
    assert np.max(np.abs(ours - theirs)) < 1e-10
