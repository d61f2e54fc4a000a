"""Recursive least squares with a forgetting factor (seed A, eqs. 3-6), kept numerically sound.

For a linear readout ``y(t) = W x(t)`` (eq. 2) and a desired output ``d(t)``, one step is::

    e(t) = d(t) - W(t-1) x(t)                                   (3)
    K(t) = P(t-1) x(t) / (lam + x(t)' P(t-1) x(t))              (4)
    P(t) = [P(t-1) - K(t) x(t)' P(t-1)] / lam                   (5)
    W(t) = W(t-1) + e(t) K(t)'                                  (6)

with ``P(0) = I / beta`` and ``W(0) = 0`` (seed A: ``lam = 0.99``, ``beta = 1e-4``). Without the
guards below this is the exact recursive solution of the exponentially weighted ridge problem::

    W(T) = argmin_W  sum_t lam^(T-t) |d(t) - W x(t)|^2 + lam^T beta |W|_F^2,

computed in closed form by `weighted_lstsq` (the reference the tests compare against). It is the
same recursion as ``reservoirpy.nodes.RLS(alpha=beta, forgetting=lam, fit_bias=False)`` in
reservoirpy 0.4.2 (that code writes the gain as ``P(t) x(t)``, which equals eq. 4).

Numerical guards (not in seed A; they only act where the plain recursion would fail):

- *Symmetry.* The rank-one downdate ``P - (P x)(P x)' / (lam + x' P x)`` is symmetric by
  construction: only the upper triangle is updated (BLAS ``dsyr``) and the full matrix is
  mirrored from it whenever it is read, so ``P`` is exactly symmetric.
- *No excitation.* A step whose ``x' P x`` is not a positive finite number (zero input, or an
  input so large the product overflows, or a numerically indefinite ``P``) changes nothing.
- *Wind-up.* With ``lam < 1`` and inputs that do not excite every direction (constant or
  saturated reservoir states), ``P`` would grow like ``lam^-t`` in the unexcited directions and
  overflow after about 7e4 steps. Forgetting is therefore suspended at any step where it would
  lift ``trace(P)`` above ``max_trace`` (default ``trace(P(0)) = n / beta``), so ``P`` never
  holds more uncertainty than the prior. Pass ``max_trace=numpy.inf`` for the unguarded
  recursion (as in reservoirpy).

The fast path (`rls_run`, `RLS.partial_fit`) stores ``P = scale * Q`` with a lazily applied
scalar ``scale`` (the division by ``lam`` is a float operation) and calls BLAS level-2 routines
through ``scipy.linalg.blas`` on preallocated Fortran-ordered arrays, avoiding numpy's per-call
dispatch on these small (50 x 50) operations; `rls_step` is the plain, pure reference.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg import blas

__all__ = ["RLSState", "rls_init", "rls_step", "rls_run", "weighted_lstsq", "RLS"]

_RENORMALISE = 1e100


class RLSState(NamedTuple):
    """State of an RLS readout.

    Attributes
    ----------
    P : ndarray, shape (n_features, n_features)
        Inverse of the weighted autocorrelation matrix (symmetric, positive definite).
    W : ndarray, shape (n_outputs, n_features)
        Readout weights, ``y = W x``.
    max_trace : float
        Cap on ``trace(P)`` used by the wind-up guard (``inf`` disables it).
    """

    P: np.ndarray
    W: np.ndarray
    max_trace: float


def rls_init(n_features: int, n_outputs: int = 1, *, beta: float = 1e-4, max_trace: float | None = None) -> RLSState:
    """Seed A's initial state: ``P(0) = I / beta``, ``W(0) = 0``.

    Parameters
    ----------
    n_features, n_outputs : int
        Sizes of ``x`` and ``y``.
    beta : float
        Positive constant of ``P(0) = I / beta`` (seed A: 1e-4); the ridge penalty of the
        equivalent least-squares problem.
    max_trace : float, optional
        Wind-up cap on ``trace(P)``; default ``n_features / beta`` (the trace of ``P(0)``).
    """
    for name, v in (("n_features", n_features), ("n_outputs", n_outputs)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    if not (np.isfinite(beta) and beta > 0):
        raise ValueError(f"beta must be a positive finite number (P(0) = I / beta), got {beta!r}")
    if max_trace is None:
        max_trace = n_features / beta
    if not (max_trace > 0):
        raise ValueError(f"max_trace must be positive (numpy.inf disables the wind-up guard), got {max_trace!r}")
    return RLSState(np.eye(n_features) / beta, np.zeros((n_outputs, n_features)), float(max_trace))


def _check_forgetting(forgetting: float) -> float:
    if not (np.isfinite(forgetting) and 0.0 < forgetting <= 1.0):
        raise ValueError(f"forgetting must be in (0, 1] (seed A: 0.99), got {forgetting!r}")
    return float(forgetting)


def rls_step(state: RLSState, x: np.ndarray, d: np.ndarray, *, forgetting: float = 0.99):
    """One RLS step (eqs. 3-6) as a pure function.

    Parameters
    ----------
    state : RLSState
    x : ndarray, shape (n_features,)
        Input (reservoir state) ``x(t)``.
    d : ndarray, shape (n_outputs,)
        Desired output ``d(t)``.
    forgetting : float
        ``lam`` in (0, 1].

    Returns
    -------
    new_state : RLSState
        Fresh arrays; ``state`` is not modified.
    y : ndarray, shape (n_outputs,)
        The a-priori output ``W(t-1) x(t)``.
    updated : bool
        False where the no-excitation guard skipped the step.
    """
    lam = _check_forgetting(forgetting)
    P, W, max_trace = state
    x = np.asarray(x, dtype=float)
    y = W @ x
    Px = P @ x
    s = float(x @ Px)
    if not (np.isfinite(s) and s > 0.0):
        return state, y, False
    e = np.asarray(d, dtype=float) - y
    K = Px / (lam + s)
    P_new = P - np.outer(Px, Px) / (lam + s)
    P_new = 0.5 * (P_new + P_new.T)
    if np.trace(P_new) / lam <= max_trace:
        P_new = P_new / lam
    W_new = W + np.outer(e, K)
    return RLSState(P_new, W_new, max_trace), y, True


def weighted_lstsq(X: np.ndarray, D: np.ndarray, *, forgetting: float = 1.0, beta: float = 1e-4) -> np.ndarray:
    """Closed-form exponentially weighted ridge solution that unguarded RLS converges to exactly.

    Parameters
    ----------
    X : ndarray, shape (T, n_features)
    D : ndarray, shape (T, n_outputs)
    forgetting : float
        ``lam``: sample t of T gets weight ``lam^(T-t)``; 1 gives ordinary ridge regression.
    beta : float
        Ridge penalty, weighted ``lam^T`` (the decayed prior ``P(0)^-1 = beta I``).

    Returns
    -------
    W : ndarray, shape (n_outputs, n_features)
    """
    lam = _check_forgetting(forgetting)
    X = np.asarray(X, dtype=float)
    D = np.asarray(D, dtype=float).reshape(X.shape[0], -1)
    T, n = X.shape
    w = lam ** np.arange(T - 1, -1, -1, dtype=float)
    A = (X * w[:, None]).T @ X + (lam**T) * beta * np.eye(n)
    B = (X * w[:, None]).T @ D
    return np.linalg.solve(A, B).T


def rls_run(state: RLSState, X: np.ndarray, D: np.ndarray, *, forgetting: float = 0.99) -> RLSState:
    """Apply `rls_step` to every row of ``X`` and ``D`` in order, on the fast path.

    Equal to looping `rls_step` up to rounding (tested to 1e-8). Returns a new state; the
    input state is not modified.

    Parameters
    ----------
    state : RLSState
    X : ndarray, shape (T, n_features)
    D : ndarray, shape (T, n_outputs)
    forgetting : float
    """
    holder = RLS.from_state(state, forgetting=forgetting)
    holder.partial_fit(X, D)
    return holder.state


class RLS:
    """Stateful RLS readout on the fast path (thin holder over the maths of `rls_step`).

    Parameters
    ----------
    n_features, n_outputs : int
    forgetting : float
        ``lam`` (seed A: 0.99).
    beta : float
        ``P(0) = I / beta`` (seed A: 1e-4).
    max_trace : float, optional
        Wind-up cap on ``trace(P)``, default ``n_features / beta``; ``numpy.inf`` disables it.

    Attributes
    ----------
    n_skipped : int
        Steps skipped by the no-excitation guard.
    n_capped : int
        Steps at which the wind-up guard suspended forgetting.
    """

    # ``_trQ`` (always the trace of ``_Q`` between runs) is rebuilt by `_restore`
    _SAVED = ("forgetting", "max_trace", "n_skipped", "n_capped", "_Q", "_W", "_scale")

    def __init__(self, n_features: int, n_outputs: int = 1, *, forgetting: float = 0.99, beta: float = 1e-4,
                 max_trace: float | None = None):
        self.forgetting = _check_forgetting(forgetting)
        self._load(rls_init(n_features, n_outputs, beta=beta, max_trace=max_trace))

    @classmethod
    def from_state(cls, state: RLSState, *, forgetting: float = 0.99) -> "RLS":
        """Holder starting from ``state`` (copied)."""
        self = cls.__new__(cls)
        self.forgetting = _check_forgetting(forgetting)
        self._load(state)
        return self

    def _restore(self) -> None:
        """Rebuild the cached trace of ``Q`` (after `load_model`)."""
        self._trQ = float(np.trace(self._Q))

    def _load(self, state: RLSState) -> None:
        P, W, max_trace = state
        self._Q = np.array(P, dtype=float, order="F")
        self._W = np.array(W, dtype=float, order="F")
        self._scale = 1.0
        self._trQ = float(np.trace(self._Q))
        self.max_trace = float(max_trace)
        self.n_skipped = 0
        self.n_capped = 0

    @property
    def P(self) -> np.ndarray:
        """``P`` (n_features, n_features), exactly symmetric (mirrored from the updated triangle)."""
        U = np.triu(self._Q)
        return self._scale * (U + np.triu(U, 1).T)

    @property
    def W(self) -> np.ndarray:
        """Readout weights (n_outputs, n_features) (a copy)."""
        return np.array(self._W, order="C")

    @property
    def state(self) -> RLSState:
        """The current `RLSState` (copies)."""
        return RLSState(self.P, self.W, self.max_trace)

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Outputs ``X @ W.T`` (T, n_outputs) for inputs X (T, n_features)."""
        return np.asarray(X, dtype=float) @ self._W.T

    def partial_fit(self, X: np.ndarray, D: np.ndarray) -> "RLS":
        """One RLS step per row of ``X`` (T, n_features) toward ``D`` (T, n_outputs)."""
        X = np.ascontiguousarray(X, dtype=float)
        D = np.ascontiguousarray(np.asarray(D, dtype=float).reshape(X.shape[0], -1))
        if X.ndim != 2 or X.shape[1] != self._Q.shape[0] or D.shape[1] != self._W.shape[0]:
            raise ValueError(
                f"X must have shape (T, {self._Q.shape[0]}) and D shape (T, {self._W.shape[0]}); "
                f"got {X.shape} and {D.shape}"
            )
        self._run(X, D)
        return self

    def _run(self, X: np.ndarray, D: np.ndarray, reservoir=None, states_out: np.ndarray | None = None) -> None:
        """Hot loop: no validation, preallocated Fortran arrays, BLAS level 2 on the upper triangle.

        With ``reservoir = (W_fortran, leak_rate, x)`` the rows of ``X`` are the reservoir drives
        ``W_in u(t) + b0`` (overwritten) and the state ``x`` (N,) is advanced in the same loop by
        eq. 1 before each RLS step (the genuinely online form); ``states_out`` (T, N) optionally
        receives the states.
        """
        dsymv, dsyr, dger, dgemv, ddot = blas.dsymv, blas.dsyr, blas.dger, blas.dgemv, blas.ddot
        dscal, daxpy, tanh = blas.dscal, blas.daxpy, np.tanh
        # f2py keyword parsing costs more than the 50 x 50 arithmetic: BLAS calls are positional.
        Q, W = self._Q, self._W
        n = Q.shape[0]
        single = W.shape[0] == 1
        w = W[0]  # contiguous view of the single output's weights (W is Fortran-ordered)
        d0 = D[:, 0]
        lam = self.forgetting
        inv_lam = 1.0 / lam
        cap = self.max_trace * lam
        scale, trQ = self._scale, self._trQ
        skipped = capped = 0
        if reservoir is not None:
            Wres, lr, xres = reservoir
            keep = 1.0 - lr
        for t in range(X.shape[0]):
            if reservoir is None:
                x = X[t]
            else:
                a = dgemv(1.0, Wres, xres, 1.0, X[t], 0, 1, 0, 1, 0, 1)  # W x + (W_in u + b0), in place
                tanh(a, out=a)
                dscal(keep, xres)
                daxpy(a, xres, n, lr)
                x = xres
                if states_out is not None:
                    states_out[t] = xres
            q = dsymv(1.0, Q, x)
            sxq = scale * ddot(x, q)
            if not (0.0 < sxq < np.inf):
                skipped += 1
                continue
            g = scale / (lam + sxq)
            Q = dsyr(-g, q, 0, 1, 0, n, Q, 1)  # upper triangle: Q <- Q - g q q'
            if single:
                daxpy(q, w, n, g * (d0[t] - ddot(w, x)))  # W <- W + e K'
            else:
                e = dgemv(-1.0, W, x, 1.0, D[t])
                W = dger(g, e, q, 1, 1, W, 0, 0, 1)
            trQ -= g * ddot(q, q)
            if scale * trQ <= cap:
                scale *= inv_lam
            else:
                capped += 1
            if scale > _RENORMALISE:
                Q *= scale
                trQ *= scale
                scale = 1.0
        self._Q, self._W = Q, W
        self._scale, self._trQ = scale, float(np.trace(Q))
        self.n_skipped += skipped
        self.n_capped += capped
