"""Learning how much each sensor counts in the fusion, from out-of-fold predictions.

Pure functions over arrays, used by `terrainest.TerrainEstimator.fit`:

- `fold_ids`: folds of the training windows, whole recordings of every terrain that has two or
  more (held-out windows then come from runs the models never saw, as in use), contiguous time
  blocks of a terrain's single recording;
- `fusion_weights`: the per-sensor tempering exponents that minimise the log loss of the fused
  posterior (coordinate descent over a grid): of the terrain filter's posterior along
  courses of held-out windows when courses are given, else of the per-window posterior;
- `course_indices` and `filtered_hits`: random courses spliced from stretches of held-out
  windows, and the accuracy of the terrain filter over them; a per-window criterion cannot see
  errors that persist along a run (a motor-current model that is wrong about a whole run is
  wrong in every one of its windows), the filter over courses does.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from terrainest.filters.hmm import hmm_filter, sticky_transition_matrix

__all__ = ["fold_ids", "fusion_weights", "course_indices", "filtered_hits", "clearly_better",
           "WEIGHT_GRID", "SPREAD", "MAX_FOLDS"]

#: Tempering exponents tried per sensor.
WEIGHT_GRID = (0.0, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0)


#: Most folds of whole recordings `fold_ids` makes with ``n_folds="auto"``.
MAX_FOLDS = 10

#: Standard errors by which a sensor alone must beat the fusion on held-out recordings
#: (`clearly_better`): a one-sided test at about 2.3%.
SPREAD = 2.0


def fold_ids(keys: np.ndarray, labels: np.ndarray,
             n_folds: "int | str" = "auto") -> tuple[np.ndarray, str]:
    """Fold of every window.

    A recording whose most frequent label is the most frequent label of at least two
    recordings goes whole into one fold (such recordings of a class are spread over the
    folds), so its held-out predictions are those of a run the models never saw, as in use.
    A recording of a class with a single recording is cut into `n_folds` contiguous time
    blocks, one per fold, so that every fold's training keeps that class. On real logs one run
    differs from another more than windows of one run do, and the held-out predictions must
    show that wherever the recordings allow it: one terrain with a single recording does not
    make every other terrain's folds within-run.

    Parameters
    ----------
    keys : ndarray of int, shape (n, 2)
        Recording index and start time (ms) of every window.
    labels : ndarray of str, shape (n,)
    n_folds : int or "auto"
        ``"auto"``: as many folds as the terrain with the fewest recordings has among those
        with two or more (at most `MAX_FOLDS`), so that every held-out model is trained on all
        but one recording of that terrain, as close to the model fitted on all of them as the
        recordings allow; at least 3 when some recording is cut into time blocks, and 3 time
        blocks when no terrain has two recordings.

    Returns
    -------
    folds : ndarray of int, shape (n,)
        0 .. (number of folds - 1).
    kind : {"recordings", "time blocks", "recordings and time blocks"}
        Whole recordings everywhere, time blocks of every recording (no terrain has two
        recordings, or a fold's training would lack a class), or both.
    """
    keys = np.asarray(keys)
    labels = np.asarray(labels)
    recs = np.unique(keys[:, 0])
    main: dict[str, list[int]] = {}
    for r in recs:
        names, counts = np.unique(labels[keys[:, 0] == r], return_counts=True)
        main.setdefault(str(names[np.argmax(counts)]), []).append(int(r))
    several = {k: v for k, v in main.items() if len(v) >= 2}
    blocked = [r for k, v in main.items() if len(v) < 2 for r in v]
    if isinstance(n_folds, str):
        if n_folds != "auto":
            raise ValueError(f"n_folds must be 'auto' or an integer >= 2, got {n_folds!r}")
        fewest = min((len(v) for v in several.values()), default=0)
        n_folds = min(MAX_FOLDS, max(fewest, 3 if blocked else 2)) if several else 3
    folds = np.zeros(len(keys), dtype=int)
    for rs in several.values():
        for i, r in enumerate(rs):
            folds[keys[:, 0] == r] = i % n_folds
    _time_blocks(folds, keys, blocked, n_folds)
    present = np.unique(labels)
    if several and all(np.isin(present, labels[folds != f]).all() for f in range(n_folds)):
        return folds, "recordings and time blocks" if blocked else "recordings"
    _time_blocks(folds, keys, recs, n_folds)
    return folds, "time blocks"


def _time_blocks(folds: np.ndarray, keys: np.ndarray, recs, n_folds: int) -> None:
    """Cut each of `recs` into `n_folds` contiguous time blocks, block f into fold f (in place)."""
    for r in recs:
        sel = keys[:, 0] == r
        t = keys[sel, 1]
        span = max(int(t.max() - t.min()), 1)
        folds[sel] = np.minimum((n_folds * (t - t.min())) // (span + 1), n_folds - 1)


def _fused(L: Mapping[str, np.ndarray], weights: Mapping[str, float]) -> np.ndarray:
    return sum(weights[s] * L[s] for s in L)


def _window_log_loss(tot: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Mean log loss of ``softmax(tot)`` per candidate: `tot` (G, n, K) -> (G,)."""
    tot = tot - tot.max(axis=2, keepdims=True)
    logp = tot - np.log(np.exp(tot).sum(axis=2, keepdims=True))
    return -logp[:, np.arange(len(y)), y].mean(axis=1)


def filtered_log_loss(tot: np.ndarray, y: np.ndarray, transition: np.ndarray) -> np.ndarray:
    """Mean log loss of the terrain filter's posterior along a course, per candidate.

    The forward filter (from a uniform belief, predict then correct) runs over the course's
    windows for all candidates at once.

    Parameters
    ----------
    tot : ndarray, shape (G, T, K)
        Finite log-likelihoods of the course's T windows under G candidates.
    y : ndarray of int, shape (T,)
        True class of every window.
    transition : ndarray, shape (K, K)
        Row-stochastic transition matrix.

    Returns
    -------
    ndarray, shape (G,)
        ``-mean_t log p(z_t = y_t | l_1..t)`` (nats).
    """
    G, T, K = tot.shape
    lik = np.exp(tot - tot.max(axis=2, keepdims=True))  # each row's best entry is 1
    p = np.full((G, K), 1.0 / K)
    At = np.ascontiguousarray(transition)
    loss = np.zeros(G)
    for t in range(T):
        p = (p @ At) * lik[:, t]
        p /= p.sum(axis=1, keepdims=True)
        loss -= np.log(np.maximum(p[:, y[t]], 1e-300))
    return loss / T


def fusion_weights(L: Mapping[str, np.ndarray], y: np.ndarray,
                   grid: Sequence[float] = WEIGHT_GRID, sweeps: int = 3, *,
                   course: np.ndarray | None = None,
                   transition: np.ndarray | None = None) -> dict[str, float]:
    """Per-sensor exponents minimising the log loss of the fused posterior.

    Without `course`, of the per-window posterior ``softmax(sum_s w_s L_s)``. With `course`
    (window indices, `course_indices`) and `transition`, of the terrain filter's posterior
    along the course, fed ``sum_s w_s L_s``: a sensor whose errors persist along a run (every
    window of a run it gets wrong) is over-counted by the filter when it is weighted for single
    windows, and this is the weight under which the filter's confidence matches its accuracy
    on held-out runs.

    Parameters
    ----------
    L : dict of str -> ndarray, shape (n, K)
        Every sensor's held-out (floored, finite) class log-likelihoods of the same windows.
    y : ndarray of int, shape (n,)
        True class index of every window.
    grid : sequence of float
        Exponents tried per sensor.
    sweeps : int
        Rounds of coordinate descent.
    course : ndarray of int, shape (T,), optional
    transition : ndarray, shape (K, K), optional
        Needed with `course`.

    Returns
    -------
    dict of str -> float
        Never all zero (then every sensor gets 1).
    """
    y = np.asarray(y)
    if course is not None:
        if transition is None:
            raise ValueError("fusion_weights needs the transition matrix with a course")
        course = np.asarray(course)
        L = {s: v[course] for s, v in L.items()}
        y = y[course]
    grid = list(grid)
    weights = {s: 1.0 for s in L}
    for _ in range(sweeps):  # coordinate descent over the grid, all grid values in one pass
        for s in L:
            rest = sum(weights[t] * L[t] for t in L if t != s)
            tot = rest + np.asarray(grid)[:, None, None] * L[s][None]
            loss = (_window_log_loss(tot, y) if course is None
                    else filtered_log_loss(tot, y, transition))
            weights[s] = grid[int(np.argmin(loss))]
    if all(w == 0 for w in weights.values()):
        weights = {s: 1.0 for s in L}
    return weights


def course_indices(keys: np.ndarray, y: np.ndarray, *, step_ms: float, mean_windows: float,
                   n_windows: int, random_state: np.random.Generator) -> np.ndarray:
    """Indices of windows forming random courses: stretches of consecutive held-out windows.

    Stretches of consecutive windows of one recording and one class are cut into segments
    whose lengths are drawn from an exponential law with mean `mean_windows` (at least 2),
    and segments of different classes follow each other until `n_windows` are reached.

    Parameters
    ----------
    keys : ndarray of int, shape (n, 2)
        Recording index and start time (ms), sorted.
    y : ndarray of int, shape (n,)
    step_ms : float
        Time between consecutive windows (ms); a larger gap ends a stretch.
    random_state : Generator

    Returns
    -------
    ndarray of int, shape (>= n_windows,)
    """
    keys = np.asarray(keys)
    y = np.asarray(y)
    brk = np.ones(len(y), dtype=bool)
    brk[1:] = ((keys[1:, 0] != keys[:-1, 0]) | (keys[1:, 1] - keys[:-1, 1] > 1.5 * step_ms)
               | (y[1:] != y[:-1]))
    starts = np.flatnonzero(brk)
    ends = np.append(starts[1:], len(y))
    if np.unique(y[starts]).size < 2:
        raise ValueError("courses need stretches of at least two classes")
    out: list[int] = []
    prev = -1
    while len(out) < n_windows:
        b = int(random_state.integers(starts.size))
        if y[starts[b]] == prev:
            continue
        n = int(ends[b] - starts[b])
        m = int(np.clip(round(random_state.exponential(mean_windows)), min(2, n), n))
        a = int(starts[b] + random_state.integers(0, n - m + 1))
        out.extend(range(a, a + m))
        prev = y[starts[b]]
    return np.array(out)


def filtered_hits(L: Mapping[str, np.ndarray], y: np.ndarray, weights: Mapping[str, float],
                  idx: np.ndarray, *, expected_duration: float, dt: float) -> np.ndarray:
    """Whether the filtered MAP class is right, window by window over the course `idx`.

    The filter is the estimator's, from a uniform belief: sticky transitions from
    `expected_duration` and `dt` (s) over the K known classes, fed ``sum_s w_s L_s``.

    Returns
    -------
    ndarray of bool, shape (len(idx),)
    """
    K = next(iter(L.values())).shape[1]
    A = sticky_transition_matrix(K, expected_duration=expected_duration, dt=dt)
    P = hmm_filter(np.full(K, 1.0 / K), A, _fused(L, weights)[idx]).filtered_probs
    return P.argmax(axis=1) == np.asarray(y)[idx]


def clearly_better(hits: np.ndarray, than: np.ndarray, groups: np.ndarray) -> bool:
    """Whether `hits` beat `than` on the held-out recordings beyond their spread.

    The accuracies are compared recording by recording (`groups`): the mean of the per-
    recording differences must exceed `SPREAD` standard errors of that mean. A course's
    windows are not independent (a sensor that misreads a run misreads all of its windows), so
    the number of recordings, not of windows, is what a difference is judged on; with a
    handful of held-out runs, a sensor alone that wins on one of them is not clearly better.

    Parameters
    ----------
    hits, than : ndarray of bool, shape (n,)
        Right or wrong, window by window, for the two candidates.
    groups : ndarray, shape (n,)
        Recording of each window.
    """
    names, inv = np.unique(np.asarray(groups), return_inverse=True)
    if names.size < 2:
        return False
    count = np.bincount(inv, minlength=names.size)
    d = (np.bincount(inv, weights=np.asarray(hits, dtype=float), minlength=names.size)
         - np.bincount(inv, weights=np.asarray(than, dtype=float), minlength=names.size)) / count
    se = d.std(ddof=1) / np.sqrt(names.size)
    return bool(d.mean() > SPREAD * se)
