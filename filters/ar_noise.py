"""The AR(p)-plus-noise model of a clean sensor channel, fitted by maximum likelihood.

``s_t = a_1 s_{t-1} + ... + a_p s_{t-p} + w_t`` (``w ~ N(0, q)``) observed as ``y_t = s_t + v_t``
(``v ~ N(0, r)``): the least-squares AR start, the steady-state Kalman filter of the model
(discrete algebraic Riccati equation), its exact innovations on training runs (the filter as a
rational transfer function, `scipy.signal.lfilter`) and their Gaussian negative log-likelihood,
which `terrainest.filters.DisturbanceObserver.fit` minimises.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import linalg, signal

__all__ = []


def _companion(a: np.ndarray) -> np.ndarray:
    p = a.size
    F = np.zeros((p, p))
    F[0] = a
    if p > 1:
        F[1:, :-1] = np.eye(p - 1)
    return F


def _ar_least_squares(runs: list[np.ndarray], p: int) -> tuple[np.ndarray, float]:
    rows, targets = [], []
    for y in runs:
        Y = np.lib.stride_tricks.sliding_window_view(y, p + 1)
        rows.append(Y[:, :-1][:, ::-1])
        targets.append(Y[:, -1])
    X = np.concatenate(rows)
    t = np.concatenate(targets)
    a, *_ = np.linalg.lstsq(X, t, rcond=None)
    var = float(np.mean((t - X @ a) ** 2))
    return a, var


def _steady_state(a: np.ndarray, q: float, r: float):
    """Prior covariance, innovation variance and predictor gain of the AR(p)+noise model."""
    p = a.size
    F = _companion(a)
    H = np.zeros((1, p))
    H[0, 0] = 1.0
    Q = np.zeros((p, p))
    Q[0, 0] = q
    P = linalg.solve_discrete_are(F.T, H.T, Q, np.array([[r]]))
    S = float(P[0, 0] + r)
    K = (F @ P @ H.T) / S
    return F, H, P, S, K


def _innovations(theta: np.ndarray, runs: list[np.ndarray], p: int, var0: float):
    """Steady-state Kalman innovations of the AR(p)+noise model ``theta = [a, log q, log r]``.

    Returns ``(list of innovation arrays without the first 10 p samples, S)`` or None for
    inadmissible parameters (non-stationary AR part, variances out of range).
    """
    a = theta[:p]
    q, r = math.exp(theta[p]), math.exp(theta[p + 1])
    if not (1e-8 * var0 < q < 1e3 * var0 and 1e-8 * var0 < r < 1e3 * var0):
        return None
    if np.max(np.abs(np.linalg.eigvals(_companion(a)))) >= 0.999:
        return None
    try:
        F, H, _, S, K = _steady_state(a, q, r)
        b, den = signal.ss2tf(F - K @ H, K, -H, np.ones((1, 1)))
    except (np.linalg.LinAlgError, ValueError):
        return None
    burn = 10 * p
    return [signal.lfilter(b[0], den, y)[burn:] for y in runs], S


def _neg_loglik(theta: np.ndarray, runs: list[np.ndarray], p: int, var0: float) -> float:
    """Gaussian negative log-likelihood (nats) of the training runs from their innovations."""
    out = _innovations(theta, runs, p, var0)
    if out is None:
        return 1e300
    es, S = out
    total = sum(0.5 * (e.size * math.log(2 * math.pi * S) + float(e @ e) / S) for e in es)
    return total if math.isfinite(total) else 1e300


def _scaled_nis(es: list[np.ndarray], S: float, memory: float, adaptive: bool) -> np.ndarray:
    """Training NIS, divided by the causal running innovation scale when `adaptive`."""
    beta = 1.0 / memory
    out = []
    for e in es:
        v = e * e / S
        if adaptive and v.size:
            lam = signal.lfilter([beta], [1.0, beta - 1.0], v, zi=[1.0 - beta])[0]
            v = v / np.concatenate([[1.0], lam[:-1]])
        out.append(v)
    return np.concatenate(out) if out else np.zeros(0)


def _limit_runs(runs: list[np.ndarray], max_samples: int) -> list[np.ndarray]:
    """The first runs up to `max_samples` samples in total (at least one run)."""
    out, total = [], 0
    for y in runs:
        if out and total + y.size > max_samples:
            break
        out.append(y[:max_samples] if not out else y)
        total += out[-1].size
    return out
