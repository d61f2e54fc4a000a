"""The ``faults`` protocol's scheduled faults: one sensor failing, and both failing together.

Each kind of `terrainest.physics.faults.Fault` (``offset``, ``gain``, ``drift``, ``stuck``,
``flat_line``, ``dropout``) at its reference size (`REFERENCE_SIZES`) starts at a third of every
course and lasts to its end, on every channel of one sensor (the other stays clean) or of both.
Scored on the *faulty windows* (those that begin at or after the onset, at least ``settle`` s
after a terrain switch, on known terrain):

- ``one_sensor[kind][sensor]``: ``fused`` (the fused filter's accuracy with `sensor` faulty) and
  ``healthy_alone`` (the other sensors filtered without it on the same windows: what the
  fusion should keep when the faulty sensor loses its vote);
- ``both_sensors[kind]``: ``fused`` and ``confident_wrong`` (the share of faulty windows whose
  most probable terrain is wrong with a probability above 0.9).

The healthy sensor's recording is the clean one, so its windows are measured once per course
for every kind (`terrainest.course.filter_course` with a shared cache).
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["REFERENCE_SIZES", "KIND_NAMES", "sweep"]

#: The size of each kind in the sweep (`Fault.size`: sd for offset, a factor for gain, sd per
#: minute for drift, the level in sd from the mean for a flat line; None: no size).
REFERENCE_SIZES: dict[str, float | None] = {"offset": 1.0, "gain": 2.0, "drift": 3.0,
                                            "stuck": None, "flat_line": 0.0, "dropout": None}
#: The protocol's kind names -> `Fault.kind`.
KIND_NAMES = {"offset": "offset", "gain": "gain", "drift": "drift", "stuck": "stuck",
              "flat_line": "flatline", "dropout": "dropout"}
#: A wrong call above this probability is "confidently wrong".
CONFIDENT = 0.9


def _faulty(rec: Any, kind: str, onset: float) -> Any:
    from terrainest.physics.faults import Fault, inject_faults

    size = REFERENCE_SIZES[kind]
    fault = Fault(KIND_NAMES[kind], size=size, onset=onset) if size is not None else \
        Fault(KIND_NAMES[kind], onset=onset)
    return inject_faults(rec, faults=[fault], random_state=0)


def _scored(trace: Any, known: Sequence[str], onset: float, settle: float,
            window: float) -> np.ndarray:
    """The faulty windows of a trace (bool, shape (n,))."""
    from terrainest.evaluation.filter_study import score_trace

    sc = score_trace(trace, known, settle=settle)
    return (trace.t - window >= onset - 1e-9) & sc["steady"] & ~sc["novel"] & (trace.truth != "")


def _pool(values: list[np.ndarray]) -> float:
    v = np.concatenate(values) if values else np.zeros(0)
    return float(v.mean()) if v.size else float("nan")


def sweep(est: Any, courses: Sequence[Mapping[str, Any]], known: Sequence[str], *,
          settle: float, kinds: Sequence[str] | None = None) -> dict[str, Any]:
    """The one-sensor and both-sensor figures of the module docstring over `courses`.

    Parameters
    ----------
    est : TerrainEstimator
        Fitted on every sensor of the courses.
    courses : sequence of dict of str -> Recording
        Clean courses (each sensor's recording on one clock).
    known : sequence of str
    settle : float
        Seconds after every switch that are not scored.
    kinds : sequence of str, optional
        Kinds of `REFERENCE_SIZES` to sweep (default all).

    Returns
    -------
    dict
        ``one_sensor``, ``both_sensors`` and ``sizes`` (the reference sizes used).
    """
    from terrainest.course import filter_course

    kinds = list(REFERENCE_SIZES) if kinds is None else list(kinds)
    unknown = set(kinds) - set(REFERENCE_SIZES)
    if unknown:
        raise ValueError(f"unknown fault kinds {sorted(unknown)}; choose from {list(REFERENCE_SIZES)}")
    sensors = list(est.sensor_names_)
    if len(sensors) < 2:
        raise ValueError("the one-sensor fault sweep needs an estimator of two or more sensors")
    one: dict[str, Any] = {k: {s: {"fused": [], "healthy_alone": []} for s in sensors} for k in kinds}
    both: dict[str, Any] = {k: {"fused": [], "confident_wrong": []} for k in kinds}
    for recs in courses:
        cache: dict = {}
        first = next(iter(recs.values()))
        onset = float(first.t[0]) + (float(first.t[-1]) - float(first.t[0])) / 3.0
        # the other sensors without the faulty one, on the clean course
        healthy = {s: filter_course(est, {o: recs[o] for o in sensors if o != s}, cache)
                   for s in sensors}
        for kind in kinds:
            faulty = {s: _faulty(recs[s], kind, onset) for s in sensors}
            for s in sensors:
                trace = filter_course(est, {o: faulty[o] if o == s else recs[o] for o in sensors},
                                      cache)
                mask = _scored(trace, known, onset, settle, est.window)
                one[kind][s]["fused"].append(trace.correct(known=known)[mask])
                rest = healthy[s]
                one[kind][s]["healthy_alone"].append(
                    rest.correct(known=known)[_scored(rest, known, onset, settle, est.window)])
            trace = filter_course(est, faulty, cache)
            mask = _scored(trace, known, onset, settle, est.window)
            top = np.max(trace.probs, axis=1)
            wrong = ~trace.correct(known=known) & (top > CONFIDENT)
            both[kind]["fused"].append(trace.correct(known=known)[mask])
            both[kind]["confident_wrong"].append(wrong[mask])
    return {"one_sensor": {k: {s: {key: _pool(v) for key, v in d.items()}
                               for s, d in per.items()} for k, per in one.items()},
            "both_sensors": {k: {key: _pool(v) for key, v in d.items()} for k, d in both.items()},
            "sizes": {k: REFERENCE_SIZES[k] for k in kinds}}
