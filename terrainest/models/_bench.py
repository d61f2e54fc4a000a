"""Benchmark of one online ESN step (reservoir update + RLS) against reservoirpy 0.4.2.

Not a test: timing is reported, never asserted. ``terrainest bench`` can call
`esn_step_benchmark` and print its dict.
"""

from __future__ import annotations

import time

import numpy as np

from terrainest.models.reservoir import make_reservoir
from terrainest.models.rls import RLS

__all__ = ["esn_step_benchmark"]


def esn_step_benchmark(n_reservoir: int = 50, n_steps: int = 5000, repeats: int = 3, random_state=0) -> dict:
    """Time per online training step, ours against reservoirpy, on the same sizes in one run.

    Ours: `RLS._run` with the reservoir advanced in the same loop (eq. 1 then eqs. 3-6 per
    sample, the genuinely online form). reservoirpy (if installed):

    - ``reservoirpy_rls_step_us``: ``RLS.partial_fit`` over the whole sequence of precomputed
      states, per step (its RLS alone, its most favourable case);
    - ``reservoirpy_online_step_us``: ``Reservoir.step`` then ``RLS.partial_fit`` on that one
      step, per step (online use).

    The repeats are interleaved (ours, then reservoirpy's, in each round) so both see the same
    machine load, and the best of ``repeats`` rounds is reported for each.

    Returns
    -------
    dict
        ``n_reservoir``, ``n_steps``, ``esn_step_us``, ``reservoirpy_rls_step_us``,
        ``reservoirpy_online_step_us``, ``speedup_vs_rls`` and ``speedup_vs_online`` (None
        without reservoirpy).
    """
    if n_steps < 10 or repeats < 1:
        raise ValueError("n_steps must be >= 10 and repeats >= 1")
    rng = np.random.default_rng(random_state)
    params = make_reservoir(n_reservoir, 1, random_state=rng.spawn(1)[0])
    W_in, W, b0, lr = params
    u = np.sin(0.13 * np.arange(n_steps))[:, None] + 0.1 * rng.normal(size=(n_steps, 1))
    d = np.cos(0.13 * np.arange(n_steps))[:, None]

    try:
        from reservoirpy.nodes import RLS as RpyRLS
        from reservoirpy.nodes import Reservoir as RpyReservoir
    except ImportError:
        RpyRLS = RpyReservoir = None

    def time_ours() -> float:
        rls = RLS(n_reservoir, 1)
        drive = u @ W_in.T + b0
        x = np.zeros(n_reservoir)
        Wf = np.asfortranarray(W)
        t0 = time.perf_counter()
        rls._run(drive, d, reservoir=(Wf, lr, x))
        return (time.perf_counter() - t0) / n_steps * 1e6

    def time_rpy_sequence() -> float:
        res = RpyReservoir(units=n_reservoir, lr=lr, W=W.copy(), Win=W_in.copy(), bias=np.full(n_reservoir, b0))
        states = res.run(u)
        node = RpyRLS(alpha=1e-4, forgetting=0.99, fit_bias=False)
        node.partial_fit(states[:1], d[:1])
        t0 = time.perf_counter()
        node.partial_fit(states[1:], d[1:])
        return (time.perf_counter() - t0) / (n_steps - 1) * 1e6

    def time_rpy_online() -> float:
        res = RpyReservoir(units=n_reservoir, lr=lr, W=W.copy(), Win=W_in.copy(), bias=np.full(n_reservoir, b0))
        node = RpyRLS(alpha=1e-4, forgetting=0.99, fit_bias=False)
        node.partial_fit(res.step(u[0])[None, :], d[:1])
        t0 = time.perf_counter()
        for t in range(1, n_steps):
            node.partial_fit(res.step(u[t])[None, :], d[t : t + 1])
        return (time.perf_counter() - t0) / (n_steps - 1) * 1e6

    # Interleaved repeats, so that both sides see the same machine load; median of each.
    ours, seq, online = [], [], []
    for _ in range(repeats):
        ours.append(time_ours())
        if RpyRLS is not None:
            seq.append(time_rpy_sequence())
            online.append(time_rpy_online())
    med = lambda v: float(np.median(v))  # noqa: E731
    result = {"n_reservoir": n_reservoir, "n_steps": n_steps, "esn_step_us": med(ours),
              "reservoirpy_rls_step_us": None, "reservoirpy_online_step_us": None,
              "speedup_vs_rls": None, "speedup_vs_online": None}
    if RpyRLS is None:
        return result
    result["reservoirpy_rls_step_us"] = med(seq)
    result["reservoirpy_online_step_us"] = med(online)
    result["speedup_vs_rls"] = med(seq) / med(ours)
    result["speedup_vs_online"] = med(online) / med(ours)
    return result
