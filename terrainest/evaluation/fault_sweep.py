"""The ``faults`` protocol's scheduled faults: one sensor failing, and both failing together.

Each kind of `terrainest.physics.faults.Fault` (``offset``, ``gain``, ``drift``, ``stuck``,
``flat_line``, ``dropout``) at its reference size (`REFERENCE_SIZES`) starts at a third of every
course and lasts to its end, on every channel of one sensor (the other stays clean) or of both.
Scored on the *faulty windows* (those that begin at or after the onset, at least ``settle`` s
after a terrain switch, on known terrain):

- ``one_sensor[kind][sensor]``: ``fused`` (the fused filter's accuracy with `sensor` faulty) and
  ``healthy_alone`` (the other sensors filtered without it on the same windows: what the
  fusion should keep when the faulty sensor loses its vote); with the sensors' health
  inferred (the same fitted estimator with ``sensor_health=True``, which measures the same
  windows), ``fused_with_health`` and ``detected_within_10s`` (the share of the courses on
  which the faulty sensor's health, `BeliefTrace.health`, fell below 0.5 within 10 s of the
  onset);
- ``no_fault_health_ok``: with the health inferred, on the clean courses, the share of windows
  with every sensor's health above 0.95;
- ``both_sensors[kind]``: ``fused`` and ``confident_wrong`` (the share of faulty windows whose
  most probable terrain is wrong with a probability above 0.9), and both with the health
  inferred (``fused_with_health``, ``confident_wrong_with_health``).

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
#: A fault counts as detected when the sensor's health falls below `DETECTED` within
#: `DETECTION_S` seconds of the onset; a clean window is healthy when every health is above
#: `HEALTHY`.
DETECTED, DETECTION_S, HEALTHY = 0.5, 10.0, 0.95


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


def _course(est: Any, health: Any, recs: Mapping[str, Any], kinds: Sequence[str],
            known: Sequence[str], settle: float, one: dict, both: dict) -> np.ndarray:
    """One course's figures appended to `one` and `both` (`sweep`'s); returns whether every
    sensor's health is above `HEALTHY` in each of its clean windows."""
    from terrainest.course import filter_course

    sensors = list(est.sensor_names_)
    cache: dict = {}
    first = next(iter(recs.values()))
    onset = float(first.t[0]) + (float(first.t[-1]) - float(first.t[0])) / 3.0
    # the other sensors without the faulty one, on the clean course
    healthy = {s: filter_course(est, {o: recs[o] for o in sensors if o != s}, cache) for s in sensors}
    clean = filter_course(health, recs, cache)
    for kind in kinds:
        faulty = {s: _faulty(recs[s], kind, onset) for s in sensors}
        for s in sensors:
            course = {o: faulty[o] if o == s else recs[o] for o in sensors}
            trace, traced = filter_course(est, course, cache), filter_course(health, course, cache)
            mask = _scored(trace, known, onset, settle, est.window)
            one[kind][s]["fused"].append(trace.correct(known=known)[mask])
            one[kind][s]["fused_with_health"].append(traced.correct(known=known)[mask])
            soon = (traced.t >= onset) & (traced.t <= onset + DETECTION_S)
            one[kind][s]["detected_within_10s"].append(
                np.array([bool(np.any(traced.health[s][soon] < DETECTED))]))
            rest = healthy[s]
            one[kind][s]["healthy_alone"].append(
                rest.correct(known=known)[_scored(rest, known, onset, settle, est.window)])
        for key, model in (("", est), ("_with_health", health)):
            trace = filter_course(model, faulty, cache)
            mask = _scored(trace, known, onset, settle, est.window)
            wrong = ~trace.correct(known=known) & (np.max(trace.probs, axis=1) > CONFIDENT)
            both[kind]["fused" + key].append(trace.correct(known=known)[mask])
            both[kind]["confident_wrong" + key].append(wrong[mask])
    return np.all([clean.health[s] > HEALTHY for s in sensors], axis=0)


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
        ``one_sensor``, ``both_sensors``, ``no_fault_health_ok`` and ``sizes`` (the reference
        sizes used).
    """
    import copy

    kinds = list(REFERENCE_SIZES) if kinds is None else list(kinds)
    unknown = set(kinds) - set(REFERENCE_SIZES)
    if unknown:
        raise ValueError(f"unknown fault kinds {sorted(unknown)}; choose from {list(REFERENCE_SIZES)}")
    sensors = list(est.sensor_names_)
    if len(sensors) < 2:
        raise ValueError("the one-sensor fault sweep needs an estimator of two or more sensors")
    health = copy.copy(est)  # the same fitted front ends (so the same measurements), fused with health
    health.sensor_health = True
    one: dict[str, Any] = {k: {s: {"fused": [], "healthy_alone": [], "fused_with_health": [],
                                   "detected_within_10s": []} for s in sensors} for k in kinds}
    both: dict[str, Any] = {k: {"fused": [], "confident_wrong": [], "fused_with_health": [],
                                "confident_wrong_with_health": []} for k in kinds}
    clean_ok: list[np.ndarray] = []
    for recs in courses:
        clean_ok.append(_course(est, health, recs, kinds, known, settle, one, both))
    return {"one_sensor": {k: {s: {key: _pool(v) for key, v in d.items()}
                               for s, d in per.items()} for k, per in one.items()},
            "both_sensors": {k: {key: _pool(v) for key, v in d.items()} for k, d in both.items()},
            "no_fault_health_ok": _pool(clean_ok),
            "sizes": {k: REFERENCE_SIZES[k] for k in kinds}}
