"""Reservoir of leaky tanh neurons (seed A, eq. 1): construction and update as pure functions.

The state update is seed A's eq. 1::

    x(t+1) = (1 - lr) x(t) + lr tanh(W_in u(t+1) + W x(t) + b0)

with ``x`` the (n_reservoir,) state, ``u`` the (n_inputs,) input, ``lr`` the leak rate
(seed A: 0.9) and ``b0`` a constant bias added to every neuron (seed A: 0.001). This is the
same update as ``reservoirpy.nodes.Reservoir._step`` (0.4.2), where the bias enters inside the
non-linearity and the leak mixes the previous state with the new activation; the equality is
checked to 1e-10 in ``tests/terrainest/test_esn_reservoirpy.py``.

Sparsity follows the lab's convention (DESIGN.md): ``input_sparsity`` and ``internal_sparsity``
are the fractions of weights that are *zero*. Seed A's Table 1 gives 20 and 50 (per cent), i.e.
80 % of ``W_in`` and half of ``W`` are non-zero. The number of zeros is exact
(``round(sparsity * size)`` entries, placed uniformly at random). ``W`` is scaled so that its
spectral radius (largest absolute eigenvalue of the non-symmetric matrix, computed with
``numpy.linalg.eigvals``) equals ``spectral_radius``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from terrainest._rng import as_generator

__all__ = [
    "ReservoirParams",
    "make_reservoir",
    "spectral_radius",
    "reservoir_step",
    "run_reservoir",
    "Reservoir",
]


class ReservoirParams(NamedTuple):
    """Fixed weights of a reservoir (immutable; the arrays are not copied).

    Attributes
    ----------
    input_weights : ndarray, shape (n_reservoir, n_inputs)
        ``W_in``.
    reservoir_weights : ndarray, shape (n_reservoir, n_reservoir)
        ``W`` (seed A's ``W_sys``).
    bias : float
        ``b0``, added to every neuron's net input.
    leak_rate : float
        ``lr`` in (0, 1].
    """

    input_weights: np.ndarray
    reservoir_weights: np.ndarray
    bias: float
    leak_rate: float


def spectral_radius(W: np.ndarray) -> float:
    """Largest absolute eigenvalue of a square (generally non-symmetric) matrix."""
    W = np.asarray(W, dtype=float)
    if W.ndim != 2 or W.shape[0] != W.shape[1]:
        raise ValueError(f"W must be a square matrix, got shape {W.shape}")
    return float(np.max(np.abs(np.linalg.eigvals(W))))


def _sparse_uniform(shape: tuple[int, int], sparsity: float, rng: np.random.Generator) -> np.ndarray:
    """Uniform(-1, 1) weights with exactly ``round(sparsity * size)`` zeros."""
    size = shape[0] * shape[1]
    n_zero = int(round(sparsity * size))
    values = rng.uniform(-1.0, 1.0, size=size)
    zero_at = rng.permutation(size)[:n_zero]
    values[zero_at] = 0.0
    return values.reshape(shape)


def make_reservoir(
    n_reservoir: int = 50,
    n_inputs: int = 1,
    *,
    spectral_radius: float = 0.9,
    input_sparsity: float = 0.2,
    internal_sparsity: float = 0.5,
    input_scaling: float = 1.0,
    bias: float = 0.001,
    leak_rate: float = 0.9,
    random_state=None,
) -> ReservoirParams:
    """Build seed A's random reservoir.

    Parameters
    ----------
    n_reservoir : int
        Number of hidden neurons N (seed A: 50).
    n_inputs : int
        Number of input channels.
    spectral_radius : float
        Target largest absolute eigenvalue of ``W`` (> 0). Seed A does not state it; 0.9 keeps
        the echo-state property with leak 0.9 and gives a memory of a few samples.
    input_sparsity, internal_sparsity : float
        Fractions of zero weights in ``W_in`` and ``W``, in [0, 1) (seed A: 0.2 and 0.5).
    input_scaling : float
        Non-zero input weights are Uniform(-input_scaling, input_scaling).
    bias, leak_rate : float
        ``b0`` and ``lr`` of eq. 1 (seed A: 0.001 and 0.9).
    random_state : int, Generator or None
        Two independent child streams (``rng.spawn(2)``) draw ``W_in`` and ``W``.

    Returns
    -------
    ReservoirParams

    Raises
    ------
    ValueError
        For sizes < 1, sparsities outside [0, 1), non-positive or non-finite spectral radius,
        leak rate outside (0, 1], or a recurrent matrix that is nilpotent (zero spectral radius)
        and so cannot be scaled.
    """
    n_reservoir = _positive_int(n_reservoir, "n_reservoir")
    n_inputs = _positive_int(n_inputs, "n_inputs")
    for name, value in (("input_sparsity", input_sparsity), ("internal_sparsity", internal_sparsity)):
        if not (np.isfinite(value) and 0.0 <= value < 1.0):
            raise ValueError(f"{name} is the fraction of zero weights and must be in [0, 1), got {value!r}")
    if not (np.isfinite(spectral_radius) and spectral_radius > 0):
        raise ValueError(f"spectral_radius must be a positive finite number, got {spectral_radius!r}")
    if not (np.isfinite(input_scaling) and input_scaling > 0):
        raise ValueError(f"input_scaling must be a positive finite number, got {input_scaling!r}")
    if not np.isfinite(bias):
        raise ValueError(f"bias must be finite, got {bias!r}")
    if not (np.isfinite(leak_rate) and 0.0 < leak_rate <= 1.0):
        raise ValueError(f"leak_rate must be in (0, 1], got {leak_rate!r}")
    rng_in, rng_w = as_generator(random_state).spawn(2)
    W_in = input_scaling * _sparse_uniform((n_reservoir, n_inputs), input_sparsity, rng_in)
    W = _sparse_uniform((n_reservoir, n_reservoir), internal_sparsity, rng_w)
    rho = float(np.max(np.abs(np.linalg.eigvals(W))))  # the argument shadows spectral_radius()
    if not rho > 1e-12:
        raise ValueError(
            f"the random recurrent matrix has spectral radius {rho:.3g} and cannot be "
            "scaled; lower internal_sparsity or change random_state"
        )
    W *= spectral_radius / rho
    return ReservoirParams(W_in, W, float(bias), float(leak_rate))


def reservoir_step(params: ReservoirParams, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """One update of eq. 1 (pure): return ``x(t+1)`` from ``x(t)`` (N,) and ``u(t+1)`` (n_inputs,)."""
    W_in, W, b0, lr = params
    return (1.0 - lr) * x + lr * np.tanh(W_in @ u + W @ x + b0)


def run_reservoir(params: ReservoirParams, U: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
    """Run eq. 1 over sequences, vectorised across independent sequences.

    Parameters
    ----------
    params : ReservoirParams
    U : ndarray, shape (length, n_inputs) or (n_sequences, length, n_inputs)
        Inputs; must be finite (fill lost samples before calling).
    x0 : ndarray, shape (N,) or (n_sequences, N), optional
        State before the first input (zeros by default).

    Returns
    -------
    states : ndarray, shape (length, N) or (n_sequences, length, N)
        ``states[..., t, :]`` is the state after input ``U[..., t, :]``.
    """
    W_in, W, b0, lr = params
    U = np.asarray(U, dtype=float)
    single = U.ndim == 2
    if single:
        U = U[None]
    if U.ndim != 3 or U.shape[2] != W_in.shape[1]:
        raise ValueError(
            f"U must have shape (length, {W_in.shape[1]}) or (n_sequences, length, {W_in.shape[1]}), got {U.shape}"
        )
    n_seq, length, _ = U.shape
    n = W.shape[0]
    drive = U @ W_in.T
    drive += b0
    states = np.empty((n_seq, length, n))
    x = np.zeros((n_seq, n)) if x0 is None else np.array(np.broadcast_to(x0, (n_seq, n)), dtype=float)
    Wt = np.ascontiguousarray(W.T)
    a = np.empty((n_seq, n))
    for t in range(length):
        np.dot(x, Wt, out=a)
        a += drive[:, t]
        np.tanh(a, out=a)
        # x <- (1 - lr) x + lr a
        a -= x
        a *= lr
        x += a
        states[:, t] = x
    return states[0] if single else states


class Reservoir:
    """Thin stateful holder of a reservoir: ``step(u)`` updates ``state`` with the pure `_step`.

    Parameters
    ----------
    params : ReservoirParams
        Fixed weights (see `make_reservoir`).
    """

    _SAVED = ("params", "state")

    def __init__(self, params: ReservoirParams):
        self.params = params
        self.state = np.zeros(params.reservoir_weights.shape[0])

    def _step(self, state: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Pure update: the state after input ``u`` from ``state`` (eq. 1)."""
        return reservoir_step(self.params, state, u)

    def step(self, u: np.ndarray) -> np.ndarray:
        """Feed one input sample (n_inputs,), store and return the new state (N,)."""
        self.state = self._step(self.state, np.asarray(u, dtype=float))
        return self.state

    def run(self, U: np.ndarray) -> np.ndarray:
        """Feed a sequence (length, n_inputs) from the current state; return (length, N) states."""
        states = run_reservoir(self.params, U, self.state)
        self.state = states[-1].copy()
        return states

    def reset(self) -> None:
        """Set the state back to zeros."""
        self.state = np.zeros_like(self.state)


class ReservoirModelMixin:
    """The reservoir of a measurement model, built from the model's own hyperparameters.

    For scikit-learn estimators with the parameters ``n_reservoir, spectral_radius,
    input_sparsity, internal_sparsity, input_scaling, bias, leak_rate`` (those of
    `make_reservoir`): `_build_reservoir` draws the reservoir in ``fit`` and `_restore` rebuilds
    it from the saved weights after `terrainest.load_model`.
    """

    def _build_reservoir(self, n_inputs: int, random_state) -> ReservoirParams:
        """Draw the reservoir for `n_inputs` input channels and store it.

        Sets ``input_weights_`` (n_reservoir, n_inputs), ``reservoir_weights_``
        (n_reservoir, n_reservoir) and the `ReservoirParams` the model runs on.
        """
        params = make_reservoir(
            self.n_reservoir, n_inputs, spectral_radius=float(self.spectral_radius),
            input_sparsity=float(self.input_sparsity), internal_sparsity=float(self.internal_sparsity),
            input_scaling=float(self.input_scaling), bias=float(self.bias), leak_rate=float(self.leak_rate),
            random_state=random_state,
        )
        self._params = params
        self.input_weights_ = params.input_weights
        self.reservoir_weights_ = params.reservoir_weights
        return params

    def _restore(self) -> None:
        """Rebuild the reservoir parameters from the saved weights (after `load_model`)."""
        if hasattr(self, "input_weights_"):
            self._params = ReservoirParams(self.input_weights_, self.reservoir_weights_,
                                           float(self.bias), float(self.leak_rate))


def _positive_int(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)
