"""Shared pieces of the simulated evaluation protocols: training data, random courses, scores."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from terrainest._rng import as_generator
from terrainest.recording import Recording

__all__ = ["training_recordings", "random_course", "simulate_course", "simulated_courses",
           "switch_latencies", "separation",
           "check_train_seconds", "check_train_recordings", "training_seeds", "RIG_OF_SENSOR"]

RIG_OF_SENSOR = {"leg": "leg", "whisker": "whisker"}


def separation(new: np.ndarray, known: np.ndarray, false_rate: float) -> tuple[float, float]:
    """How far a novelty score separates windows of a never-seen terrain from known ones,
    whatever the threshold.

    Parameters
    ----------
    new, known : ndarray, shape (n,) and (m,)
        Scores (larger: more novel) of new and of known windows; NaN entries are ignored.
    false_rate : float
        Share of known windows a threshold may flag, in (0, 1).

    Returns
    -------
    auc : float
        The probability that a new window scores above a known one (ties count half; the
        Mann-Whitney statistic from mid-ranks); NaN when either side is empty.
    detected : float
        Share of new windows above the score that flags `false_rate` of the known ones: the
        threshold is chosen on the same windows, so this bounds what any threshold achieves at
        that false-alarm rate; it is not an operating point.
    """
    from scipy.stats import rankdata

    new = np.asarray(new, dtype=float)
    known = np.asarray(known, dtype=float)
    new, known = new[np.isfinite(new)], known[np.isfinite(known)]
    if new.size == 0 or known.size == 0:
        return float("nan"), float("nan")
    ranks = rankdata(np.concatenate([new, known]))
    auc = (ranks[: new.size].sum() - new.size * (new.size + 1) / 2) / (new.size * known.size)
    return float(auc), float(np.mean(new > np.quantile(known, 1.0 - false_rate)))


def check_train_seconds(value: Any) -> float | None:
    """`value` as a float, or None (the protocol's default); a clear error unless it is a
    positive, finite number of seconds."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) \
            or not (np.isfinite(value) and value > 0):
        raise ValueError(f"train_seconds must be a positive number of seconds per terrain (or None "
                         f"for the default), got {value!r}")
    return float(value)


def check_train_recordings(value: Any) -> int:
    """`value` as an int; a clear error unless it is a whole number >= 1."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"train_recordings must be a whole number >= 1, got {value!r}")
    return int(value)


def training_seeds(seed: int, n_recordings: int) -> tuple[int, ...]:
    """Seeds of a protocol's `n_recordings` training recordings per terrain:
    ``1000 + seed + 100 i``, so the first is the single recording's seed and every recording
    is its own draw of each terrain and of the sensor noise."""
    return tuple(1000 + seed + 100 * i for i in range(n_recordings))


def training_recordings(terrains: Sequence[str], *, seconds: float, seeds: Sequence[int],
                        sensors: Sequence[str] = ("leg", "whisker"), workers: int = 1,
                        progress: bool = False, cache: bool = True) -> dict[str, list[Recording]]:
    """Labelled single-terrain recordings per sensor, one per (terrain, seed).

    With `cache`, they come from (and go to) the dataset cache (`terrainest.datasets`), so a
    second run with the same configuration simulates nothing.
    """
    from terrainest.datasets import DatasetConfig, cached_dataset, generate_dataset, load_dataset

    out: dict[str, list[Recording]] = {}
    for sensor in sensors:
        rig = RIG_OF_SENSOR[sensor]
        config = DatasetConfig(rig=rig, terrains=tuple(terrains), seconds=float(seconds),
                               seeds=tuple(int(s) for s in seeds),
                               speeds=(0.2,) if rig == "whisker" else None)
        if cache:
            folder = cached_dataset(config, workers=workers, progress=progress)
        else:  # pragma: no cover - used by users without a writable cache
            import tempfile

            folder = generate_dataset(config, tempfile.mkdtemp(prefix="terrainest-"), workers=workers)
        data = load_dataset(folder)
        out[sensor] = [rec for name in terrains for rec in data[name]]
    return out


def random_course(terrains: Sequence[str], duration: float, *, novel: str | None = None,
                  segment: tuple[float, float] = (5.0, 30.0),
                  random_state: Any = None) -> list[tuple[str, float]]:
    """Random segments of `segment` seconds over `terrains`, never the same terrain twice in a
    row; with `novel`, that terrain takes about a quarter of the course (at least one segment)."""
    rng = as_generator(random_state)
    pool = list(terrains)
    out: list[tuple[str, float]] = []
    total, prev = 0.0, None
    while total < duration - 1e-9:
        choices = [t for t in pool + ([novel] * max(1, len(pool) // 3) if novel else []) if t != prev]
        name = choices[int(rng.integers(len(choices)))]
        d = float(min(rng.uniform(*segment), duration - total))
        if d < 1.0:
            break
        out.append((name, d))
        total += d
        prev = name
    if novel and not any(n == novel for n, _ in out):
        k = int(rng.integers(len(out)))
        out[k] = (novel, out[k][1])
        for j in (k - 1, k + 1):  # keep neighbours distinct
            if 0 <= j < len(out) and out[j][0] == novel:
                out[j] = (next(t for t in pool if t != novel), out[j][1])
    return out


def simulate_course(course: list[tuple[str, float]], *, sensors: Sequence[str] = ("leg", "whisker"),
                    random_state: Any = None) -> dict[str, Recording]:
    """Both rigs over the same course (each with its own seed)."""
    from terrainest.datasets import make_rig
    from terrainest.physics.terrain import Course

    rng = as_generator(random_state)
    c = Course(course)
    out = {}
    for sensor in sensors:
        rig = make_rig(RIG_OF_SENSOR[sensor])
        out[sensor] = rig.simulate(c, random_state=int(rng.integers(2**31)))
    return out


def simulated_courses(terrains: Sequence[str], n_courses: int, seconds: float, *,
                      novel: str | None = None, random_state: Any = None) -> list[dict[str, Recording]]:
    """`n_courses` courses of `seconds` s (`random_course` over `terrains`, with `novel` where
    given), each driven by both rigs (`simulate_course`): recordings by sensor name.

    Two seeds are drawn from `random_state` per course, in order: the course's, then the
    rigs'.
    """
    rng = as_generator(random_state)
    out = []
    for _ in range(int(n_courses)):
        c = random_course(terrains, seconds, novel=novel, random_state=int(rng.integers(2**31)))
        out.append(simulate_course(c, random_state=int(rng.integers(2**31))))
    return out


def switch_latencies(t: np.ndarray, truth: np.ndarray, pred: np.ndarray,
                     known: Sequence[str]) -> list[float]:
    """Seconds from each true terrain switch until the estimate first shows the new terrain
    ("new" or a created class for a terrain outside `known`); NaN if it never does before the
    next switch."""
    known = set(known)
    out = []
    for k in range(1, truth.size):
        if truth[k] == truth[k - 1]:
            continue
        target = truth[k]
        t_switch = t[k - 1]
        stop = k
        while stop < truth.size and truth[stop] == target:
            stop += 1
        hit = np.nan
        for j in range(k, stop):
            ok = (pred[j] not in known) if target not in known else pred[j] == target
            if ok:
                hit = float(t[j] - t_switch)
                break
        out.append(hit)
    return out
