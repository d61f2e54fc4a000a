"""The order-2 disturbance observer's recursion, on one stream or on many blocks at once.

`DisturbanceObserver` (order 2, ``engine="scalar"``) tracks the state ``[s_t, s_{t-1}, d_t]``
of an AR(2) signal plus a random-walk disturbance with a Kalman filter whose 3x3 algebra is
written out (F = [[a1, a2, 0], [1, 0, 0], [0, 0, 1]], h = [1, 0, 1], Q = diag(q, 0, q_d)),
with robust gating of bumps and an adaptive innovation scale (`terrainest.filters.disturbance`).

`run_order2` runs it on Python floats over one channel of one stream. `run_order2_batch` runs
the same equations, in the same order, on numpy arrays over many blocks and channels at once
(one block per window, as the estimator's front end measures them): floating-point results
are identical (tests), and a recording's windows cost one pass of numpy operations per
sample instead of one Python loop per window and channel.
"""

from __future__ import annotations

from typing import Mapping, NamedTuple, Sequence

import numpy as np

__all__ = ["Order2Constants", "run_order2", "run_order2_batch", "constant_rows"]


class Order2Constants(NamedTuple):
    """One channel's filter: AR coefficients, noise variances, initial state and covariance
    (upper triangle), the gate and its truncated-variance factor ``E[chi2_1 | chi2_1 <= g]``."""

    a1: float
    a2: float
    q: float
    qd: float
    r: float
    x0: float
    x1: float
    x2: float
    p00: float
    p01: float
    p02: float
    p11: float
    p12: float
    p22: float
    gate: float
    trunc: float


def _hold(bump: np.ndarray, hold: int, axis: int) -> np.ndarray:
    """Bump flags extended forward by `hold` samples along `axis` (from the original hits)."""
    if not hold or not bump.any():
        return bump
    out = bump.copy()
    n = bump.shape[axis]
    for d in range(1, min(int(hold), n - 1) + 1):
        src = [slice(None)] * bump.ndim
        dst = [slice(None)] * bump.ndim
        src[axis], dst[axis] = slice(0, n - d), slice(d, n)
        out[tuple(dst)] |= bump[tuple(src)]
    return out


def _predict(a1, a2, q, qd, x0, x1, p00, p01, p02, p11, p12, p22):
    """One prediction ``x = F x``, ``P = F P F^T + Q`` (floats or arrays alike): the new
    ``x0, x1, p00, p01, p02, p11, p12, p22`` (``x2`` is unchanged)."""
    f00 = a1 * p00 + a2 * p01
    f01 = a1 * p01 + a2 * p11
    f02 = a1 * p02 + a2 * p12
    return a1 * x0 + a2 * x1, x0, a1 * f00 + a2 * f01 + q, f00, f02, p00, p02, p22 + qd


def run_order2(k: Order2Constants, y: np.ndarray, skip: np.ndarray, *, scale_memory: float,
               adaptive: bool, max_gated: int, bump_hold: int):
    """The recursion over one channel: `y` (n,) mean-removed samples, `skip` (n,) samples to
    predict over only (lost or stuck). Returns bump (n,) bool, NIS (n,) and the disturbance
    estimate (n,)."""
    n = y.size
    a1, a2, q, qd, r = k.a1, k.a2, k.q, k.qd, k.r
    x0, x1, x2 = k.x0, k.x1, k.x2
    p00, p01, p02, p11, p12, p22 = k.p00, k.p01, k.p02, k.p11, k.p12, k.p22
    gate, trunc = k.gate, k.trunc
    beta = 1.0 / float(scale_memory)
    lam = 1.0
    gated_run = 0
    bump = np.zeros(n, dtype=bool)
    nis = np.full(n, np.nan)
    dist = np.empty(n)
    yc = y.tolist()
    sk = skip.tolist()
    for t in range(n):
        x0, x1, p00, p01, p02, p11, p12, p22 = _predict(a1, a2, q, qd, x0, x1, p00, p01, p02,
                                                        p11, p12, p22)
        if sk[t]:
            dist[t] = x2
            continue
        e = yc[t] - (x0 + x2)
        S = p00 + 2.0 * p02 + p22 + r
        raw = e * e / S
        v = raw / lam
        nis[t] = v
        if v > gate:
            bump[t] = True
            if gated_run < max_gated:
                gated_run += 1
                dist[t] = x2 + e
                continue
        else:
            gated_run = 0
        # update with h = [1, 0, 1]
        h0, h1, h2 = p00 + p02, p01 + p12, p02 + p22
        g = e / S
        x0, x1, x2 = x0 + h0 * g, x1 + h1 * g, x2 + h2 * g
        p00 -= h0 * h0 / S
        p01 -= h0 * h1 / S
        p02 -= h0 * h2 / S
        p11 -= h1 * h1 / S
        p12 -= h1 * h2 / S
        p22 -= h2 * h2 / S
        if adaptive:
            lam = min(max((1.0 - beta) * lam + beta * raw / trunc, 1e-4), 1e4)
        dist[t] = x2
    return _hold(bump, bump_hold, 0), nis, dist


def constant_rows(groups: Sequence[Sequence[Order2Constants]],
                  counts: Sequence[int]) -> dict[str, np.ndarray]:
    """Per-row filter constants for `run_order2_batch`: group ``g``'s channel constants
    (``groups[g][j]`` for channel ``j``) repeated over its ``counts[g]`` rows, each field of
    shape (sum(counts), c). Several observers then run in one pass, one group of rows each."""
    per_group = [np.array([[getattr(k, f) for f in Order2Constants._fields] for k in ks],
                          dtype=float) for ks in groups]                     # each (c, fields)
    table = np.repeat(np.stack(per_group), np.asarray(counts, dtype=np.int64), axis=0)
    return {f: table[:, :, i] for i, f in enumerate(Order2Constants._fields)}


def run_order2_batch(ks: Sequence[Order2Constants] | Mapping[str, np.ndarray], Y: np.ndarray,
                     skip: np.ndarray, *, scale_memory: float, adaptive: bool, max_gated: int,
                     bump_hold: int, begin: np.ndarray | None = None):
    """`run_order2` over many streams at once: `Y` (m, n, c) mean-removed samples of `m`
    blocks of `n` samples and `c` channels, `skip` (m, n, c); block ``i`` starts at sample
    ``begin[i]`` (default 0), the filter untouched before it. `ks` holds channel ``j``'s
    constants ``ks[j]`` for every row, or per row (`constant_rows`: fields of shape (m, c)).
    Returns bump, NIS and disturbance, each (m, n, c): from ``begin[i]`` on, equal to
    `run_order2` on ``Y[i, begin[i]:]`` for every channel with row ``i``'s constants (no
    bump, NaN NIS and the initial disturbance before)."""
    m, n, c = Y.shape
    begin = np.zeros(m, dtype=np.int64) if begin is None else np.asarray(begin)
    late = bool((begin > 0).any())
    if isinstance(ks, Mapping):
        K = {f: np.broadcast_to(np.asarray(ks[f], dtype=float), (m, c))
             for f in Order2Constants._fields}
    else:
        K = {f: np.broadcast_to(np.array([getattr(k, f) for k in ks], dtype=float), (m, c))
             for f in Order2Constants._fields}
    a1, a2, q, qd, r, gate, trunc = (K[f] for f in ("a1", "a2", "q", "qd", "r", "gate", "trunc"))
    x0, x1, x2 = (K[f].copy() for f in ("x0", "x1", "x2"))
    p00, p01, p02, p11, p12, p22 = (K[f].copy() for f in ("p00", "p01", "p02", "p11", "p12", "p22"))
    beta = 1.0 / float(scale_memory)
    lam = np.ones((m, c))
    gated_run = np.zeros((m, c), dtype=np.int64)
    bump = np.zeros((m, n, c), dtype=bool)
    nis = np.full((m, n, c), np.nan)
    dist = np.empty((m, n, c))
    for t in range(n):
        old = (x0, x1, p00, p01, p02, p11, p12, p22)
        x0, x1, p00, p01, p02, p11, p12, p22 = _predict(a1, a2, q, qd, *old)
        active = ~skip[:, t]
        if late:  # blocks not begun yet keep their initial state
            started = (t >= begin)[:, None]
            x0, x1, p00, p01, p02, p11, p12, p22 = (
                np.where(started, new, prev) for new, prev in
                zip((x0, x1, p00, p01, p02, p11, p12, p22), old))
            active = active & started
        e = Y[:, t] - (x0 + x2)
        S = p00 + 2.0 * p02 + p22 + r
        raw = e * e / S
        v = raw / lam
        np.copyto(nis[:, t], v, where=active)
        over = active & (v > gate)
        bump[:, t] = over
        gated = over & (gated_run < max_gated)
        gated_run = np.where(gated, gated_run + 1, np.where(active & ~over, 0, gated_run))
        upd = active & ~gated
        h0, h1, h2 = p00 + p02, p01 + p12, p02 + p22
        g = e / S
        gated_dist = x2 + e
        # the update where `upd`, in place (each state array is its own after the prediction)
        for state, h in ((x0, h0), (x1, h1), (x2, h2)):
            np.add(state, h * g, out=state, where=upd)
        for state, h, k in ((p00, h0, h0), (p01, h0, h1), (p02, h0, h2), (p11, h1, h1),
                            (p12, h1, h2), (p22, h2, h2)):
            np.subtract(state, h * k / S, out=state, where=upd)
        if adaptive:
            np.copyto(lam, np.minimum(np.maximum((1.0 - beta) * lam + beta * raw / trunc, 1e-4),
                                      1e4), where=upd)
        dist[:, t] = np.where(gated, gated_dist, x2)
    return _hold(bump, bump_hold, 1), nis, dist
