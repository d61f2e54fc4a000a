"""A fitted `TerrainEstimator`'s pass over a recorded course (the batch form of `step`).

`filter_course` follows each recording with its front end's disturbance observers and exciser
(one pass each), cuts the recordings into the front ends' windows, measures every window and advances a fresh
`terrainest.session.Session` window by window. The measurements of a sensor
depend only on its recording, the window grid and the fitted front end, so several passes over
subsets of one course's sensors (`TerrainEstimator.run_subsets`) share them through `cache`.
"""

from __future__ import annotations

from typing import Any, Mapping, MutableMapping

import numpy as np

from terrainest.alignment import window_grid, windows_at
from terrainest.belief import BeliefTrace, trace_from_rows
from terrainest.frontend import recording_windows, window_flags, window_rows, window_starts
from terrainest.recording import Recording
from terrainest.session import Session

__all__ = ["filter_course", "check_subsets"]


def check_subsets(subsets: Any, sensors: tuple[str, ...]) -> list[tuple[str, ...]]:
    """`subsets` as a list of distinct tuples of sensor names, each non-empty and within
    `sensors` (the recordings given); ValueError otherwise."""
    if isinstance(subsets, (str, bytes)) or not hasattr(subsets, "__iter__"):
        raise ValueError("subsets must be a list of tuples of sensor names, e.g. "
                         "[('imu',), ('imu', 'pro')]")
    out: list[tuple[str, ...]] = []
    for sub in subsets:
        sub = (sub,) if isinstance(sub, str) else tuple(sub)
        if not sub or len(set(sub)) != len(sub):
            raise ValueError(f"every subset must name distinct sensors, got {sub!r}")
        missing = [s for s in sub if s not in sensors]
        if missing:
            raise ValueError(f"subset {sub!r} names sensors without a recording: {missing}; "
                             f"recordings given: {list(sensors)}")
        if sub not in out:
            out.append(sub)
    if not out:
        raise ValueError("subsets is empty; name at least one subset of the sensors")
    return out


def filter_course(est: Any, recordings: Mapping[str, Recording],
                  cache: MutableMapping[tuple, Any] | None = None) -> BeliefTrace:
    """`TerrainEstimator.run` of a fitted estimator over `recordings` (checked already).

    `cache` maps (sensor, window grid) to the fitted front end's measurement of a recording's
    windows; passes that share it measure each sensor's windows once. After an event (a
    created class) the rest of the course is measured anew with the session's models.
    """
    starts = window_grid(recordings, est.window, est.hop_seconds)
    session = Session(est)
    t_end = starts + est.window
    truth = None
    for rec in recordings.values():
        _, y = windows_at(rec, starts, est.window)
        truth = y if truth is None else np.where(truth == "", y, truth)

    observed: dict[str, Any] = {}  # the observers and the exciser pass over each recording once

    def measure(s: str, k: int) -> Any:
        fe, rec = session.front_ends[s], recordings[s]
        if s not in observed:
            observed[s] = (fe.recording_flags(rec), fe.recording_excised(rec.signals))
        first = window_starts(rec, starts[k:])
        windows = recording_windows(rec, starts[k:], fe.length)
        flags = window_flags(observed[s][0], first, fe.length)
        excised = window_rows(observed[s][1], first, fe.length, False)
        return fe.measure(windows, t_end[k:], flags, excised)

    def first_measurement(s: str) -> Any:
        key = (s, id(recordings[s]), starts.tobytes())
        if cache is None or key not in cache:
            got = measure(s, 0)
            if cache is None:
                return got
            cache[key] = (recordings[s], got)  # the recording is kept so its id stays its own
        return cache[key][1]

    rows, stale, first = [], True, 0
    measured: dict[str, Any] = {}
    for k in range(starts.size):
        if stale:  # at the start, and after the models changed: measure the rest anew
            measured = {s: first_measurement(s) if k == 0 else measure(s, k)
                        for s in recordings}
            first, stale = k, False
        meas = {s: m[0][k - first] for s, m in measured.items()}
        cut = {s: m[1][k - first] for s, m in measured.items()}
        rows.append(session.advance_window(meas, cut, k, t_end[k]))
        stale = rows[-1]["event"] is not None
    return trace_from_rows(t_end, truth, rows, list(recordings), session.hypotheses,
                           est.new_terrain, session.created)
